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
is (--variant, --world, --run, --seeds), and is named in the row. --baseline SUMMARY: a
summary.csv of the same job made before (e.g. results/train_vs_test_matrix/summary.csv); the
row then says, cell by cell, where this run's capture rate and mean time-to-capture fall
against the baseline's 95 % intervals (a student against its training evader or the random
evader must be within or better; the other cells within).
"""

from __future__ import annotations

import argparse
import csv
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
    ap.add_argument("--baseline", type=Path, help="a summary.csv to hold this run's cells against")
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
    """A stage's row in the table: teacher/random/s0 -> "teacher vs random",
    student/partial-game/s2 -> "student partial-game", eval/... -> "eval"."""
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
        }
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


def _cells(path: Path) -> dict[tuple[str, str], dict]:
    with open(path, newline="") as f:
        return {(r["pursuer"], r["evader"]): r for r in csv.DictReader(f)}


def quality(new: Path, baseline: Path) -> list[dict]:
    """Per (pursuer, evader) cell of the baseline: where the new capture rate and mean time
    fall against its 95 % intervals: "within", "better" (a higher rate, a shorter time),
    "worse", or "n/a" (a mean time on one side only: no captures on the other). own: a
    student's training evader or the random evader (must not be worse)."""
    old, got = _cells(baseline), _cells(new)
    out = []
    for (p, e), b in old.items():
        if (p, e) not in got or p.startswith("oracle"):
            continue
        n = got[(p, e)]
        student = p.split("-", 1)[0] in ("full", "partial")
        row = {"pursuer": p, "evader": e, "own": student and (e == "random" or p.endswith("-" + e))}
        for stat, better in (("capture_rate", 1), ("mean_ttc", -1)):
            v, lo, hi = (float(n[stat]), float(b[stat + "_lo"]), float(b[stat + "_hi"]))
            row[stat] = v
            row[stat + "_base"] = (float(b[stat]), lo, hi)
            if not (v == v and lo == lo):  # nan: no captured episode on one side
                row[stat + "_where"] = "within" if v != v and lo != lo else "n/a"
            elif lo - 1e-12 <= v <= hi + 1e-12:
                row[stat + "_where"] = "within"
            else:
                row[stat + "_where"] = "better" if (v - (lo + hi) / 2) * better > 0 else "worse"
        out.append(row)
    return out


def quality_lines(cells: list[dict], baseline: str) -> list[str]:
    where = ("capture_rate_where", "mean_ttc_where")
    moved = [c for c in cells if any(c[w] != "within" for w in where)]
    bad = [c for c in cells if c["own"] and any(c[w] == "worse" for w in where)]
    lines = [
        "",
        f"Quality against `{baseline}` (95 % intervals): {len(cells) - len(moved)} of "
        f"{len(cells)} cells within on both capture rate and mean time; cells of a student "
        f"against its own or the random evader that are worse: {len(bad)}.",
    ]
    if moved:
        lines += [
            "",
            "| pursuer | evader | capture rate (baseline [95 %]) | mean t [s] (baseline [95 %]) |",
            "|---|---|---|---|",
        ]
        for c in moved:
            cr, tt = c["capture_rate_base"], c["mean_ttc_base"]
            lines.append(
                f"| {c['pursuer']} | {c['evader']}{' (own)' if c['own'] else ''} | "
                f"{c['capture_rate']:.3f}, {c['capture_rate_where']} ({cr[0]:.3f} [{cr[1]:.3f}, "
                f"{cr[2]:.3f}]) | {c['mean_ttc']:.2f}, {c['mean_ttc_where']} ({tt[0]:.2f} "
                f"[{tt[1]:.2f}, {tt[2]:.2f}]) |"
            )
    return lines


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
            waits = [
                f"{b} {r['stages'][b]['start'] - r['stages'][a]['end']:.0f} s"
                for a, b in zip(path, path[1:], strict=False)
                if r["stages"][b]["start"] - r["stages"][a]["end"] > 5
            ]
            lines += ["", f"Critical path (each stage's need that ended last): {steps}."]
            if waits:
                lines.append(
                    "Waiting for a free worker after their needs had ended (the job is bound "
                    f"by its workers there, not its graph): {', '.join(waits)}."
                )
        if r.get("quality"):
            lines += quality_lines(r["quality"], r["baseline"])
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
        out = args.out or root / "results"
        needs = stage_needs(root, out)
        cells = quality(out / "summary.csv", args.baseline) if args.baseline else []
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
        "baseline": str(args.baseline) if args.baseline else "",
        "quality": cells,
        "date": time.strftime("%Y-%m-%d"),
    }
    text = report(rows)
    write(NAME, rows, text, args.results)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
