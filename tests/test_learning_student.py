"""The DAgger student keeps its LSTM state over the whole episode and learns from its teacher."""

import pytest
import torch

from core.checks import ConfigError
from learning import agents
from learning.agents import networks
from learning.agents.learned import StudentPursuer
from learning.agents.networks import Student, StudentNetConfig
from learning.training.student import StudentConfig, load_student
from learning.training.student import train as train_student
from learning.training.teacher import TeacherConfig
from learning.training.teacher import train as train_teacher
from learning.world.features import student_obs


def test_sequence_in_two_chunks_equals_one_sequence_and_starts_zero_the_state():
    torch.manual_seed(0)
    s = Student("partial", StudentNetConfig(lstm_hidden=8, latent_hidden=(8,), policy_hidden=(8,)))
    x = torch.randn(12, 3, s.in_dim)
    starts = torch.zeros(12, 3, dtype=torch.bool)
    h0 = s.init_hidden(3)
    z, a = s.sequence(x, h0, starts)
    # carry the state from the first 5 steps into the next 7
    hidden = h0
    for t in range(5):
        _, _, hidden = s.step(x[t], hidden, starts[t])
    z2, a2 = s.sequence(x[5:], hidden, starts[5:])
    torch.testing.assert_close(z[5:], z2)
    torch.testing.assert_close(a[5:], a2)
    # an episode start at step 5 in env 1 equals a fresh state there
    starts[5, 1] = True
    z3, _ = s.sequence(x, h0, starts)
    zf, _ = s.sequence(x[5:, 1:2], s.init_hidden(1), torch.zeros(7, 1, dtype=torch.bool))
    torch.testing.assert_close(z3[5:, 1:2], zf)
    assert not torch.allclose(z3[5:, 0], zf[:, 0])


def test_training_carries_the_lstm_state_across_rollout_chunks(tmp_path, monkeypatch):
    torch.set_num_threads(1)
    train_teacher(TeacherConfig.from_preset("smoke", iterations=2), tmp_path / "t", progress=False)
    cfg = StudentConfig.from_preset(
        "smoke",
        teacher=str(tmp_path / "t" / "checkpoint.pt"),
        iterations=3,
        chunk_steps=4,
        checkpoint_every=10,
    )
    seen = []
    step = networks.Student.step

    def spy(self, inp, hidden, starts=None):
        if starts is not None and not torch.is_grad_enabled():  # rollout steps only
            seen.append((hidden[0].abs().sum(-1).squeeze(0).clone(), starts.clone()))
        return step(self, inp, hidden, starts)

    monkeypatch.setattr(networks.Student, "step", spy)
    train_student(cfg, tmp_path / "s", progress=False)
    # first step of chunk 2 and 3: envs still in their episode arrive with a non-zero state
    for k in (4, 8):
        norm, starts = seen[k]
        assert (~starts).any()
        assert (norm[~starts] > 0).all()
    assert (seen[0][0] == 0).all()  # and the very first step starts from zero


def test_partial_student_pursuer_needs_sensing_and_resets_per_env():
    s = Student("partial", StudentNetConfig(lstm_hidden=8, latent_hidden=(8,), policy_hidden=(8,)))
    p = StudentPursuer(s)
    assert p.needs_sensing
    cfg = TeacherConfig()
    world = cfg.world(0, 4)
    p.bind(world)
    from learning.world.env import PursuitEvasionEnv
    from learning.world.sensing import SensingConfig

    env = PursuitEvasionEnv(world, "random", sensing=SensingConfig())
    obs = env.reset()
    assert student_obs("partial", obs).shape == (4, s.obs_dim)
    u = p.act(obs)
    assert u.shape == (4, 2) and (u[:, 0] >= 0).all() and (u[:, 0] <= 3).all()
    p.reset(torch.tensor([2]))
    assert (p.hidden[0][:, 2] == 0).all() and (p.hidden[0][:, 0] != 0).any()


