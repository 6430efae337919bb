"""Killed and resumed: the smoke main job killed with SIGKILL (its whole process group) at six
moments ends, once resumed, with the outputs of an uninterrupted run (the golden digests of
tests/golden/smoke.json, which tests/test_studies_matrix.py checks an uninterrupted run
against); and a Dask worker killed in the middle of a stage has it run again elsewhere."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from studies import pipeline
from studies.plan import Plan
from studies.presets import pipeline_preset
from tests import golden_digests
from tests.test_studies_matrix import cache_records

ROOT = Path(__file__).resolve().parents[1]
KILLS = 6


def started(log: Path) -> int:
    return log.read_text().count(": started") if log.exists() else 0


@pytest.mark.long
def test_the_smoke_main_job_killed_six_times_ends_as_an_uninterrupted_run(tmp_path):
    env = {**os.environ, "HJREACH_CACHE": str(tmp_path / "hjreach")}
    cmd = [sys.executable, "-m", "studies.train_vs_test_matrix", "--preset", "smoke"]
    cmd += ["--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "out")]
    rng = random.Random(0)
    kills, t0 = [], time.monotonic()
    while len(kills) < KILLS and time.monotonic() - t0 < 900:
        log = tmp_path / f"run{len(kills)}.log"
        with open(log, "w") as err:
            p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=err,
                                 start_new_session=True)  # fmt: skip
            # into a stage: after 1-3 stages of this run have started, then 0.2-3 s more
            want = rng.randint(1, 3)
            while p.poll() is None and started(log) < want:
                time.sleep(0.05)
            time.sleep(rng.uniform(0.2, 3.0))
            if p.poll() is not None:  # it finished first: start over from nothing
                shutil.rmtree(tmp_path / "cache")
                continue
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            kills.append(log.read_text().splitlines()[-1])
    assert len(kills) == KILLS, kills
    print("killed after:", *kills, sep="\n  ")
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    matrix = golden_digests.data_digest(tmp_path / "out" / "matrix.nc")
    records = cache_records(tmp_path / "cache")
    problems = golden_digests.compare(records, {"matrix": matrix})
    assert not problems, "\n".join(problems)


def _processing_counts(dask_scheduler) -> dict:
    """How many times the scheduler sent each task to a worker."""
    counts: dict = {}
    for entry in dask_scheduler.transition_log:
        if entry[2] == "processing":
            counts[str(entry[0])] = counts.get(str(entry[0]), 0) + 1
    return counts


def test_a_dask_worker_killed_in_a_stage_has_it_run_again(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    for var in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS"):  # the numbers of 1-thread jobs
        monkeypatch.setenv(var, "1")
    monkeypatch.setenv("HJREACH_CACHE", str(tmp_path / "hjreach"))
    plan = Plan(pipeline_preset("smoke"))
    victim = plan.student("random", "partial", 0)  # with the tube and its teacher
    killed = []

    def kill_when_running(client):
        key = None
        while key is None:
            for worker, keys in client.processing().items():
                if keys and started_stage[0]:
                    key = worker
            time.sleep(0.02)
        pids = client.run(os.getpid)
        os.kill(pids[key], signal.SIGKILL)
        killed.append(key)

    started_stage = [False]

    def say(line):
        if line.endswith(f"{victim}: started"):
            started_stage[0] = True

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:  # fmt: skip
        watcher = threading.Thread(target=kill_when_running, args=(client,), daemon=True)
        watcher.start()
        records = pipeline.run(
            plan.all(), tmp_path / "cache", jobs=2, scheduler=cluster.scheduler_address, say=say
        )
        watcher.join(timeout=60)
        ran = client.run_on_scheduler(_processing_counts)
    assert killed and victim in records
    assert max(ran.values()) == 2 and sorted(ran.values()).count(2) == 1, ran  # the victim
    problems = golden_digests.compare(cache_records(tmp_path / "cache"))
    assert not problems, "\n".join(problems)
