"""The keyboard input through a real pseudo-terminal: real key bytes in, commands and events out."""

from __future__ import annotations

import fcntl
import math
import os
import pty
import select
import signal
import subprocess
import sys
import termios
import textwrap
import time

import pytest

from hexapod.app.backend import open_input
from hexapod.control.state import Request
from hexapod.gait import Command
from hexapod.inputs import InputError, InputSource, KeyboardInput

UP, DOWN, RIGHT, LEFT = b"\x1b[A", b"\x1b[B", b"\x1b[C", b"\x1b[D"


class Clock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture()
def clock() -> Clock:
    return Clock()


@pytest.fixture()
def keyboard(terminal, config, clock):
    master, slave = terminal
    kb = KeyboardInput(config, slave, clock=clock)
    yield kb, master
    kb.close()


def type_keys(kb: KeyboardInput, master: int, data: bytes) -> Command:
    """Write bytes as the operator would and poll until the terminal has delivered them all."""
    os.write(master, data)
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        ready, _, _ = select.select([kb.fd], [], [], 0.01)
        if not ready:
            # The pty may still be forwarding: give it one more short look before concluding.
            ready, _, _ = select.select([kb.fd], [], [], 0.02)
            if not ready:
                return kb.poll()
        kb.poll()
    raise AssertionError("the pty never drained")


def steps(config):
    speed = config.gait.max_speed / KeyboardInput.SPEED_STEPS
    kappa = 1 / (KeyboardInput.TURN_STEPS * config.gamepad.min_radius)
    spin = config.gait.max_spin / KeyboardInput.SPIN_STEPS
    return speed, kappa, spin


def test_is_an_input_source(keyboard):
    kb, _ = keyboard
    assert isinstance(kb, InputSource)
    assert kb.connected
    assert kb.poll() == Command.stop()
    assert kb.pop_events() == []


def test_cbreak_without_echo_or_signals_and_restored_on_close(terminal, config, clock):
    master, slave = terminal
    before = termios.tcgetattr(slave)
    kb = KeyboardInput(config, slave, clock=clock)
    mode = termios.tcgetattr(slave)
    assert not mode[3] & (termios.ICANON | termios.ECHO | termios.ISIG)
    type_keys(kb, master, b"www")
    ready, _, _ = select.select([master], [], [], 0.05)
    assert not ready, "keys were echoed"
    kb.close()
    assert termios.tcgetattr(slave) == before
    kb.close()  # idempotent
    assert kb.poll().is_stop and not kb.connected


def test_arrows_and_wasd_step_speed_and_curvature(keyboard, config):
    kb, master = keyboard
    speed_step, kappa_step, _ = steps(config)
    assert type_keys(kb, master, UP).speed == pytest.approx(speed_step)
    command = type_keys(kb, master, b"w")
    assert command.speed == pytest.approx(2 * speed_step) and math.isinf(command.radius)
    command = type_keys(kb, master, LEFT)
    assert command.radius == pytest.approx(1 / kappa_step)  # left: positive radius
    command = type_keys(kb, master, RIGHT + b"d")
    assert command.radius == pytest.approx(-1 / kappa_step)
    assert command.twist.yaw_rate < 0
    command = type_keys(kb, master, b"DD")  # caps lock: same keys; turn saturates at min_radius
    assert command.radius == pytest.approx(-config.gamepad.min_radius)
    command = type_keys(kb, master, DOWN + b"s" + b"s")
    assert command.speed == pytest.approx(-speed_step)
    command = type_keys(kb, master, b"s" * 20)
    assert command.speed == pytest.approx(-config.gait.max_speed)
    assert type_keys(kb, master, b" ").is_stop


def test_application_mode_and_modified_arrows(keyboard, config):
    kb, master = keyboard
    speed_step, _, _ = steps(config)
    assert type_keys(kb, master, b"\x1bOA").speed == pytest.approx(speed_step)  # SS3 arrow
    assert type_keys(kb, master, b"\x1b[1;5A").speed == pytest.approx(2 * speed_step)  # Ctrl+Up
    assert type_keys(kb, master, b"\x1b[5~").speed == pytest.approx(2 * speed_step)  # PgUp: ignored


def test_escape_sequence_split_across_reads(keyboard, config):
    kb, master = keyboard
    speed_step, _, _ = steps(config)
    assert type_keys(kb, master, b"\x1b").is_stop
    assert type_keys(kb, master, b"[").is_stop
    assert type_keys(kb, master, b"A").speed == pytest.approx(speed_step)
    assert type_keys(kb, master, b"\x1b[1;").speed == pytest.approx(speed_step)
    assert type_keys(kb, master, b"2B").is_stop  # Shift+Down completes: one step down


