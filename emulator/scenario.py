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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from emulator.errors import UsageError
from emulator.physics.parameters import PlantParams
from emulator.protocol.bench import FAULTABLE_NODES
from emulator.scenario_checks import array_of_tables, check_enum, check_number, merge_table, motor_of
from emulator.scenario_tables import (  # re-exported: the typed tables are part of this API
    BENCH_TABLES,
    CLOCKS,
    CONTROLLERS,
    COUPLINGS,
    FAULT_KEYS,
    FAULT_KINDS,
    FRAME_FAULTS,
    GATE_FAULT,
    ISOLATIONS,
    LEGS,
    LOAD_ENTRY_KEYS,
    LOAD_SEMANTICS,
    NODE_FAULTS,
    PHYSICS_TABLES,
    STEERING_KINDS,
    STSMC_DISCRETISATIONS,
    SWITCHES,
    TOP_DEFAULTS,
    BenchConfig,
    EcuConfig,
    FaultSpec,
    LoadStep,
    SteeringConfig,
    SupervisorConfig,
    _field_defaults,
)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: typed tables for the nodes, and `data`, the same as a resolved dict."""

    name: str
    description: str
    duration_s: float  #: run length, s
    tick_s: float  #: the bench tick (the CAN cycle; the current loop runs at `ecu.current_loop_hz`), s
    seed: int
    controller: str
    coupling: str
    isolation: str
    clock: str
    load_semantics: str  #: "shaft" (loads stay on the shafts) or "paper" (eq. 10 moves them at a gate fault)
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
    def io_per_tick(self) -> int:
        """Io periods (current-loop samples) per CAN tick: current_loop_hz * tick_s (1 = single-rate)."""
        return int(round(self.ecu.current_loop_hz * self.tick_s))

    @property
    def io_s(self) -> float:
        """The io period (current-loop sample time), s."""
        return self.tick_s / self.io_per_tick

    @property
    def n_ticks(self) -> int:
        """Ticks in the run: round(duration_s / tick_s)."""
        return int(round(self.duration_s / self.tick_s))

    def tick_of(self, t_s: float) -> int:
        """The bench tick of time t_s."""
        return int(round(t_s / self.tick_s))

    @property
    def realtime_slip_after_s(self) -> float | None:
        """Realtime lateness (s) from which the plant's clock slips (`[bench] realtime_slip_after_ticks`);
        None: it never slips."""
        ticks = self.bench.realtime_slip_after_ticks
        return ticks * self.tick_s if ticks > 0 else None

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
    """``raw`` with every ``KEY=VALUE`` applied in order (the dotted keys of :mod:`emulator.scenario_keys`:
    tables, and 0-based indices into ``[[faults]]`` / ``[[load]]``); ``raw`` itself is not changed."""
    from emulator.scenario_keys import set_key

    data = copy.deepcopy(raw)
    for item in overrides:
        if "=" not in item:
            raise UsageError(f"--set expects KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        data = set_key(data, key.strip(), parse_value(value.strip()), what="--set")
    return data


def _validate_load(entries: Any) -> list[dict[str, Any]]:
    out = []
    for where, entry in array_of_tables("load", entries, set(LOAD_ENTRY_KEYS)):
        for key in ("t", "torque_nm"):
            if key not in entry:
                raise UsageError(f"{where} needs '{key}'")
            check_number(f"{where}.{key}", entry[key])
        ramp = entry.get("ramp_s", 0.0)
        check_number(f"{where}.ramp_s", ramp)
        motor = motor_of(f"{where}.motor", entry.get("motor", "both"), allow_both=True)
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
    for where, entry in array_of_tables("faults", entries, FAULT_KEYS):
        if "t" not in entry or "kind" not in entry:
            raise UsageError(f"{where} needs 't' and 'kind'")
        check_number(f"{where}.t", entry["t"])
        if entry["t"] < 0:  # a fault after the end of the run is allowed: it never happens
            raise UsageError(f"{where}.t = {entry['t']} must be >= 0 s")
        kind = entry["kind"]
        check_enum(f"{where}.kind", kind, FAULT_KINDS)
        fault = dict(entry)
        fault["t"] = float(entry["t"])
        if kind == GATE_FAULT:
            motor_of(f"{where}.motor", entry.get("motor"), allow_both=False)
            switches = entry.get("switches", [entry["switch"]] if "switch" in entry else None)
            if not switches or not isinstance(switches, list):
                targets = ", ".join((*SWITCHES, *LEGS))
                raise UsageError(f"{where}: gate_open needs 'switch' (one of {targets}) or a list 'switches'")
            expanded: list[str] = []
            for s in switches:
                check_enum(f"{where}.switch", s, (*SWITCHES, *LEGS))
                expanded += [x for x in LEGS.get(s, (s,)) if x not in expanded]
            fault["switches"] = expanded
            fault.pop("switch", None)
        elif kind in FRAME_FAULTS:
            if not isinstance(entry.get("message"), str):
                raise UsageError(f"{where}: {kind} needs 'message' (a message name of dbc/)")
            check_number(f"{where}.duration_s", entry.get("duration_s", 0.0))
            fault.setdefault("duration_s", 0.0)
            if "delay_ticks" in entry:
                check_number(f"{where}.delay_ticks", entry["delay_ticks"], integer=True)
        elif kind in NODE_FAULTS:
            check_enum(f"{where}.node", entry.get("node"), FAULTABLE_NODES)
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


#: most io periods per CAN tick (200 kHz at a 1 ms tick)
MAX_IO_PER_TICK = 200


def _resolve_current_loop(ecu: EcuConfig, tick_s: float, pwm_hz: float) -> EcuConfig:
    """`ecu.current_loop_hz` checked (a whole multiple of 1/tick_s, at most MAX_IO_PER_TICK of them) and
    resolved: 0 (the default) -> the PWM rate `pwm_hz`, as a real motor ECU samples its shunts and updates
    its duties once per PWM period; where the PWM rate is not a whole multiple of the CAN rate, the nearest
    one (at least the CAN rate, at most MAX_IO_PER_TICK io periods per tick; scenario.toml shows it)."""
    hz = ecu.current_loop_hz
    if hz == 0.0:
        per_tick_default = min(max(math.floor(pwm_hz * tick_s + 0.5), 1), MAX_IO_PER_TICK)  # halves up
        return replace(ecu, current_loop_hz=per_tick_default / tick_s)
    per_tick = hz * tick_s
    if hz < 0 or round(per_tick) < 1 or abs(per_tick - round(per_tick)) > 1e-6 * per_tick:
        raise UsageError(
            f"ecu.current_loop_hz = {hz:g} must be a whole multiple of the CAN rate 1/tick_s = {1 / tick_s:g} Hz"
        )
    if round(per_tick) > MAX_IO_PER_TICK:
        raise UsageError(f"ecu.current_loop_hz = {hz:g}: at most {MAX_IO_PER_TICK} io periods per tick_s")
    return replace(ecu, current_loop_hz=round(per_tick) / tick_s)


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
    check_number("duration_s", data["duration_s"], positive=True)
    check_number("tick_s", data["tick_s"], positive=True)
    if not 5e-5 <= data["tick_s"] <= 2e-3:
        raise UsageError(f"tick_s = {data['tick_s']} is outside 5e-05..0.002 s")
    check_number("seed", data["seed"], integer=True)
    if data["seed"] < 0:  # numpy's generators take a non-negative seed
        raise UsageError(f"seed must be >= 0, got {data['seed']!r}")
    check_enum("controller", data["controller"], CONTROLLERS)
    check_enum("coupling", data["coupling"], COUPLINGS)
    check_enum("isolation", data["isolation"], ISOLATIONS)
    check_enum("clock", data["clock"], CLOCKS)
    data["duration_s"] = float(data["duration_s"])
    data["tick_s"] = float(data["tick_s"])

    from emulator.physics_config import resolve_physics_tables

    plant, physics_tables = resolve_physics_tables({k: raw.get(k) for k in PHYSICS_TABLES})
    data.update(physics_tables)
    tables = {
        name: cls(**merge_table(name, raw.get(name), _field_defaults(cls)))
        for name, cls in BENCH_TABLES.items()
    }
    check_enum("steering.kind", tables["steering"].kind, STEERING_KINDS)
    for key in ("speed_bandwidth_hz", "max_speed_rad_s", "current_limit_a"):
        check_number(f"supervisor.{key}", getattr(tables["supervisor"], key), positive=True)
    _check_duration(data["duration_s"], tables["bench"].max_duration_s)
    check_number("bench.realtime_slip_after_ticks", tables["bench"].realtime_slip_after_ticks)
    if tables["bench"].realtime_slip_after_ticks < 0:
        raise UsageError(
            f"bench.realtime_slip_after_ticks must be >= 0 (0 = never slip), got "
            f"{tables['bench'].realtime_slip_after_ticks!r}"
        )
    check_enum("ecu.stsmc_discretisation", tables["ecu"].stsmc_discretisation, STSMC_DISCRETISATIONS)
    check_number("ecu.leg_test_current_a", tables["ecu"].leg_test_current_a)
    if tables["ecu"].leg_test_current_a < 0:
        raise UsageError(f"ecu.leg_test_current_a must be >= 0, got {tables['ecu'].leg_test_current_a!r}")
    tables["ecu"] = _resolve_current_loop(tables["ecu"], data["tick_s"], plant.inverter.pwm_hz)
    _check_pi_bandwidth(tables["ecu"])
    _check_stsmc_gains(tables["ecu"], data["controller"])
    check_enum("load_semantics", data["load_semantics"], LOAD_SEMANTICS)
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
        load_semantics=data["load_semantics"],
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


def _check_pi_bandwidth(ecu: EcuConfig) -> None:
    """`ecu.pi_bandwidth_hz`: 0 (the common target) or a bandwidth the PI design can place at the current
    loop's sample time (dominant pole exp(-wb ts) >= 0.5, i.e. at most ln 2 / (2 pi ts))."""
    hz = ecu.pi_bandwidth_hz
    highest = math.log(2.0) * ecu.current_loop_hz / (2.0 * math.pi)
    if hz < 0 or hz > highest:
        raise UsageError(
            f"ecu.pi_bandwidth_hz = {hz:g} must be 0 (the common target) or in (0, {highest:.6g}] Hz at "
            f"ecu.current_loop_hz = {ecu.current_loop_hz:g}"
        )


