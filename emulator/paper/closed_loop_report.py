"""tune.md of a closed-loop `sbw-hil tune` record (`emulator.paper.closed_loop_tuning`)."""

from __future__ import annotations

from typing import Any


def closed_loop_lines(record: dict[str, Any]) -> list[str]:
    """tune.md for a closed-loop record."""
    s = record["sade"]
    w = record["weights"]
    b = record["bounds"]
    lines = [
        "# SADE tuning of the STSMC gains on closed-loop fault runs",
        "",
        f"Scenarios {', '.join(record['scenarios'])} (overrides: {', '.join(record['overrides']) or 'none'}), "
        f"{record['duration_s']:g} s each, current loop {record['current_loop_hz']:g} Hz, tuning seeds "
        f"{record['seeds']}, held-out seeds {record['held_out_seeds']}; J = int|iq* - iq| dt + "
        f"{w['effort']:g} int|v_fb| dt + {w['surge']:g} surge + {w['chatter']:g} chatter (both motors). "
        f"Budget {record['budget_evaluations']} candidates per tuner (pop {record['pop']}, "
        f"{record['generations']} generations, SaDE learning period {record['learning_period']}); "
        f"{record['wall_s']:.0f} s wall.",
        "",
        f"Box (disturbance bound {100 * record['disturbance_bound']['share_of_linear_range']:g} % of vdc/sqrt 3 at "
        f"{record['disturbance_bound']['rate_rad_s']:g} rad/s): gamma {b['gamma'][0]:.1f}..{b['gamma'][1]:.1f} "
        f"A^0.5/s, beta {b['beta'][0]:.4g}..{b['beta'][1]:.4g} A/s^2. SADE optimum at "
        f"{100 * s['position_in_box']['gamma']:.1f} % (gamma) and {100 * s['position_in_box']['beta']:.1f} % (beta) "
        f"of the box: {'inside' if s['inside_bounds'] else 'NOT inside'} (>= 1 % from either end).",
        "",
        "| gains | gamma | beta | J (tuning seeds) | J held out (mean +- std) |",
        "|---|---|---|---|---|",
    ]
    for name in ("sade", "scipy_de", "untuned", "open_loop_sade"):
        e = record[name]
        j = _number(e["J"]) if name in ("sade", "scipy_de") else "(not tuned)"
        held = (
            f"{e['J_held_out']:.5f} +- {e['J_held_out_std']:.5f}"
            if e["J_held_out"] is not None
            else f"n/a ({e['held_out_incomplete_runs']} runs ended early)"
        )
        lines.append(f"| {name} | {e['gains']['gamma']:.1f} | {e['gains']['beta']:.5g} | {j} | {held} |")
    lines += [
        "",
        "Tables 4/5 cells over the held-out seeds (full-length runs), STSMC (its own gains) vs SADE-STSMC (tuned "
        "gains); differs = means apart by more than 2 sigma of the larger seed spread:",
        "",
        "| scenario | cell | STSMC | SADE-STSMC | differs |",
        "|---|---|---|---|---|",
    ]
    for row in record["tables"]:
        if row["stsmc"] is None:
            lines.append(f"| {row['scenario']} | {row['cell']} | n/a | n/a | n/a |")
            continue
        (ma, sa), (mb, sb) = row["stsmc"], row["sade_stsmc"]
        lines.append(
            f"| {row['scenario']} | {row['cell']} | {ma:.4g} +- {sa:.2g} | {mb:.4g} +- {sb:.2g} | "
            f"{'yes' if row['differs'] else 'no'} |"
        )
    return lines


def _number(value: float | None) -> str:
    return "n/a (every candidate's runs ended early)" if value is None else f"{value:.5f}"
