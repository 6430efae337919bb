"""Learned pursuers, each built from its checkpoint: the PPO teacher, the DAgger student and
direct PPO. All act greedily (the clipped mean) and keep their recurrent state and previous
action per environment. A checkpoint is read for its weights and the few config fields that
shape the network and its sensing; nothing it names (an evader, a teacher) is imported or
opened, so a checkpoint moved away from them still plays.

    pursuers.make("student", checkpoint="runs/student/checkpoint.pt")   # learning.agents
"""

from __future__ import annotations

import torch
from torch import Tensor

from core import checkpoints
from learning.agents.base import Pursuer
from learning.agents.networks import (
    ActorCritic,
    NetConfig,
    Student,
    StudentNetConfig,
    direct_actor_critic,
)
from learning.world.env import WorldConfig
from learning.world.features import ActionScale, PartialObs, TeacherObs
from learning.world.sensing import SensingConfig, camera


class TeacherPursuer(Pursuer):
    """A PPO teacher on true state (and, lookahead, the privileged future). It exposes the
    lookahead latent of its last step as `latent` (the student's target)."""

    source = "truth"

    def __init__(self, policy: ActorCritic):
        self.policy = policy
        self.latent = None

    def observation(self, config):
        net = self.policy.config
        return TeacherObs(self.policy.arch, config.horizon_s, net.angle, net.obstacles)

    def bind(self, config) -> None:
        super().bind(config)
        self.scale = ActionScale(config.pursuer, device=config.device)
        self.build = self.observation(config)
        self.hidden = self.policy.init_hidden(config.num_envs, config.device)
        self.prev = torch.zeros(config.num_envs, 2, device=config.device)

    def reset(self, ids=None) -> None:
        if ids is None:
            self.prev.zero_()
            if self.hidden is not None:
                self.hidden = tuple(h.zero_() for h in self.hidden)
        else:
            self.prev[ids] = 0.0
            if self.hidden is not None:
                for h in self.hidden:
                    h[:, ids] = 0.0

    @torch.no_grad()
    def act_normalised(self, obs) -> Tensor:
        x = self.build.actor(obs, self.prev).float()
        self.latent = self.policy.latent(x)
        mu, self.hidden = self.policy.actor_mean(x, self.hidden)
        a = mu.clamp(-1.0, 1.0)
        self.prev = a
        return a

    def act(self, obs) -> Tensor:
        return self.scale.to_command(self.act_normalised(obs)).to(obs.rel.dtype)

    @classmethod
    def load(cls, checkpoint=None, field: str = "teacher.checkpoint") -> TeacherPursuer:
        ck, where = _open(checkpoint, "teacher", field)
        return cls(teacher_policy(ck, where))


class DirectPPOPursuer(TeacherPursuer):
    """A direct-PPO actor: it acts on the Kalman estimate, with the camera and filter it was
    trained with."""

    source = "estimate"

    def __init__(self, policy: ActorCritic, sensing=None):
        super().__init__(policy)
        self.sensing = sensing

    def observation(self, config):
        return PartialObs(self.policy.arch, self.policy.config.angle)

    def act(self, obs) -> Tensor:
        self.state(obs)  # a clear error when the world has no sensing
        return super().act(obs)

    @classmethod
    def load(cls, checkpoint=None, field: str = "direct-ppo.checkpoint") -> DirectPPOPursuer:
        ck, where = _open(checkpoint, "direct-ppo", field)
        init = config_field(ck, "kf_init", where)
        return cls(direct_policy(ck, where), camera_of(ck, where, init))


