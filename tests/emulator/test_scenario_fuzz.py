"""Fuzz of the scenario loader through the CLI: random TOML trees and random `--set` values give a run
(complete or not) or one clear error line with exit status 2, never a traceback."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import tomli_w
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from emulator import cli
from emulator.scenario import BENCH_TABLES, PHYSICS_TABLES, TOP_DEFAULTS

REPO = Path(__file__).resolve().parents[2]
DEMO = str(REPO / "scenarios/demo.toml")
TABLE_KEYS = {
    "motor1": ["R", "Ld", "Lq", "psi_f", "pole_pairs", "J", "B", "rated_current_a"],
    "inverter": ["vdc", "pwm_hz", "dead_time_s", "overcurrent_trip_a", "overcurrent_trip_s"],
    "plant": ["substep_s", "model"],
    "sensors": ["current_noise_a", "current_shunts", "current_gain", "encoder_counts_per_rev"],
    "steering": ["kind", "t0_s", "angle_deg", "ratio"],
    "supervisor": ["status_timeout_ticks", "transfer_steps", "current_limit_a"],
    "ecu": ["command_timeout_ticks", "detector", "stsmc_discretisation"],
    "bench": ["lockstep_timeout_s", "max_duration_s", "realtime_slip_after_ticks"],
}
ARRAY_KEYS = {
    "load": ["t", "motor", "torque_nm", "ramp_s"],
    "faults": ["t", "kind", "motor", "switch", "message", "node", "duration_s", "delay_ticks"],
}
WORDS = [
    "pi",
    "hinf",
    "both",
    "gate_open",
    "frame_drop",
    "node_kill",
    "S1",
    "S7",
    "ecu1",
    "SUP_MotorCmd",
    "step",
    "dlc",
    "switching",
    "",
    "x" * 300,
    "../../x",
    "\u00e9\u4e2d",
]

scalars = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.sampled_from(WORDS),
    st.text(max_size=8),
    st.sampled_from([0, 1, 2, 3, -1, 0.0, 1e-3, 1e9, 5e-5]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=8,
)
any_key = st.one_of(st.sampled_from(sorted(TOP_DEFAULTS)), st.text(min_size=1, max_size=6))


@st.composite
def scenario_trees(draw) -> dict:
    tree = draw(st.dictionaries(any_key, values, max_size=5))
    for table in draw(st.lists(st.sampled_from([*TABLE_KEYS, *PHYSICS_TABLES, *BENCH_TABLES]), max_size=3)):
        keys = TABLE_KEYS.get(table, ["x"]) + ["nonsense"]
        tree[table] = draw(st.dictionaries(st.sampled_from(keys), values, max_size=4))
    for array, keys in ARRAY_KEYS.items():
        if draw(st.booleans()):
            tree[array] = draw(
                st.lists(st.dictionaries(st.sampled_from(keys), values, max_size=5), max_size=3)
            )
    return tree


_counter = itertools.count()


def _check(argv: list[str], capsys) -> None:
    status = cli.main(argv)
    event(f"exit status {status}")
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if status == 2:
        # argparse names the subcommand ("sbw-hil offline: error: ..."), our own errors do not
        assert len(lines) == 1 and re.match(r"sbw-hil( [a-z]+)?: error: ", lines[0]), err
    else:  # a run: complete, or incomplete with one line; at most one warning line before it
        assert status in (0, 1), err
        assert all(ln.startswith(("sbw-hil: warning: ", "sbw-hil: run incomplete: ")) for ln in lines), err
        assert len(lines) <= 2


@settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(tree=scenario_trees())
def test_random_scenario_files(tree, tmp_path, capsys):
    path = tmp_path / f"s{next(_counter)}.toml"
    try:
        path.write_text(tomli_w.dumps(tree), encoding="utf-8", errors="surrogatepass")
    except (TypeError, ValueError, UnicodeEncodeError):  # not representable in TOML: nothing to test
        return
    out = tmp_path / f"run{next(_counter)}"
    _check(
        ["offline", str(path), "--out", str(out), "--quiet", "--no-figures", "--set", "duration_s=0.003"],
        capsys,
    )


set_keys = st.one_of(
    st.sampled_from(
        [f"{t}.{k}" for t, keys in TABLE_KEYS.items() for k in keys]
        + sorted(TOP_DEFAULTS)
        + ["load", "faults", "motor1", "a.b.c", ".", "x."]
    ),
    st.text(max_size=10),
)
set_values = st.one_of(
    st.text(max_size=20),
    st.sampled_from(["1e999", "nan", "-inf", "[1,", "{a=1}", "[[]]", "'str'", "true", "0x10", "1_000", "[]"]),
    st.floats(-1e3, 1e3).map(repr),  # plausible numbers: many of these runs are valid
    st.integers(-5, 100).map(str),
    st.sampled_from([f'"{w}"' for w in WORDS]),
)


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(key=set_keys, value=set_values)
@example(key="seed", value="-1")  # found by this test: numpy's generator refused it (an internal error)
@example(key="motor1.R", value="9.9e-251")  # found by this test: a singular dq step at standstill
@example(key="motor1.J", value="1E-303")  # found by this test: the mechanics discretisation overflowed
@example(key="plant.substep_s", value="2.286281208970892e-31")  # found by this test: 1e28 substeps
def test_random_set_values(key, value, tmp_path, capsys):
    out = tmp_path / f"run{next(_counter)}"
    _check(
        [
            "offline",
            DEMO,
            "--out",
            str(out),
            "--quiet",
            "--no-figures",
            "--set",
            f"{key}={value}",
            "--set",
            "duration_s=0.003",
        ],
        capsys,
    )
