"""The MARL evader: a trained actor network that commits to a buffer of future commands.

Each step the actor maps the evader's observation to one command, which joins the back of a
FIFO of `buffer_steps` commands; the evader executes the command at the front. So the next
`buffer_steps` commands are always known, and they are the plan a privileged teacher sees. After
a reset the buffer is filled with the actor's first command.

Checkpoints are core.checkpoints' format (weights and the JSON config that built them, read
without executing pickled code), of kind "marl-evader". Training is done elsewhere
(learning/); this module only saves, loads and acts.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import Tensor, nn

from core import checkpoints
from core.checks import ConfigError, check_choice, check_int
from evaders.base import Evader, EvaderObs, WorldSpec

KIND = "marl-evader"
ACTIVATIONS = {"elu": nn.ELU, "tanh": nn.Tanh, "relu": nn.ReLU}


def _feature_rel_pursuer(obs: EvaderObs) -> Tensor:
    rel = obs.rel_pursuer
    return torch.stack((rel[:, 0], rel[:, 1], torch.cos(rel[:, 2]), torch.sin(rel[:, 2])), -1)


def _feature_distance(obs: EvaderObs) -> Tensor:
    return obs.rel_pursuer[:, :2].norm(dim=-1, keepdim=True)


def _feature_time_to_go(obs: EvaderObs) -> Tensor:
    return (obs.time_to_go / obs.horizon_s).unsqueeze(-1)


#: observation pieces an actor may be trained on, and their widths
FEATURES = {
    "rel_pursuer": (_feature_rel_pursuer, 4),  # px, py, cos, sin of the pursuer in my frame
    "distance": (_feature_distance, 1),
    "time_to_go": (_feature_time_to_go, 1),  # (T - t) / T
}


@dataclass(frozen=True)
class MarlActorConfig:
    hidden: tuple[int, ...] = (128, 128)
    activation: str = "elu"
    features: tuple[str, ...] = ("rel_pursuer", "time_to_go")
    buffer_steps: int = 8
    squash: str = "tanh"  # "tanh": map (-inf, inf) onto the bounds; "clip": clamp raw output

    def __post_init__(self) -> None:
        c = "MarlActorConfig"
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "features", tuple(self.features))
        for i, h in enumerate(self.hidden):
            check_int(c, f"hidden[{i}]", h, 1, 1 << 16)
        check_choice(c, "activation", self.activation, tuple(ACTIVATIONS))
        if not self.features:
            raise ConfigError(f"{c}.features = () must name at least one of {', '.join(FEATURES)}")
        for f in self.features:
            check_choice(c, "features", f, tuple(FEATURES))
        check_int(c, "buffer_steps", self.buffer_steps, 1, 1000)
        check_choice(c, "squash", self.squash, ("tanh", "clip"))

    @property
    def obs_dim(self) -> int:
        return sum(FEATURES[f][1] for f in self.features)

    def build(self) -> nn.Sequential:
        layers: list[nn.Module] = []
        width = self.obs_dim
        for h in self.hidden:
            layers += [nn.Linear(width, h), ACTIVATIONS[self.activation]()]
            width = h
        layers.append(nn.Linear(width, 2))
        return nn.Sequential(*layers)

    def features_of(self, obs: EvaderObs) -> Tensor:
        return torch.cat([FEATURES[f][0](obs) for f in self.features], -1)


def save_actor(path: str | Path, actor: nn.Module, config: MarlActorConfig) -> Path:
    """Weights + config in the one checkpoint format (core.checkpoints), kind "marl-evader"."""
    state = {k: v.detach().cpu().contiguous() for k, v in actor.state_dict().items()}
    return checkpoints.save(path, KIND, asdict(config), model=state)


def load_actor(path: str | Path, device: str | torch.device = "cpu"):
    """Read a checkpoint written by save_actor -> (actor module in eval mode, config)."""
    ck = checkpoints.load(path, KIND, field="marl.checkpoint")
    config = MarlActorConfig(**ck["config"])
    actor = config.build()
    actor.load_state_dict(ck["model"], strict=True)
    return actor.to(device).eval(), config


class MarlEvader(Evader):
    reactive = True

    def __init__(self, checkpoint: str | None = None, *, actor=None, config=None):
        if (checkpoint is None) == (actor is None):
            raise ValueError("MarlEvader needs exactly one of checkpoint= or actor= (+ config=)")
        self.checkpoint = checkpoint
        self._actor, self._config = actor, config
        if checkpoint is not None:
            load_actor(checkpoint)  # a bad file fails here, before any episode runs

    def bind(self, spec: WorldSpec) -> None:
        super().bind(spec)
        if self.checkpoint is not None:
            self.actor, self.config = load_actor(self.checkpoint, spec.device)
        else:
            self.actor, self.config = self._actor.to(spec.device).eval(), self._config
        self.actor = self.actor.to(spec.dtype)
        n, b = spec.num_envs, self.config.buffer_steps
        self.buffer = torch.zeros(n, b, 2, device=spec.device, dtype=spec.dtype)
        self.fresh = torch.ones(n, dtype=torch.bool, device=spec.device)
        self.head = 0  # ring position of the command due now; shared, as every env steps together
        lim = spec.limits
        self.low = lim.low(device=spec.device, dtype=spec.dtype)
        self.high = lim.high(device=spec.device, dtype=spec.dtype)

    def command(self, obs: EvaderObs) -> Tensor:
        """The actor's command for this observation, within the evader's bounds."""
        with torch.no_grad():
            return self.squash(self.actor(self.config.features_of(obs)))

    def squash(self, raw: Tensor) -> Tensor:
        """The actor's raw output mapped onto the evader's bounds."""
        if self.config.squash == "tanh":
            return self.low + 0.5 * (torch.tanh(raw) + 1.0) * (self.high - self.low)
        return torch.clamp(raw, self.low, self.high)

    def reset(self, ids: Tensor | None = None) -> None:
        self.fresh[self._ids(ids)] = True

    def _fill_fresh(self, obs: EvaderObs, new: Tensor) -> None:
        if bool(self.fresh.any()):
            f = self.fresh.view(-1, 1, 1)
            self.buffer.copy_(torch.where(f, new.unsqueeze(1).expand_as(self.buffer), self.buffer))
            self.fresh.zero_()

    def act(self, obs: EvaderObs) -> Tensor:
        new = self.command(obs)
        self._fill_fresh(obs, new)
        now = self.buffer[:, self.head].clone()
        self.buffer[:, self.head] = new  # now the command due buffer_steps steps ahead
        self.head = (self.head + 1) % self.config.buffer_steps
        return now

    def plan(self, obs: EvaderObs, n: int) -> Tensor:
        b = self.config.buffer_steps
        order = (self.head + torch.arange(b, device=self.buffer.device)) % b
        committed = self.buffer[:, order]
        if bool(self.fresh.any()):  # not yet filled: the plan is the first command held
            first = self.command(obs).unsqueeze(1).expand_as(committed)
            committed = torch.where(self.fresh.view(-1, 1, 1), first, committed)
        if n <= b:
            return committed[:, :n]
        # beyond the committed buffer the future is unknown; hold the last committed command
        return torch.cat((committed, committed[:, -1:].expand(-1, n - b, 2)), 1)
