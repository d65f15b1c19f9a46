# SPDX-License-Identifier: GPL-3.0-or-later
"""Fetch the wheels that blender_manifest.toml lists into ./wheels (exact files, no deps).

    python tools/fetch_wheels.py [--platform linux-x64|windows-x64|macos-arm64|macos-x64|all]

The manifest is the single list: each wheel file name gives the package, version and platform
tags, and pip downloads exactly that file. A line per wheel is printed; a failure exits 1.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLATFORM_MARKERS = {
    "linux-x64": ("linux", "_x86_64"),
    "windows-x64": ("win_amd64",),
    "macos-arm64": ("macosx_", "_arm64"),
    "macos-x64": ("macosx_", "_x86_64"),
}
EXCLUDES = {
    "linux-x64": ("macosx_",),
    "macos-x64": ("linux",),
}


def wheel_platform(filename: str) -> str | None:
    """Blender platform of a wheel file name, or None for a pure-Python wheel."""
    tags = filename[:-4].split("-")[-1]
    if tags == "any":
        return None
    for platform, markers in PLATFORM_MARKERS.items():
        if all(m in tags for m in markers) and not any(m in tags for m in EXCLUDES.get(platform, ())):
            return platform
    raise ValueError(f"unknown platform in wheel name {filename}")


def manifest_wheels(manifest: Path = ROOT / "blender_manifest.toml") -> list[str]:
    with open(manifest, "rb") as fh:
        return [Path(w).name for w in tomllib.load(fh).get("wheels", [])]


def fetch(filename: str, dest: Path) -> None:
    name, version, *_ = filename.split("-")
    python_tag, abi_tag, platform_tags = filename[:-4].split("-")[-3:]
    command = [
        sys.executable,
        "-m",
        "pip",
        "download",
        "--quiet",
        "--no-deps",
        "--only-binary=:all:",
        "--dest",
        str(dest),
        f"{name}=={version}",
    ]
    if platform_tags != "any":
        command += ["--python-version", "3.11", "--implementation", "cp", "--abi", abi_tag]
        for tag in platform_tags.split("."):
            command += ["--platform", tag]
    subprocess.run(command, check=True)
    if not (dest / filename).exists():
        raise FileNotFoundError(f"pip did not fetch {filename}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", default="all", choices=["all", *PLATFORM_MARKERS])
    parser.add_argument("--dest", type=Path, default=ROOT / "wheels")
    args = parser.parse_args(argv)
    args.dest.mkdir(parents=True, exist_ok=True)
    wanted = [w for w in manifest_wheels() if args.platform == "all" or wheel_platform(w) in (None, args.platform)]
    for i, filename in enumerate(wanted, 1):
        state = "present" if (args.dest / filename).exists() else "fetching"
        print(f"[{i}/{len(wanted)}] {state} {filename}", flush=True)
        if state == "fetching":
            try:
                fetch(filename, args.dest)
            except (subprocess.CalledProcessError, FileNotFoundError) as err:
                print(f"error: {filename}: {err}", file=sys.stderr)
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
