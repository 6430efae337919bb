"""Checkpoints travel: one trained on a GPU loads and acts on a CPU, and opening one never
imports a module it names (only the user's own command line or code may)."""

from __future__ import annotations

import sys

import pytest
import torch

from core import checkpoints
from core.checks import ConfigError
from learning import agents
from learning.eval.evaluate import evaluate
from learning.training.finetune import FinetuneConfig, finetune
from learning.training.marl import MarlConfig, MarlRun
from learning.training.student import StudentConfig, load_student
from learning.training.student import train as train_student
from learning.training.teacher import TeacherConfig, load_teacher
from learning.training.teacher import train as train_teacher

MODULE = "hjpursuit_marker_module"
PLUGIN = f"{MODULE}:Evader"


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("ck")
    t = train_teacher(TeacherConfig.from_preset("smoke", iterations=2), root / "t", progress=False)
    scfg = StudentConfig.from_preset("smoke", teacher=str(t["checkpoint"]), iterations=2)
    s = train_student(scfg, root / "s", progress=False)
    return t["checkpoint"], s["checkpoint"]


def rewrite(src, dst, kind, **config):
    """A copy of checkpoint `src` whose config has these fields changed."""
    ck = checkpoints.load(src, kind)
    cfg = {**ck.pop("config"), **config}
    ck.pop("format"), ck.pop("kind")
    return checkpoints.save(dst, kind, cfg, **ck)


def test_a_checkpoint_trained_on_cuda_loads_trains_on_and_acts_on_a_cpu(
    trained, tmp_path, monkeypatch
):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    t = rewrite(trained[0], tmp_path / "t.pt", "teacher", device="cuda")
    s = rewrite(trained[1], tmp_path / "s.pt", "student", device="cuda", teacher=str(t))
    assert checkpoints.load(t, "teacher")["config"]["device"] == "cuda"
    with pytest.raises(ConfigError, match="no CUDA device"):
        TeacherConfig(device="cuda")  # asking for one here is still an error
    _, tcfg = load_teacher(t)
    _, scfg = load_student(s)
    assert tcfg.device == scfg.device == "cpu"
    ds = evaluate(
        ["teacher", "student"], ["random"], 8,
        params={"teacher": {"checkpoint": str(t)}, "student": {"checkpoint": str(s)}},
    )  # fmt: skip
    assert ds.captured.shape == (2, 1, 8)
    cfg = StudentConfig.from_preset("smoke", teacher=str(t), iterations=1)
    assert train_student(cfg, tmp_path / "s2", progress=False)["history"]
    MarlConfig.from_preset("smoke", pursuer=str(t))
    fcfg = FinetuneConfig.from_preset("smoke", student=str(s), iterations=1, eval_every=0)
    assert finetune(fcfg, tmp_path / "f", progress=False)["history"]


def test_opening_a_checkpoint_imports_nothing_it_names(trained, tmp_path, monkeypatch):
    marker = tmp_path / "imported"
    (tmp_path / f"{MODULE}.py").write_text(
        f"open({str(marker)!r}, 'w').write('ran')\n"
        "from evaders.random import RandomEvader as Evader\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    t = rewrite(trained[0], tmp_path / "t.pt", "teacher", evader=PLUGIN)
    s = rewrite(trained[1], tmp_path / "s.pt", "student", evader=PLUGIN, teacher=str(t))

    load_teacher(t)
    load_student(s)
    agents.make("teacher", checkpoint=t)
    agents.make("student", checkpoint=s)
    MarlRun(MarlConfig.from_preset("smoke", pursuer=str(t)), tmp_path / "marl")
    FinetuneConfig.from_preset("smoke", student=str(s))
    # a student that would inherit the teacher's plugin evader asks for it by name
    with pytest.raises(ConfigError, match=f"against {PLUGIN!r}.*name it yourself"):
        StudentConfig.from_preset("smoke", teacher=str(t))
    StudentConfig.from_preset("smoke", teacher=str(t), evader="dubins")
    assert not marker.exists() and MODULE not in sys.modules

    StudentConfig.from_preset("smoke", teacher=str(t), evader=PLUGIN)  # named: imported
    assert marker.read_text() == "ran"
    sys.modules.pop(MODULE)
