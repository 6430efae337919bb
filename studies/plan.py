"""The stages the paper's studies share: the value tube, a teacher per training evader, the MARL
evader, a full- and a partial-observation student per teacher, their evaluations, the reference
pursuers and the oracles. Studies take the part they need; equal stages have equal keys, so
what one study trained another reuses.

Names: tube, teacher/<evader>/s<seed>, marl/s<seed>, student/<evader>-<mode>/s<seed>,
eval/<evader>-<mode>/s<seed>, eval/teacher-<evader>/s<seed>, eval/reference (eval/reference/s<seed>
where the MARL evader is among its evaders), oracles.

The MARL evader is one per seed: seed s's pursuers train and are evaluated against the MARL
evader of seed s, itself trained against seed s's teacher vs random, so the evader's own
training variation is inside every interval over seeds (one evader for all seeds put most of
the cells that moved between two machines outside their intervals).
The game "teacher" is the HJI game pursuer itself (no training); its students learn its actions.
"""

from __future__ import annotations

from core.value_tube import game_layout
from learning.training.student import StudentConfig
from learning.training.teacher import TeacherConfig
from learning.variants import run_values
from learning.world.env import WorldConfig
from studies.pipeline import PipelineError, Stage

TRAIN_EVADERS = ("random", "marl", "game")
TEST_EVADERS = ("random", "marl", "game", "dubins", "fov-evader")
MODES = ("full", "partial")
REFERENCES = ("pure-pursuit", "pure-pursuit-kf", "game")
#: updates of a finetuning run on a few minutes of one robot's experience (Plan.finetune)
ROBOT_UPDATES = 5
S = "studies.stages:"


def student_label(evader: str, mode: str) -> str:
    return f"{mode}-{evader}"


def teacher_label(evader: str) -> str:
    return f"teacher-{evader}"


