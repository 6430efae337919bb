"""Obstacles in the batched world: no agent ever ends a step inside one, the camera never sees
through one (both against brute force along the segment), spawns are clear, the fused CPU step
is the torch one, and bad configs are one line."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from core.checks import ConfigError
from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.obstacles import LAYOUTS, STOP_SHORT, ObstacleConfig, Obstacles
from learning.world.overrides import world_overrides
from learning.world.sensing import SensingConfig

N = 256


def brute_first_hit(obstacles: Obstacles, x0, y0, x1, y1, samples: int = 2001) -> torch.Tensor:
    """The first of `samples` points along each segment that lies inside an obstacle, as a
    fraction of the segment (1 where none does): a test by points alone."""
    s = torch.linspace(0, 1, samples, dtype=torch.float64)[:, None]
    x = x0.double() + s * (x1 - x0).double()
    y = y0.double() + s * (y1 - y0).double()
    inside = obstacles_double(obstacles).clearance(x, y) < 0  # (samples, N)
    first = torch.where(inside.any(0), inside.double().argmax(0).double() / (samples - 1), 1.0)
    return first


def obstacles_double(obstacles: Obstacles) -> Obstacles:
    out = Obstacles.__new__(Obstacles)
    out.circles, out.boxes = obstacles.circles.double(), obstacles.boxes.double()
    return out


def random_actions(seed: int, steps: int, n: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(steps, n, 2, generator=g) * torch.tensor([6.0, 8.0]) - torch.tensor([3, 4])


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("lag_tau", [0.0, 0.3])
def test_no_agent_ever_ends_a_step_inside_an_obstacle(layout, lag_tau):
    density = {"random": 0.25}.get(layout)  # dense: many collisions
    obstacles = {"layout": layout, **({"density": density} if density else {})}
    cfg = WorldConfig(num_envs=N, obstacles=obstacles, lag_tau=lag_tau, seed=3)
    env = PursuitEvasionEnv(cfg, "dubins", sensing=SensingConfig())
    env.reset()
    collisions = 0
    for a in random_actions(1, 150, N):
        env.step(a)
        clear = env.obstacles.clearance(env.pose[0], env.pose[1])
        fresh = env.step_count == 0  # just reset: a new layout and spawn
        # never inside, and never within 0.5 mm (cut_chords), up to float32 round-off
        assert bool((clear[:, ~fresh] > STOP_SHORT / 2 - 1e-5).all()), "an agent ended inside"
        assert bool((clear[:, fresh] >= cfg.obstacles.min_gap - 1e-4).all())
        # a cut motion stops within one step's chord of the obstacle it drove into
        cut = env.collided & ~fresh
        reach = max(cfg.pursuer.v[1], cfg.evader.v[1]) * cfg.dt
        assert bool((clear[cut] <= reach + 1e-4).all())
        assert bool((env.collisions[cut] >= 1).all())
        collisions += int(cut.sum())
    assert collisions > 50  # the property was put to the test


def test_a_detection_never_passes_through_an_obstacle():
    cfg = WorldConfig(num_envs=N, obstacles={"density": 0.2}, seed=5)
    sensing = SensingConfig()
    env = PursuitEvasionEnv(cfg, "random", sensing=sensing)
    env.reset()
    seen_blocked = checked = hidden = 0
    for a in random_actions(2, 60, N):
        env.step(a)
        fresh = env.step_count == 0
        rel = torch.stack([env.rel[:, 0], env.rel[:, 1], env.rel[:, 2]])
        in_view = env.detector.in_view(rel)
        x0, y0, x1, y1 = env._xp, env._yp, env._xe, env._ye
        truth = brute_first_hit(env.obstacles, x0, y0, x1, y1, samples=1001) < 1
        ok = ~fresh
        seen = env.detector.visible
        seen_blocked += int((seen & truth & ok).sum())
        # in view and clear by a margin (the brute force's resolution): detected
        length = torch.hypot(x1 - x0, y1 - y0)
        margin = obstacles_double(env.obstacles)
        s = torch.linspace(0, 1, 401, dtype=torch.float64)[:, None]
        gap = margin.clearance(x0.double() + s * (x1 - x0).double(),
                               y0.double() + s * (y1 - y0).double()).amin(0)  # fmt: skip
        sure = in_view & ok & (gap > length.double() / 400 + 1e-3)
        assert bool(seen[sure].all())
        checked += int(sure.sum())
        hidden += int((in_view & truth & ok).sum())
    assert seen_blocked == 0
    assert checked > 500 and hidden > 100  # both sides were exercised


@pytest.mark.parametrize("layout", LAYOUTS)
def test_first_hit_matches_a_brute_force_walk_and_the_fused_step_matches_torch(layout):
    g = torch.Generator().manual_seed(7)
    ob = Obstacles(ObstacleConfig(layout=layout, density=0.2), N, device="cpu",
                   dtype=torch.float64, generator=g)  # fmt: skip
    if ob.random:
        ob.reset(torch.arange(N), ob.sample(torch.zeros(2, N)))
    p = torch.rand(4, N, generator=g, dtype=torch.float64) * 16 - 8
    x0, y0, x1, y1 = p
    t = ob.first_hit(x0, y0, x1, y1)
    brute = brute_first_hit(ob, x0, y0, x1, y1)
    start_free = ob.clearance(x0, y0) > 0
    step = 1 / 2000
    apart = ((t - brute).abs() > 2 * step) & start_free
    # where the walk disagrees, the segment only grazes an obstacle between two of its points
    s = torch.linspace(0, 1, 2001, dtype=torch.float64)[:, None]
    depth = ob.clearance(x0 + s * (x1 - x0), y0 + s * (y1 - y0)).amin(0)
    length = torch.hypot(x1 - x0, y1 - y0)
    assert bool((depth[apart] > -length[apart] * step).all())
    assert int(apart.sum()) <= 2
    assert 0.1 < float((t < 1).double().mean()) < 0.99

    # the fused step (numba) against the torch path on the same chords, in a world
    from learning.world import obstacles as module

    if module.kernels() is None:
        pytest.skip("numba is not installed: the torch path is the only one")
    results = []
    for fused in (True, False):
        cfg = WorldConfig(num_envs=N, obstacles={"layout": layout, "density": 0.2}, seed=11,
                          dtype="float64")  # fmt: skip
        env = PursuitEvasionEnv(cfg, "random", sensing=SensingConfig())
        if not fused:
            env._fused = None
        env.reset()
        poses, seen = [], []
        for a in random_actions(4, 60, N):
            env.step(a.double())
            poses.append(env.pose.clone())
            seen.append(env.detector.visible.clone())
        results.append((torch.stack(poses), torch.stack(seen), env.collisions.clone()))
    (pf, sf, cf), (pt, st, ct) = results
    assert torch.allclose(pf, pt, atol=1e-6)
    assert bool((sf == st).all()) and bool((cf == ct).all()) and int(cf.sum()) > 0


def test_spawns_are_clear_and_evaluation_refuses_a_start_inside():
    for layout in LAYOUTS:
        cfg = WorldConfig(num_envs=512, obstacles=layout, seed=1)
        env = PursuitEvasionEnv(cfg, "random")
        env.reset()
        clear = env.obstacles.clearance(env.pose[0], env.pose[1])
        assert bool((clear >= cfg.obstacles.min_gap - 1e-4).all()), layout
    cfg = WorldConfig(num_envs=2, obstacles="pillars", auto_reset=False)
    env = PursuitEvasionEnv(cfg, "random")
    with pytest.raises(ValueError, match="1 of 2 initial states put the evader inside"):
        env.reset(initial=torch.tensor([[1.5, 1.5, 0.0], [3.0, 0.0, 0.0]]))
    env.reset(initial=torch.tensor([[3.0, 0.0, 0.0], [0.0, 3.0, 0.0]]))  # clear: accepted


def test_the_open_world_is_unchanged_and_obstacles_are_a_world_option():
    """Off by default; the layouts' random stream is a fourth one, so spawns, the evader and
    sensing draw as they did without it."""
    base = PursuitEvasionEnv(WorldConfig(num_envs=64, seed=2), "random")
    room = PursuitEvasionEnv(WorldConfig(num_envs=64, seed=2, obstacles="room"), "random")
    assert base.obstacles is None and WorldConfig().obstacles is None
    base.reset()
    room.reset()
    rnd = PursuitEvasionEnv(WorldConfig(num_envs=64, seed=2, obstacles="random"), "random")
    rnd.reset()
    assert torch.equal(base.pose, rnd.pose)  # a random layout is drawn around the same spawns
    over = world_overrides(['obstacles={"layout": "corridor", "min_gap": 0.3}'])
    assert WorldConfig(**over).obstacles == ObstacleConfig(layout="corridor", min_gap=0.3)
    assert WorldConfig(obstacles="pillars").obstacles.layout == "pillars"


@pytest.mark.parametrize(
    "value, message",
    [
        ("forest", "layout"),
        ({"layout": "random", "density": 0.9}, "density"),
        ({"layout": "random", "density": [0.2, 0.1]}, "density"),
        ({"layout": "random", "density": [0, 0]}, "density"),
        ({"layout": "random", "circles": 0, "boxes": 0}, "circles \\+ boxes"),
        ({"lyout": "room"}, "unknown fields lyout"),
        (5, "must be a layout name"),
        ({"occlusion": "yes"}, "occlusion"),
    ],
)
def test_bad_obstacle_configs_are_one_line(value, message):
    with pytest.raises(ConfigError, match=message) as e:
        WorldConfig(obstacles=value)
    assert "\n" not in str(e.value)


def test_an_evader_behind_a_wall_is_hidden_and_seen_once_clear():
    """The corridor's wall between the two: in the cone, out of sight; moved clear: seen."""
    cfg = WorldConfig(num_envs=2, obstacles="corridor", auto_reset=False)
    env = PursuitEvasionEnv(cfg, "random", sensing=SensingConfig())
    # evaders ahead-left beyond the wall at y = 2.0-2.4, and ahead inside the corridor
    env.reset(initial=torch.tensor([[6.0, 3.2, 0.0], [6.0, 1.0, 0.0]]))
    env.step(torch.zeros(2, 2))
    assert bool(env.detector.in_view(env.rel.T).all())  # both in the cone
    assert float(env.pose[1, 1, 0]) > 2.4 and float(env.pose[1, 1, 1]) < 2.0
    assert np.array_equal(env.detector.visible.numpy(), [False, True])


