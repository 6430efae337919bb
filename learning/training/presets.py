"""Run sizes: `smoke` (seconds, CI), `quick` (the default, a 2-core CPU), `paper` (the paper's
sizes, for a GPU). A preset is only a set of config values; any field can still be overridden.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import torch

from core.checkpoints import relocate
from core.checks import ConfigError, check_int, check_number
from core.registry import no_imports
from learning.world.env import WorldConfig
from learning.world.overrides import KALMAN_FIELDS, WORLD_FIELDS, check_overrides
from learning.world.sensing import SensingConfig, camera

PRESETS = ("smoke", "quick", "paper")


def sizes(num_envs: int, iterations: int, checkpoint_every: int, eval_every: int,
          eval_ics: int = 500, **more) -> dict:  # fmt: skip
    """One preset: the run's size, its segments and evaluations, and what else it sets."""
    return dict(num_envs=num_envs, iterations=iterations, checkpoint_every=checkpoint_every,
                eval_every=eval_every, eval_ics=eval_ics, **more)  # fmt: skip


def _ac(hidden: tuple, lstm: int, encoder: tuple | None = None) -> dict:
    """An actor-critic's sizes (NetConfig): actor and critic alike."""
    net = dict(actor_hidden=hidden, critic_hidden=hidden, lstm_hidden=lstm)
    return net if encoder is None else {**net, "encoder_hidden": encoder}


def _student(lstm: int, latent: tuple, policy: tuple) -> dict:
    return dict(lstm_hidden=lstm, latent_hidden=latent, policy_hidden=policy)


S, M, L = (32, 32), (128, 128), (512, 256, 128)  # the smoke, CPU and paper layer sizes

TEACHER = {
    "smoke": sizes(64, 6, 2, 0, 50, net=_ac(S, 32, encoder=(32,))),
    "quick": sizes(1024, 250, 25, 10, net=_ac(M, 64, encoder=(64,))),
    "paper": sizes(4096, 4001, 100, 100, net=_ac(L, 256, encoder=L)),
}
STUDENT = {
    "smoke": sizes(32, 6, 2, 0, 50, chunk_steps=10, net=_student(32, (32,), S)),
    "quick": sizes(256, 1500, 100, 100, chunk_steps=20, net=_student(128, (64,), M)),
    "paper": sizes(8000, 4001, 100, 100, chunk_steps=10, net=_student(256, (128,), L)),
}
MARL = {
    "smoke": sizes(64, 6, 2, 0, 50, actor=dict(hidden=S), critic_hidden=S,
                   ppo=dict(steps_per_env=10)),
    "quick": sizes(1024, 200, 25, 25, actor=dict(hidden=M), critic_hidden=M,
                   ppo=dict(steps_per_env=16)),
    "paper": sizes(4096, 4001, 100, 100, actor=dict(hidden=L), critic_hidden=L,
                   ppo=dict(steps_per_env=24)),
}  # fmt: skip
# finetuning a student on a new evader (learning.training.finetune); quick: ~3 min on 2 cores
FINETUNE = {
    "smoke": sizes(16, 4, 2, 2, 50, chunk_steps=10),
    "quick": sizes(256, 200, 50, 10, chunk_steps=20),
    "paper": sizes(1024, 200, 20, 5, chunk_steps=10),
}
# PPO on partial observations (learning.training.direct_ppo); quick: ~3 min on 2 cores
DIRECT_PPO = {
    "smoke": sizes(64, 4, 2, 2, 50, net=_ac(S, 32)),
    "quick": sizes(1024, 200, 25, 20, net=_ac(M, 64)),
    "paper": sizes(4096, 4001, 100, 100, net=_ac(L, 256)),
}


def preset(table: dict, name: str, owner: str) -> dict:
    if name not in table:
        raise ConfigError(f"{owner}.preset = {name!r} is not one of {', '.join(PRESETS)}")
    return {k: dict(v) if isinstance(v, dict) else v for k, v in table[name].items()}


