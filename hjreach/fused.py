"""A fused per-query kernel of GamePolicy for the relative-unicycle game (numba, CPU).

GamePolicy's JAX path runs the costate lookup as three gathers over the gradient tube (the
state's own cell, then the moved states of the held check), each materialising its corner rows
and weights for the whole batch. Here one compiled loop does everything for a query while its
rows are in cache: time-to-capture, costate, bang-bang inputs and the held check of both
players, with the same formulas as `hjreach.policy` and `hjreach.dynamics.optimal_inputs`
specialised to `RelativeUnicycleGame`'s matrices. GamePolicy uses it for that game on a
(px, py, theta) grid; every other game takes the JAX path.

The tables are the JAX path's float32 values (the gradient tube moved onto huge pages, which
the policy then shares); the arithmetic is float64. The two paths therefore agree to float32
round-off: the same bang-bang choices except within round-off of a tie threshold, and held
inputs to 1e-3 (tests/test_hj_policy.py).

`evader_or_flee` is the game evader's whole policy (evaders.game) in one loop: it lives here,
beside `query`, because numba's on-disk cache of a function is only refreshed when the file
that defines it changes, and `query` is compiled into its callers.
"""

from __future__ import annotations

import math
import mmap

import numpy as np

try:
    import numba
except ImportError:  # the JAX path remains
    numba = None

AVAILABLE = numba is not None


def unsupported(game, grid) -> str | None:
    """Why the fused kernel cannot serve this game and grid; None where it can."""
    from hjreach.systems import RelativeUnicycleGame

    if not AVAILABLE:
        return "numba is not installed"
    if type(game) is not RelativeUnicycleGame:
        return f"it is written for RelativeUnicycleGame, not {type(game).__name__}"
    if tuple(grid.periodic) != (False, False, True):
        return f"it needs a (px, py, theta) grid with theta periodic, got periodic={grid.periodic}"
    return None


def _kernel(x, tau, tables, want, out_u, out_d):
    """x (n, 3) float32 states, tau (n,) float32 time-to-go; fills out_u, out_d (n, 2)."""
    for k in numba.prange(x.shape[0]):
        out_u[k, 0], out_u[k, 1], out_d[k, 0], out_d[k, 1] = query(
            x[k, 0], x[k, 1], x[k, 2], tau[k], tables, want
        )


def evader_or_flee(rel, tau, tables, extent, v_max, w_bounds, dt, out):
    """The evader's held game input where |px|, |py| <= extent; off the grid, full speed turning
    to head straight away from the pursuer (evaders.game.flee_radially in scalar form).
    rel (n, 3) the evader in the pursuer's frame, tau (n,) time-to-go; fills out (n, 2)."""
    w_lo, w_hi = w_bounds
    for k in numba.prange(rel.shape[0]):
        px, py, th = rel[k, 0], rel[k, 1], rel[k, 2]
        if abs(px) <= extent and abs(py) <= extent:
            _, _, v, w = query(px, py, th, max(tau[k], 0.0), tables, 1)
        else:
            a = math.atan2(py, px) - th
            a -= _TWO_PI * math.floor((a + math.pi) / _TWO_PI)
            v, w = v_max, min(max(a / dt, w_lo), w_hi)
        out[k, 0] = v
        out[k, 1] = w


_TWO_PI = 2.0 * math.pi


def query(px, py, th, t, tables, want):
    """Both players' inputs (pursuer v, w, evader v, w) at one state; `want` 0 computes only the
    pursuer's, 1 only the evader's (the other two are 0), 2 both."""
    grads, ttr, times, geo, bounds, tie_tol, hold, time_optimal = tables
    nt = times.shape[0]
    if time_optimal:
        t = min(t, _interp3(ttr, px, py, th, geo))
    t = min(max(t, 0.0), times[nt - 1])
    i1 = min(max(np.searchsorted(times, t), 1), nt - 1)
    i0 = i1 - 1
    wt = (t - times[i0]) / (times[i1] - times[i0])
    p0, p1, p2 = _interp4(grads, px, py, th, i0, wt, geo)
    tol = tie_tol * math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    uv = uw = dv = dw = 0.0
    if want != 1:
        # pursuer (minimiser): G_u = [[-1, py], [0, -px], [0, -1]]
        qv = -p0
        qw = py * p0 - px * p1 - p2
        uv = _bang(qv, tol, bounds[0], bounds[1], False)
        uw = _bang(qw, tol, bounds[2], bounds[3], False)
        if hold > 0:
            rest = min(max(0.0, bounds[0]), bounds[1])
            a = hold * (uv - rest)
            q0, q1, q2 = _interp4(grads, px - a, py, th, i0, wt, geo)
            uv = _land(qv, -q0, uv, rest)
            rest = min(max(0.0, bounds[2]), bounds[3])
            a = hold * (uw - rest)
            mx, my, mt = px + a * py, py - a * px, th - a
            q0, q1, q2 = _interp4(grads, mx, my, mt, i0, wt, geo)
            uw = _land(qw, my * q0 - mx * q1 - q2, uw, rest)
    if want != 0:
        # evader (maximiser): G_d = [[cos th, 0], [sin th, 0], [0, 1]]
        c, s = math.cos(th), math.sin(th)
        qv = c * p0 + s * p1
        qw = p2
        dv = _bang(qv, tol, bounds[4], bounds[5], True)
        dw = _bang(qw, tol, bounds[6], bounds[7], True)
        if hold > 0:
            rest = min(max(0.0, bounds[4]), bounds[5])
            a = hold * (dv - rest)
            q0, q1, q2 = _interp4(grads, px + a * c, py + a * s, th, i0, wt, geo)
            dv = _land(qv, c * q0 + s * q1, dv, rest)
            rest = min(max(0.0, bounds[6]), bounds[7])
            a = hold * (dw - rest)
            q0, q1, q2 = _interp4(grads, px, py, th + a, i0, wt, geo)
            dw = _land(qw, q2, dw, rest)
    return uv, uw, dv, dw


