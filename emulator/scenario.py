"""Scenario files (TOML): loading, `--set` overrides, validation with one clear error, typed result.

Top-level keys `name`, `duration_s`, `tick_s`, `seed`, `controller`, `coupling`, `isolation` (plus
`clock` and `description`), physics tables (`[motor1]`, `[motor2]`, `[inverter]`, `[mechanics]`,
`[vehicle]`, `[sensors]`, `[plant]`) validated by the physics layer, bench tables validated here
(`[steering]`, `[[load]]`, `[supervisor]`, `[ecu]`, `[bench]`) and the fault schedule `[[faults]]`
(docs/scenarios.md). Every error names the bad key and what is allowed; the CLI turns it into one line,
exit 2. The result is a frozen `Scenario` of frozen dataclasses, validated once, which the nodes are
built from; `Scenario.data` is the same thing as a resolved dict (what `scenario.toml` holds).
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from emulator.errors import UsageError
from emulator.physics.parameters import STEERING_WHEEL_TO_MOTOR_RATIO, PlantParams
from emulator.protocol.bench import FAULTABLE_NODES

CONTROLLERS = ("pi", "stsmc", "hinf", "sade-stsmc")
COUPLINGS = ("none", "pid", "fuzzy-pid")
ISOLATIONS = ("oracle", "detected")
CLOCKS = ("lockstep", "realtime")
STEERING_KINDS = ("step", "dlc", "hold")
STSMC_DISCRETISATIONS = ("explicit", "implicit")
GATE_FAULT = "gate_open"
FRAME_FAULTS = ("frame_drop", "frame_corrupt", "frame_wrong_value", "frame_delay", "frame_repeat")
NODE_FAULTS = ("node_kill", "node_freeze")
FAULT_KINDS = (GATE_FAULT, *FRAME_FAULTS, *NODE_FAULTS)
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


@dataclass(frozen=True)
class SteeringConfig:
    """`[steering]`: the driver's steering-wheel input."""

    kind: str = "step"  #: "step" (t0_s, angle_deg), "dlc" (ISO 3888-1 with a driver model), "hold"
    t0_s: float = 0.0  #: step time, s
    angle_deg: float = 45.0  #: steering-wheel step height, deg (45 deg = 720 deg at the motor)
    ratio: float = STEERING_WHEEL_TO_MOTOR_RATIO  #: motor angle / steering-wheel angle


@dataclass(frozen=True)
class SupervisorConfig:
    """`[supervisor]`: the angle cascade, the E2E watch of the ECUs and the load transfer."""

    status_timeout_ticks: int = 10  #: ECU status E2E timeout before the ECU is declared lost, ticks
    transfer_steps: int = 11  #: logarithmic load transfer steps (paper eq. 10: n = 11)
    transfer_duration_s: float = 0.05  #: time over which the transfer runs, s (paper: 0.15 -> 0.2 s)
    speed_bandwidth_hz: float = 20.0  #: motor speed loop crossover of the angle cascade, Hz
    max_speed_rad_s: float = 150.0  #: motor speed limit of the angle cascade, rad/s
    max_rate_rad_s: float = 0.0  #: rate limit of the motor angle reference, rad/s (0 = none)
    prefilter_s: float = 0.0  #: first-order prefilter of the motor angle reference, s (0 = none)
    current_limit_a: float = 40.0  #: q-current demand limit per motor, A (the motors' peak rating)


@dataclass(frozen=True)
class EcuConfig:
    """`[ecu]`: both motor ECUs."""

    command_timeout_ticks: int = 10  #: SUP_MotorCmd E2E timeout -> all gates off, ticks
    peer_timeout_ticks: int = 5  #: peer status timeout -> coupling off (hold before that), ticks
    detector: bool = True  #: run the open-switch detector on the sampled currents
    stsmc_discretisation: str = "explicit"  #: "explicit" (the paper's sat(s/phi) form) or "implicit"


@dataclass(frozen=True)
class BenchConfig:
    """`[bench]`: how the bench runs the nodes."""

    lockstep_timeout_s: float = 0.5  #: wall time a lockstep node waits for a frame before holding it


@dataclass(frozen=True)
class LoadStep:
    """One `[[load]]` entry: an external load torque on one motor or both, ramped in over `ramp_s`."""

    t_s: float  #: start time, s (key `t`)
    motor: int | str  #: 1, 2 or "both"
    torque_nm: float  #: load torque at the motor shaft, N m
    ramp_s: float = 0.0  #: ramp time, s (0 = a step)


@dataclass(frozen=True)
class FaultSpec:
    """One `[[faults]]` entry. Which optional fields a kind uses: gate_open `motor`, `switches`;
    frame_* `message`, `duration_s` (0 = one frame), `delay_ticks` (frame_delay), `signal`, `value`
    (frame_wrong_value); node_kill / node_freeze `node`, `duration_s` (freeze)."""

    t_s: float  #: when, s (key `t`); after the end of the run it never happens
    kind: str
    motor: int | None = None
    switches: tuple[str, ...] = ()
    message: str | None = None
    node: str | None = None
    duration_s: float = 0.0
    delay_ticks: int = 1
    signal: str | None = None
    value: float | None = None

    @property
    def is_gate_fault(self) -> bool:
        return self.kind == GATE_FAULT

    @property
    def is_frame_fault(self) -> bool:
        return self.kind in FRAME_FAULTS

    @property
    def is_node_fault(self) -> bool:
        return self.kind in NODE_FAULTS


