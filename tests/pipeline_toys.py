"""Toy stage functions for tests/test_studies_pipeline.py (importable by worker processes)."""

from __future__ import annotations

import json
import os
from pathlib import Path


def add(config: dict, out: Path, inputs: dict) -> dict:
    """value = config["x"] + the values of the stages it needs; logs each execution."""
    with open(config["log"], "a") as f:
        f.write(f"{config['x']} {os.getpid()}\n")
    if config.get("fail_if") and Path(config["fail_if"]).exists():
        raise RuntimeError("asked to fail")
    total = config["x"]
    for path in inputs.values():
        total += json.loads((path / "stage.json").read_text())["result"]["value"]
    (out / "value.txt").write_text(str(total))
    return {"value": total}


def threads(config: dict, out: Path, inputs: dict) -> dict:
    """The torch and numba thread counts the stage ran with."""
    import numba
    import torch

    return {"torch": torch.get_num_threads(), "numba": numba.get_num_threads()}


VERSIONS: dict[str, int] = {}  # studies.pipeline.code_version reads it (tests bump "add")