def _bang(q, tol, lo, hi, maximise):
    up, down = (hi, lo) if maximise else (lo, hi)
    if q > tol:
        return up
    if q < -tol:
        return down
    return min(max(0.0, lo), hi)


def _land(q, q2, u, rest):
    """The secant root where the switching function changes sign within the hold."""
    if q * q2 < 0:
        frac = min(max(q / (q - q2), 0.0), 1.0)
        return rest + (u - rest) * frac
    return u


def _axis(x, lo, h, size, periodic):
    """Grid.cell_weights for one coordinate: the two node indices and the upper weight."""
    pos = (x - lo) / h
    if periodic:
        # the clamp keeps the weights in [0, 1] where a huge angle leaves round-off
        pos = min(max(pos - size * math.floor(pos / size), 0.0), float(size))
    else:
        pos = min(max(pos, 0.0), size - 1.0)
    i0 = min(max(int(math.floor(pos)), 0), size - 1)
    w1 = pos - i0
    if periodic:
        i1 = i0 + 1 if i0 + 1 < size else 0
    else:
        i1 = min(i0 + 1, size - 1)
    return i0, i1, w1


def _interp3(table, px, py, th, geo):
    """Trilinear interpolation in a flat (nx, ny, nth) table."""
    lx, ly, lt, hx, hy, ht = geo[0], geo[1], geo[2], geo[3], geo[4], geo[5]
    nx, ny, nth = int(geo[6]), int(geo[7]), int(geo[8])
    a0, a1, wa = _axis(px, lx, hx, nx, False)
    b0, b1, wb = _axis(py, ly, hy, ny, False)
    c0, c1, wc = _axis(th, lt, ht, nth, True)
    out = 0.0
    for ra, fa in ((a0 * ny * nth, 1.0 - wa), (a1 * ny * nth, wa)):
        for rb, fb in ((ra + b0 * nth, 1.0 - wb), (ra + b1 * nth, wb)):
            out += fa * fb * ((1.0 - wc) * table[rb + c0] + wc * table[rb + c1])
    return out


def _interp4(grads, px, py, th, i0, wt, geo):
    """Quadrilinear interpolation of the flat gradient tube (T, nx, ny, nth, 3) between time
    slices i0 and i0 + 1 (weight wt on the second)."""
    lx, ly, lt, hx, hy, ht = geo[0], geo[1], geo[2], geo[3], geo[4], geo[5]
    nx, ny, nth = int(geo[6]), int(geo[7]), int(geo[8])
    a0, a1, wa = _axis(px, lx, hx, nx, False)
    b0, b1, wb = _axis(py, ly, hy, ny, False)
    c0, c1, wc = _axis(th, lt, ht, nth, True)
    sy = nth * 3
    sx = ny * sy
    st = nx * sx
    t0, t1 = i0 * st, (i0 + 1) * st
    x0, x1, y0, y1, z0, z1 = a0 * sx, a1 * sx, b0 * sy, b1 * sy, 3 * c0, 3 * c1
    f00, f01 = (1.0 - wt) * (1.0 - wa), (1.0 - wt) * wa
    f10, f11 = wt * (1.0 - wa), wt * wa
    v0, v1 = 1.0 - wb, wb
    # the eight (time, px, py) corners, each a pair of theta neighbours
    a = _pair(grads, t0 + x0 + y0, z0, z1, f00 * v0, wc)
    b = _pair(grads, t0 + x0 + y1, z0, z1, f00 * v1, wc)
    c = _pair(grads, t0 + x1 + y0, z0, z1, f01 * v0, wc)
    d = _pair(grads, t0 + x1 + y1, z0, z1, f01 * v1, wc)
    e = _pair(grads, t1 + x0 + y0, z0, z1, f10 * v0, wc)
    f = _pair(grads, t1 + x0 + y1, z0, z1, f10 * v1, wc)
    g = _pair(grads, t1 + x1 + y0, z0, z1, f11 * v0, wc)
    h = _pair(grads, t1 + x1 + y1, z0, z1, f11 * v1, wc)
    return (
        ((a[0] + b[0]) + (c[0] + d[0])) + ((e[0] + f[0]) + (g[0] + h[0])),
        ((a[1] + b[1]) + (c[1] + d[1])) + ((e[1] + f[1]) + (g[1] + h[1])),
        ((a[2] + b[2]) + (c[2] + d[2])) + ((e[2] + f[2]) + (g[2] + h[2])),
    )


