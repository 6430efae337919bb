"""Pursuit among obstacles: capture rate and time against obstacle density and on the named
layouts, with and without line-of-sight occlusion, and the game around the room's obstacles
against its HJI oracle.

    python -m studies.obstacles [--ics 500] [--densities 0,0.03,0.08,0.15]
        [--layouts pillars,corridor,room] [--game-shape 25,25,16,25,25] [--accuracy very_high]
        [--learned default] [--seed 0] [--cache cache/studies] [--out results/obstacles]

Worlds: the open field, random layouts (4 circles and 4 boxes per episode) at each density,
and the named layouts. Pursuers: pure pursuit on the true state, pure pursuit on the Kalman
estimate (the SPEC camera, which occlusion blinds), the HJI game pursuer where a game is
solved (the open field's 3-D game, the room's 5-D one; core.value_tube), and the learned
pursuers of the `obstacles` variant (learning.variants), trained through the studies' pipeline
at --learned's preset (none: not at all) against the random evader among random layouts: the
lookahead teacher (true state, the nearest obstacles' features) and its partial student (the
camera, its filter and a row of depth rays). Evaders: random and
Dubins (both steering clear of obstacles), hiding (evaders.hiding), and the game evader where a
game is solved. The camera pursuer and the student play every world twice, with occlusion and
without. Measured per pairing, over the same initial conditions: the capture rate, the median
time to capture, and for the pursuers that sense the share of the evader's steps out of sight
(no detection). On the room, the game pursuer's time against the game evader is set against the
oracle's (the HJI value's time to capture of each initial condition).

Writes README.md (tables and verdicts), captures.nc (every pairing's numbers), density.png,
layouts.png, replay.png (the camera pursuer against the hiding evader among the pillars),
search.png (the student against it, where it is trained) and command.txt.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from core.atomic import save_figure, write_text  # noqa: E402
from core.checks import ConfigError  # noqa: E402
from core.layouts import GAME_BOXES, NAMED  # noqa: E402
from learning.cli import OneLineParser  # noqa: E402
from learning.eval.evaluate import evaluate, markdown_table, write_netcdf  # noqa: E402
from learning.variants import variant  # noqa: E402
from learning.world.env import WorldConfig  # noqa: E402
from learning.world.obstacles import ObstacleConfig  # noqa: E402
from studies import pipeline  # noqa: E402
from studies.cli import preset_of, write_command  # noqa: E402
from studies.plan import Plan  # noqa: E402
from studies.presets import PIPELINE  # noqa: E402

PROG = "python -m studies.obstacles"
SCRIPTED = ("random", "dubins", "hiding")
TRUTH, CAMERA = "pure-pursuit", "pure-pursuit-kf"
TEACHER, STUDENT = "teacher", "student"
SENSING = (CAMERA, STUDENT)  # the pursuers whose camera occlusion blinds
#: what the learned pursuers train against, in the obstacles variant
TRAIN_EVADER = "random"


def train_learned(preset: str, seed: int, cache: Path, jobs: int | None = None,
                  scheduler: str | None = None) -> dict[str, dict]:  # fmt: skip
    """The obstacles variant's teacher and partial student at `preset`, trained (or found in
    the cache) through the studies' pipeline: evaluate's params of the pursuers "teacher" and
    "student"."""
    p = dict(preset_of(preset, str(seed), jobs), size=preset)
    p["variant"] = variant("obstacles").data()
    plan = Plan(p)
    names = {TEACHER: plan.teacher(TRAIN_EVADER, seed),
             STUDENT: plan.student(TRAIN_EVADER, "partial", seed)}  # fmt: skip
    t0 = time.perf_counter()
    records = pipeline.run(plan.all(), cache, jobs=p["jobs"], scheduler=scheduler)
    print(f"learned pursuers: {len(records)} stages in {time.perf_counter() - t0:.1f} s",
          flush=True)  # fmt: skip
    return {k: {"checkpoint": str(Path(records[n]["folder"]) / "checkpoint.pt")}
            for k, n in names.items()}  # fmt: skip


def worlds(densities, layouts) -> list[tuple[str, float, ObstacleConfig | None]]:
    """(label, density, obstacles) of every world: the open field has density 0."""
    out = []
    for d in densities:
        obstacles = None if d == 0 else ObstacleConfig(layout="random", density=d)
        out.append(("open field" if d == 0 else f"random {d:g}", d, obstacles))
    out += [(name, np.nan, ObstacleConfig(layout=name)) for name in layouts]
    return out


def _has_game(obstacles) -> bool:
    return obstacles is None or obstacles.layout in GAME_BOXES


def live_steps(t, steps: int, dt: float):
    """(ic, step) mask of the steps an episode lived through, of its detections: steps 1 to
    capture (every step where it was not caught; nan), step 0 being the reset's."""
    last = np.where(np.isfinite(t), np.rint(np.nan_to_num(t) / dt), steps - 1)
    k = np.arange(steps)[None]
    return (k >= 1) & (k <= last[:, None])


