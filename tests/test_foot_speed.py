"""No foot ever moves faster than [gait] max_foot_speed horizontally, in either integration mode (issue 12, defect 5).

The jacobian mode's period-end reset used to be a jump (258.7 mm/s every period for
Command(120, 300), up to 290 after switching R = +150 → −150, against 200); in tick mode
a stance foot that had landed short moved faster than its stride's limit (207 mm/s).
Measured on the robot's commanded feet (forward kinematics of the joints it writes),
tick by tick, on the register-level emulator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexapod.app.cli import format_drift_table
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.kinematics import leg_forward, leg_to_body
from hexapod.model.body_pose import BodyPose
from hexapod.robot import Robot, RobotState

TOLERANCE = 1e-6  # relative: float rounding of a foot moving exactly at the limit


def standing(config, mode, responsiveness=None):
    robot = Robot(config, FakeBus(record=False), integration=mode, responsiveness=responsiveness)
    robot.start()
    while robot.state is not RobotState.STANDING:
        robot.step()
    return robot


def fastest(robot, command, ticks):
    """mm/s: the largest horizontal speed of any commanded foot over `ticks` ticks of `command`."""
    worst, before = 0.0, robot.foot_positions
    for _ in range(ticks):
        robot.step(command)
        after = robot.foot_positions
        worst = max(worst, float(np.max(np.hypot(*(after - before)[:, :2].T))) / robot.dt)
        before = after
    return worst


@pytest.mark.parametrize("responsiveness", ["tick", "period"])
@pytest.mark.parametrize("mode", ["jacobian", "exact"])
def test_a_constant_command_at_the_limit_never_makes_a_foot_too_fast(config, mode, responsiveness):
    robot = standing(config, mode, responsiveness)
    limit = config.gait.max_foot_speed
    worst = fastest(robot, Command(120.0, 300.0), 10 * 60)  # ten periods: ten period-end resets
    assert robot.limited.limited  # the command is scaled so that its fastest foot runs at the limit …
    assert limit * 0.99 < worst <= limit * (1 + TOLERANCE)  # … and no reset makes any foot faster


@pytest.mark.parametrize("mode", ["jacobian", "exact"])
def test_switching_from_a_tight_left_arc_to_a_tight_right_arc_at_any_phase(config, mode):
    limit = config.gait.max_foot_speed
    for offset in range(0, 60, 5):  # the switch at twelve points of the gait period
        robot = standing(config, mode)
        assert fastest(robot, Command(120.0, 150.0), 2 * 60 + offset) <= limit * (1 + TOLERANCE)
        worst = fastest(robot, Command(120.0, -150.0), 90)
        assert worst <= limit * (1 + TOLERANCE), (offset, worst)
        assert fastest(robot, Command(120.0, 150.0), 90) <= limit * (1 + TOLERANCE), offset


def test_a_posed_walk_whose_tilted_lift_is_too_fast_is_held_to_the_limit_foot_by_foot(config):
    """Pitched 5° at the command whose fastest foot runs at the limit, each swing's lift leans into the
    horizontal: the planned swing feet would outrun the limit (the stance feet stay well inside it). The jacobian
    integrator holds back just the feet that would be too fast (the others skip the check), and the feet it
    reports are forward kinematics of the joints it writes."""
    robot = standing(config, "jacobian")
    command = Command(120.0, 300.0).with_pose(BodyPose(z=-20.0, pitch=math.radians(5.0)))
    limit = config.gait.max_foot_speed
    planned_worst, worst = 0.0, 0.0
    before, planned_before = robot.foot_positions, None
    for _ in range(4 * 60):
        robot.step(command)
        feet = robot.foot_positions
        np.testing.assert_allclose(feet, leg_to_body(leg_forward(robot.joint_angles, config.geometry), config.origins),
                                   rtol=0, atol=1e-9)
        planned = robot.pose.feet_in_body(robot.planner.positions)
        if planned_before is not None and robot.pose == command.pose:
            planned_worst = max(planned_worst, float(np.max(np.hypot(*(planned - planned_before)[:, :2].T))) / robot.dt)
            worst = max(worst, float(np.max(np.hypot(*(feet - before)[:, :2].T))) / robot.dt)
        before, planned_before = feet, planned
    assert planned_worst > limit * 1.03  # the plan alone would be too fast …
    assert limit * 0.99 < worst <= limit * (1 + TOLERANCE)  # … the feet run at the limit, never beyond


def test_the_spread_reset_keeps_the_feet_on_the_plan(config):
    """The reset is spread, not dropped: over a long walk the feet stay within a few mm of the planned ones."""
    robot = standing(config, "jacobian")
    errors = []
    for _ in range(30 * 60):
        robot.step(Command(120.0, 300.0))
        errors.append(float(np.max(np.linalg.norm(robot.foot_positions - robot.planner.positions, axis=1))))
    assert max(errors[-600:]) < 3.5 and max(errors[-600:]) <= max(errors[:600]) + 0.1
    robot.stop()
    while robot.state is not RobotState.STANDING:
        robot.step()
    np.testing.assert_allclose(robot.foot_positions, config.start_positions, atol=1e-6)


def test_the_thesis_drift_figure_is_still_measured_without_the_reset(config):
    table = format_drift_table(config, Command(80.0, 500.0))
    thesis = [line.split()[-3:] for line in table.splitlines() if line.startswith("the thesis' tripod")]
    assert thesis == [["jacobian", "1.653", "17.282"], ["exact", "0.000", "0.000"]]
    walked = [line.split()[-3:] for line in table.splitlines() if line.startswith("tripod (strides at the centre)")]
    assert [mode for mode, *_ in walked] == ["jacobian", "exact"] and float(walked[0][2]) > 5.0
