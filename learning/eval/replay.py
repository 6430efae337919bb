"""Episode viewer: one evaluation episode drawn in the world frame.

    python -m learning.replay --pursuer pure-pursuit-kf --evader dubins --ic 7 --out ep.png
    python -m learning.replay --pursuer pure-pursuit --evader fov-evader --ic 3 --out ep.gif

Shows both paths, the pursuer's camera cone, the Kalman estimate with its 2-sigma covariance
ellipse and the privileged future the world offers a teacher. The episode is run inside the
full evaluation batch (--ics, --seed), so IC K is exactly episode K of `learning.evaluate`.
A PNG shows the whole episode with snapshots every --every seconds; a GIF animates it.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Ellipse, Rectangle, Wedge  # noqa: E402

from core.atomic import save_figure
from learning.cli import OneLineParser  # noqa: E402
from learning.eval.evaluate import _param, evaluate  # noqa: E402
from learning.world.env import WorldConfig  # noqa: E402
from learning.world.obstacles import PARKED  # noqa: E402
from learning.world.overrides import world_overrides  # noqa: E402

PURSUER_C, EVADER_C, ESTIMATE_C, FUTURE_C = "tab:blue", "tab:red", "tab:purple", "tab:orange"


def to_world(pose: np.ndarray, rel: np.ndarray) -> np.ndarray:
    """Body-frame (..., >=2) points of a pursuer pose (3,) into the world frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x = pose[0] + c * rel[..., 0] - s * rel[..., 1]
    y = pose[1] + s * rel[..., 0] + c * rel[..., 1]
    return np.stack((x, y), -1)


def episode(ds, pursuer: str, evader: str, ic: int) -> dict:
    sel = ds.sel(pursuer=pursuer, evader=evader, ic=ic)
    ttc = float(sel.time_to_capture)
    n = int(round(ttc / ds.dt)) if math.isfinite(ttc) else ds.sizes["step"] - 1
    ep = {
        "pursuer": pursuer,
        "evader": evader,
        "ic": ic,
        "ttc": ttc,
        "last": n,
        "dt": ds.dt,
        "p": sel.pursuer_state.values[: n + 1],
        "e": sel.evader_state.values[: n + 1],
    }
    for key in ("estimate", "estimate_var", "detected", "future"):
        if key in sel:
            ep[key] = sel[key].values[: n + 1]
    cfg = ds.attrs.get("sensing_config", "none")
    ep["fov"] = json.loads(cfg)["detector"]["fov"] if cfg != "none" else None
    if "obstacle_circles" in sel:  # the episode's layout, empty slots left out
        circles, boxes = sel.obstacle_circles.values, sel.obstacle_boxes.values
        ep["circles"] = circles[circles[:, 0] < PARKED / 2]
        ep["boxes"] = boxes[boxes[:, 0] < PARKED / 2]
    return ep


def _obstacles(ax, ep):
    for x, y, r in ep.get("circles", ()):
        ax.add_patch(Circle((x, y), r, color="0.55", alpha=0.8, zorder=1))
    for x, y, hx, hy in ep.get("boxes", ()):
        ax.add_patch(Rectangle((x - hx, y - hy), 2 * hx, 2 * hy, color="0.55", alpha=0.8, zorder=1))


def draw_snapshot(ax, ep, k, alpha=1.0, cone=3.0):
    p = ep["p"][k]
    if ep["fov"] is not None:
        half = math.degrees(ep["fov"] / 2)
        head = math.degrees(p[2])
        ax.add_patch(
            Wedge(p[:2], cone, head - half, head + half, color=PURSUER_C, alpha=0.12 * alpha, lw=0)
        )
    ax.plot(*p[:2], marker=(3, 0, math.degrees(p[2]) - 90), ms=9, color=PURSUER_C, alpha=alpha)
    ax.plot(
        *ep["e"][k, :2],
        marker=(3, 0, math.degrees(ep["e"][k, 2]) - 90),
        ms=8,
        color=EVADER_C,
        alpha=alpha,
    )
    if "estimate" in ep:
        est = to_world(p, ep["estimate"][k])
        sd = np.sqrt(ep["estimate_var"][k, :2])
        ax.add_patch(
            Ellipse(
                est,
                4 * sd[0],
                4 * sd[1],
                angle=math.degrees(p[2]),
                fill=False,
                color=ESTIMATE_C,
                alpha=alpha,
                lw=1.0,
            )
        )
        ax.plot(*est, "+", color=ESTIMATE_C, ms=7, alpha=alpha)
    if "future" in ep:
        fut = np.concatenate((ep["e"][k : k + 1, :2], to_world(p, ep["future"][k])))
        ax.plot(
            fut[:, 0],
            fut[:, 1],
            "--",
            marker="o",
            mfc="none",
            color=FUTURE_C,
            ms=3.5,
            lw=0.9,
            alpha=alpha,
            zorder=4,
        )


