"""The `--sim` summary in bounded memory and linear time (issue 12, defects 4 and 11).

`Simulation(record=False)` (what `hexapod run --sim` opens) keeps only what the
summary needs, sample by sample; its figures are those the full record gives.
With a record, the summary builds it once, not once per command segment.
"""

from __future__ import annotations

import math

import pytest

from hexapod.gait import Command
from hexapod.robot import Robot

pytestmark = pytest.mark.slow
mujoco = pytest.importorskip("mujoco")

from hexapod.sim import Simulation, stand_up, step_lockstep  # noqa: E402

TOUR = [(Command(80.0), 3.0), (Command(80.0, 500.0), 3.0), (None, 1.5), (Command.spin(0.4), 2.0), (Command(-60.0), 2.0)]


def _toured(config, record: bool) -> Simulation:
    sim = Simulation(config, record=record)
    robot = Robot(config, sim.bus)
    stand_up(sim, robot)
    for command, seconds in TOUR:
        step_lockstep(sim, robot, command, seconds)
    robot.sit()
    step_lockstep(sim, robot, None, 3.0)
    return sim


def test_the_streaming_summary_gives_the_figures_of_the_full_record(config):
    full, streamed = _toured(config, True), _toured(config, False)
    a, b = full.summary(), streamed.summary()
    assert a.keys() == b.keys() and a["samples"] > 500
    for key in a.keys() - {"real_time_factor"}:
        if isinstance(a[key], float) and not (math.isnan(a[key]) and math.isnan(b[key])):
            assert b[key] == pytest.approx(a[key], rel=1e-9, abs=1e-9), key
        elif not isinstance(a[key], float):
            assert b[key] == a[key], key
    text_a, text_b = full.summary_text().splitlines(), streamed.summary_text().splitlines()
    assert text_a[1:] == text_b[1:]  # all but the first line (it shows the wall-clock real-time factor)
    assert sum("mm/s" in line and "drift" in line for line in text_b) == 7  # one line per command segment
    with pytest.raises(RuntimeError, match="record=False"):
        streamed.record  # noqa: B018
    with pytest.raises(RuntimeError, match="record=False"):
        streamed.summary(2.0, 4.0)


def test_with_a_record_the_summary_builds_it_once_whatever_the_number_of_segments(config, monkeypatch):
    sim = _toured(config, True)
    builds = []
    original = Simulation.record.fget
    monkeypatch.setattr(Simulation, "record", property(lambda self: builds.append(1) or original(self)))
    text = sim.summary_text()
    assert text.count("\n    ") >= 7  # seven segments …
    assert len(builds) <= 2  # … from one or two builds of the record, not one per segment (quadratic)
