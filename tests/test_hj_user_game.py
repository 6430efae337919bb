"""A game defined in a user's own file, solved from the command line (`--system
pkg.module:Class`): its numbers against the exact solution, its own cache entry apart from a
registered game of the same name, and ls / show / plot / the policy on it."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap
from contextlib import redirect_stderr, redirect_stdout
from types import SimpleNamespace

import numpy as np
import pytest

from hjreach import HolonomicGame, register_system, store
from hjreach.__main__ import main
from hjreach.policy import GamePolicy
from hjreach.registry import system_from_config

USER_GAMES = textwrap.dedent(
    """
    from dataclasses import dataclass

    from hjreach import HolonomicGame


    @dataclass(frozen=True)
    class SlowChase(HolonomicGame):
        "Simple motion, in a user's file, with an evader at a quarter of the pursuer's speed."
        evader_speed: float = 0.25

        name = "slow_chase"

        @classmethod
        def default_grid(cls):  # a user's game need not have one
            raise NotImplementedError


    @dataclass(frozen=True)
    class Twin(HolonomicGame):
        "Named 'holonomic' like the registered game, but its evader moves twice as fast."

        def disturbance_matrix(self, x):
            return [[2.0, 0.0], [0.0, 2.0]]
    """
)
GRID = ["--shape", "41,41", "--lo=-2,-2", "--hi=2,2"]
RUN = ["--horizon", "1", "--save-every", "0.5", "--accuracy", "very_high", "--quiet"]


@pytest.fixture
def user_dir(tmp_path, monkeypatch):
    (tmp_path / "my_games.py").write_text(USER_GAMES)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("my_games", None)


def hjreach_process(cwd, *args) -> subprocess.CompletedProcess:
    """`python -m hjreach` in its own process, the user's folder on its PYTHONPATH."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(cwd), *sys.path])}
    return subprocess.run(
        [sys.executable, "-m", "hjreach", "--cache-dir", str(cwd / "cache"), *args],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def hjreach(cwd, *args) -> SimpleNamespace:
    """The same CLI in this process (the fixture put the user's folder on sys.path): what a
    process would return, without its 4 s of imports. A traceback here is an error raised."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = main(["--cache-dir", str(cwd / "cache"), *args])
        except SystemExit as e:  # argparse's errors
            code = e.code
    return SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())


def solved_key(out) -> str:
    assert out.returncode == 0, out.stderr
    return out.stdout.split()[1]


def band_error(ds, b: float, a: float, r: float = 0.5) -> float:
    """max |V - V_exact| within 0.25 of the exact zero level set, V_exact = |x| - r - (b - a) tau
    (tests/test_hj_oracle.py)."""
    x, y = np.meshgrid(ds["x"].values, ds["y"].values, indexing="ij")
    tau = ds["time_to_go"].values[:, None, None]
    exact = np.hypot(x, y)[None] - r - (b - a) * tau
    return float(np.abs(ds["value"].values - exact)[np.abs(exact) <= 0.25].max())


def test_a_users_game_solves_from_the_cli_to_its_exact_tube(user_dir):
    proc = hjreach_process(user_dir, "solve", "--system", "my_games:SlowChase", *GRID, *RUN)
    key = solved_key(proc)
    ds = store.load(key, user_dir / "cache")
    cfg = json.loads(ds.attrs["config"])
    assert cfg["game"]["class"] == "my_games:SlowChase"
    assert band_error(ds, 1.0, 0.25) < 0.01
    # its parameters from the command line, and the numbers follow them
    key2 = solved_key(hjreach(user_dir, "solve", "--system", "my_games:SlowChase",
                              "--param", "evader_speed=0.5", *GRID, *RUN))  # fmt: skip
    ds2 = store.load(key2, user_dir / "cache")
    assert band_error(ds2, 1.0, 0.5) < 0.01
    assert band_error(ds2, 1.0, 0.25) > 0.2  # a solve that ignored the parameter fails
    # ls names the class, show prints the config, plot draws it: none of them imports the
    # user's module (in this process it must be gone first, as in a process of its own)
    sys.modules.pop("my_games", None)
    ls = hjreach(user_dir, "ls")
    assert ls.returncode == 0 and f"{key}  my_games:SlowChase" in ls.stdout, ls.stdout
    show = hjreach(user_dir, "show", key)
    assert show.returncode == 0 and '"class": "my_games:SlowChase"' in show.stdout
    png = user_dir / "slow.png"
    assert hjreach(user_dir, "plot", key, "--out", str(png)).returncode == 0
    assert png.stat().st_size > 10_000
    assert "my_games" not in sys.modules


def test_a_user_class_that_shares_a_registered_name_has_its_own_entry(user_dir):
    twin = solved_key(hjreach(user_dir, "solve", "--system", "my_games:Twin", *GRID, *RUN))
    reg = solved_key(hjreach(user_dir, "solve", "--system", "holonomic", *GRID, *RUN))
    assert twin != reg
    a = store.load(twin, user_dir / "cache")
    b = store.load(reg, user_dir / "cache")
    assert band_error(a, 1.0, 1.0) < 0.01  # its evader: 2 x 0.5
    assert band_error(b, 1.0, 0.5) < 0.01
    # and registering it under the taken name is an error
    import my_games

    with pytest.raises(ValueError, match="'holonomic' is taken by hjreach"):
        register_system(my_games.Twin)
    assert register_system(HolonomicGame) is HolonomicGame  # the same class again is fine


def test_a_users_solution_loads_only_once_its_module_is_imported(user_dir):
    key = solved_key(hjreach(user_dir, "solve", "--system", "my_games:SlowChase", *GRID, *RUN))
    ds = store.load(key, user_dir / "cache")
    sys.modules.pop("my_games", None)
    with pytest.raises(ValueError, match="not imported"):
        system_from_config(json.loads(ds.attrs["config"])["game"])
    assert "my_games" not in sys.modules  # reading the file ran none of the user's code
    import my_games

    policy = GamePolicy(ds)
    assert type(policy.game) is my_games.SlowChase
    states = np.array([[1.5, 0.0], [0.0, -1.2], [-1.0, 1.0]], np.float32)
    u, d = policy.controls(states, 1.0)
    unit = states / np.linalg.norm(states, axis=1, keepdims=True)
    # x' = d - u: the pursuer closes straight in at full speed, the evader flees straight out
    np.testing.assert_allclose(np.asarray(u), unit * 1.0, atol=0.05)
    np.testing.assert_allclose(np.asarray(d), unit * 0.25, atol=0.05)


def test_the_cli_names_what_is_wrong_with_a_system(user_dir):
    for system, msg in (("my_games:Nope", "has no attribute 'Nope'"),
                        ("no_such_module:Game", "cannot import module 'no_such_module'"),
                        ("my_games:dataclass", "is not a ControlAffineGame"),
                        ("unicycle", "unknown system 'unicycle'")):  # fmt: skip
        out = hjreach(user_dir, "solve", "--system", system, *GRID, *RUN)
        assert out.returncode == 2 and msg in out.stderr and "Traceback" not in out.stderr
    out = hjreach(user_dir, "solve", "--system", "my_games:SlowChase", *RUN)
    assert out.returncode == 2 and "no default grid: give --shape, --lo, --hi" in out.stderr
    out = hjreach(user_dir, "solve", "--system", "my_games:SlowChase", "--param", "speed=1",
                  *GRID, *RUN)  # fmt: skip
    assert out.returncode == 2 and "unknown parameter(s) 'speed'" in out.stderr


def test_a_users_game_solves_with_an_avoid_set_from_the_cli(user_dir):
    """--avoid on a user's own game (a shape and a file of shapes), its own cache entry, the
    sets in show and on the plot, and the disk kept out of the tube."""
    plain = solved_key(hjreach(user_dir, "solve", "--system", "my_games:SlowChase", *GRID, *RUN))
    disk = "circle(x=0.8, y=0, r=0.3)"
    (user_dir / "walls.toml").write_text(f'shapes = ["{disk}", "box(x=[-1.5, -1.2], y=[-2, 2])"]\n')
    keys = [
        solved_key(
            hjreach(
                user_dir, "solve", "--system", "my_games:SlowChase", "--avoid", avoid, *GRID, *RUN
            )
        )  # fmt: skip
        for avoid in (disk, str(user_dir / "walls.toml"))
    ]
    assert len({plain, *keys}) == 3
    ds = store.load(keys[0], user_dir / "cache")
    x, y = np.meshgrid(ds["x"].values, ds["y"].values, indexing="ij")
    inside = np.hypot(x - 0.8, y) < 0.3
    assert inside.any() and np.all(ds["value"].values[-1][inside] > 0)  # never in the tube
    assert np.all(store.load(plain, user_dir / "cache")["value"].values[-1][inside] <= 0)
    show = hjreach(user_dir, "show", keys[1])
    assert show.returncode == 0
    assert "avoid:  circle(x=0.8, y=0.0, r=0.3) | box(x=[-1.5, -1.2], y=[-2.0, 2.0])" in show.stdout
    import matplotlib.pyplot as plt

    def red_pixels(key):  # the avoid set's edge is drawn in pure red, which viridis lacks
        png = user_dir / f"{key}.png"
        assert hjreach(user_dir, "plot", key, "--out", str(png)).returncode == 0
        img = plt.imread(png)
        return int(((img[..., 0] > 0.9) & (img[..., 1] < 0.15) & (img[..., 2] < 0.15)).sum())

    assert red_pixels(keys[1]) > 200 and red_pixels(plain) == 0
    bad = hjreach(user_dir, "solve", "--system", "my_games:SlowChase", "--avoid",
                  "circle(x=0.8, z=0, r=0.3)", *GRID, *RUN)  # fmt: skip
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "'circle(x=0.8, z=0, r=0.3)'" in bad.stderr and "unknown axis 'z'" in bad.stderr
