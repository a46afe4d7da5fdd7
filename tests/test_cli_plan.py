"""`hexapod plan` and `hexapod plot` as a user runs them: real subprocesses of the installed console script."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest


def hexapod(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hexapod", *args], capture_output=True, text=True, timeout=120, **kw)


def _rows(text: str) -> np.ndarray:
    rows = []
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0].isdigit() and len(parts) == 7:
            rows.append([float(x) for x in parts[2:]])
    return np.array(rows)


def test_plan_prints_table_5_2():
    result = hexapod("plan", "--speed", "80", "--radius", "500")
    assert result.returncode == 0, result.stderr
    rows = _rows(result.stdout)
    assert rows.shape == (6, 5)
    np.testing.assert_allclose(rows[:, 2:], [[-32, 44.8, 55.05], [8, 40, 40.79], [32, 44.8, 55.05],
                                             [-32, 115.2, 119.56], [-8, 120, 120.27], [32, 115.2, 119.56]], atol=0.01)


def test_plan_reports_limiting_and_drift():
    result = hexapod("plan", "--speed", "80", "--radius", "100", "--drift")
    assert result.returncode == 0, result.stderr
    assert "limits scale this command" in result.stdout
    rows = [line.split()[-3:] for line in result.stdout.splitlines()
            if line.startswith(("the thesis' tripod", "tripod (strides at the centre)"))]
    assert [mode for mode, *_ in rows] == ["jacobian", "exact"] * 2  # the thesis' tripod, then the one walked
    for mode, one, ten in rows:
        assert (0.0 < float(one) < float(ten)) if mode == "jacobian" else float(ten) < 1e-3


def test_plan_with_a_bad_config_exits_2_naming_the_key(tmp_path, config_text):
    bad = tmp_path / "robot.toml"
    bad.write_text(config_text.replace("coxa = 45.0", "coxa = -45.0"), encoding="utf-8")
    result = hexapod("plan", "--config", str(bad))
    assert result.returncode == 2
    assert "geometry.coxa" in result.stderr


def test_plot_writes_the_thesis_figures(tmp_path):
    pytest.importorskip("matplotlib")
    result = hexapod("plot", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["fig5_1_velocities_R100.png", "fig5_2_velocities_R500.png", "fig5_3_velocities_R1e9.png",
                     "fig5_4_joint_angles.png", "fig5_5_foot_path.png"]
    for p in tmp_path.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
