"""The HJI game agents wired to hjreach: frames and time-to-go, fallbacks, and the game's
promises in the simulator.

A 61 x 61 x 40 grid over [-9, 9]^2 with a 10 s horizon (50 steps) keeps the solve ~10 s; on it
the game-vs-game capture times agree with the HJI time to within a few steps.
"""

import math

import jax
import numpy as np
import pytest
import torch

import evaders
from core.value_tube import GameSolveConfig, game_policy, in_grid
from evaders.base import EvaderObs
from learning import agents
from learning.eval.evaluate import evaluate
from learning.world.env import PursuitEvasionEnv, WorldConfig

WORLD = WorldConfig(episode_steps=50)


@pytest.fixture(scope="module")
def solve(tmp_path_factory):
    return dict(
        shape=(61, 61, 40), extent=9.0, cache_dir=str(tmp_path_factory.mktemp("hj")), progress=False
    )


@pytest.fixture(scope="module")
def policy(solve):
    cfg = GameSolveConfig(**{k: v for k, v in solve.items() if k != "progress"})
    return game_policy(
        WORLD.pursuer, WORLD.evader, WORLD.capture_radius, WORLD.horizon_s, cfg, progress=False
    )[0]


@pytest.fixture(scope="module")
def results(solve):
    return evaluate(
        ["game", "pure-pursuit"],
        ["game", "random", "dubins", "straight"],
        n_ic=100,
        world=WORLD,
        params={"game": solve},
        sensing=None,
        hji=True,
    )


def test_agents_query_the_tube_in_the_game_frame_with_time_to_go(solve, policy):
    env = PursuitEvasionEnv(
        WorldConfig(num_envs=64, episode_steps=50, auto_reset=False), "game", **solve
    )
    obs = env.reset()
    p = agents.make("game", **solve)
    p.bind(env.config)
    for _ in range(7):  # move off the initial frame first
        obs, *_ = env.step(p.act(obs))
    tau = torch.full((64,), 10.0 - 7 * 0.2)
    live = ~env.done
    torch.testing.assert_close(p.act(obs)[live], policy.pursuer(env.rel, tau)[live])
    ev = env.evader.act(env.evader_obs())
    torch.testing.assert_close(ev[live], policy.evader(env.rel, tau)[live])


def test_fallbacks_outside_the_grid(solve):
    ev = evaders.make("game", **solve)
    PursuitEvasionEnv(WorldConfig(num_envs=2, episode_steps=50), ev)  # binds it
    pursuer = torch.zeros(2, 3)
    far = torch.tensor([[20.0, 0.0, math.pi / 2], [0.0, -30.0, 0.0]])  # in the pursuer's frame
    u = ev.act(EvaderObs(pursuer, far, torch.zeros(2, dtype=torch.long), 0.2, 10.0))
    assert torch.all(u[:, 0] == 2.5)
    assert u[0, 1] == -2.0 and u[1, 1] == -2.0  # both turn to head straight away
    p = agents.make("game", **solve)
    p.bind(WORLD)

    class Obs:
        rel = far
        time_to_go = torch.full((2,), 5.0)
        estimate = None

    pp = agents.make("pure-pursuit")
    pp.bind(WORLD)
    torch.testing.assert_close(p.act(Obs), pp.act(Obs))


def test_game_vs_game_captures_at_about_the_hji_time(results):
    hji = results.hji_time.values
    assert results.hji_in_grid.all()
    resolved = np.isfinite(hji)
    assert resolved.mean() > 0.5
    t = results.time_to_capture.sel(pursuer="game", evader="game").values[resolved]
    d = np.where(np.isnan(t), np.inf, t - hji[resolved])
    # sampled-data play (commands held 0.2 s, capture checked at step ends) is a little late
    assert abs(np.median(d)) <= 0.6  # three steps
    assert (np.abs(d) <= 1.0).mean() >= 0.8  # five steps


@pytest.mark.parametrize("evader", ["random", "dubins"])
def test_game_pursuer_is_not_much_later_than_hji_against_scripted_evaders(results, evader):
    hji = results.hji_time.values
    ok = np.isfinite(hji)
    t = results.time_to_capture.sel(pursuer="game", evader=evader).values[ok]
    t = np.where(np.isnan(t), np.inf, t)
    assert (t <= hji[ok] + 1.0).mean() >= 0.95
    assert (t <= hji[ok] + 3.5).all()


def test_game_pursuer_is_not_much_later_than_hji_against_a_straight_fleer(results):
    hji = results.hji_time.values
    ok = np.isfinite(hji)
    t = results.time_to_capture.sel(pursuer="game", evader="straight").values[ok]
    t = np.where(np.isnan(t), np.inf, t)
    assert (t <= hji[ok] + 1.0).mean() >= 0.95


