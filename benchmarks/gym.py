"""Gymnasium vector env vs the world itself: steps per second at the same size, measured in one
run (issue 13's target: the vector env at least 80 % of the world).

    python -m benchmarks.gym [--envs 4096] [--seconds 1.0] [--repeats 5]

Both step the same world (random evader, no sensing, no privileged future, episodes from a
common start) with commands from one fixed pool of random actions; the vector env adds what a
Gymnasium learner pays for: numpy actions in, the observation vector, rewards and flags out,
the same-step resets and the final observations. The two alternate burst by burst, so a
change in the machine's load between them touches both; best burst reported, median beside
it, and the median of the ratios of paired bursts. Writes results/benchmarks/gym.md and
gym.json.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.report import RESULTS, machine, write
from learning.world.env import PursuitEvasionEnv, WorldConfig


def bursts(steps: dict, seconds: float, repeats: int, envs: int) -> dict[str, list[float]]:
    """Steps per second of each (step function, inference mode on?), in repeats rounds of
    one burst each."""
    rates = {k: [] for k in steps}
    for r in range(repeats + 1):  # the first round warms up
        for k, (step, guard) in steps.items():
            with torch.inference_mode(guard):
                n, start = 0, time.perf_counter()
                while time.perf_counter() - start < seconds:
                    for i in range(10):
                        step(i)
                    n += 10
                if r:
                    rates[k].append(n * envs / (time.perf_counter() - start))
    return rates


def main(argv=None) -> int:
    import gymnasium

    import learning.adapters.gymnasium as ga

    ap = argparse.ArgumentParser(prog="python -m benchmarks.gym")
    ap.add_argument("--envs", type=int, default=4096)
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, default=RESULTS, help="folder of gym.md / gym.json")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    n = args.envs
    g = np.random.default_rng(0)
    pool = g.uniform([0.0, -2.0], [3.0, 2.0], (16, n, 2)).astype(np.float32)
    tpool = torch.as_tensor(pool)

    world = PursuitEvasionEnv(WorldConfig(num_envs=n, future_steps=0), "random")
    world.reset()
    envs = gymnasium.make_vec(ga.ID, num_envs=n)
    envs.reset(seed=0)

    steps = {  # the world at its best, under one inference guard a burst
        "world": (lambda i: world.step(tpool[i % 16]), True),
        "vec": (lambda i: envs.step(pool[i % 16]), False),
    }
    rates = bursts(steps, args.seconds, args.repeats, n)
    w, v = rates["world"], rates["vec"]
    paired = statistics.median(b / a for a, b in zip(w, v, strict=True))
    rows = [
        {"case": "world (learning.world.env)", "best": max(w), "median": statistics.median(w)},
        {"case": f"gymnasium.make_vec('{ga.ID}')", "best": max(v), "median": statistics.median(v)},
    ]
    ratio = max(v) / max(w)
    command = " ".join(["python -m benchmarks.gym", *(argv if argv is not None else sys.argv[1:])])
    lines = [
        f"# Gymnasium vector env vs the world (`{command}`)",
        "",
        f"Machine: {machine()}; torch {torch.__version__}, 1 thread; {n} environments; best of "
        f"{args.repeats} bursts of about {args.seconds:g} s (median beside it).",
        "",
        "| case | steps/s (best) | steps/s (median) |",
        "|---|---|---|",
        *(f"| {r['case']} | {r['best']:.3g} | {r['median']:.3g} |" for r in rows),
        "",
        f"Vector env / world: **{ratio:.2f}** (target >= 0.80); median of the "
        f"{args.repeats} paired bursts' ratios: {paired:.2f}.",
    ]
    write(
        "gym",
        [*rows, {"ratio": ratio, "paired_median": paired, "envs": n}],
        "\n".join(lines) + "\n",
        args.out,
    )
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
