"""The commands a controller gives for a robot's detection log, offline.

    python -m learning.deploy.replay_log --controller student.onnx|checkpoint.pt \
        --log detections.csv --out commands.csv [--initial PX,PY,THETA]

The log has a header and one row per control step: time, detected (0/1), px, py, theta (the
evader in the robot's body frame; ignored where not detected). The output has a row per step:
time, v, w. An .onnx file runs on learning.deploy.runtime (numpy + onnxruntime); a
checkpoint.pt on learning.deploy.controller (torch).
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

from core.atomic import replacing
from learning.cli import OneLineParser

COLUMNS = ("time", "detected", "px", "py", "theta")


def read_log(path: Path) -> list[tuple[float, tuple | None]]:
    rows = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"--log {str(path)!r} lacks the column(s) {', '.join(missing)}")
        for i, r in enumerate(reader, 2):
            try:
                t, seen = float(r["time"]), int(float(r["detected"])) == 1
                det = tuple(float(r[k]) for k in ("px", "py", "theta")) if seen else None
            except ValueError:
                raise ValueError(f"--log {str(path)!r} line {i}: {r} is not numbers") from None
            if det is not None and not all(map(math.isfinite, det)):
                raise ValueError(f"--log {str(path)!r} line {i}: a detection is not finite")
            rows.append((t, det))
    return rows


def controller(path: Path):
    if path.suffix == ".onnx":
        from learning.deploy.runtime import OnnxController

        return OnnxController(path)
    from learning.deploy.controller import Controller

    return Controller.load(path)


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m learning.deploy.replay_log", description=__doc__)
    ap.add_argument("--controller", type=Path, required=True, help=".onnx or checkpoint.pt")
    ap.add_argument("--log", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--initial", help="the prior PX,PY,THETA (default: the first detection)")
    args = ap.parse_args(argv)
    try:
        initial = None
        if args.initial is not None:
            initial = tuple(float(x) for x in args.initial.split(","))
            if len(initial) != 3:
                raise ValueError(f"--initial {args.initial!r} needs PX,PY,THETA")
        rows = read_log(args.log)
        ctl = controller(args.controller)
    except (ValueError, OSError) as e:
        sys.stderr.write(f"{ap.prog}: error: {e}\n")
        return 2
    if initial is None and rows and rows[0][1] is not None:
        initial = rows[0][1]  # the first detection is the best prior there is
    ctl.reset(initial=initial)
    out = [(t, *ctl.step(det)) for t, det in rows]
    with replacing(args.out) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("time", "v", "w"))
        w.writerows((f"{t:g}", f"{v:.7g}", f"{om:.7g}") for t, v, om in out)
    print(f"wrote {args.out} ({len(out)} steps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
