"""The evader registry: register / make / names, and the check of a config's evader field.

``make`` also accepts "package.module:ClassName" (core.registry)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from core.checks import ConfigError
from core.registry import Registry, imports_allowed
from hjreach.plugins import is_plugin_name

EVADERS = Registry("evader")


def register(name: str, factory: Callable[..., Any], *, overwrite: bool = False) -> None:
    """Register an evader factory (a class or function taking keyword parameters)."""
    EVADERS.register(name, factory, overwrite=overwrite)


def make(name: str, **params: Any):
    """Build an evader by registered name or "package.module:ClassName"."""
    return EVADERS.make(name, **params)


def names() -> list[str]:
    return EVADERS.names()


def check_evader(owner: str, name: str) -> str:
    """A config's evader field: a registered name or an importable "pkg.module:Class" (only
    its form is checked under no_imports)."""
    if ":" in name and not imports_allowed() and is_plugin_name(name):
        return name
    try:
        EVADERS.resolve(name)
    except ValueError:
        raise ConfigError(
            f"{owner}.evader = {name!r} is not a registered evader ({', '.join(names())})"
        ) from None
    return name