def _check_stsmc_gains(ecu: EcuConfig, controller: str) -> None:
    """`ecu.stsmc_gamma` / `ecu.stsmc_beta`: 0 (the kind's own gains) or positive and finite, and only for
    a super-twisting law (a gain the PI or H-inf law would silently ignore is refused)."""
    for name in ("stsmc_gamma", "stsmc_beta"):
        value = getattr(ecu, name)
        if not (value == 0.0 or (math.isfinite(value) and value > 0.0)):
            raise UsageError(f"ecu.{name} = {value!r} must be 0 (the law's own gain) or a positive number")
        if value and controller not in ("stsmc", "sade-stsmc"):
            raise UsageError(
                f"ecu.{name} = {value!r} sets a super-twisting gain, but controller = {controller!r} has none "
                "(stsmc and sade-stsmc do)"
            )


def _check_duration(duration_s: float, limit_s: float) -> None:
    if not limit_s > 0:
        raise UsageError(f"bench.max_duration_s must be > 0, got {limit_s!r}")
    if duration_s > limit_s:
        raise UsageError(
            f"duration_s = {duration_s:g} s is above bench.max_duration_s = {limit_s:g} s "
            "(set bench.max_duration_s to allow a longer run)"
        )


def events_after_end(scenario: Scenario) -> list[str]:
    """Load steps and faults at or after the end of the run: they never happen and get no metrics; one
    phrase each, for the warning the commands print."""
    end = scenario.duration_s - 1e-12
    late = [f"load[{i}] at t = {e.t_s:g} s" for i, e in enumerate(scenario.load) if e.t_s >= end]
    return late + [
        f"faults[{i}] ({f.kind}) at t = {f.t_s:g} s" for i, f in enumerate(scenario.faults) if f.t_s >= end
    ]


