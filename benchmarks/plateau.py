"""Where the stopping rule would have stopped the training runs of a studies cache, and what
stopping there would have kept:

    python -m benchmarks.plateau CACHE [--patience 2 3 5] [--tolerance 0.05 0.2]
        [--name plateau] [--results results/benchmarks]

CACHE: a studies cache whose runs were trained with probes and without the rule (eval_every >
0, stop_patience = 0), e.g. the main job's with `--run student.eval_every=50`. Every teacher,
student and direct-PPO stage's curves.csv is replayed through
learning.training.stopping.Plateau, prefix by prefix, as the loop would have read it: for each
run and rule, the iteration it would have stopped at, the share of its iterations and of its
wall-clock that saves, and the probe there (capture rate, mean time-to-capture, score) against
the run's last probe. Writes NAME.md and NAME.json. Left out: the MARL evader (its probe
measures the pursuers it beats, not a pursuer's score), finetuning (its stage values hold no
world of their own to take the horizon from; the adaptation study reads its curves whole) and
runs trained with the rule on (they stopped already).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from benchmarks.report import RESULTS, cpu_class, write
from learning.training.curves import read_csv
from learning.training.stopping import Plateau, score
from learning.world.env import WorldConfig

KINDS = ("teacher", "student", "direct_ppo")


def _record(folder: Path) -> dict | None:
    """A finished stage's stage.json (the studies pipeline's record), else None; read as data,
    since benchmarks stand beside studies and import nothing of it."""
    try:
        rec = json.loads((folder / "stage.json").read_text())
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and isinstance(rec.get("config"), dict) else None


def runs(cache: Path) -> list[tuple[str, list[dict], float]]:
    """(label, curve rows, horizon [s]) of every finished training stage with probes."""
    out = []
    for kind in KINDS:
        for folder in sorted((cache / kind).glob("*")):
            record = _record(folder)  # None: not finished
            if folder.name.startswith(".") or record is None:
                continue
            values = record["config"].get("values", {})
            rows = read_csv(folder / "curves.csv")
            probed = any(math.isfinite(r.get("eval_capture_rate", math.nan)) for r in rows)
            if not probed or values.get("stop_patience"):
                continue
            who = " ".join(str(values[k]) for k in ("arch", "mode") if values.get(k))
            # the stage's key too: one cache may hold a run of the same name per world variant
            label = (f"{kind} {who} vs {values.get('evader') or 'game'} "
                     f"s{values.get('seed', 0)} ({folder.name[:6]})")  # fmt: skip
            world = WorldConfig(**values.get("world_overrides", {}))
            out.append((label.replace("  ", " "), rows, world.horizon_s))
    return out


def replay(rows: list[dict], horizon: float, rule: Plateau) -> dict:
    """The rule read over the run's rows as the loop reads them: the first row at which it
    stops (the last row where it never does) and that row's probe against the last probe."""
    probes = [r for r in rows if math.isfinite(score(r, horizon))]
    if not probes:
        raise ValueError("a run without probes (eval_every = 0) has nothing to stop on")
    stop = next(
        (r for i, r in enumerate(probes) if rule.reached(probes[: i + 1], horizon)), probes[-1]
    )
    last = probes[-1]
    return {
        "stop_iteration": int(stop["iteration"]),
        "iterations": int(rows[-1]["iteration"]),
        "iterations_saved": 1 - stop["iteration"] / rows[-1]["iteration"],
        "wall_saved": 1 - stop["wall_s"] / rows[-1]["wall_s"],
        "capture_at_stop": stop["eval_capture_rate"],
        "capture_last": last["eval_capture_rate"],
        "ttc_at_stop": stop["eval_mean_ttc"],
        "ttc_last": last["eval_mean_ttc"],
        "score_at_stop": score(stop, horizon),
        "score_last": score(last, horizon),
    }


def report(cache: Path, rules: list[Plateau], source: str = "") -> tuple[list[dict], str]:
    found = runs(cache)
    rows = [
        {"run": label, "patience": rule.patience, "tolerance": rule.tolerance,
         **replay(curve, horizon, rule)}
        for label, curve, horizon in found
        for rule in rules
    ]  # fmt: skip
    lines = [
        "# Where the stopping rule would stop each run",
        "",
        f"Command: `python -m benchmarks.plateau {cache}` (the runs trained with probes and "
        f"without the rule). CPU class: {cpu_class()}. The probe: greedy episodes on fixed ICs "
        "against the run's training evader; score = mean time-to-capture with a miss counted at "
        "the horizon (learning.training.stopping). Saved: the share of the run's iterations and "
        "of its wall-clock after the stop.",
        *(["", f"The cache: {source}"] if source else []),
        "",
        "| rule (patience, tolerance [s]) | runs | iterations saved (mean) | wall saved (mean) | "
        "score at stop - last [s] (mean, worst) | capture at stop - last (mean, worst) |",
        "|---|---|---|---|---|---|",
    ]
    for rule in rules:
        rs = [r for r in rows if (r["patience"], r["tolerance"]) == (rule.patience, rule.tolerance)]
        if not rs:
            continue
        ds = [r["score_at_stop"] - r["score_last"] for r in rs]
        dc = [r["capture_at_stop"] - r["capture_last"] for r in rs]
        lines.append(
            f"| {rule.patience}, {rule.tolerance:g} | {len(rs)} | "
            f"{sum(r['iterations_saved'] for r in rs) / len(rs):.0%} | "
            f"{sum(r['wall_saved'] for r in rs) / len(rs):.0%} | "
            f"{sum(ds) / len(ds):+.2f}, {max(ds):+.2f} | {sum(dc) / len(dc):+.3f}, {min(dc):+.3f} |"
        )
    lines += [
        "",
        "| run | rule | stops at / of | capture at stop (last) | mean t [s] at stop (last) |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['run']} | {r['patience']}, {r['tolerance']:g} | {r['stop_iteration']} / "
            f"{r['iterations']} | {r['capture_at_stop']:.3f} ({r['capture_last']:.3f}) | "
            f"{r['ttc_at_stop']:.2f} ({r['ttc_last']:.2f}) |"
        )
    return rows, "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.plateau", description=__doc__)
    ap.add_argument("cache", type=Path)
    ap.add_argument("--patience", type=int, nargs="+", default=[2, 3, 5])
    ap.add_argument("--tolerance", type=float, nargs="+", default=[0.05, 0.2])
    ap.add_argument("--name", default="plateau")
    ap.add_argument("--source", default="", help="how the cache was made (a command), printed")
    ap.add_argument("--results", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    if not args.cache.is_dir():
        ap.error(f"{args.cache} is not a studies cache folder")
    rules = [Plateau(p, t) for p in args.patience for t in args.tolerance]
    rows, text = report(args.cache, rules, args.source)
    if not rows:
        ap.error(f"no training run with probes under {args.cache} (train with eval_every > 0)")
    # strict JSON: a probe without captures has no mean time (None, not NaN)
    data = [{k: None if v != v else v for k, v in r.items()} for r in rows]
    write(args.name, data, text, args.results)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
