"""Modules imported when first used, so that a command pays only for what it runs.

SciPy's statistics and signal processing, pandas and python-control each take a large
part of a second to import; a module that needs them only in some of its functions
names them with :func:`lazy_module` at its top instead of importing them::

    stats = lazy_module("scipy.stats")     # imported at the first ``stats.chi2``

The proxy imports the module on its first attribute access and then stands for it.
"""
from __future__ import annotations

import importlib
import sys
from types import ModuleType

__all__ = ["lazy_module"]


class _LazyModule:
    """Stands for a module until an attribute of it is first asked for."""

    __slots__ = ("_name", "_module")

    def __init__(self, name: str):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_module", None)

    def _load(self) -> ModuleType:
        mod = object.__getattribute__(self, "_module")
        if mod is None:
            mod = importlib.import_module(object.__getattribute__(self, "_name"))
            object.__setattr__(self, "_module", mod)
        return mod

    def __getattr__(self, attr: str):
        return getattr(self._load(), attr)

    def __dir__(self):
        return dir(self._load())

    def __repr__(self) -> str:
        name = object.__getattribute__(self, "_name")
        state = "imported" if name in sys.modules else "not imported yet"
        return f"<lazy module {name!r} ({state})>"


def lazy_module(name: str):
    """``name`` (a dotted module name) if it is imported already, else a proxy that
    imports it on first use.

    Parameters
    ----------
    name : str
        The module, e.g. ``"scipy.stats"``.

    Returns
    -------
    module or proxy
        Attribute access on either gives the module's attributes.
    """
    mod = sys.modules.get(name)
    return mod if mod is not None else _LazyModule(name)
