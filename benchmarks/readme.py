# SPDX-License-Identifier: GPL-3.0-or-later
"""benchmarks/README.md: each benchmark script writes its own section, between its markers,
so that the tables there are always the ones a run printed."""

from __future__ import annotations

import os
import platform
import subprocess
import tempfile
from datetime import date
from pathlib import Path

README = Path(__file__).resolve().parent / "README.md"
HEADER = """# Benchmarks

Each section is written by the script it names (between its markers): the machine, the command
and the tables of the last run. Timings are medians of one run; held-out rows are cases no
choice of the code was tuned on.
"""


def machine() -> str:
    """One line about the machine a run was on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        if names:
            cpu = f"{names[0]}, {len(names)} cores"
    except OSError:
        pass
    try:
        gpu = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                             capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        gpu = ""
    return f"{cpu}; {gpu or 'no GPU'}; {platform.system()} {platform.release()}; {date.today().isoformat()}"


def write_section(key: str, body: str) -> Path:
    """Replace the text between ``<!-- KEY:start -->`` and ``<!-- KEY:end -->`` with ``body``
    (appended at the end when the markers are missing), atomically."""
    start, end = f"<!-- {key}:start -->", f"<!-- {key}:end -->"
    text = README.read_text(encoding="utf-8") if README.exists() else HEADER
    block = f"{start}\n{body.strip()}\n{end}"
    if start in text and end in text:
        a, b = text.index(start), text.index(end) + len(end)
        text = text[:a] + block + text[b:]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    fd, tmp = tempfile.mkstemp(dir=README.parent, prefix=".README.", suffix=".md")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, README)
    return README
