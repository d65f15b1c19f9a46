# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender's own output kept off the commands' progress lines (no ``bpy``).

Cycles and the image writer print their log (``Fra:1 Mem:... | Sample 8/16``, ``Saved: ...``,
``Time: ...``) on file descriptor 1 from C code, which ``sys.stdout`` does not see: every render
of the package runs inside :class:`quiet_stdout`, which points fd 1 at ``/dev/null`` meanwhile.
Our progress lines go to stderr and are kept; a command's result on stdout is printed outside
renders."""

from __future__ import annotations

import os
import sys


class quiet_stdout:
    """Context manager: file descriptor 1 goes to ``/dev/null`` inside it (nested uses are
    fine); ``sys.stdout`` is flushed before, so nothing printed earlier is lost."""

    def __enter__(self):
        try:
            sys.stdout.flush()
            self.saved = os.dup(1)
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 1)
            os.close(null)
        except OSError:
            self.saved = None
        return self

    def __exit__(self, *exc):
        if self.saved is not None:
            sys.stdout.flush()
            os.dup2(self.saved, 1)
            os.close(self.saved)
        return False
