"""Dotted scenario keys: one path syntax for tables, arrays of tables and top-level keys, used by `--set
KEY=VALUE` (`emulator.scenario.apply_overrides`) and by campaign grids and `[set]` tables.

A key is parts joined by ``.``; each part names a table key, or, when the value there is an array (the
``[[faults]]`` and ``[[load]]`` arrays), is a 0-based index into it:

- ``controller``            top-level key;
- ``motor1.R``              key ``R`` of table ``[motor1]`` (created if the file has no such table);
- ``faults.0.switch``       key ``switch`` of the first ``[[faults]]`` entry (in file order);
- ``load.1.torque_nm``      key ``torque_nm`` of the second ``[[load]]`` entry.

An index must name an existing entry (a grid or `--set` cannot invent a fault: put it into the scenario); a
negative index counts from the end (``faults.-1.t``). Setting ``switch`` of a gate fault replaces a
``switches`` list the entry may hold, so that the entry names exactly the switch the grid gives.
"""

from __future__ import annotations

import copy
from typing import Any

from emulator.errors import UsageError


def _index(label: str, part: str, array: list) -> int:
    try:
        i = int(part)
    except ValueError:
        raise UsageError(
            f"{label}: {part!r} must be an index into an array of {len(array)} entries (e.g. faults.0.t)"
        ) from None
    if not -len(array) <= i < len(array):
        raise UsageError(f"{label}: index {i} is outside the scenario's {len(array)} entries")
    return i


def set_key(raw: dict[str, Any], key: str, value: Any, what: str = "grid key") -> dict[str, Any]:
    """A copy of ``raw`` with the dotted ``key`` set to ``value``; errors name it as ``what`` (e.g. "--set")."""
    parts = key.split(".")
    label = f"{what} {key!r}"
    if not all(p.strip() for p in parts):
        raise UsageError(f"{label}: empty part")
    data = copy.deepcopy(raw)
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            node = node[_index(label, part, node)]
        else:
            if part not in node and parts[depth + 1].lstrip("-").isdigit():
                raise UsageError(f"{label}: the scenario has no {part!r} entries to index")
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, (dict, list)):
                where = ".".join(parts[: depth + 1])
                raise UsageError(f"{label}: {where!r} is a value, not a table or an array")
            node = nxt
        if not isinstance(node, (dict, list)):
            raise UsageError(f"{label}: {part!r} does not hold a table")
    last = parts[-1]
    if isinstance(node, list):
        node[_index(label, last, node)] = value
        return data
    node[last] = value
    if last == "switch":
        node.pop("switches", None)
    elif last == "switches":
        node.pop("switch", None)
    return data
