"""`python -m benchmarks.ppo_peers` (benchmarks.ppo_peers): every learner on every seed, the
diagnostic, their statistics and the report."""

from __future__ import annotations

import argparse
import json
import sys
import time
from importlib.metadata import version
from pathlib import Path

import torch

from benchmarks.ppo_peers import report
from benchmarks.ppo_peers.stats import summarise, summarise_at
from benchmarks.report import RESULTS, machine


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.ppo_peers")
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--eval-every", type=int, default=2)
    ap.add_argument("--ics", type=int, default=200)
    ap.add_argument("--target", type=float, default=0.9)
    ap.add_argument("--ablations", action="store_true", help="also the rsl_rl variants")
    ap.add_argument("--ablation-iterations", type=int, default=40)
    ap.add_argument("--variants", nargs="+", metavar="NAME",
                    help="with --ablations: only these rsl_rl variants")  # fmt: skip
    ap.add_argument("--diagnose", type=int, default=30, metavar="N",
                    help="grad-norm diagnostic over the first N iterations (0: off)")  # fmt: skip
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--runs", type=Path, default=Path("cache/benchmarks/ppo_peers"))
    ap.add_argument("--results", type=Path, default=RESULTS)
    ap.add_argument("--finding", type=Path, help="a Markdown file: the finding section")
    ap.add_argument("--confirmation", type=Path, metavar="JSON",
                    help="the ppo_peers.json of a run on further seeds, pooled in")  # fmt: skip
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the .md and .png from the .json (with --finding)")  # fmt: skip
    return ap


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.report_only:
        res = json.loads((args.results / "ppo_peers.json").read_text())
        return report.write(res, args)
    from benchmarks.ppo_peers import runs  # needs rsl-rl-lib: fails here without it

    try:
        extra = runs.ablations(args.variants) if args.ablations else []
    except ValueError as e:
        ap.error(f"--variants: {e}")
    t_all = time.perf_counter()
    all_runs = runs.run_all(args, extra, log)
    diag = runs.diagnose(args, args.seeds[0], args.diagnose) if args.diagnose else None
    cmd = "python -m benchmarks.ppo_peers " + " ".join(argv if argv is not None else sys.argv[1:])
    res = {
        "command": cmd.strip(),
        "machine": machine(),
        "torch": torch.__version__,
        "rsl_rl": version("rsl-rl-lib"),
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "target": args.target,
        "total_s": time.perf_counter() - t_all,
        "summary": summarise(all_runs, args.target),
        "ablation_summary": summarise_at(all_runs, args.target, args.ablation_iterations),
        "diagnostic": diag,
        "runs": all_runs,
    }
    report.write(res, args)
    log(json.dumps({k: {kk: v[kk] for kk in ("final_capture_mean", "steps_to_target_mean",
                                              "wall_s_to_target_mean")}
                    for k, v in res["summary"].items()}))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
