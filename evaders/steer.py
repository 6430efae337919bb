"""Steering clear of obstacles: a scripted evader's command, turned away from what lies ahead.

The scripted evaders (random, Dubins) draw their commands without looking at the world; among
obstacles they would grind against the first wall they meet. `steer_clear` keeps the commanded
turn while the ray ahead (the heading after this step's turn, `lookahead` seconds at full
speed) is clear, and otherwise takes, of `turns` evenly spaced turn rates, the one whose ray
runs clear the longest (ties: the one nearest the command; the command itself counts), at the
commanded speed times the share of that ray that is clear (where no way is clear it slows
down and turns on the spot). The obstacles are the world's (learning.world.obstacles.Obstacles,
read through its `fan` of rays), so the filter depends on the evader's own state alone: its
plan (the privileged future) is the filtered rollout of the drawn commands, exact whatever the
pursuer does while the evader touches no obstacle (the rollout does not stop at one, as the
world does).
"""

from __future__ import annotations

import torch
from torch import Tensor

from core.unicycle import UnicycleLimits, arc_step

LOOKAHEAD_S = 1.0  # [s] the ray ahead spans this long at full speed (2.5 m for the SPEC evader)
TURNS = 9


def steer_clear(obstacles, state: Tensor, u: Tensor, limits: UnicycleLimits, dt: float,
                lookahead: float = LOOKAHEAD_S, turns: int = TURNS,
                fused: bool = True) -> Tensor:  # fmt: skip
    """The commands u (N, 2) of evaders at states (N, 3), turned where the ray ahead is
    blocked; only those environments cast the other turns' rays (Obstacles.fan). fused: the
    world's compiled loop where it has one (steer_plan of one step), the same choices."""
    if fused:
        return steer_plan(obstacles, state, u[:, None], limits, dt, lookahead, turns)[:, 0]
    reach = limits.v_max * lookahead
    x, y, theta, w = state[:, 0], state[:, 1], state[:, 2], u[:, 1]
    ahead = obstacles.fan(x, y, (theta + w * dt)[None], reach)[0]
    blocked = (ahead < 1.0).nonzero().squeeze(1)
    if not blocked.numel():
        return u
    grid = torch.linspace(limits.w[0], limits.w[1], turns, device=u.device, dtype=u.dtype)
    wb = w[blocked]
    cand = torch.cat((wb[None], grid[:, None].expand(-1, wb.shape[0])))  # (1 + turns, k)
    free = obstacles.fan(x[blocked], y[blocked], theta[blocked] + cand * dt, reach, envs=blocked)
    best = (free - 1e-3 * (cand - wb).abs()).argmax(0, keepdim=True)
    out = u.clone()
    out[blocked, 1] = cand.gather(0, best)[0]
    out[blocked, 0] *= free.gather(0, best)[0]  # no way clear: slow down, turning on the spot
    return out


def steer_plan(obstacles, state: Tensor, plan: Tensor, limits: UnicycleLimits, dt: float,
               lookahead: float = LOOKAHEAD_S, turns: int = TURNS) -> Tensor:  # fmt: skip
    """A drawn plan (N, n, 2) as `steer_clear` will fly it from states (N, 3): step by step,
    each command filtered at the state the filtered ones before it reach; in the world's
    compiled loop over environments where it has one (learning.world.obstacles.steered_plan)."""
    steered = getattr(obstacles, "steered_plan", None)
    if steered is not None:
        grid = torch.linspace(limits.w[0], limits.w[1], turns, dtype=plan.dtype)
        out = steered(state, plan, grid, limits.v_max * lookahead, dt)
        if out is not None:
            return out
    out = []
    for k in range(plan.shape[1]):  # a loop over the horizon, never over environments
        u = steer_clear(obstacles, state, plan[:, k], limits, dt, lookahead, turns, fused=False)
        out.append(u)
        state = arc_step(state, u, dt)
    return torch.stack(out, 1)
