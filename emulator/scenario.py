"""Scenario files (TOML): loading, `--set` overrides, validation with one clear error, resolved dump.

The schema is CONTRACTS.md's: top-level keys `name`, `duration_s`, `tick_s`, `seed`, `controller`,
`coupling`, `isolation` (plus `clock` and `description`), physics tables (`[motor1]`, `[motor2]`,
`[inverter]`, `[mechanics]`, `[vehicle]`, `[sensors]`, `[plant]`) validated by the physics layer, bench
tables validated here (`[steering]`, `[[load]]`, `[supervisor]`, `[ecu]`, `[bench]`) and the fault schedule
`[[faults]]`. Every error names the bad key and what is allowed; the CLI turns it into one line, exit 2.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from emulator.errors import UsageError

CONTROLLERS = ("pi", "stsmc", "hinf", "sade-stsmc")
COUPLINGS = ("none", "pid", "fuzzy-pid")
ISOLATIONS = ("oracle", "detected")
CLOCKS = ("lockstep", "realtime")
FAULT_KINDS = (
    "gate_open",
    "frame_drop",
    "frame_corrupt",
    "frame_wrong_value",
    "frame_delay",
    "frame_repeat",
    "node_kill",
    "node_freeze",
)
SWITCHES = ("S1", "S2", "S3", "S4", "S5", "S6")

#: top-level scalar keys: name -> default
TOP_DEFAULTS: dict[str, Any] = {
    "name": "unnamed",
    "description": "",
    "duration_s": 1.0,
    "tick_s": 1e-3,
    "seed": 0,
    "controller": "sade-stsmc",
    "coupling": "fuzzy-pid",
    "isolation": "detected",
    "clock": "lockstep",
}
PHYSICS_TABLES = ("motor1", "motor2", "inverter", "mechanics", "vehicle", "sensors", "plant")

STEERING_DEFAULTS: dict[str, Any] = {
    "kind": "step",  # "step" (t0_s, angle_deg), "dlc" (ISO 3888-1 with a driver model), "hold"
    "t0_s": 0.0,  # step time, s
    "angle_deg": 45.0,  # steering-wheel step height, deg (45 deg = 720 deg at the motor)
    "ratio": 16.0,  # motor angle / steering-wheel angle (paper: 45 deg -> 720 deg)
}
SUPERVISOR_DEFAULTS: dict[str, Any] = {
    "status_timeout_ticks": 10,  # ECU status E2E timeout before the ECU is declared lost, ticks
    "transfer_steps": 11,  # logarithmic load transfer steps (paper eq. 10: n = 11)
    "transfer_duration_s": 0.05,  # time over which the transfer runs (paper: 0.15 -> 0.2 s)
    "speed_bandwidth_hz": 20.0,  # motor speed loop crossover of the angle cascade, Hz
    "max_speed_rad_s": 150.0,  # motor speed limit of the angle cascade, rad/s
    "max_rate_rad_s": 0.0,  # rate limit of the motor angle reference, rad/s (0 = none)
    "prefilter_s": 0.0,  # first-order prefilter of the motor angle reference, s (0 = none)
    "current_limit_a": 40.0,  # q-current demand limit per motor, A (the motors' peak rating)
}
ECU_DEFAULTS: dict[str, Any] = {
    "command_timeout_ticks": 10,  # SUP_MotorCmd E2E timeout -> all gates off
    "peer_timeout_ticks": 5,  # peer status timeout -> coupling off (hold before that)
    "detector": True,  # run the open-switch detector on the sampled currents
    "stsmc_discretisation": "explicit",  # "explicit" (the paper's sat(s/phi) form) or "implicit"
}
BENCH_DEFAULTS: dict[str, Any] = {
    "lockstep_timeout_s": 0.5,  # wall time a lockstep node waits for a frame before holding it
}
LOAD_ENTRY_KEYS = {"t": float, "motor": object, "torque_nm": float, "ramp_s": float}
FAULT_KEYS = {
    "t",
    "kind",
    "motor",
    "switch",
    "switches",
    "message",
    "node",
    "duration_s",
    "every",
    "count",
    "delay_ticks",
    "signal",
    "value",
    "name",
}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. `data` is the fully resolved dict (what `scenario.toml` holds)."""

    data: dict[str, Any]
    source: str = ""

    def __getattr__(self, key: str) -> Any:  # top-level keys as attributes
        data = object.__getattribute__(self, "data")
        if key in data:
            return data[key]
        raise AttributeError(key)

    @property
    def n_ticks(self) -> int:
        return int(round(self.data["duration_s"] / self.data["tick_s"]))

    def table(self, name: str) -> dict[str, Any]:
        return self.data.get(name, {})

    def to_toml(self) -> str:
        import tomli_w

        return tomli_w.dumps(self.data)