def _frame(ax, ep, upto):
    _obstacles(ax, ep)
    ax.plot(
        ep["p"][: upto + 1, 0],
        ep["p"][: upto + 1, 1],
        color=PURSUER_C,
        lw=1.5,
        label=f"pursuer: {ep['pursuer']}",
    )
    ax.plot(
        ep["e"][: upto + 1, 0],
        ep["e"][: upto + 1, 1],
        color=EVADER_C,
        lw=1.5,
        label=f"evader: {ep['evader']}",
    )
    if "detected" in ep:
        seen = ep["detected"][: upto + 1]
        ax.plot(
            ep["e"][: upto + 1][seen, 0],
            ep["e"][: upto + 1][seen, 1],
            "o",
            ms=2.5,
            color=EVADER_C,
            alpha=0.5,
            label="evader detected",
        )
    ax.set_aspect("equal")
    ax.grid(alpha=0.25)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def draw_state(ax, ep, k, title=None, legend=False, fontsize=9):
    """Step k of an episode onto ax: both paths up to k (and where the camera saw the evader),
    the snapshot at k (draw_snapshot: the pursuer with its camera cone, the evader, the Kalman
    estimate and the privileged future), the limits of the whole episode given, the title and
    with `legend` the legend. A GIF's frame, and a Gymnasium env's render() (learning.adapters)."""
    _frame(ax, ep, k)
    draw_snapshot(ax, ep, k)
    _limits(ax, ep)
    if title is not None:
        ax.set_title(title, fontsize=fontsize)
    if legend:
        _legend(ax, ep)


def _legend(ax, ep):
    extra = [
        plt.Line2D(
            [], [], color=PURSUER_C, marker=(3, 0, -90), ls="", alpha=0.4, label="camera cone"
        )
    ]
    if "estimate" in ep:
        extra.append(
            plt.Line2D([], [], color=ESTIMATE_C, marker="+", ls="", label="KF estimate, 2$\\sigma$")
        )
    if "future" in ep:
        extra.append(
            plt.Line2D(
                [],
                [],
                color=FUTURE_C,
                marker="o",
                mfc="none",
                ls="--",
                ms=3.5,
                label="privileged future (8 steps)",
            )
        )
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(handles=handles + extra, fontsize=7, loc="best", framealpha=0.8)


def _title(ep):
    end = f"captured at {ep['ttc']:.1f} s" if math.isfinite(ep["ttc"]) else "not captured"
    return f"IC {ep['ic']}: {ep['pursuer']} vs {ep['evader']}, {end}"


def _limits(ax, ep, pad=2.0):
    pts = np.concatenate((ep["p"][:, :2], ep["e"][:, :2]))
    lo, hi = pts.min(0) - pad, pts.max(0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])


def _figsize(ep, width=7.5):
    pts = np.concatenate((ep["p"][:, :2], ep["e"][:, :2]))
    span = pts.max(0) - pts.min(0) + 4.0
    return width, float(np.clip(width * span[1] / span[0], 3.5, 9.0)) + 0.6


def draw_png(ep, path, every_s=2.0, dpi=150):
    fig, ax = plt.subplots(figsize=_figsize(ep), constrained_layout=True)
    _frame(ax, ep, ep["last"])
    stride = max(1, round(every_s / ep["dt"]))
    ks = list(range(0, ep["last"], stride)) + [ep["last"]]
    for i, k in enumerate(ks):
        draw_snapshot(ax, ep, k, alpha=0.35 + 0.65 * (i + 1) / len(ks))
        ax.annotate(
            f"{k * ep['dt']:.0f}s",
            ep["p"][k, :2],
            textcoords="offset points",
            xytext=(5, -10),
            fontsize=7,
            color=PURSUER_C,
        )
    _limits(ax, ep)
    _legend(ax, ep)
    ax.set_title(_title(ep), fontsize=10)
    save_figure(fig, path, dpi=dpi)
    plt.close(fig)


def draw_gif(ep, path, fps=10, dpi=90):
    from matplotlib.animation import FuncAnimation, PillowWriter

    fig, ax = plt.subplots(figsize=_figsize(ep, 6.0), constrained_layout=True)

    def update(k):
        ax.clear()
        draw_state(ax, ep, k, f"{_title(ep)}\nt = {k * ep['dt']:.1f} s", legend=k == 0)

    anim = FuncAnimation(fig, update, frames=ep["last"] + 1)
    save_figure(anim, path, writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m learning.replay", description=__doc__.split("\n\n")[0])
    ap.add_argument("--pursuer", required=True)
    ap.add_argument("--evader", required=True)
    ap.add_argument("--ic", type=int, required=True, help="initial-condition index")
    ap.add_argument("--out", type=Path, required=True, help=".png or .gif")
    ap.add_argument("--ics", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--every", type=float, default=2.0, help="PNG snapshot spacing [s]")
    ap.add_argument("--param", action="append", default=[], type=_param, metavar="NAME.KEY=VALUE")
    ap.add_argument(
        "--world",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a WorldConfig field, e.g. obstacles=pillars (VALUE read as JSON)",
    )
    args = ap.parse_args(argv)
    params: dict[str, dict] = {}
    for name, key, value in args.param:
        params.setdefault(name, {})[key] = value
    try:
        if args.out.suffix.lower() not in (".png", ".gif"):
            raise ValueError(f"--out {str(args.out)!r} must end in .png or .gif")
        if not 0 <= args.ic < args.ics:
            raise ValueError(f"--ic {args.ic} is outside [0, {args.ics - 1}] (--ics {args.ics})")
        if args.every <= 0:
            raise ValueError(f"--every {args.every} must be > 0")
        world = WorldConfig(**world_overrides(args.world)) if args.world else None
        ds = evaluate([args.pursuer], [args.evader], args.ics, args.seed, world=world,
                      trajectories=True, params=params)  # fmt: skip
    except (ValueError, TypeError) as e:
        sys.stderr.write(f"{ap.prog}: error: {e}\n")
        return 2
    ep = episode(ds, args.pursuer, args.evader, args.ic)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.out.suffix.lower() == ".gif":
        draw_gif(ep, args.out)
    else:
        draw_png(ep, args.out, args.every)
    print(f"wrote {args.out}: {_title(ep)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
