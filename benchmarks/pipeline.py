"""The main job from an empty cache, timed stage by stage:

    python -m benchmarks.pipeline [--preset default] [--jobs N] [--out DIR] [--keep DIR]
        [JOB OPTIONS, e.g. --run student.loss_forward=rollout]

runs `python -m studies.train_vs_test_matrix` as a new user's first run would (an empty studies
cache and an empty hjreach cache, so the value tube is solved too), reads each stage's start and
end from the job's progress lines, and writes results/benchmarks/pipeline.{md,json}: the whole
job's wall-clock, every stage's, a table per kind of stage and the critical path (the chain of
stages that ended last). Rows are kept per CPU class (benchmarks.report.cpu_class) and job
options, so a run on another class adds its row beside this one's.

--out: where the study writes its results (default a temporary folder; `--out
results/train_vs_test_matrix` commits them from the same run); --keep: keep the caches there
(it must be empty or absent) instead of deleting them. Any other option goes to the job as it
is (--variant, --world, --run, --seeds), and is named in the row.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.report import RESULTS, cpu_class, machine, write

NAME = "pipeline"
JOB = "studies.train_vs_test_matrix"
STARTED = re.compile(r"^\[\d+/\d+\] (?P<name>\S+): started$")
DONE = re.compile(r"^\[\d+/\d+\] (?P<name>\S+): done in (?P<s>[0-9.]+) s$")


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.pipeline", description=__doc__)
    ap.add_argument("--preset", default="default", help="the main job's preset (default: default)")
    ap.add_argument("--jobs", type=int, help="worker processes (default: the preset's)")
    ap.add_argument("--out", type=Path, help="the study's results folder (default: temporary)")
    ap.add_argument("--keep", type=Path, help="keep the caches in this empty folder")
    ap.add_argument("--results", type=Path, default=RESULTS)
    args, job = ap.parse_known_args(argv)
    args.job = job
    return args


def run_job(args, root: Path) -> tuple[float, dict[str, dict], int]:
    """Run the main job with its caches under root -> (wall s, {stage: {start, end}}, exit)."""
    out = args.out or root / "results"
    cmd = [sys.executable, "-m", JOB, "--preset", args.preset, "--cache", str(root / "studies"),
           "--out", str(out), *args.job]  # fmt: skip
    if args.jobs:
        cmd += ["--jobs", str(args.jobs)]
    env = {**os.environ, "HJREACH_CACHE": str(root / "hjreach")}
    stages: dict[str, dict] = {}
    t0 = time.perf_counter()
    with subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                          env=env) as proc:  # fmt: skip
        for line in proc.stderr:
            sys.stderr.write(line)
            now = time.perf_counter() - t0
            line = line.strip()
            if m := STARTED.match(line):
                stages[m["name"]] = {"start": now}
            elif m := DONE.match(line):
                s = stages.setdefault(m["name"], {"start": now - float(m["s"])})
                s["end"], s["seconds"] = now, float(m["s"])
    return time.perf_counter() - t0, stages, proc.returncode


def kind(name: str) -> str:
    """A stage's kind in the table: its name up to the seed (teacher/random, student/...)."""
    parts = name.split("/")
    if parts[0] == "teacher":
        return f"teacher vs {parts[1]}"
    if parts[0] == "student":
        return f"student {parts[1]}"
    return parts[0]


def by_kind(stages: dict[str, dict]) -> list[dict]:
    groups: dict[str, list[float]] = {}
    for n, s in stages.items():
        groups.setdefault(kind(n), []).append(s["seconds"])
    return [
        {
            "kind": k,
            "count": len(v),
            "min_s": min(v),
            "median_s": statistics.median(v),
            "max_s": max(v),
            "sum_s": sum(v),
        }  # fmt: skip
        for k, v in sorted(groups.items(), key=lambda kv: -sum(kv[1]))
    ]


def critical_path(stages: dict[str, dict], needs: dict[str, list[str]]) -> list[str]:
    """From the stage that ended last back through, at each step, the need that ended last."""
    if not stages:
        return []
    n = max(stages, key=lambda k: stages[k]["end"])
    path = [n]
    while ups := [u for u in needs.get(n, []) if u in stages]:
        n = max(ups, key=lambda k: stages[k]["end"])
        path.append(n)
    return path[::-1]


