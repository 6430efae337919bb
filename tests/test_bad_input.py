"""Bad input, drawn by hypothesis: every CLI exits 2 with one line on stderr that names the bad
value, with no traceback and nothing written; every config refuses a bad field with an error
that names the field and the value."""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hjreach.__main__ as hjreach_cli
from core.checks import ConfigError
from core.value_tube import GameSolveConfig
from learning.agents.networks import NetConfig, StudentNetConfig
from learning.eval import evaluate, replay
from learning.training import direct_ppo, finetune, marl, student, teacher
from learning.training.ppo import PPOConfig
from learning.world.env import WorldConfig
from learning.world.sensing import DetectorConfig, KalmanConfig
from studies import adaptation, latent_ablation, train_vs_test_matrix

SETTINGS = settings(
    max_examples=int(os.environ.get("HJPURSUIT_BAD_INPUT_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)
TRIED: dict[str, int] = {}  # how many bad inputs each test tried (printed with -s)

# ---------------------------------------------------------------- bad tokens by kind
words = st.text(alphabet="abcxyz_-./:", min_size=1, max_size=8).filter(lambda t: t[0] != "-")
not_int = st.one_of(st.sampled_from(["x", "1.5", "nan", "1e3", "2,", "0x10"]), words)
not_float = st.one_of(st.sampled_from(["x", "1,5", "1e", "pi"]), words)
below = lambda lo: st.integers(max_value=lo - 1).map(str)  # noqa: E731
negative = st.floats(max_value=-1e-6, allow_nan=False, allow_infinity=False).map(repr)
nan = st.just("nan")
unknown = words.filter(lambda t: t not in ("smoke", "quick", "paper", "default"))

# (CLI main, the argv it needs, {option: bad tokens})
RUN = {
    "--iterations": st.one_of(below(1), not_int),
    "--num-envs": st.one_of(below(1), not_int),
    "--eval-every": st.one_of(below(0), not_int),
    "--max-minutes": st.one_of(negative, nan, not_float),
    "--seed": st.one_of(below(0), not_int),
    "--threads": st.one_of(below(1), not_int),
    "--preset": unknown,
    "--device": st.sampled_from(["gpu", "cuda:x", "tpu", "cpu0"]),
}
CLIS = {
    "teacher": (
        teacher.main,
        ["--out", "run"],
        {**RUN, "--evader": unknown, "--arch": unknown},
    ),
    "student": (
        student.main,
        ["--teacher", "game", "--out", "run"],
        {
            **RUN,
            "--mode": unknown,
            "--evader": unknown,
            "--beta-start": st.one_of(negative, nan),
            "--teacher": st.just("missing.pt"),
        },
    ),  # fmt: skip
    "marl": (marl.main, ["--pursuer", "missing.pt", "--out", "run"], RUN),
    "finetune": (
        finetune.main,
        ["--student", "missing.pt", "--out", "run"],
        {**RUN, "--lr": st.one_of(negative, nan, not_float)},
    ),
    "direct_ppo": (
        direct_ppo.main,
        ["--out", "run"],
        {**RUN, "--arch": unknown, "--kf-init": unknown, "--evader": unknown},
    ),
    "evaluate": (
        evaluate.main,
        ["--out", "e.nc"],
        {
            "--ics": st.one_of(below(1), not_int),
            "--seed": st.one_of(below(0), not_int),
            "--pursuers": unknown,
            "--evaders": unknown,
            "--param": st.sampled_from(
                ["marl.checkpoint=missing.pt", "student.checkpoint=gone.pt", "nodot=1", "x"]
            ),
            "--out": st.sampled_from(["e.csv", "e", "x.nc.txt"]),
        },
    ),
    "replay": (
        replay.main,
        ["--pursuer", "pure-pursuit", "--evader", "dubins", "--ic", "0", "--out", "r.png"],
        {
            "--ic": st.one_of(below(0), st.integers(500, 10**6).map(str), not_int),
            "--ics": st.one_of(below(1), not_int),
            "--pursuer": unknown,
            "--evader": unknown,
            "--out": st.sampled_from(["r.txt", "r", "r.jpg"]),
        },
    ),
    "train_vs_test_matrix": (
        train_vs_test_matrix.main,
        [],
        {
            "--preset": unknown,
            "--seeds": st.sampled_from(["x", "1,1", "-1", "", "0,x"]),
            "--jobs": st.one_of(below(1), not_int),
        },
    ),
    "adaptation": (adaptation.main, [], {"--preset": unknown, "--jobs": below(1)}),
    "latent_ablation": (
        latent_ablation.main,
        [],
        {
            "--seeds": st.sampled_from(["x", "1,1", "-1", ""]),
            "--iterations": st.one_of(below(1), not_int),
            "--preset": unknown,
            "--jobs": below(1),
        },
    ),
    "hjreach solve": (
        hjreach_cli.main,
        ["solve", "--quiet"],
        {
            "--shape": st.sampled_from(["1,2", "x", "10,10", "0,0,0", "3,3,3"]),
            "--horizon": st.one_of(negative, st.just("0"), nan, not_float),
            "--save-every": st.one_of(negative, st.just("0"), nan, not_float),
            "--accuracy": unknown,
            "--lo": st.sampled_from(["x,y,z", "1,2", "pi/0,0,0"]),
            "--param": st.sampled_from(["x", "nope=1", "evader_v_max=x", "evader_v_max=-1"]),
        },
    ),
    "hjreach rm": (hjreach_cli.main, [], {"rm": st.one_of(words, st.just("../../x"))}),
}


def named(err: str, token: str) -> bool:
    """The message names the bad value: as typed, as the number it parses to, or (a list or
    NAME=VALUE) the bad piece of it."""
    pieces = [p for p in token.replace("=", ",").split(",") if p]
    quoted = (f"'{p}'" for p in [token, *pieces])
    if any(q in err for q in quoted) or any(f"= {p}" in err or f"={p}" in err for p in pieces):
        return True
    if len(token) >= 4 and token in err:  # long enough not to match by chance
        return True
    numbers = [p for p in pieces if re.fullmatch(r"-?\d+(\.\d*)?", p)]
    if numbers and all(re.search(rf"(?<![\w.]){re.escape(p)}(?![\w.])", err) for p in numbers):
        return True  # a list of numbers, each named
    with contextlib.suppress(ValueError):
        x = float(token)
        return any(f in err for f in (f"{x:g}", repr(x), str(int(x)) if x.is_integer() else "?"))
    return False


def run_cli(main, argv) -> tuple[int, str, list[str]]:
    """(exit code, stderr, files written) of main(argv) in an empty working folder."""
    err = io.StringIO()
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    code = main(argv)
                except SystemExit as e:
                    code = e.code
            written = [str(p.relative_to(tmp)) for p in Path(tmp).rglob("*")]
        finally:
            os.chdir(cwd)
    return code, err.getvalue(), written


@pytest.mark.parametrize("cli", sorted(CLIS))
def test_every_bad_cli_argument_exits_2_with_one_line_naming_it(cli, monkeypatch):
    monkeypatch.delenv("HJREACH_CACHE", raising=False)  # its default lies in the working folder
    main, base, options = CLIS[cli]

    @SETTINGS
    @given(st.sampled_from(sorted(options)).flatmap(lambda o: st.tuples(st.just(o), options[o])))
    def check(bad):
        option, token = bad
        argv = [*base, option, token] if option == "rm" else [*base, f"{option}={token}"]
        code, err, written = run_cli(main, argv)
        TRIED[cli] = TRIED.get(cli, 0) + 1
        lines = err.strip().splitlines()
        assert code == 2, (argv, code, err)
        assert len(lines) == 1 and "Traceback" not in err, (argv, err)
        assert named(err, token) or token == "", (argv, err)
        assert not written, (argv, written)

    check()
    print(f"{cli}: {TRIED[cli]} bad inputs")


FIELDS = [  # (config, its other required values, field, bad values)
    (WorldConfig, {}, "num_envs", st.one_of(st.integers(max_value=0), st.floats(), st.text())),
    (WorldConfig, {}, "dt", st.one_of(st.floats(max_value=0), st.floats(min_value=10.001))),
    (WorldConfig, {}, "episode_steps", st.integers(max_value=0)),
    (WorldConfig, {}, "capture_radius", st.floats(max_value=0)),
    (WorldConfig, {}, "spawn_radius", st.tuples(st.floats(2, 5), st.floats(-5, 1.9))),
    (DetectorConfig, {}, "fov", st.one_of(st.floats(max_value=0), st.floats(min_value=6.3))),
    (DetectorConfig, {}, "dropout", st.one_of(st.floats(max_value=-1e-9), st.floats(1.001))),
    (KalmanConfig, {}, "measurement_var", st.tuples(st.floats(max_value=0), st.just(1.0),
                                                   st.just(1.0))),  # fmt: skip
    (KalmanConfig, {}, "init_mean", st.text().filter(lambda t: t not in ("truth", "zero"))),
    (PPOConfig, {}, "clip", st.one_of(st.floats(max_value=0), st.floats(min_value=1.0001))),
    (PPOConfig, {}, "gamma", st.one_of(st.floats(max_value=-1e-9), st.floats(1.0001))),
    (PPOConfig, {}, "epochs", st.integers(max_value=0)),
    (NetConfig, {}, "actor_hidden", st.sampled_from([(), (0,), (-3, 4), ("a",)])),
    (NetConfig, {}, "init_std", st.floats(max_value=0)),
    (StudentNetConfig, {}, "latent_dim", st.integers(max_value=0)),
    (teacher.TeacherConfig, {}, "num_envs", st.integers(max_value=0)),
    (teacher.TeacherConfig, {}, "reward_scale", st.floats(max_value=0)),
    (teacher.TeacherConfig, {}, "arch", st.text().filter(lambda t: t not in teacher.ARCHS)),
    (student.StudentConfig, {"teacher": "game"}, "lr", st.one_of(st.floats(max_value=0),
                                                                 st.floats(1.0001))),  # fmt: skip
    (student.StudentConfig, {"teacher": "game"}, "chunk_steps", st.integers(max_value=0)),
    (student.StudentConfig, {"teacher": "game"}, "beta_end", st.floats(1.0001)),
    (direct_ppo.DirectPPOConfig, {}, "fov", st.floats(max_value=0)),
    (GameSolveConfig, {}, "shape", st.sampled_from([(4, 50, 50), (50, 50), (50, 50, 9999)])),
    (GameSolveConfig, {}, "extent", st.floats(max_value=0)),
    (GameSolveConfig, {}, "accuracy", st.text().filter(lambda t: t not in ("low", "medium",
                                                                          "high", "very_high"))),
]  # fmt: skip


@pytest.mark.parametrize(("config", "others", "name", "values"), FIELDS,
                         ids=[f"{c.__name__}.{n}" for c, _, n, _ in FIELDS])  # fmt: skip
def test_every_config_refuses_a_bad_field_naming_it(config, others, name, values):
    @settings(max_examples=25, deadline=None, database=None)
    @given(values)
    def check(value):
        with pytest.raises(ConfigError) as e:
            config(**others, **{name: value})
        msg = str(e.value)
        assert f"{config.__name__}.{name}" in msg or f".{name}[" in msg, msg
        if isinstance(value, float) and not math.isnan(value):
            assert f"{value:g}" in msg or repr(value) in msg, msg
        TRIED[name] = TRIED.get(name, 0) + 1

    check()
    print(f"{config.__name__}.{name}: {TRIED.pop(name)} bad values")
