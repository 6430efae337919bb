"""Finetuning a student on a new evader (SPEC C5), PPO directly on partial observations and the
random-action reference pursuer (C7)."""

import math

import numpy as np
import pytest
import torch

from core import checkpoints
from core.checks import ConfigError
from learning import agents
from learning.agents.learned import DirectPPOPursuer
from learning.eval.evaluate import evaluate
from learning.training.direct_ppo import DirectPPOConfig
from learning.training.direct_ppo import main as direct_main
from learning.training.direct_ppo import train as train_direct
from learning.training.finetune import FinetuneConfig, encoder_parameters, finetune
from learning.training.finetune import main as finetune_main
from learning.training.student import StudentConfig, evaluate_student, load_student
from learning.training.student import train as train_student
from learning.training.teacher import TeacherConfig
from learning.training.teacher import train as train_teacher
from learning.world.env import WorldConfig


@pytest.fixture(scope="module")
def student_path(tmp_path_factory):
    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("ft")
    train_teacher(TeacherConfig.from_preset("smoke", iterations=2), d / "t", progress=False)
    cfg = StudentConfig.from_preset(
        "smoke", teacher=str(d / "t" / "checkpoint.pt"), mode="partial", iterations=2
    )
    train_student(cfg, d / "s", progress=False)
    return str(d / "s" / "checkpoint.pt")


