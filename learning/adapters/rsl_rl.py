"""The world as an rsl-rl-lib `VecEnv`, so that rsl_rl's own PPO (OnPolicyRunner) trains on it.

    from rsl_rl.runners import OnPolicyRunner
    from learning.adapters.rsl_rl import RslRlPursuer, RslRlVecEnv, runner_config

    env = RslRlVecEnv(num_envs=1024, evader="random", seed=0)
    runner = OnPolicyRunner(env, runner_config(), log_dir=None, device="cpu")
    runner.learn(100)
    pursuer = RslRlPursuer(runner.alg.get_policy())   # greedy, for learning.eval / loop

The VecEnv interface (the one rsl-rl-lib 5 and 6 share; tested here against 6.1.0): a
TensorDict of observation groups, `step(actions) -> (obs, rewards, dones, extras)` with
`extras["time_outs"]`, and the attributes num_envs, num_actions, max_episode_length,
episode_length_buf, device, cfg. The runner *config* (`runner_config`) is written for
rsl-rl-lib 6.1 ("actor" / "critic" model dicts, "obs_groups").

Observation groups (the lookahead teacher's inputs, learning.world.features.TeacherObs):
  "policy": rel features + the privileged future (4 + 4 K = 36 for K = 8);
  "critic": "policy" + the normalised time-to-go (37).
Actions: the box [-1, 1]^2, mapped by ActionScale onto the pursuer's [v, w] (clipped there,
like our PPO: the log-probability is that of the unclipped sample). Rewards: the world's.
Dones: capture or the time limit; extras["time_outs"]: the time limit *without* a capture, so
rsl_rl bootstraps those (as our PPO does with PPOConfig.bootstrap_timeouts).
The world resets finished environments itself; no "final_obs" is given (PPO does not need it).

Variants of rsl_rl's PPO for benchmarks.ppo_peers (each moves it one step towards our former
PPO; an "algorithm" / network class_name of runner_config): StepClipPPO (rsl_rl's, with an
observer of the gradient norms before its clip), GlobalClipPPO, NoBootstrapPPO,
GlobalClipNoBootstrapPPO and SmallInitMLP.

Requires rsl-rl-lib (>= 5) and tensordict; importing this module without them fails with a clear
ImportError.
"""

from __future__ import annotations

import dataclasses
import math

import torch
from torch import Tensor, nn

try:
    from rsl_rl.algorithms import PPO
    from rsl_rl.env import VecEnv
    from rsl_rl.modules import MLP
    from tensordict import TensorDict
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError(
        "learning.adapters.rsl_rl needs rsl-rl-lib (pip install 'rsl-rl-lib>=5') and tensordict"
    ) from e

from learning.agents.base import Pursuer
from learning.agents.networks import ACTION_DIM, mlp
from learning.training.ppo import GradNorms, grad_norm
from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.features import REL_DIM, ActionScale, TeacherObs


class RslRlVecEnv(VecEnv):
    """One batched PursuitEvasionEnv behind rsl_rl's VecEnv.

    num_envs, evader (an Evader or a registered name, built with **evader_params), seed and
    device make the world: the teacher's training world (future_steps privileged steps,
    staggered first-episode clocks); `world` replaces it whole (its num_envs, seed, device win).
    """

    num_actions = ACTION_DIM

    def __init__(
        self,
        num_envs: int = 1024,
        evader="random",
        *,
        device: str = "cpu",
        seed: int = 0,
        future_steps: int = 8,
        stagger_start: bool = True,
        world: WorldConfig | None = None,
        **evader_params,
    ):
        if world is None:
            world = WorldConfig(
                num_envs=num_envs,
                future_steps=future_steps,
                stagger_start=stagger_start,
                seed=seed,
                device=device,
            )
        if not world.auto_reset:
            raise ValueError("RslRlVecEnv needs a training world (WorldConfig.auto_reset=True)")
        if world.future_steps < 1:
            raise ValueError("RslRlVecEnv's lookahead observation needs future_steps >= 1")
        self.world = PursuitEvasionEnv(world, evader, **evader_params)
        self.num_envs = world.num_envs
        self.device = torch.device(world.device)
        self.max_episode_length = world.episode_steps
        self.cfg = dataclasses.asdict(world)
        self.features = TeacherObs("lookahead", world.horizon_s)
        self.scale = ActionScale(world.pursuer, device=self.device)
        self._obs = self._observe(self.world.reset())

    # rsl_rl reads and (init_at_random_ep_len) assigns the episode clocks: they are the world's
    @property
    def episode_length_buf(self) -> Tensor:
        return self.world.step_count

    @episode_length_buf.setter
    def episode_length_buf(self, value: Tensor) -> None:
        steps = torch.as_tensor(value, device=self.device).long()
        self.world.step_count.copy_(steps.clamp(0, self.max_episode_length - 1))
        # time-to-go and the evader's planned future follow the clock
        self.world._observe_extras()
        self._obs = self._observe(self.world.observation())

    def _observe(self, obs) -> TensorDict:
        # fresh tensors each step (the world's buffers are views the next step overwrites)
        return TensorDict(
            {
                "policy": self.features.actor(obs).float(),
                "critic": self.features.critic(obs).float(),
            },
            batch_size=[self.num_envs],
            device=self.device,
        )

    def get_observations(self) -> TensorDict:
        return self._obs

    def reset(self, initial: Tensor | None = None) -> TensorDict:
        """New episodes everywhere, from `initial` (N, 3) relative evader states or fresh
        spawns (rsl_rl's runner never calls this: the world resets finished envs itself)."""
        self._obs = self._observe(self.world.reset(initial=initial))
        return self._obs

    def step(self, actions: Tensor):
        cmd = self.scale.to_command(actions.to(self.device)).to(self.world.dtype)
        obs, reward, done, info = self.world.step(cmd)
        captured = info["captured"]
        time_outs = info["truncated"] & ~captured
        self._obs = self._observe(obs)
        extras = {
            "time_outs": time_outs.clone(),
            "captured": captured.clone(),
            "log": {},
        }
        if bool(done.any()):
            extras["log"]["/episode/capture_rate"] = captured[done].float().mean()
        return self._obs, reward.float().clone(), done.clone(), extras