@pytest.mark.parametrize("config", [ObstacleConfig(), ObstacleConfig(density=0.3, boxes=6),
                                    ObstacleConfig(density=(0.0, 0.3))])  # fmt: skip
def test_the_fused_placement_is_the_torch_one(config):
    """Random layouts: the numba loop and the torch ops place the same obstacles from the
    same draws (the dense config leaves slots empty: no room after every try)."""
    from learning.world import obstacles as module

    if module.kernels() is None:
        pytest.skip("numba is not installed: the torch path is the only one")
    ev = torch.rand(2, 512, generator=torch.Generator().manual_seed(1)) * 8 - 4
    out = []
    for fused in (True, False):
        ob = Obstacles(config, 1, device="cpu", dtype=torch.float32,
                       generator=torch.Generator().manual_seed(3))  # fmt: skip
        out.append(ob.sample(ev, fused))
    (c1, b1), (c2, b2) = out
    assert torch.equal(c1, c2) and torch.equal(b1, b2)
    placed = torch.cat([c1[0], b1[0]]) < 1e5
    assert bool(placed.any())
    if config.density == 0.3:
        assert not bool(placed.all())
    # what was placed keeps its gap: bounding circles apart, and off both spawns
    ob = Obstacles(config, 512, device="cpu", dtype=torch.float32, generator=torch.Generator())
    ob.reset(torch.arange(512), (c1, b1))
    assert bool((ob.clearance(torch.zeros(512), torch.zeros(512)) >= config.min_gap - 1e-4).all())
    assert bool((ob.clearance(ev[0], ev[1]) >= config.min_gap - 1e-4).all())


