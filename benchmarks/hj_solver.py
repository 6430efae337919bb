"""hjreach against hj_reachability 0.7.0 on the same games, grids and numerics, in one run.

python -m benchmarks.hj_solver [--horizon 20] [--shape 51,51,36] [--quick]

1. The relative-unicycle game at every accuracy level (global Lax-Friedrichs, tube mode):
   wall-clock of both solvers (compilation excluded for both), ns per grid point per step,
   speedup and value agreement.
2. The 101x101x64 game over [-15, 15]^2, 20 s, very_high: our wall-clock (the reference takes
   about 31 minutes here, so it is only run with --large-reference).
3. Accuracy per second on the holonomic game's exact tube: the reference's very_high error and
   time, and the cheapest of our configurations that reaches that error.
With --reach-avoid, only: the relative-unicycle game with a keep-out half-ring
(hjreach.systems.relative_unicycle.keep_out_ring), reach-avoid against plain in one run, both
solvers (the reference through its value postprocessor), at every accuracy level.
Writes results/benchmarks/hj_solver.md and .json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import jax
import numpy as np

import hjreach
from benchmarks import report
from benchmarks.hj_reference import reference_solve
from hjreach.schemes import get_scheme
from hjreach.solver import compiled_advance, make_rate, storage_order


def _best_of(fn, repeats):
    best, out = math.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def flops_per_point_stage(game, grid, settings) -> float:
    rate = jax.jit(make_rate(game, grid, settings))
    spec = jax.ShapeDtypeStruct(grid.permuted(storage_order(grid)).shape, np.float32)
    cost = rate.lower(spec).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost.get("flops", float("nan"))) / grid.size


def peak_gflops() -> tuple[float, str]:
    """cores x 2 FMA units x fp32 lanes x 2 flops x clock, from /proc/cpuinfo: 16 lanes with
    AVX-512, else 8, but 4 on AMD's Zen 1 (family 23, model < 0x30), whose FMA units are 128
    bits wide and split each 256-bit instruction in two."""
    info = report.cpu_info()
    mhz, lanes = float(info.get("cpu MHz", 0.0)), 8
    if "avx512f" in info.get("flags", "").split():
        lanes = 16
    elif info.get("vendor_id") == "AuthenticAMD" and info.get("cpu family") == "23":
        lanes = 4 if int(info.get("model", "0")) < 0x30 else 8
    cores = os.cpu_count() or 1
    peak = cores * 2 * lanes * 2 * mhz / 1e3
    return peak, f"{cores} cores x 2 FMA x {lanes} lanes x 2 flop x {mhz:.0f} MHz"


def timed_solve(game, grid, horizon, settings, repeats, avoid=None) -> tuple[float, object, int]:
    """(best seconds, solution, steps) of a solve over [0, horizon], compilation excluded."""
    if avoid is None:
        compiled_advance(game, grid, settings)  # compile outside the timing
    hjreach.solve(game, grid, [0.0, 0.05], settings=settings, progress=False, avoid=avoid)
    seconds, sol = _best_of(
        lambda: hjreach.solve(
            game, grid, [0.0, horizon], settings=settings, progress=False, avoid=avoid
        ),
        repeats,
    )
    return seconds, sol, int(sol["steps"].values.sum())


def timed_rows(case, game_cls, shape, extent, horizon, accuracies, repeats):
    """Our timed solve on game_cls's default grid at each accuracy: (game, grid, settings,
    solution, seconds, row), the row with the fields every case reports."""
    game = game_cls()
    grid = game_cls.default_grid(shape, extent)
    for acc in accuracies:
        settings = hjreach.SolverSettings.with_accuracy(acc)
        ours_s, sol, steps = timed_solve(game, grid, horizon, settings, repeats)
        row = {
            **_stamp(),
            "case": case,
            "accuracy": acc,
            "grid": "x".join(map(str, shape)),
            "extent_m": extent,
            "horizon": horizon,
            "steps": steps,
            "ours_s": round(ours_s, 3),
            "ours_ns_per_point_step": round(ours_s / steps / grid.size * 1e9, 2),
        }
        yield game, grid, settings, sol, ours_s, row


def timed_reference(game, grid, horizon, accuracy, ours_s, steps, repeats, avoid=None):
    """The reference's last values over [0, horizon], compilation excluded, and its timing
    fields beside ours."""
    reference_solve(game, grid, [0.0, 0.05], accuracy, avoid=avoid)  # compile (same shapes)
    ref_s, ref = _best_of(
        lambda: reference_solve(game, grid, [0.0, horizon], accuracy, avoid=avoid), repeats
    )
    return ref[-1], {
        "reference_s": round(ref_s, 3),
        "reference_ns_per_point_step": round(ref_s / steps / grid.size * 1e9, 2),
        "speedup": round(ref_s / ours_s, 2),
    }


def unicycle_rows(shape, extent, horizon, accuracies, repeats, with_reference=True, ref_repeats=1):
    rows = []
    cases = timed_rows("relative_unicycle", hjreach.RelativeUnicycleGame, shape, extent, horizon,
                       accuracies, repeats)  # fmt: skip
    for game, grid, settings, sol, ours_s, row in cases:
        ours = sol["value"].values[-1]
        row.update(
            scheme=settings.scheme,
            integrator=f"TVD-RK{settings.integrator}",
            dissipation=settings.dissipation,
        )
        flops = flops_per_point_stage(game, grid, settings) * settings.integrator
        row["flops_per_point_step"] = round(flops, 1)
        row["ours_gflops"] = round(flops * row["steps"] * grid.size / ours_s / 1e9, 2)
        if with_reference:
            acc = row["accuracy"]
            ref, timing = timed_reference(game, grid, horizon, acc, ours_s, row["steps"],
                                          ref_repeats)  # fmt: skip
            band = np.abs(ref) < 1
            # Extrapolating "away from zero" flips with the sign of V at the edge, so where the
            # zero level reaches the box the edge nodes amplify round-off; report both.
            k = get_scheme(settings.scheme).width
            interior = np.zeros_like(band)
            interior[k:-k, k:-k, :] = True
            perturbed = reference_solve(game, grid, [0.0, horizon], acc, perturbation=1e-7)[-1]
            row.update(
                **timing,
                max_abs_diff=float(np.abs(ours - ref)[band & interior].max()),
                max_abs_diff_band_with_edges=float(np.abs(ours - ref)[band].max()),
                max_abs_diff_all=float(np.abs(ours - ref).max()),
                reference_roundoff_floor=float(np.abs(perturbed - ref)[band & interior].max()),
            )
        rows.append(row)
        print(row, flush=True)
    return rows


def reach_avoid_rows(shape, extent, horizon, accuracies, repeats, ref_repeats=1) -> list[dict]:
    """The relative-unicycle game with the keep-out half-ring against the same game without
    it, on one grid, in one run: our cost ratio and both solvers' speedups side by side (the
    reference's reach-avoid through its value postprocessor, benchmarks.hj_reference)."""
    from hjreach.systems.relative_unicycle import keep_out_ring

    game = hjreach.RelativeUnicycleGame()
    grid = hjreach.RelativeUnicycleGame.default_grid(shape, extent)
    avoid = keep_out_ring()
    rows = []
    for acc in accuracies:
        settings = hjreach.SolverSettings.with_accuracy(acc)
        # interleaved, best of each: the ratio is of the same machine state
        plain_s, ra_s = math.inf, math.inf
        for _ in range(repeats):
            plain_now, plain_sol, _ = timed_solve(game, grid, horizon, settings, 1)
            ra_now, sol, steps = timed_solve(game, grid, horizon, settings, 1, avoid)
            plain_s, ra_s = min(plain_s, plain_now), min(ra_s, ra_now)
        ref_plain, plain_timing = timed_reference(game, grid, horizon, acc, plain_s, steps,
                                                  ref_repeats)  # fmt: skip
        ref, timing = timed_reference(game, grid, horizon, acc, ra_s, steps, ref_repeats, avoid)
        band = np.abs(ref) < 1
        k = get_scheme(settings.scheme).width
        interior = np.zeros_like(band)
        interior[k:-k, k:-k, :] = True
        ours = sol["value"].values[-1]
        perturbed = reference_solve(game, grid, [0.0, horizon], acc, perturbation=1e-7,
                                    avoid=avoid)[-1]  # fmt: skip
        plain_band = np.abs(ref_plain) < 1
        row = {
            **_stamp(),
            "case": "relative_unicycle_reach_avoid",
            "accuracy": acc,
            "grid": "x".join(map(str, shape)),
            "extent_m": extent,
            "horizon": horizon,
            "avoid": avoid.spec(game.state_names),
            "steps": steps,
            "ours_plain_s": round(plain_s, 3),
            "ours_s": round(ra_s, 3),
            "cost_ratio": round(ra_s / plain_s, 3),
            "reference_plain_s": plain_timing["reference_s"],
            "plain_speedup": plain_timing["speedup"],
            **timing,
            "max_abs_diff": float(np.abs(ours - ref)[band & interior].max()),
            "max_abs_diff_band_with_edges": float(np.abs(ours - ref)[band].max()),
            "reference_roundoff_floor": float(np.abs(perturbed - ref)[band & interior].max()),
            "plain_max_abs_diff": float(
                np.abs(plain_sol["value"].values[-1] - ref_plain)[plain_band & interior].max()
            ),
            "ring_effect": float(np.abs(ref - ref_plain)[band].max()),
        }
        rows.append(row)
        print(row, flush=True)
    return rows


