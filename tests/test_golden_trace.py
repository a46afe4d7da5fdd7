"""The walk's joints and I2C bytes are those recorded before the architecture work (tests/data/walk_trace.npz).

Refactoring the model, the states or the servo path must not change what the
robot does: joints within 1e-12 rad, every written byte identical — for the thesis'
tripod (tests/data/walk_trace.npz) and for the default, centred one
(walk_trace_tripod.npz); and the full tick, every sensor on, walking posed (sensing_trace.npz).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.sensing_trace import TICKS as SENSING_TICKS
from tests.sensing_trace import TRACE as SENSING_TRACE
from tests.sensing_trace import record as sensing_record
from tests.walk_trace import TICKS, TRACE, TRACES, record


def _load(path):
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


@pytest.fixture(scope="module")
def golden():
    return _load(TRACE)


@pytest.mark.parametrize("gait", list(TRACES))
@pytest.mark.parametrize("mode", ["jacobian", "exact"])
def test_walk_matches_the_golden_trace(gait, mode):
    """The thesis' tripod as before the architecture work; the default tripod as when its strides were centred."""
    golden = _load(TRACES[gait])
    now = record(mode, gait)
    q_then = golden[f"{mode}_q"]
    assert q_then.shape == now["q"].shape == (TICKS, 6, 3)
    assert np.max(np.abs(now["q"] - q_then)) <= 1e-12
    for key in ("address", "register", "length", "data"):
        assert np.array_equal(now[key], golden[f"{mode}_{key}"]), key
    assert str(now["state"][0]) == str(golden[f"{mode}_state"][0])


def test_the_trace_is_a_walk(golden):
    """The recording covers real motion: the joints sweep, both boards get thousands of bytes."""
    q = golden["jacobian_q"]
    assert np.ptp(q[:, :, 0], axis=0).min() > 0.2  # every coxa swung
    assert set(golden["jacobian_address"].tolist()) == {0x40, 0x41}
    assert golden["jacobian_data"].size > 40_000
    assert not np.allclose(golden["jacobian_q"], golden["exact_q"])


def test_the_default_tripod_is_not_the_thesis_walk(golden):
    """Same schedule, other strides: the two traces part at the first step and stand up alike."""
    tripod = _load(TRACES["tripod"])
    assert np.array_equal(tripod["jacobian_q"][:100], golden["jacobian_q"][:100])  # standing up, standing
    assert np.max(np.abs(tripod["jacobian_q"] - golden["jacobian_q"])) > 0.05


@pytest.mark.parametrize("mode", ["jacobian", "exact"])
def test_the_full_tick_matches_its_golden_trace(mode):
    """Switches, IMU, levelling, poses and gait switches (tests/sensing_trace.py): the tick's optimisations keep
    the joints within 1e-12 rad, every servo byte, every switch, foot state, pose and levelling correction."""
    golden = _load(SENSING_TRACE)
    now = sensing_record(mode)
    assert golden[f"{mode}_q"].shape == now["q"].shape == (SENSING_TICKS, 6, 3)
    assert np.max(np.abs(now["q"] - golden[f"{mode}_q"])) <= 1e-12
    for key in ("address", "register", "length", "data", "contacts", "ground", "state"):
        assert np.array_equal(now[key], golden[f"{mode}_{key}"]), key
    for key in ("pose", "levelling"):
        assert np.allclose(now[key], golden[f"{mode}_{key}"], rtol=0.0, atol=1e-12, equal_nan=True), key


def test_the_full_trace_exercises_the_sensors():
    """The recording is no flat walk: feet searched, the levelling corrected, poses and gaits changed."""
    golden = _load(SENSING_TRACE)
    ground = golden["jacobian_ground"]
    assert (ground == "searching").sum() > 200 and (ground == "swing").sum() > 500
    assert np.nanmax(np.abs(golden["jacobian_levelling"])) > np.radians(3.0)
    assert np.ptp(golden["jacobian_pose"][:, 2]) >= 25.0  # z −20 … +10 mm
    assert {"walking", "stopping", "standing", "sitting-down"} <= set(golden["jacobian_state"].tolist())
    assert not golden["jacobian_contacts"].all(axis=1).all()
