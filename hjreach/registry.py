"""Systems by name: the registry of game classes, and the game a solution's config describes.

A class is found by its registered `name` or, for a game that is not registered, by
"package.module:Class"; a solution records the class either way, so two classes that share a
name never share a cache entry.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass
from typing import dataclass_transform

from hjreach.dynamics import ControlAffineGame
from hjreach.plugins import load, path_of

SYSTEMS: dict[str, type] = {}


def register_system(cls):
    """Register a game class under its `name`; a second class under a taken name is an error
    (re-running the same module's definition, as a reload does, replaces it)."""
    name = cls.name
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"{cls.__qualname__}.name must be a non-empty string without ':'")
    old = SYSTEMS.get(name)
    if old is not None and path_of(old) != path_of(cls):
        raise ValueError(
            f"system name {name!r} is taken by {path_of(old)}; give {path_of(cls)} another name"
        )
    SYSTEMS[name] = cls
    return cls


@dataclass_transform(frozen_default=True)
def system(cls):
    """A game class made the frozen dataclass of its parameters that a config rebuilds
    (`make_system`), and registered."""
    return register_system(dataclass(frozen=True)(cls))


def system_class(name: str, imported_only: bool = False) -> type:
    """A registered system's class by name, or a game class by "package.module:Class"
    (imported unless imported_only)."""
    if ":" in name:
        cls = load(name, "system", imported_only)
        if not (isinstance(cls, type) and issubclass(cls, ControlAffineGame) and is_dataclass(cls)):
            raise ValueError(f"system {name!r} is not a ControlAffineGame dataclass")
        return cls
    if name not in SYSTEMS:
        raise ValueError(
            f"unknown system {name!r}; known: {', '.join(sorted(SYSTEMS))} "
            "(or 'package.module:Class')"
        )
    return SYSTEMS[name]


def system_from_config(config: dict) -> ControlAffineGame:
    """The game a solution's config describes. Its class is found by "class" where given
    (a user's game only if its module is already imported: reading a file runs no code),
    else by registered name (configs from before classes were recorded)."""
    name = config.get("system")
    path = config.get("class")
    if path is not None:
        registered = SYSTEMS.get(name)
        if registered is not None and path_of(registered) == path:
            cls = registered
        else:
            cls = system_class(path, imported_only=True)
    else:
        cls = system_class(str(name))
    return make_system(cls, config.get("params", {}))


def make_system(cls: type, params: dict) -> ControlAffineGame:
    """cls(**params), with unknown parameter names reported by name."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(map(repr, unknown))} for system {cls.name!r} "
            f"({path_of(cls)}); known: {', '.join(sorted(known)) or 'none'}"
        )
    return cls(**params)
