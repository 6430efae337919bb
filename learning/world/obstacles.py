"""Static obstacles in the batched world: circles and axis-aligned boxes, a layout per episode.

Each environment holds its own layout in the episode's frame (the pursuer's initial frame:
the pursuer starts at the origin facing +x), as (field, slot, env) tensors like the world's
poses: circles (3, Kc, N) = [cx, cy, r] and boxes (4, Kb, N) = [cx, cy, hx, hy]. A slot left
empty (a random layout that found no room for it) is parked far outside the arena, where no
test can meet it, so every kernel reads every slot without a mask.

One geometric query serves motion and sight: `first_hit(p0, p1)`, the fraction of the segment
p0 -> p1 travelled before it first enters an obstacle (1 where it stays clear). A step's motion
is cut there (`cut_chords`: the agent stops just short of the obstacle it drove into, or stays
put where that would leave it within 0.5 mm of one, and the collision is counted), and the
camera sees the evader only where the segment between the two is clear. Not yet modelled:
capture is by distance alone (0.8 m reaches across a 0.4 m wall), and the privileged future
(the evader's plan, steered clear of obstacles where the evader steers) does not stop where the
evader would hit one.

Layouts (ObstacleConfig.layout):
- "random": `circles` + `boxes` obstacles, centres uniform in the arena [-extent, extent]^2,
  sized so that they cover about `density` of it, each `min_gap` clear of the others and of
  both spawn points (a slot with no room after 16 tries stays empty); a density [lo, hi]
  draws each episode's uniformly from that range, so a policy trained on it meets sparse
  and crowded layouts alike;
- the named layouts of core.layouts: "pillars", "corridor" and "room".
On the named layouts the evader's spawns are redrawn until they are `min_gap` clear.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from core.checks import ConfigError, check_choice, check_int, check_interval, check_number
from core.layouts import NAMED, named

LAYOUTS = ("random", *NAMED)
#: where an empty slot is parked: far outside any arena, so no segment or point meets it
PARKED = 1e6
#: how far short of an obstacle a blocked motion stops [m]
STOP_SHORT = 1e-3
_TRIES = 16
#: features per obstacle that Obstacles.nearest gives: [qx, qy, cx, cy, size, present]
OBSTACLE_DIM = 6
#: [m] how far a depth ray reaches (Observation.depth): the ZED 2's depth range is 0.3-20 m
DEPTH_REACH = 20.0


@dataclass(frozen=True)
class ObstacleConfig:
    layout: str = "random"
    circles: int = 4  # random layout: circle slots
    boxes: int = 4  # random layout: box slots
    # random layout: about this fraction of the arena is covered; [lo, hi]: per episode
    density: float | tuple[float, float] = 0.05
    extent: float = 8.0  # [m] random layout: the arena is [-extent, extent]^2
    min_gap: float = 0.5  # [m] between obstacles, and between an obstacle and a spawn point
    occlusion: bool = True  # the camera needs a clear line of sight

    def __post_init__(self) -> None:
        c = "ObstacleConfig"
        check_choice(c, "layout", self.layout, LAYOUTS)
        check_int(c, "circles", self.circles, 0, 256)
        check_int(c, "boxes", self.boxes, 0, 256)
        if self.layout == "random" and self.circles + self.boxes == 0:
            raise ConfigError(f"{c}: a random layout needs circles + boxes >= 1")
        if isinstance(self.density, (list, tuple)):
            lo, hi = check_interval(c, "density", self.density, 0.0, 0.5)
            if hi <= 0:
                raise ConfigError(f"{c}.density = {self.density!r}: its top must be above 0")
            object.__setattr__(self, "density", (lo, hi))
        else:
            check_number(c, "density", self.density, 0.0, 0.5, lo_open=True)
        check_number(c, "extent", self.extent, 0.0, 1e4, lo_open=True)
        check_number(c, "min_gap", self.min_gap, 0.0, 100.0)
        if not isinstance(self.occlusion, bool):
            raise ConfigError(f"{c}.occlusion = {self.occlusion!r} must be true or false")

    @classmethod
    def of(cls, value, owner: str = "WorldConfig.obstacles") -> ObstacleConfig | None:
        """None, an ObstacleConfig, a dict of its fields or a layout's name."""
        if value is None or isinstance(value, cls):
            return value
        if isinstance(value, str):
            return cls(layout=value)
        if isinstance(value, dict):
            unknown = sorted(set(value) - set(cls.__dataclass_fields__))
            if unknown:
                raise ConfigError(f"{owner}: unknown fields {', '.join(unknown)}")
            return cls(**value)
        raise ConfigError(
            f"{owner} = {value!r} must be a layout name ({', '.join(LAYOUTS)}), a dict of "
            "ObstacleConfig fields or null"
        )