def _field_defaults(cls: type) -> dict[str, Any]:
    return {f.name: f.default for f in fields(cls)}


#: the bench tables: TOML table name -> its dataclass
BENCH_TABLES: dict[str, type] = {
    "steering": SteeringConfig,
    "supervisor": SupervisorConfig,
    "ecu": EcuConfig,
    "bench": BenchConfig,
}
LOAD_ENTRY_KEYS = ("t", "motor", "torque_nm", "ramp_s")
FAULT_KEYS = {"t", "kind", "motor", "switch", "switches", "message", "node", "duration_s"} | {
    "delay_ticks",
    "signal",
    "value",
}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: typed tables for the nodes, and `data`, the same as a resolved dict."""

    name: str
    description: str
    duration_s: float  #: run length, s
    tick_s: float  #: the bench tick (CAN cycle and current-loop period), s
    seed: int
    controller: str
    coupling: str
    isolation: str
    clock: str
    plant: PlantParams
    steering: SteeringConfig
    supervisor: SupervisorConfig
    ecu: EcuConfig
    bench: BenchConfig
    load: tuple[LoadStep, ...]
    faults: tuple[FaultSpec, ...]
    data: dict[str, Any] = field(compare=False, repr=False)
    source: str = ""

    @property
    def n_ticks(self) -> int:
        """Ticks in the run: round(duration_s / tick_s)."""
        return int(round(self.duration_s / self.tick_s))

    def tick_of(self, t_s: float) -> int:
        """The bench tick of time t_s."""
        return int(round(t_s / self.tick_s))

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
        merged[key] = float(value) if isinstance(default, float) else value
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
        if kind == GATE_FAULT:
            _motor_of(f"{where}.motor", entry.get("motor"), allow_both=False)
            switches = entry.get("switches", [entry["switch"]] if "switch" in entry else None)
            if not switches:
                raise UsageError(f"{where}: gate_open needs 'switch' (one of {', '.join(SWITCHES)})")
            for s in switches:
                _check_enum(f"{where}.switch", s, SWITCHES)
            fault["switches"] = list(switches)
            fault.pop("switch", None)
        elif kind in FRAME_FAULTS:
            if not isinstance(entry.get("message"), str):
                raise UsageError(f"{where}: {kind} needs 'message' (a message name of dbc/)")
            _check_number(f"{where}.duration_s", entry.get("duration_s", 0.0))
            fault.setdefault("duration_s", 0.0)
            if "delay_ticks" in entry:
                _check_number(f"{where}.delay_ticks", entry["delay_ticks"], integer=True)
        elif kind in NODE_FAULTS:
            _check_enum(f"{where}.node", entry.get("node"), FAULTABLE_NODES)
            fault.setdefault("duration_s", 0.0)
        out.append(fault)
    return sorted(out, key=lambda e: e["t"])


def _fault_spec(fault: dict[str, Any]) -> FaultSpec:
    return FaultSpec(
        t_s=fault["t"],
        kind=fault["kind"],
        motor=fault.get("motor"),
        switches=tuple(fault.get("switches", ())),
        message=fault.get("message"),
        node=fault.get("node"),
        duration_s=float(fault.get("duration_s", 0.0)),
        delay_ticks=int(fault.get("delay_ticks", 1)),
        signal=fault.get("signal"),
        value=fault.get("value"),
    )


def _load_step(entry: dict[str, Any]) -> LoadStep:
    return LoadStep(
        t_s=entry["t"], motor=entry["motor"], torque_nm=entry["torque_nm"], ramp_s=entry["ramp_s"]
    )


def validate(raw: dict[str, Any], source: str = "") -> Scenario:
    """Check every key and value; fill in the defaults; return the resolved scenario."""
    known = set(TOP_DEFAULTS) | set(PHYSICS_TABLES) | set(BENCH_TABLES) | {"load", "faults"}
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

    plant, physics_tables = resolve_physics_tables({k: raw.get(k) for k in PHYSICS_TABLES})
    data.update(physics_tables)
    tables = {
        name: cls(**_merge_table(name, raw.get(name), _field_defaults(cls)))
        for name, cls in BENCH_TABLES.items()
    }
    _check_enum("steering.kind", tables["steering"].kind, STEERING_KINDS)
    _check_enum("ecu.stsmc_discretisation", tables["ecu"].stsmc_discretisation, STSMC_DISCRETISATIONS)
    data.update({name: asdict(table) for name, table in tables.items()})
    data["load"] = _validate_load(raw.get("load"))
    data["faults"] = _validate_faults(raw.get("faults"))
    return Scenario(
        name=data["name"],
        description=data["description"],
        duration_s=data["duration_s"],
        tick_s=data["tick_s"],
        seed=int(data["seed"]),
        controller=data["controller"],
        coupling=data["coupling"],
        isolation=data["isolation"],
        clock=data["clock"],
        plant=plant,
        steering=tables["steering"],
        supervisor=tables["supervisor"],
        ecu=tables["ecu"],
        bench=tables["bench"],
        load=tuple(_load_step(e) for e in data["load"]),
        faults=tuple(_fault_spec(f) for f in data["faults"]),
        data=data,
        source=source,
    )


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
