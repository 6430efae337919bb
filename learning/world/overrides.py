"""The names a world variant or a --world option may override, checked: WorldConfig and
KalmanConfig fields, less what a run owns itself (learning.variants, RunConfig)."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import fields

from core.checks import ConfigError
from learning.world.env import WorldConfig
from learning.world.sensing import KalmanConfig

#: what a run owns itself; a variant may not override it
RUN_FIELDS = ("num_envs", "seed", "auto_reset", "device", "future_steps", "stagger_start")
WORLD_FIELDS = tuple(f.name for f in fields(WorldConfig) if f.name not in RUN_FIELDS)
KALMAN_FIELDS = tuple(f.name for f in fields(KalmanConfig))


def check_overrides(owner: str, overrides: Mapping, allowed: Iterable[str]) -> None:
    allowed = tuple(allowed)
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        raise ConfigError(f"{owner}: {', '.join(unknown)} not among {', '.join(allowed)}")


def _value(text: str):
    """VALUE read as JSON where it parses, else the string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def world_overrides(items: Iterable[str]) -> dict:
    """KEY=VALUE strings (VALUE read as JSON where it parses) -> WorldConfig overrides."""
    out = {}
    for text in items:
        key, sep, value = text.partition("=")
        if not sep or key not in WORLD_FIELDS:
            known = ", ".join(WORLD_FIELDS)
            raise ConfigError(f"--world {text!r} is not KEY=VALUE of a WorldConfig field ({known})")
        out[key] = _value(value)
    return out


def run_overrides(items: Iterable[str], kinds: Iterable[str]) -> dict:
    """KIND.FIELD=VALUE strings -> {kind: {field: value}}, a variant's run overrides; a dotted
    FIELD (student.net.lstm_hidden=64) names a field of a nested config. The fields themselves
    are checked where the variant is built (learning.variants)."""
    kinds, out = tuple(kinds), {}
    for text in items:
        key, sep, value = text.partition("=")
        kind, dot, name = key.partition(".")
        if not sep or not dot or not name or kind not in kinds:
            raise ConfigError(
                f"--run {text!r} is not KIND.FIELD=VALUE with KIND one of {', '.join(kinds)}"
            )
        target = out.setdefault(kind, {})
        *outer, last = name.split(".")
        for part in outer:
            target = target.setdefault(part, {})
        target[last] = _value(value)
    return out
