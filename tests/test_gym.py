"""The Gymnasium and PettingZoo views of the world: the API checkers pass, and the vector env
gives the world's own numbers with Gymnasium's same-step autoreset."""

from __future__ import annotations

import numpy as np
import pytest
import torch

gymnasium = pytest.importorskip("gymnasium")
pettingzoo = pytest.importorskip("pettingzoo")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import parallel_api_test  # noqa: E402

import learning.gym as lg  # noqa: E402
from core.unicycle import relative_state  # noqa: E402
from learning.world.env import PursuitEvasionEnv, WorldConfig  # noqa: E402
from learning.world.features import rel_features  # noqa: E402


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize(
    ("kw", "dim"), [({}, 5), ({"sensing": True}, 9), ({"privileged": True, "evader": "dubins"}, 37)]
)
def test_the_single_env_passes_gymnasiums_checker(kw, dim):
    env = gymnasium.make(lg.ID, **kw)
    check_env(env.unwrapped)
    assert env.observation_space.shape == (dim,)
    obs, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs, again)


def test_the_kernels_sincos_is_libms_over_several_turns():
    """The fast path's polynomial trig, on every quadrant boundary and across +-3 turns."""
    import numba

    x = np.concatenate([np.linspace(-6 * np.pi, 6 * np.pi, 20001), np.pi / 4 * np.arange(-9, 10)])
    both = numba.njit(lambda a: [lg._sincos(v) for v in a])(x)
    np.testing.assert_allclose(np.array(both), np.stack([np.sin(x), np.cos(x)], 1), atol=1e-13)


@pytest.mark.parametrize("n", [1, 128])
def test_the_vector_env_is_the_world_with_same_step_autoreset(n):
    """The fast path (numba over the world's buffers, the world's own resets) against the
    world stepped beside it, its final observations computed in torch from its poses."""
    envs = gymnasium.make_vec(lg.ID, num_envs=n, evader="dubins")
    assert isinstance(envs, lg.PursuitVectorEnv) and envs.observation_space.shape == (n, 5)
    obs, _ = envs.reset(seed=0)
    assert envs._b.writer is not None  # the true state takes the fast path
    world = PursuitEvasionEnv(
        WorldConfig(num_envs=n, seed=envs._b.env.config.seed, future_steps=0), "dubins"
    )
    ref = world.reset()
    finals = {}

    def keep(ids):  # torch, from the poses, before the world resets these rows
        rel = relative_state(world.pursuer_state[ids], world.evader_state[ids])
        ttg = 1.0 - world.step_count[ids] * world.config.dt / world.config.horizon_s
        finals["obs"] = torch.cat((rel_features(rel), ttg.unsqueeze(-1)), -1).numpy()

    world.before_reset = keep
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(150):
        a = rng.uniform(envs.action_space.low, envs.action_space.high).astype(np.float32)
        obs, r, term, trunc, info = envs.step(a[:, ::-1][:, ::-1])  # a strided view
        finals.clear()
        ref, rr, done, rinfo = world.step(torch.as_tensor(a))
        assert obs.dtype == np.float32 and obs.flags.c_contiguous
        np.testing.assert_array_equal(r, rr.numpy())
        np.testing.assert_array_equal(term, rinfo["captured"].numpy())
        np.testing.assert_array_equal(term | trunc, done.numpy())
        assert not (term & trunc).any()
        np.testing.assert_allclose(obs[:, :4], rel_features(ref.rel).numpy(), atol=1e-6)
        np.testing.assert_allclose(obs[:, 4], ref.time_to_go.numpy() / 20.0, atol=1e-6)
        assert ("final_obs" in info) == bool(done.any())
        if "final_obs" in info:
            mask = info["_final_obs"]
            np.testing.assert_array_equal(mask, term | trunc)
            assert all(x is None for x in info["final_obs"][~mask])
            final = np.stack(info["final_obs"][mask])
            np.testing.assert_allclose(final, finals["obs"], atol=1e-5)
            np.testing.assert_allclose(final[trunc[mask], 4], 0.0, atol=1e-6)  # T - t = 0
            np.testing.assert_allclose(obs[mask, 4], 1.0)  # a fresh episode
            ended += int(mask.sum())
    assert ended >= n  # every environment ran out of time at least once


def test_the_vector_env_with_sensing_keeps_the_last_estimate():
    """The general path (sensing: the adapter resets the world itself): a finished
    environment's final observation is its last step's, then it starts afresh."""
    n = 64
    envs = gymnasium.make_vec(lg.ID, num_envs=n, sensing=True)
    envs.reset(seed=2)
    assert envs._b.writer is None
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(120):
        before = envs._b.env.step_count.clone()
        a = rng.uniform(envs.action_space.low, envs.action_space.high, (n, 2))
        obs, r, term, trunc, info = envs.step(a)
        if "final_obs" in info:
            mask = info["_final_obs"]
            np.testing.assert_array_equal(mask, term | trunc)
            final = np.stack(info["final_obs"][mask])
            ttg = 1.0 - (before[mask] + 1).numpy() * 0.2 / 20.0
            np.testing.assert_allclose(final[:, 8], ttg, atol=1e-6)
            np.testing.assert_allclose(obs[mask, 8], 1.0)
            ended += int(mask.sum())
    assert ended >= n


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_parallel_env_passes_pettingzoos_api_test_and_pays_the_evader():
    env = lg.parallel_env()
    parallel_api_test(env, num_cycles=300)
    obs, _ = env.reset(seed=0)
    still = {"pursuer": np.zeros(2, np.float32), "evader": np.array([2.5, 0.0], np.float32)}
    _, rewards, *_ = env.step(still)
    d2 = float(env._b.env.distance2[0])
    assert rewards["evader"] == pytest.approx(0.4 * d2) and rewards["pursuer"] < 0


def test_a_world_variant_by_name_with_the_callers_overrides_on_top():
    from learning.variants import VARIANTS

    env = gymnasium.make(lg.ID, sensing=True, variant="blind", world={"capture_radius": 1.0})
    env.reset(seed=0)
    world = env.unwrapped._b.env
    assert world.config.capture_radius == 1.0
    assert world.sensing.kalman.init_mean == "zero"
    assert world.sensing.kalman.initial_var == VARIANTS["blind"].kalman["initial_var"]
    envs = gymnasium.make_vec(lg.ID, num_envs=8, variant="release")
    envs.reset(seed=0)
    world = envs._b.env
    assert world.config.capture_radius == pytest.approx(0.8**0.5)
    assert world.evader.config.hold == "shared"  # the variant's random evader
    mine = gymnasium.make_vec(lg.ID, num_envs=8, variant="release", hold="episode")
    mine.reset(seed=0)
    assert mine._b.env.evader.config.hold == "episode"  # the caller's parameter wins
    pz = lg.parallel_env(variant="legged")
    pz.reset(seed=0)
    assert pz._b.env.config.lag_tau == VARIANTS["legged"].world["lag_tau"]
    with pytest.raises(ValueError, match="not one of"):
        gymnasium.make(lg.ID, variant="moon")
