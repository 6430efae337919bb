"""Reach-avoid: a target to reach and a set to stay out of, static or moving.

With l the target's signed distance (negative inside) and a the avoid set's (negative inside),
the reach-avoid value in time-to-go solves the variational inequality (Fisac et al., 2015,
"Reach-avoid problems with time-varying dynamics, targets and constraints")

    max( -a(x, tau) - V,  min( l(x, tau) - V,  dV/dtau - H(x, grad V) ) ) = 0,

so V <= 0 where the minimiser can reach the target within tau while the state never enters
the avoid set, whatever the maximiser does. Discretised as every level-set toolbox does
(hj_reachability's value postprocessor, helperOC's obstacles, OptimizedDP's
minVWithVTarget / maxVWithObstacle): after each full Runge-Kutta step to tau_n, the value is
held at or below the target and at or above the negated avoid distance,

    V <- max( min(V, l(., tau_n)), -a(., tau_n) ),

and the first slice is max(l, -a). Static sets are evaluated once, on the dims they read
alone, and read each step as broadcasts (two elementwise operations fused into the step's
last pass); a moving set is evaluated on the grid's broadcast axes inside the compiled loop,
at the step's own time-to-go.

The tube mode's min(0, H) says a state that can reach within tau can within any longer tau,
which holds only for sets that do not move; with a moving set the solve takes mode "set",
where the projection alone makes the value a tube. In the tube mode with a static target the
hold below the target is implied: the value never rises above its first slice max(l, -a), so
max(min(V, l), -a) = max(V, -a) and only the avoid floor is read each step (on the
first-order scheme, whose step is a few reads per point, the second array cost 10 % more).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from hjreach.grid import Grid
from hjreach.shapes import Shape, avoid_values, target_values


@dataclass(frozen=True)
class Constraints:
    """The sets a reach-avoid solve holds its value to: `target` and (optionally) `avoid`."""

    target: Shape
    avoid: Shape | None = None
    tube: bool = False  # the solve's mode is "tube"

    @property
    def moving(self) -> bool:
        return self.target.moving or (self.avoid is not None and self.avoid.moving)

    @property
    def holds_target(self) -> bool:
        """Whether each step holds the value below the target (implied in a static tube)."""
        return self.target.moving or not self.tube

    @property
    def kind(self) -> tuple:
        """What the compiled step depends on: the moving sets themselves (evaluated inside
        it), whether there are static ones (their values are arguments) and the dims each
        static one reads (its argument's extent: 1 along the others)."""
        avoid = self.avoid
        return (
            self.target if self.target.moving else None,
            avoid if avoid is not None and avoid.moving else None,
            self.holds_target,
            avoid is not None,
            tuple(shape.reads for shape, _ in self._static()),
        )

    def _static(self) -> list[tuple[Shape, int]]:
        """The static sets the step reads, each with the sign its argument takes."""
        out = []
        if self.holds_target and not self.target.moving:
            out.append((self.target, 1))
        if self.avoid is not None and not self.avoid.moving:
            out.append((self.avoid, -1))
        return out

    def initial(self, grid: Grid) -> np.ndarray:
        """The first slice, max(l, -a), checked to hold some state that is already done."""
        values = target_values(self.target, grid)
        if self.avoid is None:
            return values
        values = np.maximum(values, -avoid_values(self.avoid, grid))
        if not np.any(values <= 0):
            raise ValueError(
                f"the target {self.target.to_config()} lies inside the avoid set "
                f"{self.avoid.to_config()} at every grid point"
            )
        return values

    def static_arrays(self, grid: Grid, order: tuple[int, ...]) -> tuple:
        """The static sets' distances in storage order, the compiled step's extra arguments
        (the target's, then the avoid set's negated, each only if it does not move), each
        on the dims it reads alone: a set in (px, py) of a 51 x 51 x 36 game is 51 x 51 x 1,
        which the step reads as a broadcast (the first-order scheme's step is a few reads
        per point, so a full second array cost it 10-30 %)."""
        stored = grid.permuted(order)
        axes = [
            np.asarray(ax, np.float64).reshape([-1 if j == i else 1 for j in range(grid.ndim)])
            for i, ax in enumerate(stored.axes)
        ]
        cols = [axes[order.index(i)] for i in range(grid.ndim)]
        out = []
        for shape, sign in self._static():
            values = sign * np.asarray(shape._sdf(cols, 0.0, np), np.float32)
            extent = static_shape(shape.reads, stored.shape, order)
            out.append(jnp.asarray(np.broadcast_to(values, extent)))
        return tuple(out)


def static_shape(reads, stored_shape, order) -> tuple[int, ...]:
    """A static set's argument shape in storage order: full along the dims it reads."""
    return tuple(n if order[j] in reads else 1 for j, n in enumerate(stored_shape))


def make_project(kind: tuple, cols):
    """project(values, tau, *static) -> values held to the sets; `cols` are the stored grid's
    broadcast coordinates, one per game dimension. `kind` is Constraints.kind."""
    moving_target, moving_avoid, holds_target, has_avoid, _ = kind

    def project(values, tau, *static):
        static = list(static)
        if holds_target:
            if moving_target is None:
                target = static.pop(0)
            else:
                target = moving_target._sdf(cols, tau, jnp)
            values = jnp.minimum(values, target)
        if has_avoid:
            if moving_avoid is None:
                floor = static.pop(0)
            else:
                floor = -moving_avoid._sdf(cols, tau, jnp)
            values = jnp.maximum(values, floor)
        return values

    return project
