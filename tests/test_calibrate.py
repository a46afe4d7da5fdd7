"""`hexapod calibrate`: the arithmetic, saving into the TOML file, the session on the bus emulator,
and the real program driven through a pseudo-terminal with real keystrokes."""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import select
import signal
import subprocess
import sys
import termios
import time
from pathlib import Path

import numpy as np
import pytest

from hexapod.app.calibrate import (
    Calibration,
    CalibrationError,
    CalibrationSession,
    Terminal,
    flipped_offset,
    oscillator_from_frequency,
    oscillator_from_pulse,
    parse_measurement,
    reference_offset,
    save_calibration,
)
from hexapod.config import ConfigError, default_config_path, load_config
from hexapod.emulators.pca9685 import FakeBus

from .conftest import ROOT

# -- the calibration arithmetic, written out independently of the package ---------------------------------

PERIOD_COUNTS = 4096


def expected_counts(alpha: float, oscillator_hz: float = 25e6, frequency: float = 50.0) -> int:
    """α → pulse µs → counts at the frequency the chip really runs at (docs/model.md, "Servo mapping"; the datasheet)."""
    prescale = round(oscillator_hz / (PERIOD_COUNTS * frequency)) - 1
    actual = oscillator_hz / (PERIOD_COUNTS * (prescale + 1))
    pulse = 500.0 + alpha / 270.0 * 2000.0
    return round(pulse * actual * PERIOD_COUNTS / 1e6)


def test_reference_offset_formula():
    # offset = α − direction·q_ref: right femur (q_ref 0), left coxa (q_ref 180°), tibia (q_ref 90°), reversed tibia.
    assert reference_offset(140.0, 1, 0.0) == 140.0
    assert reference_offset(135.0, 1, math.pi) == pytest.approx(-45.0)
    assert reference_offset(142.0, 1, math.pi / 2) == pytest.approx(52.0)
    assert reference_offset(142.0, -1, math.pi / 2) == pytest.approx(232.0)


def test_flip_keeps_the_reference_angle():
    # α_ref = offset + d·q_ref before; offset' + (−d)·q_ref after must be the same angle.
    for offset, d, q_ref in [(52.0, 1, 90.0), (-45.0, 1, 180.0), (225.0, -1, 90.0), (140.0, 1, 0.0)]:
        alpha_ref = offset + d * q_ref
        new = flipped_offset(offset, alpha_ref)
        assert new + (-d) * q_ref == pytest.approx(alpha_ref)


def test_oscillator_from_pulse_inverts_the_chip():
    # A chip at 26.1 MHz running prescale 121 (what 25 MHz/50 Hz gives): how long are 307 counts?
    true_osc, prescale, counts = 26.1e6, 121, 307
    width_us = counts / (true_osc / (4096 * (prescale + 1)) * 4096) * 1e6
    assert oscillator_from_pulse(counts, prescale, width_us) == pytest.approx(true_osc, rel=1e-12)
    # Equivalent to osc_old·commanded/measured when "commanded" is the width the counts stand for at osc_old.
    commanded = counts * (prescale + 1) * 1e6 / 25e6
    assert oscillator_from_pulse(counts, prescale, width_us) == pytest.approx(25e6 * commanded / width_us)
    assert oscillator_from_frequency(prescale, true_osc / (4096 * 122)) == pytest.approx(true_osc)
    with pytest.raises(CalibrationError):
        oscillator_from_pulse(307, 121, 0.0)
    with pytest.raises(CalibrationError):
        oscillator_from_frequency(121, -50.0)


def test_parse_measurement():
    assert parse_measurement("1523") == ("pulse", 1523.0)
    assert parse_measurement(" 1523.5 us") == ("pulse", 1523.5)
    assert parse_measurement("1,5ms") == ("pulse", 1500.0)
    assert parse_measurement("50.6Hz") == ("frequency", 50.6)
    assert parse_measurement("0.0506 kHz") == ("frequency", pytest.approx(50.6))
    with pytest.raises(CalibrationError, match="not a measurement"):
        parse_measurement("fast")


# -- saving into the TOML file ---------------------------------------------------------------------------------


def changed_lines(before: str, after: str) -> list[tuple[str, str]]:
    a, b = before.splitlines(), after.splitlines()
    assert len(a) == len(b), "saving must not add or remove lines"
    return [(x, y) for x, y in zip(a, b, strict=True) if x != y]


