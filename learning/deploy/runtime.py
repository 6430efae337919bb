"""Run an exported student on a robot with numpy and onnxruntime alone (no torch).

    c = OnnxController("student.onnx")
    c.reset(initial=(3.0, 1.0, 0.0))
    v, w = c.step(None)              # then c.step((px, py, theta)) or c.step(None) each step

The same controller as learning.deploy.controller: its Kalman filter (the world's, in float32
numpy; parameters from the file's "hjpursuit" metadata) moved by the last command and
corrected by the detection, then one step of the exported network with the LSTM state kept
here. Nothing here imports torch.
"""

from __future__ import annotations

import json
import math

import numpy as np

F = np.float32


def wrap(a):
    """To [-pi, pi), as core.unicycle.wrap_angle."""
    pi, two = F(math.pi), F(2 * math.pi)
    r = (a - two * np.floor((a + pi) * (F(1.0) / two))).astype(F)
    return np.clip(r, -pi, np.nextafter(pi, F(0)))


class KalmanFilter:
    """One filter of learning.world.sensing.KalmanFilter: x' = x + B u (the evader held
    still), a diagonal covariance, the update only where detected."""

    def __init__(self, kalman: dict, dt: float):
        self.b = (F(dt) * np.asarray(kalman["control_gain"], F)).astype(F)
        self.q = np.asarray(kalman["process_var"], F)
        self.r = np.asarray(kalman["measurement_var"], F)
        self.p0 = np.asarray(kalman["initial_var"], F)
        self.truth = kalman["init_mean"] == "truth"
        self.wrap = kalman["wrap"]

    def reset(self, initial=None) -> None:
        known = self.truth and initial is not None
        self.mean = np.asarray(initial, F).copy() if known else np.zeros(3, F)
        self.var = self.p0.copy()

    def step(self, u, y, detected: bool) -> None:
        self.mean = (self.mean + u * self.b).astype(F)
        if self.wrap:
            self.mean[2] = wrap(self.mean[2])
        self.var = (self.var + self.q).astype(F)
        gain = (self.var / (self.var + self.r)).astype(F) * F(detected)
        innov = (np.asarray(y, F) - self.mean).astype(F)
        if self.wrap:
            innov[2] = wrap(innov[2])
        self.mean = (self.mean + gain * innov).astype(F)
        if self.wrap:
            self.mean[2] = wrap(self.mean[2])
        self.var = (self.var - gain * self.var).astype(F)


class OnnxController:
    def __init__(self, path: str, providers=("CPUExecutionProvider",)):
        import onnxruntime

        self.session = onnxruntime.InferenceSession(str(path), providers=list(providers))
        meta = self.session.get_modelmeta().custom_metadata_map.get("hjpursuit")
        if meta is None:
            raise ValueError(f"{path}: not an exported hjpursuit student (no metadata)")
        self.meta = json.loads(meta)
        self.kf = KalmanFilter(self.meta["kalman"], self.meta["dt"])
        self.reset()

    def reset(self, initial=None) -> None:
        self.kf.reset(initial)
        shape = (1, 1, self.meta["lstm_hidden"])
        self.h, self.c = np.zeros(shape, F), np.zeros(shape, F)
        self.prev = np.zeros((1, 2), F)
        self.applied = None
        self.detected = False
        self.t = 0  # steps of this episode so far

    def step(self, detection) -> tuple[float, float]:
        if self.applied is not None:
            u = np.array([self.applied[0], 0.0, self.applied[1]], F)
            self.detected = detection is not None
            y = np.asarray(detection if self.detected else (0.0, 0.0, 0.0), F)
            self.kf.step(u, y, self.detected)
        k = self.meta.get("memory_reset", 0)
        if k and self.t % k == 0:
            self.h[:], self.c[:] = 0.0, 0.0
        self.t += 1
        feeds = {
            "estimate": self.kf.mean[None],
            "var": self.kf.var[None],
            "detected": np.array([[self.detected]], F),
            "prev_action": self.prev,
            "h": self.h,
            "c": self.c,
        }
        command, self.prev, self.h, self.c = self.session.run(None, feeds)
        self.applied = command[0]
        return float(command[0, 0]), float(command[0, 1])
