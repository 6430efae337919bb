"""Named world variants (SPEC "World variants"): each a set of overrides naming one assumption
that a conclusion of the paper may rest on: of the world, of the pursuer's filter, of the
training runs (per kind: teacher, student, direct_ppo) and of the registry evaders' parameters.

    v = variant("legged")                 # Variant(name, why, world={"lag_tau": 0.3}, ...)
    v = variant("blind", {"capture_radius": 1.0})   # with --world overrides
    values = run_values(TeacherConfig.preset_values("quick"), "teacher", v.data())

The game agents and the HJI oracle follow the world (the 5-D game of its lag model, core.lag),
so a variant never names them. Studies take `--variant NAME` and `--world KEY=VALUE`; the
overrides are part of every stage key that they reach (studies.plan).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

from core.checks import ConfigError
from learning.world.env import WorldConfig
from learning.world.overrides import KALMAN_FIELDS, RUN_FIELDS, WORLD_FIELDS, check_overrides
from learning.world.sensing import KalmanConfig

#: the training runs a variant may override, by the kind the studies' plan names them
RUN_KINDS = ("teacher", "student", "direct_ppo")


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
    runs: Mapping = field(default_factory=dict)  # kind (RUN_KINDS) -> its config's fields
    evaders: Mapping = field(default_factory=dict)  # registry evader -> its parameters

    def __post_init__(self) -> None:
        check_overrides(f"variant {self.name!r} world", self.world, WORLD_FIELDS)
        check_overrides(f"variant {self.name!r} kalman", self.kalman, KALMAN_FIELDS)
        check_overrides(f"variant {self.name!r} runs", self.runs, RUN_KINDS)
        world, kalman = dict(self.world), dict(self.kalman)
        spawn_prior = kalman.get("initial_var") == SPAWN_PRIOR
        try:
            built = WorldConfig(**world)
            if spawn_prior:
                kalman["initial_var"] = spawn_prior_var(built)
            KalmanConfig(**kalman)
            for kind, over in self.runs.items():
                _check_run(kind, over)
            for name, params in self.evaders.items():
                _check_evader(name, params)
        except (TypeError, ValueError) as e:  # ConfigError is a ValueError
            raise ConfigError(f"variant {self.name!r}: {e}") from None
        object.__setattr__(self, "world", world)
        object.__setattr__(self, "kalman", kalman)
        object.__setattr__(self, "runs", copy.deepcopy(dict(self.runs)))
        object.__setattr__(self, "evaders", copy.deepcopy(dict(self.evaders)))
        object.__setattr__(self, "_spawn_prior", spawn_prior)

    def with_world(self, overrides: Mapping) -> Variant:
        """The variant with more world overrides (--world), named after them; a spawn prior
        follows the new world's spawn rule."""
        if not overrides:
            return self
        return self._with(_named(overrides), world={**self.world, **overrides})

    def with_runs(self, overrides: Mapping) -> Variant:
        """The variant with more run overrides ({kind: {field: value}}, --run), merged into
        its own kind by kind and named after them."""
        if not overrides:
            return self
        runs = dict(self.runs)
        for kind, over in overrides.items():
            runs[kind] = _merged(runs.get(kind, {}), over)
        return self._with(_named(overrides), runs=runs)

    def with_overrides(
        self,
        world: Mapping | None = None,
        kalman: Mapping | None = None,
        runs: Mapping | None = None,
        evaders: Mapping | None = None,
    ) -> Variant:
        """The variant with more overrides in any group (a sweep's point, studies.sweep),
        merged over its own as `combined` merges variants and checked together with them (a
        field valid only beside one of the variant's, lag_accel beside its lag_model, is
        fine), named after them; a spawn prior follows the new world unless replaced."""
        groups = {"world": world, "kalman": kalman, "runs": runs, "evaders": evaders}
        groups = {k: dict(v) for k, v in groups.items() if v}
        if not groups:
            return self
        kalman0 = dict(self.kalman)
        if self._spawn_prior and "initial_var" not in groups.get("kalman", {}):
            kalman0["initial_var"] = SPAWN_PRIOR
        return Variant(
            f"{self.name}+{_named(groups)}",
            self.why,
            world={**self.world, **groups.get("world", {})},
            kalman={**kalman0, **groups.get("kalman", {})},
            runs=_merged(self.runs, groups.get("runs", {})),
            evaders=_merged(self.evaders, groups.get("evaders", {})),
        )

    def _with(self, extra: str, **changes) -> Variant:
        """This variant named `name+extra` with some groups replaced; its spawn prior is
        resolved again against the (new) world."""
        kalman = dict(self.kalman, initial_var=SPAWN_PRIOR) if self._spawn_prior else self.kalman
        groups = {"world": self.world, "kalman": kalman, "runs": self.runs,
                  "evaders": self.evaders, **changes}  # fmt: skip
        return Variant(f"{self.name}+{extra}", self.why, **groups)

    def data(self) -> dict:
        """The variant as plain data, what a study's preset carries (studies.plan)."""
        plain = {"name": self.name, "world": dict(self.world), "kalman": dict(self.kalman)}
        return {**plain, "runs": copy.deepcopy(self.runs), "evaders": copy.deepcopy(self.evaders)}


def combined(name: str, why: str, *parts: Variant) -> Variant:
    """The variants' overrides together, a later part's over an earlier's (a run's nested
    config, e.g. its net, merged field by field); a spawn prior stays one."""
    world, kalman, runs, evaders, prior = {}, {}, {}, {}, False
    for v in parts:
        world.update(v.world)
        kalman.update(v.kalman)
        if "initial_var" in v.kalman:
            prior = v._spawn_prior
        for kind, over in v.runs.items():
            runs[kind] = _merged(runs.get(kind, {}), over)
        for ev, params in v.evaders.items():
            evaders[ev] = _merged(evaders.get(ev, {}), params)
    if prior:
        kalman["initial_var"] = SPAWN_PRIOR
    return Variant(name, why, world, kalman, runs, evaders)


