"""python -m hjreach {solve, ls, show, plot, rm, verify}: the value-tube cache."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from hjreach import shape_spec, store
from hjreach.atomic import save_figure
from hjreach.dissipation import DISSIPATIONS
from hjreach.grid import Grid
from hjreach.plugins import path_of
from hjreach.registry import SYSTEMS, make_system, system_class
from hjreach.shapes import Cylinder
from hjreach.solver import ACCURACIES, MODES, SolverSettings, sets_of, time_to_reach


def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(t) for t in text.split(","))


def _params(items: list[str]) -> dict:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--param needs NAME=VALUE, got {item!r}")
        out[name] = float(value)
    return out


def _default_grid(game) -> Grid | None:
    try:
        return type(game).default_grid()
    except NotImplementedError:
        return None


def build_solve(args):
    game = make_system(system_class(args.system), _params(args.param))
    names = tuple(game.state_names)
    default = _default_grid(game)
    if default is None:
        missing = [f for f, v in (("--shape", args.shape), ("--lo", args.lo), ("--hi", args.hi))
                   if not v]  # fmt: skip
        if missing:
            raise ValueError(
                f"system {args.system!r} has no default grid: give {', '.join(missing)} "
                f"({len(names)} values each: {', '.join(names)})"
            )
    shape = _ints(args.shape) if args.shape else default.shape
    lo = shape_spec.floats(args.lo) if args.lo else default.lo
    hi = shape_spec.floats(args.hi) if args.hi else default.hi
    for flag, given, got in (("--shape", args.shape, shape), ("--lo", args.lo, lo),
                             ("--hi", args.hi, hi)):  # fmt: skip
        if len(got) != len(names):
            raise ValueError(
                f"{flag} {given!r} needs {len(names)} values, one per dimension "
                f"({', '.join(names)})"
            )
    if min(shape) < 3:
        raise ValueError(f"--shape {args.shape!r}: every dimension needs at least 3 points")
    periodic = tuple(d in game.periodic for d in range(len(names)))
    boundary = default.boundary if default is not None else Grid.boundary
    grid = Grid(lo, hi, shape, periodic, names, boundary)
    if not args.horizon > 0:
        raise ValueError(f"--horizon must be > 0, got {args.horizon}")
    if not 0 < args.save_every <= args.horizon:
        raise ValueError(f"--save-every must be in (0, horizon], got {args.save_every}")
    n = max(1, round(args.horizon / args.save_every))
    times = np.linspace(0.0, args.horizon, n + 1)
    target = shape_spec.read(args.target, names) or game.default_target()
    avoid = shape_spec.read(args.avoid, names)
    if args.target_radius is not None:
        if args.target:
            raise ValueError("--target-radius resizes the game's own target; give --target or it")
        if not isinstance(target, Cylinder):
            raise ValueError(f"--target-radius needs a round target; this one is {target}")
        target = Cylinder(target.center, args.target_radius, target.dims)
    if isinstance(target, Cylinder):
        for d, c in zip(target.dims, target.center, strict=True):
            if not grid.lo[d] <= c <= grid.hi[d]:
                raise ValueError(f"target centre {target.center} lies outside the grid")
    moving = target.moving or (avoid is not None and avoid.moving)
    if moving and args.mode == "tube":
        raise ValueError(
            "a moving --target or --avoid needs --mode set (the tube mode holds only for sets "
            "that do not move; the reach-avoid projection makes the value a tube)"
        )
    settings = SolverSettings.with_accuracy(
        args.accuracy, dissipation=args.dissipation, cfl=args.cfl, mode=args.mode
    )
    return game, grid, times, target, settings, avoid


def cmd_solve(args):
    game, grid, times, target, settings, avoid = build_solve(args)
    start = time.perf_counter()
    ds, key, hit = store.cached_solve(
        game, grid, times, target, settings, args.cache_dir, progress=not args.quiet, avoid=avoid
    )
    took = time.perf_counter() - start
    print(f"key  {key}")
    print(f"path {store.path_of(key, args.cache_dir)}")
    print(f"{'cache hit' if hit else 'solved'} in {took:.2f} s")


def cmd_ls(args):
    paths = store.entries(args.cache_dir)
    if not paths:
        print(f"(empty: {store.cache_dir(args.cache_dir)})")
    for path in paths:
        try:
            ds = store.load(path)
            cfg = json.loads(ds.attrs["config"])
            shape = "x".join(str(s) for s in cfg["grid"]["shape"])
            game = cfg["game"]
            registered = SYSTEMS.get(game["system"])
            who = game["system"]  # a user's class is shown by its path
            if "class" in game and (registered is None or path_of(registered) != game["class"]):
                who = game["class"]
            print(
                f"{path.stem}  {who:<18} {shape:<12} T={ds.attrs['horizon']:g}s "
                f"{ds.attrs['scheme']}/{ds.attrs['integrator']}/{ds.attrs['dissipation']} "
                f"{path.stat().st_size / 1e6:.1f} MB"
            )
        except store.CacheError as exc:
            print(f"{path.stem}  BROKEN: {exc}")


def cmd_show(args):
    ds = store.load(args.key, args.cache_dir)
    cfg = json.loads(ds.attrs["config"])
    print(json.dumps(cfg, indent=2))
    names = cfg["grid"].get("names") or ds["value"].dims[1:]
    target, avoid = sets_of(ds)
    print(f"target: {target.spec(names)}")
    print(f"avoid:  {avoid.spec(names) if avoid is not None else '(none)'}")
    for k in ("solve_seconds", "versions", "content_hash"):
        print(f"{k}: {ds.attrs.get(k)}")
    v = ds["value"].values
    print(f"value range: [{v.min():.4g}, {v.max():.4g}]")
    print("time_to_go  captured_fraction  steps")
    for i, t in enumerate(ds["time_to_go"].values):
        print(f"{t:10.3g}  {np.mean(v[i] <= 0):17.4f}  {int(ds['steps'].values[i]):5d}")


def cmd_plot(args):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds = store.load(args.key, args.cache_dir)
    ttr = time_to_reach(ds)
    dims = ds["value"].dims[1:]
    if len(dims) == 2:
        slices = [None]
    else:
        third = ds[dims[2]].values
        wanted = (
            shape_spec.floats(args.slices)
            if args.slices
            else (-math.pi / 2, 0.0, math.pi / 2, third[0])
        )
        slices = sorted({int(np.argmin(np.abs(third - w))) for w in wanted})
    horizon = float(ds.attrs["horizon"])
    target, avoid = sets_of(ds)
    fig, axes = plt.subplots(1, len(slices), figsize=(4.2 * len(slices) + 1, 4), squeeze=False)
    times = ds["time_to_go"].values
    levels_at = np.unique(np.linspace(0, len(times) - 1, min(5, len(times))).round().astype(int))
    for ax, k in zip(axes[0], slices, strict=True):
        t = ttr.values if k is None else ttr.values[..., k]
        v = ds["value"].values if k is None else ds["value"].values[..., k]
        x, y = ds[dims[0]].values, ds[dims[1]].values
        im = ax.pcolormesh(
            x,
            y,
            np.where(np.isfinite(t), t, np.nan).T,
            vmin=0,
            vmax=horizon,
            cmap="viridis",
            shading="auto",
        )
        for i in levels_at:
            ax.contour(x, y, v[i].T, levels=[0], colors="w", linewidths=0.8)
        _draw_sets(ax, ds, dims, k, target, avoid)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{dims[0]} [m]")
        ax.set_ylabel(f"{dims[1]} [m]")
        title = "" if k is None else f"{dims[2]} = {ds[dims[2]].values[k]:+.2f} rad"
        ax.set_title(title + "\n(grey: not captured within the horizon)", fontsize=9)
        ax.set_facecolor("0.85")
    fig.colorbar(im, ax=axes[0].tolist(), label="time to capture [s]")
    sets = "; magenta: the target" + ("; red, hatched: the avoid set" if avoid else "")
    moving = target.moving or (avoid is not None and avoid.moving)
    sets += " (at time-to-go 0)" if moving else ""
    fig.suptitle(
        f"{ds.attrs['system']} {args.key}: time to capture; white: zero level sets{sets}",
        fontsize=10,
    )
    out = args.out or f"{args.key}.png"
    print(save_figure(fig, out, dpi=110))


def _draw_sets(ax, ds, dims, k, target, avoid):
    """The target's and the avoid set's edges on one slice (the other axes at their slice
    value, or the grid's first point beyond the third)."""
    axes = [ds[d].values for d in dims]
    fixed = [a[k if i == 2 and k is not None else 0] for i, a in enumerate(axes)]
    x, y = np.meshgrid(axes[0], axes[1], indexing="ij")
    states = np.stack([x, y, *(np.full_like(x, f) for f in fixed[2:])], -1)
    ax.contour(x, y, target.signed_distance(states), levels=[0], colors="m", linewidths=1.2)
    if avoid is not None:
        inside = avoid.signed_distance(states)
        ax.contourf(x, y, inside, levels=[-np.inf, 0], colors="none", hatches=["////"])
        ax.contour(x, y, inside, levels=[0], colors="r", linewidths=1.2)


def cmd_rm(args):
    print(f"removed {store.remove(args.key, args.cache_dir)}")


def cmd_verify(args):
    results = store.verify(args.cache_dir)
    bad = [(k, m) for k, m in results if m]
    for key, message in results:
        print(f"{key}  {'ok' if message is None else message}")
    print(f"{len(results) - len(bad)} ok, {len(bad)} broken")
    return 1 if bad else 0


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, without the usage dump
        sys.stderr.write(f"hjreach: error: {message}\n")
        raise SystemExit(2)


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m hjreach", description=__doc__)
    p.add_argument("--cache-dir", default=None, help="default: $HJREACH_CACHE or ./cache/hjreach")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("solve", help="solve a game (or find it in the cache)")
    s.add_argument("--system", default="relative_unicycle", metavar="NAME|pkg.module:Class",
                   help=f"a registered game ({', '.join(sorted(SYSTEMS))}) or a "
                   "ControlAffineGame dataclass of yours (default relative_unicycle)")  # fmt: skip
    s.add_argument("--param", action="append", default=[], help="NAME=VALUE, repeatable")
    s.add_argument("--shape", help="points per dimension, e.g. 101,101,64")
    s.add_argument("--lo", help="lower bounds, e.g. -15,-15,-pi")
    s.add_argument("--hi", help="upper bounds, e.g. 15,15,pi")
    s.add_argument("--horizon", type=float, default=20.0, help="seconds (default 20)")
    s.add_argument("--save-every", type=float, default=0.5, help="seconds between saved slices")
    s.add_argument("--accuracy", default="very_high", choices=list(ACCURACIES))
    s.add_argument("--dissipation", default="global", choices=DISSIPATIONS)
    s.add_argument("--cfl", type=float, default=0.75)
    s.add_argument("--mode", default="tube", choices=MODES)
    s.add_argument("--target", action="append", default=[], metavar="SHAPE|FILE",
                   help="the set to reach, instead of the game's own: a shape such as "
                   "'circle(x=0, y=0, r=0.5)' or a .json/.toml file of shapes (repeatable: "
                   "their union). Shapes: circle, box, halfplane, polygon, A | B, A & B, ~A, "
                   "moving(A, t=[...], x=[...]), grown(A, by=M); axes by the system's state "
                   "names (hjreach.shape_spec)")  # fmt: skip
    s.add_argument("--avoid", action="append", default=[], metavar="SHAPE|FILE",
                   help="a set the state must never enter, same syntax (repeatable: their "
                   "union): a reach-avoid solve")  # fmt: skip
    s.add_argument("--target-radius", type=float, default=None)
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(run=cmd_solve)
    sub.add_parser("ls", help="list cached solutions").set_defaults(run=cmd_ls)
    for name, fn, text in (("show", cmd_show, "attrs and summary"), ("rm", cmd_rm, "delete")):
        q = sub.add_parser(name, help=text)
        q.add_argument("key")
        q.set_defaults(run=fn)
    q = sub.add_parser("plot", help="time-to-capture and zero level sets on theta slices (PNG)")
    q.add_argument("key")
    q.add_argument("--out", help="PNG path (default KEY.png)")
    q.add_argument("--slices", help="theta values, e.g. -pi/2,0,pi/2")
    q.set_defaults(run=cmd_plot)
    sub.add_parser("verify", help="re-hash every cached file").set_defaults(run=cmd_verify)
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.run(args) or 0
    except (ValueError, store.CacheError) as exc:
        print(f"hjreach: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
