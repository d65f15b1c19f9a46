# SPDX-License-Identifier: GPL-3.0-or-later
"""benchmarks/README.md: each benchmark script writes its own section, between its markers,
so that the tables there are always the ones a run printed.

The one mechanism every script uses: a run measures, then :func:`publish` saves its results
(plain JSON, with the machine line of the run) as ``benchmarks/out/KEY.json`` and writes the
section that the script's ``render_section(results) -> str`` makes of them. ``--report-only``
(:func:`report_only`) writes the section again from the saved results without measuring, and
``tests/test_benchmarks.py`` checks that every committed section is what its script renders
from its committed results. A script names its key in ``SECTION`` and keeps ``render_section`` free of
anything but the results (no clock, no machine probe)."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import tempfile
from datetime import date
from pathlib import Path

README = Path(__file__).resolve().parent / "README.md"
OUT = README.parent / "out"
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
        gpu = subprocess.run(
            ["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True, text=True, timeout=10
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        gpu = ""
    # other work on the machine slows a run down: its load (runnable processes, 1-minute mean)
    load = f"load {os.getloadavg()[0]:.1f} at the end of the run" if hasattr(os, "getloadavg") else ""
    return "; ".join(
        x
        for x in (cpu, gpu or "no GPU", f"{platform.system()} {platform.release()}", date.today().isoformat(), load)
        if x
    )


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


def section(key: str, text: str | None = None) -> str | None:
    """The body of section ``key`` of the README (or of ``text``), None when it has none."""
    text = README.read_text(encoding="utf-8") if text is None else text
    start, end = f"<!-- {key}:start -->", f"<!-- {key}:end -->"
    if start not in text or end not in text:
        return None
    return text[text.index(start) + len(start) : text.index(end)].strip()


def results_path(key: str) -> Path:
    return OUT / f"{key}.json"


def load_results(key: str) -> dict | None:
    """The results a run of script ``key`` saved, None when there are none."""
    path = results_path(key)
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def save_results(key: str, results: dict) -> Path:
    """``results`` as ``benchmarks/out/KEY.json`` (sorted keys, atomically); a run's machine
    line is added as ``machine`` unless the results carry one."""
    results = {"machine": machine(), **results}
    OUT.mkdir(parents=True, exist_ok=True)
    path = results_path(key)
    fd, tmp = tempfile.mkstemp(dir=OUT, prefix=f".{key}.", suffix=".json")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(json.dumps(results, indent=1, sort_keys=True, default=float) + "\n")
    os.replace(tmp, path)
    return path


def publish(key: str, results: dict, render) -> str:
    """Save ``results`` (:func:`save_results`) and write section ``key`` as ``render`` makes it
    of the saved results (so a later ``--report-only`` writes the same text); returns it."""
    save_results(key, results)
    text = render(load_results(key))
    write_section(key, text)
    return text


def parse_args(parser, argv, key: str, render):
    """The script's arguments, with ``--report-only`` added: given it, section ``key`` is
    written again from the saved results and the script exits with that status."""
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="write the README section again from the saved results, measuring nothing",
    )
    args = parser.parse_args(argv)
    if args.report_only:
        raise SystemExit(report_only(key, render))
    return args


def report_only(key: str, render) -> int:
    """``--report-only``: section ``key`` written again from the saved results; exit status."""
    results = load_results(key)
    if results is None:
        print(f"no saved results: {results_path(key)} (run the benchmark once)")
        return 1
    text = render(results)
    write_section(key, text)
    print(text)
    return 0
