"""The one training loop every algorithm runs on (teacher PPO, direct PPO, MARL, DAgger,
finetuning): segments, resume, checkpoints, curves, stop rules and greedy evaluation.

Determinism and resume: a run is cut into segments of `checkpoint_every` iterations. Each
segment builds its world and its random generators afresh from (seed, segment index), and a
checkpoint is written at the end of every segment. A killed run therefore resumes at a segment
boundary with exactly the state an uninterrupted run has there, and ends with the same weights.
(The price: episodes running at a boundary are cut, once per segment.)

An algorithm is a `Training`: what its checkpoint holds, how a segment starts, one iteration
(returning the numbers of its curve row) and its greedy evaluation. `run` does the rest:

    rows: iteration, env_steps, [data_minutes], wall_s, <the iteration's numbers>, [eval_...]

A run stops after `iterations`, once `max_minutes` of wall-clock have passed, or once its greedy
probe has plateaued (stop_patience > 0: learning.training.stopping; its rows then carry
eval_score and plateau); the last row is then evaluated (eval_every > 0), the last checkpoint
is marked final, and re-running returns it untouched.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

import evaders as evaders_pkg
from core import checkpoints
from core.checks import ConfigError
from evaders.base import Evader
from learning.training import curves
from learning.training.stopping import Plateau, score
from learning.world.episodes import capture_stats, initial_conditions, run_episodes


def segment_seed(seed: int, segment: int) -> int:
    return int(np.random.SeedSequence([seed, segment]).generate_state(1)[0])


class EpisodeStats:
    """The episodes that end during a rollout and how many were captures. The first episode of
    each env after a segment's reset runs on a staggered clock (cut short); only episodes begun
    by an ordinary reset are counted. With returns=True it also sums each episode's reward."""

    def __init__(self, n: int, device, returns: bool = False):
        self.whole = torch.zeros(n, dtype=torch.bool, device=device)
        self.ep_ret = torch.zeros(n, device=device) if returns else None
        self.begin()

    def begin(self) -> None:
        self.ended, self.caught, self.returns = 0, 0, []

    def step(self, done: Tensor, captured: Tensor, reward: Tensor | None = None) -> None:
        if self.ep_ret is not None:
            self.ep_ret += reward
        if done.any():
            counted = done & self.whole
            self.ended += int(counted.sum())
            self.caught += int((captured & counted).sum())
            if self.ep_ret is not None:
                self.returns.append(self.ep_ret[counted].clone())
                self.ep_ret[done] = 0.0
            self.whole |= done

    def row(self) -> dict:
        row = {}
        if self.ep_ret is not None:
            row["reward"] = float(torch.cat(self.returns).mean()) if self.ended else math.nan
        row["capture_rate"] = self.caught / self.ended if self.ended else math.nan
        row["episodes"] = self.ended
        return row


def greedy_episodes(pursuer, cfg, module: torch.nn.Module, n_ics: int, evader=None) -> dict:
    """run_episodes of a greedy pursuer on the fixed evaluation ICs (seed 0: the same ICs and
    random streams as learning.eval) in the world and sensing of a training config, with
    `module` in eval mode meanwhile. evader: an Evader, a registry name (made with
    cfg.evader_params) or None (cfg.evader)."""
    if not isinstance(evader, Evader):
        evader = evaders_pkg.make(evader or cfg.evader, **cfg.evader_params)
    world = cfg.world(0, n_ics)  # run_episodes starts every episode on a common clock
    ics = initial_conditions(n_ics, 0, world)
    was = module.training
    module.eval()
    try:
        return run_episodes(pursuer, evader, ics, world, cfg.sensing())
    finally:
        module.train(was)


def greedy_eval(pursuer, cfg, module: torch.nn.Module, n_ics: int, evader=None) -> dict:
    """The row numbers of greedy_episodes: eval_capture_rate and eval_mean_ttc."""
    cap, ttc = capture_stats(greedy_episodes(pursuer, cfg, module, n_ics, evader))
    return {"eval_capture_rate": cap, "eval_mean_ttc": ttc}


class Training(ABC):
    """One algorithm on the loop. `cfg` has the run fields: seed, iterations,
    checkpoint_every, eval_every, max_minutes and to_dict()."""

    kind: str  # the checkpoint's kind
    label: str  # the curve's label
    desc: str  # the progress bar's
    metrics: tuple[str, ...]  # curves.png rows
    samples: int  # env steps per iteration
    data_dt: float | None = None  # set: rows also give data_minutes (simulated experience)
    # the checkpoint field that identifies the run ("config"; finetuning keeps the student's
    # config there, so that its checkpoint is a student checkpoint, and its own elsewhere)
    identity = "config"
    # fields an older version of the config held, with the value that means what the config
    # means now: a checkpoint that holds them at that value resumes (other values do not)
    retired: dict = {}

    def __init__(self, cfg):
        self.cfg = cfg

    def checkpoint_config(self) -> dict:
        return self.cfg.to_dict()

    def horizon_s(self) -> float:
        """The episode horizon [s] the probe's score counts a miss at (the stopping rule)."""
        return self.cfg.world(0, 1).horizon_s

    @abstractmethod
    def state(self) -> dict:
        """What a checkpoint holds besides the config, iteration, history and final flag."""

    @abstractmethod
    def load_state(self, ck: dict) -> None: ...

    @abstractmethod
    def segment(self, seed: int) -> None:
        """Build the world and generators of a segment from its seed."""

    @abstractmethod
    def iteration(self, it: int) -> dict:
        """One iteration (0-based) -> its numbers for the curve row."""

    @abstractmethod
    def evaluate(self) -> dict:
        """Greedy evaluation numbers (eval_capture_rate, ...) added to a row."""

    @abstractmethod
    def result(self, complete: bool) -> dict:
        """What the run returns besides history and checkpoint."""

    def first_row(self) -> dict | None:
        """A row 0 before any training (None: none)."""
        return None

    def postfix(self, row: dict) -> dict:
        return {"capture": f"{row.get('eval_capture_rate', row['capture_rate']):.3f}"}

    def saving(self, iteration: int) -> None:  # noqa: B027 - most algorithms write nothing more
        """Called before each checkpoint, to write what else the run leaves in `out` (before,
        so that a kill between the two leaves a checkpoint that rewrites it on resume)."""


