"""Digests of a studies run's deterministic numbers, against tests/golden/smoke.json: the
golden run of the smoke main job, with the code version of every stage (studies.stages.VERSIONS,
and hjreach.solver.FORMAT_VERSION for the tube). Refresh it with HJPURSUIT_UPDATE_GOLDEN=1."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch
import xarray as xr

from hjreach.solver import FORMAT_VERSION
from studies.stages import VERSIONS

GOLDEN = Path(__file__).parent / "golden" / "smoke.json"


def version(record: dict):
    fn = record["run"].partition(":")[2]
    return [VERSIONS.get(fn, 0), FORMAT_VERSION] if fn == "tube" else VERSIONS.get(fn, 0)


def array_digest(h, name: str, values) -> None:
    a = np.ascontiguousarray(values)
    h.update(name.encode() + str(a.dtype).encode() + a.tobytes())


def stage_digest(record: dict) -> str:
    """The stage's result (wall-clock times left out), its weights and its evaluation data."""
    folder = Path(record["folder"])
    h = hashlib.sha256()
    result = {k: v for k, v in record["result"].items() if "wall" not in k}
    h.update(json.dumps(result, sort_keys=True).encode())
    if (folder / "checkpoint.pt").exists():
        model = torch.load(folder / "checkpoint.pt", map_location="cpu", weights_only=True)
        for k, v in sorted(model["model"].items()):
            array_digest(h, k, v.numpy())
    if (folder / "eval.nc").exists():
        ds = xr.load_dataset(folder / "eval.nc", engine="h5netcdf")
        for k in sorted(ds.data_vars):
            array_digest(h, k, ds[k].values)
    return h.hexdigest()[:16]


def data_digest(path: Path) -> str:
    ds = xr.load_dataset(path, engine="h5netcdf")
    h = hashlib.sha256()
    for k in sorted(ds.data_vars):
        array_digest(h, k, ds[k].values)
    return h.hexdigest()[:16]


def measured(records: dict) -> dict:
    return {n: {"version": version(r), "digest": stage_digest(r)} for n, r in records.items()}


def compare(records: dict, extra: dict | None = None, complete: bool = False) -> list[str]:
    """What differs from the golden run, each with what to do about it; [] if nothing.
    complete: the records are a whole golden run, so a golden stage missing is reported."""
    now = {"stages": measured(records), **(extra or {})}
    if os.environ.get("HJPURSUIT_UPDATE_GOLDEN"):
        GOLDEN.parent.mkdir(exist_ok=True)
        old = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {"stages": {}}
        merged = {**old, **now, "stages": {**old["stages"], **now["stages"]}}
        GOLDEN.write_text(json.dumps(merged, indent=1, sort_keys=True) + "\n")
        return []
    golden = json.loads(GOLDEN.read_text())
    problems = []
    for n, m in now["stages"].items():
        g = golden["stages"].get(n)
        if g is None:
            problems.append(f"{n}: not in {GOLDEN.name}; refresh it (HJPURSUIT_UPDATE_GOLDEN=1)")
        elif m["digest"] != g["digest"] and m["version"] == g["version"]:
            problems.append(
                f"{n}: its numbers changed but its code version is still {g['version']}: bump "
                "studies.stages.VERSIONS (or hjreach's FORMAT_VERSION for the tube), then "
                "refresh the golden file (HJPURSUIT_UPDATE_GOLDEN=1)"
            )
        elif m["digest"] != g["digest"]:
            problems.append(f"{n}: version bumped; refresh the golden file")
    if complete:
        for n in sorted(set(golden["stages"]) - set(now["stages"])):
            problems.append(f"{n}: in {GOLDEN.name} but not run; refresh it if it is gone")
    for k, v in (extra or {}).items():
        if golden.get(k) != v:
            problems.append(f"{k}: {v} differs from the golden run's {golden.get(k)}")
    return problems
