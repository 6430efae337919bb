"""learning.adapters.rsl_rl: the world behind rsl-rl-lib's VecEnv (observation groups, time-outs, the
episode clocks), and rsl_rl's own PPO (OnPolicyRunner) training on it."""

from __future__ import annotations

import contextlib
import io

import pytest
import torch

pytest.importorskip("rsl_rl")
TensorDict = pytest.importorskip("tensordict").TensorDict

from rsl_rl.env import VecEnv  # noqa: E402
from rsl_rl.runners import OnPolicyRunner  # noqa: E402

from learning.adapters.rsl_rl import LookaheadNet, RslRlPursuer, RslRlVecEnv, runner_config  # noqa: E402
from learning.training import loop  # noqa: E402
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
