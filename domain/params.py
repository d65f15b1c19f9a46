# SPDX-License-Identifier: GPL-3.0-or-later
"""Parameter descriptions: the one source of truth for a value's type, default and valid range.

Cut proportions, mount dimensions and jewel fields are all described by :class:`Param`. From
these descriptions come the published JSON Schema, the validation of configuration files (with
messages that name the field and its range), and the Blender properties and panels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import JewelError


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    minimum: float | None = None
    maximum: float | None = None
    unit: str = ""
    description: str = ""
    choices: tuple[str, ...] | None = None
    """Allowed values of an enumeration (``type == "choice"``)."""
    type: str = "float"
    """``"float"``, ``"int"``, ``"choice"`` or ``"bool"``."""
    optional: bool = False
    """``None`` is accepted (and is then the default): the description says what it means."""

    @property
    def kind(self) -> str:
        """``"enum"``, ``"bool"``, ``"int"`` or ``"float"``."""
        return "enum" if self.type == "choice" or self.choices is not None else self.type

    def expected(self) -> str:
        if self.optional:
            return (
                Param(self.name, 0, self.minimum, self.maximum, self.unit, "", self.choices, self.type).expected()
                + " or null"
            )
        if self.kind == "enum":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        noun = "an integer" if self.kind == "int" else "a number"
        unit = f" {self.unit}" if self.unit else ""
        low = "-inf" if self.minimum is None else f"{self.minimum:g}"
        high = "inf" if self.maximum is None else f"{self.maximum:g}"
        return f"{noun} in [{low}, {high}]{unit}"

    def validate(self, value: Any, field: str) -> Any:
        """Return ``value`` converted to this parameter's type, or raise :class:`JewelError`.

        Nothing is clamped: a value outside the range is refused.
        """
        kind = self.kind
        if value is None and self.optional:
            return None
        if kind == "enum":
            if not isinstance(value, str) or value not in self.choices:
                raise JewelError(field, value, self.expected())
            return value
        if kind == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise JewelError(field, value, self.expected())
            return bool(value)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
            raise JewelError(field, value, self.expected())
        if not math.isfinite(value):
            raise JewelError(field, value, self.expected())
        if kind == "int" and not float(value).is_integer():
            raise JewelError(field, value, self.expected())
        if (self.minimum is not None and value < self.minimum) or (self.maximum is not None and value > self.maximum):
            raise JewelError(field, value, self.expected())
        return int(value) if kind == "int" else float(value)

    def json_schema(self) -> dict:
        """This parameter as a JSON Schema fragment."""
        kind = self.kind
        schema: dict[str, Any] = {"default": self.default}
        if self.description:
            unit = f" [{self.unit}]" if self.unit else ""
            schema["description"] = self.description + unit
        if kind == "enum":
            schema["enum"] = list(self.choices)
        elif kind == "bool":
            schema["type"] = "boolean"
        else:
            schema["type"] = "integer" if kind == "int" else "number"
            if self.optional:
                schema["type"] = [schema["type"], "null"]
            if self.minimum is not None:
                schema["minimum"] = self.minimum
            if self.maximum is not None:
                schema["maximum"] = self.maximum
        return schema


def validate_params(values: Any, params: dict[str, Param], field: str = "") -> dict[str, Any]:
    """Check a mapping of values against ``params``; return it completed with defaults.

    Errors name ``field.name`` (just ``name`` when ``field`` is empty)."""

    def where(name: str) -> str:
        return f"{field}.{name}" if field else name

    if values is None:
        values = {}
    if not isinstance(values, Mapping):
        raise JewelError(field or "(parameters)", values, "an object of parameters")
    unknown = sorted(set(values) - set(params))
    if unknown:
        raise JewelError(where(unknown[0]), values[unknown[0]], "one of the parameters " + ", ".join(sorted(params)))
    return {name: p.validate(values[name], where(name)) if name in values else p.default for name, p in params.items()}