def _rows(ds, label, occlusion, world) -> list[dict]:
    rows = []
    for p in ds.pursuer.values:
        for e in ds.evader.values:
            sel = dict(pursuer=p, evader=e)
            t = ds.time_to_capture.sel(**sel).values
            row = dict(world=label, occlusion=occlusion, pursuer=str(p), evader=str(e),
                       capture_rate=float(np.isfinite(t).mean()),
                       median_time=float(np.nanmedian(t)) if np.isfinite(t).any() else np.nan,
                       out_of_sight=np.nan)  # fmt: skip
            if "detected" in ds and p in SENSING:
                det = ds.detected.sel(**sel).values  # (ic, step)
                live = live_steps(t, det.shape[1], world.dt)
                row["out_of_sight"] = float(1.0 - det[live].mean())
            rows.append(row)
    return rows


def run(n_ic, densities, layouts, game, progress=True, learned=None):
    """Every world's evaluations: (rows, the room's oracle comparison, the replays: the camera
    pursuer's and the student's against the hiding evader among the pillars). learned:
    evaluate's params of the learned pursuers (train_learned), or None."""
    rows, oracle, replay = [], None, {}
    params = {"game": {**game, "progress": progress}, **(learned or {})}
    sensing = [CAMERA, *([STUDENT] if learned else [])]
    for label, density, obstacles in worlds(densities, layouts):
        game_here = _has_game(obstacles)
        evaders = list(SCRIPTED) + (["game"] if game_here else [])
        for occlusion in (True, False):
            obs = obstacles and dataclasses.replace(obstacles, occlusion=occlusion)
            world = WorldConfig(obstacles=obs)
            pursuers = list(sensing)
            if occlusion:  # the true-state pursuers do not look: one run is enough
                pursuers = [TRUTH, *sensing, *([TEACHER] if learned else []),
                            *(["game"] if game_here else [])]  # fmt: skip
            if obstacles is None and not occlusion:
                continue  # nothing to occlude
            hji = occlusion and obstacles is not None and game_here
            # trajectories: the camera's detections, and the replay
            ds = evaluate(pursuers, evaders, n_ic=n_ic, world=world, params=params,
                          trajectories=True, hji=hji)  # fmt: skip
            rows += [dict(r, density=density) for r in _rows(ds, label, occlusion, world)]
            if hji:
                oracle = _oracle(ds, world, label)
            if label == "pillars" and occlusion:
                replay = {p: ds.sel(pursuer=p, evader="hiding") for p in sensing}
            print(f"{label}, occlusion {occlusion}: done", flush=True)
    return rows, oracle, replay


