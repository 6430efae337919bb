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


def test_the_vector_env_is_the_world_with_same_step_autoreset():
    n = 128
    envs = gymnasium.make_vec(lg.ID, num_envs=n, evader="dubins")
    assert isinstance(envs, lg.PursuitVectorEnv) and envs.observation_space.shape == (n, 5)
    obs, _ = envs.reset(seed=0)
    world = PursuitEvasionEnv(
        WorldConfig(num_envs=n, seed=envs._b.env.config.seed, future_steps=0), "dubins"
    )
    ref = world.reset()
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(150):
        a = rng.uniform(envs.action_space.low, envs.action_space.high).astype(np.float32)
        obs, r, term, trunc, info = envs.step(a)
        ref, rr, done, rinfo = world.step(torch.as_tensor(a))
        np.testing.assert_array_equal(r, rr.numpy().astype(np.float64))
        np.testing.assert_array_equal(term, rinfo["captured"].numpy())
        np.testing.assert_array_equal(term | trunc, done.numpy())
        np.testing.assert_array_equal(obs[:, :4], rel_features(ref.rel).numpy())
        if "final_obs" in info:
            mask = info["_final_obs"]
            assert (mask == (term | trunc)).all()
            final = np.stack(info["final_obs"][mask])
            np.testing.assert_allclose(final[trunc[mask], 4], 0.0, atol=1e-6)  # T - t = 0
            np.testing.assert_allclose(obs[mask, 4], 1.0)  # a fresh episode
            ended += int(mask.sum())
    assert ended >= n  # every environment ran out of time at least once


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_parallel_env_passes_pettingzoos_api_test_and_pays_the_evader():
    env = lg.parallel_env()
    parallel_api_test(env, num_cycles=300)
    obs, _ = env.reset(seed=0)
    still = {"pursuer": np.zeros(2, np.float32), "evader": np.array([2.5, 0.0], np.float32)}
    _, rewards, *_ = env.step(still)
    d2 = float(env._b.env.distance2[0])
    assert rewards["evader"] == pytest.approx(0.4 * d2) and rewards["pursuer"] < 0
