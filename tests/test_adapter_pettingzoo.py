"""The PettingZoo view of the world (learning.adapters.pettingzoo): the API test passes, the
evader is paid the world's evader reward (the MARL training's, from the same config), and it
renders as the Gymnasium env does."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test  # noqa: E402

from learning.adapters.pettingzoo import parallel_env  # noqa: E402
from learning.training.marl import evader_reward  # noqa: E402
from learning.world.env import WorldConfig  # noqa: E402

STILL = {"pursuer": np.zeros(2, np.float32), "evader": np.array([2.5, 0.0], np.float32)}


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_the_parallel_env_passes_pettingzoos_api_test_and_pays_the_evader():
    env = parallel_env()
    parallel_api_test(env, num_cycles=300)
    obs, _ = env.reset(seed=0)
    _, rewards, *_ = env.step(STILL)
    d2 = float(env._b.env.distance2[0])
    assert rewards["evader"] == pytest.approx(0.4 * d2) and rewards["pursuer"] < 0


def test_the_evaders_reward_is_the_worlds_as_the_marl_trainings_is():
    """One place: WorldConfig's evader terms pay the PettingZoo evader and the MARL learner.
    Here the evader spawns dead ahead, 2 m away, and the pursuer drives at it: captured."""
    ahead = {"spawn_radius": (2.0, 2.0), "spawn_bearing": (0.0, 1e-9), "capture_radius": 2.0}
    terms = {"evader_distance_reward": 1.5, "evader_capture_penalty": 3.0}
    for world, capture in (({**ahead, **terms}, True), (terms, False)):
        env = parallel_env(world=world)
        env.reset(seed=0)
        drive = {"pursuer": np.array([3.0, 0.0], np.float32), "evader": np.zeros(2, np.float32)}
        _, rewards, term, *_ = env.step(drive if capture else STILL)
        d2, cfg = float(env._b.env.distance2[0]), env._b.env.config
        assert term["evader"] is capture
        assert rewards["evader"] == 1.5 * d2 - 3.0 * capture
        trained = evader_reward(torch.tensor([d2]), torch.tensor([capture]), cfg)
        assert trained.item() == pytest.approx(rewards["evader"])
    assert WorldConfig().evader_reward(1.0, 1.0) == pytest.approx(0.4 - 16.0)  # SPEC's


def test_a_world_variant_and_a_keyword_nobody_takes():
    from learning.variants import VARIANTS

    pz = parallel_env(variant="legged")
    pz.reset(seed=0)
    assert pz._b.env.config.lag_tau == VARIANTS["legged"].world["lag_tau"]
    with pytest.raises(TypeError, match="unexpected keyword argument 'evader_featurs'") as e:
        parallel_env(evader_featurs=("rel_pursuer",))
    assert "\n" not in str(e.value)


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("mode", ["rgb_array", "human"])
def test_the_parallel_env_renders(mode):
    env = parallel_env(sensing=True, render_mode=mode)
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    env.reset(seed=1)
    for _ in range(4):
        env.step(STILL)
    frame = env.render()
    if mode == "human":
        assert frame is None
    else:
        assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8 and frame.std() > 10
    env.close()