def parse_value(text: str) -> Any:
    """A `--set` value: a TOML literal (number, bool, string, array) or else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(raw: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    data = copy.deepcopy(raw)
    for item in overrides:
        if "=" not in item:
            raise UsageError(f"--set expects KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise UsageError(f"--set: bad key {key!r}")
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise UsageError(f"--set: {key!r}: {part!r} is not a table")
        node[parts[-1]] = parse_value(value.strip())
    return data


def _check_enum(where: str, value: Any, allowed: tuple) -> None:
    if value not in allowed:
        raise UsageError(
            f"{where} = {value!r} is not allowed; allowed values: {', '.join(map(str, allowed))}"
        )


def _check_number(where: str, value: Any, *, positive: bool = False, integer: bool = False) -> None:
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type or not math.isfinite(value):
        raise UsageError(f"{where} must be a finite {'integer' if integer else 'number'}, got {value!r}")
    if positive and value <= 0:
        raise UsageError(f"{where} must be > 0, got {value!r}")


def _merge_table(where: str, given: Any, defaults: dict[str, Any]) -> dict[str, Any]:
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
            _check_number(f"{where}.{key}", value, integer=isinstance(default, int))
        elif isinstance(default, str) and not isinstance(value, str):
            raise UsageError(f"{where}.{key} must be a string, got {value!r}")
        merged[key] = value
    return merged


def _motor_of(where: str, value: Any, *, allow_both: bool) -> Any:
    allowed = (1, 2, "both") if allow_both else (1, 2)
    _check_enum(where, value, allowed)
    return value


def _array_of_tables(name: str, entries: Any, allowed: set[str]):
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


def _validate_load(entries: Any) -> list[dict[str, Any]]:
    out = []
    for where, entry in _array_of_tables("load", entries, set(LOAD_ENTRY_KEYS)):
        for key in ("t", "torque_nm"):
            if key not in entry:
                raise UsageError(f"{where} needs '{key}'")
            _check_number(f"{where}.{key}", entry[key])
        ramp = entry.get("ramp_s", 0.0)
        _check_number(f"{where}.ramp_s", ramp)
        motor = _motor_of(f"{where}.motor", entry.get("motor", "both"), allow_both=True)
        out.append(
            {
                "t": float(entry["t"]),
                "motor": motor,
                "torque_nm": float(entry["torque_nm"]),
                "ramp_s": float(ramp),
            }
        )
    return sorted(out, key=lambda e: e["t"])


def _validate_faults(entries: Any) -> list[dict[str, Any]]:
    out = []
    for where, entry in _array_of_tables("faults", entries, FAULT_KEYS):
        if "t" not in entry or "kind" not in entry:
            raise UsageError(f"{where} needs 't' and 'kind'")
        _check_number(f"{where}.t", entry["t"])
        if entry["t"] < 0:  # a fault after the end of the run is allowed: it never happens
            raise UsageError(f"{where}.t = {entry['t']} must be >= 0 s")
        kind = entry["kind"]
        _check_enum(f"{where}.kind", kind, FAULT_KINDS)
        fault = dict(entry)
        fault["t"] = float(entry["t"])
        if kind == "gate_open":
            _motor_of(f"{where}.motor", entry.get("motor"), allow_both=False)
            switches = entry.get("switches", [entry["switch"]] if "switch" in entry else None)
            if not switches:
                raise UsageError(f"{where}: gate_open needs 'switch' (one of {', '.join(SWITCHES)})")
            for s in switches:
                _check_enum(f"{where}.switch", s, SWITCHES)
            fault["switches"] = list(switches)
            fault.pop("switch", None)
        elif kind.startswith("frame_"):
            if not isinstance(entry.get("message"), str):
                raise UsageError(f"{where}: {kind} needs 'message' (a message name of dbc/)")
            _check_number(f"{where}.duration_s", entry.get("duration_s", 0.0))
            fault.setdefault("duration_s", 0.0)
        elif kind in ("node_kill", "node_freeze"):
            _check_enum(f"{where}.node", entry.get("node"), ("ecu1", "ecu2", "supervisor"))
            fault.setdefault("duration_s", 0.0)
        out.append(fault)
    return sorted(out, key=lambda e: e["t"])


def validate(raw: dict[str, Any], source: str = "") -> Scenario:
    """Check every key and value; fill in the defaults; return the resolved scenario."""
    known = (
        set(TOP_DEFAULTS) | set(PHYSICS_TABLES) | {"steering", "load", "supervisor", "ecu", "bench", "faults"}
    )
    unknown = sorted(set(raw) - known)
    if unknown:
        raise UsageError(f"unknown key '{unknown[0]}'; allowed top-level keys: {', '.join(sorted(known))}")
    data: dict[str, Any] = {}
    for key, default in TOP_DEFAULTS.items():
        value = raw.get(key, default)
        if isinstance(default, str) and not isinstance(value, str):
            raise UsageError(f"{key} must be a string, got {value!r}")
        data[key] = value
    _check_number("duration_s", data["duration_s"], positive=True)
    _check_number("tick_s", data["tick_s"], positive=True)
    if not 5e-5 <= data["tick_s"] <= 2e-3:
        raise UsageError(f"tick_s = {data['tick_s']} is outside 5e-05..0.002 s")
    _check_number("seed", data["seed"], integer=True)
    _check_enum("controller", data["controller"], CONTROLLERS)
    _check_enum("coupling", data["coupling"], COUPLINGS)
    _check_enum("isolation", data["isolation"], ISOLATIONS)
    _check_enum("clock", data["clock"], CLOCKS)
    data["duration_s"] = float(data["duration_s"])
    data["tick_s"] = float(data["tick_s"])

    from emulator.physics_config import resolve_physics_tables

    data.update(resolve_physics_tables({k: raw.get(k) for k in PHYSICS_TABLES}))
    steering = _merge_table("steering", raw.get("steering"), STEERING_DEFAULTS)
    _check_enum("steering.kind", steering["kind"], ("step", "dlc", "hold"))
    data["steering"] = steering
    data["supervisor"] = _merge_table("supervisor", raw.get("supervisor"), SUPERVISOR_DEFAULTS)
    data["ecu"] = _merge_table("ecu", raw.get("ecu"), ECU_DEFAULTS)
    _check_enum("ecu.stsmc_discretisation", data["ecu"]["stsmc_discretisation"], ("explicit", "implicit"))
    data["bench"] = _merge_table("bench", raw.get("bench"), BENCH_DEFAULTS)
    data["load"] = _validate_load(raw.get("load"))
    data["faults"] = _validate_faults(raw.get("faults"))
    return Scenario(data=data, source=source)


def load(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override and validate a scenario file. Raises UsageError with one clear line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"scenario file not found: {path}") from None
    except OSError as exc:
        raise UsageError(f"cannot read scenario {path}: {exc.strerror}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{path}: not valid TOML: {exc}") from None
    raw = apply_overrides(raw, overrides or [])
    try:
        return validate(raw, source=str(path))
    except UsageError as exc:
        raise UsageError(f"{path}: {exc}") from None
