"""Every docstring example in both packages runs and prints what it shows, and every module that
defines something public has at least one example."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil

import pytest

import ground_station
import missionplanner


def _modules():
    for pkg in (missionplanner, ground_station):
        yield pkg.__name__
        for info in pkgutil.walk_packages(pkg.__path__, prefix=pkg.__name__ + "."):
            yield info.name


MODULES = sorted(_modules())

# Modules without an example, each with the reason. Nothing else may go without one: a module that
# defines a public function or class shows in its docstrings how it is called.
NO_EXAMPLE = {
    "missionplanner": "package marker: the docstring and __version__ only",
    "ground_station": "package marker: the docstring only",
    "ground_station.protocol": "re-exports errors, codec and client, whose docstrings hold the examples",
    "ground_station.explore": "re-exports session and app, whose docstrings hold the examples",
    "missionplanner.mission": "re-exports the mission submodules, whose docstrings hold the examples",
    "missionplanner.runlog": "re-exports the run-log submodules, whose docstrings hold the examples",
    "missionplanner.city": "re-exports the city submodules, whose docstrings hold the examples",
    "missionplanner.objectives": "two name tuples; each objective module has its own example",
}


def _tests(name: str) -> list[doctest.DocTest]:
    return [t for t in doctest.DocTestFinder().find(importlib.import_module(name)) if t.examples]


def _examples(name: str) -> list[doctest.Example]:
    return [ex for t in _tests(name) for ex in t.examples]


def _public_definitions(name: str) -> list[str]:
    module = importlib.import_module(name)
    return [n for n, obj in vars(module).items()
            if not n.startswith("_") and (inspect.isfunction(obj) or inspect.isclass(obj))
            and obj.__module__ == name]


def _checkable(ex: doctest.Example) -> bool:
    """The example prints something, and more than an ellipsis (or raises, which doctest checks)."""
    return ex.exc_msg is not None or ex.want.strip().strip(".") != ""


def test_the_allow_list_names_only_modules_that_define_nothing():
    for name, why in NO_EXAMPLE.items():
        assert name in MODULES, f"{name} is allow-listed ({why}) but no longer exists"
        assert not _public_definitions(name), (
            f"{name} now defines {_public_definitions(name)}: it needs an example, not an allow-list entry")


@pytest.mark.parametrize("name", [m for m in MODULES if m not in NO_EXAMPLE])
def test_every_module_has_a_checked_example(name):
    examples = _examples(name)
    assert examples, f"{name} has no docstring example (add one, or allow-list it in NO_EXAMPLE with a reason)"
    assert any(_checkable(ex) for ex in examples), f"{name}: no example shows an output that doctest checks"
    # the module docstring gives the overview; the example belongs where a user looks up the call
    assert any(t.name != name for t in _tests(name)), (
        f"{name}: its examples are all in the module docstring; give its main entry point an Examples section")


@pytest.mark.parametrize("name", MODULES)
def test_no_example_is_skipped(name):
    skipped = [ex.source.strip() for ex in _examples(name) if ex.options.get(doctest.SKIP)]
    assert not skipped, f"{name}: skipped examples prove nothing: {skipped}"


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples in {name} failed"