def _merged(values: Mapping, over: Mapping) -> dict:
    """values with over on top; a nested config (a dict) is updated field by field, at every
    depth, not replaced."""
    out = dict(values)
    for k, x in over.items():
        out[k] = _merged(out.get(k, {}), x) if isinstance(x, Mapping) else copy.deepcopy(x)
    return out


def _named(overrides: Mapping, prefix: str = "") -> str:
    """KEY=VALUE,... of overrides, sorted, a nested one as OUTER.KEY=VALUE (a variant's name)."""
    return ",".join(
        _named(v, f"{prefix}{k}.") if isinstance(v, Mapping) else f"{prefix}{k}={json.dumps(v)}"
        for k, v in sorted(overrides.items())
    )


def run_values(values: dict, kind: str, variant: Mapping | None, sensing: bool = False) -> dict:
    """A training config's values (of run kind `kind`) in a variant (Variant.data(); None:
    ideal): its world, its filter where the run senses, its overrides of that kind of run.
    Nothing is added that the variant does not change, so ideal values stay as they were."""
    v = variant or {}
    values = _merged(values, v.get("runs", {}).get(kind, {}))
    if v.get("world"):
        values["world_overrides"] = dict(v["world"])
    if sensing and v.get("kalman"):
        values["kalman_overrides"] = dict(v["kalman"])
    return values


def _check_run(kind: str, over: Mapping) -> None:
    """Builds the run kind's config with the overrides (a student of the game teacher)."""
    from learning.training.direct_ppo import DirectPPOConfig
    from learning.training.student import GAME_TEACHER, StudentConfig
    from learning.training.teacher import TeacherConfig

    cls = {"teacher": TeacherConfig, "student": StudentConfig, "direct_ppo": DirectPPOConfig}[kind]
    own = ("world_overrides", "kalman_overrides", *RUN_FIELDS)  # a variant's world is its own group
    check_overrides(f"runs[{kind!r}]", over, [f.name for f in fields(cls) if f.name not in own])
    cls(**({"teacher": GAME_TEACHER} if kind == "student" else {}), **copy.deepcopy(dict(over)))


def _check_evader(name: str, params: Mapping) -> None:
    import evaders

    if name not in evaders.names():
        raise ConfigError(f"evaders: {name!r} is not a registered evader")
    evaders.make(name, **params)


def _legged_tau() -> float:
    from hjreach import LEGGED_TAU  # the lagged game's default, where its README says why

    return LEGGED_TAU


IDEAL = Variant("ideal", "our defaults: ideal unicycles, the filter starts at the true state")
LEGGED = Variant(
    "legged",
    "the paper's pursuer is a quadruped whose walking controller tracks velocity commands with "
    "a lag; the game agents and the oracle then play the 5-D lagged game",
    world={"lag_tau": _legged_tau()},
)
BLIND = Variant(
    "blind",
    "the paper does not say the robot knows where the evader starts: the filter starts from "
    "the spawn distribution's mean and variances, so the pursuer must find it first",
    kalman={"init_mean": "zero", "initial_var": SPAWN_PRIOR},
)
BEARING = {"net": {"angle": "bearing"}}
RELEASE = Variant(
    "release",
    "what the authors' code did where it differs from our defaults (SPEC, R columns): the "
    "bearing as the networks' relative angle, the student's LSTM reset every 10 steps, "
    "P0_theta = 0.1, one random-evader hold for all envs, and the paper's capture test d^2 <= 0.8",
    world={"capture_radius": 0.8**0.5},
    kalman={"initial_var": (1.0, 1.0, 0.1)},
    runs={"teacher": BEARING, "student": {**BEARING, "memory_reset": 10}, "direct_ppo": BEARING},
    evaders={"random": {"hold": "shared"}},
)
# blind after release: where the filter starts is blind's question, so its prior replaces
# release's P0 (which only says how sure a filter started at the truth is)
PAPER = combined(
    "paper",
    "legged + release + blind together: the closest to the paper's world we can build",
    LEGGED,
    RELEASE,
    BLIND,
)
OBSTACLES = Variant(
    "obstacles",
    "the paper's first stated limitation: static obstacles (random layouts of 4 circles and "
    "4 boxes covering about 8 % of a 16 m square) that block motion and the camera's line of "
    "sight; the teacher reads the 4 nearest obstacles (privileged, as the evader's future), the "
    "student a 16-ray row of a depth image across its field of view, as an RGB-D camera gives",
    world={"obstacles": {"layout": "random", "density": 0.08}},
    runs={"teacher": {"net": {"obstacles": 4}}, "student": {"net": {"depth_rays": 16}}},
)
VARIANTS = {v.name: v for v in (IDEAL, LEGGED, BLIND, RELEASE, PAPER, OBSTACLES)}
#: the variants played in the open field, where the game and its HJI oracle are solved in the
#: relative frame: those the paper's claims are measured in (studies.claims)
OPEN_FIELD = {n: v for n, v in VARIANTS.items() if v.world.get("obstacles") is None}


def variant(name: str, world: Mapping | None = None, runs: Mapping | None = None) -> Variant:
    """The named variant, with --world and --run overrides on top."""
    if name not in VARIANTS:
        raise ConfigError(f"--variant {name!r} is not one of {', '.join(VARIANTS)}")
    v = VARIANTS[name]
    check_overrides("--world", world or {}, WORLD_FIELDS)
    return v.with_world(dict(world or {})).with_runs(dict(runs or {}))
