"""Public names imported on first use (PEP 562), for the packages of nhms_env.

``import nhms_env`` (and the CLI's early ``nhms_env.experiments._output``) must not load
numba, pandas or scipy; a package lists where each public name lives and gets its module
``__getattr__`` and ``__dir__`` from :func:`lazy_attributes`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["lazy_attributes"]


def lazy_attributes(
    package: str, where: dict[str, str], namespace: dict[str, Any], public: Iterable[str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``: a name in ``where`` is imported from its
    submodule on first use and cached in ``namespace`` (the package's globals); any other
    name is tried as a submodule (as with eager imports), else AttributeError."""
    names = set(public)

    def getattr_(name: str) -> Any:
        module = where.get(name)
        if module is None:
            try:
                return importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(f".{module}", package), name)
        namespace[name] = value
        return value

    def dir_() -> list[str]:
        return sorted(set(namespace) | names)

    return getattr_, dir_
