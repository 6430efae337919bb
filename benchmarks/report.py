"""Atomic writing of a benchmark's Markdown table and JSON rows under results/benchmarks/."""

from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path

from core.atomic import write_text

RESULTS = Path(__file__).resolve().parent.parent / "results" / "benchmarks"


def cpu_info() -> dict[str, str]:
    """The first processor's fields in /proc/cpuinfo ("model name", "flags", "cpu MHz", ...);
    {} where there is none."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {}
    info = {}
    for line in text.split("\n\n", 1)[0].splitlines():
        key, _, value = line.partition(":")
        info[key.strip()] = value.strip()
    return info


def machine() -> str:
    cpu = cpu_info().get("model name") or platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} logical cores, Python {sys.version.split()[0]}"


def write(name: str, rows: list[dict], markdown: str, out_dir: Path = RESULTS) -> None:
    write_text(out_dir / f"{name}.json", json.dumps(rows, indent=2) + "\n")
    write_text(out_dir / f"{name}.md", markdown)
