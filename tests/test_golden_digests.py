"""The golden digests keep one run per machine class; a class with none is checked on what
every recorded class agrees on."""

import json

import pytest

from tests import golden_digests


def _golden(tmp_path, monkeypatch, here: str):
    runs = {
        "A-avx512f": {"matrix": "m1", "stages": {"tube/1": {"version": 1, "digest": "t"},
                                                 "teacher/2": {"version": 1, "digest": "x"}}},
        "B-avx2": {"matrix": "m2", "stages": {"tube/1": {"version": 1, "digest": "t"},
                                              "teacher/2": {"version": 1, "digest": "y"}}},
    }  # fmt: skip
    path = tmp_path / "smoke.json"
    path.write_text(json.dumps({"machines": runs}))
    monkeypatch.setattr(golden_digests, "GOLDEN", path)
    monkeypatch.setattr(golden_digests, "machine_class", lambda: here)
    monkeypatch.delenv("HJPURSUIT_UPDATE_GOLDEN", raising=False)


def _now(monkeypatch, tube="t", teacher="z", teacher_version=1):
    records = {"tube/1": {"version": 1, "digest": tube},
               "teacher/2": {"version": teacher_version, "digest": teacher}}  # fmt: skip
    monkeypatch.setattr(golden_digests, "measured", lambda _: records)


def test_a_recorded_class_is_compared_whole(tmp_path, monkeypatch):
    _golden(tmp_path, monkeypatch, "B-avx2")
    _now(monkeypatch, teacher="y")
    assert golden_digests.compare({}, {"matrix": "m2"}, complete=True) == []
    _now(monkeypatch, teacher="x")  # the other class's teacher is wrong here
    problems = golden_digests.compare({}, {"matrix": "m1"}, complete=True)
    assert [p.split(":")[0] for p in problems] == ["teacher/2", "matrix"]


def test_an_unknown_class_checks_what_all_classes_agree_on(tmp_path, monkeypatch):
    _golden(tmp_path, monkeypatch, "C-avx2")
    _now(monkeypatch, teacher="z")  # machine-dependent: not checked
    with pytest.warns(UserWarning, match="2 are machine-dependent"):
        assert golden_digests.compare({}, {"matrix": "m3"}, complete=True) == []
    _now(monkeypatch, tube="changed")
    with pytest.warns(UserWarning):
        problems = golden_digests.compare({}, {"matrix": "m3"}, complete=True)
    assert [p.split(":")[0] for p in problems] == ["tube/1"]


def test_updating_records_only_this_class(tmp_path, monkeypatch):
    _golden(tmp_path, monkeypatch, "C-avx2")
    _now(monkeypatch)
    monkeypatch.setenv("HJPURSUIT_UPDATE_GOLDEN", "1")
    assert golden_digests.compare({}, {"matrix": "m3"}) == []
    runs = json.loads(golden_digests.GOLDEN.read_text())["machines"]
    assert runs["C-avx2"]["stages"]["teacher/2"]["digest"] == "z"
    assert runs["A-avx512f"]["stages"]["teacher/2"]["digest"] == "x"


def test_a_class_behind_another_is_checked_where_it_is_current(tmp_path, monkeypatch):
    # a change recorded on B (teacher version 2, a new matrix); A has not been refreshed
    _golden(tmp_path, monkeypatch, "B-avx2")
    _now(monkeypatch, teacher="w", teacher_version=2)
    monkeypatch.setenv("HJPURSUIT_UPDATE_GOLDEN", "1")
    assert golden_digests.compare({}, {"matrix": "m4"}, complete=True) == []
    monkeypatch.delenv("HJPURSUIT_UPDATE_GOLDEN")
    monkeypatch.setattr(golden_digests, "machine_class", lambda: "A-avx512f")
    _now(monkeypatch, teacher="v", teacher_version=2)
    with pytest.warns(UserWarning, match="behind another class's on 1 stages"):
        assert golden_digests.compare({}, {"matrix": "m5"}, complete=True) == []
    _now(monkeypatch, tube="changed", teacher="v", teacher_version=2)  # current there: checked
    with pytest.warns(UserWarning):
        problems = golden_digests.compare({}, {"matrix": "m5"}, complete=True)
    assert [p.split(":")[0] for p in problems] == ["tube/1"]
    _now(monkeypatch, teacher="v", teacher_version=3)  # a version no class has recorded
    problems = golden_digests.compare({}, {"matrix": "m5"}, complete=True)
    assert problems[0].startswith("teacher/2: version bumped")