class Plan:
    """preset["variant"] (learning.variants' Variant.data(); none: ideal) reaches every
    stage: its world overrides every stage's config, its filter those of the stages that sense,
    its run overrides the training configs of their kind and its evader parameters the stages
    that meet those evaders, each only where it is not empty, so the ideal world's keys are
    those of before variants and two variants that differ only in sensing share every stage
    that does not."""

    def __init__(self, preset: dict, options: dict | None = None):
        self.p = preset
        self.options = dict(options or {})  # a study's own CLI options (studies.cli.run_study)
        self.variant = v = preset.get("variant") or {}
        self.world, self.kalman = dict(v.get("world", {})), dict(v.get("kalman", {}))
        self.evader_params = dict(v.get("evaders", {}))
        world = WorldConfig(**self.world)
        self.obstacles = world.obstacles
        lags = world.lag is not None  # the 5-D game of its lag model
        self.game = {**preset["game"], **preset.get("lag_game", {})} if lags else preset["game"]
        self.stages: dict[str, Stage] = {}
        self.add(Stage("tube", S + "tube", {"game": self.game, **self._world_part()}))

    def add(self, stage: Stage) -> str:
        """Plan the stage (once: a study may ask for a stage another already planned); a
        different stage under a name already planned is refused."""
        planned = self.stages.setdefault(stage.name, stage)
        if planned != stage:
            raise PipelineError(
                f"two different stages are named {stage.name!r}: {planned.run} with "
                f"{dict(planned.config)} and {stage.run} with {dict(stage.config)}"
            )
        return stage.name

    def _game_here(self, what: str) -> None:
        """Refuse, while planning, a stage that plays the game (its agents, its oracle) in a
        world whose obstacles have no solved game: before anything trains, not when the stage
        that needs it runs."""
        game_layout(self.obstacles, f"{what}, in the variant {self.variant.get('name', 'ideal')!r}")

    def _world_part(self) -> dict:
        return {"world": self.world} if self.world else {}

    def _common(self, sensing: bool = False) -> dict:
        """What the stage configs of evaluations, students and the like share: the game's
        solve, the variant's world, and its filter where the stage senses."""
        kalman = {"kalman": self.kalman} if sensing and self.kalman else {}
        return {"game": self.game, **self._world_part(), **kalman}

    def _evaders(self, names) -> dict:
        """The variant's parameters of these evaders, for a stage config (stages read them);
        every stage that meets an evader names it here, so the game evader is refused here
        where the world has no game."""
        if "game" in names:
            self._game_here("the game evader")
        params = {e: self.evader_params[e] for e in names if e in self.evader_params}
        return {"evader_params": params} if params else {}

    def teacher(self, evader: str, seed: int) -> str | None:
        """The stage of the PPO teacher trained against `evader` (None for the game teacher)."""
        if evader == "game":
            return None
        name, over = self.p["teacher"]
        values = TeacherConfig.preset_values(name, **{**over, "evader": evader})
        values = run_values(values, "teacher", self.variant)
        values["seed"] = seed
        needs = {"tube": "tube"}
        if evader == "marl":
            needs["marl"] = self.marl(seed)
        return self.add(
            Stage(
                f"teacher/{evader}/s{seed}",
                S + "teacher",
                {"values": values, **self._evaders([evader])},
                needs,
            )
        )

    def marl(self, seed: int) -> str:
        """The MARL evader the pursuers of `seed` meet."""
        from learning.training.marl import MarlConfig

        name, over = self.p["marl"]
        values = MarlConfig.preset_values(name, **{**over, "seed": seed})
        needs = {"teacher": self.teacher("random", seed)}
        return self.add(Stage(f"marl/s{seed}", S + "marl", {"values": values}, needs))

    def student(self, evader: str, mode: str, seed: int) -> str:
        name, over = self.p["student"]
        values = StudentConfig.preset_values(name, **over)
        values = run_values(values, "student", self.variant, sensing=mode == "partial")
        values.update(mode=mode, seed=seed, evader=evader)
        needs = {"tube": "tube"}
        t = self.teacher(evader, seed)
        if t is not None:
            needs["teacher"] = t
        if evader == "marl":
            needs["marl"] = self.marl(seed)
        return self.add(
            Stage(
                f"student/{student_label(evader, mode)}/s{seed}",
                S + "student",
                {"values": values, **self._common(mode == "partial"), **self._evaders([evader])},
                needs,
            )
        )

    def _eval(self, name: str, pursuers: list[dict], needs: dict, evaders, seed: int | None) -> str:
        if any(p.get("name") == "game" for p in pursuers):
            self._game_here(f"{name}: the game pursuer")
        needs = {"tube": "tube", **needs}
        if "marl" in evaders:
            needs["marl"] = self.marl(seed)
        cfg = {"pursuers": pursuers, "evaders": list(evaders), "ics": self.p["ics"]}
        cfg.update(self._evaders(evaders))
        # registry pursuers may read the stage's camera (pure-pursuit-kf); learned ones bring
        # the camera they were trained with
        senses = any(p["kind"] == "registry" for p in pursuers)
        return self.add(Stage(name, S + "evaluate", {**cfg, **self._common(senses)}, needs))

    def eval_student(self, evader: str, mode: str, seed: int, evaders=TEST_EVADERS) -> str:
        label = student_label(evader, mode)
        spec = {"kind": "student", "label": label, "input": "student"}
        needs = {"student": self.student(evader, mode, seed)}
        return self._eval(f"eval/{label}/s{seed}", [spec], needs, evaders, seed)

    def eval_teacher(self, evader: str, seed: int, evaders=TEST_EVADERS) -> str:
        """A PPO teacher (true state and the privileged future), or for "game" the HJI pursuer."""
        if evader == "game":
            return self.eval_reference(evaders, seed)
        spec = {"kind": "teacher", "label": teacher_label(evader), "input": "teacher"}
        needs = {"teacher": self.teacher(evader, seed)}
        return self._eval(f"eval/{teacher_label(evader)}/s{seed}", [spec], needs, evaders, seed)

    def eval_reference(self, evaders=TEST_EVADERS, seed: int | None = None) -> str:
        """The untrained pursuers (REFERENCES); one evaluation for every seed, or one per seed
        where they meet the MARL evader (of that seed)."""
        specs = [{"kind": "registry", "label": r, "name": r} for r in REFERENCES]
        own = "marl" in evaders
        if own and seed is None:
            raise PipelineError("the reference pursuers meet the MARL evader of a seed: name it")
        name = f"eval/reference/s{seed}" if own else "eval/reference"
        return self._eval(name, specs, {}, evaders, seed if own else None)

    def references(self, seeds, evaders=TEST_EVADERS) -> tuple[dict[int, list[str]], list[str]]:
        """The reference evaluations as collect.gather takes them: ({seed: [stage]}, shared
        stages), per seed where they meet the MARL evader."""
        if "marl" in evaders:
            return {s: [self.eval_reference(evaders, s)] for s in seeds}, []
        return {s: [] for s in seeds}, [self.eval_reference(evaders)]

    def oracles(self, evaders=TEST_EVADERS) -> str:
        self._game_here("the oracles")
        planned = [e for e in evaders if e in ("random", "dubins")]  # the non-reactive ones
        cfg = {"evaders": planned, "ics": self.p["ics"], **self._common()}  # true state
        cfg.update(self._evaders(planned))
        return self.add(Stage("oracles", S + "oracles", cfg, {"tube": "tube"}))

    def finetune(self, evader: str, seed: int, new_evader: str = "dubins",
                 robot_minutes: float | None = None) -> str:  # fmt: skip
        """The partial student trained against `evader`, finetuned against `new_evader`: the
        preset's run, or on `robot_minutes` of one robot's experience (at the world's control
        rate) in ROBOT_UPDATES updates, a probe after each."""
        from learning.training.finetune import FinetuneConfig

        name, over = self.p["finetune"]
        values = FinetuneConfig.preset_values(name, **over)  # its world is its student's
        values.update(seed=seed, evader=new_evader, eval_ics=self.p["ics"])
        tag = ""
        if robot_minutes is not None:
            steps = robot_minutes * 60.0 / WorldConfig(**self.world).dt
            envs = max(1, round(steps / (ROBOT_UPDATES * values["chunk_steps"])))
            values.update(num_envs=envs, iterations=ROBOT_UPDATES, eval_every=1,
                          checkpoint_every=ROBOT_UPDATES)  # fmt: skip
            tag = f"-{robot_minutes:g}min"
        needs = {"tube": "tube", "student": self.student(evader, "partial", seed)}
        if new_evader == "marl":
            needs["marl"] = self.marl(seed)
        return self.add(
            Stage(
                f"finetune/{evader}-to-{new_evader}{tag}/s{seed}",
                S + "finetune",
                {"values": values, **self._common(True), **self._evaders([new_evader])},
                needs,
            )
        )

    def eval_finetuned(self, evader: str, seed: int, new_evader: str = "dubins",
                       robot_minutes: float | None = None) -> str:  # fmt: skip
        """The finetuned student (finetune's) against `new_evader` on the fixed ICs."""
        tag = f"-{robot_minutes:g}min" if robot_minutes is not None else ""
        label = f"finetuned{tag}-{evader}"
        spec = {"kind": "student", "label": label, "input": "student"}
        needs = {"student": self.finetune(evader, seed, new_evader, robot_minutes)}
        return self._eval(f"eval/{label}-to-{new_evader}/s{seed}", [spec], needs, [new_evader],
                          seed)  # fmt: skip

    def direct_ppo(self, seed: int, evader: str = "random") -> str:
        from learning.training.direct_ppo import DirectPPOConfig

        name, over = self.p["direct_ppo"]
        values = DirectPPOConfig.preset_values(name, **over)
        values = run_values(values, "direct_ppo", self.variant, sensing=True)
        values.update(seed=seed, evader=evader)
        needs = {"tube": "tube"}
        if evader == "marl":
            needs["marl"] = self.marl(seed)
        return self.add(
            Stage(
                f"direct_ppo/{evader}/s{seed}",
                S + "direct_ppo",
                {"values": values, **self._common(True), **self._evaders([evader])},
                needs,
            )
        )

    def eval_direct_ppo(self, seed: int, evader: str = "random", evaders=TEST_EVADERS) -> str:
        spec = {"kind": "registry", "label": "direct-ppo", "name": "direct-ppo", "input": "direct"}
        needs = {"direct": self.direct_ppo(seed, evader)}
        return self._eval(f"eval/direct-ppo-{evader}/s{seed}", [spec], needs, evaders, seed)

    def eval_random_action(self, seed: int, evaders=TEST_EVADERS) -> str:
        spec = {"kind": "registry", "label": "random-action", "name": "random-action", "seed": seed}
        return self._eval(f"eval/random-action/s{seed}", [spec], {}, evaders, seed)

    def all(self) -> list[Stage]:
        """Every stage planned; the tube, planned up front for the stages that share it, only
        where one of them needs it."""
        needed = {n for s in self.stages.values() for n in s.needs.values()}
        return [s for s in self.stages.values() if s.name != "tube" or "tube" in needed]