def test_student_distillation_reduces_the_action_loss(tmp_path):
    torch.set_num_threads(1)
    train_teacher(TeacherConfig.from_preset("smoke", iterations=2), tmp_path / "t", progress=False)
    cfg = StudentConfig.from_preset(
        "smoke",
        teacher=str(tmp_path / "t" / "checkpoint.pt"),
        mode="full",
        iterations=60,
        checkpoint_every=60,
        num_envs=64,
    )
    h = train_student(cfg, tmp_path / "s", progress=False)["history"]
    mean = lambda rows, k: sum(r[k] for r in rows) / len(rows)  # noqa: E731
    # the action loss falls several-fold; the latent loss (to a 2-iteration teacher's z, nearly
    # noise) falls too, more slowly
    assert mean(h[-5:], "action_loss") < 0.5 * mean(h[:5], "action_loss"), h[::10]
    assert mean(h[-5:], "latent_loss") < 0.9 * mean(h[:5], "latent_loss"), h[::10]
    assert h[0]["latent_loss"] > 0  # a lookahead teacher supervises z

    # moved away from its teacher (a copied studies cache): the network still loads and plays
    # the same; the full config, which needs the teacher, says what is missing
    net, _ = load_student(tmp_path / "s" / "checkpoint.pt")
    (tmp_path / "t").rename(tmp_path / "gone")
    moved = agents.make("student", checkpoint=tmp_path / "s" / "checkpoint.pt").student
    for a, b in zip(net.state_dict().values(), moved.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert moved.mode == net.mode and not moved.training
    with pytest.raises(ConfigError, match="teacher"):
        load_student(tmp_path / "s" / "checkpoint.pt")


def test_the_rollout_forward_gives_the_replays_loss_and_gradient(tmp_path):
    """loss_forward="rollout" differentiates the rollout's own forward; with the normaliser
    frozen (the one thing that differs: replay normalises with the chunk's end statistics)
    it is the replay's loss and gradient, from the same chunk."""
    from learning.training.student import DaggerRollout, TeacherLabels, dagger_losses

    torch.set_num_threads(1)
    train_teacher(TeacherConfig.from_preset("smoke", iterations=2), tmp_path / "t", progress=False)
    cfg = StudentConfig.from_preset("smoke", teacher=str(tmp_path / "t" / "checkpoint.pt"))
    torch.manual_seed(0)
    student = Student(cfg.mode, cfg.net)
    world = cfg.world(7, 16)
    roll = DaggerRollout(student, TeacherLabels(cfg), world, cfg.evader, cfg.sensing(),
                         update_norm=False)  # fmt: skip
    roll.chunk(6)  # envs mid-episode, a non-zero LSTM state to start from
    chunk = roll.chunk(8, grad=True)
    grads = []
    for use in ("rollout", "replay"):
        c = chunk if use == "rollout" else {k: v for k, v in chunk.items() if k[2:] != "hat"}
        student.zero_grad(set_to_none=True)
        a_loss, z_loss = dagger_losses(student, c)
        (a_loss + z_loss).backward(retain_graph=True)
        grads.append((a_loss.item(), z_loss.item(), [p.grad.clone() for p in student.parameters()]))
    (a1, z1, g1), (a2, z2, g2) = grads
    assert a1 == pytest.approx(a2, rel=1e-5) and z1 == pytest.approx(z2, rel=1e-5)
    for p, q in zip(g1, g2, strict=True):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-6)
    assert any(p.abs().sum() > 0 for p in g1)
    # and a run with it trains: its history is a student's, its config refuses a bad value
    h = train_student(StudentConfig(**{**cfg.to_dict(), "loss_forward": "rollout",
                                       "iterations": 4}), tmp_path / "s",
                      progress=False)["history"]  # fmt: skip
    assert len(h) == 4 and all(r["action_loss"] > 0 for r in h)
    with pytest.raises(ConfigError, match="loss_forward"):
        StudentConfig(**{**cfg.to_dict(), "loss_forward": "both"})
