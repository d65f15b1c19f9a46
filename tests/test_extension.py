# SPDX-License-Identifier: GPL-3.0-or-later
"""The extension as Blender loads it: built by Blender's own builder, installed from the zip
into a scratch user repository, enabled, used, disabled twice."""

import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

pytestmark = [pytest.mark.blender, pytest.mark.matrix]  # every Blender of the matrix (make test)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))


def test_manifest_declares_what_blender_requires():
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    assert manifest["schema_version"] == "1.0.0"
    assert manifest["id"] == "jewel_mirror"
    assert manifest["blender_version_min"] == "4.2.0"
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert set(manifest["permissions"]) == {"files", "network"}
    assert "127.0.0.1" in manifest["permissions"]["network"]  # a local server, no internet
    assert all(len(v) <= 64 for v in manifest["permissions"].values())  # Blender's limit
    import fetch_wheels

    platforms = {fetch_wheels.wheel_platform(w) for w in fetch_wheels.manifest_wheels()}
    assert platforms - {None} == set(manifest["platforms"]), "every platform has its wheels"
    for wheel in fetch_wheels.manifest_wheels():  # numpy-1.26-compatible pins
        assert "opencv" not in wheel or "4.11.0.86" in wheel
    assert "/tests/" in manifest["build"]["paths_exclude_pattern"]


@pytest.mark.slow
def test_zip_installs_registers_draws_and_unregisters(tmp_path):
    from importlib.metadata import version

    import build_extension

    # built by the builder of the Blender under test (each venv of the matrix has its own)
    major_minor = ".".join(version("bpy").split(".")[:2])
    assert f"/bpy/{major_minor}/scripts/" in build_extension.blender_ext().as_posix()
    zips = build_extension.build(tmp_path / "dist", "linux-x64")
    assert len(zips) == 1
    names = zipfile.ZipFile(zips[0]).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert not any(n.startswith(("tests/", "benchmarks/", "tools/")) for n in names)
    assert any(n.startswith("wheels/scipy-") for n in names)
    # the runtime mirror's page and the three.js it imports travel with the extension
    assert {"runtime/index.html", "runtime/vendor/three/three.module.js", "mirror/server.py"} <= set(names)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "extension_check.py"), str(zips[0])],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        cwd=tmp_path,
    )
    print(proc.stdout[-4000:], proc.stderr[-4000:])
    assert proc.returncode == 0
    assert "extension check: ok" in proc.stdout
