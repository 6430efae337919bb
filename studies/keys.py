"""Every stage key of every study, preset and world variant, planned and never run: a change that
must not move a number (a refactor) keeps this file byte-equal.

    python -m studies.keys --out keys.json [--presets smoke,default,paper]
    # ... change the code ...
    python -m studies.keys --out keys2.json && cmp keys.json keys2.json

Each study's own CLI plans the stages (so its options and defaults are what is keyed), and its
pipeline run is stopped before anything starts; claims plans each variant on its own.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path
from unittest import mock

from core.atomic import write_text
from learning.cli import OneLineParser
from learning.variants import OPEN_FIELD
from studies import pipeline

STUDIES = ("train_vs_test_matrix", "distillation", "adaptation", "direct_ppo", "latent_ablation")


class _Planned(Exception):
    """Raised in place of the pipeline's run, carrying its stages."""

    def __init__(self, stages):
        self.stages = list(stages)


def _stop(stages, *args, **kwargs):
    raise _Planned(stages)


def planned(main, argv: list[str]) -> list:
    """The stages of the pipeline run `main(argv)` asks for, none of them run."""
    with mock.patch.object(pipeline, "run", _stop):
        try:
            code = main(argv)
        except _Planned as got:
            return got.stages
    raise SystemExit(f"{main.__module__}: exited {code} before planning")


def all_keys(presets: list[str], scratch: Path) -> dict[str, dict[str, str]]:
    """{study/preset/variant: {stage: key:run}}."""
    where = ["--out", str(scratch / "out"), "--cache", str(scratch / "cache")]
    out = {}
    for study in (*STUDIES, "claims"):
        main = importlib.import_module(f"studies.{study}").main
        option = "--variants" if study == "claims" else "--variant"
        for preset in presets:
            for variant in OPEN_FIELD:  # the others' plans refuse the game's stages
                stages = planned(main, ["--preset", preset, option, variant, *where])
                out[f"{study}/{preset}/{variant}"] = _keyed(stages)
    return out


def _keyed(stages) -> dict[str, str]:
    keys = pipeline.keys(stages)
    return {s.name: f"{keys[s.name]}:{s.run}" for s in stages}


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m studies.keys", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--presets", default="smoke,default,paper")
    ap.add_argument("--scratch", type=Path, default=Path("/tmp/hjpursuit-keys"))
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    keys = all_keys([p for p in args.presets.split(",") if p], args.scratch)
    write_text(args.out, json.dumps(keys, indent=1, sort_keys=True) + "\n")
    print(f"{sum(map(len, keys.values()))} keys of {len(keys)} plans -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
