"""The paper's claims C1-C7 measured in each world variant (learning.variants), to see
which assumption each conclusion rests on.

    python -m studies.claims [--variants ideal,blind,legged,release,paper]
        [--preset default|smoke|paper] [--seeds 0,1,2] [--jobs N] [--scheduler ADDR]
        [--out results/claims] [--cache cache/studies]

In each variant, the stages of the studies behind the claims, on the shared pipeline:
latent_ablation (C1, C2), distillation (C3, C4), adaptation (C5), train_vs_test_matrix (C6)
and direct_ppo (C7), five training seeds by default (each with its own MARL evader), and the
oracles. The measures are those studies' own; every verdict comes from one table of rules
(studies.verdicts). The variants run one after another on one cache, so what two variants
share (a teacher that does not sense, a tube a variant does not change) is trained once, and
an interrupted run resumes where it stopped.

Writes, per variant run, <variant>/data.nc (every per-seed number its claims are computed
from: studies.claim_data) and its command.txt; then, from the data of every variant under
--out (those run before included), claims.md (claim x variant: the headline measure, its 95 %
interval, the verdict and the world's ceiling; the rules; each study's wording), claims.nc,
claims.png and command.txt (each variant's command), and the claims table of ../README.md
between its marks.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from core.atomic import save_figure, write_text
from core.checks import ConfigError  # noqa: E402
from learning.cli import OneLineParser  # noqa: E402
from learning.eval.evaluate import write_netcdf  # noqa: E402
from learning.variants import OPEN_FIELD, variant  # noqa: E402
from studies import (  # noqa: E402
    adaptation,
    claim_data,
    direct_ppo,
    distillation,
    latent_ablation,
    pipeline,
    train_vs_test_matrix,
    verdicts,
)
from studies.cli import preset_of, write_command  # noqa: E402
from studies.plan import Plan  # noqa: E402
from studies.presets import PIPELINE  # noqa: E402
from studies.tables import Claim, fmt  # noqa: E402

PROG = "python -m studies.claims"
#: where the paper puts each headline measure (None: a sign or an ordering, no number)


#: the study behind each claim (its measures are that study's own), in the order claims.md
#: lists them
STUDY_OF = {"C1": "latent", "C2": "latent", "C3": "distillation", "C4": "distillation",
            "C5": "adaptation", "C6": "matrix", "C7": "direct_ppo"}  # fmt: skip
CLAIMS = tuple(STUDY_OF)


def studies_of(claims) -> tuple[str, ...]:
    """The studies that measure the claims (C1..C7), checked, in a fixed order."""
    claims = [c.strip().upper() for c in claims if c.strip()]
    bad = sorted(set(claims) - set(STUDY_OF))
    if not claims or bad:
        raise ConfigError(f"claims {', '.join(bad) or '(none)'}: name some of {', '.join(CLAIMS)}")
    wanted = {STUDY_OF[c] for c in claims}
    return tuple(dict.fromkeys(s for s in STUDY_OF.values() if s in wanted))


_BUILD = {
    "matrix": train_vs_test_matrix.build,
    "distillation": distillation.build,
    "adaptation": adaptation.build,
    "direct_ppo": direct_ppo.build,
    "latent": latent_ablation.build,
}


def plan_variant(preset: dict, name, studies=tuple(_BUILD)) -> tuple[list, dict]:
    """(the stages, what each study needs of them, and "oracles": the oracles' stage, which
    the ceilings read) of the claims of `studies` in one variant (a name, or a
    learning.variants Variant); preset: a pipeline preset (studies.cli.preset_of) with its
    name as "size"."""
    v = variant(name) if isinstance(name, str) else name
    plan = Plan(dict(preset, variant=v.data()))
    built = {s: _BUILD[s](plan) for s in _BUILD if s in studies}
    built["oracles"] = plan.oracles()
    return plan.all(), built


def to_dataset(found: dict[str, list[Claim]], ceil: dict[str, dict] | None = None) -> xr.Dataset:
    """dims (claim, variant): the headline estimate, its interval, the verdict and the
    ceiling (the best value the variant's world allows; NaN where none)."""
    variants = list(found)
    ids = list(dict.fromkeys(c.id for cs in found.values() for c in cs))
    by = {(v, c.id): c for v, cs in found.items() for c in cs}
    shape = (len(ids), len(variants))
    est, lo, hi, top = (np.full(shape, np.nan) for _ in range(4))
    verdict = np.full(shape, "", dtype=object)
    for i, cid in enumerate(ids):
        for j, v in enumerate(variants):
            if (c := by.get((v, cid))) is not None:
                est[i, j], lo[i, j], hi[i, j] = c.value
                verdict[i, j] = c.verdict
            top[i, j] = (ceil or {}).get(v, {}).get(cid, math.nan)
    measures = [next(c.measure for c in by.values() if c.id == cid) for cid in ids]
    of = [claim_data.CEILING_OF.get(claim_data.ceiling_key(c) or "", (None, "")) for c in ids]
    sides, bounds = [side or "" for side, _ in of], [meaning for _, meaning in of]
    dims = ("claim", "variant")
    return xr.Dataset(
        {
            "estimate": (dims, est),
            "low": (dims, lo, {"long_name": "95 % interval, low end"}),
            "high": (dims, hi, {"long_name": "95 % interval, high end"}),
            "verdict": (dims, verdict.astype(str), {"values": "yes | partly | no | -"}),
            "ceiling": (dims, top, {"long_name": "the best value the world allows"}),
            "measure": ("claim", np.asarray(measures, dtype=str)),
            "ceiling_meaning": ("claim", np.asarray(bounds, dtype=str)),
            "ceiling_side": (
                "claim",
                np.asarray(sides, dtype=str),
                {"values": "lower: none gets below it | upper: none above | none"},
            ),
        },
        coords={"claim": ids, "variant": variants},
    )


def _cell(r) -> str:
    if not r.verdict.item():
        return "n/a"
    value = (float(r.estimate), float(r.low), float(r.high))
    top = float(r.ceiling)
    return f"{fmt(value)} **{r.verdict.item()}**" + (
        f"; ceiling {top:.2f}" if math.isfinite(top) else ""
    )


#: the claims read off the latent ablation's probed runs, flagged where one had not plateaued
FROM_PROBED_RUNS = ("C1", "C2")


def unconverged(plateau: dict[str, dict[str, float]]) -> set[str]:
    """The variants with a probed run (claim_data.converged) that ended off its plateau on
    some seed."""
    return {v for v, runs in plateau.items() if any(f < 1 for f in runs.values())}


def table(ds: xr.Dataset, flagged=frozenset()) -> list[str]:
    """The claim x variant table: each cell the estimate, its interval, the verdict and the
    ceiling; a dagger where the claim comes from runs not all on a plateau (flagged
    variants)."""
    variants = list(ds.variant.values)
    lines = [
        "| claim | headline measure | ceiling: what bounds it | " + " | ".join(variants) + " |",
        "|---|---|---|" + "---|" * len(variants),
    ]
    for cid in ds.claim.values:
        row = ds.sel(claim=cid)
        probed = cid.startswith(FROM_PROBED_RUNS)
        cells = [_cell(row.sel(variant=v)) + (" †" if probed and v in flagged else "")
                 for v in variants]  # fmt: skip
        lines.append(f"| {cid} | {row.measure.item()} | {row.ceiling_meaning.item()} | "
                     + " | ".join(cells) + " |")  # fmt: skip
    return lines


#: where results/README.md holds the generated claims table (write_tables replaces it)
README_MARKS = ("<!-- claims table: written by python -m studies.claims -->",
                "<!-- end of the claims table -->")  # fmt: skip


def update_readme(path: Path, ds: xr.Dataset, head: list[str], flagged=frozenset()) -> bool:
    """Replace the block between README_MARKS in `path` (a results README) with the table;
    False where the file or its marks are missing."""
    if not path.exists():
        return False
    text = path.read_text()
    start, end = README_MARKS
    if start not in text or end not in text:
        return False
    before, rest = text.split(start, 1)
    after = rest.split(end, 1)[1]
    block = "\n".join([start, *head, "", *table(ds, flagged), end])
    write_text(path, before + block + after)
    return True


def markdown(ds: xr.Dataset, found: dict[str, list[Claim]], head: list[str],
             trained: dict | None = None, plateau: dict | None = None,
             optimal: dict | None = None) -> str:  # fmt: skip
    if trained:
        head = [
            *head,
            "",
            "Training quality, capture rate against the random evader (asked: "
            + " and ".join(f"{k} >= {v:.0%}" for k, v in claim_data.QUALITY.items())
            + "); and the latent ablation's runs whose probe ended on a plateau (patience 2, "
            "tolerance 0.05 s: learning.training.stopping), the fraction of seeds:",
            "",
            "| variant | " + " | ".join(claim_data.QUALITY) + " | on a plateau | optimal play, "
            "mean time to capture [s] |",
            "|---|" + "---|" * (len(claim_data.QUALITY) + 2),
            *(
                f"| {v} | "
                + " | ".join(
                    f"{q[k]:.3f}" + ("" if q[k] >= claim_data.QUALITY[k] else " (below)")
                    for k in claim_data.QUALITY
                )
                + " | "
                + ", ".join(
                    f"{r.split('/')[1]} {f:.1f}" for r, f in (plateau or {}).get(v, {}).items()
                )
                + " | "
                + ", ".join(f"{k} {t:.2f}" for k, t in (optimal or {}).get(v, {}).items())
                + " |"
                for v, q in trained.items()
            ),
        ]
    flagged = unconverged(plateau or {})
    lines = [*head, "", *table(ds, flagged)]
    if flagged:
        lines += ["", "† computed from probed runs not all on a plateau at the end (the "
                  "training-quality table gives the fraction per run): more training could "
                  "move it."]  # fmt: skip
    lines += ["", "## The verdict rules (studies.verdicts)", "", *verdicts.table()]
    lines += ["", "## As each study words them", ""]
    for v, cs in found.items():
        lines += [f"### {v}", "", "| claim | paper | measured | holds |", "|---|---|---|---|"]
        lines += [c.row() for c in cs] + [""]
    return "\n".join(lines)


def plot(ds: xr.Dataset, path: Path) -> None:
    """One panel per claim: its headline measure with its interval in each variant, the
    world's ceiling (grey bar) and the paper's value where it gives one."""
    ids = list(ds.claim.values)
    cols = min(4, len(ids))
    rows = math.ceil(len(ids) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.9 * rows), squeeze=False,
                             constrained_layout=True)  # fmt: skip
    colours = {"yes": "tab:green", "partly": "tab:orange", "no": "tab:red", "-": "tab:gray"}
    x = np.arange(ds.sizes["variant"])
    for ax, cid in zip(axes.flat, ids, strict=False):
        r = ds.sel(claim=cid)
        est, lo, hi = r.estimate.values, r.low.values, r.high.values
        with np.errstate(invalid="ignore"):  # an infinite estimate (a gain from zero)
            err = np.vstack([est - np.where(np.isfinite(lo), lo, est),
                             np.where(np.isfinite(hi), hi, est) - est])  # fmt: skip
        for j, v in enumerate(r.verdict.values):
            ax.errorbar(x[j], est[j], yerr=err[:, j : j + 1], fmt="o", capsize=4,
                        color=colours.get(v, "tab:gray"))  # fmt: skip
        top = r.ceiling.values
        if np.isfinite(top).any():
            ax.scatter(x, top, marker="_", s=400, color="0.45", label="ceiling", zorder=1)
        rule = verdicts.rule_of(cid)
        ax.axhline(rule.null, color="0.6", lw=0.6)
        if rule.size is not None:
            ax.axhline(rule.size, color="k", ls="--", lw=0.8,
                       label="paper" if rule.source == "paper" else "size (ours)")  # fmt: skip
        if rule.size is not None or np.isfinite(top).any():
            ax.legend(fontsize=7)
        ax.set_xticks(x, list(ds.variant.values), fontsize=8)
        ax.set_title(cid, fontsize=9)
        ax.set_ylabel(r.measure.item(), fontsize=7, wrap=True)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(ids) :]:
        ax.set_visible(False)
    fig.suptitle("Claims by world variant (green: holds, orange: partly, red: no; grey bar: "
                 "the world's ceiling)", fontsize=10)  # fmt: skip
    save_figure(fig, path, dpi=120)
    plt.close(fig)


