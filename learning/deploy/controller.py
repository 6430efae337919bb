"""One robot's controller from a partial-observation student checkpoint.

    c = Controller.load("runs/student/checkpoint.pt")
    c.reset(initial=(3.0, 1.0, 0.0))        # the prior mean of the evader's relative state
    v, w = c.step(None)                     # the first command of the episode
    v, w = c.step((2.7, 0.9, 0.1))          # each later step: this step's detection or None

A detection is the evader's (px, py, theta) in the robot's body frame, as the world's detector
gives it, or None when it is not seen. The controller never sees the true state. Each step it
first moves its Kalman filter by the command it gave last (the world's prediction: the evader
is assumed still) and corrects it by the detection, then runs the student's LSTM on the
filter's mean, its log-variance, the detection flag and its previous action. Driven by the
world's detections it gives the batched student pursuer's commands (tests/test_deploy.py).
"""

from __future__ import annotations

import torch

from learning import checkpoints
from learning.agents.learned import config_field, student_net
from learning.agents.networks import Student
from learning.world.env import WorldConfig
from learning.world.features import ActionScale, student_obs
from learning.world.sensing import KalmanFilter, SensingConfig, camera


class Controller:
    def __init__(self, student: Student, sensing: SensingConfig, world: WorldConfig | None = None):
        if student.mode != "partial":
            raise ValueError("a robot's controller needs a partial-observation student")
        self.student = student.eval()
        self.sensing = sensing
        self.world = world or WorldConfig(num_envs=1)
        self.scale = ActionScale(self.world.pursuer)
        self.kf = KalmanFilter(sensing.kalman, 1, self.world.dt)
        self.reset()

    @classmethod
    def load(cls, checkpoint) -> Controller:
        ck = checkpoints.load(checkpoint, "student", "checkpoint")
        where = f"checkpoint = {str(checkpoint)!r}"
        return cls(student_net(ck, where), camera(config_field(ck, "fov", where)))

    def reset(self, initial=None) -> None:
        """A new episode; `initial`: the prior mean (px, py, theta), used where the filter
        starts from the truth (the SPEC world's kf_init), else zeros."""
        truth = None if initial is None else torch.tensor([initial], dtype=torch.float32)
        self.kf.reset(torch.tensor([0]), truth)
        self.hidden = self.student.init_hidden(1)
        self.prev = torch.zeros(1, 2)
        self.applied = None  # the command given last, as the robot executes it
        self.detected = torch.zeros(1, dtype=torch.bool)

    @torch.no_grad()
    def step(self, detection) -> tuple[float, float]:
        if self.applied is not None:  # what happened since the last command
            u = torch.stack((self.applied[:, 0], torch.zeros(1), self.applied[:, 1]))
            self.detected = torch.tensor([detection is not None])
            y = torch.tensor(detection if detection is not None else (0.0, 0.0, 0.0))
            self.kf.step(u, y.view(3, 1).float(), self.detected)
        obs = _Obs(self.kf.mean, self.kf.var, self.detected)
        inp = torch.cat((student_obs("partial", obs), self.prev), -1)
        _, a, self.hidden = self.student.step(inp, self.hidden)
        self.prev = a.clamp(-1.0, 1.0)
        self.applied = self.scale.to_command(self.prev)
        v, w = self.applied[0].tolist()
        return v, w


class _Obs:
    """The fields of the world's Observation that a partial student reads."""

    def __init__(self, estimate, var, detected):
        self.estimate, self.var, self.detected = estimate, var, detected