def test_the_gymnasium_and_pettingzoo_envs_take_obstacles():
    gymnasium = pytest.importorskip("gymnasium")
    import learning.adapters.gymnasium  # noqa: F401  (registers the envs)

    envs = gymnasium.make_vec("hjpursuit/Pursuit-v0", num_envs=8, world={"obstacles": "pillars"})
    envs.reset(seed=0)
    for _ in range(20):
        envs.step(envs.action_space.sample())
    world = envs.unwrapped._b.env
    assert world.obstacles is not None and world.obstacles.config.layout == "pillars"
    assert bool((world.obstacles.clearance(world.pose[0], world.pose[1]) > 0).all())
    pz = pytest.importorskip("learning.adapters.pettingzoo")
    env = pz.parallel_env(world={"obstacles": "room"})
    env.reset(seed=1)
    for _ in range(20):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    world = env._b.env
    assert world.obstacles.config.layout == "room"
    assert bool((world.obstacles.clearance(world.pose[0], world.pose[1]) > 0).all())


@pytest.mark.parametrize("fused", [True, False])
def test_a_pursuer_grazing_a_wall_is_never_stuck_and_its_filter_sees_it_stop(fused):
    """Pursuers driven along the room's inner wall at grazing angles (where 1 mm along the
    chord is far less than 1 mm off the face), then turned away: every one moves off again.
    One driven into the wall stops, and the velocity the filter is fed says so."""
    n = 2048
    cfg = WorldConfig(num_envs=n, obstacles="room", auto_reset=False, future_steps=0)
    env = PursuitEvasionEnv(cfg, "straight", sensing=SensingConfig())
    if not fused:
        env._fused = None
    env.reset(initial=torch.tensor([[-4.0, -4.0, 0.0]]).expand(n, 3))
    # the wall x in [2.7, 3.3], y in [-2.5, 0.5]: approach its left face from x = 2.69..2.7
    g = torch.Generator().manual_seed(0)
    env.pose[0, 0] = 2.699 - 4e-3 * torch.rand(n, generator=g)  # 1-5 mm off the face
    env.pose[1, 0] = -2.3
    env.pose[2, 0] = math.pi / 2 - 1e-3 - 4e-3 * torch.rand(n, generator=g)  # +y, into it
    for _ in range(3):
        env.step(torch.tensor([[3.0, 0.0]]).expand(n, 2))
    assert int((env.collisions[0] > 0).sum()) > n // 4
    assert bool((env.obstacles.clearance(env.pose[0, :1], env.pose[1, :1]) > 0).all())
    env.pose[2, 0] = math.pi  # turned away from the face
    start = env.pose[0, 0].clone()
    env.step(torch.tensor([[3.0, 0.0]]).expand(n, 2))
    assert bool((env.pose[0, 0] < start - 0.5).all()), "a pursuer stayed stuck on the wall"
    # straight into the face: stopped short, and the filter is fed the velocity it achieved
    env.pose[0, 0], env.pose[1, 0], env.pose[2, 0] = 2.5, -1.0, 0.0
    env.step(torch.tensor([[3.0, 0.0]]).expand(n, 2))
    assert bool((env.pose[0, 0] < 2.7).all() & (env.pose[0, 0] > 2.69).all())
    env.step(torch.tensor([[3.0, 0.0]]).expand(n, 2))
    assert float(env.u[0, 0].abs().max()) < 1e-3 and bool(env.collided[0].all())


