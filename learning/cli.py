"""What the training CLIs share: one-line errors and the run arguments."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

RUN_OVERRIDES = ("iterations", "num_envs", "max_minutes", "eval_every")


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def add_run_arguments(ap: argparse.ArgumentParser) -> None:
    """--seed, --out, --device and the preset overrides every training run takes."""
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--iterations", type=int)
    ap.add_argument("--num-envs", type=int)
    ap.add_argument("--max-minutes", type=float)
    ap.add_argument("--eval-every", type=int)
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    ap.add_argument("--no-progress", action="store_true")


def overrides(args, names=RUN_OVERRIDES) -> dict:
    """The given options that were set on the command line."""
    return {k: getattr(args, k) for k in names if getattr(args, k) is not None}
