"""World speed: environment steps per second of the batched world (learning.env).

    python -m benchmarks.world [--envs 4096] [--seconds 1.0] [--repeats 3] [--no-game]

One env step = one environment advanced by dt; a batched step of N environments counts N.
The pursuer's commands come from a fixed pool of uniform random actions, so only the world
(and the evader) is timed; training starts are staggered so resets happen every step, as in
training. Each row is timed in `repeats` bursts of about `seconds` under torch.inference_mode;
the best burst is reported (the machine is shared) with the median beside it. Writes
results/benchmarks/world.md and world.json.

Targets (issue 3): >= 1e7 steps/s for the random evader without sensing; >= 2e6 for the game
evader with sensing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch

from benchmarks.report import machine, write
from learning.env import PursuitEvasionEnv, WorldConfig
from learning.sensing import SensingConfig


def measure(
    evader: str, sensing: bool, future: int, envs: int, seconds: float, repeats: int, **params
) -> dict:
    cfg = WorldConfig(num_envs=envs, future_steps=future, stagger_start=True)
    env = PursuitEvasionEnv(cfg, evader, sensing=SensingConfig() if sensing else None, **params)
    env.reset()
    g = torch.Generator().manual_seed(0)
    lo, hi = torch.tensor([0.0, -2.0]), torch.tensor([3.0, 2.0])
    actions = lo + (hi - lo) * torch.rand(16, envs, 2, generator=g)
    rates = []
    with torch.inference_mode():
        for i in range(10):  # warm-up
            env.step(actions[i % 16])
        for _ in range(repeats):
            steps, start = 0, time.perf_counter()
            while True:
                for i in range(10):
                    env.step(actions[i])
                steps += 10
                took = time.perf_counter() - start
                if took >= seconds:
                    break
            rates.append(steps * envs / took)
    best = max(rates)
    return {
        "evader": evader,
        "sensing": sensing,
        "future_steps": future,
        "envs": envs,
        "steps_per_s": round(best),
        "steps_per_s_median": round(statistics.median(rates)),
        "us_per_batched_step": round(envs / best * 1e6, 1),
        "torch_threads": torch.get_num_threads(),
        "load_average": round(os.getloadavg()[0], 2),
    }


def markdown(rows: list[dict], args) -> str:
    lines = [
        "# World speed (`python -m benchmarks.world`)",
        "",
        f"Machine: {machine()}; torch {torch.__version__}; load average at the start "
        f"{args.load[0]:.2f} (other jobs share the cores). {args.envs} environments; each row "
        f"is the best of {args.repeats} bursts of about {args.seconds:g} s (median beside it); "
        "pursuer commands from a fixed pool of random actions; staggered episode starts, so "
        "environments reset every step.",
        "",
        "| evader | sensing | privileged future | envs | steps/s (best) | steps/s (median) "
        "| us per batched step |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['evader']} | {'FOV + KF' if r['sensing'] else 'none'} | "
            f"{r['future_steps'] or 'off'} | {r['envs']} | {r['steps_per_s']:.3g} | "
            f"{r['steps_per_s_median']:.3g} | {r['us_per_batched_step']:g} |"
        )
    lines += [
        "",
        "Targets (issue 3): >= 1e7 steps/s for the random evader without sensing; >= 2e6 for the "
        "game evader with sensing. The game evader queries the value tube once per "
        "step (hjreach's GamePolicy, JAX); with a privileged future it "
        "also rolls its policy out 8 steps with the pursuer held still (8 more queries).",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.world")
    ap.add_argument("--envs", type=int, default=4096)
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-game", action="store_true", help="skip the game evader rows")
    ap.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (default 1: at 4096 envs every kernel is too "
        "small to split, and idle OpenMP workers only contend with other work)",
    )
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    args.load = os.getloadavg()
    plan = [
        ("random", False, 0),
        ("random", True, 0),
        ("random", False, 8),
        ("random", True, 8),
        ("dubins", True, 8),
    ]
    if not args.no_game:
        plan += [("game", False, 0), ("game", True, 0), ("game", True, 8)]
    rows = []
    for evader, sensing, future in plan:
        params = {"progress": False} if evader == "game" else {}
        row = measure(evader, sensing, future, args.envs, args.seconds, args.repeats, **params)
        print(
            f"{evader:8s} sensing={sensing!s:5s} future={future}: "
            f"{row['steps_per_s']:.3g} steps/s (median {row['steps_per_s_median']:.3g})"
        )
        rows.append(row)
    write("world", rows, markdown(rows, args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
