"""Export a student for a robot's computer: ONNX or TorchScript.

    python -m learning.export --checkpoint runs/student/checkpoint.pt --format onnx --out s.onnx

The exported network is one control step: the Kalman filter's mean (1, 3) and variance
(1, 3), the detection flag (1, 1), the previous action (1, 2) and the LSTM state h, c
(1, 1, H) in; the command [v, w] (1, 2), the action (1, 2) and the new h, c out. The input
features (positions / 5, sin and cos, log-variance), the running normalisation and the
mapping of actions onto the pursuer's bounds are inside. What the filter needs (dt, its
variances, the field of view it was trained with) travels in the file's metadata under
"hjpursuit", so learning.deploy.runtime runs it with numpy and onnxruntime alone.
"""

from __future__ import annotations

import dataclasses
import io
import json
import sys
from pathlib import Path

import torch
from torch import Tensor

from core import checkpoints
from core.atomic import replacing, write_bytes
from learning.agents.learned import (
    camera_of,
    config_field,
    memory_reset_of,
    student_net,
    world_of,
)
from learning.agents.networks import Student
from learning.cli import OneLineParser
from learning.deploy.controller import StudentStep
from learning.world.env import WorldConfig

INPUTS = ("estimate", "var", "detected", "prev_action", "h", "c")
OUTPUTS = ("command", "action", "h_out", "c_out")
FORMATS = ("onnx", "torchscript")


def example_inputs(student: Student) -> tuple[Tensor, ...]:
    h = student.init_hidden(1)
    return (torch.zeros(1, 3), torch.ones(1, 3), torch.zeros(1, 1), torch.zeros(1, 2), *h)


def metadata(ck: dict, where: str, world: WorldConfig) -> dict:
    sensing = camera_of(ck, where)
    lim = world.pursuer
    return {
        "format": "hjpursuit.student-step/1",
        "dt": world.dt,
        "lstm_hidden": config_field(ck, "net", where)["lstm_hidden"],
        "kalman": dataclasses.asdict(sensing.kalman),
        "fov": sensing.detector.fov,
        "memory_reset": memory_reset_of(ck),  # zero h, c every this many steps (0: never)
        "bounds": {"v": list(lim.v), "w": list(lim.w)},
        "inputs": list(INPUTS),
        "outputs": list(OUTPUTS),
    }


def export(checkpoint, fmt: str, out) -> Path:
    if fmt not in FORMATS:
        raise ValueError(f"--format {fmt!r} is not one of {', '.join(FORMATS)}")
    out = Path(out)
    ck = checkpoints.load(checkpoint, "student", "--checkpoint")
    where = f"--checkpoint {str(checkpoint)!r}"
    world = world_of(ck)
    model = StudentStep(student_net(ck, where), world)
    meta = json.dumps(metadata(ck, where, world))
    args = example_inputs(model.student)
    if fmt == "torchscript":
        with torch.no_grad():
            traced = torch.jit.trace(model, args)
        buf = io.BytesIO()  # in memory: the archive's root folder is named after a file name
        torch.jit.save(traced, buf, _extra_files={"hjpursuit.json": meta})
        return write_bytes(out, buf.getvalue())
    import onnx

    with torch.no_grad(), replacing(out) as tmp:
        torch.onnx.export(model, args, str(tmp), input_names=list(INPUTS),
                          output_names=list(OUTPUTS), dynamo=False)  # fmt: skip
        proto = onnx.load(str(tmp))
        entry = proto.metadata_props.add()
        entry.key, entry.value = "hjpursuit", meta
        onnx.save(proto, str(tmp))
    return out


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m learning.export", description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", required=True, help="a partial student's checkpoint.pt")
    ap.add_argument("--format", default="onnx", help="onnx or torchscript")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        path = export(args.checkpoint, args.format, args.out)
    except ValueError as e:  # ConfigError and CheckpointError are ValueErrors
        sys.stderr.write(f"{ap.prog}: error: {e}\n")
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
