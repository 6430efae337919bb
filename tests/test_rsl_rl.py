"""learning.adapters.rsl_rl: the world behind rsl-rl-lib's VecEnv (observation groups, time-outs,
the episode clocks), rsl_rl's own PPO (OnPolicyRunner) training on it, and the variants of its
PPO that benchmarks.ppo_peers compares."""

from __future__ import annotations

import contextlib
import dataclasses
import io

import pytest
import torch

pytest.importorskip("rsl_rl")
TensorDict = pytest.importorskip("tensordict").TensorDict

from rsl_rl.env import VecEnv  # noqa: E402
from rsl_rl.runners import OnPolicyRunner  # noqa: E402

from learning.adapters.rsl_rl import (  # noqa: E402
    GlobalClipPPO,
    LookaheadNet,
    NoBootstrapPPO,
    RslRlPursuer,
    RslRlVecEnv,
    SmallInitMLP,
    StepClipPPO,
    runner_config,
)
from learning.training import loop  # noqa: E402
from learning.training.ppo import grad_norm  # noqa: E402
from learning.training.teacher import TeacherConfig  # noqa: E402
from learning.world.env import WorldConfig  # noqa: E402
from learning.world.features import TeacherObs  # noqa: E402

STILL, AHEAD = (-1.0, 0.0), (1.0, 0.0)  # [-1, 1]^2 actions: v = 0 / v = v_max, w = 0


def straight_env(n: int) -> RslRlVecEnv:
    """The straight evader (flees at full speed, never turns) from unstaggered clocks."""
    return RslRlVecEnv(
        evader="straight", world=WorldConfig(num_envs=n, future_steps=8, stagger_start=False)
    )


def act(env: RslRlVecEnv, a) -> torch.Tensor:
    return torch.tensor(a).expand(env.num_envs, 2)


def test_the_adapter_is_a_vec_env_with_the_teachers_observation_groups():
    n = 8
    env = RslRlVecEnv(num_envs=n, seed=3)
    assert isinstance(env, VecEnv)
    assert (env.num_envs, env.num_actions, env.max_episode_length) == (n, 2, 100)
    assert env.episode_length_buf.shape == (n,) and env.episode_length_buf.dtype == torch.long
    obs = env.get_observations()
    assert isinstance(obs, TensorDict) and set(obs.keys()) == {"policy", "critic"}
    assert obs["policy"].shape == (n, 36) and obs["critic"].shape == (n, 37)
    assert obs["policy"].dtype == torch.float32 and obs.batch_size == torch.Size([n])
    # the groups are the lookahead teacher's inputs of the world's observation
    build = TeacherObs("lookahead", env.world.config.horizon_s)
    world_obs = env.world.observation()
    torch.testing.assert_close(obs["policy"], build.actor(world_obs).float())
    torch.testing.assert_close(obs["critic"], build.critic(world_obs).float())
    kept = obs.clone()
    obs2, rew, done, extras = env.step(torch.zeros(n, 2))
    assert obs2 is env.get_observations() and obs2 is not obs
    assert (obs == kept).all()  # a step leaves the previous observation alone (rsl_rl keeps it)
    assert rew.shape == (n,) and rew.dtype == torch.float32 and (rew < 0).all()
    assert done.shape == (n,) and done.dtype == torch.bool
    assert extras["time_outs"].shape == (n,) and extras["time_outs"].dtype == torch.bool
    # actions in [-1, 1]^2 are mapped onto [v, w] (and clipped there)
    env.step(torch.tensor([[1.0, -1.0]]).expand(n, 2) * 5)
    torch.testing.assert_close(env.world.u[:, 0].T, torch.tensor([[3.0, -2.0]]).expand(n, 2))


def test_a_truncated_episode_sets_time_outs():
    env = straight_env(4)  # the pursuer stands still: no capture is possible
    for t in range(1, 101):
        _, _, done, extras = env.step(act(env, STILL))
        if t < 100:
            assert not done.any() and not extras["time_outs"].any()
    assert done.all() and extras["time_outs"].all() and not extras["captured"].any()
    assert (env.episode_length_buf == 0).all()  # the world reset them


