"""studies.pipeline: content-hash keys, caching, resume after a failure, and the same results
inline, in local processes and on a local Dask cluster."""

from __future__ import annotations

import os

import pytest

from studies import pipeline
from studies.pipeline import PipelineError, Stage

RUN = "pipeline_toys:add"


def diamond(log, fail_if=None, top=1):
    c = lambda x, **kw: {"x": x, "log": str(log), **kw}  # noqa: E731
    return [
        Stage("a", RUN, c(top)),
        Stage("b/left", RUN, c(10), {"up": "a"}),
        Stage("b/right", RUN, c(100, fail_if=str(fail_if) if fail_if else None), {"up": "a"}),
        Stage("c", RUN, c(1000), {"l": "b/left", "r": "b/right"}),
    ]


def runs(log) -> int:
    return len(log.read_text().splitlines()) if log.exists() else 0


def quiet(_):
    pass


def test_keys_follow_config_and_upstream(tmp_path):
    k1 = pipeline.keys(diamond(tmp_path / "log"))
    k2 = pipeline.keys(diamond(tmp_path / "log"))
    k3 = pipeline.keys(diamond(tmp_path / "log", top=2))
    assert k1 == k2
    assert all(k3[n] != k1[n] for n in k1)  # a change upstream reaches every stage below
    k4 = pipeline.keys(list(reversed(diamond(tmp_path / "log"))))
    assert k4 == k1


def test_bad_plans_are_refused(tmp_path):
    with pytest.raises(PipelineError, match="not in the plan"):
        pipeline.keys([Stage("a", RUN, {}, {"x": "missing"})])
    with pytest.raises(PipelineError, match="cycle"):
        pipeline.keys([Stage("a", RUN, {}, {"x": "b"}), Stage("b", RUN, {}, {"x": "a"})])
    with pytest.raises(PipelineError, match="two stages"):
        pipeline.keys([Stage("a", RUN), Stage("a", RUN)])
    with pytest.raises(PipelineError, match="module:function"):
        pipeline.keys([Stage("a", "nocolon")])


def test_second_run_is_cached_and_a_failure_resumes(tmp_path):
    log, flag = tmp_path / "log", tmp_path / "fail"
    flag.touch()
    with pytest.raises(PipelineError, match="b/right"):
        pipeline.run(diamond(log, flag), tmp_path / "cache", say=quiet)
    assert runs(log) == 3  # a, b/left, b/right (failed); c never started
    flag.unlink()
    rec = pipeline.run(diamond(log, flag), tmp_path / "cache", say=quiet)
    assert runs(log) == 5  # only b/right and c ran again
    assert rec["c"]["result"]["value"] == 1000 + (10 + 1) + (100 + 1)
    pipeline.run(diamond(log, flag), tmp_path / "cache", say=quiet)
    assert runs(log) == 5  # everything cached


def test_process_jobs_share_the_cores_among_torch_and_numba_threads(tmp_path, monkeypatch):
    # a budget of 4 (numba allowed 2 in the stage processes): two jobs get 2 threads each
    monkeypatch.setenv("HJPURSUIT_THREADS", "4")
    monkeypatch.setenv("NUMBA_NUM_THREADS", "2")
    stages = [pipeline.Stage(f"t{i}", "tests.pipeline_toys:threads", {"i": i}) for i in range(2)]
    out = pipeline.run(stages, tmp_path / "c", jobs=2, say=quiet)
    for rec in out.values():
        assert rec["result"] == {"torch": 2, "numba": 2}


def test_the_thread_budget_is_hjpursuit_threads_where_set_else_the_cores(monkeypatch):
    monkeypatch.setenv("HJPURSUIT_THREADS", "6")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # OpenMP's own: not the budget
    assert pipeline.thread_budget() == 6
    for unset in ("", "0", "two"):
        monkeypatch.setenv("HJPURSUIT_THREADS", unset)
        assert pipeline.thread_budget() == (os.cpu_count() or 1)
    monkeypatch.delenv("HJPURSUIT_THREADS")
    assert pipeline.thread_budget() == (os.cpu_count() or 1)


