"""Scripted evaders: their commands follow the SPEC, checked on the commands they execute."""

import math

import numpy as np
import pytest
import torch

from evaders.base import WorldSpec
from learning.world.env import PursuitEvasionEnv, WorldConfig


def executed_commands(evader, n=400, steps=100, **params):
    """Run a world with a still pursuer and record the evader's executed [v, w] (N, steps, 2)."""
    env = PursuitEvasionEnv(
        WorldConfig(num_envs=n, auto_reset=False, capture_radius=0.01, spawn_radius=(2.0, 6.0)),
        evader,
        **params,
    )
    env.reset()
    out = []
    with torch.inference_mode():
        for _ in range(steps):
            env.step(torch.zeros(n, 2))
            out.append(env.u[:, 1].T.clone())
    return torch.stack(out, 1), env


def runs(x):
    """Lengths and values of constant runs in a 1-D sequence."""
    change = np.flatnonzero(np.diff(x) != 0) + 1
    bounds = np.r_[0, change, len(x)]
    return np.diff(bounds), x[bounds[:-1]]


def test_random_primitives_and_hold_durations():
    u, _ = executed_commands("random", n=300)
    v, w = u[..., 0].double().numpy(), u[..., 1].double().numpy()
    speeds = np.array([0.0, 2.5 / 3, 1.25, 2.5])
    assert np.abs(v[..., None] - speeds).min(-1).max() < 1e-6
    assert set(np.unique(w)) <= {-2.0, -1.0, 0.0, 1.0, 2.0}
    # each env holds every primitive for one whole number of steps in [5, 15] (1-3 s): all its
    # command changes fall on multiples of that hold
    holds = []
    for i in range(300):
        change = np.flatnonzero(np.diff(v[i] * 10 + w[i]) != 0) + 1
        fits = [h for h in range(5, 16) if np.all(change % h == 0)]
        assert fits, (i, change)
        if len(change) >= 3:
            holds.append(max(fits))
    assert set(holds) == set(range(5, 16))
    # the release's set weights full speed 4 / 7
    assert abs((v[:, 0] == 2.5).mean() - 4 / 7) < 0.08


def test_random_shared_hold_is_one_for_all_envs_and_episodes():
    """The release's convention: one hold drawn once, for every environment and episode."""
    u, env = executed_commands("random", n=300, hold="shared")
    v, w = u[..., 0].double().numpy(), u[..., 1].double().numpy()
    h = env.evader.shared_hold
    assert 5 <= h <= 15
    for i in range(300):  # every change falls on a multiple of the one hold
        change = np.flatnonzero(np.diff(v[i] * 10 + w[i]) != 0) + 1
        assert np.all(change % h == 0), (i, change)
    env.evader.reset(torch.arange(0, 300, 2))  # new episodes keep it
    torch.testing.assert_close(env.evader.inv_hold, torch.full((300,), 1.0 / h))
    per_episode = executed_commands("random", n=300)[1].evader
    assert per_episode.shared_hold is None and per_episode.inv_hold.unique().numel() > 5


def test_random_paper_primitives():
    u, _ = executed_commands("random", n=200, primitives="paper")
    assert set(np.unique(u[..., 0].numpy())) <= {0.0, 1.25, 2.5}


def test_dubins_structure():
    u, _ = executed_commands("dubins", n=400)
    v, w = u[..., 0].numpy(), u[..., 1].numpy()
    assert np.all(v == 2.5)
    assert set(np.unique(w)) <= {-2.0, 0.0, 2.0}
    same, opposite, first_left = 0, 0, 0
    for i in range(400):
        lengths, values = runs(w[i])
        assert values[0] == 0.0  # starts straight
        fwd = lengths[values == 0][:-1]  # the last run may be cut by the episode end
        turns = lengths[values != 0][:-1]
        # tau_fwd ~ U[2, 4] s and tau_turn ~ U[0.6, 1.4] s, quantised to 0.2 s steps
        assert np.all((fwd >= 9) & (fwd <= 21)), fwd
        assert np.all((turns >= 2) & (turns <= 8)), turns
        # within one episode each kind of run keeps its duration (within one step)
        assert np.ptp(fwd[1:]) <= 1 if len(fwd) > 2 else True
        sides = np.sign(values[values != 0])
        first_left += sides[0] > 0
        same += int(np.sum(sides[1:] == sides[:-1]))
        opposite += int(np.sum(sides[1:] != sides[:-1]))
    assert abs(opposite / (same + opposite) - 0.7) < 0.04
    assert abs(first_left / 400 - 0.5) < 0.08


