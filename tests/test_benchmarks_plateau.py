"""benchmarks.plateau replays the stopping rule over a run's probes as the loop reads them."""

from __future__ import annotations

import json
import math

import pytest

from benchmarks import plateau
from learning.training.curves import write_csv
from learning.training.stopping import Plateau
from studies.pipeline import FORMAT

# probe scores every 10 iterations (capture 1, so the score is the mean time): improvements at
# probes 1, 2 and 5 (by more than 0.05 s), creeps below the tolerance between them
SCORES = [10.0, 8.0, 7.99, 7.98, 7.0, 6.99, 6.98, 6.97]


def history() -> list[dict]:
    rows = []
    for it in range(1, 81):
        row = {"iteration": it, "env_steps": 100 * it, "wall_s": 0.5 * it}
        if it % 10 == 0:
            row.update(eval_capture_rate=1.0, eval_mean_ttc=SCORES[it // 10 - 1])
        rows.append(row)
    return rows


def test_the_stop_is_the_first_probe_after_patience_probes_without_improvement(tmp_path):
    rows = history()
    two = plateau.replay(rows, 20.0, Plateau(2, 0.05))
    assert two["stop_iteration"] == 40  # probes 3 and 4 did not improve on probe 2
    assert two["iterations_saved"] == 0.5 and two["wall_saved"] == 0.5
    assert two["score_at_stop"] - two["score_last"] == 7.98 - 6.97
    three = plateau.replay(rows, 20.0, Plateau(3, 0.05))
    assert three["stop_iteration"] == 80  # probes 6-8 after the improvement at 5
    never = plateau.replay(rows, 20.0, Plateau(3, 0.001))
    assert never["stop_iteration"] == 80 and never["iterations_saved"] == 0.0
    with pytest.raises(ValueError, match="without probes"):
        plateau.replay([r for r in rows if "eval_mean_ttc" not in r], 20.0, Plateau(2, 0.05))
    # a run in a cache, as the pipeline leaves it; a stage not finished is skipped
    folder = tmp_path / "cache" / "student" / "0123456789abcdef"
    folder.mkdir(parents=True)
    write_csv(rows, folder / "curves.csv")
    values = {"mode": "partial", "evader": "random", "seed": 2}
    record = {"format": FORMAT, "run": "studies.stages:student", "config": {"values": values}}
    (folder / "stage.json").write_text(json.dumps(record))
    (tmp_path / "cache" / "teacher" / "unfinished").mkdir(parents=True)
    found, text = plateau.report(tmp_path / "cache", [Plateau(2, 0.05)])
    assert [r["run"] for r in found] == ["student partial vs random s2 (012345)"]
    assert found[0]["stop_iteration"] == 40 and "| 2, 0.05 | 1 | 50% | 50% |" in text
    assert math.isclose(found[0]["capture_at_stop"], 1.0)
