"""Package-level names imported on first use (PEP 562).

``import sim`` and ``import study`` stay cheap (the CLI starts in half the time) while
``from study import calibrate`` works.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, exports: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package`` from ``{name: module}``.

    Parameters
    ----------
    package : str
        The package's ``__name__`` (for error messages).
    exports : mapping of str to str
        Each public name and the module that defines it.
    """
    def getattr_(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(module), name)

    def dir_() -> list[str]:
        return sorted(exports)

    return getattr_, dir_
