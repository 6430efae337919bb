"""Adaptation of a trained student to a new (out-of-distribution) evader (SPEC C5).

    python -m learning.finetune --student runs/student-random/checkpoint.pt --evader dubins \
        --preset quick --out runs/finetune-random-dubins [--supervision auto] [--device cuda]

The student plays the new evader in its own mode (partial: Kalman filter under the limited
field of view) and is supervised on every step of its own rollouts, as in DAgger with beta = 0:

- latent supervision (students of a lookahead teacher): MSE(z_hat, z*) with z* = E*(future)
  the teacher's encoder on the new evader's privileged future (exact for a scripted evader).
  Only the encoder (the LSTM and the latent head) is trained; the policy MLP is frozen.
- action supervision (students of latent-free teachers, e.g. the HJI game pursuer): MSE of the
  action against the teacher's, all parameters trained (the paper's paradigm for pi_game).

The observation normaliser is frozen: it belongs to the policy as much as to the encoder.
Row 0 of the history is the un-adapted student, so a curve starts at its capture frequency.
Segments, checkpoints and resume: learning.training.loop; <out>/checkpoint.pt is a student
checkpoint (its config names the new evader): agents.make("student", checkpoint=...) plays it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import torch

from core.checks import ConfigError, check_choice, check_int, check_number
from evaders.registry import check_evader
from learning.agents.networks import Student
from learning.cli import training_cli
from learning.training import loop, presets
from learning.training.student import (
    GAME_TEACHER,
    DaggerRun,
    StudentConfig,
    dagger_losses,
    load_student,
)

SUPERVISIONS = ("auto", "latent", "action")


@dataclass(frozen=True)
class FinetuneConfig(presets.RunConfig):
    PRESETS = presets.FINETUNE
    WORLD_FROM = "student"
    NESTED = {}

    student: str = ""  # a student checkpoint path
    evader: str = "dubins"
    num_envs: int = 256
    chunk_steps: int = 20  # steps per rollout and per truncated-BPTT window
    lr: float = 1e-3
    supervision: str = "auto"  # auto: latent if the student's teacher has one, else action
    max_grad_norm: float = 1.0
    checkpoint_every: int = 50
    evader_params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        c = "FinetuneConfig"
        if not self.student:
            raise ConfigError(f"{c}.student is required (a student checkpoint path)")
        check_evader(c, self.evader)
        self.check_run()
        check_int(c, "chunk_steps", self.chunk_steps, 1)
        check_number(c, "lr", self.lr, 0.0, 1.0, lo_open=True)
        check_choice(c, "supervision", self.supervision, SUPERVISIONS)
        check_number(c, "max_grad_norm", self.max_grad_norm, 0.0, 1e6, lo_open=True)
        # the student (and through it its teacher) is checked now, before any training
        _, scfg = load_student(self.student, f"{c}.student")
        if self.supervision == "latent" and not teacher_has_latent(scfg):
            raise ConfigError(
                f"{c}.supervision = 'latent' but the student's teacher ({scfg.teacher}) has no "
                "latent; use 'action' or 'auto'"
            )

    @property
    def mode(self) -> str:
        """The resolved supervision, 'latent' or 'action'."""
        if self.supervision != "auto":
            return self.supervision
        return "latent" if teacher_has_latent(load_student(self.student)[1]) else "action"

    def student_config(self) -> StudentConfig:
        """The student's config against the new evader, on this run's device."""
        scfg = load_student(self.student)[1]
        return dataclasses.replace(
            scfg, evader=self.evader, evader_params=dict(self.evader_params), device=self.device
        )


def teacher_has_latent(scfg: StudentConfig) -> bool:
    return scfg.teacher != GAME_TEACHER and scfg.teacher_config.arch == "lookahead"


def encoder_parameters(student: Student) -> list[torch.nn.Parameter]:
    """The encoder E of the student: its LSTM and the latent head (not the policy MLP)."""
    return [*student.lstm.parameters(), *student.latent_head.parameters()]


class FinetuneRun(DaggerRun):
    """DaggerRun with beta = 0, the observation normaliser frozen, a fixed lr and one loss:
    the latent's or the action's. Row 0 is the un-adapted student."""

    identity = "finetune"  # the checkpoint's config is the student's (a student checkpoint)
    update_norm = False  # the normaliser belongs to the frozen policy as much as to the encoder
    metrics = ("eval_capture_rate", "eval_mean_ttc", "capture_rate", "loss")

    def __init__(self, cfg: FinetuneConfig, student: Student, scfg: StudentConfig, mode: str):
        params = encoder_parameters(student) if mode == "latent" else list(student.parameters())
        for p in student.parameters():
            p.requires_grad_(False)
        for p in params:
            p.requires_grad_(True)
        super().__init__(cfg, student, scfg, params, cfg.lr)
        self.mode = mode
        self.data_dt = scfg.world(0, 1).dt
        self.label = f"{Path(cfg.student).parent.name} ({mode}) vs {cfg.evader}"
        self.desc = f"finetune {student.mode} ({mode}) vs {cfg.evader}"

    def checkpoint_config(self) -> dict:
        return self.scfg.to_dict()

    def first_row(self) -> dict:
        row = {"iteration": 0, "env_steps": 0, "data_minutes": 0.0, "wall_s": 0.0}
        row["loss"] = math.nan
        if self.cfg.eval_every:
            row.update(self.evaluate())
        return row

    def iteration(self, it: int) -> dict:
        chunk = self.roll.chunk(self.cfg.chunk_steps)
        action_loss, latent_loss = dagger_losses(self.student, chunk)
        loss = latent_loss if self.mode == "latent" else action_loss
        self.step(loss, self.cfg.max_grad_norm)
        self.loss = loss.item()
        return {
            "loss": self.loss,
            "action_loss": action_loss.item(),
            "latent_loss": latent_loss.item(),
            **self.roll.stats.row(),
        }


def finetune(cfg: FinetuneConfig, out: str | Path, **run) -> dict:
    """Finetune (or resume) and return {'student', 'history', 'checkpoint'}; run: the options
    of learning.training.loop.run (progress, resume, stop_after)."""
    student, _ = load_student(cfg.student, "FinetuneConfig.student")
    student = student.to(torch.device(cfg.device)).train()
    algo = FinetuneRun(cfg, student, cfg.student_config(), cfg.mode)
    return loop.run(algo, out, **run)


def before_after(history: list[dict]) -> list[str]:
    """The un-adapted student's evaluation and the last one, as two JSON lines."""
    first, last = history[0], history[-1]
    keep = ("iteration", "data_minutes", "wall_s", "eval_capture_rate", "eval_mean_ttc")
    return [
        json.dumps({"before": {k: first[k] for k in keep if k in first}}),
        json.dumps({"after": {k: last[k] for k in keep if k in last}}),
    ]


#: the CLI: its options are the config fields it names
main = training_cli(
    "python -m learning.finetune",
    __doc__,
    FinetuneConfig,
    finetune,
    ("student", "evader", "supervision", "lr", "chunk_steps"),
    required=("student",),
    report=before_after,
)


if __name__ == "__main__":
    raise SystemExit(main())
