# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless Chromium for the runtime mirror: Debian's ``chromium``, driven through playwright.

Nothing downloads a browser: playwright is pointed at the system binary (``JEWEL_MIRROR_CHROMIUM``,
else ``chromium`` / ``chromium-browser`` / ``google-chrome`` on the PATH). WebGL 2 runs on
SwiftShader (Chromium's CPU implementation) unless ``gl="hardware"`` asks for the machine's GPU.
The page's console messages and uncaught errors are collected (:attr:`Browser.console`,
:attr:`Browser.errors`).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field

from ..domain.errors import JewelError

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
QUIET = [
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-extensions",
    "--mute-audio",
    "--disable-quic",
]
"""No connections of its own: this machine's network is closed, and a product run makes none."""
GL = {
    "swiftshader": ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
    "hardware": ["--ignore-gpu-blocklist", "--enable-gpu-rasterization", "--use-angle=default"],
}


def executable() -> str:
    """The system Chromium, or a :class:`JewelError` saying how to get it."""
    env = os.environ.get("JEWEL_MIRROR_CHROMIUM")
    if env:
        if os.path.isfile(env) and os.access(env, os.X_OK):
            return env
        raise JewelError("JEWEL_MIRROR_CHROMIUM", env, "the path of a Chromium executable")
    for name in BROWSERS:
        hit = shutil.which(name)
        if hit:
            return hit
    raise JewelError(
        "chromium",
        None,
        "Debian's chromium package on the PATH (apt-get install chromium; "
        "make setup installs it), or JEWEL_MIRROR_CHROMIUM",
    )


@dataclass
class Message:
    type: str
    text: str
    location: str = ""

    def __str__(self) -> str:
        return f"[{self.type}] {self.text}" + (f" ({self.location})" if self.location else "")


@dataclass
class Browser:
    """One headless Chromium with one page; ``with Browser() as b: b.page.goto(url)``."""

    gl: str = "swiftshader"
    viewport: tuple[int, int] = (1280, 800)
    console: list[Message] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)

    def __enter__(self):
        try:
            from playwright.sync_api import sync_playwright
        except ImportError:
            raise JewelError(
                "playwright", None, "the playwright package (requirements.txt; make setup " "installs it)"
            ) from None
        if self.gl not in GL:
            raise JewelError("--gl", self.gl, " or ".join(GL))
        path = executable()
        self._pw = sync_playwright().start()
        try:
            self._browser = self._pw.chromium.launch(
                executable_path=path, headless=True, args=["--no-sandbox", *QUIET, *GL[self.gl]]
            )
            self.page = self._browser.new_page(viewport={"width": self.viewport[0], "height": self.viewport[1]})
        except Exception:
            self._pw.stop()
            raise
        self.version = self._browser.version
        self.page.on("console", self._on_console)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.set_default_timeout(180_000)
        return self

    def _on_console(self, msg) -> None:
        loc = msg.location or {}
        where = f"{loc.get('url', '')}:{loc.get('lineNumber', '')}" if loc.get("url") else ""
        self.console.append(Message(msg.type, msg.text, where))

    def __exit__(self, *exc):
        try:
            self._browser.close()
        finally:
            self._pw.stop()
        return False

    def console_errors(self) -> list[str]:
        """What the page reported as errors: uncaught exceptions and console errors."""
        return self.errors + [str(m) for m in self.console if m.type == "error"]