def _same(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_config_errors_name_the_field(student_path, tmp_path):
    for kw, name in (
        (dict(supervision="both"), "FinetuneConfig.supervision"),
        (dict(num_envs=0), "FinetuneConfig.num_envs"),
        (dict(evader="nobody"), "FinetuneConfig.evader"),
        (dict(lr=0.0), "FinetuneConfig.lr"),
        (dict(student=str(tmp_path / "none.pt")), "FinetuneConfig.student"),
    ):
        with pytest.raises(ConfigError, match=name.replace(".", r"\.")):
            FinetuneConfig.from_preset("smoke", **{"student": student_path, **kw})
    with pytest.raises(ConfigError, match=r"FinetuneConfig\.student is required"):
        FinetuneConfig()
    with pytest.raises(ConfigError, match=r"FinetuneConfig\.preset"):
        FinetuneConfig.from_preset("huge", student=student_path)
    with pytest.raises(ConfigError, match=r"DirectPPOConfig\.arch"):
        DirectPPOConfig(arch="lookahead")
    with pytest.raises(ConfigError, match=r"PPOConfig\.epochs"):
        DirectPPOConfig.from_preset("smoke", ppo=dict(epochs=0))
    assert finetune_main(["--student", student_path, "--preset", "huge", "--out", "x"]) == 2
    assert direct_main(["--arch", "cnn", "--out", str(tmp_path / "d")]) == 2


def test_latent_finetune_trains_only_the_encoder_and_starts_at_the_unadapted_student(
    student_path, tmp_path
):
    cfg = FinetuneConfig.from_preset("smoke", student=student_path, eval_ics=30)
    assert cfg.mode == "latent" and cfg.evader == "dubins"
    before, scfg = load_student(student_path)
    res = finetune(cfg, tmp_path / "ft", progress=False)
    after = res["student"]
    b, a = before.state_dict(), after.state_dict()
    for k in b:
        if k.startswith(("policy.", "norm.")):
            assert torch.equal(a[k], b[k]), k  # bitwise unchanged
    enc = {id(p) for p in encoder_parameters(after)}
    names = [k for k, p in after.named_parameters() if id(p) in enc]
    assert names and all(k.startswith(("lstm.", "latent_head.")) for k in names)
    assert any(not torch.equal(a[k], b[k]) for k in names)
    # row 0: the un-finetuned student against the new evader, as evaluate_student gives it
    hist = res["history"]
    assert hist[0]["iteration"] == 0 and hist[0]["env_steps"] == 0
    cap, ttc = evaluate_student(before, scfg, cfg.eval_ics, evader="dubins")
    assert hist[0]["eval_capture_rate"] == cap
    assert hist[0]["eval_mean_ttc"] == ttc or (
        math.isnan(ttc) and math.isnan(hist[0]["eval_mean_ttc"])
    )
    assert [r["iteration"] for r in hist] == list(range(cfg.iterations + 1))
    assert all(math.isfinite(r["loss"]) for r in hist[1:])
    assert (tmp_path / "ft" / "curves.csv").exists() and (tmp_path / "ft" / "curves.png").exists()
    # the result is a student checkpoint of the usual tools, against the new evader
    loaded, lcfg = load_student(tmp_path / "ft" / "checkpoint.pt")
    assert lcfg.evader == "dubins" and lcfg.mode == "partial"
    assert _same(loaded.state_dict(), after.state_dict())
    assert evaluate_student(loaded, lcfg, 20)[0] >= 0.0


def test_finetuning_takes_the_stopping_rule(student_path, tmp_path):
    """Its horizon from the student's world (FinetuneConfig has none of its own): with a
    tolerance no probe beats, patience 2 stops at the second probe after row 0's."""
    cfg = FinetuneConfig.from_preset("smoke", student=student_path, iterations=6, eval_every=1,
                                     stop_patience=2, stop_tolerance=1e6)  # fmt: skip
    h = finetune(cfg, tmp_path / "ft", progress=False)["history"]
    caught = [r for r in h if r["eval_capture_rate"] > 0]
    assert caught, "the smoke student catches nothing: the rule would never start counting"
    first = h.index(caught[0])
    assert len(h) == first + 3 and h[-1]["plateau"] == 2


def test_finetune_resume_equals_uninterrupted(student_path, tmp_path):
    cfg = FinetuneConfig.from_preset("smoke", student=student_path, iterations=5, eval_every=0)
    full = finetune(cfg, tmp_path / "full", progress=False)
    cut = finetune(cfg, tmp_path / "cut", progress=False, stop_after=3)
    assert cut["checkpoint"] is None
    assert checkpoints.load(tmp_path / "cut" / "checkpoint.pt", "student")["iteration"] == 2
    resumed = finetune(cfg, tmp_path / "cut", progress=False)
    assert _same(full["student"].state_dict(), resumed["student"].state_dict())
    assert [r["loss"] for r in full["history"][1:]] == [r["loss"] for r in resumed["history"][1:]]
    # action supervision (the game student's paradigm) trains the policy MLP as well
    act = FinetuneConfig.from_preset(
        "smoke", student=student_path, iterations=1, eval_every=0, supervision="action"
    )
    res = finetune(act, tmp_path / "act", progress=False)
    w0 = load_student(student_path)[0].policy[0].weight
    assert not torch.equal(res["student"].policy[0].weight, w0)
    other = FinetuneConfig.from_preset("smoke", student=student_path, iterations=5, lr=0.01)
    with pytest.raises(ConfigError, match="lr"):
        finetune(other, tmp_path / "cut", progress=False)


def test_direct_ppo_trains_resumes_and_evaluates_with_sensing(tmp_path):
    torch.set_num_threads(1)
    cfg = DirectPPOConfig.from_preset("smoke", iterations=4, eval_every=0, num_envs=32)
    full = train_direct(cfg, tmp_path / "full", progress=False)
    assert full["policy"].actor_dim == 10 and full["policy"].critic_dim == 10  # 8 + 2
    cut = train_direct(cfg, tmp_path / "cut", progress=False, stop_after=3)
    assert cut["checkpoint"] is None
    assert checkpoints.load(tmp_path / "cut" / "checkpoint.pt", "direct-ppo")["iteration"] == 2
    resumed = train_direct(cfg, tmp_path / "cut", progress=False)
    assert _same(full["policy"].state_dict(), resumed["policy"].state_dict())
    ck = str(tmp_path / "full" / "checkpoint.pt")
    ds = evaluate(
        ["direct-ppo", "random-action"], ["random"], 10, params={"direct-ppo": {"checkpoint": ck}}
    )
    assert ds.captured.shape == (2, 1, 10)
    # built from its checkpoint it brings its camera and filter, even into a world without one
    own = evaluate(
        ["direct-ppo"], ["random"], 10, sensing=None, params={"direct-ppo": {"checkpoint": ck}}
    )
    assert (own.min_distance.values == ds.min_distance.sel(pursuer=["direct-ppo"]).values).all()
    assert "pursuer_sensing" in own.attrs and "pursuer_sensing" not in ds.attrs
    # one built by hand from the network alone has none, and says what is missing
    bare = DirectPPOPursuer(DirectPPOPursuer.load(ck).policy)
    with pytest.raises(ValueError, match="sensing"):
        evaluate([("bare", lambda: bare)], ["random"], 5, sensing=None)


def test_random_action_pursuer_is_within_bounds_and_deterministic_per_seed():
    world = WorldConfig(num_envs=64)
    lim = world.pursuer

    class Obs:
        rel = torch.zeros(64, 3, dtype=torch.float64)

    def draw(seed, steps=20):
        p = agents.make("random-action", seed=seed)
        p.bind(world)
        return torch.stack([p.act(Obs) for _ in range(steps)])

    u = draw(0)
    assert u.shape == (20, 64, 2)
    assert (u[..., 0] >= lim.v[0]).all() and (u[..., 0] <= lim.v[1]).all()
    assert (u[..., 1] >= lim.w[0]).all() and (u[..., 1] <= lim.w[1]).all()
    assert torch.equal(u, draw(0)) and not torch.equal(u, draw(1))
    assert u[..., 1].std() > 0.3 * (lim.w[1] - lim.w[0]) / np.sqrt(12)
    with pytest.raises(ConfigError, match=r"RandomAction\.seed"):
        agents.make("random-action", seed=-1)
