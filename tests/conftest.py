# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared fixtures: the bpy module with the extension registered, and a fresh empty scene
around every Blender test (in the style of Molecular Nodes' test suite)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# Property tests draw the same examples on every run (CI included): a failure is reproducible
# and a landing never fails on an example no earlier run saw. ``HYPOTHESIS_PROFILE=explore``
# draws new ones (and more of them), to look for trouble on purpose.
settings.register_profile("default", derandomize=True)
settings.register_profile("explore", derandomize=False, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture(scope="session")
def bpy_session():
    """``bpy`` with the extension's classes registered once for the whole session."""
    import bpy

    import jewel_mirror

    bpy.ops.wm.read_factory_settings(use_empty=True)
    jewel_mirror.register()
    yield bpy
    jewel_mirror.unregister()


@pytest.fixture
def bpy_empty(bpy_session):
    """An empty scene for one test (the extension stays registered)."""
    bpy = bpy_session
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    from jewel_mirror.addon import scene

    scene.clear_caches()
    return bpy


@pytest.fixture
def tmp_out(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    return out


BLENDER_FIXTURES = {"bpy_session", "bpy_empty"}


def pytest_collection_modifyitems(config, items):
    """A test that takes a Blender fixture is a ``blender`` test (pyproject.toml's markers)."""
    for item in items:
        if BLENDER_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.blender)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    """A test not marked ``blender`` that loads bpy fails, naming itself: so that ``pytest -m
    "not blender"`` stays the Blender-free suite (it sees the first such test of a run)."""
    import sys

    before = "bpy" in sys.modules
    outcome = yield
    if not before and "bpy" in sys.modules and item.get_closest_marker("blender") is None:
        outcome.force_exception(AssertionError(f"{item.nodeid} imports bpy: mark it pytest.mark.blender"))


def pytest_sessionfinish(session, exitstatus):
    session.config.jewel_mirror_exitstatus = int(exitstatus)


def pytest_unconfigure(config):
    """bpy 4.5's exit handlers can deadlock after a render (see ``session.exit_process``): once
    pytest has reported, leave without them."""
    import sys

    if "bpy" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(getattr(config, "jewel_mirror_exitstatus", 0))
