"""The run report's PNG figures: all five made, the size the fixed margins were laid out for, drawn (not
blank), without pyplot's state machine."""

from __future__ import annotations

import subprocess
import sys

from PIL import Image

from tests.cli import sbw

FIGURES = {  # name: pixel size at the report's 110 dpi
    "rms_currents.png": (880, 385),
    "mismatch.png": (880, 330),
    "iq_tracking.png": (880, 550),
    "motor_angle.png": (880, 385),
    "mode.png": (880, 308),
}


def test_the_report_draws_every_figure(tmp_path):
    out = tmp_path / "run"
    done = sbw("offline", "scenarios/demo.toml", "--out", str(out), "--quiet", "--set", "duration_s=0.02")
    assert done.returncode == 0, done.stderr
    report = (out / "report.md").read_text()
    for name, size in FIGURES.items():
        assert f"![{name}]({name})" in report
        with Image.open(out / name) as image:
            assert image.size == size
            colours = image.convert("RGB").getcolors(maxcolors=1 << 16)
            assert colours is None or len(colours) > 20, f"{name} looks blank"


def test_figures_do_not_import_pyplot(tmp_path):
    out = tmp_path / "run"
    assert (
        sbw(
            "offline", "scenarios/demo.toml", "--out", str(out), "--quiet", "--set", "duration_s=0.02"
        ).returncode
        == 0
    )
    code = (
        "import sys; from emulator.report import write_report; "
        f"write_report({str(out)!r}); print('matplotlib.pyplot' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"
