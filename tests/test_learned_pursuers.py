"""Learned pursuers in the registry: built from a checkpoint, evaluated from the CLI against a
user's evader, each with the sensing it was trained with."""

from __future__ import annotations

import json

import pytest
import torch
import xarray as xr

from core.checks import ConfigError
from learning import agents
from learning.agents.learned import StudentPursuer
from learning.eval.evaluate import evaluate, main
from learning.training.student import StudentConfig
from learning.training.student import train as train_student
from learning.training.teacher import TeacherConfig
from learning.training.teacher import train as train_teacher
from learning.world.sensing import SensingConfig, camera
from tests.test_evaders_registry import PLUGIN

FOV = 0.6  # [rad] not the SPEC camera's 1.54


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("learned")
    tcfg = TeacherConfig.from_preset("smoke", evader="dubins", iterations=2)
    teacher = train_teacher(tcfg, root / "t", progress=False)["checkpoint"]
    scfg = StudentConfig.from_preset(
        "smoke", teacher=str(teacher), mode="partial", fov=FOV, iterations=2
    )
    student = train_student(scfg, root / "s", progress=False)["checkpoint"]
    return teacher, student


def test_learned_pursuers_are_registered_and_need_a_checkpoint():
    assert {"teacher", "student", "direct-ppo"} <= set(agents.names())
    with pytest.raises(ConfigError, match=r"student\.checkpoint is required"):
        agents.make("student")
    with pytest.raises(ConfigError, match="no such checkpoint"):
        agents.make("teacher", checkpoint="missing.pt")


def test_a_students_field_of_view_reaches_evaluation(checkpoints):
    _, student = checkpoints
    p = agents.make("student", checkpoint=student)
    assert p.sensing == camera(FOV) and p.sensing != SensingConfig()
    ds = evaluate(["student"], ["dubins"], 30, params={"student": {"checkpoint": str(student)}})
    assert json.loads(ds.attrs["pursuer_sensing"])["student"]["detector"]["fov"] == FOV
    # the same network handed the narrow camera by the caller: the same episodes
    bare = StudentPursuer(p.student)
    ref = evaluate([("student", lambda: bare)], ["dubins"], 30, sensing=camera(FOV))
    assert (ds.min_distance.values == ref.min_distance.values).all()
    wide = evaluate([("student", lambda: bare)], ["dubins"], 30)  # the SPEC camera
    assert not (ds.min_distance.values == wide.min_distance.values).all()


def test_evaluate_cli_plays_checkpoints_against_a_users_evader(checkpoints, tmp_path, monkeypatch):
    teacher, student = checkpoints
    (tmp_path / "my_plugin_evaders.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "eval.nc"
    argv = ["--pursuers", "student,teacher", "--param", f"student.checkpoint={student}"]
    argv += ["--param", f"teacher.checkpoint={teacher}"]
    argv += ["--evaders", "dubins,my_plugin_evaders:Circler", "--ics", "12", "--out", str(out)]
    assert main(argv) == 0
    ds = xr.load_dataset(out, engine="h5netcdf")
    assert list(ds.pursuer.values) == ["student", "teacher"]
    assert list(ds.evader.values) == ["dubins", "my_plugin_evaders:Circler"]
    assert ds.captured.shape == (2, 2, 12)


def test_evaluate_cli_says_in_one_line_what_is_missing(capsys):
    assert main(["--pursuers", "student", "--evaders", "dubins"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "student.checkpoint is required" in err