def test_lone_escape_is_dropped_and_does_not_eat_keys(keyboard, config, clock):
    kb, master = keyboard
    speed_step, _, _ = steps(config)
    type_keys(kb, master, b"\x1b")
    clock.t += KeyboardInput.ESCAPE_WAIT + 0.01
    kb.poll()
    assert type_keys(kb, master, b"A").is_stop  # a plain 'A' is 'a' (turn left), not an arrow
    assert type_keys(kb, master, b"w").speed == pytest.approx(speed_step)
    assert type_keys(kb, master, b"\x1bw").speed == pytest.approx(2 * speed_step)  # Alt+w counts as w


def test_spin_keys_and_mode_switch(keyboard, config):
    kb, master = keyboard
    speed_step, _, spin_step = steps(config)
    type_keys(kb, master, b"ww")
    command = type_keys(kb, master, b"q")  # spinning cancels walking
    assert command.twist == pytest.approx((0.0, spin_step))
    command = type_keys(kb, master, b"ee")
    assert command.twist == pytest.approx((0.0, -spin_step))
    command = type_keys(kb, master, b"e" * 10)
    assert command.twist.yaw_rate == pytest.approx(-config.gait.max_spin)
    command = type_keys(kb, master, b"w")  # walking cancels the spin
    assert command.turn_rate is None and command.speed == pytest.approx(speed_step)


def test_turn_alone_preselects_the_arc(keyboard, config):
    kb, master = keyboard
    _, kappa_step, _ = steps(config)
    assert type_keys(kb, master, b"a").is_stop
    command = type_keys(kb, master, b"w")
    assert command.radius == pytest.approx(1 / kappa_step)


def test_enter_and_x_toggle_stand_ctrl_c_quits(keyboard):
    kb, master = keyboard
    type_keys(kb, master, b"\r")
    type_keys(kb, master, b"x")
    type_keys(kb, master, b"\r\n")  # CR LF from a paste is one Enter
    assert kb.pop_events() == [Request.TOGGLE_STAND] * 3
    type_keys(kb, master, b"ww")
    command = type_keys(kb, master, b"\x03")
    assert command.is_stop
    assert kb.pop_events() == [Request.QUIT]
    assert kb.pop_events() == []


def test_pop_events_reads_pending_keys_itself(keyboard):
    kb, master = keyboard
    os.write(master, b"x")
    deadline = time.monotonic() + 2
    events: list[str] = []
    while not events and time.monotonic() < deadline:
        events = kb.pop_events()
    assert events == [Request.TOGGLE_STAND]


def test_pose_keys_step_height_shift_tilt_and_yaw_within_the_limits(keyboard, config):
    kb, master = keyboard
    p = config.pose
    pose = type_keys(kb, master, b"r").pose
    assert pose.z == pytest.approx(p.max_height / 4) and not type_keys(kb, master, b"").pose.is_neutral
    pose = type_keys(kb, master, b"r" * 10 + b"f").pose  # held at the limit, then one step down
    assert pose.z == pytest.approx(p.max_height * 3 / 4)
    pose = type_keys(kb, master, b"iijl").pose  # forward twice, left and right again
    assert (pose.x, pose.y) == pytest.approx((0.0, p.max_shift / 2))
    pose = type_keys(kb, master, b"yOu").pose  # nose up; caps: o = right side down, then u undoes it
    assert pose.pitch == pytest.approx(p.max_tilt / 3) and pose.roll == pytest.approx(0.0)
    pose = type_keys(kb, master, b"oooo").pose
    assert pose.roll == pytest.approx(p.max_tilt)
    pose = type_keys(kb, master, b"hhhh" + b"n").pose
    assert pose.pitch == pytest.approx(-p.max_tilt) and pose.yaw == pytest.approx(p.max_yaw / 4)
    assert type_keys(kb, master, b"m").pose.yaw == pytest.approx(0.0)
    command = type_keys(kb, master, b"w")  # walking carries the pose
    assert command.speed > 0 and command.pose.z == pytest.approx(p.max_height * 3 / 4)
    command = type_keys(kb, master, b" ")  # stop: the walk ends, the pose holds
    assert command.is_stop and command.pose.roll == pytest.approx(p.max_tilt)
    assert type_keys(kb, master, b"c").pose.is_neutral


def test_optional_timeout_stops_a_latched_command(terminal, config, clock):
    master, slave = terminal
    with KeyboardInput(config, slave, clock=clock, timeout=2.0) as kb:
        assert type_keys(kb, master, b"w").speed > 0
        clock.t += 1.9
        assert kb.poll().speed > 0
        clock.t += 0.2
        assert kb.poll().is_stop
        assert kb.connected


def test_hangup_means_stop_and_not_connected(terminal, config, clock):
    master, slave = terminal
    kb = KeyboardInput(config, slave, clock=clock)
    try:
        assert type_keys(kb, master, b"w").speed > 0
        os.close(master)
        assert kb.poll().is_stop
        assert not kb.connected
    finally:
        kb.close()


