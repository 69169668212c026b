"""Scenario tables <-> the physics layer's parameter dataclasses (one place for the conversion)."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from emulator.errors import UsageError
from emulator.physics.parameters import PlantParams, plant_params_from_tables

_TABLES = ("motor1", "motor2", "inverter", "mechanics", "vehicle", "sensors")


def plant_params(data: dict[str, Any]) -> PlantParams:
    """The PlantParams of a resolved (or raw) scenario dict; bad values raise UsageError."""
    tables = {name: dict(data[name]) for name in (*_TABLES, "plant") if data.get(name)}
    try:
        params = plant_params_from_tables(tables)
        _check_discretisable(params)
    except (ValueError, TypeError, OverflowError) as exc:
        raise UsageError(" ".join(str(exc).split())) from None
    return params


def _check_discretisable(params: PlantParams) -> None:
    """The plant's mechanics discretise at its substep (the plant does it per step size when it runs): a
    parameter set that overflows it (e.g. J = 1e-303 kg m^2) is refused here, when the scenario loads."""
    from emulator.physics import mechanics

    A, B = mechanics.continuous_matrices(params.motor1, params.motor2, params.mechanics)
    try:
        mechanics.discretise(A, B, params.substep_s)
    except ValueError as exc:
        raise ValueError(f"[motor1] / [motor2] / [mechanics]: {exc}") from None


def resolve_physics_tables(raw: dict[str, Any]) -> tuple[PlantParams, dict[str, Any]]:
    """The PlantParams of the physics tables, and every table with every default filled in (for
    scenario.toml)."""
    for name, table in raw.items():
        if table is not None and not isinstance(table, dict):
            raise UsageError(f"[{name}] must be a table")
    params = plant_params({k: v for k, v in raw.items() if v})
    out = {name: asdict(getattr(params, name)) for name in _TABLES}
    given_sensors = raw.get("sensors") or {}
    for index, motor in enumerate(("motor1", "motor2"), start=1):
        # a motor's own sensor keys only where given: a scenario without them resolves as before
        if isinstance(given_sensors, dict) and given_sensors.get(motor):
            own = asdict(params.motor_sensors(index))
            out["sensors"][motor] = {key: own[key] for key in given_sensors[motor]}
    out["plant"] = {"substep_s": params.substep_s, "model": params.model}
    return params, out