def test_processes_and_dask_give_the_inline_results(tmp_path):
    inline = pipeline.run(diamond(tmp_path / "l1"), tmp_path / "c1", say=quiet)
    procs = pipeline.run(diamond(tmp_path / "l2"), tmp_path / "c2", jobs=2, say=quiet)
    pids = {line.split()[1] for line in (tmp_path / "l2").read_text().splitlines()}
    assert len(pids) >= 1 and str(__import__("os").getpid()) not in pids  # ran in workers
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None
    ) as cluster:
        dask = pipeline.run(
            diamond(tmp_path / "l3"),
            tmp_path / "c3",
            scheduler=cluster.scheduler_address,
            say=quiet,
        )
    dask_pids = {line.split()[1] for line in (tmp_path / "l3").read_text().splitlines()}
    assert str(__import__("os").getpid()) not in dask_pids  # ran in the cluster's worker
    for name in inline:
        assert procs[name]["result"] == inline[name]["result"] == dask[name]["result"]


@pytest.mark.parametrize("damage", ["delete", "alter", "truncate"])
def test_a_broken_output_reruns_its_stage_and_what_depends_on_it(tmp_path, damage):
    log, root = tmp_path / "log", tmp_path / "cache"
    first = pipeline.run(diamond(log), root, say=quiet)
    assert runs(log) == 4 and first["c"]["result"]["value"] == 1112
    assert set(first["b/left"]["outputs"]) == {"value.txt"}
    value = pipeline.Path(first["b/left"]["folder"]) / "value.txt"
    if damage == "delete":
        value.unlink()
    elif damage == "alter":
        value.write_text("13")
    else:
        value.write_bytes(value.read_bytes()[:1])
    said = []
    again = pipeline.run(diamond(log), root, say=said.append)
    assert runs(log) == 6  # b/left and c ran again; a and b/right were reused
    assert again["c"]["result"] == first["c"]["result"]
    why = [line for line in said if "runs again" in line]
    assert len(why) == 2 and why[0].startswith("b/left: runs again: value.txt")
    assert why[1].startswith("c: runs again: it depends on b/left")
    assert len(list((root / "b").glob(".*.broken-*"))) == 1  # kept for a look, out of the way
    third = []
    pipeline.run(diamond(log), root, say=third.append)
    assert runs(log) == 6 and all("cached" in line for line in third)


def test_a_bumped_code_version_changes_the_key_of_its_stages_and_all_below(monkeypatch):
    import tests.pipeline_toys as toys

    plan = diamond("log") + [Stage("d", "tests.pipeline_toys:threads", {}, {"up": "c"})]
    for s in plan[:4]:
        object.__setattr__(s, "run", "tests.pipeline_toys:add")
    before = pipeline.keys(plan)
    monkeypatch.setitem(toys.VERSIONS, "add", 0)
    assert pipeline.keys(plan) == before  # version 0: the keys of before versions existed
    monkeypatch.setitem(toys.VERSIONS, "threads", 1)
    bumped = pipeline.keys(plan)
    assert [n for n in before if bumped[n] != before[n]] == ["d"]
    monkeypatch.setitem(toys.VERSIONS, "add", 1)
    assert all(pipeline.keys(plan)[n] != before[n] for n in before)


def test_a_plan_refuses_two_different_stages_of_one_name():
    from studies.plan import Plan
    from studies.presets import pipeline_preset

    plan = Plan(pipeline_preset("smoke"))
    name = plan.student("random", "partial", 0)
    assert plan.student("random", "partial", 0) == name  # the same stage again: planned once
    n = len(plan.stages)
    other = plan.stages[name]
    clash = pipeline.Stage(name, other.run, {**other.config, "extra": 1}, other.needs)
    with pytest.raises(pipeline.PipelineError, match="two different stages are named"):
        plan.add(clash)
    assert len(plan.stages) == n and plan.stages[name] == other
