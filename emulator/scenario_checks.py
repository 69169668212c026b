"""Checks of scenario values, each failing with one line that names the key and what is allowed."""

from __future__ import annotations

import math
from typing import Any

from emulator.errors import UsageError


def check_enum(where: str, value: Any, allowed: tuple) -> None:
    if value not in allowed:
        raise UsageError(
            f"{where} = {value!r} is not allowed; allowed values: {', '.join(map(str, allowed))}"
        )


def check_number(where: str, value: Any, *, positive: bool = False, integer: bool = False) -> None:
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type or not math.isfinite(value):
        raise UsageError(f"{where} must be a finite {'integer' if integer else 'number'}, got {value!r}")
    if positive and value <= 0:
        raise UsageError(f"{where} must be > 0, got {value!r}")


def merge_table(where: str, given: Any, defaults: dict[str, Any]) -> dict[str, Any]:
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise UsageError(f"[{where}] must be a table")
    unknown = sorted(set(given) - set(defaults))
    if unknown:
        raise UsageError(f"unknown key '{where}.{unknown[0]}'; allowed keys: {', '.join(sorted(defaults))}")
    merged = dict(defaults)
    for key, value in given.items():
        default = defaults[key]
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise UsageError(f"{where}.{key} must be true or false, got {value!r}")
        elif isinstance(default, (int, float)):
            check_number(f"{where}.{key}", value, integer=isinstance(default, int))
        elif isinstance(default, str) and not isinstance(value, str):
            raise UsageError(f"{where}.{key} must be a string, got {value!r}")
        merged[key] = float(value) if isinstance(default, float) else value
    return merged


def motor_of(where: str, value: Any, *, allow_both: bool) -> Any:
    allowed = (1, 2, "both") if allow_both else (1, 2)
    check_enum(where, value, allowed)
    return value


def array_of_tables(name: str, entries: Any, allowed: set[str]):
    """(where, entry) of a `[[name]]` array, each entry checked to be a table with only `allowed` keys."""
    if entries is None:
        return
    if not isinstance(entries, list):
        raise UsageError(f"[[{name}]] must be an array of tables")
    for i, entry in enumerate(entries):
        where = f"{name}[{i}]"
        if not isinstance(entry, dict):
            raise UsageError(f"{where} must be a table")
        unknown = sorted(set(entry) - allowed)
        if unknown:
            raise UsageError(
                f"unknown key '{where}.{unknown[0]}'; allowed keys: {', '.join(sorted(allowed))}"
            )
        yield where, entry
