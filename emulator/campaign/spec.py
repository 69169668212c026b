"""CAMPAIGN.toml: loading with one clear error per mistake, and the grid expansion into planned runs.

A campaign file holds

- ``base``: a scenario file, relative to the campaign file, else to the repository, else to the
  working directory;
- ``mode``: ``"offline"`` (default; ``sbw-hil offline``: the same nodes and trace, no bus) or
  ``"lockstep"`` (every node a thread on a python-can bus of its own, ``bus``, default ``"virtual"``; on
  socketcan or udp_multicast every node its own process, one run at a time); ``clock = "realtime"``
  (lockstep mode only) runs the bench on the realtime clock instead;
- ``seeds``: a list of ints (default: the base scenario's seed); every grid point runs once per seed;
- ``seed_spread`` (default false): when true a seed also draws the sensor noise and the motor parameter
  spread of :mod:`emulator.campaign.seeding` (what ``sbw-hil paper`` does), not only the noise sequence;
- ``[set]``: dotted keys (see :mod:`emulator.scenario_keys`) fixed for every run of the campaign;
- ``[grid]``: dotted keys, each with a list of values; the runs are the Cartesian product of the lists
  with the seeds. TOML's own dotted keys work unquoted (``motor1.R = [...]``, ``faults.0.t = [...]``);
- ``[[part]]`` (optional): several bases or grids in one campaign (the paper's set): each part may give
  its own ``name``, ``base``, ``[set]`` (on top of the campaign's) and ``[grid]``; the campaign's runs are
  the union of its parts' runs.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from emulator import scenario as scenario_mod
from emulator.campaign.identity import run_id_of
from emulator.errors import UsageError
from emulator.scenario import tomllib  # tomllib, or tomli on Python 3.10
from emulator.scenario_keys import set_key

REPO = Path(__file__).resolve().parents[2]
MODES = ("offline", "lockstep")
TOP_KEYS = {
    "name",
    "description",
    "base",
    "mode",
    "seeds",
    "seed_spread",
    "bus",
    "clock",
    "set",
    "grid",
    "part",
}
CLOCKS = ("lockstep", "realtime")
PART_KEYS = {"name", "base", "set", "grid"}


@dataclass(frozen=True)
class Part:
    """One base scenario with fixed keys and a grid (a campaign without ``[[part]]`` has exactly one)."""

    name: str
    base: Path
    fixed: tuple[tuple[str, Any], ...] = ()
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()


@dataclass(frozen=True)
class Campaign:
    name: str
    parts: tuple[Part, ...]
    seeds: tuple[int, ...] | None = None  # None: the base scenario's seed
    mode: str = "offline"
    bus: str = "virtual"
    clock: str = "lockstep"
    seed_spread: bool = False
    source: str = ""
    description: str = ""

    @property
    def one_at_a_time(self) -> bool:
        """A shared bus (socketcan, udp_multicast: every run would speak on the same interface) or the
        realtime clock (runs would steal each other's deadlines): one run at a time."""
        from emulator.runner import busspec

        return self.mode == "lockstep" and (busspec.parse(self.bus).multiprocess or self.clock == "realtime")

    def to_toml(self) -> str:
        """This campaign as a CAMPAIGN.toml (absolute base paths): what ``DIR/campaign.toml`` holds."""
        import tomli_w

        doc: dict[str, Any] = {
            "name": self.name,
            "mode": self.mode,
            "bus": self.bus,
            "seed_spread": self.seed_spread,
        }
        if self.seeds is not None:
            doc["seeds"] = list(self.seeds)
        if self.clock != "lockstep":
            doc["clock"] = self.clock
        doc["part"] = [
            {
                "name": p.name,
                "base": str(p.base),
                "set": dict(p.fixed),
                "grid": {k: list(v) for k, v in p.grid},
            }
            for p in self.parts
        ]
        return tomli_w.dumps(doc)

    @property
    def grid_keys(self) -> list[str]:
        """Every grid key of every part, in order of first appearance (the results' grid columns)."""
        keys: list[str] = []
        for part in self.parts:
            keys += [k for k, _ in part.grid if k not in keys]
        return keys


@dataclass(frozen=True)
class PlannedRun:
    run_id: str
    seed: int
    part: str
    point: dict[str, Any] = field(default_factory=dict)  # grid key -> value of this run
    scenario: scenario_mod.Scenario | None = None


def _flatten(where: str, table: Any) -> list[tuple[str, Any]]:
    """TOML's dotted keys arrive as nested tables: join them back into dotted strings."""
    if not isinstance(table, dict):
        raise UsageError(f"{where} must be a table of dotted scenario keys")
    out: list[tuple[str, Any]] = []
    for key, value in table.items():
        if isinstance(value, dict):
            out += [(f"{key}.{sub}", v) for sub, v in _flatten(where, value)]
        else:
            out.append((str(key), value))
    return out


def _grid(where: str, table: Any) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    out = []
    for key, values in _flatten(where, table):
        if not isinstance(values, list) or not values:
            raise UsageError(f"{where}.{key} must be a non-empty list of values, got {values!r}")
        out.append((key, tuple(values)))
    return tuple(out)


def _resolve_base(value: Any, campaign_dir: Path, where: str) -> Path:
    if not isinstance(value, str) or not value:
        raise UsageError(f"{where}: 'base' must be a scenario file name")
    for root in (campaign_dir, REPO, Path.cwd()):
        path = (root / value).resolve()
        if path.is_file():
            return path
    raise UsageError(f"{where}: base scenario {value!r} not found (relative to {campaign_dir} or {REPO})")


def _seeds(value: Any) -> tuple[int, ...] | None:
    if value is None:
        return None
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in value)
    ):
        raise UsageError(f"seeds must be a non-empty list of integers, got {value!r}")
    if len(set(value)) != len(value):
        raise UsageError(f"seeds has a repeated value: {value!r}")
    return tuple(value)


