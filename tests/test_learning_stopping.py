"""The stopping rule (learning.training.stopping): a run stops where its greedy probe plateaus,
and says so in its history."""

import math

import pytest
import torch

from benchmarks import plateau
from core import checkpoints
from core.checks import ConfigError
from learning.training.stopping import Plateau, converged, score
from learning.training.teacher import TeacherConfig
from learning.training.teacher import train as train_teacher

H = 20.0


def probe(cap: float, ttc: float) -> dict:
    return {"eval_capture_rate": cap, "eval_mean_ttc": ttc}


def test_the_score_counts_a_miss_at_the_horizon():
    assert score(probe(1.0, 3.0), H) == 3.0
    assert score(probe(0.5, 4.0), H) == pytest.approx(0.5 * 4.0 + 0.5 * H)
    assert score(probe(0.0, math.nan), H) == H
    assert math.isnan(score({"capture_rate": 1.0}, H))  # a row without a probe


def test_a_plateau_is_patience_probes_without_an_improvement_beyond_the_tolerance():
    rule = Plateau(patience=2, tolerance=0.1)
    rows = [probe(0.5, 5.0), {"reward": 1.0}, probe(1.0, 4.0), probe(1.0, 3.95), probe(1.0, 3.92)]
    # 4.0 improved on 12.5; 3.95 and 3.92 are within 0.1 of 4.0: two probes without one
    assert rule.since(rows, H) == 2 and rule.reached(rows, H)
    assert not rule.reached(rows[:-1], H)
    # a creep that adds up to more than the tolerance is an improvement
    assert rule.since([*rows, probe(1.0, 3.85)], H) == 0
    # a worse probe does not reset the count, and patience 0 never stops
    assert rule.since([*rows, probe(0.9, 6.0)], H) == 3
    assert not Plateau(0, 0.1).reached(rows, H)
    assert converged(rows, H, patience=2, tolerance=0.1)
    with pytest.raises(ConfigError, match="patience"):
        Plateau(patience=-1)


def test_probes_that_caught_nothing_yet_are_no_plateau():
    rule = Plateau(patience=2, tolerance=0.1)
    start = [probe(0.0, math.nan)] * 4  # the run has not begun to learn
    assert rule.since(start, H) == 0 and not rule.reached(start, H)
    rows = [*start, probe(0.2, 9.0), probe(0.2, 9.0), probe(0.2, 9.0)]
    assert rule.since(rows, H) == 2 and rule.reached(rows, H)  # counted from its first catch
    # once it has caught something, a probe that catches nothing is no improvement
    assert rule.since([*rows[:5], probe(0.0, math.nan)], H) == 1


def test_a_run_stops_on_its_plateau_records_it_and_resumes_as_final(tmp_path):
    torch.set_num_threads(1)
    with pytest.raises(ConfigError, match="eval_every"):
        TeacherConfig.from_preset("smoke", stop_patience=2)  # no probes to stop on
    # a tolerance no probe can beat: every probe after the first is "no improvement"
    cfg = TeacherConfig.from_preset("smoke", iterations=6, eval_every=1, eval_ics=20,
                                    stop_patience=2, stop_tolerance=1e6)  # fmt: skip
    res = train_teacher(cfg, tmp_path / "t", progress=False)
    h = res["history"]
    assert [r["iteration"] for r in h] == [1, 2, 3]
    assert [r["plateau"] for r in h] == [0, 1, 2]
    assert all(r["eval_score"] == score(r, cfg.world(0, 1).horizon_s) for r in h)
    ck = checkpoints.load(tmp_path / "t" / "checkpoint.pt", "teacher", "t")
    assert ck["final"] and ck["iteration"] == 3
    again = train_teacher(cfg, tmp_path / "t", progress=False)["history"]  # returned untouched
    assert [(r["iteration"], r["wall_s"], r["plateau"]) for r in again] == [
        (r["iteration"], r["wall_s"], r["plateau"]) for r in h
    ]
    # without the rule the same run goes on
    free = TeacherConfig(**{**cfg.to_dict(), "stop_patience": 0})
    whole = train_teacher(free, tmp_path / "u", progress=False)["history"]
    assert len(whole) == 6
    # benchmarks.plateau, replaying the rule over the free run, stops where the rule did
    rule = Plateau(cfg.stop_patience, cfg.stop_tolerance)
    assert plateau.replay(whole, cfg.world(0, 1).horizon_s, rule)["stop_iteration"] == 3