def test_a_capture_is_not_a_time_out_even_on_the_last_step():
    env = straight_env(2)
    ahead = torch.tensor([[0.85, 0.0, 0.0]] * 2, dtype=torch.float64)  # in front, facing away
    env.reset(initial=ahead)
    _, rew, done, extras = env.step(act(env, AHEAD))  # closes 0.6 - 0.5 m: inside 0.8 m
    assert done.all() and extras["captured"].all() and not extras["time_outs"].any()
    assert (rew > 19).all()  # the capture bonus
    env.reset(initial=ahead)
    env.episode_length_buf = torch.full((2,), 99)
    assert (env.get_observations()["critic"][:, -1] - 0.01).abs().max() < 1e-6  # ttg 0.2 s
    _, _, done, extras = env.step(act(env, AHEAD))
    assert env.world.truncated.all() and extras["captured"].all()
    assert done.all() and not extras["time_outs"].any()


def test_the_runner_config_has_the_quick_teachers_settings():
    cfg = TeacherConfig.from_preset("quick", evader="random", arch="lookahead")
    rc = runner_config(cfg)
    alg, p = rc["algorithm"], cfg.ppo
    assert rc["num_steps_per_env"] == p.steps_per_env == 10
    assert (alg["num_learning_epochs"], alg["num_mini_batches"]) == (p.epochs, p.minibatches)
    assert (alg["clip_param"], alg["gamma"], alg["lam"]) == (p.clip, p.gamma, p.lam)
    assert (alg["learning_rate"], alg["schedule"], alg["desired_kl"]) == (1e-3, "adaptive", 0.01)
    assert (alg["value_loss_coef"], alg["entropy_coef"], alg["max_grad_norm"]) == (1.0, 0.0, 1.0)
    assert rc["actor"]["hidden_dims"] == rc["critic"]["hidden_dims"] == [128, 128]
    assert rc["actor"]["distribution_cfg"]["init_std"] == 0.5
    assert rc["actor"]["obs_normalization"] and rc["critic"]["obs_normalization"]
    assert rc["obs_groups"] == {"actor": ["policy"], "critic": ["critic"]}
    assert runner_config(cfg, actor="lookahead")["actor"]["network_cfg"]["encoder_hidden"] == [64]
    with pytest.raises(ValueError, match="actor"):
        runner_config(cfg, actor="cnn")


@pytest.mark.parametrize("actor", ["mlp", "lookahead"])
def test_rsl_rls_ppo_trains_on_the_adapter(actor):
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = TeacherConfig.from_preset("smoke", evader="random", arch="lookahead", num_envs=32)
    rc = runner_config(cfg, actor=actor)
    rc["actor"]["hidden_dims"] = rc["critic"]["hidden_dims"] = [16, 16]
    if actor == "lookahead":
        rc["actor"]["network_cfg"].update(hidden_dims=[16], encoder_hidden=[16])
    env = RslRlVecEnv(num_envs=32, seed=1)
    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(env, rc, log_dir=None, device="cpu")
    policy = runner.alg.get_policy()
    if actor == "lookahead":
        assert isinstance(policy.mlp, LookaheadNet)
    before = [p.detach().clone() for p in policy.parameters()]
    seen = []
    runner.iteration_callbacks.append(lambda r, it, loss, stats: seen.append(loss["value"]))
    runner.learn(3)
    assert len(seen) == 3 and all(torch.isfinite(torch.tensor(seen)))
    assert any(not torch.equal(b, p) for b, p in zip(before, policy.parameters(), strict=True))
    # the trained actor plays as a greedy pursuer on the fixed evaluation ICs
    res = loop.greedy_eval(RslRlPursuer(policy), cfg, policy, 20)
    assert 0.0 <= res["eval_capture_rate"] <= 1.0
    assert policy.training  # greedy_eval put the mode back


def test_the_adapter_refuses_worlds_it_cannot_serve():
    with pytest.raises(ValueError, match="auto_reset"):
        RslRlVecEnv(world=WorldConfig(num_envs=2, auto_reset=False))
    with pytest.raises(ValueError, match="future_steps"):
        RslRlVecEnv(world=WorldConfig(num_envs=2, future_steps=0))