class LookaheadNet(nn.Module):
    """Our lookahead actor (learning.agents.networks.ActorCritic, arch "lookahead") as an rsl_rl
    `network_cfg` class: the (already normalised) input [rel (4), future (4 K)] -> the future
    through the encoder E* to an 8-d latent -> [rel, latent] -> the actor MLP; the last layer
    scaled by out_gain (0.01: the initial means sit at the centre of the box)."""

    def __init__(
        self,
        input_dim: int,
        output_dim: int,
        hidden_dims=(128, 128),
        encoder_hidden=(64,),
        latent_dim: int = 8,
        out_gain: float = 0.01,
    ):
        super().__init__()
        self.encoder = mlp(input_dim - REL_DIM, tuple(encoder_hidden), latent_dim)
        self.head = mlp(REL_DIM + latent_dim, tuple(hidden_dims), output_dim)
        with torch.no_grad():
            self.head[-1].weight.mul_(out_gain)
            self.head[-1].bias.zero_()

    @property
    def output_layer(self) -> nn.Linear:
        return self.head[-1]

    def forward(self, x: Tensor) -> Tensor:
        return self.head(torch.cat((x[..., :REL_DIM], self.encoder(x[..., REL_DIM:])), -1))


class SmallInitMLP(MLP):
    """rsl_rl's MLP with the last layer scaled by 0.01 (our init): a `network_cfg` class."""

    def __init__(self, input_dim, output_dim, hidden_dims, activation="elu"):
        super().__init__(input_dim, output_dim, hidden_dims, activation)
        with torch.no_grad():
            self.output_layer.weight.mul_(0.01)
            self.output_layer.bias.zero_()


class StepClipPPO(PPO):
    """rsl_rl's PPO with its grad-norm clip moved into the optimiser's step: `clip` (rsl_rl's:
    actor and critic apart, to max_grad_norm; a subclass may change it) runs there, after
    `on_grad_norms` (learning.training.ppo.GradNorms; set it on runner.alg) has seen the
    actor's and critic's norms. rsl_rl's own clips then run with max_grad_norm = inf, which
    leaves the gradients as they are (x 1.0): with `clip` as it is, the step is rsl_rl's."""

    on_grad_norms: GradNorms | None = None

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.clip_max_norm, self.max_grad_norm = self.max_grad_norm, math.inf
        step = self.optimizer.step

        def clipped_step(*a, **k):
            if self.on_grad_norms is not None:
                self.on_grad_norms(
                    grad_norm(self.actor.parameters()), grad_norm(self.critic.parameters())
                )
            self.clip()
            return step(*a, **k)

        self.optimizer.step = clipped_step

    def clip(self) -> None:
        nn.utils.clip_grad_norm_(self.actor.parameters(), self.clip_max_norm)
        nn.utils.clip_grad_norm_(self.critic.parameters(), self.clip_max_norm)


class GlobalClipPPO(StepClipPPO):
    """rsl_rl's PPO with one grad-norm clip over actor and critic together (our former PPO's,
    PPOConfig.grad_clip="global")."""

    def clip(self) -> None:
        params = [p for g in self.optimizer.param_groups for p in g["params"]]
        nn.utils.clip_grad_norm_(params, self.clip_max_norm)


class NoBootstrapPPO(PPO):
    """rsl_rl's PPO with time-outs terminal (our former PPO's, bootstrap_timeouts=False: its
    critic sees the time-to-go)."""

    def process_env_step(self, obs, rewards, dones, extras):
        extras = {k: v for k, v in extras.items() if k != "time_outs"}
        return super().process_env_step(obs, rewards, dones, extras)


class GlobalClipNoBootstrapPPO(GlobalClipPPO, NoBootstrapPPO):
    """Both: one global clip and time-outs terminal."""


ACTORS = ("mlp", "lookahead", "small-init")  # runner_config's actor networks


