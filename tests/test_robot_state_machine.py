"""A Hypothesis state machine over the Robot's public requests (issue 12, "Tests").

Any order of start, stand, sit, stop, hold, shutdown, poses, typed requests,
release, a crash and restart on the same boards, and ticks with any command
(extreme numbers included), on the register-level emulator. After every step:

- no undocumented exception (documented: ValueError for a Command that cannot be
  built, RobotStateError for a pose move while off);
- the state is a RobotState;
- every driven channel's counts lie within its servo's [min, max];
- no commanded foot moves faster than [gait] max_foot_speed horizontally while
  the robot stands or walks;
- a shutdown always ends "off" (within stop_timeout's worth of ticks).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from hexapod.config import default_config_path, load_config
from hexapod.control.state import Request
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.model.poses import POSE_NAMES
from hexapod.robot import Robot, RobotState, RobotStateError

CONFIG = load_config(default_config_path())
GAITED = (RobotState.STANDING, RobotState.WALKING, RobotState.STOPPING)
TOLERANCE = 1e-6

speeds = st.one_of(st.floats(-400.0, 400.0), st.sampled_from([0.0, 1e-300, -1e-300, 1e308, -1e308, 5e-324]))
radii = st.one_of(st.floats(-3000.0, 3000.0), st.sampled_from([math.inf, -math.inf, 5e-324, -5e-324, 1e-10, 1e9, 1e308]))
spins = st.one_of(st.floats(-5.0, 5.0), st.sampled_from([1e308, -1e308, 5e-324]))


@st.composite
def commands(draw):
    """A Command, or None where the numbers cannot make one (Command refuses them: documented)."""
    try:
        if draw(st.booleans()):
            return Command.spin(draw(spins))
        return Command(draw(speeds), draw(radii))
    except ValueError:
        return None


class RobotMachine(RuleBasedStateMachine):
    @initialize(integration=st.sampled_from(["jacobian", "exact"]), responsiveness=st.sampled_from(["tick", "period"]))
    def boot(self, integration, responsiveness):
        self.bus = FakeBus(record=False)
        self.options = {"integration": integration, "responsiveness": responsiveness}
        self.robot = Robot(CONFIG, self.bus, **self.options)
        lo = self.robot.servos.counts_for_degrees(np.array([[j.min for j in leg.joints] for leg in CONFIG.legs]))
        hi = self.robot.servos.counts_for_degrees(np.array([[j.max for j in leg.joints] for leg in CONFIG.legs]))
        self.lo, self.hi = np.minimum(lo, hi), np.maximum(lo, hi)
        self.fastest = 0.0

    # -- the requests -------------------------------------------------------------------------------------
    @rule()
    def start(self):
        self.robot.start()

    @rule()
    def stand(self):
        self.robot.stand()

    @rule()
    def sit(self):
        self.robot.sit()

    @rule()
    def stop(self):
        self.robot.stop()

    @rule()
    def hold(self):
        self.robot.hold()

    @rule(name=st.sampled_from(POSE_NAMES))
    def pose(self, name):
        try:
            self.robot.move_to_pose(name)
        except RobotStateError:
            assert self.robot.state is RobotState.OFF  # documented: a pose move needs a started robot

    @rule(request=st.sampled_from([Request.STAND, Request.SIT, Request.TOGGLE_STAND, Request.HOLD, Request.QUIT,
                                   *(Request.to_pose(name) for name in POSE_NAMES)]))
    def request(self, request):
        try:
            self.robot.request(request)
        except RobotStateError:
            assert self.robot.state is RobotState.OFF

    @rule()
    def release(self):
        self.robot.release()
        assert self.robot.state is RobotState.OFF

    @rule()
    def crash_and_restart(self):
        """The process dies (the boards keep their pulses) and a new one starts on the same boards."""
        self.robot = Robot(CONFIG, self.bus, **self.options)
        self.robot.start()

    @rule(command=commands(), ticks=st.integers(1, 40))
    def walk(self, command, ticks):
        for _ in range(ticks):
            self._tick(command)

    @rule(command=commands())
    def shutdown(self, command):
        self.robot.shutdown()
        self.robot.stand()  # requests after a shutdown are ignored: it is final
        limit = round(CONFIG.safety.stop_timeout / CONFIG.timing.dt) + 200
        for _ in range(limit):
            if self.robot.is_off:
                break
            self._tick(command)
        assert self.robot.is_off, f"still {self.robot.state} {limit} ticks after shutdown()"

    def _tick(self, command):
        before = self.robot.foot_positions
        was = self.robot.state
        self.robot.step(command)
        if was in GAITED and self.robot.state in GAITED:
            moved = np.hypot(*(self.robot.foot_positions - before)[:, :2].T) / self.robot.dt
            self.fastest = max(self.fastest, float(moved.max()))
            assert moved.max() <= CONFIG.gait.max_foot_speed * (1 + TOLERANCE), (was, self.robot.state, moved)

    # -- the invariants --------------------------------------------------------------------------------------
    @invariant()
    def a_known_state(self):
        assert isinstance(self.robot.state, RobotState)

    @invariant()
    def counts_within_the_servo_limits(self):
        counts = self.bus.decode_counts(CONFIG)
        driven = counts >= 0
        assert np.all((counts[driven] >= self.lo[driven]) & (counts[driven] <= self.hi[driven]))


RobotMachine.TestCase.settings = settings(max_examples=40, stateful_step_count=40, deadline=None,
                                          suppress_health_check=[HealthCheck.too_slow])
test_robot_state_machine = pytest.mark.slow(RobotMachine.TestCase)
