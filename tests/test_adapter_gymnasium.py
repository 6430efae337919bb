"""The Gymnasium views of the world (learning.adapters.gymnasium): the API checker passes, the
vector env gives the world's own numbers with Gymnasium's same-step autoreset, render() draws
the episode viewer's picture, and a keyword nobody takes fails at construction."""

from __future__ import annotations

import numpy as np
import pytest
import torch

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import learning.adapters.gymnasium as ga  # noqa: E402
from core.unicycle import relative_state  # noqa: E402
from learning.world.env import PursuitEvasionEnv, WorldConfig  # noqa: E402
from learning.world.features import rel_features  # noqa: E402


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize(
    ("kw", "dim"), [({}, 5), ({"sensing": True}, 9), ({"privileged": True, "evader": "dubins"}, 37)]
)
def test_the_single_env_passes_gymnasiums_checker(kw, dim):
    env = gymnasium.make(ga.ID, **kw)
    check_env(env.unwrapped)  # with its spec: every declared render mode too
    assert env.observation_space.shape == (dim,)
    obs, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs, again)


@pytest.mark.parametrize("n", [1, 128])
def test_the_vector_env_is_the_world_with_same_step_autoreset(n):
    """The fast path (numba over the world's buffers, the world's own resets) against the
    world stepped beside it, its final observations computed in torch from its poses."""
    envs = gymnasium.make_vec(ga.ID, num_envs=n, evader="dubins")
    assert isinstance(envs, ga.PursuitVectorEnv) and envs.observation_space.shape == (n, 5)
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
    envs = gymnasium.make_vec(ga.ID, num_envs=n, sensing=True)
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


def test_a_world_variant_by_name_with_the_callers_overrides_on_top():
    from learning.variants import VARIANTS

    env = gymnasium.make(ga.ID, sensing=True, variant="blind", world={"capture_radius": 1.0})
    env.reset(seed=0)
    world = env.unwrapped._b.env
    assert world.config.capture_radius == 1.0
    assert world.sensing.kalman.init_mean == "zero"
    assert world.sensing.kalman.initial_var == VARIANTS["blind"].kalman["initial_var"]
    envs = gymnasium.make_vec(ga.ID, num_envs=8, variant="release")
    envs.reset(seed=0)
    world = envs._b.env
    assert world.config.capture_radius == pytest.approx(0.8**0.5)
    assert world.evader.config.hold == "shared"  # the variant's random evader
    mine = gymnasium.make_vec(ga.ID, num_envs=8, variant="release", hold="episode")
    mine.reset(seed=0)
    assert mine._b.env.evader.config.hold == "episode"  # the caller's parameter wins
    with pytest.raises(ValueError, match="not one of"):
        gymnasium.make(ga.ID, variant="moon")


def _drawn(frame, shape=(480, 480, 3)):
    """An RGB frame with something on it: not one colour, and more than the white of an
    empty figure."""
    assert isinstance(frame, np.ndarray) and frame.shape == shape and frame.dtype == np.uint8
    assert frame.std() > 10 and (frame < 128).mean() > 0.005


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("kw", [{}, {"sensing": True}, {"privileged": True, "evader": "dubins"}])
def test_sync_vector_env_of_rgb_array_envs_renders_frames(kw):
    envs = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make(ga.ID, render_mode="rgb_array", **kw) for _ in range(3)]
    )
    assert envs.render_mode == "rgb_array"
    envs.reset(seed=4)
    envs.action_space.seed(0)
    for _ in range(6):
        envs.step(envs.action_space.sample())
    frames = envs.render()
    assert len(frames) == 3
    for f in frames:
        _drawn(f)
    assert not np.array_equal(frames[0], frames[1])  # three episodes, three pictures
    envs.close()


def test_the_picture_is_the_episode_viewers_of_the_episode_so_far():
    """render() draws learning.eval.replay.draw_state of the recorded episode: the paths so
    far, the camera cone, the Kalman estimate."""
    env = gymnasium.make(ga.ID, render_mode="rgb_array", sensing=True)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([1.0, 0.5], np.float32))
    u = env.unwrapped
    ep = u._b.track.episode(0)
    assert ep["last"] == 5 and ep["p"].shape == (6, 3) and ep["estimate"].shape == (6, 3)
    np.testing.assert_array_equal(ep["p"][-1], u._b.env.pursuer_state[0].numpy())
    _drawn(env.render())
    ax = u._figure.axes[0]
    assert "t = 1.0 s" in ax.get_title()
    assert len(ax.patches) == 2  # the camera cone and the estimate's ellipse
    env.close()


def test_the_vector_env_renders_every_environments_current_episode():
    envs = gymnasium.make_vec(ga.ID, num_envs=4, evader="dubins", render_mode="rgb_array")
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(104):  # past the time limit: all four restarted 4 steps ago
        envs.step(rng.uniform(envs.action_space.low, envs.action_space.high).astype(np.float32))
    assert all(envs._b.track.episode(i)["last"] <= 4 for i in range(4))
    assert len(envs._b.track.snaps) <= 5  # what no episode needs is dropped
    frames = envs.render()
    assert len(frames) == 4
    for f in frames:
        _drawn(f)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_human_mode_draws_each_step_and_a_headless_machine_does_not_crash():
    env = gymnasium.make(ga.ID, render_mode="human", privileged=True, evader="dubins")
    assert env.metadata["render_fps"] == pytest.approx(5.0)
    env.reset(seed=1)
    env.step(env.action_space.sample())
    assert env.render() is None
    assert env.unwrapped._figure.axes[0].get_title().endswith("t = 0.2 s")
    env.close()


def _one_line(excinfo, *names):
    msg = str(excinfo.value)
    assert "\n" not in msg and all(repr(n) in msg for n in names), msg


def test_a_keyword_nobody_takes_fails_at_construction_naming_it():
    with pytest.raises(TypeError, match="unexpected keyword argument 'evadr'") as e:
        gymnasium.make(ga.ID, evadr="dubins")  # the env's own, misspelt
    _one_line(e, "evadr", "random")
    with pytest.raises(TypeError, match="unexpected keyword argument 'turn_rat'") as e:
        gymnasium.make(ga.ID, evader="dubins", turn_rat=1.0)  # the evader's, misspelt
    _one_line(e, "turn_rat", "dubins")
    with pytest.raises(TypeError, match="'hold_s'") as e:
        gymnasium.make_vec(ga.ID, num_envs=4, hold_s=2.0)
    _one_line(e, "hold_s")
    with pytest.raises(ValueError, match="render_mode = 'video'"):
        ga.PursuitEnv(render_mode="video")
    with pytest.raises(ValueError, match="render_mode = 'human'"):
        ga.PursuitVectorEnv(num_envs=2, render_mode="human")  # rgb_array only
    env = gymnasium.make(ga.ID, evader="random", hold="shared")  # a parameter it does take
    env.reset(seed=0)
    assert env.unwrapped._b.env.evader.config.hold == "shared"
