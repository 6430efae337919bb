"""A student on one robot: the controller driven by the world's detections gives the batched
student pursuer's commands and capture times; the exported network and the numpy /
onnxruntime runtime give the controller's commands."""

from __future__ import annotations

import math
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import torch

from learning import agents
from learning.agents.learned import StudentPursuer
from learning.deploy.controller import Controller
from learning.training.student import StudentConfig
from learning.training.student import train as train_student
from learning.training.teacher import TeacherConfig
from learning.training.teacher import train as train_teacher
from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.episodes import initial_conditions

N_ICS = 64


@pytest.fixture(scope="module")
def student_ck(tmp_path_factory):
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("deploy")
    t = train_teacher(TeacherConfig.from_preset("smoke", iterations=2), root / "t", progress=False)
    cfg = StudentConfig.from_preset("smoke", teacher=str(t["checkpoint"]), iterations=4, fov=1.2)
    return train_student(cfg, root / "s", progress=False)["checkpoint"]


def detections_of(env) -> list:
    det = env.detector
    seen = det.visible.tolist()
    return [tuple(m) if v else None for m, v in zip(det.measurement.tolist(), seen, strict=True)]


def play(student_ck, closed_loop: bool):
    """The first N_ICS evaluation ICs played by the batched student pursuer and, step by step,
    by one Controller per robot. Open loop: the robots get the batched world's detections; closed
    loop: their own world's (same seed). Returns both command sequences and capture times."""
    pursuer = agents.make("student", checkpoint=student_ck)
    world = WorldConfig(num_envs=N_ICS, auto_reset=False, future_steps=0)
    ics = initial_conditions(N_ICS, 0, world)
    envs = [PursuitEvasionEnv(world, "dubins", sensing=pursuer.sensing) for _ in range(2)]
    obs = envs[0].reset(initial=ics)
    envs[1].reset(initial=ics)
    pursuer.bind(world)
    one = Controller.load(student_ck)  # a robot's controller; each robot its own copy of it
    robots = [Controller(one.student, one.sensing, one.world, one.memory_reset)
              for _ in range(N_ICS)]  # fmt: skip
    for r, ic in zip(robots, ics, strict=True):
        r.reset(initial=tuple(ic.tolist()))
    detections = [None] * N_ICS
    cmds, ttc = ([], []), (np.full(N_ICS, math.nan), np.full(N_ICS, math.nan))
    running = []  # the batched episode had not ended before this step
    seen = []  # the detections the robots got, step by step
    with torch.inference_mode():
        for t in range(world.episode_steps):
            running.append(~envs[0].done.numpy().copy())
            u0 = pursuer.act(obs)
            seen.append(detections)
            u1 = torch.tensor([r.step(d) for r, d in zip(robots, detections, strict=True)])
            obs, _, _, info0 = envs[0].step(u0)
            _, _, _, info1 = envs[1].step(u1.to(u0.dtype))
            detections = detections_of(envs[1] if closed_loop else envs[0])
            for k, (u, info) in enumerate(((u0, info0), (u1, info1))):
                cmds[k].append(u.numpy().copy())
                ttc[k][info["captured"].numpy()] = (t + 1) * world.dt
    return np.stack(cmds[0]), np.stack(cmds[1]), ttc, np.stack(running), (ics, seen)


@pytest.fixture(scope="module")
def open_loop(student_ck):
    return play(student_ck, closed_loop=False)


def test_the_controller_gives_the_batched_students_commands(open_loop):
    batched, single, (t0, _), running, _ = open_loop
    # the same inputs: the same commands but for float32 round-off (batch 1 vs N_ICS matmuls),
    # while the episode runs (a finished one stands still in the world, not on the robot)
    assert running.sum() > 0.5 * running.size
    np.testing.assert_allclose(single[running], batched[running], rtol=0, atol=2e-5)
    assert np.isfinite(t0).any()  # some episodes end in a capture


def test_robots_on_their_own_detections_capture_when_the_batched_student_does(student_ck):
    _, _, (t0, t1), _, _ = play(student_ck, closed_loop=True)
    np.testing.assert_array_equal(t0, t1)


