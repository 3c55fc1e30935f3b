"""The one plotting module (issue 16): the old homes of its functions still hand them out for one
release, with a DeprecationWarning, and importing it draws in neither matplotlib nor the map builder.

The pictures themselves are tested where their data is made: test_maps (plot_maps), test_cli_polish
and test_planner (plot_plan), test_replay (plot_comparison).
"""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from missionplanner import plotting

OLD = [(module, name) for module, names in plotting.MOVED.items() for name in names]


@pytest.mark.parametrize("module, name", OLD)
def test_the_old_name_warns_and_is_the_same_object(module: str, name: str) -> None:
    old = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=rf"{module}\.{name} moved to missionplanner\.plotting\.{name}"):
        value = getattr(old, name)
    assert value is getattr(plotting, name)


def test_from_import_of_an_old_name_warns_at_the_importing_line() -> None:
    with pytest.warns(DeprecationWarning) as caught:
        from missionplanner.maps import plot_maps
    assert plot_maps is plotting.plot_maps
    assert caught[0].filename == __file__  # stacklevel points at the user's line, not at the shim


@pytest.mark.parametrize("module", sorted(plotting.MOVED))
def test_other_missing_names_are_still_attribute_errors(module: str) -> None:
    old = importlib.import_module(module)
    with pytest.raises(AttributeError, match="has no attribute 'plot_nothing'"):
        old.plot_nothing  # noqa: B018
    assert not hasattr(old, "save_figure")  # moved along with the pictures, not re-exported


def test_every_moved_name_is_defined_here_and_gone_from_its_old_module() -> None:
    for module, names in plotting.MOVED.items():
        old = importlib.import_module(module)
        for name in names:
            assert name in plotting.__all__ and name not in vars(old), (module, name)
        assert not set(names) & set(getattr(old, "__all__", ())), module


def test_importing_the_module_draws_in_neither_matplotlib_nor_the_map_builder() -> None:
    code = ("import sys, missionplanner.plotting\n"
            "print(sorted(m for m in ('matplotlib', 'missionplanner.maps', 'shapely') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "[]"
