"""Registry mechanics: name -> factory, for the evaders' registry and the pursuers'.

``make`` also accepts "package.module:ClassName" so a user's class plugs in without editing the
package; it is imported and called with the same keyword parameters. `no_imports` is the switch
under which configs read from files check such names for form only.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Iterator
from typing import Any

from hjreach.plugins import PluginError, load


class UnknownNameError(ValueError):
    """An unregistered name was asked for."""


class Registry:
    def __init__(self, kind: str):
        self.kind = kind
        self._factories: dict[str, Callable[..., Any]] = {}

    def register(self, name: str, factory: Callable[..., Any], *, overwrite: bool = False) -> None:
        if not isinstance(name, str) or not name or ":" in name:
            raise ValueError(
                f"{self.kind} name must be a non-empty string without ':', got {name!r}"
            )
        if name in self._factories and not overwrite:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        self._factories[name] = factory

    def names(self) -> list[str]:
        return sorted(self._factories)

    def resolve(self, name: str) -> Callable[..., Any]:
        if ":" in name:
            try:
                return load(name, self.kind)
            except PluginError as e:
                known = f"; known names: {', '.join(self.names())}"
                raise UnknownNameError(f"{e}{known}") from None
        try:
            return self._factories[name]
        except KeyError:
            raise UnknownNameError(
                f"unknown {self.kind} {name!r}; known: {', '.join(self.names())} "
                f"(or 'package.module:ClassName')"
            ) from None

    def make(self, name: str, **params: Any) -> Any:
        return self.resolve(name)(**params)


_NO_IMPORTS = contextvars.ContextVar("no_imports", default=False)


@contextlib.contextmanager
def no_imports() -> Iterator[None]:
    """While a config read from a file is checked: its "pkg.module:Class" names are checked
    for form only, never imported (opening a checkpoint runs no code it names)."""
    token = _NO_IMPORTS.set(True)
    try:
        yield
    finally:
        _NO_IMPORTS.reset(token)


def imports_allowed() -> bool:
    return not _NO_IMPORTS.get()