def test_onnxruntime_and_torchscript_give_the_controllers_commands(student_ck, open_loop, tmp_path):
    from learning.deploy.controller import StudentStep
    from learning.deploy.export import example_inputs, export
    from learning.deploy.runtime import OnnxController

    _, single, _, running, (ics, seen) = open_loop
    onnx_file = export(student_ck, "onnx", tmp_path / "s.onnx")
    robots = [OnnxController(onnx_file) for _ in range(N_ICS)]
    for r, ic in zip(robots, ics, strict=True):
        r.reset(initial=tuple(ic.tolist()))
    ort = np.stack([[r.step(d) for r, d in zip(robots, step, strict=True)] for step in seen])
    np.testing.assert_allclose(ort[running], single[running], rtol=0, atol=1e-5)

    ts = torch.jit.load(str(export(student_ck, "torchscript", tmp_path / "s.pt")))
    # the archive's folders are not named after the temporary it was written through
    assert not [n for n in zipfile.ZipFile(tmp_path / "s.pt").namelist() if "tmp" in n]
    eager = StudentStep(Controller.load(student_ck).student, WorldConfig(num_envs=1))
    g = torch.Generator().manual_seed(0)
    for _ in range(20):  # random filter states, flags, actions and LSTM states
        args = [torch.randn(x.shape, generator=g) for x in example_inputs(eager.student)]
        args[1], args[2] = args[1].abs() + 0.01, (args[2] > 0).float()
        for a, b in zip(ts(*args), eager(*args), strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-6)


