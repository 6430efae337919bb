"""The DAgger student: a recurrent policy distilled from a teacher, on true state ("full") or on
the Kalman filter's mean and covariance under a limited field of view ("partial").

    python -m learning.student --preset quick --teacher runs/teacher-random/checkpoint.pt \
        --mode partial --seed 0 --out runs/student-random [--evader dubins] [--device cuda]
    python -m learning.student --teacher game --mode partial --out runs/student-game

The student's LSTM reads, every step, its observation and the action it took last, and keeps
its state over the whole episode: by default it is zeroed only where an episode starts, never
every rollout; memory_reset = k zeroes it every k steps as well, as the release does (k = 10).
Each iteration rolls the world forward `chunk_steps` steps (the executed action is the
teacher's with probability beta, else the student's), then takes one truncated-BPTT step over
the chunk from the LSTM state the chunk began with. Loss: MSE(z_hat, z*) + MSE(a, a_teacher)
with z* = E*(future) of a lookahead teacher; action only for teachers without a latent
(reactive, the HJI game pursuer).
Segments, checkpoints and resume: learning.training.loop. The trained student plays as
`agents.make("student", checkpoint=...)`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import Tensor

from core import checkpoints
from core.checks import ConfigError, check_choice, check_int, check_number
from core.registry import imports_allowed
from evaders.registry import check_evader
from learning.agents.game import GamePursuer
from learning.agents.learned import StudentPursuer, TeacherPursuer, student_net
from learning.agents.networks import Student, StudentNetConfig
from learning.cli import training_cli
from learning.training import loop, presets
from learning.training.teacher import load_teacher
from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.episodes import capture_stats
from learning.world.features import ActionScale
from learning.world.sensing import SensingConfig

GAME_TEACHER = "game"  # the HJI game pursuer (learning.agents.game), instead of a checkpoint


@dataclass(frozen=True)
class StudentConfig(presets.RunConfig):
    PRESETS = presets.STUDENT
    NESTED = {"net": StudentNetConfig}

    teacher: str = GAME_TEACHER  # a teacher checkpoint path, or "game"
    mode: str = "partial"  # "full": true relative state; "partial": KF estimate, limited FOV
    evader: str = ""  # "": the teacher's evader ("game" for the game teacher)
    num_envs: int = 256
    iterations: int = 1500
    chunk_steps: int = 20  # steps per rollout and per truncated-BPTT window
    memory_reset: int = 0  # zero the LSTM state every this many steps (release: 10); 0: never
    lr: float = 5e-3
    lr_milestones: tuple[float, float] = (0.4, 0.8)  # fractions of the run
    lr_decay: float = 0.2
    beta_start: float = 0.0  # probability the teacher's action is executed
    beta_end: float = 0.0
    beta_decay: float = 0.0  # fraction of the run over which beta goes linearly start -> end
    latent_coef: float = 1.0
    # the forward the loss differentiates: "replay", the chunk replayed from its first LSTM
    # state once rolled (every step normalised with the statistics of the chunk's end), or
    # "rollout", the rollout's own forward kept with its graph (each step normalised with the
    # statistics it acted on): the same truncated BPTT without the second forward (a quick
    # partial student vs random: 28 % less time, results/benchmarks/pipeline.md for a job)
    loss_forward: str = "replay"
    max_grad_norm: float = 1.0
    fov: float = 1.54  # [rad] the camera of the partial mode
    checkpoint_every: int = 100
    eval_every: int = 100
    evader_params: dict = field(default_factory=dict)
    teacher_params: dict = field(default_factory=dict)  # the game teacher's solve parameters
    net: StudentNetConfig = field(default_factory=StudentNetConfig)

    def __post_init__(self) -> None:
        c = "StudentConfig"
        check_choice(c, "mode", self.mode, ("full", "partial"))
        check_choice(c, "loss_forward", self.loss_forward, ("replay", "rollout"))
        self.check_run()
        check_int(c, "chunk_steps", self.chunk_steps, 1)
        check_int(c, "memory_reset", self.memory_reset, 0)
        check_number(c, "lr", self.lr, 0.0, 1.0, lo_open=True)
        for i, m in enumerate(self.lr_milestones):
            check_number(c, f"lr_milestones[{i}]", m, 0.0, 1.0)
        object.__setattr__(self, "lr_milestones", tuple(self.lr_milestones))
        check_number(c, "lr_decay", self.lr_decay, 0.0, 1.0, lo_open=True)
        check_number(c, "beta_start", self.beta_start, 0.0, 1.0)
        check_number(c, "beta_end", self.beta_end, 0.0, 1.0)
        check_number(c, "beta_decay", self.beta_decay, 0.0, 1.0)
        check_number(c, "latent_coef", self.latent_coef, 0.0, 1e6)
        check_number(c, "max_grad_norm", self.max_grad_norm, 0.0, 1e6, lo_open=True)
        check_number(c, "fov", self.fov, 0.0, 2 * math.pi, lo_open=True)
        # the teacher is checked now, so a bad pointer fails before any training
        if self.teacher == GAME_TEACHER:
            tcfg = None
            default_evader = "game"
        else:
            _, tcfg = load_teacher(self.teacher, f"{c}.teacher")
            if tcfg.arch == "lookback":
                raise ConfigError(
                    f"{c}.teacher = {self.teacher!r} is a lookback (recurrent, latent-free) "
                    "teacher; distil from a lookahead, reactive or the 'game' teacher"
                )
            if tcfg.arch == "lookahead" and tcfg.net.latent_dim != self.net.latent_dim:
                raise ConfigError(
                    f"{c}.net.latent_dim = {self.net.latent_dim} does not match the teacher's "
                    f"latent_dim = {tcfg.net.latent_dim} ({self.teacher})"
                )
            default_evader = tcfg.evader
            if not self.evader and ":" in default_evader and imports_allowed():
                raise ConfigError(
                    f"{c}.evader: the teacher was trained against {default_evader!r}, a module "
                    "its checkpoint names; name it yourself (evader / --evader) to import it"
                )
        object.__setattr__(self, "evader", check_evader(c, self.evader or default_evader))

    @property
    def teacher_config(self):
        return None if self.teacher == GAME_TEACHER else load_teacher(self.teacher)[1]

    def sensing(self) -> SensingConfig | None:
        return self.make_camera(self.fov) if self.mode == "partial" else None

    def world(self, seed: int, num_envs: int | None = None) -> WorldConfig:
        """The teacher's world (its future, lag and variant), then the student's own variant."""
        t = self.teacher_config
        base = dict(
            num_envs=num_envs or self.num_envs,
            future_steps=t.future_steps if t else 0,  # the game teacher reads no future
            lag_tau=t.lag_tau if t else 0.0,
            stagger_start=True,
            seed=seed,
            device=self.device,
        )
        return self.make_world(**{**base, **(t.world_overrides if t else {})})

    def beta(self, it: int) -> float:
        span = self.beta_decay * self.iterations
        frac = 1.0 if span <= 0 else min(1.0, it / span)
        return self.beta_start + (self.beta_end - self.beta_start) * frac

    def lr_at(self, it: int) -> float:
        passed = sum(it >= m * self.iterations for m in self.lr_milestones)
        return self.lr * self.lr_decay**passed


class TeacherLabels:
    """The teacher's action (in [-1, 1]^2) and latent (or None) for the world's observation."""

    def __init__(self, cfg: StudentConfig):
        if cfg.teacher == GAME_TEACHER:
            self.pursuer = GamePursuer(progress=False, **cfg.teacher_params)
        else:
            policy, _ = load_teacher(cfg.teacher)
            self.pursuer = TeacherPursuer(policy.to(cfg.device))
        self.has_latent = isinstance(self.pursuer, TeacherPursuer) and (
            self.pursuer.policy.encoder is not None
        )

    def bind(self, world: WorldConfig) -> None:
        self.pursuer.bind(world)
        self.scale = ActionScale(world.pursuer, device=world.device)

    def __call__(self, obs) -> tuple[Tensor, Tensor | None]:
        if isinstance(self.pursuer, TeacherPursuer):
            a = self.pursuer.act_normalised(obs)
            return a, self.pursuer.latent
        with torch.no_grad():
            u = self.pursuer.act(obs)
        return self.scale.to_action(u.float()), None


class DaggerRollout:
    """The world of one segment and the rollout state carried across its chunks: the LSTM
    state, the previous action and the episode-start flags of every environment (also set
    every memory_reset steps, where the LSTM state is zeroed too). Built from the segment's
    world (its seed also seeds the beta draws)."""

    def __init__(self, student: Student, labels: TeacherLabels, world: WorldConfig, evader,
                 sensing: SensingConfig | None, evader_params: dict | None = None,
                 update_norm: bool = True, memory_reset: int = 0):  # fmt: skip
        dev = torch.device(world.device)
        n = world.num_envs
        self.student, self.labels, self.update_norm = student, labels, update_norm
        self.memory_reset = memory_reset
        self.env = PursuitEvasionEnv(world, evader, sensing=sensing, **(evader_params or {}))
        labels.bind(world)
        self.scale = ActionScale(world.pursuer, device=dev)
        self.obs = self.env.reset()
        self.gen = torch.Generator(device=dev).manual_seed(world.seed)
        self.hidden = student.init_hidden(n, dev)
        self.prev = torch.zeros(n, 2, device=dev)
        self.starts = torch.ones(n, dtype=torch.bool, device=dev)
        self.stats = loop.EpisodeStats(n, dev)

    def chunk(self, steps: int, beta: float = 0.0, grad: bool = False) -> dict:
        """Roll `steps` steps (the executed action is the teacher's with probability beta, else
        the student's) -> the chunk's inputs, episode starts, teacher labels (T, N, ...), the
        LSTM state it began with (h0); self.stats counts its episodes. grad: keep the
        student's forward with its graph as well (z_hat, a_hat), for a loss without replay."""
        student, labels, env = self.student, self.labels, self.env
        obs, hidden, prev, starts = self.obs, self.hidden, self.prev, self.starts
        n = prev.shape[0]
        h0 = tuple(h.clone() for h in hidden)
        inputs, start_flags, a_teacher, z_teacher, z_hat, a_hat = [], [], [], [], [], []
        self.stats.begin()
        for _ in range(steps):
            inp = torch.cat((student.observe(obs), prev), -1)
            if self.update_norm:
                student.norm.update(inp)
            with torch.set_grad_enabled(grad):
                z_s, a_s, hidden = student.step(inp, hidden, starts)
            z_hat.append(z_s)
            a_hat.append(a_s)
            with torch.no_grad():
                a_t, z_t = labels(obs)
                inputs.append(inp)
                start_flags.append(starts)
                a_teacher.append(a_t.clone())
                z_teacher.append(None if z_t is None else z_t.clone())
                a = a_s.detach().clamp(-1.0, 1.0)
                if beta > 0:
                    pick = torch.rand(n, generator=self.gen, device=prev.device) < beta
                    a = torch.where(pick.unsqueeze(-1), a_t, a)
                obs, _, done, info = env.step(self.scale.to_command(a).to(env.dtype))
                done = done.clone()
                self.stats.step(done, info["captured"])
                if done.any():
                    labels.pursuer.reset(done)
                prev = a * (~done).unsqueeze(-1)
                starts = done
                if self.memory_reset:
                    starts = starts | (env.step_count % self.memory_reset == 0)
        self.obs, self.prev, self.starts = obs, prev, starts
        self.hidden = tuple(h.detach() for h in hidden)
        out = {
            "inputs": torch.stack(inputs),
            "starts": torch.stack(start_flags),
            "h0": h0,
            "a_teacher": torch.stack(a_teacher),
            "z_teacher": None if z_teacher[0] is None else torch.stack(z_teacher),
        }
        if grad:
            out["z_hat"], out["a_hat"] = torch.stack(z_hat), torch.stack(a_hat)
        return out


def dagger_losses(student: Student, chunk: dict) -> tuple[Tensor, Tensor]:
    """(action MSE, latent MSE) of the chunk's truncated-BPTT forward: the rollout's own where
    the chunk kept it (z_hat, a_hat), else a replay from its h0; the latent loss is 0 for
    teachers without a latent."""
    if "a_hat" in chunk:
        z_hat, a_hat = chunk["z_hat"], chunk["a_hat"]
    else:
        z_hat, a_hat = student.sequence(chunk["inputs"], chunk["h0"], chunk["starts"])
    action_loss = (a_hat - chunk["a_teacher"]).square().mean()
    latent_loss = torch.zeros(())
    if chunk["z_teacher"] is not None:
        latent_loss = (z_hat - chunk["z_teacher"]).square().mean()
    return action_loss, latent_loss


def load_student(path, field: str = "student") -> tuple[Student, StudentConfig]:
    """The network and its training config (which checks that its teacher still loads); for
    acting alone, agents.make("student", checkpoint=...) reads neither."""
    ck = checkpoints.load(path, "student", field)
    cfg = StudentConfig.from_dict(ck["config"], checkpoint=path)
    return student_net(ck, f"{field} = {str(path)!r}"), cfg


def evaluate_student(student: Student, cfg: StudentConfig, n_ics: int, evader: str | None = None):
    """(capture rate, mean time-to-capture) on the fixed ICs (seed 0) in the student's mode."""
    pursuer = StudentPursuer(student, cfg.sensing(), cfg.memory_reset)
    return capture_stats(loop.greedy_episodes(pursuer, cfg, student, n_ics, evader))


class DaggerRun(loop.Training):
    """DAgger of a student (learning.training.loop): a chunk of rollout, one truncated-BPTT
    step on its losses. Finetuning (learning.training.finetune) runs on it too."""

    kind = "student"
    metrics = ("capture_rate", "eval_capture_rate", "action_loss", "latent_loss", "lr")
    update_norm = True  # the observation normaliser learns from the rollouts

    def __init__(self, cfg, student: Student, scfg: StudentConfig, params, lr: float):
        """cfg: the run's config; scfg: the student's (its world, sensing and evader);
        params: the parameters trained."""
        super().__init__(cfg)
        self.student, self.scfg, self.params = student, scfg, list(params)
        self.opt = torch.optim.Adam(self.params, lr=lr)
        self.samples = cfg.num_envs * cfg.chunk_steps
        self.labels = None

    def state(self) -> dict:
        return {"model": self.student.state_dict(), "optimizer": self.opt.state_dict()}

    def horizon_s(self) -> float:
        # the student's world: finetuning's own config has none (it runs in its student's)
        return self.scfg.world(0, 1).horizon_s

    def load_state(self, ck: dict) -> None:
        self.student.load_state_dict(ck["model"])
        self.opt.load_state_dict(ck["optimizer"])

    def segment(self, seed: int) -> None:
        if self.labels is None:  # built once a run trains (a final checkpoint needs none)
            self.labels = TeacherLabels(self.scfg)
        scfg = self.scfg
        cfg, world = self.cfg, scfg.world(seed, self.cfg.num_envs)
        self.roll = DaggerRollout(self.student, self.labels, world, cfg.evader, scfg.sensing(),
                                  cfg.evader_params, self.update_norm,
                                  scfg.memory_reset)  # fmt: skip

    def step(self, loss: Tensor, max_grad_norm: float) -> None:
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, max_grad_norm)
        self.opt.step()

    def iteration(self, it: int) -> dict:
        cfg = self.cfg
        for g in self.opt.param_groups:
            g["lr"] = cfg.lr_at(it)
        beta = cfg.beta(it)
        chunk = self.roll.chunk(cfg.chunk_steps, beta, grad=self.scfg.loss_forward == "rollout")
        action_loss, latent_loss = dagger_losses(self.student, chunk)
        loss = action_loss
        if self.labels.has_latent:
            loss = loss + cfg.latent_coef * latent_loss
        self.step(loss, cfg.max_grad_norm)
        self.loss = loss.item()
        return {
            **self.roll.stats.row(),
            "action_loss": action_loss.item(),
            "latent_loss": latent_loss.item(),
            "lr": cfg.lr_at(it),
            "beta": beta,
        }

    def evaluate(self) -> dict:
        pursuer = StudentPursuer(self.student, self.scfg.sensing(), self.scfg.memory_reset)
        return loop.greedy_eval(pursuer, self.scfg, self.student, self.cfg.eval_ics)

    def postfix(self, row: dict) -> dict:
        return {**super().postfix(row), "loss": f"{self.loss:.4f}"}

    def result(self, complete: bool) -> dict:
        return {"student": self.student.eval() if complete else self.student}


def train(cfg: StudentConfig, out: str | Path, **run) -> dict:
    """Train (or resume) and return {'student', 'history', 'checkpoint'}."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        student = Student(cfg.mode, cfg.net).to(torch.device(cfg.device))
    algo = DaggerRun(cfg, student, cfg, student.parameters(), cfg.lr)
    algo.label = algo.desc = f"student {cfg.mode} vs {cfg.evader}"
    return loop.run(algo, out, **run)


#: the CLI: its options are the config fields it names
main = training_cli(
    "python -m learning.student",
    __doc__,
    StudentConfig,
    train,
    ("teacher", "mode", "evader", "beta_start", "beta_end", "beta_decay", "memory_reset"),
    required=("teacher",),
)


if __name__ == "__main__":
    raise SystemExit(main())
