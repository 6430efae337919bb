"""Run sizes: `smoke` (seconds, CI), `quick` (the default, a 2-core CPU), `paper` (the paper's
sizes, for a GPU). A preset is only a set of config values; any field can still be overridden.
"""

from __future__ import annotations

import dataclasses
import json

from evaders.checks import ConfigError

PRESETS = ("smoke", "quick", "paper")

TEACHER = {
    "smoke": dict(
        num_envs=64,
        iterations=6,
        checkpoint_every=2,
        eval_every=0,
        eval_ics=50,
        net=dict(
            actor_hidden=(32, 32), critic_hidden=(32, 32), encoder_hidden=(32,), lstm_hidden=32
        ),
    ),
    "quick": dict(
        num_envs=1024,
        iterations=250,
        checkpoint_every=25,
        eval_every=10,
        eval_ics=500,
        net=dict(
            actor_hidden=(128, 128), critic_hidden=(128, 128), encoder_hidden=(64,), lstm_hidden=64
        ),
    ),
    "paper": dict(
        num_envs=4096,
        iterations=4001,
        checkpoint_every=100,
        eval_every=100,
        eval_ics=500,
        net=dict(
            actor_hidden=(512, 256, 128),
            critic_hidden=(512, 256, 128),
            encoder_hidden=(512, 256, 128),
            lstm_hidden=256,
        ),
    ),
}

STUDENT = {
    "smoke": dict(
        num_envs=32,
        iterations=6,
        chunk_steps=10,
        checkpoint_every=2,
        eval_every=0,
        eval_ics=50,
        net=dict(lstm_hidden=32, latent_hidden=(32,), policy_hidden=(32, 32)),
    ),
    "quick": dict(
        num_envs=256,
        iterations=1500,
        chunk_steps=20,
        checkpoint_every=100,
        eval_every=100,
        eval_ics=500,
        net=dict(lstm_hidden=128, latent_hidden=(64,), policy_hidden=(128, 128)),
    ),
    "paper": dict(
        num_envs=8000,
        iterations=4001,
        chunk_steps=10,
        checkpoint_every=100,
        eval_every=100,
        eval_ics=500,
        net=dict(lstm_hidden=256, latent_hidden=(128,), policy_hidden=(512, 256, 128)),
    ),
}

MARL = {
    "smoke": dict(
        num_envs=64,
        iterations=6,
        checkpoint_every=2,
        eval_every=0,
        eval_ics=50,
        actor=dict(hidden=(32, 32)),
        critic_hidden=(32, 32),
        ppo=dict(steps_per_env=10),
    ),
    "quick": dict(
        num_envs=1024,
        iterations=200,
        checkpoint_every=25,
        eval_every=25,
        eval_ics=500,
        actor=dict(hidden=(128, 128)),
        critic_hidden=(128, 128),
        ppo=dict(steps_per_env=16),
    ),
    "paper": dict(
        num_envs=4096,
        iterations=4001,
        checkpoint_every=100,
        eval_every=100,
        eval_ics=500,
        actor=dict(hidden=(512, 256, 128)),
        critic_hidden=(512, 256, 128),
        ppo=dict(steps_per_env=24),
    ),
}


# finetuning a student on a new evader (learning.finetune); quick: about 3 min on 2 CPU cores
FINETUNE = {
    "smoke": dict(
        num_envs=16, iterations=4, chunk_steps=10, checkpoint_every=2, eval_every=2, eval_ics=50
    ),
    "quick": dict(
        num_envs=256,
        iterations=200,
        chunk_steps=20,
        checkpoint_every=50,
        eval_every=10,
        eval_ics=500,
    ),
    "paper": dict(
        num_envs=1024,
        iterations=200,
        chunk_steps=10,
        checkpoint_every=20,
        eval_every=5,
        eval_ics=500,
    ),
}

# PPO directly on partial observations (learning.direct_ppo); quick: about 3 min on 2 CPU cores
DIRECT_PPO = {
    "smoke": dict(
        num_envs=64,
        iterations=4,
        checkpoint_every=2,
        eval_every=2,
        eval_ics=50,
        net=dict(actor_hidden=(32, 32), critic_hidden=(32, 32), lstm_hidden=32),
    ),
    "quick": dict(
        num_envs=1024,
        iterations=200,
        checkpoint_every=25,
        eval_every=20,
        eval_ics=500,
        net=dict(actor_hidden=(128, 128), critic_hidden=(128, 128), lstm_hidden=64),
    ),
    "paper": dict(
        num_envs=4096,
        iterations=4001,
        checkpoint_every=100,
        eval_every=100,
        eval_ics=500,
        net=dict(actor_hidden=(512, 256, 128), critic_hidden=(512, 256, 128), lstm_hidden=256),
    ),
}


def preset(table: dict, name: str, owner: str) -> dict:
    if name not in table:
        raise ConfigError(f"{owner}.preset = {name!r} is not one of {', '.join(PRESETS)}")
    return {k: dict(v) if isinstance(v, dict) else v for k, v in table[name].items()}


class PresetConfig:
    """What every training config dataclass shares: JSON round trips and presets.

    A subclass sets `PRESETS` (its table above) and `NESTED` (the fields that are config
    dataclasses themselves, whose preset values an override updates rather than replaces).
    """

    PRESETS: dict = {}
    NESTED: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))

    @classmethod
    def from_dict(cls, d: dict):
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


def check_device(owner: str, device: str) -> None:
    import torch

    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"{owner}.device = {device!r} but no CUDA device is available")
