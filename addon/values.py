# SPDX-License-Identifier: GPL-3.0-or-later
"""Values between the domain and Blender properties, and the switch that holds back the
properties' update callbacks while a jewel is written into them (no ``bpy``)."""

from __future__ import annotations

from ..domain.params import Param

UPDATES = {"suspended": 0}


class suspended_updates:
    """Context manager: set many properties without regenerating after each one."""

    def __enter__(self):
        UPDATES["suspended"] += 1

    def __exit__(self, *exc):
        UPDATES["suspended"] -= 1


OPTIONAL_SENTINEL = 0
"""An optional parameter (None allowed) shows as 0 in Blender: "0 = not set"."""


def blender_value(p: Param, value):
    """A domain value as stored in a Blender property."""
    return OPTIONAL_SENTINEL if p.optional and value is None else value


def param_value(p: Param, value):
    """A Blender property's value as the domain value."""
    return None if p.optional and value == OPTIONAL_SENTINEL else value