def test_the_runtime_needs_no_torch(student_ck, tmp_path):
    from learning.deploy.export import export

    path = export(student_ck, "onnx", tmp_path / "s.onnx")
    code = (
        "import sys; from learning.deploy.runtime import OnnxController; "
        f"c = OnnxController({str(path)!r}); c.reset((3.0, 0.0, 0.0)); c.step(None); "
        "c.step((2.9, 0.1, 0.0)); assert 'torch' not in sys.modules, 'torch was imported'"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_a_detection_log_replays_to_the_controllers_commands(student_ck, tmp_path):
    from learning.deploy import replay_log

    rng = np.random.default_rng(0)
    log = tmp_path / "log.csv"
    rows = ["time,detected,px,py,theta"]
    for k in range(30):
        seen = int(rng.random() < 0.7)
        rows.append(f"{0.2 * k:.1f},{seen},{3 - 0.05 * k:.3f},{rng.normal(0, 0.3):.3f},0.1")
    log.write_text("\n".join(rows) + "\n")
    out = tmp_path / "cmd.csv"
    argv = ["--controller", str(student_ck), "--log", str(log), "--out", str(out)]
    assert replay_log.main([*argv, "--initial", "3,0,0.1"]) == 0
    got = np.loadtxt(out, delimiter=",", skiprows=1)
    c = Controller.load(student_ck)
    c.reset(initial=(3.0, 0.0, 0.1))
    want = [c.step(d) for _, d in replay_log.read_log(log)]
    np.testing.assert_allclose(got[:, 1:], np.array(want), rtol=1e-6, atol=1e-6)
    assert got.shape == (30, 3)
    (tmp_path / "bad.csv").write_text("time,px\n0,1\n")
    assert replay_log.main([*argv[:2], "--log", str(tmp_path / "bad.csv"), "--out", "x"]) == 2


@pytest.fixture(scope="module")
def reset_ck(tmp_path_factory):
    """A student whose LSTM state is zeroed every 7 steps, as the release's is every 10."""
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("deploy-reset")
    t = train_teacher(TeacherConfig.from_preset("smoke", iterations=2), root / "t", progress=False)
    cfg = StudentConfig.from_preset(
        "smoke", teacher=str(t["checkpoint"]), iterations=4, fov=1.2, memory_reset=7
    )
    return train_student(cfg, root / "s", progress=False)["checkpoint"]


def test_a_memory_reset_is_kept_by_the_pursuer_the_controller_and_the_runtime(reset_ck, tmp_path):
    from learning.deploy.export import export
    from learning.deploy.runtime import OnnxController

    batched, single, _, running, (ics, seen) = play(reset_ck, closed_loop=False)
    np.testing.assert_allclose(single[running], batched[running], rtol=0, atol=2e-5)
    onnx_file = export(reset_ck, "onnx", tmp_path / "s.onnx")
    robots = [OnnxController(onnx_file) for _ in range(50)]
    for r, ic in zip(robots, ics[:50], strict=True):
        r.reset(initial=tuple(ic.tolist()))
    ort = np.stack([[r.step(d) for r, d in zip(robots, step[:50], strict=True)] for step in seen])
    np.testing.assert_allclose(ort[running[:, :50]], single[:, :50][running[:, :50]], atol=1e-5)

    # the reset matters: the same weights that never forget act otherwise after step 7
    forgetful = agents.make("student", checkpoint=reset_ck)
    assert forgetful.memory_reset == 7
    keeps = StudentPursuer(forgetful.student, forgetful.sensing)
    world = WorldConfig(num_envs=N_ICS, auto_reset=False, future_steps=0)
    env = PursuitEvasionEnv(world, "dubins", sensing=keeps.sensing)
    obs = env.reset(initial=ics)
    keeps.bind(world)
    with torch.inference_mode():
        u = [keeps.act(obs)]
        for _ in range(9):
            obs, *_ = env.step(torch.as_tensor(batched[len(u) - 1]))
            u.append(keeps.act(obs))
    u = torch.stack(u).numpy()
    np.testing.assert_allclose(u[:7], batched[:7], atol=2e-5)  # the same until the first reset
    assert np.abs(u[7:] - batched[7:10]).max() > 1e-3


def test_training_forgets_where_the_pursuer_does(reset_ck):
    """DAgger's rollout zeroes the LSTM state (its starts flags) exactly where the batched
    pursuer does at evaluation: every memory_reset steps of each episode's own clock, which
    the staggered training clocks do not share."""
    from learning.training.student import DaggerRollout, TeacherLabels, load_student

    student, cfg = load_student(reset_ck)
    world = cfg.world(3, 64)
    assert world.stagger_start
    roll = DaggerRollout(student, TeacherLabels(cfg), world, cfg.evader, cfg.sensing(),
                         memory_reset=cfg.memory_reset)  # fmt: skip
    env, seen = roll.env, []
    step = student.step

    def spy(inp, hidden, starts=None):
        seen.append((starts.clone(), env.step_count.clone()))
        return step(inp, hidden, starts)

    student.step = spy
    try:
        roll.chunk(30)
    finally:
        del student.step
    first, *rest = seen
    assert first[0].all()  # a segment starts every memory afresh
    resets = 0
    for starts, clock in rest:
        torch.testing.assert_close(starts, clock % 7 == 0)
        resets += int(starts.sum())
    assert resets > 64 * 29 / 7 * 0.8  # every environment forgot about every 7 steps


def test_a_bearing_student_reads_the_bearing_everywhere(tmp_path):
    """The release feeds its policies the bearing atan2(py, px) for the relative angle: a
    student built so reads it in training, in the batched pursuer and on the robot alike."""
    from learning.world.features import rel_features

    rel = torch.randn(500, 3) * 3
    b = torch.atan2(rel[:, 1], rel[:, 0])
    f = rel_features(rel, "bearing")
    torch.testing.assert_close(f[:, 2:], torch.stack((b.sin(), b.cos()), -1), atol=1e-6, rtol=0)
    torch.testing.assert_close(f[:, :2], rel_features(rel)[:, :2])

    torch.set_num_threads(1)
    t = train_teacher(TeacherConfig.from_preset("smoke", iterations=2), tmp_path / "t",
                      progress=False)  # fmt: skip
    cfg = StudentConfig.from_preset("smoke", teacher=str(t["checkpoint"]), iterations=2,
                                    net={"angle": "bearing"})  # fmt: skip
    ck = train_student(cfg, tmp_path / "s", progress=False)["checkpoint"]
    assert agents.make("student", checkpoint=ck).student.config.angle == "bearing"
    batched, single, _, running, _ = play(ck, closed_loop=False)
    np.testing.assert_allclose(single[running], batched[running], rtol=0, atol=2e-5)