def run(algo: Training, out: str | Path, *, progress: bool = True, resume: bool = True,
        stop_after: int | None = None) -> dict:  # fmt: skip
    """Train (or resume) -> {**algo.result(...), 'history', 'checkpoint'}.

    stop_after: return after this many iterations of *this* call without a final checkpoint,
    as a kill would (for resume tests)."""
    cfg, out = algo.cfg, Path(out)
    ck_path = out / "checkpoint.pt"
    history: list[dict] = []
    start, wall0 = 0, 0.0
    if resume and ck_path.exists():
        ck = checkpoints.load(ck_path, algo.kind, "checkpoint")
        _check_identity(algo, ck, ck_path)
        algo.load_state(ck)
        start, history = int(ck["iteration"]), list(ck["history"])
        wall0 = history[-1]["wall_s"] if history else 0.0
        if ck.get("final"):
            return {**algo.result(True), "history": history, "checkpoint": ck_path}

    t0 = time.perf_counter() - wall0
    if start == 0:
        first = algo.first_row()
        if first is not None:
            history = [first]
            t0 = time.perf_counter()  # row 0's evaluation is not training time
    bar = curves.progress(cfg.iterations, start, algo.desc, progress)
    rule = Plateau(cfg.stop_patience, cfg.stop_tolerance)
    horizon = algo.horizon_s() if rule.patience else math.nan
    done_here = 0
    for it in range(start, cfg.iterations):
        if it % cfg.checkpoint_every == 0 or done_here == 0:
            algo.segment(segment_seed(cfg.seed, it // cfg.checkpoint_every))
        numbers = algo.iteration(it)
        row = {"iteration": it + 1, "env_steps": (it + 1) * algo.samples}
        if algo.data_dt is not None:
            row["data_minutes"] = row["env_steps"] * algo.data_dt / 60
        row["wall_s"] = time.perf_counter() - t0
        row.update(numbers)
        final = it + 1 == cfg.iterations or (
            cfg.max_minutes > 0 and row["wall_s"] >= 60 * cfg.max_minutes
        )
        if cfg.eval_every and ((it + 1) % cfg.eval_every == 0 or final):
            row.update(algo.evaluate())
            if rule.patience:
                row["eval_score"] = score(row, horizon)
                row["plateau"] = rule.since([*history, row], horizon)
                final = final or row["plateau"] >= rule.patience
        history.append(row)
        bar.update(1)
        bar.set_postfix(**algo.postfix(row))
        done_here += 1
        if stop_after is not None and done_here >= stop_after and not final:
            bar.close()
            return {**algo.result(False), "history": history, "checkpoint": None}
        if (it + 1) % cfg.checkpoint_every == 0 or final:
            _save(algo, ck_path, it + 1, history, final)
            curves.write_csv(history, out / "curves.csv")
        if final:
            break
    bar.close()
    curves.write_csv(history, out / "curves.csv")
    curves.plot_run(history, out / "curves.png", algo.metrics, algo.label)
    return {**algo.result(True), "history": history, "checkpoint": ck_path}


def _check_identity(algo: Training, ck: dict, ck_path: Path) -> None:
    mine = algo.cfg.to_dict()
    if algo.identity == "config":
        theirs, what = ck["config"], "config"
    else:
        theirs, what = json.loads(ck.get(algo.identity) or "{}"), f"{algo.identity} config"
    theirs = checkpoints.relocate(theirs, ck_path)  # a moved studies cache resumes too
    theirs = {k: v for k, v in theirs.items() if algo.retired.get(k, ...) != v}
    # a field added since the checkpoint was made means there what its default means
    theirs = {**{k: mine[k] for k in _at_default(algo.cfg) if k not in theirs}, **theirs}
    if theirs != mine:
        diff = [k for k in {**theirs, **mine} if theirs.get(k, ...) != mine.get(k, ...)]
        raise ConfigError(
            f"{ck_path} was made by a different {what} (fields: {', '.join(diff)}); "
            "use another --out or remove it"
        )


def _at_default(cfg) -> list[str]:
    """The fields of a config dataclass that hold their default value."""
    out = []
    for f in dataclasses.fields(cfg):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            continue
        if getattr(cfg, f.name) == default:
            out.append(f.name)
    return out


def _save(algo: Training, path: Path, iteration: int, history: list, final: bool) -> None:
    algo.saving(iteration)
    extra = {}
    if algo.identity != "config":
        extra[algo.identity] = json.dumps(algo.cfg.to_dict())
    checkpoints.save(
        path,
        algo.kind,
        algo.checkpoint_config(),
        **algo.state(),
        iteration=iteration,
        history=history,
        final=final,
        **extra,
    )
