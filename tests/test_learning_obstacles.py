"""What the learned pursuers read of the obstacles: the teacher's privileged features of the
nearest obstacles (against a per-environment brute force), the student's depth rays (against
segment tests along each ray), the networks built on them, and a teacher and a student trained
among obstacles that play from their checkpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from learning.agents.learned import StudentPursuer, TeacherPursuer
from learning.agents.networks import ActorCritic, NetConfig, Student, StudentNetConfig
from learning.training.student import StudentConfig
from learning.training.student import train as train_student
from learning.training.teacher import TeacherConfig
from learning.training.teacher import train as train_teacher
from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.features import TeacherObs, student_obs
from learning.world.obstacles import DEPTH_REACH, OBSTACLE_DIM
from learning.world.sensing import SensingConfig

N = 64
DENSE = {"layout": "random", "density": 0.2}


def brute_nearest(env, k: int) -> np.ndarray:
    """Obstacles.nearest by a loop over environments and obstacles in float64."""
    c, b = env.obstacles.circles.double().numpy(), env.obstacles.boxes.double().numpy()
    pose = env.pose[:, 0].double().numpy()
    out = np.zeros((env.n, k, OBSTACLE_DIM))
    for e in range(env.n):
        x, y, th = pose[:, e]
        rows = []
        for j in range(c.shape[1]):
            cx, cy, r = c[:, j, e]
            if r <= 0 or abs(cx) > 1e5:
                continue
            d = math.hypot(cx - x, cy - y)
            qx, qy = x + (cx - x) * (1 - r / d), y + (cy - y) * (1 - r / d)
            rows.append((d - r, qx, qy, cx, cy, r))
        for j in range(b.shape[1]):
            cx, cy, hx, hy = b[:, j, e]
            if hx <= 0 or abs(cx) > 1e5:
                continue
            qx, qy = min(max(x, cx - hx), cx + hx), min(max(y, cy - hy), cy + hy)
            rows.append((math.hypot(qx - x, qy - y), qx, qy, cx, cy, math.hypot(hx, hy)))
        rows.sort()
        cos, sin = math.cos(th), math.sin(th)
        for i, (_, qx, qy, cx, cy, size) in enumerate(rows[:k]):
            frame = [(px - x) * cos + (py - y) * sin for px, py in ((qx, qy), (cx, cy))]
            side = [(py - y) * cos - (px - x) * sin for px, py in ((qx, qy), (cx, cy))]
            out[e, i] = (frame[0], side[0], frame[1], side[1], size, 1.0)
    return out


@pytest.mark.parametrize("layout", ["random", "pillars", "room"])
def test_the_nearest_obstacles_are_a_brute_force_search_in_the_pursuers_frame(layout):
    obstacles = DENSE if layout == "random" else {"layout": layout}
    env = PursuitEvasionEnv(WorldConfig(num_envs=N, obstacles=obstacles, seed=3), "random")
    env.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(6):  # away from the spawn, turned
        env.step(torch.rand(N, 2, generator=g) * torch.tensor([3.0, 4.0]) - torch.tensor([0, 2]))
    k = 12  # more than the named layouts have: the rest are zeros
    got = env.observation().near_obstacles(k).double().numpy()
    want = brute_nearest(env, k)
    np.testing.assert_allclose(got, want, atol=2e-4)
    present = got[..., 5] == 1
    assert present[:, 0].all()
    # the present come first, nearest first: the distance to the nearest point grows
    assert not (present[:, 1:] & ~present[:, :-1]).any()
    dist = np.hypot(got[..., 0], got[..., 1])
    assert np.all(np.diff(dist, axis=1)[present[:, 1:]] >= -1e-4)


def test_the_open_field_has_no_obstacles_to_show_and_a_clear_depth_image():
    env = PursuitEvasionEnv(WorldConfig(num_envs=8), "random", sensing=SensingConfig())
    obs = env.reset()
    assert torch.equal(obs.near_obstacles(3), torch.zeros(8, 3, OBSTACLE_DIM))
    assert torch.equal(obs.depth(5), torch.ones(8, 5))


def test_depth_rays_stop_where_a_segment_test_meets_an_obstacle():
    sensing = SensingConfig()
    env = PursuitEvasionEnv(WorldConfig(num_envs=N, obstacles=DENSE, seed=5), "random",
                            sensing=sensing)  # fmt: skip
    obs = env.reset()
    rays = 9
    depth = obs.depth(rays)
    assert depth.shape == (N, rays) and bool((depth < 1).any()) and bool((depth >= 0).all())
    fov = sensing.detector.fov
    x, y, th = env.pose[0, 0], env.pose[1, 0], env.pose[2, 0]
    for i, a in enumerate(np.linspace(-fov / 2, fov / 2, rays)):  # the edges and the axis
        ends = (x + DEPTH_REACH * torch.cos(th + a), y + DEPTH_REACH * torch.sin(th + a))
        want = env.obstacles.first_hit(x, y, *ends)
        torch.testing.assert_close(depth[:, i], want, atol=1e-5, rtol=0)
    # computed once a step: the same tensor until the world moves
    assert obs.depth(rays) is depth
    env.step(torch.ones(N, 2))
    assert env.observation().depth(rays) is not depth


def test_the_networks_read_the_obstacles_and_refuse_them_where_they_are_not_privileged():
    world = WorldConfig(num_envs=4, obstacles=DENSE, future_steps=8)
    env = PursuitEvasionEnv(world, "random", sensing=SensingConfig())
    obs = env.reset()
    for arch in ("lookahead", "reactive", "lookback"):
        net = ActorCritic(arch, 8, NetConfig(obstacles=3))
        build = TeacherObs(arch, world.horizon_s, obstacles=3)
        x, v = build.actor(obs, torch.zeros(4, 2)), build.critic(obs)
        assert x.shape == (4, net.actor_dim) and v.shape == (4, net.critic_dim)
        mean, _ = net.actor_mean(x, net.init_hidden(4))
        assert mean.shape == (4, 2) and net.value(v).shape == (4,)
        # the obstacle features follow the relative state in both inputs
        torch.testing.assert_close(x[:, 4 : 4 + 3 * OBSTACLE_DIM], v[:, 4 : 4 + 3 * OBSTACLE_DIM])
    lookahead = ActorCritic("lookahead", 8, NetConfig(obstacles=3))
    z = lookahead.latent(TeacherObs("lookahead", world.horizon_s, obstacles=3).actor(obs))
    assert z.shape == (4, lookahead.config.latent_dim)  # the encoder reads the future alone
    student = Student("partial", StudentNetConfig(depth_rays=7))
    assert student.observe(obs).shape == (4, student.obs_dim)
    torch.testing.assert_close(student.observe(obs)[:, -7:], obs.depth(7))
    assert torch.equal(student.observe(obs)[:, :-7], student_obs("partial", obs))
    with pytest.raises(ValueError, match="privileged"):
        ActorCritic("reactive", 0, NetConfig(obstacles=2), obs_dim=8, critic_dim=10)


@pytest.mark.long
def test_a_teacher_and_student_trained_among_obstacles_play_from_their_checkpoints(tmp_path):
    torch.set_num_threads(1)
    world = {"obstacles": DENSE}
    t = TeacherConfig.from_preset("smoke", iterations=2, net={"obstacles": 4},
                                  world_overrides=world)  # fmt: skip
    train_teacher(t, tmp_path / "t", progress=False)
    s = StudentConfig.from_preset(
        "smoke", teacher=str(tmp_path / "t" / "checkpoint.pt"), mode="partial", iterations=4,
        checkpoint_every=4, num_envs=32, net={"depth_rays": 8},
    )  # fmt: skip
    train_student(s, tmp_path / "s", progress=False)
    teacher = TeacherPursuer.load(tmp_path / "t" / "checkpoint.pt")
    student = StudentPursuer.load(tmp_path / "s" / "checkpoint.pt")
    assert teacher.policy.config.obstacles == 4 and student.student.config.depth_rays == 8
    cfg = WorldConfig(num_envs=16, obstacles=DENSE, seed=2)
    env = PursuitEvasionEnv(cfg, "random", sensing=student.sensing or SensingConfig())
    obs = env.reset()
    teacher.bind(cfg)
    student.bind(cfg)
    for _ in range(3):
        for u in (teacher.act(obs), student.act(obs)):
            assert u.shape == (16, 2) and bool(torch.isfinite(u).all())
        obs = env.step(student.act(obs))[0]


def test_the_studies_that_need_the_game_refuse_the_obstacles_variant_before_training(
    tmp_path, capsys
):
    from learning.variants import variant
    from studies import claims, train_vs_test_matrix
    from studies.cli import preset_of
    from studies.plan import Plan

    where = ["--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "out")]
    assert train_vs_test_matrix.main(["--preset", "smoke", "--variant", "obstacles", *where]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no game is solved around the obstacles of the 'random'" in err
    assert claims.main(["--preset", "smoke", "--variants", "obstacles", *where]) == 2
    assert "the claims are measured in the open field" in capsys.readouterr().err
    assert not (tmp_path / "cache").exists()  # nothing ran
    # what studies.obstacles trains there needs no game
    plan = Plan(dict(preset_of("smoke"), size="smoke", variant=variant("obstacles").data()))
    plan.student("random", "partial", 0)
    teacher = plan.stages["teacher/random/s0"].config["values"]
    assert teacher["net"]["obstacles"] == 4 and teacher["world_overrides"]["obstacles"]
    assert plan.stages["student/partial-random/s0"].config["values"]["net"]["depth_rays"] == 16


def test_what_a_reset_hook_reads_is_not_served_after_the_reset():
    cfg = WorldConfig(num_envs=N, obstacles=DENSE, seed=6, episode_steps=3)
    env = PursuitEvasionEnv(cfg, "random", sensing=SensingConfig())
    env.reset()
    seen = []
    env.before_reset = lambda ids: seen.append(env.observation().near_obstacles(2).clone())
    for _ in range(3):  # the third step ends every episode: new spawns and layouts
        obs = env.step(torch.ones(N, 2))[0]
    assert seen, "the hook ran"
    fresh = env.obstacles.nearest(env.pose[0, 0], env.pose[1, 0], env.pose[2, 0], 2)
    torch.testing.assert_close(obs.near_obstacles(2), fresh)
    assert not torch.allclose(seen[-1], fresh)


def test_one_depth_ray_looks_along_the_axis_and_a_short_camera_sees_no_further():
    from learning.world.sensing import DetectorConfig

    short = SensingConfig(detector=DetectorConfig(max_range=5.0))
    env = PursuitEvasionEnv(WorldConfig(num_envs=N, obstacles=DENSE, seed=5), "random",
                            sensing=short)  # fmt: skip
    obs = env.reset()
    x, y, th = env.pose[0, 0], env.pose[1, 0], env.pose[2, 0]
    ends = (x + DEPTH_REACH * torch.cos(th), y + DEPTH_REACH * torch.sin(th))
    axis = env.obstacles.first_hit(x, y, *ends).clamp(max=5.0 / DEPTH_REACH)
    torch.testing.assert_close(obs.depth(1)[:, 0], axis, atol=1e-5, rtol=0)
    assert float(obs.depth(9).max()) == pytest.approx(5.0 / DEPTH_REACH)


def test_the_robot_controller_refuses_a_student_that_reads_depth():
    from learning.deploy.controller import StudentStep

    with pytest.raises(ValueError, match="depth rays"):
        StudentStep(Student("partial", StudentNetConfig(depth_rays=4)), WorldConfig())
