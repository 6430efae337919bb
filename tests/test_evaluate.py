"""Evaluation over fixed initial conditions: protocol, determinism, fairness, files, CLI."""

import math

import numpy as np
import pytest
import torch
import xarray as xr

from learning import agents
from learning.eval.evaluate import evaluate, main, write_netcdf
from learning.world.env import WorldConfig
from learning.world.episodes import initial_conditions, run_episodes


def test_initial_conditions_are_the_spec_protocol():
    a = initial_conditions()
    assert a.shape == (500, 3)
    assert torch.equal(a, initial_conditions(500, 0))
    assert not torch.equal(a, initial_conditions(500, 1))
    r = a[:, :2].norm(dim=1)
    assert r.min() >= 2 and r.max() <= 6
    torch.testing.assert_close(torch.atan2(a[:, 1], a[:, 0]), a[:, 2])  # facing away


def test_pure_pursuit_capture_time_dead_ahead_matches_closed_form():
    # evader straight ahead fleeing at 2.5, pursuer at 3: the gap closes at 0.5 m/s
    d0 = torch.tensor([2.03, 3.13, 4.45, 5.97], dtype=torch.float64)  # clear of the 0.8 m edge
    ics = torch.stack((d0, torch.zeros(4), torch.zeros(4)), -1).double()
    world = WorldConfig(dtype="float64")
    p = agents.make("pure-pursuit")
    out = run_episodes(p, evaders_make("straight"), ics, world, None)
    steps = np.floor((d0.numpy() - 0.8) / (0.5 * 0.2) + 1e-9) + 1  # first step with gap < 0.8
    np.testing.assert_allclose(out["time_to_capture"], steps * 0.2, atol=1e-9)
    assert out["captured"].all()
    np.testing.assert_array_less(out["min_distance"], 0.8)


def evaders_make(name, **kw):
    import evaders

    return evaders.make(name, **kw)


@pytest.fixture(scope="module")
def small_eval():
    return evaluate(
        ["pure-pursuit", "pure-pursuit-kf"],
        ["random", "dubins", "fov-evader"],
        n_ic=40,
        trajectories=True,
    )


def test_dataset_layout(small_eval):
    ds = small_eval
    assert dict(ds.sizes) | {} == dict(ds.sizes)
    assert ds.captured.dims == ("pursuer", "evader", "ic")
    assert list(ds.pursuer.values) == ["pure-pursuit", "pure-pursuit-kf"]
    assert list(ds.evader.values) == ["random", "dubins", "fov-evader"]
    np.testing.assert_allclose(ds.ic_px, initial_conditions(40, 0)[:, 0].numpy())
    cap = ds.captured.values
    t = ds.time_to_capture.values
    assert np.isnan(t[~cap]).all() and (t[cap] > 0).all() and (t[cap] <= 20.0).all()
    assert (ds.min_distance.values[cap] < 0.8).all() and (ds.min_distance.values[~cap] >= 0.8).all()
    assert ds.pursuer_state.sizes["step"] == 101 and ds.future.sizes["future_step"] == 8


def test_same_seed_same_numbers(small_eval):
    again = evaluate(
        ["pure-pursuit", "pure-pursuit-kf"],
        ["random", "dubins", "fov-evader"],
        n_ic=40,
        trajectories=True,
    )
    xr.testing.assert_identical(small_eval, again)


def test_every_pursuer_meets_the_same_scripted_evader(small_eval):
    # the random evader's plan for an IC does not depend on who chases it
    ds = small_eval.sel(evader="random")
    a, b = ds.evader_control.values
    steps = np.nan_to_num(np.fmin(*ds.time_to_capture.values), nan=20.0) / 0.2
    for i in range(40):
        k = int(round(steps[i]))
        np.testing.assert_array_equal(a[i, :k], b[i, :k])


def test_netcdf_round_trip_is_atomic(small_eval, tmp_path):
    path = tmp_path / "out" / "eval.nc"
    write_netcdf(small_eval, path)
    path.write_bytes(path.read_bytes())  # exists and is readable
    write_netcdf(small_eval, path)  # replaced in place
    back = xr.open_dataset(path)
    xr.testing.assert_allclose(back.load(), small_eval)
    assert back.captured.dtype == bool
    assert [p.name for p in path.parent.iterdir()] == ["eval.nc"]


def test_cli_writes_and_rejects_bad_input(tmp_path, capsys):
    out = tmp_path / "e.nc"
    assert (
        main(
            ["--pursuers", "pure-pursuit", "--evaders", "straight", "--ics", "5", "--out", str(out)]
        )
        == 0
    )
    assert xr.open_dataset(out).sizes["ic"] == 5
    assert "| pure-pursuit | straight | 1.000 |" in capsys.readouterr().out
    for argv in (
        ["--evaders", "nope"],
        ["--pursuers", "nope"],
        ["--ics", "0"],
        ["--out", "x.csv"],
        ["--evaders", "marl"],
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error:" in err, err
    with pytest.raises(SystemExit) as e:
        main(["--ics", "many"])
    assert e.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_bad_labels_are_rejected():
    with pytest.raises(ValueError, match="unique"):
        evaluate(["pure-pursuit", "pure-pursuit"], ["random"], n_ic=2)
    with pytest.raises(ValueError, match="unknown pursuer 'flash'"):
        evaluate(["flash"], ["random"], n_ic=2)
    assert not math.isnan(0.0)


def test_a_world_handed_in_with_staggered_clocks_is_evaluated_from_a_common_start():
    plain = evaluate(["pure-pursuit"], ["dubins"], 40)
    staggered = evaluate(["pure-pursuit"], ["dubins"], 40, world=WorldConfig(stagger_start=True))
    np.testing.assert_array_equal(plain.time_to_capture.values, staggered.time_to_capture.values)


def test_a_missing_checkpoint_fails_before_any_pair_runs(tmp_path, capsys):
    argv = ["--pursuers", "pure-pursuit,game", "--evaders", "random,marl", "--ics", "5"]
    argv += ["--param", "marl.checkpoint=missing.pt", "--out", str(tmp_path / "e.nc")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "missing.pt" in err and "pairs" not in err
    assert not list(tmp_path.iterdir())
