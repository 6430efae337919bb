"""What every pipeline study's CLI shares: its options, the preset they resolve to, the run
with its timing line, and the command.txt of its results folder."""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path

from core.atomic import write_text
from core.checks import ConfigError
from learning.cli import OneLineParser
from learning.variants import RUN_KINDS, VARIANTS, variant
from learning.world.overrides import run_overrides, world_overrides
from studies import pipeline
from studies.plan import Plan
from studies.presets import PIPELINE, pipeline_preset


def add_pipeline_arguments(ap, out: str) -> None:
    """The options every pipeline study takes."""
    ap.add_argument("--preset", default="default", help=f"one of {', '.join(PIPELINE)}")
    ap.add_argument("--seeds", help="comma-separated training seeds (default: the preset's)")
    ap.add_argument("--jobs", type=int, help="local worker processes (default: the preset's)")
    ap.add_argument("--scheduler", help="address of a Dask distributed scheduler")
    add_variant_arguments(ap, out)
    ap.add_argument("--cache", type=Path, default=Path("cache/studies"))


def add_variant_arguments(ap, out: str) -> None:
    """--variant, --world and --out, whose default follows the variant (resolve_variant)."""
    names = ", ".join(VARIANTS)
    ap.add_argument(
        "--variant",
        default="ideal",
        help=f"a world variant, one of {names} (learning.variants)",
    )
    ap.add_argument(
        "--world",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a WorldConfig field over the variant's, e.g. capture_radius=1.0 "
        "(VALUE read as JSON); repeatable",
    )
    ap.add_argument(
        "--run",
        action="append",
        default=[],
        metavar="KIND.FIELD=VALUE",
        help=f"a training config field over the variant's, KIND one of {', '.join(RUN_KINDS)}, "
        "e.g. student.loss_forward=rollout or student.net.lstm_hidden=64 (VALUE read as "
        "JSON); repeatable",
    )
    ap.add_argument(
        "--out",
        type=Path,
        help=f"results folder (default: {out}, or {out}-VARIANT in another world)",
    )
    ap.set_defaults(default_out=Path(out))  # fmt: skip


def resolve_variant(args) -> dict:
    """The variant of --variant and --world as plain data (Variant.data()); sets args.out to
    its default where --out was not given."""
    v = variant(args.variant, world_overrides(args.world), run_overrides(args.run, RUN_KINDS))
    if args.out is None:
        d = args.default_out
        args.out = d if v.name == "ideal" else d.with_name(f"{d.name}-{_slug(v.name)}")
    return v.data()


def resolve_preset(args) -> dict:
    """The preset of --preset, --seeds and --jobs, in the world of --variant and --world."""
    p = preset_of(args.preset, args.seeds, args.jobs)
    p["variant"] = resolve_variant(args)
    p["size"] = args.preset
    return p


def preset_of(name: str, seeds: str | None = None, jobs: int | None = None) -> dict:
    """A pipeline preset with the seeds (comma-separated) and jobs given, checked."""
    p = pipeline_preset(name)
    if seeds is not None:
        try:
            got = [int(s) for s in seeds.split(",") if s.strip()]
        except ValueError:
            raise ConfigError(f"--seeds {seeds!r} must be comma-separated integers") from None
        if not got or min(got) < 0 or len(set(got)) != len(got):
            raise ConfigError(f"--seeds {seeds!r} must list distinct seeds >= 0")
        p["seeds"] = got
    if jobs is not None:
        if jobs < 1:
            raise ConfigError(f"--jobs {jobs} must be >= 1")
        p["jobs"] = jobs
    return p


def _slug(name: str) -> str:
    """A folder name for a variant with --world overrides."""
    return "".join(c if c.isalnum() or c in "-_.=" else "_" for c in name.replace("+", "_"))


def run_pipeline(plan: Plan, args) -> dict:
    t0 = time.perf_counter()
    records = pipeline.run(plan.all(), args.cache, jobs=plan.p["jobs"], scheduler=args.scheduler)
    sys.stderr.write(f"pipeline: {len(records)} stages in {time.perf_counter() - t0:.1f} s\n")
    return records


def run_study(prog: str, doc: str, out: str, argv, build, add_arguments=None):
    """Parse the shared options (and the study's own: add_arguments(parser) -> the names it
    added, which reach build as plan.options), plan the study with build(plan) -> what it
    needs of the plan, and run the pipeline. Returns (args, argv, plan, built, records) with
    args.out made, or the exit code 2 after one line on stderr for bad input or a failed
    stage."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = OneLineParser(prog=prog, description=doc.split("\n\n")[0])
    add_pipeline_arguments(ap, out)
    own = add_arguments(ap) if add_arguments else ()
    args = ap.parse_args(argv)
    try:
        plan = Plan(resolve_preset(args), {k: getattr(args, k) for k in own})
        built = build(plan)
        records = run_pipeline(plan, args)
    except (ConfigError, pipeline.PipelineError) as e:
        sys.stderr.write(f"{prog}: error: {e}\n")
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    return args, argv, plan, built, records


def finish(out: Path, prog: str, argv, lines: list[str], name: str = "summary.md") -> int:
    """Write the lines to out/name and command.txt, print them; exit code 0."""
    text = "\n".join(lines)
    write_text(out / name, text)
    write_command(out, prog, argv)
    print(text)
    return 0


def write_command(out: Path, prog: str, argv) -> None:
    """command.txt: the exact command that made a results folder."""
    write_text(out / "command.txt", " ".join([prog, *map(shlex.quote, argv)]) + "\n")