def test_the_game_needs_symmetric_turn_bounds_and_a_valid_grid():
    with pytest.raises(ValueError, match=r"shape\[2\] = 2 is outside"):
        evaders.make("game", shape=(51, 51, 2))
    with pytest.raises(ValueError, match="accuracy = 'best' is not one of"):
        evaders.make("game", accuracy="best")
    env_cfg = WorldConfig(num_envs=2, evader=dict(v=(0.0, 2.5), w=(-1.0, 2.0)))
    with pytest.raises(ValueError, match=r"symmetric turn-rate bounds; evader w = \(-1, 2\)"):
        PursuitEvasionEnv(env_cfg, "game")


def _capture_steps(world, solve):
    """Game pursuer vs game evader from the world's fixed starts: each episode's capture step
    (-1 if never)."""
    env = PursuitEvasionEnv(world, "game", **solve)
    pursuer = agents.make("game", **solve)
    pursuer.bind(world)
    obs = env.reset()
    steps = torch.full((world.num_envs,), -1)
    for k in range(world.episode_steps):
        obs, _, done, info = env.step(pursuer.act(obs))
        steps = torch.where((steps < 0) & info["captured"], k + 1, steps)
        if bool(done.all()):
            break
    return steps


def test_fast_and_reference_held_paths_play_the_same_game(solve):
    """Game pursuer vs game evader in the world with the JAX path's fast held check and with
    its per-component reference: the same controls, so the same episodes and capture steps."""
    solve = dict(solve, backend="jax")
    cfg = GameSolveConfig(**{k: v for k, v in solve.items() if k != "progress"})
    pol = game_policy(
        WORLD.pursuer, WORLD.evader, WORLD.capture_radius, WORLD.horizon_s, cfg, progress=False
    )[0]
    assert pol.fast and pol.backend == "jax"
    world = WorldConfig(num_envs=256, episode_steps=50, future_steps=0, auto_reset=False)
    captured = {}
    for fast in (True, False):
        pol.fast = fast  # read when the kernel is traced: trace it again
        pol._controls = jax.jit(pol._controls_impl, static_argnames="only")
        try:
            captured[fast] = _capture_steps(world, solve)
        finally:
            pol.fast = True
            pol._controls = jax.jit(pol._controls_impl, static_argnames="only")
    torch.testing.assert_close(captured[True], captured[False])
    assert (captured[True] > 0).float().mean() > 0.5


def test_fused_and_jax_backends_play_the_same_game(solve):
    """The fused backend (numba, with the evader's off-grid fallback inside its loop) against
    the JAX path with the fallback in torch: the game evader's commands on world states on and
    off the grid agree to 1e-3, and game-vs-game episodes end at the same step (round-off may
    tip a rare tie)."""
    world = WorldConfig(num_envs=256, episode_steps=50, future_steps=0, auto_reset=False)
    steps = {b: _capture_steps(world, dict(solve, backend=b)) for b in ("fused", "jax")}
    assert (steps["fused"] == steps["jax"]).float().mean() >= 0.97
    assert (steps["fused"] > 0).float().mean() > 0.5

    g = torch.Generator().manual_seed(5)
    n = 4096
    rel = torch.rand(n, 3, generator=g) * torch.tensor([26.0, 26.0, 2 * math.pi]) - torch.tensor(
        [13.0, 13.0, math.pi]
    )  # the grid spans +-9 m: about half of these are off it
    tau = torch.rand(n, generator=g) * 11.0 - 0.5
    out = {}
    for b in ("fused", "jax"):
        ev = evaders.make("game", **dict(solve, backend=b))
        PursuitEvasionEnv(WorldConfig(num_envs=n, episode_steps=50), ev)  # binds it
        assert ev.hj.backend == b
        out[b] = ev.policy_fn(rel, tau, 0.2)
    off = ~in_grid(rel, solve["extent"])
    assert 0.3 < off.float().mean() < 0.7
    torch.testing.assert_close(out["fused"][off], out["jax"][off], rtol=0, atol=1e-5)
    close = (out["fused"] - out["jax"]).abs().amax(-1) <= 1e-3
    assert close.float().mean() >= 0.999


def test_a_process_that_solves_under_two_cache_folders_finds_its_file_in_each(
    tmp_path, monkeypatch
):
    """The in-process memo is per cache folder: the pipeline's stages, run in one process for
    studies with caches of their own, each find the solution in their own."""
    from hjreach import store

    cfg = GameSolveConfig(shape=(21, 21, 12), extent=6.0, accuracy="low", save_every=0.5)
    keys = []
    for name in ("a", "b"):
        monkeypatch.setenv("HJREACH_CACHE", str(tmp_path / name))
        _, key = game_policy(WORLD.pursuer, WORLD.evader, WORLD.capture_radius, 1.0, cfg,
                             progress=False)  # fmt: skip
        assert "value" in store.load(key, tmp_path / name)
        keys.append(key)
    assert keys[0] == keys[1]
