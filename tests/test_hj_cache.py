"""The content-addressed value cache and its CLI."""

import multiprocessing as mp
import subprocess
import sys

import h5py
import numpy as np
import pytest

import hjreach
from hjreach import store
from hjreach.__main__ import main

GAME = hjreach.RelativeUnicycleGame()
GRID = hjreach.RelativeUnicycleGame.default_grid((21, 21, 12), extent=6.0)
TIMES = [0.0, 0.5, 1.0]


@pytest.fixture()
def cache(tmp_path):
    return tmp_path / "cache"


def test_miss_then_hit(cache):
    ds1, key1, hit1 = store.cached_solve(GAME, GRID, TIMES, directory=cache, progress=False)
    ds2, key2, hit2 = store.cached_solve(GAME, GRID, TIMES, directory=cache, progress=False)
    assert (hit1, hit2) == (False, True) and key1 == key2
    np.testing.assert_array_equal(ds1["value"].values, ds2["value"].values)
    other = hjreach.RelativeUnicycleGame(evader_v_max=2.0)
    _, key3, hit3 = store.cached_solve(other, GRID, TIMES, directory=cache, progress=False)
    assert key3 != key1 and not hit3


def test_truncated_file_is_reported_by_name(cache):
    _, key, _ = store.cached_solve(GAME, GRID, TIMES, directory=cache, progress=False)
    path = store.path_of(key, cache)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(store.CacheError, match=str(path)):
        store.load(key, cache)
    assert [k for k, msg in store.verify(cache) if msg] == [key]


def test_altered_values_are_detected(cache):
    _, key, _ = store.cached_solve(GAME, GRID, TIMES, directory=cache, progress=False)
    path = store.path_of(key, cache)
    with h5py.File(path, "r+") as f:
        f["value"][1, 3, 3, 3] = f["value"][1, 3, 3, 3] + 0.5
    with pytest.raises(store.CacheError, match="hash mismatch"):
        store.load(key, cache)


def _writer(ds_path, cache, n):
    ds = store.load(ds_path)
    for _ in range(n):
        store.save(ds, cache)


def test_concurrent_writers_leave_one_intact_file(cache, tmp_path):
    ds, key, _ = store.cached_solve(GAME, GRID, TIMES, directory=cache, progress=False)
    src = tmp_path / "src"
    store.save(ds, src)
    ctx = mp.get_context("spawn")
    procs = [
        ctx.Process(target=_writer, args=(store.path_of(key, src), cache, 8)) for _ in range(3)
    ]
    for p in procs:
        p.start()
    loads = 0
    while any(p.is_alive() for p in procs):
        store.load(key, cache)  # a reader never sees a partial file
        loads += 1
    for p in procs:
        p.join()
        assert p.exitcode == 0
    assert loads > 0
    np.testing.assert_array_equal(store.load(key, cache)["value"].values, ds["value"].values)
    assert not list(cache.glob(".*.tmp*"))


def test_cli_solve_ls_show_plot_rm_verify(cache, tmp_path, capsys):
    args = [
        "--cache-dir",
        str(cache),
        "solve",
        "--shape",
        "21,21,12",
        "--lo=-6,-6,-pi",
        "--hi=6,6,pi",
        "--horizon",
        "1",
        "--quiet",
    ]
    assert main(args) == 0
    first = capsys.readouterr().out
    assert "solved" in first
    assert main(args) == 0
    second = capsys.readouterr().out
    assert "cache hit" in second
    key = first.split()[1]
    assert main(["--cache-dir", str(cache), "ls"]) == 0
    assert key in capsys.readouterr().out
    assert main(["--cache-dir", str(cache), "show", key]) == 0
    shown = capsys.readouterr().out
    assert "captured_fraction" in shown and "value range" in shown
    png = tmp_path / "plot.png"
    assert main(["--cache-dir", str(cache), "plot", key, "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["--cache-dir", str(cache), "verify"]) == 0
    store.path_of(key, cache).write_bytes(b"garbage")
    assert main(["--cache-dir", str(cache), "verify"]) == 1
    assert main(["--cache-dir", str(cache), "rm", key]) == 0
    assert main(["--cache-dir", str(cache), "rm", key]) == 2


BAD_INPUT = [
    (["--lo=5,5,-pi", "--hi=1,1,pi"], "lo < hi"),
    (["--shape", "5,5,5"], "needs >= 7"),
    (["--lo=-6,-6,0", "--hi=6,6,3"], "period"),
    (["--horizon", "0"], "horizon"),
    (["--lo=2,2,-pi", "--hi=6,6,pi"], "outside the grid"),
    (["--param", "nonsense=1"], "unknown parameter"),
    (["--param", "evader_v_max=-1"], "evader_v_min"),
    (["--system", "nope"], "unknown system 'nope'"),
    (["--system", "nope:Nope"], "cannot import module 'nope'"),
    (["--lo", "-15,-15,-pi"], "expected one argument"),
]


@pytest.mark.parametrize("extra,message", BAD_INPUT)
def test_cli_bad_input_is_one_line_and_exit_2(cache, extra, message, capsys):
    """In this process (a traceback would be an error raised); the first case in a process of
    its own as well, through `python -m hjreach`."""
    args = ["--cache-dir", str(cache), "solve", "--quiet", *extra]
    try:
        code = main(args)
    except SystemExit as e:  # argparse's errors
        code = e.code
    stderr = capsys.readouterr().err
    runs = [(code, stderr)]
    if extra == BAD_INPUT[0][0]:
        cmd = [sys.executable, "-m", "hjreach", *args]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        runs.append((proc.returncode, proc.stderr))
    for code, stderr in runs:
        assert code == 2
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0] and "Traceback" not in stderr


@pytest.mark.parametrize("damage", ["truncate", "alter"])
def test_a_corrupt_tube_is_moved_aside_and_solved_again(cache, capsys, damage):
    ds, key, _ = store.cached_solve(GAME, GRID, TIMES, directory=cache, progress=False)
    path = store.path_of(key, cache)
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[:1000])
    else:
        with h5py.File(path, "r+") as f:
            f["value"][0, 2, 2, 2] = f["value"][0, 2, 2, 2] - 1.0
    again, key2, hit = store.cached_solve(GAME, GRID, TIMES, directory=cache, progress=False)
    assert key2 == key and not hit
    np.testing.assert_array_equal(again["value"].values, ds["value"].values)
    err = capsys.readouterr().err
    assert str(path) in err and "solving again" in err and len(err.strip().splitlines()) == 1
    aside = list(cache.glob(f".{key}.corrupt-*"))
    assert len(aside) == 1 and store.entries(cache) == [path]
    assert store.verify(cache) == [(key, None)]


def test_rm_deletes_only_cache_entries(cache, tmp_path):
    store.cached_solve(GAME, GRID, TIMES, directory=cache, progress=False)
    outside = tmp_path / "x.nc"
    outside.write_bytes(b"keep me")
    for target in ("../x", str(outside), "x", "../" * 3 + "x.nc"):
        assert main(["--cache-dir", str(cache), "rm", target]) == 2
    assert outside.read_bytes() == b"keep me" and len(store.entries(cache)) == 1
