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
from torch import Tensor, nn

from core import checkpoints
from learning.agents.learned import camera_of, memory_reset_of, student_net, world_of
from learning.agents.networks import Student
from learning.world.env import WorldConfig
from learning.world.features import rel_features, var_features
from learning.world.sensing import KalmanFilter, SensingConfig


class StudentStep(nn.Module):
    """One control step of a partial student on its filter's output (see the module doc)."""

    def __init__(self, student: Student, world: WorldConfig):
        super().__init__()
        if student.mode != "partial":
            raise ValueError("only a partial-observation student runs on a robot")
        if student.config.depth_rays:
            raise ValueError(
                f"this student reads {student.config.depth_rays} depth rays (trained among "
                "obstacles); the robot controller feeds it the filter alone, no depth image"
            )
        self.student = student.eval()
        lim = world.pursuer
        lo, hi = torch.tensor([lim.v[0], lim.w[0]]), torch.tensor([lim.v[1], lim.w[1]])
        self.register_buffer("u_centre", (hi + lo) / 2)
        self.register_buffer("u_half", (hi - lo) / 2)

    def forward(self, estimate: Tensor, var: Tensor, detected: Tensor, prev_action: Tensor,
                h: Tensor, c: Tensor):  # fmt: skip
        x = rel_features(estimate, self.student.config.angle)
        x = torch.cat((x, var_features(var), detected, prev_action), -1)
        _, a, (h, c) = self.student.step(x, (h, c))
        a = a.clamp(-1.0, 1.0)
        return self.u_centre + self.u_half * a, a, h, c


class Controller:
    """The filter here, the network a StudentStep (or its TorchScript export, as `net`)."""

    def __init__(self, student: Student, sensing: SensingConfig, world: WorldConfig | None = None,
                 memory_reset: int = 0):  # fmt: skip
        self.student = student.eval()
        self.sensing = sensing
        self.memory_reset = memory_reset  # as in training (StudentConfig.memory_reset)
        self.world = world or WorldConfig(num_envs=1)
        self.net = StudentStep(self.student, self.world)
        self.kf = KalmanFilter(sensing.kalman, 1, self.world.dt)
        self.reset()

    @classmethod
    def load(cls, checkpoint) -> Controller:
        ck = checkpoints.load(checkpoint, "student", "checkpoint")
        where = f"checkpoint = {str(checkpoint)!r}"
        return cls(student_net(ck, where), camera_of(ck, where), world_of(ck), memory_reset_of(ck))

    def reset(self, initial=None) -> None:
        """A new episode; `initial`: the prior mean (px, py, theta), used where the filter
        starts from the truth (the SPEC world's kf_init), else zeros."""
        truth = None if initial is None else torch.tensor([initial], dtype=torch.float32)
        self.kf.reset(torch.tensor([0]), truth)
        self.hidden = self.student.init_hidden(1)
        self.prev = torch.zeros(1, 2)
        self.applied = None  # the command given last, as the robot executes it
        self.detected = torch.zeros(1, 1)
        self.t = 0  # steps of this episode so far

    @torch.no_grad()
    def step(self, detection) -> tuple[float, float]:
        if self.applied is not None:  # what happened since the last command
            u = torch.stack((self.applied[:, 0], torch.zeros(1), self.applied[:, 1]))
            self.detected = torch.tensor([[float(detection is not None)]])
            y = torch.tensor(detection if detection is not None else (0.0, 0.0, 0.0))
            self.kf.step(u, y.view(3, 1).float(), self.detected[:, 0].bool())
        kf = self.kf
        if self.memory_reset and self.t % self.memory_reset == 0:
            self.hidden = self.student.init_hidden(1)
        self.t += 1
        self.applied, self.prev, *self.hidden = self.net(kf.mean, kf.var, self.detected,
                                                         self.prev, *self.hidden)  # fmt: skip
        v, w = self.applied[0].tolist()
        return v, w
