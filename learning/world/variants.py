"""Named world variants (SPEC "World variants"): each a set of overrides of the world and of the
pursuer's filter, naming one assumption that a conclusion of the paper may rest on.

    v = variant("legged")                 # Variant(name, why, world={"lag_tau": 0.3}, kalman={})
    v = variant("blind", world_overrides(["capture_radius=1.0"]))   # with --world overrides

The game agents and the HJI oracle follow the world (the 5-D lagged game where lag_tau > 0),
so a variant never names them. Studies take `--variant NAME` and `--world KEY=VALUE`; the
overrides are part of every stage key that they reach (studies.plan).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields

from evaders.checks import ConfigError
from learning.world.env import WorldConfig
from learning.world.sensing import KalmanConfig

#: what a run owns itself; a variant may not override it
RUN_FIELDS = ("num_envs", "seed", "auto_reset", "device", "future_steps", "stagger_start")
WORLD_FIELDS = tuple(f.name for f in fields(WorldConfig) if f.name not in RUN_FIELDS)
KALMAN_FIELDS = tuple(f.name for f in fields(KalmanConfig))


def spawn_prior_var(world: WorldConfig | None = None) -> tuple[float, float, float]:
    """The variances of the evader's spawn distribution in the pursuer's frame (r ~ U[r0, r1],
    bearing ~ U[b0, b1], heading = bearing): E[px^2], E[py^2] and var(theta) for the full
    circle of bearings, where the mean is the origin. A filter that starts at the mean with
    these variances knows only what the spawn rule tells it."""
    world = world or WorldConfig()
    r0, r1 = world.spawn_radius
    r2 = (r1**3 - r0**3) / (3 * (r1 - r0))  # E[r^2]
    b0, b1 = world.spawn_bearing
    return (r2 / 2, r2 / 2, (b1 - b0) ** 2 / 12)


SPAWN_PRIOR = "spawn"  # an initial_var that stands for spawn_prior_var() of the variant's world


@dataclass(frozen=True)
class Variant:
    """Overrides checked when made: a bad name or value fails here, before anything runs.
    kalman["initial_var"] = SPAWN_PRIOR is resolved against the variant's own world."""

    name: str
    why: str
    world: Mapping = field(default_factory=dict)  # WorldConfig fields
    kalman: Mapping = field(default_factory=dict)  # KalmanConfig fields of the pursuer's filter

    def __post_init__(self) -> None:
        check_overrides(f"variant {self.name!r} world", self.world, WORLD_FIELDS)
        check_overrides(f"variant {self.name!r} kalman", self.kalman, KALMAN_FIELDS)
        world, kalman = dict(self.world), dict(self.kalman)
        spawn_prior = kalman.get("initial_var") == SPAWN_PRIOR
        try:
            built = WorldConfig(**world)
            if spawn_prior:
                kalman["initial_var"] = spawn_prior_var(built)
            KalmanConfig(**kalman)
        except (TypeError, ValueError) as e:  # ConfigError is a ValueError
            raise ConfigError(f"variant {self.name!r}: {e}") from None
        object.__setattr__(self, "world", world)
        object.__setattr__(self, "kalman", kalman)
        object.__setattr__(self, "_spawn_prior", spawn_prior)

    def with_world(self, overrides: Mapping) -> Variant:
        """The variant with more world overrides (--world), named after them; a spawn prior
        follows the new world's spawn rule."""
        if not overrides:
            return self
        extra = ",".join(f"{k}={json.dumps(v)}" for k, v in sorted(overrides.items()))
        kalman = dict(self.kalman, initial_var=SPAWN_PRIOR) if self._spawn_prior else self.kalman
        return Variant(f"{self.name}+{extra}", self.why, {**self.world, **overrides}, kalman)


def check_overrides(owner: str, overrides: Mapping, allowed: Iterable[str]) -> None:
    allowed = tuple(allowed)
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        raise ConfigError(f"{owner}: {', '.join(unknown)} not among {', '.join(allowed)}")


def _legged_tau() -> float:
    from hjreach import LEGGED_TAU  # the lagged game's default, where its README says why

    return LEGGED_TAU


VARIANTS = {
    v.name: v
    for v in (
        Variant("ideal", "our defaults: ideal unicycles, the filter starts at the true state"),
        Variant(
            "legged",
            "the paper's pursuer is a quadruped whose walking controller tracks velocity "
            "commands with a lag; the game agents and the oracle then play the 5-D lagged game",
            world={"lag_tau": _legged_tau()},
        ),
        Variant(
            "blind",
            "the paper does not say the robot knows where the evader starts: the filter starts "
            "from the spawn distribution's mean and variances, so the pursuer must find it first",
            kalman={"init_mean": "zero", "initial_var": SPAWN_PRIOR},
        ),
    )
}


def variant(name: str, world: Mapping | None = None) -> Variant:
    """The named variant, with --world overrides on top."""
    if name not in VARIANTS:
        raise ConfigError(f"--variant {name!r} is not one of {', '.join(VARIANTS)}")
    v = VARIANTS[name]
    check_overrides("--world", world or {}, WORLD_FIELDS)
    return v.with_world(dict(world or {}))


def world_overrides(items: Iterable[str]) -> dict:
    """KEY=VALUE strings (VALUE read as JSON where it parses) -> WorldConfig overrides."""
    out = {}
    for text in items:
        key, sep, value = text.partition("=")
        if not sep or key not in WORLD_FIELDS:
            known = ", ".join(WORLD_FIELDS)
            raise ConfigError(f"--world {text!r} is not KEY=VALUE of a WorldConfig field ({known})")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out
