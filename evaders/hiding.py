"""The hiding evader: among obstacles, it runs to the nearest place the pursuer cannot see.

Every obstacle offers hiding spots just behind it as seen from the pursuer (`spots`). A spot is
worth running to where the pursuer cannot see it, the evader reaches it sooner than the
pursuer could along the straight line (which the obstacle blocks: the pursuer's way is longer)
and the evader's own straight way there is clear; of those it takes the nearest. While the
pursuer sees it (the segment between them is clear) it runs there at full speed; once hidden
it keeps to the spot, which moves round the obstacle as the pursuer does, slowing as it
arrives. With no spot worth it, or in the open field, it flees straight away from the pursuer.
Its way is steered clear of obstacles (evaders.steer).

Reactive: its privileged future is the rollout with the pursuer held still (evaders.base).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from core.checks import check_number
from core.unicycle import track_velocity
from evaders.base import EvaderObs, ReactiveEvader
from evaders.game import flee_radially
from evaders.steer import steer_clear


@dataclass(frozen=True)
class HidingEvaderConfig:
    margin: float = 0.6  # [m] how far behind an obstacle's far edge the spot lies

    def __post_init__(self) -> None:
        check_number("HidingEvaderConfig", "margin", self.margin, 0.0, 100.0)


class HidingEvader(ReactiveEvader):
    def __init__(self, **params):
        self.config = HidingEvaderConfig(**params)

    def spots(self, obs: EvaderObs) -> tuple[Tensor, Tensor, Tensor]:
        """(x, y, real), each (K, N): hiding spots from the pursuer's position, and which are
        an obstacle's (not an empty slot's). A circle's lies
        `margin` beyond it on the line from the pursuer through its centre; a box offers three
        along its far side from the pursuer (across its short axis: at its middle and a fifth
        of its length from each end), for a long wall hides much more than its middle."""
        ob, m = self.spec.obstacles, self.config.margin
        px, py = obs.pursuer[:, 0], obs.pursuer[:, 1]
        xs, ys, real = [], [], []
        c = ob.circles
        if c.shape[1]:
            dx, dy = c[0] - px, c[1] - py
            norm = torch.hypot(dx, dy).clamp(min=1e-6)
            xs.append(c[0] + (c[2] + m) * dx / norm)
            ys.append(c[1] + (c[2] + m) * dy / norm)
            real.append(c[2] > 0)
        b = ob.boxes
        if b.shape[1]:
            along_x = b[2] >= b[3]  # the long axis is x: the far side is across y
            far_x = b[0] + torch.where(b[0] >= px, 1.0, -1.0) * (b[2] + m)
            far_y = b[1] + torch.where(b[1] >= py, 1.0, -1.0) * (b[3] + m)
            for f in (-0.6, 0.0, 0.6):
                xs.append(torch.where(along_x, b[0] + f * b[2], far_x))
                ys.append(torch.where(along_x, far_y, b[1] + f * b[3]))
                real.append(b[2] > 0)
        return torch.cat(xs), torch.cat(ys), torch.cat(real)

    def policy(self, obs: EvaderObs) -> Tensor:
        lim, dt = self.spec.limits, obs.dt
        ob = self.spec.obstacles
        flee = flee_radially(obs.rel_evader, lim, dt)
        if ob is None:
            return flee
        e, p = obs.evader, obs.pursuer
        sx, sy, real = self.spots(obs)
        ex, ey = e[:, 0].expand_as(sx), e[:, 1].expand_as(sx)
        mine = torch.hypot(sx - ex, sy - ey)
        theirs = torch.hypot(sx - p[:, 0], sy - p[:, 1])
        first = mine / lim.v_max < theirs / self.spec.pursuer_limits.v_max
        px, py = p[:, 0].expand_as(sx), p[:, 1].expand_as(sx)
        hidden = ob.first_hit(px, py, sx, sy) < 1.0
        worth = first & hidden & real & (ob.first_hit(ex, ey, sx, sy) >= 1.0)
        best = torch.where(worth, mine, torch.inf).argmin(0, keepdim=True)
        found = worth.gather(0, best)[0]
        gx, gy = sx.gather(0, best)[0], sy.gather(0, best)[0]
        to_x, to_y = gx - e[:, 0], gy - e[:, 1]
        dist = torch.hypot(to_x, to_y).clamp(min=1e-9)
        seen = ob.first_hit(p[:, 0], p[:, 1], e[:, 0], e[:, 1]) >= 1.0
        speed = torch.where(seen, lim.v_max, torch.clamp(dist / dt, max=lim.v_max))
        d = torch.stack((to_x, to_y), -1) * (speed / dist).unsqueeze(-1)
        u = torch.where(found.unsqueeze(-1), track_velocity(d, e[:, 2], lim, dt), flee)
        return steer_clear(ob, e, u, lim, dt)