def test_straight_evader_flees_on_a_line():
    u, env = executed_commands("straight", n=50, steps=20)
    assert torch.all(u[..., 0] == 2.5) and torch.all(u[..., 1] == 0)
    # it spawned facing away from the (still) pursuer: range grew by exactly 20 * 0.2 * 2.5
    r = env.rel[:, :2].norm(dim=1)
    assert torch.all(r >= 2.0 + 10.0 - 1e-4)


def test_fov_evader_leaves_the_cone_and_stays_out():
    fov = 1.54
    n = 64
    env = PursuitEvasionEnv(
        WorldConfig(num_envs=n, auto_reset=False, dtype="float64"), "fov-evader", fov=fov
    )
    # all start straight ahead of the pursuer (inside the cone), facing away
    b = torch.linspace(-0.5, 0.5, n, dtype=torch.float64)
    r = torch.linspace(2.0, 6.0, n, dtype=torch.float64)
    env.reset(initial=torch.stack((r * torch.cos(b), r * torch.sin(b), b), -1))
    bearing, dist = [], []
    for _ in range(60):
        env.step(torch.zeros(n, 2, dtype=torch.float64))
        bearing.append(torch.atan2(env.rel[:, 1], env.rel[:, 0]).abs())
        dist.append(env.rel[:, :2].norm(dim=1))
    bearing, dist = torch.stack(bearing, 1), torch.stack(dist, 1)
    out = bearing > fov / 2
    first_out = out.float().argmax(1)
    assert out.any(1).all(), "every evader left the cone"
    assert first_out.max() <= 15  # within 3 s, even from 6 m dead ahead
    for i in range(n):
        assert out[i, first_out[i] :].all(), "and stayed out"
    # while fleeing: it ends farther away than it started
    assert (dist[:, -1] > r + 5).all()


def test_fov_evader_steers_away_from_the_cone_axis():
    # it is a reactive evader: its commands depend on where the pursuer is
    from evaders import make

    ev = make("fov-evader")
    assert ev.reactive
    ev.bind(WorldSpec(num_envs=2, dtype=torch.float64))
    from evaders.base import EvaderObs

    p = torch.zeros(2, 3, dtype=torch.float64)
    e = torch.tensor([[3.0, 0.5, 0.0], [-3.0, 0.0, math.pi]], dtype=torch.float64)
    u = ev.act(EvaderObs(p, e, torch.zeros(2, dtype=torch.long), 0.2, 20.0))
    assert u[0, 1] > 0  # in view, left of centre: turns left, away from the cone's axis
    assert abs(u[1, 1]) < 1e-9  # straight behind: keeps fleeing radially


@pytest.mark.parametrize("name", ["random", "dubins"])
def test_reset_subset_only_changes_those_envs(name):
    env = PursuitEvasionEnv(WorldConfig(num_envs=20, auto_reset=False), name)
    env.reset()
    before = env.evader.plan(env.evader_obs(), 8).clone()
    env.evader.reset(torch.tensor([3, 7]))
    after = env.evader.plan(env.evader_obs(), 8)
    keep = torch.ones(20, dtype=torch.bool)
    keep[[3, 7]] = False
    assert torch.equal(before[keep], after[keep])
    mask = torch.zeros(20, dtype=torch.bool)
    mask[5] = True
    env.evader.reset(mask)
    assert torch.equal(env.evader.plan(env.evader_obs(), 8)[0], after[0])


@pytest.mark.parametrize("name", ["random", "dubins"])
def test_streams_do_not_depend_on_the_privileged_future(name):
    """A world without the privileged future (evaluation of students) draws the same random
    episodes as one with it (teachers), so every pursuer meets the same evader."""
    from learning.world.env import PursuitEvasionEnv, WorldConfig

    paths = []
    for k in (0, 8):
        env = PursuitEvasionEnv(WorldConfig(num_envs=64, future_steps=k, seed=3), name)
        env.reset()
        steps = []
        for t in range(250):  # several episodes: resets draw from the pool too
            u = torch.stack((torch.full((64,), 1.0 + (t % 3)), torch.zeros(64)), -1)
            env.step(u.to(env.dtype))
            steps.append(env.evader_state.clone())
        paths.append(torch.stack(steps))
    assert torch.equal(paths[0], paths[1])
