"""A study as a graph of stages, each cached by the hash of its config, run in parallel.

    stages = [Stage("tube", "studies.stages:tube", {...}),
              Stage("teacher/random/s0", "studies.stages:teacher", {...}, needs={"tube": "tube"})]
    results = run(stages, root="cache/studies", jobs=2)          # local processes
    results = run(stages, root=..., scheduler="tcp://host:8786")  # a Dask cluster

A stage is a function ``f(config, out, inputs) -> dict`` named as "module:function": `config` is
JSON data, `out` the stage's own folder, `inputs` maps each name in `needs` to the folder of the
stage it names. Its key hashes the function name, the config, the version of the code it runs
(code_version) and the keys of what it needs, so a change anywhere upstream gives new keys
downstream and nothing stale is reused. The folder is
<root>/<kind>/<key> (kind: the name up to the first "/"); `stage.json` is written there, atomically,
only when the function has returned, with a content hash of every file the stage wrote. A stage
whose record is there and whose files still hash as recorded is done and is skipped on the next
run; a stage killed half-way runs again (the training stages resume from their own checkpoints
in the same folder); a stage whose files went missing or changed is moved aside (to
<root>/<kind>/.<key>.broken-<time>) and runs again from scratch, with its dependents, and one
line says why.

Stages whose needs are done run at once, through any concurrent.futures-style executor: in this
process (jobs=1), in local processes (jobs > 1), each job with its share of the cores, cores //
jobs torch and numba threads (cores: $HJPURSUIT_THREADS where set, the run's whole thread
budget, else the machine's), or on a Dask distributed cluster (scheduler=ADDRESS; its workers
must see the same file system, and set their own threads, e.g. NUMBA_NUM_THREADS and torch's).
At most `jobs` stages run at once (also on a Dask cluster), the longest chains of
stages first. One progress line per stage goes to stderr.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import importlib
import json
import multiprocessing
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from core.atomic import write_text

FORMAT = "hjpursuit.stage/1"


class PipelineError(RuntimeError):
    pass


@dataclass(frozen=True)
class Stage:
    name: str  # unique within a plan; "kind/..." (the kind names the cache folder)
    run: str  # "module:function"
    config: Mapping = field(default_factory=dict)
    needs: Mapping[str, str] = field(default_factory=dict)  # input name -> stage name

    @property
    def kind(self) -> str:
        return self.name.split("/", 1)[0]


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def keys(stages: Iterable[Stage]) -> dict[str, str]:
    """The cache key of every stage (stages may come in any order)."""
    by_name = _check(stages)
    out: dict[str, str] = {}

    def key(name: str, trail: tuple[str, ...] = ()) -> str:
        if name in out:
            return out[name]
        if name in trail:
            raise PipelineError(f"stages form a cycle: {' -> '.join((*trail, name))}")
        s = by_name[name]
        needs = {k: key(v, (*trail, name)) for k, v in sorted(s.needs.items())}
        item = {"run": s.run, "config": s.config, "needs": needs}
        if version := code_version(s.run):
            item["version"] = version
        blob = _canonical(item)
        out[name] = hashlib.sha256(blob.encode()).hexdigest()[:16]
        return out[name]

    for name in by_name:
        key(name)
    return out


def code_version(run: str) -> int:
    """The version of the code a stage runs: VERSIONS[function] of its module (0 if none),
    part of its key once above 0, so a change that moves a stage's numbers, with its version
    bumped, reruns it and all that depends on it."""
    module, _, name = run.partition(":")
    return int(getattr(importlib.import_module(module), "VERSIONS", {}).get(name, 0))


def _check(stages: Iterable[Stage]) -> dict[str, Stage]:
    by_name: dict[str, Stage] = {}
    for s in stages:
        if s.name in by_name:
            raise PipelineError(f"two stages are named {s.name!r}")
        if ":" not in s.run:
            raise PipelineError(f"stage {s.name!r}: run = {s.run!r} is not 'module:function'")
        by_name[s.name] = s
    for s in by_name.values():
        for need in s.needs.values():
            if need not in by_name:
                raise PipelineError(f"stage {s.name!r} needs {need!r}, which is not in the plan")
    return by_name


def _descendants(by_name: dict[str, Stage]) -> dict[str, set[str]]:
    """Every stage that depends on each stage, directly or not."""
    users: dict[str, set[str]] = {n: set() for n in by_name}
    for s in by_name.values():
        for need in s.needs.values():
            users[need].add(s.name)
    memo: dict[str, set[str]] = {}

    def below(n: str) -> set[str]:
        if n not in memo:
            memo[n] = set(users[n]).union(*(below(u) for u in users[n]))
        return memo[n]

    return {n: below(n) for n in by_name}


def folder(root: str | os.PathLike, stage: Stage, key: str) -> Path:
    return Path(root) / stage.kind / key


def read_record(path: Path) -> dict | None:
    """The stage.json of a finished stage, or None (absent, or not a stage record)."""
    try:
        rec = json.loads((path / "stage.json").read_text())
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and rec.get("format") == FORMAT else None


def file_hash(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def output_hashes(path: Path) -> dict[str, str]:
    """{relative path: sha256} of the files a stage left in its folder (not its record, nor
    hidden temporaries)."""
    return {
        str(f.relative_to(path)): file_hash(f)
        for f in sorted(path.rglob("*"))
        if f.is_file() and f.name != "stage.json" and not f.name.startswith(".")
    }


def broken(path: Path, record: dict) -> str | None:
    """Why a finished stage's outputs cannot be reused (None: they hash as recorded). A record
    from before output hashes were kept is trusted."""
    for name, digest in record.get("outputs", {}).items():
        f = path / name
        if not f.is_file():
            return f"{name} is missing"
        if file_hash(f) != digest:
            return f"{name} changed since the stage wrote it"
    return None


def move_aside(path: Path) -> Path:
    stamp = f"{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}-{time.monotonic_ns() % 10**6}"
    aside = path.with_name(f".{path.name}.broken-{stamp}")
    os.replace(path, aside)
    return aside


def _numba_threads(n: int) -> None:
    """Numba's OpenMP workers spin between parallel calls (which keeps hjreach.fused fast in a
    lone process), so jobs sharing the cores must each keep to their share: with two jobs of
    two threads on two cores a game-evader world step is 2.5x slower than with one each."""
    try:
        import numba
    except ImportError:
        return
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


def execute(run: str, config: dict, out: str, inputs: dict, threads: int) -> dict:
    """Run one stage in this process and write its record; returns the record.

    Module-level so that process pools and Dask can ship it by reference."""
    if threads > 0:
        import torch

        torch.set_num_threads(threads)
        _numba_threads(threads)
    module, _, name = run.partition(":")
    fn: Callable = getattr(importlib.import_module(module), name)
    path = Path(out)
    path.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result = fn(config, path, {k: Path(v) for k, v in inputs.items()})
    record = {
        "format": FORMAT,
        "run": run,
        "config": config,
        "inputs": inputs,
        "result": result if result is not None else {},
        "outputs": output_hashes(path),
        "wall_s": time.perf_counter() - t0,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    write_text(path / "stage.json", json.dumps(record, indent=2, default=str) + "\n")
    return record


def thread_budget() -> int:
    """The threads a run may use in all: $HJPURSUIT_THREADS where it is a positive integer (the
    test suite's 1 per worker; a variable of this project's, so that an OMP_NUM_THREADS set for
    other reasons changes nothing here), else the machine's logical cores."""
    try:
        n = int(os.environ.get("HJPURSUIT_THREADS", ""))
    except ValueError:
        n = 0
    return n if n > 0 else os.cpu_count() or 1


