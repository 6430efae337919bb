"""Networks: the teachers' actor-critics (reactive, lookahead, lookback), the lookahead encoder
E* and the recurrent DAgger student.

All policies are Gaussian over the box action a in [-1, 1]^2 (features.ActionScale maps it to
[v, w]) with a state-independent log-std initialised to log 0.5. Bounds are respected by
*clipping*: the sample is clipped before it reaches the world and the log-probability is that of
the unclipped sample (rsl_rl's choice; tanh squashing would distort the mean near the bound the
pursuer lives on, full speed). Deterministic evaluation uses the clipped mean.

Running observation normalisation (rsl_rl's EmpiricalNormalization) lives inside the modules so
it travels with the weights in a checkpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from core.checks import ConfigError, check_choice, check_int, check_number
from learning.world.features import ANGLES, REL_DIM, VAR_DIM, student_obs
from learning.world.obstacles import OBSTACLE_DIM

ARCHS = ("lookahead", "reactive", "lookback")
ACTION_DIM = 2


def _check_net(config, sizes: tuple[str, ...], counts: tuple[str, ...]) -> None:
    """The fields every network config shares: its angle, its layer sizes (stored as tuples)
    and its positive counts."""
    c = type(config).__name__
    check_choice(c, "angle", config.angle, ANGLES)
    for f in sizes:
        object.__setattr__(config, f, _check_sizes(c, f, getattr(config, f)))
    for f in counts:
        check_int(c, f, getattr(config, f), 1)


def _check_sizes(owner: str, field: str, sizes) -> tuple[int, ...]:
    sizes = tuple(sizes)
    if not sizes:
        raise ConfigError(f"{owner}.{field} = {sizes!r} must list at least one layer size")
    for i, s in enumerate(sizes):
        check_int(owner, f"{field}[{i}]", s, 1)
    return sizes


@dataclass(frozen=True)
class NetConfig:
    actor_hidden: tuple[int, ...] = (128, 128)
    critic_hidden: tuple[int, ...] = (128, 128)
    encoder_hidden: tuple[int, ...] = (64,)
    latent_dim: int = 8
    lstm_hidden: int = 128
    init_std: float = 0.5
    obs_norm: bool = True
    angle: str = "heading"  # the relative angle it reads (learning.world.features.ANGLES)
    obstacles: int = 0  # the nearest obstacles it reads (features.obstacle_features); 0: none

    def __post_init__(self) -> None:
        _check_net(self, ("actor_hidden", "critic_hidden", "encoder_hidden"),
                   ("latent_dim", "lstm_hidden"))  # fmt: skip
        check_number("NetConfig", "init_std", self.init_std, 0.0, 10.0, lo_open=True)
        check_int("NetConfig", "obstacles", self.obstacles, 0, 64)


def mlp(inp: int, hidden: tuple[int, ...], out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(inp, h), nn.ELU()]
        inp = h
    layers.append(nn.Linear(inp, out))
    return nn.Sequential(*layers)


class EmpiricalNormalization(nn.Module):
    """Running mean / variance of the inputs (parallel-variance merge of each batch)."""

    def __init__(self, dim: int, enabled: bool = True, eps: float = 1e-2):
        super().__init__()
        self.enabled = enabled
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    def forward(self, x: Tensor) -> Tensor:
        if not self.enabled:
            return x
        return (x - self.mean) / torch.sqrt(self.var + self.eps)

    @torch.no_grad()
    def update(self, x: Tensor) -> None:
        if not self.enabled:
            return
        x = x.reshape(-1, x.shape[-1])
        n = x.shape[0]
        total = self.count + n
        mean, var = x.mean(0), x.var(0, unbiased=False)
        delta = mean - self.mean
        w = float(n / total)
        self.mean += delta * w
        self.var.copy_(self.var * (1 - w) + var * w + delta.square() * w * (1 - w))
        self.count.copy_(total)


class ActorCritic(nn.Module):
    """One of the three teacher architectures (SPEC "Policies", ablation).

    actor obs: reactive/lookahead: rel features (+ the flattened future for lookahead);
    lookback: rel features and the previous action, one step at a time into an LSTM.
    critic obs (all): rel features, the future and the normalised time-to-go; the privileged
    critic is the same for all three so the ablation compares actors only.
    """

    def __init__(
        self,
        arch: str,
        future_steps: int,
        config: NetConfig,
        obs_dim: int | None = None,
        critic_dim: int | None = None,
    ):
        """obs_dim / critic_dim: other per-step actor / critic inputs than the true relative
        state and the privileged critic's (learning.direct_ppo: partial observations); the
        lookback actor still gets the previous action appended."""
        super().__init__()
        self.arch = check_choice("ActorCritic", "arch", arch, ARCHS)
        self.config = config
        self.future_dim = REL_DIM * future_steps
        if arch == "lookahead" and future_steps < 1:
            raise ConfigError("lookahead needs WorldConfig.future_steps >= 1")
        if arch == "lookahead" and obs_dim is not None:
            raise ConfigError("ActorCritic.obs_dim is for the reactive and lookback actors")
        if obs_dim is not None and config.obstacles:
            raise ConfigError("NetConfig.obstacles: obstacle features are privileged, for teachers")
        # the present state's inputs: the relative state, then the nearest obstacles
        self.now_dim = now = REL_DIM + OBSTACLE_DIM * config.obstacles
        base = now if obs_dim is None else obs_dim
        self.actor_dim = {
            "reactive": base,
            "lookahead": now + self.future_dim,
            "lookback": base + ACTION_DIM,
        }[arch]
        self.critic_dim = now + self.future_dim + 1 if critic_dim is None else critic_dim
        self.actor_norm = EmpiricalNormalization(self.actor_dim, config.obs_norm)
        self.critic_norm = EmpiricalNormalization(self.critic_dim, config.obs_norm)
        self.encoder = None
        self.lstm = None
        if arch == "lookahead":
            self.encoder = mlp(self.future_dim, config.encoder_hidden, config.latent_dim)
            self.actor = mlp(now + config.latent_dim, config.actor_hidden, ACTION_DIM)
        elif arch == "lookback":
            self.lstm = nn.LSTM(self.actor_dim, config.lstm_hidden)
            self.actor = mlp(config.lstm_hidden, config.actor_hidden, ACTION_DIM)
        else:
            self.actor = mlp(base, config.actor_hidden, ACTION_DIM)
        self.critic = mlp(self.critic_dim, config.critic_hidden, 1)
        self.log_std = nn.Parameter(torch.full((ACTION_DIM,), math.log(config.init_std)))
        # small last layer: the initial policy is near the centre of the box with std 0.5
        with torch.no_grad():
            self.actor[-1].weight.mul_(0.01)
            self.actor[-1].bias.zero_()

    @property
    def is_recurrent(self) -> bool:
        return self.lstm is not None

    @property
    def std(self) -> Tensor:
        return self.log_std.exp()

    def init_hidden(self, n: int, device=None) -> tuple[Tensor, Tensor] | None:
        if self.lstm is None:
            return None
        h = torch.zeros(1, n, self.config.lstm_hidden, device=device)
        return (h, h.clone())

    def update_normalizers(self, actor_obs: Tensor, critic_obs: Tensor) -> None:
        self.actor_norm.update(actor_obs)
        self.critic_norm.update(critic_obs)

    def latent(self, actor_obs: Tensor) -> Tensor | None:
        """z = E*(future) for lookahead (the student's supervision target), else None."""
        if self.encoder is None:
            return None
        x = self.actor_norm(actor_obs)
        return self.encoder(x[..., self.now_dim :])

    def actor_mean(self, actor_obs: Tensor, hidden=None, starts: Tensor | None = None):
        """One step: (mean (N, 2), new hidden). starts (N,) bool zeroes the LSTM state of
        environments whose episode begins at this observation."""
        x = self.actor_norm(actor_obs)
        if self.lstm is None:
            if self.encoder is not None:
                now = self.now_dim
                x = torch.cat((x[..., :now], self.encoder(x[..., now:])), -1)
            return self.actor(x), None
        if starts is not None:
            keep = (~starts).to(x.dtype).view(1, -1, 1)
            hidden = (hidden[0] * keep, hidden[1] * keep)
        out, hidden = self.lstm(x.unsqueeze(0), hidden)
        return self.actor(out.squeeze(0)), hidden

    def actor_mean_seq(self, actor_obs: Tensor, hidden0, starts: Tensor) -> Tensor:
        """(T, N, D) observations replayed from the stored initial state -> means (T, N, 2)."""
        if self.lstm is None:
            return self.actor_mean(actor_obs)[0]
        hidden, means = hidden0, []
        for t in range(actor_obs.shape[0]):
            mean, hidden = self.actor_mean(actor_obs[t], hidden, starts[t])
            means.append(mean)
        return torch.stack(means)

    def value(self, critic_obs: Tensor) -> Tensor:
        return self.critic(self.critic_norm(critic_obs)).squeeze(-1)


@dataclass(frozen=True)
class StudentNetConfig:
    lstm_hidden: int = 128
    latent_hidden: tuple[int, ...] = (64,)
    policy_hidden: tuple[int, ...] = (128, 128)
    latent_dim: int = 8
    obs_norm: bool = True
    angle: str = "heading"  # the relative angle it reads (learning.world.features.ANGLES)
    depth_rays: int = 0  # the depth image's rays across the field of view it reads; 0: none

    def __post_init__(self) -> None:
        _check_net(self, ("latent_hidden", "policy_hidden"), ("lstm_hidden", "latent_dim"))
        check_int("StudentNetConfig", "depth_rays", self.depth_rays, 0, 1024)


def student_obs_dim(mode: str, rays: int = 0) -> int:
    """Per-step observation of the student (before the previous action is appended)."""
    return (REL_DIM if mode == "full" else REL_DIM + VAR_DIM + 1) + rays  # + detected flag


class Student(nn.Module):
    """LSTM over the history of observations and past actions -> z_hat; a policy MLP on
    (current observation, z_hat) -> action mean. The LSTM state is carried over the whole
    episode by the caller (reset only where an episode starts)."""

    def __init__(self, mode: str, config: StudentNetConfig):
        super().__init__()
        self.mode = check_choice("Student", "mode", mode, ("full", "partial"))
        self.config = config
        self.obs_dim = student_obs_dim(mode, config.depth_rays)
        self.in_dim = self.obs_dim + ACTION_DIM
        self.norm = EmpiricalNormalization(self.in_dim, config.obs_norm)
        self.lstm = nn.LSTM(self.in_dim, config.lstm_hidden)
        self.latent_head = mlp(config.lstm_hidden, config.latent_hidden, config.latent_dim)
        self.policy = mlp(self.obs_dim + config.latent_dim, config.policy_hidden, ACTION_DIM)

    def init_hidden(self, n: int, device=None) -> tuple[Tensor, Tensor]:
        h = torch.zeros(1, n, self.config.lstm_hidden, device=device)
        return (h, h.clone())

    def observe(self, obs) -> Tensor:
        """Its per-step observation of the world's Observation (features.student_obs)."""
        return student_obs(self.mode, obs, self.config.angle, self.config.depth_rays)

    def step(self, inp: Tensor, hidden, starts: Tensor | None = None):
        """inp (N, obs + 2) -> (z_hat, action mean, hidden)."""
        x = self.norm(inp)
        if starts is not None:
            keep = (~starts).to(x.dtype).view(1, -1, 1)
            hidden = (hidden[0] * keep, hidden[1] * keep)
        out, hidden = self.lstm(x.unsqueeze(0), hidden)
        z = self.latent_head(out.squeeze(0))
        a = self.policy(torch.cat((x[..., : self.obs_dim], z), -1))
        return z, a, hidden

    def sequence(self, inp: Tensor, hidden0, starts: Tensor):
        """(T, N, D) replayed from hidden0 -> (z_hat (T, N, L), action (T, N, 2))."""
        zs, acts, hidden = [], [], hidden0
        for t in range(inp.shape[0]):
            z, a, hidden = self.step(inp[t], hidden, starts[t])
            zs.append(z)
            acts.append(a)
        return torch.stack(zs), torch.stack(acts)


#: direct PPO's architectures -> the ActorCritic arch they are built on
DIRECT_ARCHS = {"feedforward": "reactive", "recurrent": "lookback"}


def direct_actor_critic(arch: str, config: NetConfig) -> ActorCritic:
    """Direct PPO's actor-critic: both see only the partial observation (Kalman mean,
    log-variance, detection flag) and the previous action, no privileged input."""
    check_choice("direct_actor_critic", "arch", arch, tuple(DIRECT_ARCHS))
    base, obs = DIRECT_ARCHS[arch], student_obs_dim("partial")
    extra = ACTION_DIM if base == "reactive" else 0  # lookback appends the action itself
    return ActorCritic(base, 0, config, obs_dim=obs + extra, critic_dim=obs + ACTION_DIM)