def _parse(text: str, where: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise UsageError(f"{where}: nested too deeply") from None


def load(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override and validate a scenario file. Raises UsageError with one clear line, which blames
    `--set` when an override (not the file) holds the bad key or value."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"scenario file not found: {path}") from None
    except UnicodeDecodeError:
        raise UsageError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise UsageError(f"cannot read scenario {path}: {exc.strerror}") from None
    raw = _parse(text, str(path))
    overrides = overrides or []
    try:
        merged = apply_overrides(raw, overrides)
    except RecursionError:  # the file's tables (copied first) or an override's value
        where = f"{path}: nested too deeply" if _too_deep(raw) else "--set: value nested too deeply"
        raise UsageError(where) from None
    try:
        return validate(merged, source=str(path))
    except RecursionError:
        raise UsageError(f"{path}: nested too deeply") from None
    except UsageError as exc:
        if overrides and _blame_overrides(raw, str(exc)):
            raise UsageError(f"--set: {exc}") from None
        raise UsageError(f"{path}: {exc}") from None


def _too_deep(raw: dict[str, Any]) -> bool:
    try:
        copy.deepcopy(raw)
    except RecursionError:
        return True
    return False


def _blame_overrides(raw: dict[str, Any], message: str) -> bool:
    """True when the file alone does not give this error (so an override does)."""
    try:
        validate(raw)
    except UsageError as exc:
        return str(exc) != message
    except RecursionError:
        return False
    return True
