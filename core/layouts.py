"""The named obstacle layouts, in the episode frame (the pursuer starts at the origin facing +x):
their geometry, which the world (learning.world.obstacles) and the game played around them
(core.value_tube) share, and the box each solved game spans.

- "pillars": 16 pillars of radius 0.5 m on a 3 m lattice (+-1.5, +-4.5 m);
- "corridor": two walls 4 m apart along x;
- "room": a 12 x 12 m room with two interior walls.
"""

from __future__ import annotations

NAMED = ("pillars", "corridor", "room")
#: the layouts with a game solved around them, and the box (lo, hi) both agents' positions
#: span on its grid: the room's inside (its walls' inner faces are the grid's edges, so
#: neither agent can leave it and the grid's boundary condition is never read)
GAME_BOXES = {"room": ((-6.0, -6.0), (6.0, 6.0))}


def named(layout: str) -> tuple[list, list]:
    """(circles [cx, cy, r], boxes [cx, cy, hx, hy]) of a named layout."""
    if layout == "pillars":
        at = (-4.5, -1.5, 1.5, 4.5)
        return [[x, y, 0.5] for x in at for y in at], []
    if layout == "corridor":
        return [], [[0.0, 2.2, 12.0, 0.2], [0.0, -2.2, 12.0, 0.2]]
    if layout == "room":
        walls = [[0.0, 6.2, 6.4, 0.2], [0.0, -6.2, 6.4, 0.2], [6.2, 0.0, 0.2, 6.4],
                 [-6.2, 0.0, 0.2, 6.4]]  # fmt: skip
        inner = [[3.0, -1.0, 0.3, 1.5], [-2.5, 2.5, 1.5, 0.3]]
        return [], walls + inner
    raise ValueError(f"unknown layout {layout!r}; named: {', '.join(NAMED)}")


def shape(layout: str, dims: tuple[int, int]):
    """The layout's obstacles as one hjreach set over the two state dims `dims` (x, y)."""
    from hjreach.shapes import Cylinder, Rectangle, Union

    circles, boxes = named(layout)
    parts = [Cylinder((cx, cy), r, dims) for cx, cy, r in circles]
    parts += [Rectangle((cx - hx, cy - hy), (cx + hx, cy + hy), dims) for cx, cy, hx, hy in boxes]
    return parts[0] if len(parts) == 1 else Union(tuple(parts))
