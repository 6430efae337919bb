"""The one atomic writer (hjreach.atomic, as core.atomic): a write killed midway, or one that
raises, leaves the old file whole; the project has no second write-then-rename."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from core.atomic import replacing, save_figure, write_bytes, write_text

ROOT = Path(__file__).resolve().parents[1]

CHILD = textwrap.dedent(
    """
    import sys, time
    from core.atomic import replacing
    with replacing(sys.argv[1]) as tmp, open(tmp, "wb") as f:
        f.write(b"half of the new file")
        f.flush()
        print(tmp, flush=True)
        time.sleep(60)  # killed here, midway
        f.write(b" and the rest")
    """
)


def test_a_write_killed_midway_leaves_the_old_file_whole(tmp_path):
    target = tmp_path / "results" / "table.md"
    write_text(target, "the old file\n")
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(target)], stdout=subprocess.PIPE, text=True, cwd=ROOT
    )
    tmp = Path(child.stdout.readline().strip())
    assert tmp.read_bytes() == b"half of the new file"  # the write is under way
    os.kill(child.pid, signal.SIGKILL)
    assert child.wait(timeout=30) == -signal.SIGKILL
    assert target.read_text() == "the old file\n"
    assert tmp.parent == target.parent and tmp.name.startswith(".") and ".tmp" in tmp.name
    write_text(target, "the new file\n")  # the next write is unhindered by the leftover
    assert target.read_text() == "the new file\n"


def test_a_write_that_raises_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "x.nc"
    write_bytes(target, b"old")
    with pytest.raises(RuntimeError), replacing(target) as tmp:
        tmp.write_bytes(b"new, half")
        raise RuntimeError("the library failed")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.nc"]


def test_a_library_sees_the_targets_suffix(tmp_path):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    save_figure(fig, tmp_path / "f.png", dpi=20)
    save_figure(fig, tmp_path / "f.pdf")
    save_figure(fig, tmp_path / "g", dpi=20)  # no suffix: matplotlib's default, as savefig
    plt.close(fig)
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "f.pdf").read_bytes()[:4] == b"%PDF"
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.pdf", "f.png", "g.png"]


def test_a_write_under_way_is_no_cache_entry(tmp_path):
    from hjreach import store

    with replacing(tmp_path / "0123456789abcdef.nc") as tmp:
        tmp.write_bytes(b"half a tube")
        assert store.entries(tmp_path) == []  # hjreach ls / verify never see the temporary


def test_there_is_one_write_then_rename_in_the_tree():
    """os.replace (or Path.replace / os.rename) onto a written file appears only in
    hjreach/atomic.py; the other renames move a broken cache entry aside."""
    renames = re.compile(r"os\.replace\(|os\.rename\(|\.replace\((?:tmp|path|out)\b|\.rename\(")
    found = {}
    for pkg in ("hjreach", "core", "evaders", "learning", "studies", "benchmarks"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            hits = [ln for ln in f.read_text().splitlines() if renames.search(ln)]
            if hits:
                found[str(f.relative_to(ROOT))] = hits
    assert set(found) == {"hjreach/atomic.py", "hjreach/store.py", "studies/pipeline.py"}, found
    for f in ("hjreach/store.py", "studies/pipeline.py"):  # move_aside: a rename, not a write
        assert all("aside" in ln for ln in found[f]), found[f]
