"""Latency of one control step of a student on one robot, on this CPU: the torch controller,
the TorchScript export and the onnxruntime runtime (each with its Kalman filter).

    python -m benchmarks.deploy --checkpoint runs/student/checkpoint.pt
    python -m benchmarks.deploy                     # trains a smoke student first (seconds)

Writes results/benchmarks/deploy.md and deploy.json: the median and 99th percentile of the
step time over many steps, after a warm-up, with 1 torch thread and 1 onnxruntime thread.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.report import RESULTS, machine, write


def timings(step, n: int) -> list[float]:
    rng = np.random.default_rng(0)
    dets = [tuple(rng.normal([3, 0, 0], 0.3)) if rng.random() < 0.7 else None for _ in range(n)]
    for d in dets[:50]:  # warm-up
        step(d)
    out = []
    for d in dets:
        t = time.perf_counter()
        step(d)
        out.append(time.perf_counter() - t)
    return out


def main(argv=None) -> int:
    import onnxruntime

    from learning.deploy.controller import Controller
    from learning.deploy.export import export
    from learning.deploy.runtime import OnnxController

    ap = argparse.ArgumentParser(prog="python -m benchmarks.deploy")
    ap.add_argument("--checkpoint", type=Path, help="a partial student (default: a smoke one)")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp())
    ck = args.checkpoint
    if ck is None:
        from learning.training.student import StudentConfig, train
        from learning.training.teacher import TeacherConfig
        from learning.training.teacher import train as train_teacher

        t = train_teacher(TeacherConfig.from_preset("smoke"), tmp / "t", progress=False)
        cfg = StudentConfig.from_preset("smoke", teacher=str(t["checkpoint"]))
        ck = train(cfg, tmp / "s", progress=False)["checkpoint"]

    eager = Controller.load(ck)
    eager.reset((3.0, 0.0, 0.0))
    scripted = Controller.load(ck)  # the same filter, the exported TorchScript network
    scripted.net = torch.jit.load(str(export(ck, "torchscript", tmp / "s.pt")))
    scripted.reset((3.0, 0.0, 0.0))
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    ort = OnnxController(export(ck, "onnx", tmp / "s.onnx"))
    ort.session = onnxruntime.InferenceSession(str(tmp / "s.onnx"), options)
    ort.reset((3.0, 0.0, 0.0))
    rows = []
    for name, c in (("torch (eager)", eager), ("TorchScript", scripted), ("onnxruntime", ort)):
        ts_ = timings(c.step, args.steps)
        rows.append({"runtime": name, "median_us": 1e6 * statistics.median(ts_),
                     "p99_us": 1e6 * float(np.percentile(ts_, 99))})  # fmt: skip
    command = " ".join(
        ["python -m benchmarks.deploy", *(argv if argv is not None else sys.argv[1:])]
    )
    lines = [
        f"# One control step of a student on one robot (`{command}`)",
        "",
        f"Machine: {machine()}; torch {torch.__version__}, onnxruntime {onnxruntime.__version__}; "
        f"1 thread each; {args.steps} steps after a warm-up; checkpoint "
        f"{'a smoke student' if args.checkpoint is None else args.checkpoint}. A step: the "
        "Kalman filter's prediction and update, then the network (features, normaliser, "
        "LSTM, heads, command).",
        "",
        "| runtime | median [us] | 99th percentile [us] |",
        "|---|---|---|",
        *(f"| {r['runtime']} | {r['median_us']:.0f} | {r['p99_us']:.0f} |" for r in rows),
    ]
    write("deploy", rows, "\n".join(lines) + "\n", args.out)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
