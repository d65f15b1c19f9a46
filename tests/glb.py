# SPDX-License-Identifier: GPL-3.0-or-later
"""Reading and editing a binary glTF's JSON chunk (the BIN chunk kept as it is), for tests that
check an export or feed the runtime a changed one."""

from __future__ import annotations

import json
import struct
from pathlib import Path

MAGIC, JSON_CHUNK = 0x46546C67, 0x4E4F534A


def _split(data: bytes) -> tuple[dict, bytes]:
    magic, version, _ = struct.unpack("<III", data[:12])
    assert magic == MAGIC and version == 2
    length, kind = struct.unpack("<II", data[12:20])
    assert kind == JSON_CHUNK
    return json.loads(data[20 : 20 + length]), data[20 + length :]


def read_json(path: Path) -> dict:
    """The glTF JSON of a ``.glb``."""
    return _split(Path(path).read_bytes())[0]


def edited(src: Path, dst: Path, edit) -> Path:
    """``src`` written to ``dst`` with its JSON changed by ``edit(doc)`` (in place)."""
    doc, rest = _split(Path(src).read_bytes())
    edit(doc)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + len(rest)
    Path(dst).write_bytes(struct.pack("<III", MAGIC, 2, total) + struct.pack("<II", len(js), JSON_CHUNK) + js + rest)
    return Path(dst)
