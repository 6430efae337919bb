"""PPO (learning.training.ppo) and the teacher on it: it learns (beats its own random initial
policy) and its pieces are sound."""

import math

import numpy as np
import torch

from learning.agents.networks import ActorCritic, NetConfig
from learning.training.ppo import gaussian_log_prob, grad_norm
from learning.training.storage import RolloutStorage
from learning.training.teacher import TeacherConfig, greedy_episodes, train
from learning.world.episodes import capture_stats
from learning.world.features import ActionScale


def test_ppo_beats_the_random_initial_policy_vs_the_random_evader(tmp_path):
    torch.set_num_threads(1)
    cfg = TeacherConfig.from_preset(
        "smoke", num_envs=256, iterations=25, checkpoint_every=25, eval_every=0, eval_ics=100
    )
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        untrained = ActorCritic(cfg.arch, cfg.future_steps, cfg.net)
    cap0, _ = capture_stats(greedy_episodes(untrained, cfg, 100))
    res = train(cfg, tmp_path, progress=False)
    cap1, ttc1 = capture_stats(greedy_episodes(res["policy"], cfg, 100))
    h = res["history"]
    assert cap1 >= cap0 + 0.3, (cap0, cap1)
    assert cap1 >= 0.8 and math.isfinite(ttc1)
    # the critic learns too
    vloss = lambda rows: np.mean([r["value_loss"] for r in rows])  # noqa: E731
    assert vloss(h[-5:]) < 0.5 * vloss(h[:5]), (vloss(h[:5]), vloss(h[-5:]))
    assert (tmp_path / "curves.csv").stat().st_size > 0
    assert (tmp_path / "curves.png").stat().st_size > 0


def test_gae_on_a_hand_computed_two_step_episode():
    s = RolloutStorage(2, 1, 4, 4)
    s.rewards[:, 0] = torch.tensor([1.0, 2.0])
    s.values[:, 0] = torch.tensor([0.5, 0.25])
    s.dones[1, 0] = True  # the episode ends with step 1: nothing is bootstrapped past it
    g, lam = 0.9, 0.8
    s.compute_returns(torch.tensor([100.0]), g, lam)
    d1 = 2.0 - 0.25
    d0 = 1.0 + g * 0.25 - 0.5
    torch.testing.assert_close(s.returns[:, 0], torch.tensor([d0 + g * lam * d1 + 0.5, d1 + 0.25]))


def test_a_time_out_is_bootstrapped_with_its_own_value_and_a_capture_is_not():
    s = RolloutStorage(2, 2, 4, 4)
    s.rewards[:] = torch.tensor([[1.0, 1.0], [2.0, 2.0]])
    s.values[:] = torch.tensor([[0.5, 0.5], [0.25, 0.25]])
    s.dones[1] = True  # both episodes end with step 1: env 0 by the time limit, env 1 caught
    s.timeouts[1, 0] = True
    g, lam = 0.9, 0.8
    s.compute_returns(torch.tensor([100.0, 100.0]), g, lam, bootstrap_timeouts=True)
    d1 = torch.tensor([2.0 + g * 0.25 - 0.25, 2.0 - 0.25])  # rsl_rl: r + gamma V(s), s = own
    d0 = 1.0 + g * 0.25 - 0.5
    torch.testing.assert_close(s.returns[1], d1 + 0.25)
    torch.testing.assert_close(s.returns[0], d0 + g * lam * d1 + 0.5)
    s.compute_returns(torch.tensor([100.0, 100.0]), g, lam, bootstrap_timeouts=False)
    torch.testing.assert_close(s.returns[1], torch.tensor([2.0, 2.0]))


def test_the_actor_step_is_clipped_apart_from_the_critics():
    """A huge critic gradient must not shrink the actor's under grad_clip="separate"."""
    from learning.training.ppo import PPO, PPOConfig

    torch.manual_seed(0)
    grads = {}
    for mode in ("separate", "global"):
        policy = ActorCritic("reactive", 8, NetConfig())
        algo = PPO(policy, PPOConfig(grad_clip=mode, max_grad_norm=1.0))
        for p in policy.parameters():
            p.grad = torch.full_like(p, 1e-3)
        for p in policy.critic.parameters():
            p.grad.fill_(10.0)
        for group in algo.clip_groups:
            torch.nn.utils.clip_grad_norm_(group, algo.config.max_grad_norm)
        actor = [p.grad for n, p in policy.named_parameters() if not n.startswith("critic.")]
        grads[mode] = torch.linalg.vector_norm(torch.cat([g.flatten() for g in actor]))
    n_actor = sum(p.numel() for n, p in policy.named_parameters() if not n.startswith("critic."))
    torch.testing.assert_close(grads["separate"], torch.tensor(1e-3 * n_actor**0.5))  # unclipped
    assert grads["global"] < 1e-2 * grads["separate"]


def test_a_grad_norm_observer_sees_every_step_before_the_clip_and_changes_nothing(tmp_path):
    torch.set_num_threads(1)
    cfg = TeacherConfig.from_preset("smoke", num_envs=16, iterations=2, eval_every=0)
    seen = []
    observed = train(cfg, tmp_path / "observed", progress=False,
                     on_grad_norms=lambda a, c: seen.append((a, c)))  # fmt: skip
    plain = train(cfg, tmp_path / "plain", progress=False)
    p = cfg.ppo
    assert len(seen) == cfg.iterations * p.epochs * p.minibatches
    assert all(a > 0 for a, _ in seen)  # (the clipped value loss can leave the critic's at 0)
    assert max(c for _, c in seen) > p.max_grad_norm  # the critic's, before its clip
    mine, theirs = observed["policy"].state_dict(), plain["policy"].state_dict()
    assert all(torch.equal(mine[k], theirs[k]) for k in theirs)


def test_grad_norm_is_the_norm_that_torch_clips():
    params = [torch.nn.Parameter(torch.randn(3, 4)), torch.nn.Parameter(torch.randn(5))]
    params.append(torch.nn.Parameter(torch.randn(2)))  # no gradient: left out
    for q in params[:2]:
        q.grad = torch.randn_like(q)
    total = torch.nn.utils.clip_grad_norm_(params, 1e9)
    torch.testing.assert_close(grad_norm(params), float(total))
    assert grad_norm(params[2:]) == 0.0


def test_gaussian_log_prob_matches_torch_distributions():
    mu, log_std = torch.randn(5, 2), torch.randn(2) * 0.3
    a = torch.randn(5, 2)
    ref = torch.distributions.Normal(mu, log_std.exp()).log_prob(a).sum(-1)
    torch.testing.assert_close(gaussian_log_prob(a, mu, log_std.expand_as(mu)), ref)


def test_actions_are_clipped_onto_the_pursuer_bounds():
    cfg = TeacherConfig()
    scale = ActionScale(cfg.world(0).pursuer)
    u = scale.to_command(torch.tensor([[-5.0, 5.0], [1.0, -1.0], [0.0, 0.0]]))
    torch.testing.assert_close(u, torch.tensor([[0.0, 2.0], [3.0, -2.0], [1.5, 0.0]]))
    torch.testing.assert_close(scale.to_action(u[1:]), torch.tensor([[1.0, -1.0], [0.0, 0.0]]))


def test_initial_policy_std_is_half_and_state_independent():
    for arch in ("reactive", "lookahead", "lookback"):
        p = ActorCritic(arch, 8, NetConfig(actor_hidden=(16,), critic_hidden=(16,)))
        torch.testing.assert_close(p.std, torch.full((2,), 0.5))
        assert p.log_std.shape == (2,)
