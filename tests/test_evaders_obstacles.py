"""Evaders among obstacles: the scripted ones steer clear (fewer collisions, the same evader in
the open field, a plan that is what they then fly), and the hiding evader spends more of its
time out of the pursuer's sight than an evader that ignores the obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from core.unicycle import UnicycleLimits, arc_step, track_velocity
from evaders.game import flee_radially
from evaders.steer import steer_clear, steer_plan
from learning.eval.evaluate import evaluate
from learning.world.env import PursuitEvasionEnv, WorldConfig
from studies.obstacles import live_steps

N = 512


def _collisions(layout: str, name: str, steer: bool, steps: int = 100) -> int:
    obstacles = {"layout": "random", "density": 0.2} if layout == "random" else layout
    cfg = WorldConfig(num_envs=N, obstacles=obstacles, seed=5, future_steps=0)
    env = PursuitEvasionEnv(cfg, name, steer=steer)
    obs = env.reset()
    still = torch.zeros(N, 2)
    for _ in range(steps):
        obs, *_ = env.step(still)
    return int(env.collisions[1].sum())


@pytest.mark.parametrize("name", ["random", "dubins"])
@pytest.mark.parametrize("layout", ["pillars", "room", "random"])
def test_scripted_evaders_steer_clear_of_obstacles(name, layout):
    plain, steered = _collisions(layout, name, False), _collisions(layout, name, True)
    assert plain > 50, "the layout is met often enough to tell"
    assert steered < 0.25 * plain, (plain, steered)


@pytest.mark.parametrize("name", ["random", "dubins"])
def test_steering_changes_nothing_in_the_open_field(name):
    runs = []
    for steer in (False, True):
        env = PursuitEvasionEnv(WorldConfig(num_envs=64, seed=2), name, steer=steer)
        env.reset()
        poses = []
        for _ in range(30):
            obs, *_ = env.step(torch.tensor([[1.0, 0.5]]).expand(64, 2))
            poses.append(env.pose.clone())
            futures = obs.future.clone()
        runs.append((torch.stack(poses), futures))
    assert torch.equal(runs[0][0], runs[1][0]) and torch.equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("name", ["random", "dubins"])
def test_a_steered_plan_is_what_the_evader_then_flies(name):
    """The privileged future's commands at one step are the commands the evader applies over
    the next steps, wherever it touches no obstacle on the way."""
    cfg = WorldConfig(num_envs=N, obstacles="pillars", seed=4, auto_reset=False)
    env = PursuitEvasionEnv(cfg, name)
    env.reset()  # at the spawn: among the pillars
    plan = env.evader.plan(env.evader_obs(), 8)  # (N, 8, 2)
    env.evader.steer = False
    drawn = env.evader.plan(env.evader_obs(), 8)
    env.evader.steer = True
    assert not torch.equal(plan, drawn), "some evaders steer within the plan"
    applied, hit = [], torch.zeros(N, dtype=torch.bool)
    for _ in range(8):
        obs, _, _, info = env.step(torch.zeros(N, 2))
        applied.append(env.u[:, 1].T.clone())
        hit |= info["collided"][1]
    applied = torch.stack(applied, 1)
    keep = ~hit & ~env.done
    assert keep.sum() > N // 2
    torch.testing.assert_close(plan[keep], applied[keep], atol=1e-5, rtol=0)


def test_track_velocity_heads_where_it_is_told():
    g = torch.Generator().manual_seed(0)
    d = torch.randn(1000, 2, generator=g, dtype=torch.float64)
    theta = torch.rand(1000, generator=g, dtype=torch.float64) * 2 * math.pi - math.pi
    free = UnicycleLimits(v=(0.0, 10.0), w=(-100.0, 100.0))  # it can turn within the step
    u = track_velocity(d, theta, free, 0.2)
    end = arc_step(torch.stack((torch.zeros(1000), torch.zeros(1000), theta), -1).double(), u, 0.2)
    heading = torch.atan2(d[:, 1], d[:, 0])
    torch.testing.assert_close(
        torch.cos(end[:, 2] - heading), torch.ones(1000, dtype=torch.float64)
    )
    # the chord makes progress along d, never against it
    progress = end[:, 0] * d[:, 0] + end[:, 1] * d[:, 1]
    assert bool((progress >= -1e-12).all())
    assert bool((u[:, 0] <= torch.linalg.vector_norm(d, dim=-1) + 1e-12).all())


def test_the_hiding_evader_flees_in_the_open_field():
    env = PursuitEvasionEnv(WorldConfig(num_envs=64, seed=1), "hiding")
    env.reset()
    obs = env.evader_obs()
    want = flee_radially(obs.rel_evader, env.config.evader, env.config.dt)
    torch.testing.assert_close(env.evader.policy(obs), want)


@pytest.mark.parametrize("layout", ["pillars", "random", "room"])
def test_the_hiding_evader_stays_out_of_sight_longer(layout):
    """Against pure pursuit on the Kalman estimate, with occlusion: the hiding evader is caught
    less often than the random one and is in sight in a smaller share of the steps it lives
    through (measured on 200 ICs, caught / in sight: pillars 0.200 / 0.098 against 0.425 /
    0.162, random layouts 0.050 / 0.203 against 0.710 / 0.349, the room 0.425 / 0.217 against
    0.770 / 0.311)."""
    world = WorldConfig(obstacles=layout)
    ds = evaluate(["pure-pursuit-kf"], ["random", "hiding"], n_ic=200, world=world,
                  trajectories=True)  # fmt: skip
    seen, caught = {}, {}
    for e in ("random", "hiding"):
        sel = dict(pursuer="pure-pursuit-kf", evader=e)
        t = ds.time_to_capture.sel(**sel).values
        detected = ds.detected.sel(**sel).values  # (ic, step)
        seen[e] = detected[live_steps(t, detected.shape[1], world.dt)].mean()
        caught[e] = np.isfinite(t).mean()
    assert caught["hiding"] < 0.7 * caught["random"], caught
    assert seen["hiding"] < 0.85 * seen["random"], seen


@pytest.mark.parametrize("layout", ["random", "pillars", "corridor"])
def test_the_compiled_steering_makes_the_torch_loops_choices(layout):
    """steer_plan in the world's one compiled loop against its torch loop over the horizon
    (an obstacles object with only the ray fan), on plans that meet obstacles."""
    obstacles = {"layout": layout, **({"density": 0.2} if layout == "random" else {})}
    env = PursuitEvasionEnv(WorldConfig(num_envs=N, obstacles=obstacles, seed=3), "random")
    env.reset()
    g = torch.Generator().manual_seed(0)
    plan = torch.rand(N, 8, 2, generator=g) * torch.tensor([2.5, 4.0]) - torch.tensor([0, 2.0])
    state, limits = env.evader_obs().evader, env.config.evader

    class RaysOnly:
        fan = env.obstacles.fan

    fused = steer_plan(env.obstacles, state, plan, limits, env.config.dt)
    loop = steer_plan(RaysOnly(), state, plan, limits, env.config.dt)
    assert bool((fused != plan).any()), "some commands are steered"
    torch.testing.assert_close(fused, loop, atol=1e-5, rtol=0)
    one = steer_clear(env.obstacles, state, plan[:, 0], limits, env.config.dt)
    torch.testing.assert_close(one, fused[:, 0])
    torch.testing.assert_close(
        steer_clear(env.obstacles, state, plan[:, 0], limits, env.config.dt, fused=False), one,
        atol=1e-5, rtol=0,
    )  # fmt: skip