def runner_config(cfg=None, *, actor: str = "mlp", out_gain: float | None = None,
                  algorithm="PPO") -> dict:  # fmt: skip
    """An rsl-rl-lib 6.1 OnPolicyRunner config with the hyperparameters and network sizes of a
    TeacherConfig (default: the quick lookahead teacher vs random). algorithm: rsl_rl's PPO
    or a class of it (GlobalClipPPO, ...); out_gain: LookaheadNet's (actor "lookahead").

    Matched exactly: steps per env, epochs, minibatches, clip, gamma, lambda, lr and its
    adaptive-KL schedule (target, x1.5 steps, bounds 1e-5..1e-2), value coefficient, clipped
    value loss, entropy coefficient, max grad norm, Adam, global advantage normalisation, ELU,
    hidden sizes, running observation normalisation, a state-independent log-std Gaussian with
    the same initial std, grad-norm clips of actor and critic apart, time-outs bootstrapped.
    Not matched (rsl_rl's own choices, kept so this is *its* PPO):
      - actor: "mlp" (default) is rsl_rl's MLPModel of the teacher's actor_hidden on the whole
        36-d input, not our lookahead encoder E* (future -> encoder_hidden -> latent_dim) +
        actor MLP on [rel, latent]; "lookahead" plugs LookaheadNet in (our layout and small
        last-layer init) through rsl_rl's network_cfg, "small-init" SmallInitMLP (rsl_rl's MLP
        with our small last-layer init);
      - weight init: PyTorch's default everywhere (ours scales the actor's last layer by 0.01);
      - normaliser: updated after each update from the rollout (ours before each step), and
        (x - mean) / (std + 1e-2) vs ours (x - mean) / sqrt(var + 1e-2);
      - minibatches: one permutation per iteration reused over the epochs (ours reshuffles).
    """
    if cfg is None:
        from learning.training.teacher import TeacherConfig

        cfg = TeacherConfig.from_preset("quick", evader="random", arch="lookahead")
    if actor not in ACTORS:
        raise ValueError(f"runner_config: actor = {actor!r} is not one of {', '.join(ACTORS)}")
    if out_gain is not None and actor != "lookahead":
        raise ValueError(f"runner_config: out_gain is LookaheadNet's, not actor {actor!r}'s")
    p, net = cfg.ppo, cfg.net
    actor_cfg = {
        "class_name": "MLPModel",
        "hidden_dims": list(net.actor_hidden),
        "activation": "elu",
        "obs_normalization": net.obs_norm,
        "distribution_cfg": {
            "class_name": "GaussianDistribution",
            "init_std": net.init_std,
            "std_type": "log",
        },
    }
    if actor == "lookahead":
        actor_cfg["network_cfg"] = {
            "class_name": "learning.adapters.rsl_rl:LookaheadNet",
            "hidden_dims": list(net.actor_hidden),
            "encoder_hidden": list(net.encoder_hidden),
            "latent_dim": net.latent_dim,
        }
        if out_gain is not None:
            actor_cfg["network_cfg"]["out_gain"] = out_gain
    elif actor == "small-init":
        actor_cfg["network_cfg"] = {
            "class_name": "learning.adapters.rsl_rl:SmallInitMLP",
            "hidden_dims": list(net.actor_hidden),
        }
    return {
        "num_steps_per_env": p.steps_per_env,
        "save_interval": 10**9,  # no checkpoints unless a log_dir is given
        "check_for_nan": True,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "algorithm": {
            "class_name": algorithm,
            "num_learning_epochs": p.epochs,
            "num_mini_batches": p.minibatches,
            "clip_param": p.clip,
            "gamma": p.gamma,
            "lam": p.lam,
            "value_loss_coef": p.value_coef,
            "entropy_coef": p.entropy_coef,
            "learning_rate": p.lr,
            "max_grad_norm": p.max_grad_norm,
            "optimizer": "adam",
            "use_clipped_value_loss": p.clip_value,
            "schedule": p.schedule,
            "desired_kl": p.desired_kl,
            "normalize_advantage_per_mini_batch": False,
        },
        "actor": actor_cfg,
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": list(net.critic_hidden),
            "activation": "elu",
            "obs_normalization": net.obs_norm,
        },
    }


class RslRlPursuer(Pursuer):
    """A trained rsl_rl actor (an MLPModel on the "policy" group) as a greedy pursuer: the
    clipped mean, mapped by ActionScale (learning.training.loop.greedy_eval plays it)."""

    source = "truth"

    def __init__(self, actor: nn.Module):
        self.actor = actor

    def bind(self, config) -> None:
        super().bind(config)
        if config.future_steps < 1:
            raise ValueError("RslRlPursuer's lookahead observation needs future_steps >= 1")
        self.scale = ActionScale(config.pursuer, device=config.device)
        self.features = TeacherObs("lookahead", config.horizon_s)
        self.n = config.num_envs
        self.device = torch.device(config.device)

    @torch.no_grad()
    def act(self, obs) -> Tensor:
        td = TensorDict(
            {"policy": self.features.actor(obs).float()}, batch_size=[self.n], device=self.device
        )
        a = self.actor(td).clamp(-1.0, 1.0)
        return self.scale.to_command(a).to(obs.rel.dtype)