def test_evaluation_and_replay_play_on_a_named_layout(tmp_path):
    """Evaluation's initial conditions are drawn clear of a named layout (unchanged without
    one), its trajectories keep each episode's layout, and the replay draws it."""
    from learning.eval.evaluate import evaluate
    from learning.eval.replay import main as replay
    from learning.world.env import spawn
    from learning.world.episodes import initial_conditions

    open_ics = initial_conditions(200, 0)
    assert torch.equal(open_ics, spawn(WorldConfig(), 200, torch.Generator().manual_seed(0)))
    world = WorldConfig(obstacles="pillars")
    ics = initial_conditions(200, 0, world)
    fixed = Obstacles(world.obstacles, 1, device="cpu", dtype=torch.float64, generator=None)
    assert bool((fixed.clearance(ics[:, 0], ics[:, 1], envs=slice(0, 1)) >= 0.5).all())
    assert bool((open_ics != ics).any(1).any())  # some were drawn again
    ds = evaluate(["pure-pursuit"], ["random"], 20, 0, world=world, trajectories=True)
    assert ds.obstacle_circles.shape == (20, 16, 3) and ds.obstacle_boxes.shape == (20, 0, 4)
    out = tmp_path / "ep.png"
    args = ["--pursuer", "pure-pursuit", "--evader", "random", "--ic", "1", "--ics", "20"]
    assert replay([*args, "--world", "obstacles=pillars", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    from learning.eval.replay import _frame, episode

    ep = episode(ds, "pure-pursuit", "random", 1)
    assert ep["circles"].shape == (16, 3) and ep["boxes"].shape == (0, 4)
    fig, ax = plt.subplots()
    _frame(ax, ep, 0)
    drawn = [p for p in ax.patches if isinstance(p, Circle)]
    assert sorted((p.center, p.radius) for p in drawn) == sorted(
        ((float(x), float(y)), float(r)) for x, y, r in ep["circles"]
    )
    plt.close(fig)


@pytest.mark.parametrize("layout", ["random", "pillars", "room"])
def test_the_fused_ray_fan_is_first_hit(layout):
    obstacles = {"layout": layout, **({"density": 0.2} if layout == "random" else {})}
    env = PursuitEvasionEnv(WorldConfig(num_envs=N, obstacles=obstacles, seed=8), "random")
    env.reset()
    g = torch.Generator().manual_seed(1)
    x, y = env.pose[0, 1], env.pose[1, 1]
    heading = torch.rand(5, N, generator=g) * 2 * math.pi
    fused = env.obstacles.fan(x, y, heading, 2.5)
    ends = (x + 2.5 * torch.cos(heading), y + 2.5 * torch.sin(heading))
    brute = env.obstacles.first_hit(x.expand(5, N), y.expand(5, N), *ends)
    torch.testing.assert_close(fused, brute, atol=1e-5, rtol=0)
    assert bool((fused < 1).any()), "some rays are blocked"
    some = torch.arange(0, N, 3)
    part = env.obstacles.fan(x[some], y[some], heading[:, some], 2.5, envs=some)
    torch.testing.assert_close(part, fused[:, some])
    torch.testing.assert_close(env.obstacles.fan(x, y, heading, 2.5, fused=False), fused,
                               atol=1e-5, rtol=0)  # fmt: skip


def test_a_density_range_draws_each_episodes_coverage():
    """density [lo, hi]: each layout covers about its own draw of it, a number does not vary."""
    ev = torch.rand(2, 2000, generator=torch.Generator().manual_seed(1)) * 8 - 4
    covered = {}
    for density in (0.1, (0.0, 0.2)):
        ob = Obstacles(ObstacleConfig(density=density), 1, device="cpu", dtype=torch.float64,
                       generator=torch.Generator().manual_seed(3))  # fmt: skip
        c, b = ob.sample(ev)
        area = (math.pi * c[2] ** 2).sum(0) + (4 * b[2] * b[3]).sum(0)
        covered[density] = (area / 16.0**2).numpy()
    fixed, drawn = covered[0.1], covered[(0.0, 0.2)]
    assert abs(fixed.mean() - 0.1) < 0.02 and abs(drawn.mean() - 0.1) < 0.02
    assert drawn.std() > 3 * fixed.std()  # the slots' own sizes vary too
    assert drawn.min() < 0.02 and drawn.max() > 0.18
    assert WorldConfig(obstacles={"density": [0.0, 0.2]}).obstacles.density == (0.0, 0.2)