def lagged_rows(shape, extent, horizon, accuracies, repeats, ref_repeats=1) -> list[dict]:
    """The 5-D lagged game against hj_reachability on a small grid, same numerics (its
    partial bounds are the game's, benchmarks.hj_reference.LaggedUnicycle)."""
    rows = []
    cases = timed_rows("lagged_unicycle", hjreach.LaggedUnicycleGame, shape, extent, horizon,
                       accuracies, repeats)  # fmt: skip
    for game, grid, _, sol, ours_s, row in cases:
        ref, timing = timed_reference(game, grid, horizon, row["accuracy"], ours_s, row["steps"],
                                      ref_repeats)  # fmt: skip
        band = np.abs(ref) < 1
        row.update(**timing, max_abs_diff=float(np.abs(sol["value"].values[-1] - ref)[band].max()))
        rows.append(row)
        print(row, flush=True)
    return rows


LAGGED_DEFAULT = """
import json, resource, time
from core.unicycle import EVADER_LIMITS, PURSUER_LIMITS
from core.value_tube import GameSolveConfig, _solved
from hjreach import LEGGED_TAU
c = GameSolveConfig(accuracy={accuracy!r})
t = time.perf_counter()
policy, key, sol = _solved(PURSUER_LIMITS, EVADER_LIMITS, 0.8, 20.0, c, False, LEGGED_TAU)
print(json.dumps({{"solve_s": float(sol.attrs["solve_seconds"]), "key": key,
                  "with_policy_s": time.perf_counter() - t,
                  "steps": int(sol["steps"].values.sum()), "points": policy.grid.size,
                  "grid": "x".join(map(str, policy.grid.shape)),
                  "extent": c.lag_extent, "tube_gb": sol["value"].nbytes / 1e9,
                  "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6}}))
"""


