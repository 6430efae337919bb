"""learning.marl: the PPO evader against a frozen teacher (config, curriculum, resume, the written
evader, reward signs)."""

import json
import math
import re

import numpy as np
import pytest
import torch

import evaders
from core import checkpoints
from core.checks import ConfigError
from evaders.base import Evader
from learning.agents.learned import TeacherPursuer
from learning.eval.evaluate import evaluate
from learning.training.marl import MarlConfig, evader_reward, main, train
from learning.training.teacher import TeacherConfig, load_teacher
from learning.training.teacher import train as train_teacher
from learning.world.env import PursuitEvasionEnv, WorldConfig


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("teacher")
    train_teacher(TeacherConfig.from_preset("smoke", iterations=2), out, progress=False)
    return str(out / "checkpoint.pt")


def _same(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize(
    "over, field",
    [
        (dict(num_envs=0), "num_envs"),
        (dict(iterations=0), "iterations"),
        (dict(eval_every=-1), "eval_every"),
        (dict(speed_factor=0.5), "speed_factor"),
        (dict(speed_cap=0.0), "speed_cap"),
        (dict(milestones=(0.5, 0.2)), "milestones"),
        (dict(milestones=(1.5,)), "milestones[0]"),
        (dict(critic_hidden=(0,)), "critic_hidden[0]"),
        (dict(actor=dict(hidden=(0,))), "hidden[0]"),
        (dict(ppo=dict(clip=0.0)), "clip"),
        (dict(reward_scale=0.0), "reward_scale"),
    ],
)
def test_config_errors_name_the_field(teacher, over, field):
    with pytest.raises(ConfigError, match=r"\." + re.escape(field)):
        MarlConfig.from_preset("smoke", pursuer=teacher, **over)


def test_pursuer_checkpoint_checked_at_construction(tmp_path, teacher):
    with pytest.raises(ConfigError, match="MarlConfig.pursuer.*no such checkpoint"):
        MarlConfig.from_preset("smoke", pursuer=str(tmp_path / "missing.pt"))
    other = checkpoints.save(tmp_path / "s.pt", "student", {})
    with pytest.raises(ConfigError, match="MarlConfig.pursuer.*expected 'teacher'"):
        MarlConfig.from_preset("smoke", pursuer=str(other))
    with pytest.raises(ConfigError, match="preset"):
        MarlConfig.from_preset("huge", pursuer=teacher)
    cfg = MarlConfig.from_preset("smoke", pursuer=teacher)
    assert MarlConfig.from_dict(cfg.to_dict()).to_dict() == cfg.to_dict()


def test_curriculum_schedule(teacher):
    paper = MarlConfig.from_preset("smoke", pursuer=teacher, iterations=4001)
    assert paper.milestone_iterations() == [1800, 2000, 2400, 2800, 3100, 3800]
    v0 = 3.0 / 1.2**6
    assert paper.pursuer_speed(0) == pytest.approx(v0)
    assert paper.pursuer_speed(1799) == pytest.approx(v0)
    assert paper.pursuer_speed(1800) == pytest.approx(v0 * 1.2)
    assert paper.pursuer_speed(3799) == pytest.approx(v0 * 1.2**5)
    assert paper.pursuer_speed(3800) == pytest.approx(3.0)
    assert paper.pursuer_speed(4000) == pytest.approx(3.0)
    short = MarlConfig.from_preset("smoke", pursuer=teacher, iterations=100)
    assert short.milestone_iterations() == [45, 50, 60, 70, 77, 95]
    assert short.pursuer_speed(49) == pytest.approx(v0 * 1.2)
    capped = MarlConfig.from_preset("smoke", pursuer=teacher, iterations=100, speed_start=2.5)
    assert capped.pursuer_speed(0) == 2.5
    assert capped.pursuer_speed(50) == pytest.approx(3.0)  # 2.5 * 1.44 capped
    assert capped.pursuer_speed(99) == 3.0


def test_resume_equals_uninterrupted(tmp_path, teacher):
    torch.set_num_threads(1)
    cfg = MarlConfig.from_preset(
        "smoke", pursuer=teacher, iterations=5, checkpoint_every=2, num_envs=32
    )
    full = train(cfg, tmp_path / "full", progress=False)
    cut = train(cfg, tmp_path / "cut", progress=False, stop_after=3)
    assert cut["checkpoint"] is None
    assert checkpoints.load(tmp_path / "cut" / "checkpoint.pt", "marl")["iteration"] == 2
    # a run cut before the evader's reward terms moved to the world: its config still holds them
    retired(tmp_path / "cut" / "checkpoint.pt", distance_reward=0.4, capture_penalty=16.0)
    resumed = train(cfg, tmp_path / "cut", progress=False)
    a = checkpoints.load(full["checkpoint"], "marl")
    b = checkpoints.load(resumed["checkpoint"], "marl")
    assert a["final"] and b["final"] and _same(a["model"], b["model"])
    ea = checkpoints.load(full["evader"], "marl-evader")["model"]
    eb = checkpoints.load(resumed["evader"], "marl-evader")["model"]
    assert _same(ea, eb)
    keys = ("reward", "value_loss", "pursuer_speed", "lr")
    np.testing.assert_array_equal(  # nan where no episode ended: equal as nan
        [[r[k] for k in keys] for r in full["history"]],
        [[r[k] for k in keys] for r in resumed["history"]],
    )
    other = MarlConfig.from_preset("smoke", pursuer=teacher, iterations=7, num_envs=32)
    with pytest.raises(ConfigError, match="different config.*iterations"):
        train(other, tmp_path / "cut", progress=False)
    retired(tmp_path / "cut" / "checkpoint.pt", distance_reward=1.0)  # another reward: refused
    with pytest.raises(ConfigError, match=r"different config \(fields: distance_reward\)"):
        train(cfg, tmp_path / "cut", progress=False)


def retired(path, **fields):
    """The checkpoint as the MARL training of before wrote it, with these config fields."""
    payload = torch.load(path, weights_only=True)
    payload["config"] = json.dumps({**json.loads(payload["config"]), **fields})
    torch.save(payload, path)


def test_written_evader_loads_and_evaluates(tmp_path, teacher):
    torch.set_num_threads(1)
    cfg = MarlConfig.from_preset("smoke", pursuer=teacher, iterations=2, eval_every=1)
    res = train(cfg, tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "curves.csv").exists() and (tmp_path / "run" / "curves.png").exists()
    row = res["history"][-1]
    for k in ("iteration", "env_steps", "wall_s", "reward", "capture_rate", "pursuer_speed"):
        assert k in row
    assert 0.0 <= row["eval_capture_rate"] <= 1.0
    ev = evaders.make("marl", checkpoint=str(res["evader"]))
    assert isinstance(ev, Evader)
    policy, _ = load_teacher(teacher)
    ds = evaluate(
        [("teacher", lambda: TeacherPursuer(policy))],
        ["marl"],
        n_ic=20,
        sensing=None,
        params={"marl": {"checkpoint": str(res["evader"])}},
    )
    assert ds.captured.shape == (1, 1, 20)


class _Still(Evader):
    def reset(self, ids=None):
        pass

    def act(self, obs):
        return torch.zeros(obs.step.shape[0], 2)

    def plan(self, obs, n):
        return torch.zeros(obs.step.shape[0], n, 2)


def test_reward_signs(teacher):
    cfg = MarlConfig.from_preset("smoke", pursuer=teacher)
    env = PursuitEvasionEnv(WorldConfig(num_envs=2, future_steps=0), _Still())
    env.reset(initial=torch.tensor([[3.0, 4.0, 0.0], [1.0, 0.0, 0.0]]))
    # the pursuer stands still in env 0 (d = 5) and drives 0.6 m at the evader in env 1
    _, _, done, info = env.step(torch.tensor([[0.0, 0.0], [3.0, 0.0]]))
    r = evader_reward(info["distance2"], info["captured"], cfg)
    assert done.tolist() == [False, True]
    assert r[0].item() == pytest.approx(0.4 * 25.0)
    assert r[1].item() == pytest.approx(0.4 * 0.4**2 - 16.0, abs=1e-5)
    assert r[1].item() < 0 < r[0].item()


def test_cli_errors_are_one_line(tmp_path, teacher, capsys):
    assert main(["--pursuer", str(tmp_path / "nope.pt"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "MarlConfig.pursuer" in err
    assert main(["--preset", "smoke", "--pursuer", teacher, "--out", str(tmp_path),
                 "--iterations", "0"]) == 2  # fmt: skip
    assert "MarlConfig.iterations" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["--out", str(tmp_path)])
    assert e.value.code == 2 and math.isfinite(e.value.code)