def small_runner(seed: int = 0, **options) -> OnPolicyRunner:
    """rsl_rl's runner (16-unit networks, 16 envs) of runner_config(**options)."""
    torch.set_num_threads(1)
    cfg = TeacherConfig.from_preset("smoke", evader="random", arch="lookahead", num_envs=16)
    cfg = dataclasses.replace(cfg, net=dataclasses.replace(cfg.net, actor_hidden=(16, 16),
                                                           critic_hidden=(16, 16)))  # fmt: skip
    rc = runner_config(cfg, **options)
    torch.manual_seed(seed)
    env = RslRlVecEnv(num_envs=16, seed=1)
    with contextlib.redirect_stdout(io.StringIO()):
        return OnPolicyRunner(env, rc, log_dir=None, device="cpu")


def test_step_clip_ppo_is_rsl_rls_step_bitwise_and_shows_the_norms_before_the_clip():
    plain = small_runner()
    plain.learn(2)  # its action noise comes from the global RNG: one run after the other
    observed = small_runner(algorithm=StepClipPPO)
    seen = []
    observed.alg.on_grad_norms = lambda a, c: seen.append((a, c))
    observed.learn(2)
    alg = plain.alg
    assert len(seen) == 2 * alg.num_learning_epochs * alg.num_mini_batches
    assert all(a > 0 for a, _ in seen)  # (the clipped value loss can leave the critic's at 0)
    assert max(c for _, c in seen) > observed.alg.clip_max_norm  # unclipped: the critic's grows
    for mine, theirs in ((observed.alg.actor, alg.actor), (observed.alg.critic, alg.critic)):
        for p, q in zip(mine.state_dict().values(), theirs.state_dict().values(), strict=True):
            assert torch.equal(p, q)


def test_the_clips_of_the_ppo_variants():
    for algorithm, groups in ((StepClipPPO, "apart"), (GlobalClipPPO, "together")):
        alg = small_runner(algorithm=algorithm).alg
        for p in [*alg.actor.parameters(), *alg.critic.parameters()]:
            p.grad = torch.full_like(p, 10.0)
        alg.clip()
        actor, critic = grad_norm(alg.actor.parameters()), grad_norm(alg.critic.parameters())
        if groups == "apart":
            torch.testing.assert_close((actor, critic), (1.0, 1.0), rtol=1e-4, atol=0)
        else:
            torch.testing.assert_close((actor**2 + critic**2) ** 0.5, 1.0, rtol=1e-4, atol=0)


def test_no_bootstrap_ppo_keeps_time_outs_terminal():
    stored = {}
    for name, algorithm in (("rsl_rl", "PPO"), ("no-bootstrap", NoBootstrapPPO)):
        runner = small_runner(algorithm=algorithm)
        alg, obs, n = runner.alg, runner.env.get_observations(), runner.env.num_envs
        with torch.no_grad():
            alg.act(obs)
        ones = torch.ones(n, dtype=torch.bool)
        alg.process_env_step(obs, torch.zeros(n), ones, {"time_outs": ones, "log": {}})
        stored[name] = alg.storage.rewards[0].squeeze(-1)
    assert (stored["rsl_rl"] != 0).all()  # gamma V(s)
    assert (stored["no-bootstrap"] == 0).all()


def test_the_runner_configs_small_init_actor_and_out_gain():
    mlp = small_runner(actor="small-init").alg.get_policy().mlp
    assert isinstance(mlp, SmallInitMLP) and mlp.output_layer.weight.abs().max() < 0.01
    mine = small_runner(actor="lookahead").alg.get_policy().mlp.output_layer.weight
    default = small_runner(actor="lookahead", out_gain=1.0).alg.get_policy().mlp.output_layer
    torch.testing.assert_close(default.weight * 0.01, mine)  # the same draws, scaled
    with pytest.raises(ValueError, match="out_gain"):
        runner_config(actor="mlp", out_gain=1.0)