DATA_FILE = "data.nc"
CURVES_FILE = "curves.png"
ARCH_COLOURS = {"reactive": "tab:gray", "lookback": "tab:blue", "lookahead-teacher": "tab:orange",
                "lookahead": "tab:red"}  # fmt: skip


def plot_curves(data: xr.Dataset, path: Path) -> None:
    """The training curves the claims read, every seed: C1's probe capture and reward against
    env steps (the lookahead: its student's DAgger, counted on from its teacher's end), and C5's
    captures per minute against the robot-minutes of data finetuned on."""
    if "run" not in data.coords:
        return
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True)
    seeds = [int(s) for s in data.seed.values]
    level = float(data.attrs.get("capture_level", math.nan))
    for run in map(str, data.run.values):
        kind, label = run.split("/", 1)
        for k, s in enumerate(seeds):
            rows = claim_data.history(data, run, s)
            steps = np.array([r["env_steps"] for r in rows])
            name = label if k == 0 else None
            if kind == "latent":
                colour = ARCH_COLOURS.get(label)
                cap = np.array([r["eval_capture_rate"] for r in rows])
                ok = np.isfinite(cap)
                axes[0].plot(steps[ok], cap[ok], color=colour, alpha=0.6, lw=1, label=name)
                rew = np.array([r["reward"] for r in rows])
                ok = np.isfinite(rew)
                axes[1].plot(steps[ok], rew[ok], color=colour, alpha=0.6, lw=1, label=name)
            elif kind == "finetune":
                horizon = float(data.attrs.get("horizon_s", 20.0))
                cpm = np.array([adaptation.frequency(r, horizon) for r in rows])
                minutes = np.array([r["data_minutes"] for r in rows])
                ok = np.isfinite(cpm) & np.isfinite(minutes)
                axes[2].plot(minutes[ok], cpm[ok], marker="o", ms=2, alpha=0.6, lw=1,
                             color=adaptation.COLOURS.get(label),
                             label=f"pi_{label}" if name else None)  # fmt: skip
    if math.isfinite(level):
        axes[0].axhline(level, color="k", ls="--", lw=0.8)
    axes[0].set(xlabel="env steps", ylabel="probe capture rate vs dubins",
                title="C1: capture against training")  # fmt: skip
    axes[1].set(xlabel="env steps", ylabel="training reward", title="C1: reward against training")
    axes[2].set(xlabel="robot-minutes of finetuning data", ylabel="captures / min vs dubins",
                xscale="symlog", title="C5: finetuning (the preset's runs)")  # fmt: skip
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{data.attrs.get('variant', '')}: training curves, every seed", fontsize=10)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def run_variant(name: str, preset: dict, args) -> xr.Dataset:
    """Run one variant's stages and return its claims data (claim_data.gather), with how
    long the pipeline took."""
    stages, built = plan_variant(preset, name)
    t0, say = time.perf_counter(), pipeline.StartedCounter()
    records = pipeline.run(stages, args.cache, jobs=preset["jobs"], scheduler=args.scheduler,
                           say=say)  # fmt: skip
    seconds = time.perf_counter() - t0
    sys.stderr.write(f"claims: {name}: {len(records)} stages in {seconds:.1f} s\n")
    data = claim_data.gather(records, built, preset["seeds"])
    data.attrs.update(variant=name, preset=args.preset, pipeline_s=seconds,
                      stages_run=say.started, stages=len(records),
                      stage_keys=" ".join(f"{n}={Path(r['folder']).name}"
                                          for n, r in sorted(records.items())))  # fmt: skip
    return data


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", default=",".join(OPEN_FIELD),
                    help=f"comma-separated, of {', '.join(OPEN_FIELD)}")  # fmt: skip
    ap.add_argument("--preset", default="default", help=f"one of {', '.join(PIPELINE)}")
    ap.add_argument(
        "--seeds",
        help="comma-separated training seeds (default: the preset's "
        "claim_seeds, five outside smoke)",
    )
    ap.add_argument("--jobs", type=int, help="local worker processes (default: the preset's)")
    ap.add_argument("--scheduler", help="address of a Dask distributed scheduler")
    ap.add_argument("--out", type=Path, default=Path("results/claims"))
    ap.add_argument("--cache", type=Path, default=Path("cache/studies"))
    args = ap.parse_args(argv)
    out = args.out
    try:
        names = [v.strip() for v in args.variants.split(",") if v.strip()]
        if not names or len(set(names)) != len(names):
            raise ConfigError(f"--variants {args.variants!r} must name distinct variants")
        for name in names:
            variant(name)  # every name is checked before anything trains
            if name not in OPEN_FIELD:
                raise ConfigError(
                    f"--variants: the claims are measured in the open field ("
                    f"{', '.join(OPEN_FIELD)}); {name!r} has obstacles, where no game is solved "
                    "in the relative frame (python -m studies.obstacles plays it)"
                )
        preset = dict(preset_of(args.preset, args.seeds, args.jobs), size=args.preset)
        if args.seeds is None:
            preset["seeds"] = preset["claim_seeds"]
        for name in names:
            data = run_variant(name, preset, args)
            write_netcdf(data, out / name / DATA_FILE)
            plot_curves(data, out / name / CURVES_FILE)
            write_text(
                out / name / "README.md",
                f"# Claims data of the `{name}` variant\n\n{claim_data.__doc__}",
            )
            write_command(out / name, PROG, _one_variant(argv, name))
    except (ConfigError, pipeline.PipelineError) as e:
        sys.stderr.write(f"{PROG}: error: {e}\n")
        return 2
    return write_tables(out, argv)


