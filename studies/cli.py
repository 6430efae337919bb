"""What every pipeline study's CLI shares: its options, the preset they resolve to, the run
with its timing line, and the command.txt of its results folder."""

from __future__ import annotations

import os
import shlex
import sys
import time
from pathlib import Path

from evaders.checks import ConfigError
from learning.cli import OneLineParser
from studies import pipeline
from studies.plan import Plan
from studies.presets import PIPELINE, pipeline_preset


def add_pipeline_arguments(ap, out: str) -> None:
    """The options every pipeline study takes."""
    ap.add_argument("--preset", default="default", help=f"one of {', '.join(PIPELINE)}")
    ap.add_argument("--seeds", help="comma-separated training seeds (default: the preset's)")
    ap.add_argument("--jobs", type=int, help="local worker processes (default: the preset's)")
    ap.add_argument("--scheduler", help="address of a Dask distributed scheduler")
    ap.add_argument("--out", type=Path, default=Path(out))
    ap.add_argument("--cache", type=Path, default=Path("cache/studies"))


def resolve_preset(args) -> dict:
    p = pipeline_preset(args.preset)
    if args.seeds is not None:
        try:
            seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
        except ValueError:
            raise ConfigError(f"--seeds {args.seeds!r} must be comma-separated integers") from None
        if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
            raise ConfigError(f"--seeds {args.seeds!r} must list distinct seeds >= 0")
        p["seeds"] = seeds
    if args.jobs is not None:
        if args.jobs < 1:
            raise ConfigError(f"--jobs {args.jobs} must be >= 1")
        p["jobs"] = args.jobs
    return p


def run_pipeline(plan: Plan, args) -> dict:
    t0 = time.perf_counter()
    records = pipeline.run(plan.all(), args.cache, jobs=plan.p["jobs"], scheduler=args.scheduler)
    sys.stderr.write(f"pipeline: {len(records)} stages in {time.perf_counter() - t0:.1f} s\n")
    return records


def run_study(prog: str, doc: str, out: str, argv, build):
    """Parse the shared options, plan the study with build(plan) -> what it needs of the plan,
    and run the pipeline. Returns (args, argv, plan, built, records) with args.out made, or
    the exit code 2 after one line on stderr for bad input or a failed stage."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = OneLineParser(prog=prog, description=doc.split("\n\n")[0])
    add_pipeline_arguments(ap, out)
    args = ap.parse_args(argv)
    try:
        plan = Plan(resolve_preset(args))
        built = build(plan)
        records = run_pipeline(plan, args)
    except (ConfigError, pipeline.PipelineError) as e:
        sys.stderr.write(f"{prog}: error: {e}\n")
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    return args, argv, plan, built, records


def finish(out: Path, prog: str, argv, lines: list[str]) -> int:
    """Write summary.md (the lines) and command.txt, print the summary; exit code 0."""
    text = "\n".join(lines)
    tmp = out / f".summary.md.{os.getpid()}.tmp"
    tmp.write_text(text)
    os.replace(tmp, out / "summary.md")
    write_command(out, prog, argv)
    print(text)
    return 0


def write_command(out: Path, prog: str, argv) -> None:
    """command.txt: the exact command that made a results folder."""
    (out / "command.txt").write_text(" ".join([prog, *map(shlex.quote, argv)]) + "\n")
