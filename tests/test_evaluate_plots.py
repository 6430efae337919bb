"""Heatmaps and the episode viewer produce the files they promise, and reject bad input."""

import numpy as np
import pytest
from PIL import Image

from learning.eval import replay
from learning.eval.evaluate import evaluate
from studies.plots import capture_heatmaps


def test_heatmap_panels(tmp_path):
    ds = evaluate(["pure-pursuit", "pure-pursuit-kf"], ["straight", "fov-evader"], n_ic=30)
    fig = capture_heatmaps(ds, tmp_path / "h.png")
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert len(panels) == 4
    assert "pure-pursuit vs straight" in panels[0].get_title()
    img = np.asarray(Image.open(tmp_path / "h.png"))
    assert img.shape[0] > 400 and img.std() > 10  # not blank


def test_replay_png_and_gif(tmp_path, capsys):
    png, gif = tmp_path / "e.png", tmp_path / "e.gif"
    # a short episode keeps the GIF quick to render
    ds = evaluate(["pure-pursuit-kf"], ["random"], n_ic=20)
    t = ds.time_to_capture.values[0, 0]
    ic = int(np.nanargmin(np.where(t > 1.0, t, np.nan)))
    argv = ["--pursuer", "pure-pursuit-kf", "--evader", "random", "--ic", str(ic), "--ics", "20"]
    assert replay.main([*argv, "--out", str(png)]) == 0
    assert replay.main([*argv, "--out", str(gif)]) == 0
    assert Image.open(png).size[0] > 500
    assert Image.open(gif).n_frames == round(t[ic] / 0.2) + 1  # one frame per step
    assert (
        f"IC {ic}: pure-pursuit-kf vs random, captured at {t[ic]:.1f} s" in capsys.readouterr().out
    )


@pytest.mark.parametrize(
    "argv",
    [
        ["--pursuer", "pure-pursuit", "--evader", "dubins", "--ic", "20", "--ics", "20"],
        ["--pursuer", "pure-pursuit", "--evader", "nope", "--ic", "0"],
        ["--pursuer", "pure-pursuit", "--evader", "dubins", "--ic", "0", "--out", "x.jpg"],
    ],
)
def test_replay_bad_input_exits_2_with_one_line(argv, tmp_path, capsys):
    if "--out" not in argv:
        argv = [*argv, "--out", str(tmp_path / "x.png")]
    assert replay.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err