class PresetConfig:
    """What every training config dataclass shares: JSON round trips and presets.

    A subclass sets `PRESETS` (its table above) and `NESTED` (field -> config dataclass, for
    the fields that are configs themselves: given as dicts they are built, and their preset
    values an override updates rather than replaces), and calls check_run in __post_init__.
    """

    PRESETS: dict = {}
    NESTED: dict = {}
    WORLD_FROM = ""  # the field whose checkpoint's world a run inherits (no overrides of its own)

    def check_run(self) -> None:
        """Build the nested configs and check the run fields every training config has."""
        c = type(self).__name__
        for name, cls in self.NESTED.items():
            if isinstance(getattr(self, name), dict):
                object.__setattr__(self, name, cls(**getattr(self, name)))
        check_int(c, "seed", self.seed, 0)
        check_int(c, "num_envs", self.num_envs, 1)
        check_int(c, "iterations", self.iterations, 1)
        check_int(c, "checkpoint_every", self.checkpoint_every, 1)
        check_int(c, "eval_every", self.eval_every, 0)
        check_int(c, "eval_ics", self.eval_ics, 1)
        check_number(c, "max_minutes", self.max_minutes, 0.0, math.inf)
        check_int(c, "stop_patience", self.stop_patience, 0)
        check_number(c, "stop_tolerance", self.stop_tolerance, 0.0, 1e6)
        if self.stop_patience and not self.eval_every:
            raise ConfigError(
                f"{c}.stop_patience = {self.stop_patience} needs probes: eval_every > 0"
            )
        check_device(c, self.device)
        check_overrides(f"{c}.world_overrides", self.world_overrides, WORLD_FIELDS)
        check_overrides(f"{c}.kalman_overrides", self.kalman_overrides, KALMAN_FIELDS)
        if self.WORLD_FROM and (self.world_overrides or self.kalman_overrides):
            raise ConfigError(
                f"{c}: world_overrides and kalman_overrides are not its own: it runs in the "
                f"world of its {self.WORLD_FROM}'s checkpoint"
            )

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))

    @classmethod
    def from_dict(cls, d: dict, checkpoint=None):
        """The config saved in a checkpoint file, made usable here: imports nothing it names
        (core.registry.no_imports), runs on the CPU where it was trained on a GPU this
        machine lacks, and finds the checkpoints it points to again after a studies cache
        moved (checkpoints.relocate, relative to the file `checkpoint`)."""
        d = dict(d)
        if str(d.get("device", "cpu")).startswith("cuda") and not torch.cuda.is_available():
            d["device"] = "cpu"
        if checkpoint is not None:
            d = relocate(d, checkpoint)
        with no_imports():
            return cls(**d)

    @classmethod
    def preset_values(cls, name: str = "quick", **overrides) -> dict:
        """The preset's field values with the overrides applied, as plain data."""
        d = preset(cls.PRESETS, name, cls.__name__)
        for k in cls.NESTED:
            if k in overrides:
                d[k] = {**d.get(k, {}), **overrides.pop(k)}
        d.update(overrides)
        unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ConfigError(f"{cls.__name__} has no field(s) {', '.join(unknown)}")
        return d

    @classmethod
    def from_preset(cls, name: str = "quick", **overrides):
        return cls(**cls.preset_values(name, **overrides))


@dataclass(frozen=True)
class RunConfig(PresetConfig):
    """The run fields every training config has (learning.training.loop reads them); a
    subclass redeclares those whose default differs."""

    seed: int = 0
    num_envs: int = 1024
    iterations: int = 200
    checkpoint_every: int = 25  # iterations per segment (learning.training.loop)
    eval_every: int = 10  # iterations between greedy evaluations on fixed ICs; 0: off
    eval_ics: int = 500
    max_minutes: float = 0.0  # stop after this much wall-clock; 0: no limit
    # stop once the greedy probe has not improved its score by more than stop_tolerance
    # seconds for stop_patience probes in a row (learning.training.stopping); 0: never
    stop_patience: int = 0
    stop_tolerance: float = 0.05
    device: str = "cpu"
    # a world variant (learning.variants): WorldConfig and KalmanConfig fields that
    # replace the run's own, for its world and, where it has one, its camera's filter
    world_overrides: dict = dataclasses.field(default_factory=dict)
    kalman_overrides: dict = dataclasses.field(default_factory=dict)

    def make_world(self, **base) -> WorldConfig:
        """The run's world: its own fields (base), then the variant's overrides."""
        return WorldConfig(**{**base, **self.world_overrides})

    def make_camera(self, fov: float, init_mean: str = "truth") -> SensingConfig:
        """The SPEC camera with this field of view [rad], and its filter with the variant's
        overrides."""
        return camera(fov, **{"init_mean": init_mean, **self.kalman_overrides})


def check_device(owner: str, device: str) -> None:
    try:
        kind = torch.device(device).type
    except (RuntimeError, TypeError):
        kind = None
    if kind not in ("cpu", "cuda"):
        raise ConfigError(f"{owner}.device = {device!r} is not cpu, cuda or cuda:N")
    if kind == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"{owner}.device = {device!r} but no CUDA device is available")
