"""What machine and commit a benchmark ran on (shared by the benchmark scripts)."""

from __future__ import annotations

import platform
import subprocess
from pathlib import Path


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def commit() -> str:
    """Short git commit of the checkout holding this file ("unknown" outside git)."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parent).stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def write_history(path: Path, fields: list[str], rows: list[dict]) -> None:
    """Append ``rows`` to the CSV history at ``path`` under the header ``fields``: the file is rewritten
    with the current header, so rows of older versions keep their values and get new columns empty."""
    import csv

    old = []
    if path.exists():
        with path.open(newline="") as fh:
            old = list(csv.DictReader(fh))
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, restval="")
        w.writeheader()
        w.writerows(old + list(rows))


def write_result(path: Path, lines: list[str]) -> None:
    """Write a results file (markdown lines) under benchmarks/results/, creating the folder, and print it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