def _oracle(ds, world, label) -> dict:
    """The game pursuer against the game evader, per initial condition, against the oracle's
    time: in steps, |difference| where both capture, 0 where neither does, inf where one does."""
    t = ds.time_to_capture.sel(pursuer="game", evader="game").values
    h = ds.hji_time.values
    both = np.isfinite(t) & np.isfinite(h)
    diff = np.where(both, np.abs(t - h), np.where(np.isfinite(t) == np.isfinite(h), 0.0, np.inf))
    return dict(
        layout=label,
        n=int(t.size),
        game_capture=float(np.isfinite(t).mean()),
        oracle_capture=float(np.isfinite(h).mean()),
        game_median=float(np.nanmedian(t)),
        oracle_median=float(np.nanmedian(h)),
        median_abs_steps=float(np.median(diff) / world.dt),
        both=int(both.sum()),
        median_signed_both=float(np.median((t - h)[both]) / world.dt) if both.any() else np.nan,
        earlier=float(np.mean(np.isfinite(t) & ~np.isfinite(h))),
        key=ds.hji_time.attrs.get("value_key", ""),
    )


def to_dataset(rows) -> xr.Dataset:
    keys = ("capture_rate", "median_time", "out_of_sight", "density")
    data = {k: ("row", np.array([r[k] for r in rows], float)) for k in keys}
    for k in ("world", "pursuer", "evader"):
        data[k] = ("row", np.array([r[k] for r in rows]))
    data["occlusion"] = ("row", np.array([r["occlusion"] for r in rows]))
    return xr.Dataset(data)


def _fmt(x, digits=2) -> str:
    return "-" if not np.isfinite(x) else f"{x:.{digits}f}"


def verdicts(rows, oracle) -> list[str]:
    out = []
    pairs = {}
    for r in rows:
        if r["pursuer"] == CAMERA:
            pairs.setdefault((r["world"], r["evader"]), {})[r["occlusion"]] = r
    diffs = [(w, e, v[True]["capture_rate"] - v[False]["capture_rate"],
              v[True]["out_of_sight"] - v[False]["out_of_sight"])
             for (w, e), v in pairs.items() if len(v) == 2]  # fmt: skip
    if diffs:
        d = np.array([x[2] for x in diffs])
        s = np.array([x[3] for x in diffs])
        worst = min(diffs, key=lambda x: x[2])
        helps = (d < 0).sum() > len(d) / 2 and d.mean() < 0
        out.append(
            f"- **Does occlusion help the evader?** Against the camera pursuer, occlusion lowers "
            f"the capture rate in {int((d < 0).sum())} of {len(d)} (world, evader) pairings "
            f"(mean change {d.mean():+.3f}, largest {worst[2]:+.3f}: {worst[1]} in the "
            f"{worst[0]} world) while it raises the evader's share of steps out of sight by "
            f"{np.nanmean(s):+.3f} on average (in {int((s > 0).sum())} of them). "
            + ("Yes." if helps else "Not in the capture rate.")
        )  # fmt: skip
    game_rows = {(r["world"], r["pursuer"]): r for r in rows if r["evader"] == "game"}
    for w in sorted({w for w, p in game_rows if p == "game"}):
        g, t = game_rows[(w, "game")], game_rows.get((w, TRUTH))
        if t is not None:
            out.append(
                f"- **The game pursuer in the {w}**: against the game evader it catches "
                f"{g['capture_rate']:.3f} (median {_fmt(g['median_time'])} s), pure pursuit "
                f"on the true state {t['capture_rate']:.3f} (median {_fmt(t['median_time'])} s)."
            )
    if oracle is not None:
        ok = oracle["median_abs_steps"] <= 3
        out.append(
            f"- **The game against its oracle on the {oracle['layout']}** ({oracle['n']} initial "
            f"conditions): the game pursuer catches the game evader in "
            f"{oracle['game_capture']:.3f} of them (median {oracle['game_median']:.2f} s), the "
            f"oracle promises {oracle['oracle_capture']:.3f} (median "
            f"{oracle['oracle_median']:.2f} s); per initial condition the median |difference| "
            f"is {_fmt(oracle['median_abs_steps'], 1)} steps (3 asked: "
            f"{'met' if ok else 'not met'}); where both capture ({oracle['both']}), the median "
            f"of game - oracle is {_fmt(oracle['median_signed_both'], 1)} steps, and "
            f"{oracle['earlier']:.3f} of the initial conditions are caught in the world but "
            "not within the oracle's horizon. The oracle's evader is holonomic and its time "
            "an over-estimate on this grid (hjreach.systems.planar_pursuit); the world's "
            "evader is a unicycle that turns at 2 rad/s."
        )
    return out + learned_verdicts(rows, oracle)


