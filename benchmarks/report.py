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


def cpu_class() -> str:
    """The CPU class a timing belongs to: the vendor's model name, the AMD Zen generation
    (family 23: Zen 1 below model 0x30, Zen 2 from it; family 25: Zen 3/4) and the widest
    vector extension, e.g. "AMD EPYC, Zen 2, AVX2" or "Intel(R) Xeon(R) Processor, AVX-512"."""
    info = cpu_info()
    name = info.get("model name") or platform.processor() or platform.machine()
    parts = [name]
    if info.get("vendor_id") == "AuthenticAMD":
        family, model = info.get("cpu family", ""), int(info.get("model", "0"))
        zen = {"23": "Zen 1" if model < 0x30 else "Zen 2", "25": "Zen 3/4", "26": "Zen 5"}
        parts.append(f"{zen.get(family, 'family ' + family)} (family {family}, model {model})")
    flags = set(info.get("flags", "").split())
    parts.append("AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2")
    return ", ".join(parts)


def write(name: str, rows: list[dict], markdown: str, out_dir: Path = RESULTS) -> None:
    write_text(out_dir / f"{name}.json", json.dumps(rows, indent=2) + "\n")
    write_text(out_dir / f"{name}.md", markdown)
