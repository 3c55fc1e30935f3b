"""Names a package exports but imports only on first use (PEP 562).

``import missionplanner`` and every CLI start stay quick: the planner alone pulls in scipy, pymoo and
the map code, which ``missionplanner --version`` does not need. Both packages' public APIs are built
this way.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_api"]


def lazy_api(namespace: dict[str, Any], table: Mapping[str, str]
             ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """A module's ``__getattr__`` and ``__dir__`` for names imported on first access.

    Parameters
    ----------
    namespace : dict
        The module's ``globals()``; a name, once imported, becomes a plain attribute there.
    table : Mapping[str, str]
        Public name → the module that defines it.

    Returns
    -------
    (callable, callable)
        Assign them to the module's ``__getattr__`` and ``__dir__``.

    Examples
    --------
    >>> import types
    >>> demo = types.ModuleType("demo")
    >>> demo.__getattr__, demo.__dir__ = lazy_api(vars(demo), {"sqrt": "math"})
    >>> "sqrt" in vars(demo), demo.sqrt(9.0), "sqrt" in vars(demo)
    (False, 3.0, True)
    >>> demo.cbrt
    Traceback (most recent call last):
        ...
    AttributeError: module 'demo' has no attribute 'cbrt'
    """

    def __getattr__(name: str) -> Any:
        if name not in table:
            raise AttributeError(f"module {namespace['__name__']!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(table[name]), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *table})

    return __getattr__, __dir__