def learned_verdicts(rows, oracle) -> list[str]:
    """The learned pursuers' verdicts, each with its rule: against the game pursuer and the
    oracle where a game is solved; the student against the camera pursuer (the same camera
    and filter, no learning) where occlusion hides the evader; the student on the densest
    random layout against the random evader (90 % asked)."""
    by = {(r["world"], r["occlusion"], r["pursuer"], r["evader"]): r for r in rows}
    if not any(r["pursuer"] == STUDENT for r in rows):
        return ["- **Learned pursuers**: not trained in this run (`--learned none`)."]
    out = []
    for w in sorted({r["world"] for r in rows if r["pursuer"] == "game"}):
        g = by[(w, True, "game", "game")]
        learned = [(p, by[(w, True, p, "game")]) for p in (TEACHER, STUDENT)]
        close = [p for p, r in learned if r["capture_rate"] >= g["capture_rate"] - 0.05]
        text = "; ".join(f"the {p} {r['capture_rate']:.3f} (median {_fmt(r['median_time'])} s)"
                         for p, r in learned)  # fmt: skip
        where = "" if oracle is None or oracle["layout"] != w else (
            f", the oracle promises {oracle['oracle_capture']:.3f} (median "
            f"{oracle['oracle_median']:.2f} s)"
        )  # fmt: skip
        out.append(
            f"- **Do the learned pursuers close the gap to the game in the {w}?** Against the "
            f"game evader, {text}; the game pursuer {g['capture_rate']:.3f} (median "
            f"{_fmt(g['median_time'])} s){where}. Rule: within 0.05 of the game pursuer's "
            f"capture rate. " + (f"Yes: {', '.join(close)}." if close else "No.")
        )
    pairs = [(by[k], by[(k[0], True, CAMERA, k[3])]) for k in by
             if k[1] and k[2] == STUDENT and k[0] != "open field"
             and (k[0], True, CAMERA, k[3]) in by]  # fmt: skip
    if pairs:
        dc = np.array([s["capture_rate"] - c["capture_rate"] for s, c in pairs])
        ds = np.array([s["out_of_sight"] - c["out_of_sight"] for s, c in pairs])
        search = (dc > 0).sum() > len(dc) / 2 and dc.mean() > 0 and np.nanmean(ds) < 0
        out.append(
            f"- **Does the student learn to search?** Among obstacles with occlusion on, "
            f"against the camera pursuer (the same camera and filter, steering at the "
            f"estimate): the student catches more in {int((dc > 0).sum())} of {len(dc)} "
            f"(world, evader) pairings (mean {dc.mean():+.3f}), and the evader spends "
            f"{np.nanmean(ds):+.3f} of its steps more out of its sight on average. Rule: more "
            f"captures in most pairings, on average, with less time out of sight. "
            + ("Yes." if search else "No.") + " search.png replays it against the hiding "
            "evader among the pillars."
        )  # fmt: skip
    dense = [r for r in rows if r["pursuer"] == STUDENT and r["evader"] == "random"
             and r["occlusion"] and np.isfinite(r["density"]) and r["density"] > 0]  # fmt: skip
    if dense:
        r = max(dense, key=lambda r: r["density"])
        d = r["density"]
        ok = r["capture_rate"] >= 0.90
        out.append(
            f"- **The partial student on the densest random layouts** (density {d:g}, "
            f"occlusion on) catches {r['capture_rate']:.3f} of the random evaders (0.90 "
            f"asked: {'met' if ok else 'not met'})."
        )
    return out