def test_terminal_restored_after_an_exception(terminal, config, clock):
    master, slave = terminal
    before = termios.tcgetattr(slave)
    with pytest.raises(RuntimeError, match="boom"), KeyboardInput(config, slave, clock=clock) as kb:
        type_keys(kb, master, b"w")
        assert termios.tcgetattr(slave) != before
        raise RuntimeError("boom")
    assert termios.tcgetattr(slave) == before


def test_non_tty_stdin_is_a_clear_error(config):
    read, write = os.pipe()
    try:
        with pytest.raises(InputError, match="not a TTY"):
            KeyboardInput(config, read)
        with pytest.raises(InputError, match="not a TTY"):
            open_input("keyboard", config, stdin=read)
    finally:
        os.close(read)
        os.close(write)


CHILD = textwrap.dedent("""
    import sys, signal, time
    from hexapod.config import load_config
    from hexapod.control.state import Request
    from hexapod.inputs import KeyboardInput
    mode = sys.argv[1]
    if mode == "plain":  # control case: no KeyboardInput, the terminal stays cooked
        print("READY", flush=True)
        time.sleep(30)
    kb = KeyboardInput(load_config(), None)
    if mode == "sigterm":
        def stop(signum, frame):
            kb.close()
            sys.exit(0)
        signal.signal(signal.SIGTERM, stop)
    print("READY", flush=True)
    reported = False
    while True:
        command = kb.poll()
        events = kb.pop_events()
        if command.speed and not reported:
            print("SPEED", command.speed, flush=True)
            reported = True
        if Request.QUIT in events:
            print("QUIT", flush=True)
            if mode == "raise":
                raise RuntimeError("crash after quit")
            if mode == "close":
                kb.close()
            break
        time.sleep(0.01)
""")


def run_child(mode: str, keys: list[bytes]) -> tuple[int, str, list]:
    """Run CHILD on a pty slave as its controlling terminal; return (status, output, attrs after exit)."""
    master, slave = pty.openpty()
    before = termios.tcgetattr(slave)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))

    def controlling_terminal() -> None:  # a new session whose controlling terminal is the pty, like an ssh login
        os.setsid()
        fcntl.ioctl(0, termios.TIOCSCTTY, 0)

    proc = subprocess.Popen([sys.executable, "-c", CHILD, mode], stdin=slave, stdout=slave, stderr=subprocess.PIPE,
                            preexec_fn=controlling_terminal, env=env)
    output = b""

    def read_until(token: bytes, timeout: float = 10.0) -> None:
        nonlocal output
        deadline = time.monotonic() + timeout
        while token not in output and time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.1)
            if ready:
                output += os.read(master, 4096)
        assert token in output, f"{token!r} not seen; output {output!r}"

    try:
        read_until(b"READY")
        for key in keys:
            if key == b"SIGTERM":
                proc.terminate()
            else:
                os.write(master, key)
                if key == b"w":
                    read_until(b"SPEED")
        status = proc.wait(timeout=10)
        while select.select([master], [], [], 0.05)[0]:
            output += os.read(master, 4096)
        after = termios.tcgetattr(slave)
        return status, output.decode(errors="replace"), [before, after]
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
        os.close(master)
        os.close(slave)


def test_control_ctrl_c_is_sigint_without_keyboard_input():
    status, _, _ = run_child("plain", [b"\x03"])
    assert status == -signal.SIGINT  # the pty really is the child's controlling terminal


@pytest.mark.parametrize("mode", ["close", "atexit", "raise"])
def test_ctrl_c_in_a_real_session_quits_and_restores(mode):
    # The pty is the child's controlling terminal: with ISIG on, 0x03 would be SIGINT (status −2).
    status, output, (before, after) = run_child(mode, [b"w", b"\x03"])
    assert "QUIT" in output
    assert status == (1 if mode == "raise" else 0)
    assert after == before


def test_sigterm_handler_calling_close_restores():
    status, _, (before, after) = run_child("sigterm", [b"w", b"SIGTERM"])
    assert status == 0
    assert after == before


def test_g_cycles_the_gaits_and_the_command_names_it(keyboard, config):
    kb, master = keyboard
    assert type_keys(kb, master, b"w").gait is None
    assert type_keys(kb, master, b"g").gait == "tetrapod"
    command = type_keys(kb, master, b"gG")
    assert command.gait == "wave" and command.speed > 0  # the walk goes on in the new gait
    stopped = type_keys(kb, master, b" ")
    assert stopped.is_stop and stopped.gait == "wave"  # stopping keeps the chosen gait
    assert type_keys(kb, master, b"g").gait == "tripod"