def parse(raw: dict[str, Any], source: Path) -> Campaign:
    """A campaign from the parsed TOML of ``source`` (its directory anchors relative base paths)."""
    unknown = sorted(set(raw) - TOP_KEYS)
    if unknown:
        raise UsageError(f"unknown key {unknown[0]!r}; allowed keys: {', '.join(sorted(TOP_KEYS))}")
    mode = raw.get("mode", "offline")
    if mode not in MODES:
        raise UsageError(f"mode = {mode!r} is not allowed; allowed values: {', '.join(MODES)}")
    seed_spread = raw.get("seed_spread", False)
    if not isinstance(seed_spread, bool):
        raise UsageError(f"seed_spread must be true or false, got {seed_spread!r}")
    clock = raw.get("clock", "lockstep")
    if clock not in CLOCKS or (clock == "realtime" and mode != "lockstep"):
        raise UsageError(
            f"clock = {clock!r} is not allowed; allowed: lockstep, or realtime with mode = 'lockstep'"
        )
    bus = raw.get("bus", "virtual")
    if not isinstance(bus, str):
        raise UsageError(f"bus must be a bus SPEC string, got {bus!r}")
    fixed = tuple(_flatten("[set]", raw.get("set", {})))
    parts_raw = raw.get("part")
    if parts_raw is None:
        if "base" not in raw:
            raise UsageError("a campaign needs 'base' (a scenario file) or [[part]] entries with one each")
        parts_raw = [{"name": "", "base": raw["base"], "grid": raw.get("grid", {})}]
    elif "grid" in raw:
        raise UsageError("[grid] belongs into each [[part]] when the campaign has parts")
    if not isinstance(parts_raw, list) or not parts_raw:
        raise UsageError("[[part]] must be a non-empty array of tables")
    parts = []
    for i, entry in enumerate(parts_raw):
        where = f"part[{i}]" if "part" in raw else "campaign"
        if not isinstance(entry, dict):
            raise UsageError(f"{where} must be a table")
        bad = sorted(set(entry) - PART_KEYS)
        if bad:
            raise UsageError(f"unknown key '{where}.{bad[0]}'; allowed keys: {', '.join(sorted(PART_KEYS))}")
        base = _resolve_base(entry.get("base", raw.get("base")), source.parent, where)
        name = entry.get("name", f"part{i + 1}" if "part" in raw else "")
        if not isinstance(name, str):
            raise UsageError(f"{where}.name must be a string")
        parts.append(
            Part(
                name=name,
                base=base,
                fixed=fixed + tuple(_flatten(f"{where}.set", entry.get("set", {}))),
                grid=_grid(f"{where}.grid", entry.get("grid", {})),
            )
        )
    names = [p.name for p in parts]
    if len(set(names)) != len(names):
        raise UsageError(f"[[part]] names must differ: {names}")
    name = raw.get("name", source.stem)
    return Campaign(
        name=str(name),
        parts=tuple(parts),
        seeds=_seeds(raw.get("seeds")),
        mode=mode,
        bus=bus,
        clock=clock,
        seed_spread=seed_spread,
        source=str(source),
        description=str(raw.get("description", "")),
    )


