"""The game evader's whole policy in one compiled loop (with hjreach's fused backend).

On the grid: hjreach.fused.query, the evader's held game input. Off it: evaders.game's
radial fallback (full speed, turning to head straight away from the pursuer), written here
again in scalar form; tests/test_evaders_game.py checks the two against each other.
"""

from __future__ import annotations

import math

import numba

from hjreach.fused import query

_TWO_PI = 2.0 * math.pi


@numba.njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def evader_controls(rel, tau, tables, extent, v_max, w_bounds, dt, out):
    """rel (n, 3) the evader in the pursuer's frame, tau (n,) time-to-go; fills out (n, 2)."""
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