def markdown(rows, oracle, command) -> str:
    out = [
        "# Pursuit among obstacles",
        "",
        f"`{command}` on the 2-core CPU. Each pairing plays the same initial conditions "
        "(the SPEC spawn, clear of the obstacles). Capture rate within 20 s; median time to "
        "capture over the captured; out of sight: the share of the evader's steps (until "
        "capture) without a detection, for the camera pursuer (pure-pursuit-kf).",
        "",
        "## Verdicts",
        "",
        *verdicts(rows, oracle),
        "",
        "## Every pairing",
        "",
    ]
    head = ["world", "occlusion", "pursuer", "evader", "capture rate", "median time [s]",
            "out of sight"]  # fmt: skip
    table = [[r["world"], "on" if r["occlusion"] else "off", r["pursuer"], r["evader"],
              _fmt(r["capture_rate"], 3), _fmt(r["median_time"]), _fmt(r["out_of_sight"], 3)]
             for r in rows]  # fmt: skip
    out.append(markdown_table(head, table))
    if oracle is not None:
        out += ["", f"Oracle value key: `{oracle['key']}`."]
    return "\n".join(out) + "\n"


def density_figure(rows, path: Path) -> None:
    played = {r["pursuer"] for r in rows}
    pursuers = [p for p in (TRUTH, CAMERA, TEACHER, STUDENT) if p in played]
    fig, axes = plt.subplots(1, len(pursuers), figsize=(5 * len(pursuers), 4), sharey=True,
                             squeeze=False)  # fmt: skip
    axes = axes[0]
    for ax, pursuer in zip(axes, pursuers, strict=True):
        for e, color in zip(SCRIPTED, ("C0", "C1", "C2"), strict=True):
            for occlusion, style in ((True, "-"), (False, "--")):
                pts = sorted((r["density"], r["capture_rate"]) for r in rows
                             if r["pursuer"] == pursuer and r["evader"] == e
                             and np.isfinite(r["density"])
                             and (r["occlusion"] == occlusion or r["density"] == 0))  # fmt: skip
                if pursuer not in SENSING and not occlusion:
                    continue
                if pts:
                    label = e + (
                        "" if pursuer not in SENSING
                        else f", occlusion {'on' if occlusion else 'off'}"
                    )  # fmt: skip
                    xs, ys = np.array(pts).T
                    ax.plot(xs, ys, style, marker="o", color=color, label=label)
        ax.set_title(pursuer)
        ax.set_xlabel("obstacle density (random layouts)")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("capture rate")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def layouts_figure(rows, layouts, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(10, 4))
    combos = sorted({(r["pursuer"], r["evader"]) for r in rows if r["world"] in layouts
                     and r["occlusion"]})  # fmt: skip
    width = 0.8 / max(1, len(combos))
    for k, (p, e) in enumerate(combos):
        ys = [next((r["capture_rate"] for r in rows if r["world"] == w and r["pursuer"] == p
                    and r["evader"] == e and r["occlusion"]), np.nan) for w in layouts]  # fmt: skip
        ax.bar(np.arange(len(layouts)) + k * width, ys, width, label=f"{p} vs {e}")
    ax.set_xticks(np.arange(len(layouts)) + 0.4 - width / 2, layouts)
    ax.set_ylabel("capture rate (occlusion on)")
    ax.legend(fontsize=6, ncol=3)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def replay_figure(ds, path: Path, dt: float, episodes: int = 4, who: str = "camera") -> None:
    """A pursuer that senses against the hiding evader among the pillars: of the episodes in
    which its camera found the evader (3 detections or more), those whose evader then spent
    the most steps out of sight; dots where the camera detected it."""
    t = ds.time_to_capture.values
    det = ds.detected.values.astype(bool)
    live = live_steps(t, det.shape[1], dt)
    hidden = (~det & live).sum(1)
    found = (det & live).sum(1) >= 3
    episodes = min(episodes, len(t))
    pick = np.argsort(-np.where(found, hidden, -1), kind="stable")[:episodes]
    fig, axes = plt.subplots(1, episodes, figsize=(4 * episodes, 4), squeeze=False)
    for ax, i in zip(axes[0], pick, strict=True):
        for cx, cy, r in ds.obstacle_circles.values[i]:
            ax.add_patch(plt.Circle((cx, cy), r, color="0.6"))
        for cx, cy, hx, hy in ds.obstacle_boxes.values[i]:
            ax.add_patch(plt.Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, color="0.6"))
        n = int(live[i].sum())
        p, e = ds.pursuer_state.values[i, : n + 1], ds.evader_state.values[i, : n + 1]
        ax.plot(p[:, 0], p[:, 1], "C0-", label=f"pursuer ({who})")
        ax.plot(e[:, 0], e[:, 1], "C3-", label="hiding evader")
        seen = det[i, : n + 1] & live[i, : n + 1]
        ax.plot(e[seen, 0], e[seen, 1], "k.", ms=3, label="detected")
        ax.set_aspect("equal")
        ax.set_xlim(-8, 8)
        ax.set_ylim(-8, 8)
        caught = "caught" if np.isfinite(t[i]) else "escaped"
        ax.set_title(f"ic {int(ds.ic[i])}: {int(hidden[i])} of {n} steps unseen, {caught}")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--ics", type=int, default=500)
    ap.add_argument("--densities", default="0,0.03,0.08,0.15")
    ap.add_argument("--layouts", default=",".join(NAMED))
    ap.add_argument("--game-shape", default="25,25,16,25,25",
                    help="the room game's px, py, theta, ex, ey nodes")  # fmt: skip
    ap.add_argument("--accuracy", default="very_high")
    ap.add_argument("--cache-dir", default=None, help="hjreach's value cache")
    ap.add_argument(
        "--learned",
        default="default",
        help=f"the learned pursuers' preset, one of {', '.join(PIPELINE)}, or none",
    )
    ap.add_argument("--seed", type=int, default=0, help="the learned pursuers' training seed")
    ap.add_argument("--jobs", type=int, help="local worker processes (default: the preset's)")
    ap.add_argument("--cache", type=Path, default=Path("cache/studies"),
                    help="the studies' stage cache")  # fmt: skip
    ap.add_argument("--out", default="results/obstacles")
    args = ap.parse_args(argv)
    try:
        densities = [float(d) for d in args.densities.split(",")]
        shape = tuple(int(s) for s in args.game_shape.split(","))
    except ValueError:
        ap.error("--densities takes comma-separated numbers, --game-shape integers")
    layouts = [name for name in args.layouts.split(",") if name]
    for name in layouts:
        if name not in NAMED:
            ap.error(f"--layouts: {name!r} is not one of {', '.join(NAMED)}")
    if args.ics < 1 or len(shape) != 5:
        ap.error("--ics must be >= 1 and --game-shape five integers")
    if args.learned not in (*PIPELINE, "none"):
        ap.error(f"--learned {args.learned!r} is not one of {', '.join(PIPELINE)}, none")
    game = dict(layout_shape=shape, accuracy=args.accuracy, cache_dir=args.cache_dir)
    learned = None
    if args.learned != "none":
        try:
            learned = train_learned(args.learned, args.seed, args.cache, args.jobs)
        except (ConfigError, pipeline.PipelineError) as e:
            sys.stderr.write(f"{PROG}: error: {e}\n")
            return 2
    rows, oracle, replay = run(args.ics, densities, layouts, game, learned=learned)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_netcdf(to_dataset(rows), out / "captures.nc")
    density_figure(rows, out / "density.png")
    if layouts:
        layouts_figure(rows, layouts, out / "layouts.png")
    for who, name in ((CAMERA, "replay.png"), (STUDENT, "search.png")):
        if who in replay:
            replay_figure(replay[who], out / name, WorldConfig().dt, who=who)
    write_text(out / "README.md", markdown(rows, oracle, " ".join([PROG, *argv])))
    write_command(out, PROG, argv)
    print((out / "README.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
