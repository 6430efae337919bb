"""World speed: environment steps per second of the batched world (learning.world.env).

    python -m benchmarks.world [--envs 4096] [--seconds 1.0] [--repeats 3] [--no-game]

One env step = one environment advanced by dt; a batched step of N environments counts N.
The pursuer's commands come from a fixed pool of uniform random actions, so only the world
(and the evader) is timed; training starts are staggered so resets happen every step, as in
training. Each row is timed in `repeats` bursts of about `seconds` under torch.inference_mode;
the best burst is reported (the machine is shared) with the median beside it. Writes
results/benchmarks/world.md and world.json.

The game evader's rows run with GamePolicy's fused backend and, as the reference measured in
the same run, its JAX backend; their ratio is printed. Random pursuer commands let many evaders
leave the value grid, where the game evader flees radially without reading the tube, so each
game row reports the share of evader states on the grid, and one more row chases with pure
pursuit (its commands computed in the loop), which keeps most evaders on it.

Targets (issue 3): >= 1e7 steps/s for the random evader without sensing; >= 2e6 for the game
evader with sensing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import torch

from benchmarks.report import machine, write
from core.value_tube import in_grid
from learning import agents
from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.sensing import SensingConfig


def measure(
    evader: str,
    sensing: bool,
    future: int,
    envs: int,
    seconds: float,
    repeats: int,
    pursuer: str = "random",
    obstacles=None,
    **params,
) -> dict:
    cfg = WorldConfig(num_envs=envs, future_steps=future, stagger_start=True, obstacles=obstacles)
    env = PursuitEvasionEnv(cfg, evader, sensing=SensingConfig() if sensing else None, **params)
    obs = env.reset()
    if pursuer == "random":
        g = torch.Generator().manual_seed(0)
        lo, hi = torch.tensor([0.0, -2.0]), torch.tensor([3.0, 2.0])
        pool = lo + (hi - lo) * torch.rand(16, envs, 2, generator=g)

        def act(i, obs):
            return pool[i % 16]
    else:
        chaser = agents.make(pursuer)
        chaser.bind(cfg)

        def act(i, obs):
            return chaser.act(obs)

    rates, on_grid = [], []
    extent = getattr(env.evader, "solve_config", None)
    with torch.inference_mode():
        for i in range(10):  # warm-up
            obs, *_ = env.step(act(i, obs))
        for _ in range(repeats):
            steps, start = 0, time.perf_counter()
            while True:
                for i in range(10):
                    obs, *_ = env.step(act(i, obs))
                steps += 10
                took = time.perf_counter() - start
                if took >= seconds:
                    break
            rates.append(steps * envs / took)
            if extent is not None:  # outside the timing
                on_grid.append(float(in_grid(env.rel, extent.extent).float().mean()))
    best = max(rates)
    return {
        "evader": evader,
        "backend": extent.backend if extent is not None else "",
        "pursuer": pursuer,
        "on_grid": round(statistics.mean(on_grid), 3) if on_grid else None,
        "sensing": sensing,
        "future_steps": future,
        "envs": envs,
        "steps_per_s": round(best),
        "steps_per_s_median": round(statistics.median(rates)),
        "us_per_batched_step": round(envs / best * 1e6, 1),
        "obstacles": _obstacle_label(cfg.obstacles),
        "torch_threads": torch.get_num_threads(),
        "load_average": round(os.getloadavg()[0], 2),
    }


PURSUER_LABEL = {"random": "random commands"}
#: the obstacle rows (WorldConfig.obstacles, whether the random evader steers clear of them),
#: each against the open world with sensing; the row that does not steer is the world's own
#: cost (the target's), the others add the evader's (evaders.steer, its default)
OBSTACLE_ROWS = (
    (None, True),
    ({"layout": "random"}, False),
    ({"layout": "random"}, True),
    ({"layout": "random", "occlusion": False}, True),
    ({"layout": "random", "density": 0.2}, True),
    ({"layout": "pillars"}, True),
    ({"layout": "room"}, True),
)


def _obstacle_label(cfg) -> str:
    if cfg is None:
        return "none"
    if cfg.layout != "random":
        return cfg.layout
    sight = "occlusion" if cfg.occlusion else "no occlusion"
    return f"random {cfg.circles}+{cfg.boxes}, density {cfg.density:g}, {sight}"


def obstacle_markdown(rows: list[dict], args) -> str:
    lines = [
        f"# World speed among obstacles (`{args.command}`)",
        "",
        f"Machine: {machine()}; torch {torch.__version__}; load average at the start "
        f"{args.load[0]:.2f}. {args.envs} environments, the random evader, FOV sensing and the "
        f"Kalman filter, no privileged future; best of {args.repeats} bursts of about "
        f"{args.seconds:g} s, the rows interleaved burst by burst. Obstacles block both "
        "agents' motion (each step's chord is cut where it first enters one) and, with "
        "occlusion, the camera's line of sight (learning.world.obstacles).",
        "",
        "| obstacles | steps/s (best) | steps/s (median) | us per batched step | vs open field |",
        "|---|---|---|---|---|",
    ]
    open_rate = rows[0]["steps_per_s"]
    for r in rows:
        lines.append(
            f"| {r['obstacles']} | {r['steps_per_s']:.3g} | {r['steps_per_s_median']:.3g} | "
            f"{r['us_per_batched_step']:g} | {r['steps_per_s'] / open_rate:.2f} |"
        )
    lines += ["", "Target (issue 27): with 8 obstacles and occlusion at least 1/3 of the open "
              "field's rate with sensing (the world's own cost: the row whose evader does not "
              "steer; steering clear costs the evader one ray a step, and ten where it is "
              "blocked).", ""]  # fmt: skip
    return "\n".join(lines)


def markdown(rows: list[dict], args) -> str:
    lines = [
        f"# World speed (`{args.command}`)",
        "",
        f"Machine: {machine()}; torch {torch.__version__}; load average at the start "
        f"{args.load[0]:.2f} (other jobs share the cores). {args.envs} environments; each row "
        f"is the best of {args.repeats} bursts of about {args.seconds:g} s (median beside it); "
        "pursuer commands from a fixed pool of random actions (except the pure-pursuit rows); "
        "staggered episode starts, so "
        "environments reset every step.",
        "",
        "| evader | policy backend | pursuer | evader states on the grid | sensing "
        "| privileged future | envs | steps/s (best) | steps/s (median) | us per batched step "
        "| vs the JAX backend |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        grid = f"{100 * r['on_grid']:.0f} %" if r["on_grid"] is not None else ""
        ratio = f"{r['speedup_vs_jax']:.2f}x" if r.get("speedup_vs_jax") else ""
        lines.append(
            f"| {r['evader']} | {r['backend']} | {PURSUER_LABEL.get(r['pursuer'], r['pursuer'])} "
            f"| {grid} | "
            f"{'FOV + KF' if r['sensing'] else 'none'} | "
            f"{r['future_steps'] or 'off'} | {r['envs']} | {r['steps_per_s']:.3g} | "
            f"{r['steps_per_s_median']:.3g} | {r['us_per_batched_step']:g} | {ratio} |"
        )
    lines += [
        "",
        "Targets (issue 3): >= 1e7 steps/s for the random evader without sensing; >= 2e6 for the "
        "game evader with sensing (the rows with random pursuer commands). The game evader "
        "queries the value tube once per step (hjreach's GamePolicy; `fused` is its numba "
        "kernel, `jax` the reference); off the grid it flees radially without a lookup. With a "
        "privileged future it also rolls its policy out 8 steps with the pursuer held still "
        "(8 more queries). The last column divides each fused row's best rate by the JAX row "
        "of the same setting, measured in the same run.",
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
        "--obstacles",
        action="store_true",
        help="only the obstacle rows against the open field (world_obstacles.md)",
    )
    ap.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (default 1: at 4096 envs every kernel is too "
        "small to split, and idle OpenMP workers only contend with other work)",
    )
    args = ap.parse_args(argv)
    args.command = " ".join(
        ["python -m benchmarks.world", *(sys.argv[1:] if argv is None else argv)]
    )
    torch.set_num_threads(args.threads)
    args.load = os.getloadavg()
    if args.obstacles:
        # rows interleaved burst by burst, best of each: the ratios are of one machine state
        # (this host's rate drifts by up to 2x over minutes)
        best: list[dict | None] = [None] * len(OBSTACLE_ROWS)
        rates: list[list] = [[] for _ in OBSTACLE_ROWS]
        for _ in range(args.repeats):
            for i, (obstacles, steer) in enumerate(OBSTACLE_ROWS):
                row = measure("random", True, 0, args.envs, args.seconds, 1, obstacles=obstacles,
                              steer=steer)  # fmt: skip
                if obstacles is not None:
                    row["obstacles"] += ", evader steering" if steer else ", evader not steering"
                rates[i].append(row["steps_per_s"])
                if best[i] is None or row["steps_per_s"] > best[i]["steps_per_s"]:
                    best[i] = row
        rows = best
        for row, seen in zip(rows, rates, strict=True):
            row["steps_per_s_median"] = round(statistics.median(seen))
            ratio = row["steps_per_s"] / rows[0]["steps_per_s"]
            print(f"{row['obstacles']}: {row['steps_per_s']:.3g} steps/s ({ratio:.2f} of open)")
        write("world_obstacles", rows, obstacle_markdown(rows, args))
        return 0
    plan = [
        ("random", False, 0),
        ("random", True, 0),
        ("random", False, 8),
        ("random", True, 8),
        ("dubins", True, 8),
    ]
    plan = [(*p, "random", None) for p in plan]
    if not args.no_game:
        for backend in ("fused", "jax"):
            plan += [
                ("game", False, 0, "random", backend),
                ("game", True, 0, "random", backend),
                ("game", True, 0, "pure-pursuit", backend),
                ("game", True, 8, "random", backend),
            ]
    rows = []
    for evader, sensing, future, pursuer, backend in plan:
        params = {"progress": False, "backend": backend} if evader == "game" else {}
        row = measure(
            evader, sensing, future, args.envs, args.seconds, args.repeats, pursuer, **params
        )
        print(
            f"{evader:8s} {backend or '':5s} pursuer={pursuer:12s} sensing={sensing!s:5s} "
            f"future={future}: {row['steps_per_s']:.3g} steps/s "
            f"(median {row['steps_per_s_median']:.3g})"
        )
        rows.append(row)
    setting = ("sensing", "future_steps", "pursuer")
    jax_rate = {
        tuple(r[k] for k in setting): r["steps_per_s"] for r in rows if r["backend"] == "jax"
    }
    for r in rows:
        ref = jax_rate.get(tuple(r[k] for k in setting)) if r["backend"] == "fused" else None
        if ref:
            r["speedup_vs_jax"] = round(r["steps_per_s"] / ref, 3)
            print(
                f"fused / jax, {', '.join(f'{k}={r[k]}' for k in setting)}: "
                f"{r['speedup_vs_jax']:.2f}x"
            )
    write("world", rows, markdown(rows, args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