def test_save_changes_only_the_values_and_keeps_comments(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(config_text, encoding="utf-8")
    changes = [(("legs", "right_front", "joints", 1, "offset"), 137.5),
               (("legs", "right_front", "joints", 1, "direction"), 1),
               (("legs", "left_rear", "joints", 2, "max"), 250.0),
               (("boards", "left", "oscillator_hz"), 26_312_345.0)]
    result = save_calibration(path, changes, now=0.0)
    after = path.read_text(encoding="utf-8")
    diff = changed_lines(config_text, after)
    assert diff == [
        ("oscillator_hz = 25_000_000  # measure per board: real chips run 23–27 MHz",
         "oscillator_hz = 26_312_345  # measure per board: real chips run 23–27 MHz"),
        ("  { channel = 8, offset = 45.0, direction = 1, min = 0.0, max = 270.0 },",
         "  { channel = 8, offset = 45.0, direction = 1, min = 0.0, max = 250.0 },"),
        ("  { channel = 1, offset = 135.0, direction = -1, min = 0.0, max = 270.0 },",
         "  { channel = 1, offset = 137.5, direction = 1, min = 0.0, max = 270.0 },"),
    ]
    assert result.backup is not None and result.backup.read_text(encoding="utf-8") == config_text
    assert result.backup.name.startswith("robot.toml.") and result.backup.suffix == ".bak"
    loaded = load_config(path)
    assert loaded.legs[3].joints[1].offset == 137.5 and loaded.legs[3].joints[1].direction == 1
    assert loaded.boards["left"].oscillator_hz == 26_312_345
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["robot.toml", result.backup.name])