def stage_needs(root: Path, out: Path) -> dict[str, list[str]]:
    """Each stage's needs by name: the job's matrix.nc names every stage's key
    (attrs["stage_keys"]), and each stage.json the folders of its inputs."""
    import xarray as xr

    with xr.open_dataset(out / "matrix.nc", engine="h5netcdf") as ds:
        pairs = [p.split("=", 1) for p in ds.attrs["stage_keys"].split()]
    name_of = {f"{n.split('/', 1)[0]}/{key}": n for n, key in pairs}
    needs = {}
    for folder, name in name_of.items():
        rec = json.loads((root / "studies" / folder / "stage.json").read_text())
        needs[name] = [name_of.get("/".join(Path(i).parts[-2:]), i) for i in rec["inputs"].values()]
    return needs


def report(rows: dict[str, dict]) -> str:
    lines = [
        "# The main job from an empty cache",
        "",
        "Command: `python -m benchmarks.pipeline` (it runs `python -m studies.train_vs_test_matrix`"
        " with empty studies and hjreach caches and reads the stage lines). One row per CPU class"
        " measured; each class's stages below.",
        "",
        "| CPU class | job options | machine | preset | jobs | stages | wall-clock [min] | "
        "commit | date |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows.values():
        lines.append(
            f"| {r['cpu_class']} | {r['options'] or '-'} | {r['machine']} | {r['preset']} | "
            f"{r['jobs']} | {len(r['stages'])} | {r['wall_s'] / 60:.1f} | {r['commit']} | "
            f"{r['date']} |"
        )
    for key, r in rows.items():
        first = min((s["start"] for s in r["stages"].values()), default=0.0)
        last = max((s["end"] for s in r["stages"].values()), default=0.0)
        lines += ["", f"## {key}", "", f"Wall-clock {r['wall_s']:.0f} s: {first:.0f} s before the "
                  f"first stage started, {r['wall_s'] - last:.0f} s after the last ended (the "
                  "study's tables and figures); stage seconds summed "
                  f"{sum(s['seconds'] for s in r['stages'].values()):.0f} s.", "",
                  "| stage kind | count | min [s] | median [s] | max [s] | sum [s] |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for k in r["kinds"]:
            lines.append(
                f"| {k['kind']} | {k['count']} | {k['min_s']:.1f} | {k['median_s']:.1f} | "
                f"{k['max_s']:.1f} | {k['sum_s']:.1f} |"
            )
        path = r.get("critical_path", [])
        if path:
            steps = ", ".join(
                f"{n} ({r['stages'][n]['start']:.0f}-{r['stages'][n]['end']:.0f} s)" for n in path
            )
            lines += ["", f"Critical path (each stage's need that ended last): {steps}."]
    return "\n".join(lines) + "\n"


def commit() -> str:
    got = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                         check=False, cwd=Path(__file__).resolve().parent)  # fmt: skip
    return got.stdout.strip() or "unknown"


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.keep is not None and args.keep.exists() and any(args.keep.iterdir()):
        sys.stderr.write(f"benchmarks.pipeline: --keep {args.keep} is not empty\n")
        return 2
    with tempfile.TemporaryDirectory(prefix="hjpursuit-pipeline-") as tmp:
        root = (args.keep or Path(tmp)).absolute()
        root.mkdir(parents=True, exist_ok=True)
        wall, stages, code = run_job(args, root)
        if code != 0:
            sys.stderr.write(f"benchmarks.pipeline: the main job exited with {code}\n")
            return code
        needs = stage_needs(root, args.out or root / "results")
    path = args.results / f"{NAME}.json"
    rows = json.loads(path.read_text()) if path.exists() else {}
    options = " ".join(args.job)
    key = cpu_class() + (f"; {options}" if options else "")
    rows[key] = {
        "cpu_class": cpu_class(),
        "options": options,
        "machine": machine(),
        "preset": args.preset,
        "jobs": args.jobs or "preset",
        "wall_s": wall,
        "stages": stages,
        "kinds": by_kind(stages),
        "critical_path": critical_path(stages, needs),
        "commit": commit(),
        "date": time.strftime("%Y-%m-%d"),
    }
    text = report(rows)
    write(NAME, rows, text, args.results)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
