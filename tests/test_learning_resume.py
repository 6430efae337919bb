"""A killed run resumes from its last checkpoint and ends exactly where an uninterrupted run of
the same seed ends; checkpoints load without unpickling code."""

import numpy as np
import pytest
import torch

from core import checkpoints
from learning.training.student import StudentConfig
from learning.training.student import train as train_student
from learning.training.teacher import TeacherConfig
from learning.training.teacher import train as train_teacher


def _same(a, b):
    return all(torch.equal(a[k], b[k]) for k in a) and a.keys() == b.keys()


@pytest.mark.parametrize("arch", ["lookahead", "lookback"])
def test_teacher_resume_equals_uninterrupted(tmp_path, arch):
    torch.set_num_threads(1)
    cfg = TeacherConfig.from_preset("smoke", arch=arch, iterations=5, checkpoint_every=2)
    full = train_teacher(cfg, tmp_path / "full", progress=False)
    # "killed" after 3 iterations: iteration 3 was never checkpointed and is redone
    cut = train_teacher(cfg, tmp_path / "cut", progress=False, stop_after=3)
    assert cut["checkpoint"] is None
    ck = checkpoints.load(tmp_path / "cut" / "checkpoint.pt", "teacher")
    assert ck["iteration"] == 2 and not ck["final"]
    resumed = train_teacher(cfg, tmp_path / "cut", progress=False)
    assert _same(full["policy"].state_dict(), resumed["policy"].state_dict())
    keys = ("reward", "capture_rate", "value_loss", "lr")
    np.testing.assert_array_equal(  # nan where no episode ended: equal as nan
        [[r[k] for k in keys] for r in full["history"]],
        [[r[k] for k in keys] for r in resumed["history"]],
    )
    assert not list((tmp_path / "cut").glob(".*.tmp*"))


def test_different_seeds_give_different_runs(tmp_path):
    torch.set_num_threads(1)
    a = train_teacher(
        TeacherConfig.from_preset("smoke", iterations=2), tmp_path / "a", progress=False
    )
    b = train_teacher(
        TeacherConfig.from_preset("smoke", iterations=2, seed=1), tmp_path / "b", progress=False
    )
    assert not _same(a["policy"].state_dict(), b["policy"].state_dict())


def test_student_resume_equals_uninterrupted(tmp_path):
    torch.set_num_threads(1)
    tcfg = TeacherConfig.from_preset("smoke", iterations=2)
    train_teacher(tcfg, tmp_path / "teacher", progress=False)
    cfg = StudentConfig.from_preset(
        "smoke", teacher=str(tmp_path / "teacher" / "checkpoint.pt"), iterations=5
    )
    full = train_student(cfg, tmp_path / "full", progress=False)
    train_student(cfg, tmp_path / "cut", progress=False, stop_after=3)
    resumed = train_student(cfg, tmp_path / "cut", progress=False)
    assert _same(full["student"].state_dict(), resumed["student"].state_dict())
    assert [r["action_loss"] for r in full["history"]] == [
        r["action_loss"] for r in resumed["history"]
    ]


def test_checkpoint_is_weights_only_and_refuses_foreign_files(tmp_path):
    path = checkpoints.save(tmp_path / "c.pt", "teacher", {"a": 1}, model={"w": torch.ones(2)})
    raw = torch.load(path, weights_only=True)  # would raise on pickled objects
    assert raw["format"] == checkpoints.FORMAT
    assert checkpoints.load(path)["config"] == {"a": 1}
    with pytest.raises(checkpoints.CheckpointError, match="'student'"):
        checkpoints.load(path, "student")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(checkpoints.CheckpointError, match="not a readable checkpoint"):
        checkpoints.load(tmp_path / "junk.pt")


@pytest.mark.long
def test_sigkilled_cli_run_resumes_to_the_uninterrupted_result(tmp_path):
    """A real kill (SIGKILL at an arbitrary moment after the first checkpoint), then the same
    command again: the final weights equal those of a run that was never interrupted."""
    import os
    import signal
    import subprocess
    import sys
    import time

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "PYTHONPATH": root}

    def cmd(out):
        return [
            sys.executable, "-m", "learning.teacher", "--preset", "smoke", "--iterations", "30",
            "--out", str(out), "--no-progress",
        ]  # fmt: skip

    subprocess.run(cmd(tmp_path / "full"), check=True, env=env, capture_output=True, cwd=root)
    proc = subprocess.Popen(cmd(tmp_path / "cut"), env=env, cwd=root, stdout=subprocess.DEVNULL)
    ck = tmp_path / "cut" / "checkpoint.pt"
    deadline = time.monotonic() + 60
    while not ck.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = checkpoints.load(ck, "teacher")["iteration"]
    subprocess.run(cmd(tmp_path / "cut"), check=True, env=env, capture_output=True, cwd=root)
    a = checkpoints.load(tmp_path / "full" / "checkpoint.pt", "teacher")
    b = checkpoints.load(ck, "teacher")
    assert b["final"] and b["iteration"] == 30
    assert _same(a["model"], b["model"]), f"differs after a kill at iteration {killed_at}"