def lagged_default_row(accuracy: str) -> dict:
    """The default 5-D tube of the lagged world's agents (GameSolveConfig.lag_shape), 20 s,
    every 0.5 s kept, solved into the value cache ($HJREACH_CACHE) as the agents do, and the
    policy built on it, in a fresh process: time and peak memory."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", LAGGED_DEFAULT.format(accuracy=accuracy)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    r = json.loads(out.stdout.strip().splitlines()[-1])
    row = {
        **_stamp(),
        "case": "lagged_unicycle_default",
        "accuracy": accuracy,
        "grid": r["grid"],
        "horizon": 20.0,
        "steps": r["steps"],
        "ours_s": round(r["solve_s"], 1),
        "ours_ns_per_point_step": round(r["solve_s"] / r["steps"] / r["points"] * 1e9, 2),
        "extent_m": r["extent"],
        "key": r["key"],
        "tube_gb": round(r["tube_gb"], 2),
        "peak_rss_gb": round(r["peak_rss_gb"], 2),
    }
    print(row, flush=True)
    return row


def oracle_error(game, grid, values, tau):
    exact = game.exact_value(grid.states(), tau)
    band = np.abs(exact) <= 0.25
    return float(np.abs(values - exact)[band].max())


def accuracy_rows(horizon=1.0, ref_shape=(101, 101), repeats=3):
    game = hjreach.HolonomicGame()
    ref_grid = hjreach.HolonomicGame.default_grid(ref_shape)
    reference_solve(game, ref_grid, [0.0, 0.05], "very_high")
    ref_s, ref = _best_of(lambda: reference_solve(game, ref_grid, [0.0, horizon], "very_high"), 3)
    ref_err = oracle_error(game, ref_grid, ref[-1], horizon)
    rows = [
        {
            **_stamp(),
            "case": "holonomic_oracle",
            "solver": "hj_reachability",
            "accuracy": "very_high",
            "dissipation": "global",
            "grid": "x".join(map(str, ref_shape)),
            "horizon": horizon,
            "seconds": round(ref_s, 4),
            "oracle_error": ref_err,
        }
    ]
    print(rows[-1], flush=True)
    best = None
    for dissipation in ("local_local", "local", "global"):
        for n in (31, 41, 51, 61, 71, 81, 101, 121, 151):
            grid = hjreach.HolonomicGame.default_grid((n, n))
            settings = hjreach.SolverSettings.with_accuracy("very_high", dissipation=dissipation)
            compiled_advance(game, grid, settings)
            hjreach.solve(game, grid, [0.0, 0.05], settings=settings, progress=False)
            s, sol = _best_of(
                lambda g=grid, st=settings: hjreach.solve(
                    game, g, [0.0, horizon], settings=st, progress=False
                ),
                repeats,
            )
            err = oracle_error(game, grid, sol["value"].values[-1], horizon)
            row = {
                **_stamp(),
                "case": "holonomic_oracle",
                "solver": "hjreach",
                "accuracy": "very_high",
                "dissipation": dissipation,
                "grid": f"{n}x{n}",
                "horizon": horizon,
                "seconds": round(s, 4),
                "oracle_error": err,
                "time_fraction_of_reference": round(s / ref_s, 4),
                "reaches_reference_error": err <= ref_err,
            }
            rows.append(row)
            print(row, flush=True)
            if err <= ref_err:
                if best is None or s < best["seconds"]:
                    best = row
                break  # finer grids only cost more
    return rows, best, ref_s, ref_err


def markdown(rows, peak, peak_text) -> str:
    order = list(hjreach.ACCURACIES)
    uni = sorted(
        (r for r in rows if r["case"] == "relative_unicycle"),
        key=lambda r: order.index(r["accuracy"]),
    )
    large = next((r for r in rows if r["case"] == "relative_unicycle_large"), None)
    acc_rows = [r for r in rows if r["case"] == "holonomic_oracle"]
    ref = next((r for r in acc_rows if r["solver"] == "hj_reachability"), None)
    ref_s, ref_err = (ref["seconds"], ref["oracle_error"]) if ref else (None, None)
    reached = [r for r in acc_rows if r.get("reaches_reference_error")]
    best = min(reached, key=lambda r: r["seconds"]) if reached else None
    first = uni[0] if uni else {}
    peak, peak_text = first.get("peak_gflops", peak), first.get("peak_text", peak_text)
    lines = [
        "# hjreach vs hj_reachability 0.7.0",
        "",
        f"Machine: {first.get('machine', report.machine())}; jax {jax.__version__} (a section "
        "measured on another machine names it). Both solvers on the same grid, "
        "scheme, integrator, global Lax-Friedrichs dissipation, CFL 0.75, tube mode; "
        "compilation excluded for both; values compared in the band |V| < 1 away from the "
        "scheme's width of edge nodes (and with them, next column). Over a long "
        "horizon WENO amplifies float32 round-off: the last column is the reference's own "
        "disagreement after a 1e-7 relative perturbation of its initial values, the floor "
        "that any second implementation can reach.",
        f"Arithmetic peak of this CPU (fp32): {peak:.0f} GFLOP/s ({peak_text}); XLA's own "
        "flop count of our right-hand side gives the achieved rate.",
        "",
        "## Relative-unicycle game, every accuracy level",
        "",
        "| accuracy | grid | horizon [s] | steps | ours [s] | reference [s] | speedup | ours "
        "ns/pt/step | ref ns/pt/step | GFLOP/s (% peak) | max abs diff | same, edge nodes "
        "included | reference vs itself perturbed by 1e-7 | load avg |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in uni:
        lines.append(
            f"| {r['accuracy']} | {r['grid']} | {r['horizon']:g} | {r['steps']} | "
            f"{r['ours_s']:.2f} | {r['reference_s']:.2f} | **{r['speedup']:.1f}x** | "
            f"{r['ours_ns_per_point_step']:.1f} | {r['reference_ns_per_point_step']:.1f} | "
            f"{r['ours_gflops']:.1f} ({100 * r['ours_gflops'] / peak:.1f} %) | "
            f"{r['max_abs_diff']:.1e} | {r['max_abs_diff_band_with_edges']:.1e} | "
            f"{r['reference_roundoff_floor']:.1e} | {r.get('load_avg', float('nan')):.1f} |"
        )
    if large:
        r = large
        lines += [
            "",
            "## Large grid",
            "",
            f"{r['grid']} over [-{r['extent_m']:g}, {r['extent_m']:g}]^2 x [-pi, pi), "
            f"{r['horizon']:g} s, {r['accuracy']}: **{r['ours_s']:.1f} s** ({r['steps']} steps, "
            f"{r['ours_ns_per_point_step']:.1f} ns per point per step; target < 180 s). "
            + (
                f"Reference: {r['reference_s']:.0f} s, speedup {r['speedup']:.1f}x."
                if "reference_s" in r
                else "Reference not run (about 31 minutes here); pass --large-reference."
            ),
        ]
    ra = sorted(
        (r for r in rows if r["case"] == "relative_unicycle_reach_avoid"),
        key=lambda r: order.index(r["accuracy"]),
    )
    if ra:
        machines = ", ".join(sorted({r.get("machine", "?") for r in ra}))
        lines += [
            "",
            "## Reach-avoid: the relative-unicycle game with a keep-out half-ring",
            "",
            f"Measured on {machines}, plain and reach-avoid in one run on the same grid "
            f"(ours interleaved, best of each). Avoid set on the relative state: "
            f"`{ra[0]['avoid']}` (hjreach.systems.relative_unicycle.keep_out_ring). The "
            "reference holds its value to the sets with its value postprocessor, "
            "max(min(V, l), -a) after every step, as hjreach does. Differences as in the first "
            "table (the band |V| < 1, edge nodes apart), for the reach-avoid and for the plain "
            "solve of this run, beside the reference's own disagreement after a 1e-7 "
            "perturbation of its reach-avoid initial values. Ring effect: how far the "
            "reference's reach-avoid values move from its plain ones in the band.",
            "",
            "| accuracy | grid | horizon [s] | steps | ours plain [s] | ours reach-avoid [s] | "
            "cost ratio | reference plain [s] | reference reach-avoid [s] | plain speedup | "
            "reach-avoid speedup | max abs diff | same, edge nodes included | plain: max abs "
            "diff | reference vs itself perturbed by 1e-7 | ring effect | load avg |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in ra:
            lines.append(
                f"| {r['accuracy']} | {r['grid']} | {r['horizon']:g} | {r['steps']} | "
                f"{r['ours_plain_s']:.2f} | {r['ours_s']:.2f} | **{r['cost_ratio']:.3f}** | "
                f"{r['reference_plain_s']:.2f} | {r['reference_s']:.2f} | "
                f"{r['plain_speedup']:.1f}x | **{r['speedup']:.1f}x** | "
                f"{r['max_abs_diff']:.1e} | {r['max_abs_diff_band_with_edges']:.1e} | "
                f"{r['plain_max_abs_diff']:.1e} | {r['reference_roundoff_floor']:.1e} | "
                f"{r['ring_effect']:.2f} | {r.get('load_avg', float('nan')):.1f} |"
            )
    lag = [r for r in rows if r["case"] == "lagged_unicycle"]
    lag_default = [r for r in rows if r["case"] == "lagged_unicycle_default"]
    if lag or lag_default:
        lines += [
            "",
            "## The 5-D lagged game (hjreach.LaggedUnicycleGame, tau = 0.3 s)",
            "",
            "| accuracy | grid | horizon [s] | steps | ours [s] | reference [s] | speedup | ours "
            "ns/pt/step | ref ns/pt/step | max abs diff | load avg |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in sorted(lag, key=lambda r: (r["horizon"], order.index(r["accuracy"]))):
            lines.append(
                f"| {r['accuracy']} | {r['grid']} | {r['horizon']:g} | {r['steps']} | "
                f"{r['ours_s']:.2f} | {r['reference_s']:.2f} | **{r['speedup']:.1f}x** | "
                f"{r['ours_ns_per_point_step']:.1f} | {r['reference_ns_per_point_step']:.1f} | "
                f"{r['max_abs_diff']:.1e} | {r.get('load_avg', float('nan')):.1f} |"
            )
        for r in lag_default:
            lines += [
                "",
                f"Default grid of the lagged world's agents, {r['grid']} (GameSolveConfig."
                f"lag_shape) over +-{r['extent_m']:g} m, {r['horizon']:g} s kept every 0.5 s, "
                f"{r['accuracy']}: "
                f"**{r['ours_s'] / 60:.1f} min** ({r['steps']} steps, "
                f"{r['ours_ns_per_point_step']:.1f} ns per point per step); the tube is "
                f"{r['tube_gb']:.1f} GB, and the process that solved it and built the policy on "
                f"it peaked at **{r['peak_rss_gb']:.1f} GB** resident (load avg "
                f"{r.get('load_avg', float('nan')):.1f}).",
            ]
    if acc_rows:
        lines += [
            "",
            "## Accuracy per second: holonomic game, exact tube |x| - r - (b - a) tau",
            "",
            "Error: max |V - V_exact| over states within 0.25 m of the exact zero level set.",
            "",
            "| solver | dissipation | grid | seconds | error | time / reference |",
            "|---|---|---|---|---|---|",
        ]
        for r in acc_rows:
            frac = r.get("time_fraction_of_reference", 1.0)
            lines.append(
                f"| {r['solver']} | {r['dissipation']} | {r['grid']} | {r['seconds']:.4f} | "
                f"{r['oracle_error']:.2e} | {frac:.4f} |"
            )
        if best:
            lines += [
                "",
                f"Cheapest configuration reaching the reference's very_high error "
                f"({ref_err:.2e} in {ref_s:.3f} s): {best['dissipation']} LF on {best['grid']}, "
                f"{best['seconds']:.4f} s = **1/{ref_s / best['seconds']:.0f}** of the "
                "reference's time (target: at most 1/30).",
            ]
    commands = sorted({r.get("command", "") for r in rows})
    lines += [
        "",
        "Load avg: the 1-minute load average when the row was measured (2 cores; other work on "
        "the machine slows hjreach, which uses both cores, more than the reference).",
        "",
        "Commands (rows were measured by):",
        "",
    ]
    lines += [f"- `python -m benchmarks.hj_solver{(' ' + c) if c else ''}`" for c in commands]
    lines.append("")
    return "\n".join(lines)


ARGS = ""


def _stamp() -> dict:
    peak, peak_text = peak_gflops()
    return {
        "command": ARGS,
        "measured_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "load_avg": round(os.getloadavg()[0], 2),
        "machine": f"{report.cpu_class()}, {os.cpu_count()} logical cores",
        "peak_gflops": peak,
        "peak_text": peak_text,
    }


def backfill_machine(rows: list[dict], md_path) -> list[dict]:
    """Rows written before rows named their machine: the machine and peak the page they were
    written with states (its Machine and peak lines), so a later run elsewhere does not relabel
    them."""
    import re
    from pathlib import Path

    text = Path(md_path).read_text() if Path(md_path).exists() else ""
    found = re.search(r"^Machine: (.+?); jax", text, re.M)
    peak = re.search(r"Arithmetic peak of this CPU \(fp32\): ([\d.]+) GFLOP/s \((.+?)\);", text)
    extra = {}
    if found:
        extra["machine"] = found.group(1)
    if peak:
        extra.update(peak_gflops=float(peak.group(1)), peak_text=peak.group(2))
    return [{**extra, **r} if "machine" not in r else r for r in rows]


def merge(old: list[dict], new: list[dict]) -> list[dict]:
    """Rows of `new` replace the rows of `old` they re-measure."""

    def key(r):
        return (r["case"], r.get("accuracy"), r.get("grid"), r.get("horizon"), r.get("solver"),
                r.get("dissipation"))  # fmt: skip

    cases = {r["case"] for r in new if r["case"] == "holonomic_oracle"}
    fresh = {key(r) for r in new}
    return [r for r in old if key(r) not in fresh and r["case"] not in cases] + new


def main(argv=None):
    global ARGS
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--horizon", type=float, default=20.0)
    p.add_argument("--shape", default="51,51,36")
    p.add_argument("--extent", type=float, default=12.0)
    p.add_argument("--repeats", type=int, default=3, help="best of N for hjreach")
    p.add_argument("--reference-repeats", type=int, default=1, help="best of N for the reference")
    p.add_argument("--accuracies", default=",".join(hjreach.ACCURACIES))
    p.add_argument("--skip-large", action="store_true")
    p.add_argument("--large-reference", action="store_true")
    p.add_argument("--skip-accuracy", action="store_true")
    p.add_argument("--out-name", default="hj_solver")
    p.add_argument(
        "--update", action="store_true", help="replace only the re-measured rows of the table"
    )
    p.add_argument("--lagged", action="store_true",
                   help="only the 5-D lagged game: --lagged-shape vs the reference, and the "
                   "default grid with its peak memory")  # fmt: skip
    p.add_argument("--lagged-shape", default="21,21,16,9,9")
    p.add_argument("--lagged-horizon", type=float, default=2.0)
    p.add_argument("--lagged-default-accuracy", default="high")
    p.add_argument("--reach-avoid", action="store_true",
                   help="only the reach-avoid rows: the keep-out half-ring against the "
                   "plain game, both solvers, at --shape/--extent/--horizon (merged into "
                   "the table)")  # fmt: skip
    args = p.parse_args(argv)
    import sys

    ARGS = " ".join(sys.argv[1:] if argv is None else argv)
    shape = tuple(int(s) for s in args.shape.split(","))
    peak, peak_text = peak_gflops()
    if args.lagged:
        lag_shape = tuple(int(s) for s in args.lagged_shape.split(","))
        rows = lagged_rows(lag_shape, 6.0, args.lagged_horizon, args.accuracies.split(","),
                           args.repeats, args.reference_repeats)  # fmt: skip
        if args.lagged_default_accuracy:
            rows.append(lagged_default_row(args.lagged_default_accuracy))
        _write_merged(args.out_name, rows, peak, peak_text)
        return
    if args.reach_avoid:
        rows = reach_avoid_rows(shape, args.extent, args.horizon, args.accuracies.split(","),
                                args.repeats, args.reference_repeats)  # fmt: skip
        _write_merged(args.out_name, rows, peak, peak_text)
        return
    uni = unicycle_rows(
        shape,
        args.extent,
        args.horizon,
        args.accuracies.split(","),
        args.repeats,
        ref_repeats=args.reference_repeats,
    )
    rows = list(uni)
    large = None
    if not args.skip_large:
        large = unicycle_rows(
            (101, 101, 64), 15.0, 20.0, ["very_high"], 1, with_reference=args.large_reference
        )[0]
        large["case"] = "relative_unicycle_large"
        rows.append(large)
    if not args.skip_accuracy:
        rows += accuracy_rows()[0]
    if args.update:
        _write_merged(args.out_name, rows, peak, peak_text)
    else:
        report.write(args.out_name, rows, markdown(rows, peak, peak_text))
        print(f"wrote {report.RESULTS / (args.out_name + '.md')}")


def _write_merged(name, rows, peak, peak_text):
    """The new rows in place of those they re-measure, the others kept with their machine."""
    path = report.RESULTS / f"{name}.json"
    if path.exists():
        old = backfill_machine(json.loads(path.read_text()), report.RESULTS / f"{name}.md")
        rows = merge(old, rows)
    report.write(name, rows, markdown(rows, peak, peak_text))
    print(f"wrote {report.RESULTS / (name + '.md')}")


if __name__ == "__main__":
    main()