class _Inline(cf.Executor):
    """Runs each job at submit time, in this process (jobs = 1: plain tracebacks, no spawn)."""

    def submit(self, fn, /, *args, **kwargs):
        f: cf.Future = cf.Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as e:  # noqa: BLE001 - handed to the caller through the future
            f.set_exception(e)
        return f


class executor:
    """Context manager giving the executor for (jobs, scheduler) and the torch threads per job."""

    def __init__(self, jobs: int = 1, scheduler: str | None = None):
        if jobs < 1:
            raise PipelineError(f"jobs = {jobs} must be >= 1")
        self.jobs, self.scheduler = jobs, scheduler
        self._client = None

    def __enter__(self) -> tuple[cf.Executor, int]:
        if self.scheduler:
            try:
                from distributed import Client
            except ImportError:
                raise PipelineError(
                    "--scheduler needs Dask distributed: pip install 'hjpursuit[dask]'"
                ) from None
            try:
                self._client = Client(self.scheduler, timeout="20s")
            except OSError as e:
                raise PipelineError(
                    f"cannot reach the Dask scheduler {self.scheduler}: {e}"
                ) from None
            self._pool = self._client.get_executor(pure=False)
            return self._pool, 0  # the cluster's workers decide their own threads
        threads = max(1, thread_budget() // self.jobs)
        if self.jobs == 1:
            self._pool = _Inline()
        else:
            ctx = multiprocessing.get_context("spawn")  # torch and JAX do not survive fork
            self._pool = cf.ProcessPoolExecutor(self.jobs, mp_context=ctx)
        return self._pool, threads

    def __exit__(self, *exc) -> None:
        if self._client is not None:
            self._pool.shutdown(wait=True)
            self._client.close()
        else:
            self._pool.shutdown(wait=True, cancel_futures=True)


def _say(text: str) -> None:
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


class StartedCounter:
    """A `say` for run: forwards the progress lines to stderr and counts the stages started
    (not cached)."""

    def __init__(self):
        self.started = 0

    def __call__(self, text: str) -> None:
        if text.endswith(": started"):
            self.started += 1
        _say(text)


def run(
    stages: Iterable[Stage],
    root: str | os.PathLike,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    say: Callable[[str], None] = _say,
) -> dict[str, dict]:
    """Run what is not cached yet; returns {stage name: its record (with 'folder' added)}."""
    stages = list(stages)
    by_name = _check(stages)
    key_of = keys(stages)
    root = Path(root).absolute()
    dirs = {n: folder(root, s, key_of[n]) for n, s in by_name.items()}
    records: dict[str, dict] = {}
    total = len(stages)
    redo: dict[str, str] = {}  # stage -> why its finished outputs cannot be reused
    for n in by_name:
        rec = read_record(dirs[n])
        why = None if rec is None else broken(dirs[n], rec)
        if why is not None:
            redo[n] = why
        elif rec is not None:
            records[n] = rec
    # what was computed from a stage that runs again (broken, or its record gone while what
    # depends on it stayed) is redone too
    below = _descendants(by_name)
    upstream: dict[str, list[str]] = {}
    for r in sorted(set(redo) | {n for n in by_name if n not in records}):
        for n in below[r]:
            if n in records or n in redo:
                upstream.setdefault(n, []).append(r)
    for n, ups in upstream.items():
        redo.setdefault(n, f"it depends on {', '.join(ups)}")
    for n, why in redo.items():
        records.pop(n, None)
        if dirs[n].exists():
            aside = move_aside(dirs[n])
            say(f"{n}: runs again: {why} (old folder kept as {aside.name})")
    for i, n in enumerate(records, 1):
        say(f"[{i}/{total}] {n}: cached ({dirs[n]})")

    pending = [n for n in by_name if n not in records]
    pending.sort(key=lambda n: -len(below[n]))  # the longest chains first, so they finish soonest
    running: dict[cf.Future, str] = {}
    started: dict[str, float] = {}
    failed: list[str] = []
    with executor(jobs, scheduler) as (pool, threads):
        while pending or running:
            ready = [n for n in pending if all(d in records for d in by_name[n].needs.values())]
            for n in ready if not failed else []:
                if len(running) >= jobs:
                    break  # submit no more than can run, so "started" means started
                s = by_name[n]
                inputs = {k: str(dirs[v]) for k, v in s.needs.items()}
                say(f"[{len(records)}/{total}] {n}: started")
                started[n] = time.perf_counter()
                fut = pool.submit(execute, s.run, dict(s.config), str(dirs[n]), inputs, threads)
                running[fut] = n
                pending.remove(n)
            if not running:
                break
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                n = running.pop(fut)
                try:
                    records[n] = fut.result()
                except Exception as e:  # noqa: BLE001 - reported by stage name below
                    failed.append(n)
                    say(f"{n}: FAILED: {type(e).__name__}: {e}")
                    if jobs == 1 and not scheduler:
                        say("".join(traceback.format_exception(e)).rstrip())
                    continue
                took = time.perf_counter() - started[n]
                say(f"[{len(records)}/{total}] {n}: done in {took:.1f} s")
    if failed:
        raise PipelineError(
            f"{len(failed)} stage(s) failed: {', '.join(failed)}; finished stages are kept, "
            "so running again resumes"
        )
    for n, rec in records.items():
        rec["folder"] = str(dirs[n])
    return records
