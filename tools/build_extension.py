# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the extension zip with Blender's own builder (``blender_ext.py build``).

    python tools/build_extension.py --out DIR [--platform linux-x64|...|all]

``all`` fetches the wheels of every platform in blender_manifest.toml and writes one zip per
platform (``--split-platforms``). A single platform stages a copy of the sources whose manifest
lists that platform and its wheels only, and writes one zip. Prints the zip paths.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fetch_wheels  # noqa: E402

ROOT = fetch_wheels.ROOT
STAGE_IGNORE = shutil.ignore_patterns(
    ".git",
    ".venv",
    ".venv-*",
    "node_modules",
    "wheels",
    "out",
    "build",
    "dist",
    "__pycache__",
    ".pytest_cache",
    ".hypothesis",
    ".ruff_cache",
    "*.blend1",
)


def blender_ext() -> Path:
    """Blender's extension command line, from the installed bpy module (not imported)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        raise SystemExit("error: the bpy module is not installed (run tools/setup.sh)")
    found = sorted(Path(spec.origin).parent.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise SystemExit("error: blender_ext.py not found inside the bpy module")
    return found[-1]


def manifest_for_platform(text: str, platform: str) -> str:
    """The manifest text restricted to one platform and its wheels."""
    wheels = [w for w in fetch_wheels.manifest_wheels() if fetch_wheels.wheel_platform(w) in (None, platform)]
    block = "wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in wheels) + "]"
    text = re.sub(r"^wheels = \[.*?^\]", block, text, flags=re.S | re.M)
    return re.sub(r"^platforms = \[.*?\]", f'platforms = ["{platform}"]', text, flags=re.M)


def build(out: Path, platform: str) -> list[Path]:
    three = ROOT / "runtime" / "vendor" / "three" / "three.module.js"
    if not three.is_file():  # the page would load nothing: refuse rather than ship it broken
        raise SystemExit(
            f"error: {three.relative_to(ROOT)} is missing (tools/setup.sh copies it from "
            "the pinned npm package three)"
        )
    out.mkdir(parents=True, exist_ok=True)
    if fetch_wheels.main(["--platform", platform]) != 0:
        raise SystemExit("error: fetching wheels failed")
    before = set(out.glob("*.zip"))
    with tempfile.TemporaryDirectory() as tmp:
        if platform == "all":
            source, extra = ROOT, ["--split-platforms"]
        else:
            source, extra = Path(tmp) / "jewel_mirror", []
            shutil.copytree(ROOT, source, ignore=STAGE_IGNORE)
            shutil.copytree(ROOT / "wheels", source / "wheels")
            manifest = source / "blender_manifest.toml"
            manifest.write_text(manifest_for_platform(manifest.read_text(), platform))
        cmd = [
            sys.executable,
            str(blender_ext()),
            "build",
            "--source-dir",
            str(source),
            "--output-dir",
            str(out),
            *extra,
        ]
        subprocess.run(cmd, check=True)
    return sorted(set(out.glob("*.zip")) - before) or sorted(out.glob("*.zip"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "dist")
    parser.add_argument("--platform", default="linux-x64", choices=["all", *fetch_wheels.PLATFORM_MARKERS])
    args = parser.parse_args(argv)
    for path in build(args.out, args.platform):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