class StudentPursuer(Pursuer):
    """A DAgger student. Partial students act on the Kalman estimate, with the camera they were
    trained with; full students on true state. memory_reset = k: the LSTM state is zeroed
    every k steps of an episode, as in its training (StudentConfig.memory_reset)."""

    def __init__(self, student: Student, sensing=None, memory_reset: int = 0):
        self.student = student
        self.source = "estimate" if student.mode == "partial" else "truth"
        self.sensing = sensing
        self.memory_reset = int(memory_reset)

    def bind(self, config) -> None:
        super().bind(config)
        self.scale = ActionScale(config.pursuer, device=config.device)
        self.hidden = self.student.init_hidden(config.num_envs, config.device)
        self.prev = torch.zeros(config.num_envs, 2, device=config.device)

    def reset(self, ids=None) -> None:
        if ids is None:
            ids = slice(None)
        self.prev[ids] = 0.0
        for h in self.hidden:
            h[:, ids] = 0.0

    @torch.no_grad()
    def act(self, obs) -> Tensor:
        if self.source == "estimate":
            self.state(obs)  # a clear error when the world has no sensing
        inp = torch.cat((self.student.observe(obs), self.prev), -1)
        fresh = None if not self.memory_reset else obs.step % self.memory_reset == 0
        _, a, self.hidden = self.student.step(inp, self.hidden, fresh)
        self.prev = a.clamp(-1.0, 1.0)
        return self.scale.to_command(self.prev).to(obs.rel.dtype)

    @classmethod
    def load(cls, checkpoint=None, field: str = "student.checkpoint") -> StudentPursuer:
        ck, where = _open(checkpoint, "student", field)
        student = student_net(ck, where)
        sensing = camera_of(ck, where) if student.mode == "partial" else None
        return cls(student, sensing, memory_reset_of(ck))


def _open(checkpoint, kind: str, field: str) -> tuple[dict, str]:
    """The loaded checkpoint and how errors name it: "FIELD = 'PATH'"."""
    if checkpoint is None:
        raise checkpoints.CheckpointError(
            f"{field} is required: the {kind} pursuer is built from its checkpoint "
            f"(e.g. --param {kind}.checkpoint=PATH)"
        )
    return checkpoints.load(checkpoint, kind, field), f"{field} = {str(checkpoint)!r}"


def world_of(ck: dict, num_envs: int = 1) -> WorldConfig:
    """The world a checkpoint was trained in, as far as one robot needs it (its step, bounds
    and lag): the defaults with the overrides of its world variant."""
    return WorldConfig(num_envs=num_envs, **(ck["config"].get("world_overrides") or {}))


def memory_reset_of(ck: dict) -> int:
    """Every how many steps a student checkpoint's LSTM state is zeroed (0: only at an
    episode's start; checkpoints from before the option)."""
    return int(ck["config"].get("memory_reset") or 0)


def camera_of(ck: dict, where: str, init_mean: str = "truth") -> SensingConfig:
    """The camera a checkpoint was trained with: its field of view, and its filter with the
    overrides of its world variant (none in checkpoints from before variants)."""
    kalman = dict(ck["config"].get("kalman_overrides") or {})
    return camera(config_field(ck, "fov", where), **{"init_mean": init_mean, **kalman})


def config_field(ck: dict, name: str, where: str):
    """A field of a loaded checkpoint's config, or a clear error if it lacks it."""
    try:
        return ck["config"][name]
    except (KeyError, TypeError):
        raise checkpoints.CheckpointError(
            f"{where}: its config has no {name!r}; not a checkpoint of this kind"
        ) from None


def _with_weights(module: torch.nn.Module, ck: dict, where: str):
    try:
        module.load_state_dict(ck["model"])
    except RuntimeError as e:
        first = str(e).splitlines()[0] if str(e) else "shape mismatch"
        raise checkpoints.CheckpointError(
            f"{where}: weights do not match its config ({first})"
        ) from None
    return module.eval()


def _net(ck: dict, cls, where: str):
    try:
        return cls(**config_field(ck, "net", where))
    except TypeError as e:
        raise checkpoints.CheckpointError(f"{where}: its net config does not load ({e})") from None


def teacher_policy(ck: dict, where: str = "teacher") -> ActorCritic:
    """The actor-critic of a loaded teacher checkpoint (checkpoints.load)."""
    arch, future = config_field(ck, "arch", where), config_field(ck, "future_steps", where)
    return _with_weights(ActorCritic(arch, future, _net(ck, NetConfig, where)), ck, where)


def direct_policy(ck: dict, where: str = "checkpoint") -> ActorCritic:
    """The actor-critic of a loaded direct-PPO checkpoint."""
    arch = config_field(ck, "arch", where)
    return _with_weights(direct_actor_critic(arch, _net(ck, NetConfig, where)), ck, where)


def student_net(ck: dict, where: str = "student") -> Student:
    """The network of a loaded student checkpoint."""
    mode = config_field(ck, "mode", where)
    return _with_weights(Student(mode, _net(ck, StudentNetConfig, where)), ck, where)
