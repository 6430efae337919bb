"""Classes named "package.module:ClassName" on a command line or in a config: the one importer
behind hjreach's systems and the evader and pursuer registries (evaders.registry)."""

from __future__ import annotations

import importlib
import sys


class PluginError(ValueError):
    """A "package.module:ClassName" that is malformed, not importable or not there."""


def is_plugin_name(name: str) -> bool:
    """The form of "package.module:ClassName" (nothing imported); the class part may be a
    dotted qualified name (Outer.Inner)."""
    module, sep, attr = name.partition(":")
    parts = [*module.split("."), *attr.split(".")]
    return bool(sep) and all(p.isidentifier() for p in parts)


def path_of(cls: type) -> str:
    """The "package.module:QualifiedName" that names cls."""
    return f"{cls.__module__}:{cls.__qualname__}"


def load(name: str, kind: str, imported_only: bool = False):
    """The object "package.module:ClassName" names. imported_only: look only in modules
    already imported (a name read from a file runs no code)."""
    if not is_plugin_name(name):
        raise PluginError(f"{kind} {name!r} is not 'package.module:ClassName'")
    module_name, _, attr = name.partition(":")
    module = sys.modules.get(module_name)
    if module is None:
        if imported_only:
            raise PluginError(
                f"{kind} {name!r}: module {module_name!r} is not imported; import it first "
                "(names read from files are never imported)"
            )
        try:
            module = importlib.import_module(module_name)
        except ImportError as e:
            raise PluginError(
                f"cannot import module {module_name!r} for {kind} {name!r}: {e}"
            ) from None
    obj = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PluginError(
                f"module {module_name!r} has no attribute {attr!r} (from {kind} {name!r})"
            ) from None
    return obj
