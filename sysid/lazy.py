"""Names a package resolves on first use (PEP 562): its ``__getattr__`` and ``__dir__``.

``import sysid`` and the packages whose parts are heavy (:mod:`sysid.controllers`,
:mod:`sysid.identification`) import a name's module only when the name is first read, so
that the command line and ``import sysid`` start without numpy and a worker preparing a
log does not import the fitter. (:mod:`frf`, which never imports :mod:`sysid`, spells the
same for itself.)
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_names"]


def lazy_names(package: str, homes: Mapping[str, str]
               ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` whose names live in ``homes``.

    ``homes`` maps each name to the module that defines it; a name whose module is
    ``package.<name>`` is that module itself. A name read once is put into the package's
    namespace (later look-ups skip ``__getattr__``).

    Examples
    --------
    >>> getattr_, dir_ = lazy_names("sysid", {"errors": "sysid.errors"})
    >>> getattr_("errors").__name__, "errors" in dir_()
    ('sysid.errors', True)
    """

    def __getattr__(name: str) -> Any:
        if name in homes:
            module = importlib.import_module(homes[name])
            value = module if module.__name__ == f"{package}.{name}" else getattr(module, name)
            setattr(sys.modules[package], name, value)
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *homes})

    return __getattr__, __dir__
