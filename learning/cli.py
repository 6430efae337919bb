"""What the training CLIs share: one-line errors and the run arguments."""

from __future__ import annotations

import argparse
import dataclasses
import json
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


def last_row(history: list[dict]) -> list[str]:
    """The numbers of the history's last row, as one JSON line."""
    last = history[-1]
    return [json.dumps({k: v for k, v in last.items() if isinstance(v, int | float)})]


def training_cli(prog: str, doc: str, config, train, options=(), required=(), report=last_row):
    """The main(argv) of a training CLI: --preset, the run arguments, and a --FIELD option for
    each config field named in `options` (typed like its default; those in `required` must
    be given); every option given overrides its config field."""
    fields = {f.name: f for f in dataclasses.fields(config)}

    def main(argv=None) -> int:
        ap = OneLineParser(prog=prog, description=doc.split("\n\n")[0])
        ap.add_argument("--preset", default="quick")
        for name in options:
            default = fields[name].default
            ap.add_argument(
                "--" + name.replace("_", "-"),
                type=type(default),
                required=name in required,
                help=f"{config.__name__}.{name} (default {default!r})",
            )
        add_run_arguments(ap)
        args = ap.parse_args(argv)
        over = dict(seed=args.seed, device=args.device)
        over.update(overrides(args, RUN_OVERRIDES + tuple(options)))
        return run_training(
            ap, args, lambda: config.from_preset(args.preset, **over), train, report
        )

    return main


def run_training(ap, args, make_config, train, report=last_row) -> int:
    """The tail of every training CLI: build the config (a bad value is one line on stderr and
    exit 2), set the torch threads, train (resuming from the last checkpoint), then print
    `report(history)` and the files written."""
    import torch

    from core.checks import ConfigError

    try:
        if args.threads < 1:
            raise ConfigError(f"--threads {args.threads} must be >= 1")
        cfg = make_config()
    except (ConfigError, TypeError) as e:
        sys.stderr.write(f"{ap.prog}: error: {e}\n")
        return 2
    torch.set_num_threads(args.threads)
    try:
        res = train(cfg, args.out, progress=not args.no_progress)
    except ConfigError as e:
        sys.stderr.write(f"{ap.prog}: error: {e}\n")
        return 2
    for line in report(res["history"]):
        print(line)
    print("wrote " + " and ".join(str(res[k]) for k in ("evader", "checkpoint") if res.get(k)))
    return 0