def _parked(kc: int, kb: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Empty slots (float64): circles (3, kc, k) and boxes (4, kb, k) parked, of size 0."""
    circles, boxes = np.full((3, kc, k), PARKED), np.full((4, kb, k), PARKED)
    circles[2] = 0.0
    boxes[2:] = 0.0
    return circles, boxes


def _place_torch(u, ev, n_circles, area, extent, gap):
    """Obstacles.sample's placement in torch ops: u (slot, 4, try, k) uniforms, ev (2, k),
    area (k,) each slot's."""
    k = ev.shape[1]
    kw = dict(device=ev.device, dtype=ev.dtype)
    zeros = torch.zeros(1, k, **kw)
    px, py, pr = [zeros, ev[:1]], [zeros, ev[1:]], [zeros, zeros]
    circles, boxes = (
        torch.from_numpy(a).to(**kw) for a in _parked(n_circles, u.shape[0] - n_circles, k)
    )
    for slot in range(u.shape[0]):
        us = u[slot]
        cx, cy = (2 * us[0] - 1) * extent, (2 * us[1] - 1) * extent
        scale = 0.75 + 0.5 * us[2]
        if slot < n_circles:
            rho = torch.sqrt(area / math.pi) * scale
        else:
            ratio = 0.5 + 1.5 * us[3]  # side ratio hx / hy in [0.5, 2]
            hx = 0.5 * torch.sqrt(area * ratio) * scale
            hy = 0.5 * torch.sqrt(area / ratio) * scale
            rho = torch.sqrt(hx * hx + hy * hy)
        placed_x, placed_y, placed_r = torch.cat(px), torch.cat(py), torch.cat(pr)
        dx, dy = cx[:, None] - placed_x, cy[:, None] - placed_y  # (try, placed, k)
        room = (torch.sqrt(dx * dx + dy * dy) >= rho[:, None] + placed_r + gap).all(1)
        found = room.any(0) & (area > 0)  # an episode of density 0 has none
        first = room.to(torch.int8).argmax(0)[None]  # the first try with room

        def pick(t, first=first):
            return t.gather(0, first)[0]

        x, y = torch.where(found, pick(cx), PARKED), torch.where(found, pick(cy), PARKED)
        rho_k = torch.where(found, pick(rho), 0.0)
        if slot < n_circles:
            circles[0, slot], circles[1, slot], circles[2, slot] = x, y, rho_k
        else:
            j = slot - n_circles
            boxes[0, j], boxes[1, j] = x, y
            boxes[2, j] = torch.where(found, pick(hx), 0.0)
            boxes[3, j] = torch.where(found, pick(hy), 0.0)
        px.append(x[None])
        py.append(y[None])
        pr.append(rho_k[None])
    return circles, boxes


class Obstacles:
    """The layouts of N environments and the queries on them."""

    def __init__(self, config: ObstacleConfig, num_envs: int, *, device, dtype, generator):
        self.config = config
        self.generator = generator
        kw = dict(device=device, dtype=dtype)
        self._kw = kw
        if config.layout == "random":
            kc, kb = config.circles, config.boxes
            self._fixed = None
        else:
            circles, boxes = named(config.layout)
            kc, kb = len(circles), len(boxes)
            self._fixed = (
                torch.tensor(circles, **kw).T.reshape(3, kc, 1) if kc else None,
                torch.tensor(boxes, **kw).T.reshape(4, kb, 1) if kb else None,
            )
        self.circles, self.boxes = (torch.from_numpy(a).to(**kw) for a in _parked(kc, kb, num_envs))
        if self._fixed is not None:
            self.reset(torch.arange(num_envs, device=device))

    # ------------------------------------------------------------------ layouts
    @property
    def random(self) -> bool:
        return self._fixed is None

    def reset(self, idx: Tensor, layout: tuple[Tensor, Tensor] | None = None) -> None:
        """Put layouts (circles (3, Kc, k), boxes (4, Kb, k)) in the environments idx: the
        fixed one of a named layout, or random ones drawn by `sample`."""
        if self._fixed is not None:
            fc, fb = self._fixed
            if fc is not None:
                self.circles[:, :, idx] = fc
            if fb is not None:
                self.boxes[:, :, idx] = fb
            return
        self.circles[:, :, idx], self.boxes[:, :, idx] = layout

    def sample(self, evader_xy: Tensor, fused: bool = True) -> tuple[Tensor, Tensor]:
        """k random layouts (circles (3, Kc, k), boxes (4, Kb, k)), each clear of the pursuer
        at the origin and of its evader at evader_xy (2, k). Every slot tries _TRIES
        candidates and keeps the first with room (bounding circles min_gap apart, spawns as
        points); one loop over the environments (numba, on the CPU: about 4 us a layout at
        512 a call, the draws included; fused=False: the same placement in torch ops, 12 us
        and more)."""
        cfg, k = self.config, evader_xy.shape[1]
        n_slots = cfg.circles + cfg.boxes
        u = torch.rand(n_slots, 4, _TRIES, k, generator=self.generator,
                       device=evader_xy.device, dtype=torch.float64)  # fmt: skip
        ev = evader_xy.to(torch.float64)
        density = torch.full((k,), float(np.max(cfg.density)), dtype=torch.float64)
        if isinstance(cfg.density, tuple):  # drawn after the placement's, which stay as they were
            lo, hi = cfg.density
            draw = torch.rand(k, generator=self.generator, device=evader_xy.device,
                              dtype=torch.float64)  # fmt: skip
            density = lo + (hi - lo) * draw
        area = (density * (2 * cfg.extent) ** 2 / n_slots).to(ev.device)  # (k,) per slot
        if fused and kernels() is not None:
            circles, boxes = _parked(cfg.circles, cfg.boxes, k)
            kernels()[1](u.cpu().numpy(), ev.cpu().numpy(), cfg.circles, area.cpu().numpy(),
                         cfg.extent, cfg.min_gap, circles, boxes)  # fmt: skip
            circles, boxes = torch.from_numpy(circles), torch.from_numpy(boxes)
        else:
            circles, boxes = _place_torch(u, ev, cfg.circles, area, cfg.extent, cfg.min_gap)
        return circles.to(**self._kw), boxes.to(**self._kw)

    def resample_spawns(self, draw, k: int, rounds: int = 64) -> Tensor:
        """k spawns (3, k) from draw(k) whose evader is min_gap clear of the (fixed) layout."""
        rel = draw(k).clone()
        for _ in range(rounds):
            bad = self.clearance(rel[0], rel[1], envs=slice(0, 1)) < self.config.min_gap
            if not bool(bad.any()):
                return rel
            rel[:, bad] = draw(int(bad.sum()))
        raise ConfigError(
            f"layout {self.config.layout!r}: no evader spawn {self.config.min_gap:g} m clear "
            f"of the obstacles in {rounds} draws; widen WorldConfig.spawn_radius"
        )

    # ------------------------------------------------------------------ queries
    def clearance(self, x: Tensor, y: Tensor, envs=None) -> Tensor:
        """Signed distance of points (..., N) to the nearest obstacle of their environment
        (negative inside); envs selects the layouts' env columns (a slice of one broadcasts
        a fixed layout)."""
        c = self.circles if envs is None else self.circles[:, :, envs]
        b = self.boxes if envs is None else self.boxes[:, :, envs]
        x, y = x.unsqueeze(-2), y.unsqueeze(-2)  # (..., 1, N) against (slot, N)
        out = torch.full(torch.broadcast_shapes(x.shape[:-2] + x.shape[-1:]), math.inf,
                         device=x.device, dtype=x.dtype)  # fmt: skip
        if c.shape[1]:
            d = torch.hypot(x - c[0], y - c[1]) - c[2]
            out = torch.minimum(out, d.amin(-2))
        if b.shape[1]:
            qx, qy = (x - b[0]).abs() - b[2], (y - b[1]).abs() - b[3]
            outside = torch.hypot(qx.clamp(min=0), qy.clamp(min=0))
            d = outside + torch.maximum(qx, qy).clamp(max=0)
            out = torch.minimum(out, d.amin(-2))
        return out

    def first_hit(self, x0: Tensor, y0: Tensor, x1: Tensor, y1: Tensor, envs=None) -> Tensor:
        """Fraction t in [0, 1] of each segment (x0, y0) -> (x1, y1), shaped (..., N), before
        it first enters an obstacle of its environment (1: clear all the way); envs (an index
        tensor or slice) selects the environments the N segments belong to."""
        x0, y0 = x0.unsqueeze(-2), y0.unsqueeze(-2)
        dx, dy = x1.unsqueeze(-2) - x0, y1.unsqueeze(-2) - y0
        t = torch.ones(torch.broadcast_shapes(x0.shape[:-2] + x0.shape[-1:]),
                       device=x0.device, dtype=x0.dtype)  # fmt: skip
        c = self.circles if envs is None else self.circles[:, :, envs]
        b = self.boxes if envs is None else self.boxes[:, :, envs]
        if c.shape[1]:
            # |p0 + t d - c|^2 = r^2: a t^2 + 2 b t + c0 = 0, entering at the smaller root
            ox, oy = x0 - c[0], y0 - c[1]
            a = (dx * dx + dy * dy).clamp(min=1e-12)
            bb = ox * dx + oy * dy
            c0 = ox * ox + oy * oy - c[2] * c[2]
            disc = bb * bb - a * c0
            root = (-bb - disc.clamp(min=0).sqrt()) / a
            hit = (disc >= 0) & (root <= 1) & ((root >= 0) | (c0 < 0))
            t = torch.minimum(t, torch.where(hit, root.clamp(min=0), 1.0).amin(-2))
        if b.shape[1]:
            # slabs: the segment is inside the box for t in [max of entries, min of exits]
            tiny = 1e-12
            ix = 1.0 / torch.where(dx.abs() < tiny, tiny, dx)
            iy = 1.0 / torch.where(dy.abs() < tiny, tiny, dy)
            ax, bx = (b[0] - b[2] - x0) * ix, (b[0] + b[2] - x0) * ix
            ay, by = (b[1] - b[3] - y0) * iy, (b[1] + b[3] - y0) * iy
            enter = torch.maximum(torch.minimum(ax, bx), torch.minimum(ay, by))
            leave = torch.minimum(torch.maximum(ax, bx), torch.maximum(ay, by))
            hit = (enter <= leave) & (leave >= 0) & (enter <= 1) & (b[2] > 0)
            t = torch.minimum(t, torch.where(hit, enter.clamp(min=0), 1.0).amin(-2))
        return t

    def nearest(self, x: Tensor, y: Tensor, theta: Tensor, k: int) -> Tensor:
        """The k obstacles nearest each point (x, y) (N,) of its environment, as the body
        frame of heading theta sees them: (N, k, 6) = [qx, qy, cx, cy, size, present] with q
        the obstacle's nearest point, c its centre (both relative, in that frame), size its
        bounding radius, nearest first. Slots that are empty, or missing where the layout has
        fewer than k obstacles, are all zeros (present = 0). Lengths are in metres."""
        offsets, clear, size = [], [], []
        c, b = self.circles, self.boxes
        if c.shape[1]:
            dx, dy = c[0] - x, c[1] - y
            dist = torch.hypot(dx, dy).clamp(min=1e-9)
            toward = 1 - c[2] / dist  # the circle's point nearest the agent
            offsets.append(torch.stack((dx * toward, dy * toward, dx, dy)))
            clear.append(dist - c[2])
            size.append(c[2])
        if b.shape[1]:
            dx, dy = b[0] - x, b[1] - y
            # the box's point nearest the agent: the agent clamped into the box
            qx = torch.maximum(b[0] - b[2], torch.minimum(x, b[0] + b[2])) - x
            qy = torch.maximum(b[1] - b[3], torch.minimum(y, b[1] + b[3])) - y
            offsets.append(torch.stack((qx, qy, dx, dy)))
            clear.append(torch.hypot(qx, qy))
            size.append(torch.hypot(b[2], b[3]))
        if not offsets:
            return x.new_zeros(x.shape[0], k, 6)
        off, clear, size = torch.cat(offsets, 1), torch.cat(clear), torch.cat(size)  # (4, S, N)
        present = (size > 0) & (off[2].abs() < PARKED / 2)
        clear = torch.where(present, clear, math.inf)
        m = min(k, clear.shape[0])
        order = clear.topk(m, dim=0, largest=False).indices  # (m, N)
        off = off.gather(1, order.expand(4, -1, -1))
        size, present = size.gather(0, order), present.gather(0, order)
        cos, sin = torch.cos(theta), torch.sin(theta)
        bx, by = off[0::2], off[1::2]  # (2, m, N): q and c
        fx, fy = cos * bx + sin * by, cos * by - sin * bx
        keep = present.to(x.dtype)
        feats = torch.stack((fx[0], fy[0], fx[1], fy[1], size, torch.ones_like(size)), -1)
        feats = (feats * keep.unsqueeze(-1)).transpose(0, 1)  # (N, m, 6)
        if m < k:
            feats = torch.cat((feats, feats.new_zeros(x.shape[0], k - m, 6)), 1)
        return feats

    def steered_plan(self, state: Tensor, plan: Tensor, grid: Tensor, reach: float,
                     dt: float) -> Tensor | None:  # fmt: skip
        """evaders.steer.steer_plan of plans (N, n, 2) from states (N, 3), its turns `grid`
        and its rays `reach` long, in one compiled loop over the environments (in torch it
        costs about two ray fans and 40 kernels a step, which the privileged future pays for
        every step of its horizon), or None off the CPU or without numba. Its arithmetic is
        float64 whatever the world's dtype: a ray that grazes an obstacle to round-off may
        decide otherwise than torch's would."""
        if state.device.type != "cpu" or kernels() is None:
            return None
        if plan.shape[0] != self.circles.shape[2]:  # row e is environment e's layout
            raise ValueError(f"steered_plan: {plan.shape[0]} plans for {self.circles.shape[2]} "
                             "environments")  # fmt: skip
        out = np.empty(tuple(plan.shape), np.float64)
        kernels()[3](state.T.double().contiguous().numpy(), plan.double().contiguous().numpy(),
                     grid.double().numpy(), float(reach), float(dt), self.circles.numpy(),
                     self.boxes.numpy(), out)  # fmt: skip
        return torch.from_numpy(out).to(plan.dtype)

    def fan(self, x: Tensor, y: Tensor, heading: Tensor, reach: float, envs: Tensor | None = None,
            fused: bool = True) -> Tensor:  # fmt: skip
        """first_hit of K rays per point, `reach` long from (x, y) (n,) along heading (K, n):
        (K, n); envs (n,) an index tensor of the environments the points are in (default all,
        n = N). fused: one numba loop over the points on the CPU (first_hit in torch costs ~30
        kernels a call, which a steering evader pays every step); else first_hit, the same
        numbers."""
        if fused and x.device.type == "cpu" and kernels() is not None:
            idx = torch.arange(x.shape[0]) if envs is None else envs
            out = np.empty(tuple(heading.shape), np.float64)
            kernels()[2](x.numpy(), y.numpy(), heading.contiguous().numpy(), float(reach),
                         self.circles.numpy(), self.boxes.numpy(), idx.numpy(), out)  # fmt: skip
            return torch.from_numpy(out).to(x.dtype)
        ends = (x + reach * torch.cos(heading), y + reach * torch.sin(heading))
        return self.first_hit(x.expand_as(heading), y.expand_as(heading), *ends, envs=envs)


def cut_chords(obstacles: Obstacles, x0, y0, x1, y1) -> tuple[Tensor, Tensor, Tensor]:
    """Chords (x0, y0) -> (x1, y1) cut STOP_SHORT before their first hit: (x, y, kept), kept
    the fraction of each chord travelled (1 where clear). An agent whose end point would be
    closer than STOP_SHORT / 2 to an obstacle stays put instead: 1 mm along a grazing chord is
    far less off the face, and a chord that stops just short of one ends on it once rounded
    to float32. So every step starts at least that clear, where the hit test is unambiguous,
    and an agent can leave any way it turns."""
    t = obstacles.first_hit(x0, y0, x1, y1)
    dx, dy = x1 - x0, y1 - y0
    kept = (t - STOP_SHORT / torch.hypot(dx, dy).clamp(min=1e-12)).clamp(min=0)
    kept = torch.where(t < 1, kept, 1.0)
    x, y = torch.where(t < 1, x0 + kept * dx, x1), torch.where(t < 1, y0 + kept * dy, y1)
    near = obstacles.clearance(x, y) < STOP_SHORT / 2
    kept = torch.where(near, 0.0, kept)
    return torch.where(near, x0, x), torch.where(near, y0, y), kept


# ---------------------------------------------------------------------- the fused CPU step
# The step's queries in torch cost ~40 kernels over (agent, slot, env) tensors (2.7 ms of a
# 6.8 ms step at 4096 envs and 8 obstacles); one compiled loop over the environments does the
# cut and the line of sight while each layout is in cache. Same formulas as first_hit, in
# float64 whatever the world's dtype (tests/test_world_obstacles.py compares the two).


def _hit(x0, y0, dx, dy, circles, boxes, e, margin):
    """(first_hit of one segment, whether any obstacle comes within margin of its bounding
    box: where none does, its end point is margin clear of all)."""
    t, close = 1.0, False
    a = max(dx * dx + dy * dy, 1e-12)
    # the segment's bounding box, grown by margin: an obstacle whose own box misses it is skipped
    lo_x, hi_x = min(x0, x0 + dx) - margin, max(x0, x0 + dx) + margin
    lo_y, hi_y = min(y0, y0 + dy) - margin, max(y0, y0 + dy) + margin
    for j in range(circles.shape[1]):
        cx, cy, r = float(circles[0, j, e]), float(circles[1, j, e]), float(circles[2, j, e])
        if (cx + r < lo_x) | (cx - r > hi_x) | (cy + r < lo_y) | (cy - r > hi_y):
            continue
        close = True
        ox, oy = x0 - cx, y0 - cy
        b = ox * dx + oy * dy
        c0 = ox * ox + oy * oy - r * r
        disc = b * b - a * c0
        if disc >= 0:
            root = (-b - math.sqrt(disc)) / a
            if root <= 1 and (root >= 0 or c0 < 0):
                t = min(t, max(root, 0.0))
    for j in range(boxes.shape[1]):
        cx, cy = float(boxes[0, j, e]), float(boxes[1, j, e])
        hx, hy = float(boxes[2, j, e]), float(boxes[3, j, e])
        if (hx <= 0) | (cx + hx < lo_x) | (cx - hx > hi_x) | (cy + hy < lo_y) | (cy - hy > hi_y):
            continue
        close = True
        ix = 1.0 / (dx if abs(dx) >= 1e-12 else 1e-12)
        iy = 1.0 / (dy if abs(dy) >= 1e-12 else 1e-12)
        ax, bx = (cx - hx - x0) * ix, (cx + hx - x0) * ix
        ay, by = (cy - hy - y0) * iy, (cy + hy - y0) * iy
        enter = max(min(ax, bx), min(ay, by))
        leave = min(max(ax, bx), max(ay, by))
        if enter <= leave and leave >= 0 and enter <= 1:
            t = min(t, max(enter, 0.0))
    return t, close


def _near(x, y, margin, circles, boxes, e):
    """Whether the point of environment e is closer than margin to an obstacle."""
    for j in range(circles.shape[1]):
        dx, dy = x - float(circles[0, j, e]), y - float(circles[1, j, e])
        reach = float(circles[2, j, e]) + margin
        if abs(dx) < reach and abs(dy) < reach and math.sqrt(dx * dx + dy * dy) < reach:
            return True
    for j in range(boxes.shape[1]):
        qx = abs(x - float(boxes[0, j, e])) - float(boxes[2, j, e])
        qy = abs(y - float(boxes[1, j, e])) - float(boxes[3, j, e])
        if qx < margin and qy < margin:
            ox, oy = max(qx, 0.0), max(qy, 0.0)
            if math.sqrt(ox * ox + oy * oy) + min(max(qx, qy), 0.0) < margin:
                return True
    return False


def _obstruct_kernel(pose, xy0, circles, boxes, collided, kept, sight, blocked):
    """cut_chords on both agents' chords xy0 -> pose, in place; flags collided (2, N) and
    writes the fraction kept (2, N); where `sight`, flags blocked (N,) lines of sight between
    the positions reached."""
    for e in range(pose.shape[2]):
        for k in range(2):
            x0, y0 = float(xy0[0, k, e]), float(xy0[1, k, e])
            dx, dy = float(pose[0, k, e]) - x0, float(pose[1, k, e]) - y0
            t, close = _hit(x0, y0, dx, dy, circles, boxes, e, STOP_SHORT / 2)
            keep = 1.0
            if t < 1:
                keep = max(t - STOP_SHORT / max(math.sqrt(dx * dx + dy * dy), 1e-12), 0.0)
            if t < 1:
                pose[0, k, e], pose[1, k, e] = x0 + keep * dx, y0 + keep * dy
            # read back in the world's dtype: the position the next step starts at
            x, y = float(pose[0, k, e]), float(pose[1, k, e])
            if close and _near(x, y, STOP_SHORT / 2, circles, boxes, e):
                keep = 0.0
                pose[0, k, e], pose[1, k, e] = xy0[0, k, e], xy0[1, k, e]
            collided[k, e] = keep < 1
            kept[k, e] = keep
        if sight:
            xp, yp = float(pose[0, 0, e]), float(pose[1, 0, e])
            ex, ey = float(pose[0, 1, e]) - xp, float(pose[1, 1, e]) - yp
            blocked[e] = _hit(xp, yp, ex, ey, circles, boxes, e, 0.0)[0] < 1


def _place(u, ev, n_circles, area, extent, gap, circles, boxes):
    """_place_torch's placement, one environment at a time; fills circles and boxes."""
    n_slots, tries, k = u.shape[0], u.shape[2], u.shape[3]
    px, py, pr = np.zeros(n_slots + 2), np.zeros(n_slots + 2), np.zeros(n_slots + 2)
    for e in range(k):
        if area[e] <= 0:  # an episode of density 0: every slot stays parked
            continue
        r0 = math.sqrt(area[e] / math.pi)
        px[1], py[1] = ev[0, e], ev[1, e]
        n = 2
        for slot in range(n_slots):
            for t in range(tries):
                cx, cy = (2 * u[slot, 0, t, e] - 1) * extent, (2 * u[slot, 1, t, e] - 1) * extent
                scale = 0.75 + 0.5 * u[slot, 2, t, e]
                hx = hy = 0.0
                if slot < n_circles:
                    rho = r0 * scale
                else:
                    ratio = 0.5 + 1.5 * u[slot, 3, t, e]
                    hx = 0.5 * math.sqrt(area[e] * ratio) * scale
                    hy = 0.5 * math.sqrt(area[e] / ratio) * scale
                    rho = math.sqrt(hx * hx + hy * hy)
                room = True
                for q in range(n):
                    dx, dy = cx - px[q], cy - py[q]
                    if math.sqrt(dx * dx + dy * dy) < rho + pr[q] + gap:
                        room = False
                        break
                if room:
                    if slot < n_circles:
                        circles[0, slot, e], circles[1, slot, e], circles[2, slot, e] = cx, cy, rho
                    else:
                        j = slot - n_circles
                        boxes[0, j, e], boxes[1, j, e] = cx, cy
                        boxes[2, j, e], boxes[3, j, e] = hx, hy
                    px[n], py[n], pr[n] = cx, cy, rho
                    n += 1
                    break


def _fan_kernel(x, y, heading, reach, circles, boxes, envs, out):
    """Obstacles.fan: out (K, n) the first_hit of each ray of each point."""
    for i in range(x.shape[0]):
        x0, y0, e = float(x[i]), float(y[i]), envs[i]
        for k in range(heading.shape[0]):
            h = float(heading[k, i])
            out[k, i] = _hit(x0, y0, reach * math.cos(h), reach * math.sin(h), circles, boxes,
                             e, 0.0)[0]  # fmt: skip


def _steer_kernel(state, plan, grid, reach, dt, circles, boxes, out):
    """evaders.steer.steer_plan, one environment at a time: out (N, n, 2) the plan (N, n, 2)
    flown from state (3, N), each command kept while the ray ahead is clear, else the turn
    of [command, *grid] whose ray runs clear the longest (ties: nearest the command, then the
    first), at the speed times the share clear; the state follows by exact arcs."""
    two_pi = 2.0 * math.pi
    for e in range(plan.shape[0]):
        x, y, th = float(state[0, e]), float(state[1, e]), float(state[2, e])
        for k in range(plan.shape[1]):
            v, w = float(plan[e, k, 0]), float(plan[e, k, 1])
            h = th + w * dt
            ahead = _hit(x, y, reach * math.cos(h), reach * math.sin(h), circles, boxes, e,
                         0.0)[0]  # fmt: skip
            if ahead < 1.0:
                best_w, best_free, best = w, ahead, ahead
                for j in range(grid.shape[0]):
                    wj = float(grid[j])
                    hj = th + wj * dt
                    free = _hit(x, y, reach * math.cos(hj), reach * math.sin(hj), circles,
                                boxes, e, 0.0)[0]  # fmt: skip
                    score = free - 1e-3 * abs(wj - w)
                    if score > best:
                        best_w, best_free, best = wj, free, score
                w, v = best_w, v * best_free
            out[e, k, 0], out[e, k, 1] = v, w
            half = 0.5 * dt * w
            chord = v * dt * (math.sin(half) / half if half != 0.0 else 1.0)
            x += chord * math.cos(th + half)
            y += chord * math.sin(th + half)
            th += 2.0 * half
            th -= two_pi * math.floor((th + math.pi) / two_pi)


@functools.cache
def kernels() -> tuple | None:
    """(obstruct, place, fan, steer) compiled by numba on first use (cached on disk), or None
    without numba: the world imports numba only where it has obstacles."""
    try:
        import numba
    except ImportError:  # the torch paths serve
        return None
    opts = dict(cache=True, nogil=True, error_model="numpy")
    global _hit, _near
    _hit = numba.njit(inline="always", **opts)(_hit)
    _near = numba.njit(inline="always", **opts)(_near)
    return tuple(
        numba.njit(**opts)(k) for k in (_obstruct_kernel, _place, _fan_kernel, _steer_kernel)
    )