def test_save_refuses_an_unusable_result_and_leaves_the_file(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(config_text, encoding="utf-8")
    before = path.read_bytes()
    # min above max is not a usable description.
    with pytest.raises(ConfigError, match=r"legs\.left_front\.joints\[0\]\.min.*not saved") as err:
        save_calibration(path, [(("legs", "left_front", "joints", 0, "min"), 280.0)])
    assert str(path) in str(err.value)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["robot.toml"]  # no backup, no temporary file left


def test_save_writes_through_a_symlink(tmp_path, config_text):
    real = tmp_path / "real.toml"
    real.write_text(config_text, encoding="utf-8")
    link = tmp_path / "robot.toml"
    link.symlink_to(real)
    save_calibration(link, [(("legs", "left_front", "joints", 1, "offset"), 140.0)])
    assert link.is_symlink() and link.resolve() == real
    assert load_config(real).legs[0].joints[1].offset == 140.0


def test_save_keeps_edits_made_meanwhile(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(config_text, encoding="utf-8")
    # Someone edits another key after calibrate loaded the file: saving re-reads the file and keeps it.
    path.write_text(config_text.replace("step_height = 30.0", "step_height = 35.0"), encoding="utf-8")
    save_calibration(path, [(("legs", "left_front", "joints", 1, "offset"), 140.0)], backup=False)
    loaded = load_config(path)
    assert loaded.gait.step_height == 35.0 and loaded.legs[0].joints[1].offset == 140.0


def test_no_changes_write_nothing(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(config_text, encoding="utf-8")
    mtime = path.stat().st_mtime_ns
    assert save_calibration(path, []).backup is None
    assert path.stat().st_mtime_ns == mtime and len(list(tmp_path.iterdir())) == 1


# -- the session on the bus emulator ----------------------------------------------------------------------------


def fake_bus(config, oscillators=None) -> FakeBus:
    addresses = [b.address for b in config.boards.values()]
    return FakeBus(addresses, oscillators or {b.address: b.oscillator_hz for b in config.boards.values()})


@pytest.fixture()
def session(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(config_text, encoding="utf-8")
    config = load_config(path)
    bus = fake_bus(config)
    s = CalibrationSession(config, bus)
    s.begin()
    return s


def test_session_starts_released_and_drives_a_servo_only_when_moved(session):
    bus, config = session.bus, session.config
    assert (bus.decode_counts(config) == -1).all()
    session.select(1, 2)  # left_middle tibia, q_ref = 90°, offset 45 → reference at 135°
    assert session.jog(5.0).startswith("left_middle tibia driven at 135.0°")
    counts = bus.decode_counts(config)
    assert counts[1, 2] == expected_counts(135.0)
    assert (np.delete(counts.ravel(), 1 * 3 + 2) == -1).all(), "only the selected servo may be driven"
    session.jog(5.0)
    session.jog(-1.0)
    assert bus.decode_counts(config)[1, 2] == expected_counts(139.0)
    assert session.status().q_deg == pytest.approx(94.0)


def test_session_reference_flip_and_limits(session):
    bus, config = session.bus, session.config
    session.select(4, 1)  # right_middle femur: offset 135, direction −1
    session.engage()
    session.jog(7.0)
    session.set_reference()
    s = session.servo_cal()
    assert s.offset == 142.0 and s.direction == -1
    counts = bus.decode_counts(config)[4, 1]
    session.flip()
    assert (s.offset, s.direction) == (142.0, 1)  # q_ref = 0: the reference angle stays 142°
    assert bus.decode_counts(config)[4, 1] == counts, "flipping must not move the servo"
    session.jog(-10.0)
    assert session.status().q_deg == pytest.approx(-10.0)
    session.set_min()
    assert s.min == 132.0
    with pytest.raises(CalibrationError, match="above min"):
        session.set_max()
    assert "at its min" in session.jog(-1.0)  # enforced: no further
    assert bus.decode_counts(config)[4, 1] == expected_counts(132.0)
    with pytest.raises(CalibrationError, match="outside"):
        session.go_to(120.0)
    session.toggle_limits()
    session.jog(-5.0)
    assert bus.decode_counts(config)[4, 1] == expected_counts(127.0)
    assert session.dirty
    session.revert()
    assert not session.dirty


def test_session_left_coxa_reference_at_180_degrees(session):
    session.select(0, 0)  # left_front coxa: q_ref = 180°
    session.engage()
    session.jog(-4.0)
    session.set_reference()
    assert session.servo_cal().offset == pytest.approx(131.0 - 180.0)
    assert session.status().q_deg == pytest.approx(180.0)
    assert session.reference_alpha() == pytest.approx(131.0)


def test_oscillator_trim_against_an_emulated_chip_that_runs_fast(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(config_text, encoding="utf-8")
    config = load_config(path)
    true_osc = 26_300_000.0  # the left board's chip; the description still says 25 MHz
    bus = fake_bus(config, {0x40: true_osc, 0x41: 25e6})
    s = CalibrationSession(config, bus)
    s.begin()
    s.select(0, 1)
    s.go_to(135.0)
    assert s.status().pulse_us == pytest.approx(1500.0, abs=2.5)
    measured = float(bus.decode_pulses_us(config)[0, 1])  # what a scope on channel 1 shows
    assert measured == pytest.approx(1500.0 * 25e6 / true_osc, rel=0.003)  # ≈ −5 % short: wrong angle
    s.trim(*parse_measurement(f"{measured:.3f}us"))
    assert s.cal.oscillators["left"] == pytest.approx(true_osc, rel=1e-6)  # typed to 1 ns: ±0.5 ns of 1425 µs
    # The board was re-initialised with the corrected prescale: the scope now reads the intended width.
    assert float(bus.decode_pulses_us(config)[0, 1]) == pytest.approx(1500.0, abs=2.5)
    assert bus.device(0x40).prescale == round(true_osc / (4096 * 50)) - 1
    # The frame rate gives the same answer.
    s.trim("frequency", bus.device(0x40).frequency)
    assert s.cal.oscillators["left"] == pytest.approx(true_osc, abs=2.0)
    with pytest.raises(CalibrationError, match="outside 20–30 MHz"):
        s.trim("pulse", 900.0)
    s.save()
    assert load_config(path).boards["left"].oscillator_hz == pytest.approx(true_osc, abs=2.0)


def test_calibration_apply_and_changes(config):
    cal = Calibration.from_config(config)
    base = cal.copy()
    cal.servos[3][2].offset = 200.0
    cal.oscillators["right"] = 24.5e6
    applied = cal.apply(config)
    assert applied.legs[3].joints[2].offset == 200.0 and applied.boards["right"].oscillator_hz == 24.5e6
    wide = cal.apply(config, full_travel=True)
    assert all(j.min == 0.0 and j.max == 270.0 for leg in wide.legs for j in leg.joints)
    assert cal.changes(config, base) == [(("legs", "right_front", "joints", 2, "offset"), 200.0),
                                         (("boards", "right", "oscillator_hz"), 24.5e6)]


def test_terminal_restores_settings_after_an_exception():
    master, slave = os.openpty()
    try:
        before = termios.tcgetattr(slave)
        with pytest.raises(RuntimeError), Terminal(slave, io.StringIO()) as term:
            assert not termios.tcgetattr(slave)[3] & termios.ECHO
            os.write(master, b"\x1b[5~x\x1b[Z\r")
            assert [term.read_key(1.0) for _ in range(4)] == ["pgup", "x", "btab", "enter"]
            raise RuntimeError("boom")
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)


# -- the real program through a pseudo-terminal ----------------------------------------------------------------------

FRAME = b"\x1b[H\x1b[2J"
FRAME_END = re.compile(rb"q quit\r?\r\n$")


class Screen:
    """`python -m hexapod calibrate --bus fake` on a pty: send keys, read the frames it draws."""

    def __init__(self, config_path: Path) -> None:
        self.master, self.slave = os.openpty()
        self.attrs_before = termios.tcgetattr(self.slave)
        env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hexapod", "calibrate", "--bus", "fake", "--config", str(config_path)],
            stdin=self.slave, stdout=self.slave, stderr=self.slave, start_new_session=True, env=env)
        self.buffer = b""
        self.wait_frames(1)

    def _pump(self, timeout: float) -> bool:
        ready, _, _ = select.select([self.master], [], [], timeout)
        if not ready:
            return False
        try:
            data = os.read(self.master, 65536)
        except OSError:
            return False
        self.buffer += data
        return bool(data)

    @property
    def frames(self) -> list[bytes]:
        return self.buffer.split(FRAME)[1:]

    def wait_frames(self, n: int, timeout: float = 10.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            frames = self.frames
            if len(frames) >= n and FRAME_END.search(frames[n - 1]):
                return frames[-1].decode("utf-8", errors="replace")
            if self.proc.poll() is not None and not self._pump(0.1):
                break
            self._pump(0.05)
        raise AssertionError(f"no frame {n} from calibrate; output so far:\n{self.buffer.decode(errors='replace')}")

    def key(self, data: bytes | str) -> str:
        """Send one key; return the frame drawn after it."""
        n = len(self.frames)
        os.write(self.master, data.encode() if isinstance(data, str) else data)
        return self.wait_frames(n + 1)

    def type(self, text: str) -> str:
        for char in text:
            screen = self.key(char)
        return screen

    def finish(self, timeout: float = 10.0) -> tuple[int, str]:
        code = self.proc.wait(timeout)
        while self._pump(0.1):
            pass
        tail = self.buffer.rsplit(FRAME, 1)[-1].decode("utf-8", errors="replace")
        return code, tail

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


def field(screen: str, pattern: str) -> str:
    match = re.search(pattern, screen)
    assert match, f"{pattern!r} not on the screen:\n{screen}"
    return match.group(1)


def selected(screen: str) -> dict[str, float | str]:
    return {
        "servo": field(screen, r"servo\s+(\d+)/18"),
        "leg": field(screen, r"servo\s+\d+/18\s+leg \d (\w+)"),
        "joint": field(screen, r"servo\s+\d+/18\s+leg \d \w+\s+(\w+)"),
        "channel": int(field(screen, r"channel (\d+)")),
        "alpha": field(screen, r"servo angle\s+(\S+)°"),
        "q": field(screen, r"joint angle\s+(\S+)°"),
        "counts": field(screen, r"output  counts (\S+)"),
        "emulated": field(screen, r"emulator counts (\S+)"),
        "offset": float(field(screen, r"calibration  offset (\S+)°")),
        "direction": int(field(screen, r"direction ([+-]\d)")),
    }


@pytest.fixture()
def config_copy(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(config_text, encoding="utf-8")
    return path


@pytest.fixture()
def screen(config_copy):
    s = Screen(config_copy)
    yield s
    s.close()


def test_pty_jog_set_reference_flip_and_save(screen, config_copy, config_text):
    first = screen.frames[0].decode()
    assert "released" in first and "servo  1/18  leg 1 left_front  coxa" in first
    assert "UNSAVED" not in first
    screen.key("2")
    shown = selected(screen.key("t"))
    assert (shown["leg"], shown["joint"], shown["channel"]) == ("left_middle", "tibia", 5)
    assert shown["counts"] == "OFF" and shown["emulated"] == "OFF"

    # The first move drives the servo to its reference angle: 45 + 1·90 = 135°.
    shown = selected(screen.key(b"\x1b[5~"))  # PgUp
    assert shown["alpha"] == "135.0" and int(shown["counts"]) == expected_counts(135.0)
    assert int(shown["emulated"]) == expected_counts(135.0)
    screen.key("]")  # +5
    screen.key("+")
    shown = selected(screen.key(b"\x1b[A"))  # ↑: +1
    assert shown["alpha"] == "142.0" and shown["q"] == "97.0"
    assert int(shown["counts"]) == int(shown["emulated"]) == expected_counts(142.0)

    # z: offset = α − direction·q_ref = 142 − 90 = 52.
    after_z = screen.key("z")
    shown = selected(after_z)
    assert (shown["offset"], shown["direction"], shown["q"]) == (52.0, 1, "90.0")
    assert "UNSAVED CHANGES" in after_z
    # d: direction −1, offset' = 2·α_ref − offset = 2·142 − 52 = 232; the servo stays.
    shown = selected(screen.key("d"))
    assert (shown["offset"], shown["direction"]) == (232.0, -1)
    assert int(shown["emulated"]) == expected_counts(142.0)
    shown = selected(screen.key("-"))
    assert shown["alpha"] == "141.0" and shown["q"] == "91.0"  # (141 − 232)·(−1)
    assert int(shown["emulated"]) == expected_counts(141.0)

    saved = screen.key("s")
    assert "saved 2 value(s)" in saved and "UNSAVED" not in saved
    os.write(screen.master, b"q")  # saved: quits at once
    code, tail = screen.finish()
    assert code == 0 and "saved to" in tail and "every servo released" in tail

    after = config_copy.read_text(encoding="utf-8")
    assert changed_lines(config_text, after) == [
        ("  { channel = 5, offset = 45.0, direction = 1, min = 0.0, max = 270.0 },",
         "  { channel = 5, offset = 232.0, direction = -1, min = 0.0, max = 270.0 },")]
    # The text around the change, comments included, is as it was.
    context = re.search(r"\[legs\.left_middle\]    # leg 2\n.*?\n\]\n", after, re.S).group(0)
    assert "joints = [   # q1 coxa, q2 femur, q3 tibia" in context
    assert "# A left leg points along −x" in after and "# hexapod robot description." in after
    backups = list(config_copy.parent.glob("robot.toml.*.bak"))
    assert len(backups) == 1 and backups[0].read_text(encoding="utf-8") == config_text
    assert termios.tcgetattr(screen.slave) == screen.attrs_before
    loaded = load_config(config_copy).legs[1].joints[2]
    assert (loaded.offset, loaded.direction) == (232.0, -1)


def test_pty_quit_without_saving_asks_and_leaves_the_file_byte_identical(screen, config_copy):
    before = config_copy.read_bytes()
    screen.key("g")
    screen.key("]")
    screen.key("z")
    screen.key("m")
    asked = screen.key("q")
    assert "quit WITHOUT saving? (y/n)" in asked
    screen.key("n")
    stays = screen.key("\r")
    assert "not quitting" in stays and "UNSAVED CHANGES" in stays
    screen.key("q")
    screen.key("y")
    os.write(screen.master, b"\r")
    code, tail = screen.finish()
    assert code == 0 and "unsaved changes discarded" in tail
    assert config_copy.read_bytes() == before
    assert sorted(p.name for p in config_copy.parent.iterdir()) == ["robot.toml"]
    assert termios.tcgetattr(screen.slave) == screen.attrs_before


def test_pty_sigterm_restores_the_terminal_and_saves_nothing(screen, config_copy):
    before = config_copy.read_bytes()
    screen.key("]")
    screen.key("]")
    assert "UNSAVED CHANGES" in screen.key("z")
    screen.proc.send_signal(signal.SIGTERM)
    code, tail = screen.finish()
    assert code == 128 + signal.SIGTERM
    assert "stopped by SIGTERM" in tail and "unsaved changes discarded" in tail and "every servo released" in tail
    assert config_copy.read_bytes() == before
    assert termios.tcgetattr(screen.slave) == screen.attrs_before


def test_pty_oscillator_trim_prompt(screen):
    screen.key("g")  # drive left_front coxa at its reference (135° → 1500 µs nominal)
    asked = screen.key("o")
    assert re.search(r"scope on board left channel 0: \d+ counts", asked)
    counts = int(field(asked, r"channel 0: (\d+) counts"))
    screen.type("1450")
    trimmed = screen.key("\r")
    expected = counts * 122 * 1e6 / 1450.0
    assert f"{expected / 1e6:.4f} MHz" in trimmed
    assert "UNSAVED CHANGES" in trimmed


def test_calibrate_needs_a_terminal(config_copy):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    run = subprocess.run([sys.executable, "-m", "hexapod", "calibrate", "--bus", "fake", "--config", str(config_copy)],
                         stdin=subprocess.DEVNULL, capture_output=True, text=True, env=env, timeout=30)
    assert run.returncode == 2 and "needs an interactive terminal" in run.stderr


def test_default_config_is_not_touched_by_the_tests():
    assert default_config_path().read_bytes() == (ROOT / "config" / "robot.toml").read_bytes()
