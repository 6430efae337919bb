"""Bad configs fail before training, with a message naming the field; CLIs exit 2 in one line."""

import pytest
import torch

from core import checkpoints
from core.checks import ConfigError
from learning.training.student import StudentConfig
from learning.training.student import main as student_main
from learning.training.teacher import TeacherConfig
from learning.training.teacher import main as teacher_main
from learning.training.teacher import train as train_teacher


@pytest.mark.parametrize(
    "overrides, field",
    [
        (dict(evader="nope"), "TeacherConfig.evader"),
        (dict(arch="transformer"), "TeacherConfig.arch"),
        (dict(num_envs=0), "TeacherConfig.num_envs"),
        (dict(iterations=-1), "TeacherConfig.iterations"),
        (dict(net=dict(actor_hidden=(64, 0))), "NetConfig.actor_hidden[1]"),
        (dict(ppo=dict(clip=0.0)), "PPOConfig.clip"),
    ],
)
def test_bad_teacher_configs_name_the_field(overrides, field):
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        TeacherConfig.from_preset("smoke", **overrides)


def test_unknown_preset_is_named():
    with pytest.raises(ConfigError, match="TeacherConfig.preset"):
        TeacherConfig.from_preset("huge")


def test_student_teacher_pointer_is_checked_before_training(tmp_path):
    with pytest.raises(ConfigError, match="StudentConfig.teacher.*no such checkpoint"):
        StudentConfig.from_preset("smoke", teacher=str(tmp_path / "missing.pt"))
    # a student checkpoint (wrong kind) where a teacher is expected
    checkpoints.save(tmp_path / "s.pt", "student", {}, model={})
    with pytest.raises(ConfigError, match="StudentConfig.teacher.*expected 'teacher'"):
        StudentConfig.from_preset("smoke", teacher=str(tmp_path / "s.pt"))
    torch.set_num_threads(1)
    train_teacher(TeacherConfig.from_preset("smoke", iterations=1), tmp_path / "t", progress=False)
    good = str(tmp_path / "t" / "checkpoint.pt")
    with pytest.raises(ConfigError, match="StudentConfig.net.latent_dim"):
        StudentConfig.from_preset("smoke", teacher=good, net=dict(latent_dim=4))
    with pytest.raises(ConfigError, match="StudentConfig.mode"):
        StudentConfig.from_preset("smoke", teacher=good, mode="half")
    with pytest.raises(ConfigError, match="StudentConfig.num_envs"):
        StudentConfig.from_preset("smoke", teacher=good, num_envs=0)
    ok = StudentConfig.from_preset("smoke", teacher=good)
    assert ok.evader == "random"  # the teacher's evader by default


def test_resuming_into_a_different_config_is_refused(tmp_path):
    torch.set_num_threads(1)
    train_teacher(TeacherConfig.from_preset("smoke", iterations=1), tmp_path, progress=False)
    with pytest.raises(ConfigError, match="iterations"):
        train_teacher(TeacherConfig.from_preset("smoke", iterations=3), tmp_path, progress=False)


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--evader", "nope"], "TeacherConfig.evader"),
        (["--arch", "mlp"], "TeacherConfig.arch"),
        (["--num-envs", "0"], "TeacherConfig.num_envs"),
        (["--preset", "huge"], "TeacherConfig.preset"),
    ],
)
def test_teacher_cli_exits_2_with_one_line(tmp_path, capsys, argv, field):
    assert teacher_main(["--preset", "smoke", "--out", str(tmp_path), *argv][-len(argv) - 4 :]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and field in err
    assert not (tmp_path / "checkpoint.pt").exists()


def test_student_cli_exits_2_on_a_missing_teacher(tmp_path, capsys):
    rc = student_main(
        ["--preset", "smoke", "--teacher", str(tmp_path / "x.pt"), "--out", str(tmp_path)]
    )
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "StudentConfig.teacher" in err


def test_presets_have_the_documented_sizes():
    paper = TeacherConfig.from_preset("paper")
    assert paper.num_envs == 4096 and paper.iterations == 4001
    assert paper.net.actor_hidden == (512, 256, 128) == paper.net.encoder_hidden
    quick = TeacherConfig.from_preset("quick")
    assert quick.net.actor_hidden == (128, 128) and quick.num_envs == 1024
    assert (quick.ppo.clip, quick.ppo.gamma, quick.ppo.lam, quick.ppo.lr) == (0.2, 0.99, 0.95, 1e-3)
    assert (quick.ppo.epochs, quick.ppo.minibatches, quick.ppo.steps_per_env) == (5, 4, 10)
    # the game teacher needs no checkpoint and distils against the game evader
    game = StudentConfig.from_preset("paper", teacher="game")
    assert game.evader == "game" and game.num_envs == 8000 and game.lr == 5e-3


def test_cuda_is_refused_clearly_without_a_gpu():
    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    with pytest.raises(ConfigError, match="TeacherConfig.device"):
        TeacherConfig.from_preset("smoke", device="cuda")
