"""Checkpoints: weights, optimiser and RNG state and the full config that made them.

Written to a temporary file in the same folder and renamed, so a run killed mid-write leaves the
previous checkpoint intact. Read with torch.load(weights_only=True): only tensors and plain
containers are unpickled, never arbitrary code; the config travels as a JSON string.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import torch

from core.atomic import write_bytes
from core.checks import ConfigError

FORMAT = "hjpursuit-checkpoint/1"
# the MARL evader's file before it shared this format: read as kind "marl-evader"
_MARL_ACTOR = "hjpursuit.marl-actor/1"


class CheckpointError(ConfigError):
    """A checkpoint is missing, unreadable or of the wrong kind."""


def save(path: str | os.PathLike, kind: str, config: dict, **state: Any) -> Path:
    payload = {"format": FORMAT, "kind": kind, "config": json.dumps(config), **state}
    return write_bytes(path, to_bytes(payload))


def to_bytes(obj) -> bytes:
    """torch.save into memory: the bytes depend on the data only, not on a file name."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def load(path: str | os.PathLike, kind: str | None = None, field: str = "checkpoint") -> dict:
    """The payload with 'config' parsed back into a dict. `field` names the config field that
    pointed here, for the error message."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{field} = {str(path)!r}: no such checkpoint file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # a truncated or foreign file: say which, not a pickle traceback
        raise CheckpointError(
            f"{field} = {str(path)!r} is not a readable checkpoint: {e}"
        ) from None
    if isinstance(payload, dict) and payload.get("format") == _MARL_ACTOR:
        payload = {"format": FORMAT, "kind": "marl-evader", "config": payload.get("config", "{}"),
                   "model": payload.get("state_dict", {})}  # fmt: skip
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{field} = {str(path)!r} is not a {FORMAT} file")
    if kind is not None and payload.get("kind") != kind:
        raise CheckpointError(
            f"{field} = {str(path)!r} holds a {payload.get('kind')!r} checkpoint, expected {kind!r}"
        )
    payload["config"] = json.loads(payload["config"])
    return payload


def relocate(config, anchor: str | os.PathLike):
    """A config read from the checkpoint `anchor`, with each checkpoint path in it (a string
    ending in .pt) that no longer exists looked up again where a moved studies cache put it:
    the same <kind>/<key>/<file> under the cache root of `anchor` (itself such a file).
    Paths that exist, and everything else, are kept as they are."""
    if isinstance(config, dict):
        return {k: relocate(v, anchor) for k, v in config.items()}
    if isinstance(config, list):
        return [relocate(v, anchor) for v in config]
    if isinstance(config, str) and config.endswith(".pt") and not Path(config).exists():
        roots, parts = Path(anchor).absolute().parents, Path(config).parts
        if len(roots) < 3 or len(parts) < 3:
            return config  # not a <root>/<kind>/<key>/<file> pair
        moved = roots[2].joinpath(*parts[-3:])
        return str(moved) if moved.exists() else config
    return config