def load(path: str | Path) -> Campaign:
    """Read and check a CAMPAIGN.toml file (UsageError with one line, naming the file, on any mistake)."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"campaign file not found: {path}") from None
    except OSError as exc:
        raise UsageError(f"cannot read campaign {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{path}: not valid TOML: {exc}") from None
    try:
        return parse(raw, path.resolve())
    except UsageError as exc:
        raise UsageError(f"{path}: {exc}") from None


def _read_base(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"base scenario {path}: {exc}") from None


def resolve(
    raw: dict[str, Any],
    settings: list[tuple[str, Any]],
    seed: int,
    seed_spread: bool,
    clock: str,
    source: str,
) -> scenario_mod.Scenario:
    """The scenario of one run: base + dotted settings + clock, then the seed (and its spread)."""
    for key, value in settings:
        raw = set_key(raw, key, value)
    raw = set_key(raw, "clock", clock)
    if not seed_spread:
        return scenario_mod.validate(set_key(raw, "seed", seed), source=source)
    from emulator.campaign.seeding import seed_overrides

    base = scenario_mod.validate(raw, source=source)
    return scenario_mod.validate(
        scenario_mod.apply_overrides(raw, seed_overrides(seed, base.data)), source=source
    )


def expand(campaign: Campaign) -> list[PlannedRun]:
    """Every run of the campaign, resolved and checked, in part / grid / seed order.

    A grid point that gives an invalid scenario is a UsageError naming it (nothing has run yet); two
    points that give the same scenario are one too (they would be one run id)."""
    try:
        return _expand(campaign)
    except UsageError as exc:
        raise UsageError(f"{campaign.source}: {exc}" if campaign.source else str(exc)) from None


def _expand(campaign: Campaign) -> list[PlannedRun]:
    runs: list[PlannedRun] = []
    seen: dict[str, str] = {}
    for part in campaign.parts:
        raw = _read_base(part.base)
        seeds = campaign.seeds if campaign.seeds is not None else (int(raw.get("seed", 0)),)
        keys = [k for k, _ in part.grid]
        for values in itertools.product(*(v for _, v in part.grid)):
            point = dict(zip(keys, values))
            for seed in seeds:
                label = ", ".join([f"{k}={v!r}" for k, v in point.items()] + [f"seed={seed}"])
                where = f"{part.name + ': ' if part.name else ''}{label}"
                try:
                    scen = resolve(
                        raw,
                        [*part.fixed, *point.items()],
                        seed,
                        campaign.seed_spread,
                        campaign.clock,
                        str(part.base),
                    )
                except UsageError as exc:
                    raise UsageError(f"run {where}: {exc}") from None
                run_id = run_id_of(scen.data)
                if run_id in seen:
                    raise UsageError(f"runs {seen[run_id]} and {where} give the same scenario")
                seen[run_id] = where
                runs.append(PlannedRun(run_id=run_id, seed=seed, part=part.name, point=point, scenario=scen))
    return runs
