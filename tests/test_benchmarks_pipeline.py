"""benchmarks.pipeline's reading of a run: stage kinds, the critical path and its waits, and
where a run's cells fall against a baseline's intervals."""

import csv

from benchmarks.pipeline import critical_path, kind, quality, quality_lines, report

FIELDS = ["pursuer", "evader", "seeds"] + [
    f"{s}{x}" for s in ("capture_rate", "mean_ttc") for x in ("", "_lo", "_hi")
]


def summary(path, cells):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        for (p, e), (cap, t) in cells.items():
            w.writerow({"pursuer": p, "evader": e, "seeds": 3, "capture_rate": cap,
                        "capture_rate_lo": cap - 0.02, "capture_rate_hi": min(1.0, cap + 0.02),
                        "mean_ttc": t, "mean_ttc_lo": t - 0.2, "mean_ttc_hi": t + 0.2})  # fmt: skip
    return path


def test_cells_are_within_better_worse_or_without_a_time(tmp_path):
    pr, pp = "partial-random", "pure-pursuit"
    base = {(pr, "random"): (0.95, 3.0), (pr, "game"): (0.2, 12.0),
            ("full-game", "dubins"): (0.9, float("nan")), (pp, "random"): (1.0, 3.3)}  # fmt: skip
    new = {(pr, "random"): (0.99, 3.1), (pr, "game"): (0.1, 11.0),
           ("full-game", "dubins"): (0.9, 8.0), (pp, "random"): (1.0, 3.3)}  # fmt: skip
    b, n = summary(tmp_path / "b.csv", base), summary(tmp_path / "n.csv", new)
    assert all(c["capture_rate_where"] == c["mean_ttc_where"] == "within"
               for c in quality(b, b))  # fmt: skip
    got = {(c["pursuer"], c["evader"]): c for c in quality(n, b)}
    own = got[("partial-random", "random")]
    assert (
        own["own"] and own["capture_rate_where"] == "better" and own["mean_ttc_where"] == "within"
    )
    other = got[("partial-random", "game")]
    assert not other["own"] and other["capture_rate_where"] == "worse"
    assert other["mean_ttc_where"] == "better"
    assert got[("full-game", "dubins")]["mean_ttc_where"] == "n/a"
    assert not got[("pure-pursuit", "random")]["own"]  # a reference pursuer trains on nothing
    text = "\n".join(quality_lines(list(got.values()), "b.csv"))
    assert "1 of 4 cells within" in text and "worse: 0" in text


def test_kinds_and_the_critical_path_with_its_wait():
    assert kind("teacher/random/s0") == "teacher vs random"
    assert kind("student/partial-game/s2") == "student partial-game"
    assert kind("eval/reference") == "eval"
    stages = {"tube": {"start": 0, "end": 10, "seconds": 10},
              "teacher/random/s0": {"start": 0, "end": 50, "seconds": 50},
              "student/partial-random/s0": {"start": 80, "end": 120, "seconds": 40}}  # fmt: skip
    needs = {"student/partial-random/s0": ["tube", "teacher/random/s0"],
             "teacher/random/s0": ["tube"]}  # fmt: skip
    path = critical_path(stages, needs)
    assert path == ["tube", "teacher/random/s0", "student/partial-random/s0"]
    row = {"cpu_class": "X", "options": "", "machine": "m", "preset": "default", "jobs": 2,
           "wall_s": 130.0, "stages": stages, "kinds": [], "critical_path": path,
           "commit": "c", "date": "d"}  # fmt: skip
    text = report({"X": row})
    assert "10 s after the last ended" in text
    assert "student/partial-random/s0 30 s" in text  # started 30 s after its teacher ended
