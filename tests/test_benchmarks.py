# SPDX-License-Identifier: GPL-3.0-or-later
"""benchmarks/README.md holds what the benchmark scripts render from their committed results
(benchmarks/out/KEY.json), never tables edited by hand (benchmarks/readme.py)."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
SCRIPTS = sorted(BENCH.glob("bench_*.py"))


@pytest.fixture(scope="module")
def readme():
    sys.path.insert(0, str(BENCH))
    try:
        import readme as module
    finally:
        sys.path.remove(str(BENCH))
    return module


def _script(path: Path):
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location(f"_bench_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCH))
    return module


def _sections() -> list[str]:
    text = (BENCH / "README.md").read_text(encoding="utf-8")
    return re.findall(r"<!-- (\S+):start -->", text)


def test_every_section_belongs_to_a_script():
    keys = _sections()
    assert len(keys) == len(set(keys)), keys
    assert set(keys) <= {p.stem for p in SCRIPTS}, keys


@pytest.mark.parametrize("path", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_section_is_what_the_script_renders_from_its_results(path, readme):
    source = path.read_text(encoding="utf-8")
    if not re.search(r"publish\(\s*SECTION", source):
        pytest.skip(f"{path.name} does not publish its results through benchmarks/readme.py yet")
    module = _script(path)
    assert module.SECTION == path.stem
    results = readme.load_results(module.SECTION)
    if results is None:
        pytest.skip(
            f"no committed results: {readme.results_path(module.SECTION).relative_to(ROOT)} "
            f"(run {path.name} once and commit its results)"
        )
    assert "machine" in results, "results saved without readme.save_results"
    committed = readme.section(module.SECTION)
    assert committed is not None, f"benchmarks/README.md has no {module.SECTION} section"
    assert (
        committed == module.render_section(results).strip()
    ), f"benchmarks/README.md differs from what {path.name} renders: run it with --report-only"


def test_publish_and_report_only_write_the_same_section(readme, tmp_path, monkeypatch):
    """The mechanism itself: publish saves and writes; report-only writes the same from the
    saved results; another section is left alone."""
    monkeypatch.setattr(readme, "README", tmp_path / "README.md")
    monkeypatch.setattr(readme, "OUT", tmp_path / "out")
    (tmp_path / "README.md").write_text("# Benchmarks\n\n<!-- other:start -->\nkept\n<!-- other:end -->\n")

    def render(results):
        return f"| n | ms |\n|---|---|\n| {results['n']} | {results['ms']:.1f} |\n\n{results['machine']}"

    text = readme.publish("bench_x", {"n": 3, "ms": 1.25}, render)
    assert readme.load_results("bench_x")["n"] == 3
    assert readme.section("bench_x") == text.strip() and "| 3 | 1.2 |" in text
    (tmp_path / "README.md").write_text((tmp_path / "README.md").read_text().replace("| 3 | 1.2 |", "| 3 | 9.9 |"))
    assert readme.report_only("bench_x", render) == 0
    assert readme.section("bench_x") == text.strip()
    assert readme.section("other") == "kept"
    assert readme.report_only("bench_missing", render) == 1