def _one_variant(argv: list[str], name: str) -> list[str]:
    """argv with --variants naming this variant alone: the command that makes its data."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--variants":
            skip = True
        elif not a.startswith("--variants="):
            out.append(a)
    return ["--variants", name, *out]


def load_variants(out: Path) -> dict[str, xr.Dataset]:
    """The claims data of every variant under out (out/<variant>/data.nc), in OPEN_FIELD order."""
    found = {}
    for name in OPEN_FIELD:
        if (out / name / DATA_FILE).exists():
            found[name] = xr.load_dataset(out / name / DATA_FILE, engine="h5netcdf")
    return found


def write_tables(out: Path, argv: list[str]) -> int:
    """claims.md, claims.nc and claims.png from every variant's data under out: the claims
    computed from the data alone."""
    data = load_variants(out)
    found = {v: claim_data.claims_of(d) for v, d in data.items()}
    ceil = {v: claim_data.ceilings(d, [c.id for c in found[v]]) for v, d in data.items()}
    trained = {
        v: claim_data.quality(d) for v, d in data.items() if "distillation" in d.attrs["studies"]
    }
    plateau = {v: claim_data.converged(d) for v, d in data.items()}
    ds = to_dataset(found, ceil)
    ds.attrs.update({f"{v}_seeds": str(claim_data.seeds_of(d)) for v, d in data.items()})
    write_netcdf(ds, out / "claims.nc")
    plot(ds, out / "claims.png")
    head = [
        "# The paper's claims in each world variant",
        "",
        "Each cell: the claim's headline measure, its 95 % interval (over seeds, and ICs "
        "where the measure has them: a two-level bootstrap), the verdict by the rules below "
        "(studies.verdicts), and the ceiling: the best value of the measure the variant's world "
        "allows (HJI and clairvoyant oracles on the same ICs), where one exists. Every cell is "
        "computed from the variant's committed data alone (`<variant>/data.nc`, "
        "studies.claim_data). Variants (learning.variants):",
        "",
        *(
            f"- `{n}` (preset `{d.attrs['preset']}`, seeds {claim_data.seeds_of(d)}; the run that "
            f"wrote it: {float(d.attrs['pipeline_s']) / 60:.1f} min, "
            f"{d.attrs.get('stages_run', '?')} of {d.attrs.get('stages', '?')} stages run, the "
            f"rest cached): {OPEN_FIELD[n].why}."
            for n, d in data.items()
        ),
        *(
            [f"- not yet run with these rules: {', '.join(v for v in OPEN_FIELD if v not in data)} "
             f"(`{PROG} --variants NAME`)"]
            if len(data) < len(OPEN_FIELD)
            else []
        ),
    ]  # fmt: skip
    optimal = {v: claim_data.optimal_play(d) for v, d in data.items()}
    md = markdown(ds, found, head, trained, plateau, optimal)
    write_text(out / "claims.md", md + "\n")
    seeds = {str(claim_data.seeds_of(d)) for d in data.values()}
    readme = out.parent / "README.md"
    wrote = update_readme(readme, ds, [
        f"From `{out.name}/claims.nc` (seeds {', '.join(sorted(seeds))}; the verdict rules, "
        f"the intervals and every study's wording in `{out.name}/claims.md`). Each cell: "
        "estimate [95 % interval] **verdict**; ceiling: the best the world allows; †: from "
        "probed runs not all on a plateau."], unconverged(plateau))  # fmt: skip
    if readme.exists() and not wrote:
        sys.stderr.write(f"claims: {readme} has no claims-table marks; its table is unchanged\n")
    # the commands that made the data the tables read, one per variant
    made = [(out / v / "command.txt").read_text().strip() for v in data]
    write_text(out / "command.txt", "\n".join(dict.fromkeys(made)) + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
