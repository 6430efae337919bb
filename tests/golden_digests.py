"""Digests of a studies run's deterministic numbers, against tests/golden/smoke.json: the
golden run of the smoke main job, with the code version of every stage (studies.stages.VERSIONS,
and hjreach.solver.FORMAT_VERSION for the tube). Refresh it with HJPURSUIT_UPDATE_GOLDEN=1.

The numbers are deterministic on one kind of machine, not across kinds: torch's CPU kernels
pick their code by instruction set, so a teacher trained on an AVX-512 Xeon and on an AVX2
EPYC differ in their last bits (and so does all that is computed from it), while the HJI
tube agrees. So the file keeps one golden run per `machine_class()`. On a class it has no
run for, only the stages on which every recorded class agrees are compared, and the test
says which it could not check.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import warnings
from pathlib import Path

import numpy as np
import torch
import xarray as xr

from benchmarks.report import cpu_info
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


def machine_class() -> str:
    """What decides the bits of a run here: CPU vendor, widest vector extension, torch."""
    info = cpu_info()
    flags = set(info.get("flags", "").split())
    isa = next((f for f in ("avx512f", "avx2") if f in flags), "base")
    return f"{info.get('vendor_id', platform.machine())}-{isa}-torch{torch.__version__}"


def _golden_runs() -> dict:
    return json.loads(GOLDEN.read_text())["machines"] if GOLDEN.exists() else {}


def _golden_here(runs: dict, here: str) -> tuple[dict, list[str]]:
    """Class `here`'s golden run; on a class with none, the stages (and extras) on which every
    recorded class agrees, and the names left unchecked."""
    if here in runs:
        return runs[here], []
    if len(runs) < 2:  # one class cannot tell what is machine-independent
        raise AssertionError(
            f"{GOLDEN.name} has no golden run for {here} and too few others to compare against: "
            "record one with HJPURSUIT_UPDATE_GOLDEN=1"
        )
    first, *others = runs.values()
    stages = {n: g for n, g in first["stages"].items()
              if all(o["stages"].get(n) == g for o in others)}  # fmt: skip
    extras = {k: v for k, v in first.items()
              if k != "stages" and all(o.get(k) == v for o in others)}  # fmt: skip
    unchecked = sorted(set(first["stages"]) - set(stages)) + sorted(
        set(first) - {"stages", *extras}
    )
    warnings.warn(
        f"{GOLDEN.name} has no golden run for {here}: compared the {len(stages)} stages that "
        f"every recorded class agrees on; {len(unchecked)} are machine-dependent and "
        "were not checked (record this class with HJPURSUIT_UPDATE_GOLDEN=1)",
        stacklevel=3,
    )
    return {**extras, "stages": stages}, unchecked


def compare(records: dict, extra: dict | None = None, complete: bool = False) -> list[str]:
    """What differs from the golden run, each with what to do about it; [] if nothing.
    complete: the records are a whole golden run, so a golden stage missing is reported."""
    now = {"stages": measured(records), **(extra or {})}
    runs, here = _golden_runs(), machine_class()
    if os.environ.get("HJPURSUIT_UPDATE_GOLDEN"):
        GOLDEN.parent.mkdir(exist_ok=True)
        old = runs.get(here, {"stages": {}})
        runs[here] = {**old, **now, "stages": {**old["stages"], **now["stages"]}}
        GOLDEN.write_text(json.dumps({"machines": runs}, indent=1, sort_keys=True) + "\n")
        return []
    golden, unchecked = _golden_here(runs, here)
    problems, behind = [], []
    for n, m in now["stages"].items():
        if n in unchecked:
            continue
        g = golden["stages"].get(n)
        if g is not None and g["version"] == m["version"]:
            if m["digest"] != g["digest"]:
                problems.append(
                    f"{n}: its numbers changed but its code version is still {g['version']}: "
                    "bump studies.stages.VERSIONS (or hjreach's FORMAT_VERSION for the tube), "
                    "then refresh the golden file (HJPURSUIT_UPDATE_GOLDEN=1)"
                )
        elif any(r["stages"].get(n, {}).get("version") == m["version"] for r in runs.values()):
            behind.append(n)  # recorded at this version on another class only
        elif g is None:
            problems.append(f"{n}: not in {GOLDEN.name}; refresh it (HJPURSUIT_UPDATE_GOLDEN=1)")
        elif m["digest"] != g["digest"]:
            problems.append(f"{n}: version bumped; refresh the golden file")
    if behind:
        # A change recorded on another class: this class's run is stale below it, so what
        # it has and lacks (and the matrix made from those stages) says nothing.
        warnings.warn(
            f"{GOLDEN.name}: the golden run of {here} is behind another class's on "
            f"{len(behind)} stages (not checked; refresh it on such a machine)",
            stacklevel=2,
        )
        return problems
    if complete:
        for n in sorted(set(golden["stages"]) - set(now["stages"])):
            problems.append(f"{n}: in {GOLDEN.name} but not run; refresh it if it is gone")
    for k, v in (extra or {}).items():
        if k not in unchecked and golden.get(k) != v:
            problems.append(f"{k}: {v} differs from the golden run's {golden.get(k)}")
    return problems
