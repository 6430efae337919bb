"""The MARL evader: checkpoint round trip without pickled code, and its command buffer."""

import json
from dataclasses import asdict

import pytest
import torch

from core import checkpoints
from core.checks import ConfigError
from evaders.marl import MarlActorConfig, MarlEvader, load_actor, save_actor
from learning.world.env import PursuitEvasionEnv, WorldConfig


def small_actor(seed=0, **kw):
    torch.manual_seed(seed)
    cfg = MarlActorConfig(hidden=(16, 16), **kw)
    return cfg.build(), cfg


def test_checkpoint_round_trip(tmp_path):
    actor, cfg = small_actor()
    path = tmp_path / "marl" / "actor.pt"
    save_actor(path, actor, cfg)
    loaded, cfg2 = load_actor(path)
    assert cfg2 == cfg
    x = torch.randn(10, cfg.obs_dim)
    torch.testing.assert_close(loaded(x), actor(x))
    assert not list(tmp_path.glob("**/.*.tmp*"))


class Payload:
    def __reduce__(self):  # would run code when unpickled
        return (print, ("pwned",))


def test_loading_refuses_pickled_objects(tmp_path):
    actor, cfg = small_actor()
    path = tmp_path / "evil.pt"
    torch.save({"format": "hjpursuit.marl-actor/1", "config": "{}", "x": Payload()}, path)
    with pytest.raises(ConfigError, match="evil.pt' is not a readable checkpoint: Weights only"):
        load_actor(path)
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a hjpursuit-checkpoint/1 file"):
        load_actor(tmp_path / "other.pt")
    checkpoints.save(tmp_path / "teacher.pt", "teacher", {})
    with pytest.raises(ValueError, match="holds a 'teacher' checkpoint, expected 'marl-evader'"):
        load_actor(tmp_path / "teacher.pt")


def test_the_marl_evaders_file_of_before_the_one_format_still_loads(tmp_path):
    """evader.pt as the MARL stage wrote it before it shared core.checkpoints' format: a cache
    made then still serves every stage that meets the MARL evader."""
    actor, cfg = small_actor()
    state = {k: v.contiguous() for k, v in actor.state_dict().items()}
    old = {
        "format": "hjpursuit.marl-actor/1",
        "config": json.dumps(asdict(cfg)),
        "state_dict": state,
    }
    torch.save(old, tmp_path / "evader.pt")
    loaded, cfg2 = load_actor(tmp_path / "evader.pt")
    assert cfg2 == cfg
    x = torch.randn(7, cfg.obs_dim)
    torch.testing.assert_close(loaded(x), actor(x), rtol=0, atol=0)
    new = checkpoints.load(save_actor(tmp_path / "new.pt", actor, cfg), "marl-evader")
    assert new["config"] == json.loads(old["config"]) and new["model"].keys() == state.keys()


def test_bad_actor_config():
    with pytest.raises(ValueError, match=r"hidden\[1\] = 0 is outside"):
        MarlActorConfig(hidden=(8, 0))
    with pytest.raises(ValueError, match="features = 'sonar' is not one of"):
        MarlActorConfig(features=("sonar",))
    with pytest.raises(ValueError, match="buffer_steps = 0"):
        MarlActorConfig(buffer_steps=0)


def run_marl(tmp_path, n=32, steps=30):
    actor, cfg = small_actor(seed=3)
    path = tmp_path / "a.pt"
    save_actor(path, actor, cfg)
    env = PursuitEvasionEnv(
        WorldConfig(num_envs=n, auto_reset=False, dtype="float64"), "marl", checkpoint=str(path)
    )
    obs = env.reset()
    ev = env.evader
    wanted, executed, plans = [], [], []
    g = torch.Generator().manual_seed(0)
    for _ in range(steps):
        plans.append(ev.plan(env.evader_obs(), 8).clone())
        wanted.append(ev.command(env.evader_obs()).clone())  # what it decides now
        action = torch.rand(n, 2, generator=g, dtype=torch.float64) * torch.tensor([3.0, 4.0])
        obs, *_ = env.step(action - torch.tensor([0.0, 2.0]))
        executed.append(env.u[:, 1].T.clone())
    return torch.stack(wanted, 1), torch.stack(executed, 1), plans, env


def test_marl_commits_eight_steps_ahead(tmp_path):
    wanted, executed, plans, env = run_marl(tmp_path)
    live = ~env.done
    lo, hi = torch.tensor([0.0, -2.0]), torch.tensor([2.5, 2.0])
    assert torch.all(executed >= lo.double()) and torch.all(executed <= hi.double())
    # a command decided at step t is executed at step t + 8; before that, the first one is held
    torch.testing.assert_close(executed[live, 8:], wanted[live, :-8])
    torch.testing.assert_close(executed[live, :8], wanted[live, :1].expand(-1, 8, -1))
    # the plan at step t is exactly the next eight executed commands (the teacher's future)
    for t in range(0, 20):
        torch.testing.assert_close(plans[t][live], executed[live, t : t + 8])


def test_marl_acts_the_same_for_the_same_seed(tmp_path):
    a = run_marl(tmp_path)[1]
    b = run_marl(tmp_path)[1]
    assert torch.equal(a, b)


def test_marl_in_memory_actor_and_argument_check():
    actor, cfg = small_actor()
    env = PursuitEvasionEnv(WorldConfig(num_envs=4), MarlEvader(actor=actor, config=cfg))
    env.reset()
    env.step(torch.zeros(4, 2))
    with pytest.raises(ValueError, match="exactly one of checkpoint= or actor="):
        MarlEvader()
