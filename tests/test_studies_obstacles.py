"""studies.obstacles end to end on a smoke scale: every world and pairing is in its table and
its dataset, occlusion is varied for the camera pursuer only, the room's game is set against
its oracle, and the figures are written."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from studies import obstacles


@pytest.mark.long
def test_the_obstacle_study_writes_its_tables_verdicts_and_figures(tmp_path):
    out = tmp_path / "obstacles"
    argv = ["--ics", "12", "--densities", "0.1", "--layouts", "pillars,room",
            "--game-shape", "13,13,12,13,13", "--accuracy", "low",
            "--cache-dir", str(tmp_path / "hj"), "--learned", "smoke",
            "--cache", str(tmp_path / "cache"), "--out", str(out)]  # fmt: skip
    assert obstacles.main(argv) == 0
    for name in ("README.md", "captures.nc", "density.png", "layouts.png", "replay.png",
                 "search.png", "command.txt"):  # fmt: skip
        assert (out / name).stat().st_size > 0, name
    # the learned pursuers trained in the obstacles variant, through the pipeline's cache
    trained = {p.parent.name for p in (tmp_path / "cache").glob("*/*/checkpoint.pt")}
    assert len(trained) == 2, trained
    ds = xr.load_dataset(out / "captures.nc")
    worlds = set(ds.world.values)
    assert worlds == {"random 0.1", "pillars", "room"}
    # the camera pursuer plays each world with and without occlusion, the others once
    for w in worlds:
        rows = ds.where(ds.world == w, drop=True)
        camera = rows.where(rows.pursuer == "pure-pursuit-kf", drop=True)
        assert sorted(set(camera.occlusion.values.tolist())) == [False, True]
        student = rows.where(rows.pursuer == "student", drop=True)
        assert sorted(set(student.occlusion.values.tolist())) == [False, True]
        for p in ("pure-pursuit", "teacher"):
            assert set(rows.where(rows.pursuer == p, drop=True).occlusion.values) == {True}
    # the game agents play where a game is solved only
    game_worlds = set(ds.where(ds.pursuer == "game", drop=True).world.values)
    assert game_worlds == {"room"}
    rates = ds.capture_rate.values
    assert np.all((rates >= 0) & (rates <= 1))
    text = (out / "README.md").read_text()
    assert "**Does occlusion help the evader?**" in text
    assert "**The game against its oracle on the room**" in text
    assert "**Does the student learn to search?**" in text
    assert "**Do the learned pursuers close the gap to the game in the room?**" in text
    assert "**The partial student on the densest random layouts** (density 0.1" in text
    assert (out / "command.txt").read_text().startswith("python -m studies.obstacles --ics 12")