def _pair(grads, row, z0, z1, weight, wc):
    f0, f1 = weight * (1.0 - wc), weight * wc
    r0, r1 = row + z0, row + z1
    return (
        f0 * grads[r0] + f1 * grads[r1],
        f0 * grads[r0 + 1] + f1 * grads[r1 + 1],
        f0 * grads[r0 + 2] + f1 * grads[r1 + 2],
    )


if AVAILABLE:
    _opts = dict(cache=True, nogil=True, error_model="numpy")
    _bang = numba.njit(inline="always", **_opts)(_bang)
    _land = numba.njit(inline="always", **_opts)(_land)
    _axis = numba.njit(inline="always", **_opts)(_axis)
    _interp3 = numba.njit(**_opts)(_interp3)
    _pair = numba.njit(inline="always", **_opts)(_pair)
    _interp4 = numba.njit(**_opts)(_interp4)
    query = numba.njit(**_opts)(query)
    _kernel = numba.njit(parallel=True, **_opts)(_kernel)
    evader_or_flee = numba.njit(parallel=True, **_opts)(evader_or_flee)


class UnicycleKernel:
    """The fused controls of a GamePolicy whose game is RelativeUnicycleGame."""

    def __init__(self, policy):
        game, grid = policy.game, policy.grid
        self.grads = on_huge_pages(np.asarray(policy.gradients, np.float32)).ravel()
        u, d = game.control_set, game.disturbance_set
        self.tables = (
            self.grads,
            np.ascontiguousarray(np.asarray(policy._ttr_table, np.float32)).ravel(),
            np.ascontiguousarray(np.asarray(policy.times, np.float64)),
            # lo, spacing, shape: one float array, as numba's parallel loops take no nested tuples
            np.array([*grid.lo, *grid.spacings, *grid.shape], np.float64),
            np.array(
                [u.lo[0], u.hi[0], u.lo[1], u.hi[1], d.lo[0], d.hi[0], d.lo[1], d.hi[1]],
                np.float64,
            ),
            float(policy.tie_tol),
            float(policy.hold or 0.0),
            bool(policy.time_optimal),
        )

    def __call__(self, x: np.ndarray, tau: np.ndarray, want: int):
        x = np.ascontiguousarray(x, np.float32).reshape(-1, 3)
        tau = np.ascontiguousarray(np.broadcast_to(tau, x.shape[:1]), np.float32)
        out_u = np.empty((x.shape[0], 2), np.float32)
        out_d = np.empty((x.shape[0], 2), np.float32)
        _kernel(x, tau, self.tables, want, out_u, out_d)
        return out_u, out_d

    def evader_or_flee(self, x, tau, extent: float, v_max: float, w_bounds, dt: float):
        """`evader_or_flee` on float32 arrays x (n, 3), tau (n,); returns (n, 2)."""
        out = np.empty((x.shape[0], 2), np.float32)
        evader_or_flee(x, tau, self.tables, extent, v_max, tuple(w_bounds), dt, out)
        return out


def on_huge_pages(a: np.ndarray) -> np.ndarray:
    """A C-ordered copy of `a` in memory the kernel is asked to back with 2 MiB pages.

    The queries of a batch land all over a ~300 MB tube, so with 4 KiB pages nearly every row
    read also misses the TLB; huge pages make the kernel about 15 % faster. Where the platform
    has no MADV_HUGEPAGE, or refuses it, the copy is on ordinary pages.
    """
    advice = getattr(mmap, "MADV_HUGEPAGE", None)
    if advice is None or a.nbytes < (4 << 20):
        return np.array(a, order="C")
    align = 2 << 20
    buf = mmap.mmap(-1, a.nbytes + align, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    try:
        buf.madvise(advice)
    except OSError:  # a kernel without transparent huge pages: ordinary pages then
        pass
    raw = np.frombuffer(buf, np.uint8)
    start = (-raw.ctypes.data) % align
    out = raw[start : start + a.nbytes].view(a.dtype).reshape(a.shape)
    out[...] = a
    return out
