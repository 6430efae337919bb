"""The evader registry: names, factories, plugins by 'module:Class', and clear errors."""

import textwrap

import pytest
import torch

import evaders
from learning.world.env import PursuitEvasionEnv, WorldConfig


def test_builtin_names():
    assert {"random", "dubins", "straight", "fov-evader", "marl"} <= set(evaders.names())
    assert evaders.names() == sorted(evaders.names())


def test_unknown_evader_lists_known_names():
    with pytest.raises(evaders.UnknownNameError) as e:
        evaders.make("zig-zag")
    msg = str(e.value)
    assert "unknown evader 'zig-zag'" in msg
    for name in ("random", "dubins", "fov-evader", "straight", "marl"):
        assert name in msg


def test_bad_plugin_paths_are_clear():
    with pytest.raises(evaders.UnknownNameError, match="cannot import module 'no_such_mod_xyz'"):
        evaders.make("no_such_mod_xyz:Thing")
    with pytest.raises(evaders.UnknownNameError, match="has no attribute 'Nope'"):
        evaders.make("evaders.random:Nope")


def test_register_rejects_duplicates_and_bad_names():
    with pytest.raises(ValueError, match="already registered"):
        evaders.register("random", evaders.RandomEvader)
    with pytest.raises(ValueError, match="without ':'"):
        evaders.register("a:b", evaders.RandomEvader)


def test_make_passes_parameters_and_validates_them():
    ev = evaders.make("random", duration_s=(0.4, 0.8), primitives="paper")
    assert ev.config.duration_s == (0.4, 0.8)
    with pytest.raises(ValueError, match=r"duration_s = \(3, 1\) is reversed"):
        evaders.make("random", duration_s=(3.0, 1.0))
    with pytest.raises(ValueError, match="primitives = 'fancy' is not one of release, paper"):
        evaders.make("random", primitives="fancy")
    with pytest.raises(ValueError, match=r"FovEvaderConfig.fov = 0 is outside the allowed range"):
        evaders.make("fov-evader", fov=0.0)
    with pytest.raises(ValueError, match=r"p_opposite = 1.5 is outside the allowed range \[0, 1\]"):
        evaders.make("dubins", p_opposite=1.5)


PLUGIN = textwrap.dedent(
    '''
    import torch
    from evaders.base import ReactiveEvader

    class Circler(ReactiveEvader):
        """Circles at a fixed turn rate: a user's evader, outside the package."""

        def __init__(self, turn=1.0):
            self.turn = turn

        def policy(self, obs):
            n = obs.step.shape[0]
            return torch.tensor([2.0, self.turn], dtype=obs.evader.dtype).expand(n, 2)
    '''
)


def test_plugin_evader_by_module_path_runs_end_to_end(tmp_path, monkeypatch):
    (tmp_path / "my_plugin_evaders.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    env = PursuitEvasionEnv(
        WorldConfig(num_envs=32, dtype="float64"), "my_plugin_evaders:Circler", turn=1.0
    )
    env.reset()
    th0 = env.evader_state[:, 2].clone()
    for _ in range(5):
        env.step(torch.zeros(32, 2, dtype=torch.float64))
    # it turned at 1 rad/s for 1 s; its plan (rollout) has the same constant command
    dth = torch.remainder(env.evader_state[:, 2] - th0, 2 * torch.pi)
    torch.testing.assert_close(dth, torch.full_like(dth, 1.0))
    assert env.future.shape == (32, 8, 3)
    from learning.eval.evaluate import evaluate

    ds = evaluate(["pure-pursuit"], ["my_plugin_evaders:Circler"], n_ic=16)
    assert ds.sizes["ic"] == 16 and bool(ds.captured.any())
