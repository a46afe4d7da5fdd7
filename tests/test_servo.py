"""ServoArray and the calibration mapping, checked against the register-level emulator."""

from __future__ import annotations

import dataclasses
import errno
import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexapod.config import load_config
from hexapod.drivers.servo import ServoArray
from hexapod.emulators.pca9685 import FakeBus
from hexapod.kinematics import body_to_leg, leg_inverse
from hexapod.model.servo_mapping import (
    counts_to_pulse_us,
    joint_to_servo_degrees,
    pulse_us_to_counts,
    pulse_us_to_servo_degrees,
    servo_degrees_to_joint,
    servo_degrees_to_pulse_us,
)
from hexapod.pca9685 import LED0_ON_L, HardwareError, channel_bytes

CONFIG = load_config()
LEFT, RIGHT = 0x40, 0x41
F_25 = 25e6 / (4096 * 122)  # prescale 121: the frequency a 25 MHz chip really runs at, 50.0288 Hz


def no_sleep(_seconds: float) -> None:
    pass


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def start_q(config=CONFIG) -> np.ndarray:
    return leg_inverse(body_to_leg(config.start_positions, config.origins), config.geometry)


def walk_q(k: int, dt: float = 0.02, config=CONFIG) -> np.ndarray:
    """A tripod-like foot motion around the start pose (legs 0, 2, 4 against 1, 3, 5), through IK."""
    phase = 2 * np.pi * k * dt / 1.2 + np.array([0, np.pi, 0, np.pi, 0, np.pi])
    feet = config.start_positions.copy()
    feet[:, 1] += 25 * np.sin(phase)
    feet[:, 2] += 20 * np.clip(np.cos(phase), 0, None)
    return leg_inverse(body_to_leg(feet, config.origins), config.geometry)


def servos(bus: FakeBus, config=CONFIG, **kwargs) -> ServoArray:
    kwargs.setdefault("sleep", no_sleep)
    return ServoArray(config, bus, **kwargs)


def with_oscillators(config, left: float, right: float):
    boards = {name: dataclasses.replace(b, oscillator_hz=left if name == "left" else right)
              for name, b in config.boards.items()}
    return config.replace(boards=boards)


def wrapped_difference(a, b):
    return np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))


# -- pure helpers ---------------------------------------------------------------------------


def test_pulse_and_count_helpers():
    pwm = CONFIG.pwm
    # docs/model.md, "Servo mapping": 0° ↔ 500 µs, 270° ↔ 2500 µs, linear between.
    assert servo_degrees_to_pulse_us([0, 135, 270], pwm) == pytest.approx([500, 1500, 2500])
    assert pulse_us_to_servo_degrees([500, 1500, 2500], pwm) == pytest.approx([0, 135, 270])
    # 1500 µs at 50.0288 Hz: 1500 · 50.0288 · 4096 / 1e6 = 1500 · 25/122 = 307.38 → 307.
    assert pulse_us_to_counts(1500, F_25) == 307
    assert counts_to_pulse_us(307, F_25) == pytest.approx(307 * 122 / 25)
    with pytest.raises(ValueError):
        pulse_us_to_counts(np.nan, F_25)
    with pytest.raises(ValueError):
        pulse_us_to_counts(21000, F_25)  # longer than a 19.99 ms frame


@settings(max_examples=50, deadline=None)
@given(st.floats(0, 270), st.floats(23e6, 27e6))
def test_helpers_invert_each_other(alpha, oscillator):
    pwm = CONFIG.pwm
    f = oscillator / (4096 * (round(oscillator / (4096 * 50)) - 1 + 1))
    pulse = servo_degrees_to_pulse_us(alpha, pwm)
    assert pulse_us_to_servo_degrees(pulse, pwm) == pytest.approx(alpha, abs=1e-9)
    # Quantised to whole counts: back within half a count.
    assert abs(counts_to_pulse_us(pulse_us_to_counts(pulse, f), f) - pulse) <= 0.5 * 1e6 / (f * 4096) + 1e-9


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-2 * np.pi, 2 * np.pi), min_size=18, max_size=18))
def test_vectorised_mapping_equals_joint_to_servo_degrees(values):
    q = np.array(values).reshape(6, 3)
    array = servos(FakeBus())
    expected = np.stack([joint_to_servo_degrees(q[leg.index], leg) for leg in CONFIG.legs])
    assert array.servo_degrees_for(q) == pytest.approx(expected, abs=1e-9)


# -- exact counts ---------------------------------------------------------------------------


def test_exact_counts_for_known_servo_angles():
    bus = FakeBus()
    array = servos(bus)
    array.begin()
    # counts = round(pulse · f_actual · 4096 / 1e6) and f_actual · 4096 / 1e6 = 25e6 / (122 · 1e6) = 25/122
    # counts per µs (prescale 121 at 25 MHz), with pulse = 500 + α · 2000/270 µs:
    #   0°: 500 µs → 102.46 → 102        90°: 1166.7 µs → 239.07 → 239     135°: 1500 µs → 307.38 → 307
    #   180°: 1833.3 µs → 375.68 → 376 (the nominal 50 Hz would give 375.47 → 375)   270°: 2500 µs → 512.30 → 512
    #   45°: 833.3 µs → 170.77 → 171
    alpha = np.array([[0, 90, 135], [180, 270, 45], [135, 135, 135],
                      [0, 90, 135], [180, 270, 45], [135, 135, 135]], dtype=float)
    expected = np.array([[102, 239, 307], [376, 512, 171], [307, 307, 307]] * 2)
    counts = array.write_degrees(alpha)
    assert (counts == expected).all()
    assert (bus.decode_counts(CONFIG) == expected).all()
    assert array.pulses_us == pytest.approx(expected * 122 / 25)  # what 4096 counts of 1/50.0288 s give
    # Decoding through the emulated chip's real prescale/oscillator lands within half a count of α.
    assert bus.decode_servo_degrees(CONFIG) == pytest.approx(alpha, abs=0.5 * 122 / 25 * 270 / 2000)


def test_each_board_uses_its_own_calibrated_oscillator():
    config = with_oscillators(CONFIG, 25e6, 27e6)
    bus = FakeBus(oscillator_hz={LEFT: 25e6, RIGHT: 27e6})
    array = servos(bus, config)
    array.begin()
    assert bus.device(LEFT).prescale == 121 and bus.device(RIGHT).prescale == 131
    # 27 MHz: round(27e6/(4096·50)) − 1 = 131, f = 27e6/(4096·132) = 49.94 Hz, 27/132 counts per µs:
    #   45°: 833.3 µs → 170.45 → 170    135°: 1500 µs → 306.82 → 307    270°: 2500 µs → 511.36 → 511
    alpha = np.full((6, 3), 135.0)
    alpha[3] = [45, 135, 270]
    counts = array.write_degrees(alpha)
    assert list(counts[3]) == [170, 307, 511]
    assert list(counts[0]) == [307, 307, 307]
    assert bus.decode_pulses_us(config)[3] == pytest.approx(np.array([170, 307, 511]) * 132 / 27)
    assert bus.decode_servo_degrees(config) == pytest.approx(alpha, abs=0.4)


def test_an_uncalibrated_oscillator_shows_in_the_decoded_pulse():
    # The configuration says 25 MHz but the right chip runs at 27 MHz: it gets prescale 121 and runs at
    # 27e6/(4096·122) = 54.03 Hz, so 307 counts last 307·122/27 = 1387 µs, not 1500 (≈ −15° on the servo).
    bus = FakeBus(oscillator_hz={LEFT: 25e6, RIGHT: 27e6})
    array = servos(bus)
    array.begin()
    array.write_degrees(np.full((6, 3), 135.0))
    pulses = bus.decode_pulses_us(CONFIG)
    assert pulses[0] == pytest.approx([307 * 122 / 25] * 3)
    assert pulses[3] == pytest.approx([307 * 122 / 27] * 3)
    assert bus.decode_servo_degrees(CONFIG)[3] == pytest.approx([135 - 15.2] * 3, abs=0.2)


def test_start_pose_round_trips_through_the_emulator():
    bus = FakeBus()
    array = servos(bus)
    array.begin()
    q = start_q()
    array.write(q)
    half_count = np.radians(0.5 * 122 / 25 * 270 / 2000)  # half a count in joint angle, 0.33°
    assert np.abs(wrapped_difference(bus.decode_joint_angles(CONFIG), q)).max() <= half_count + 1e-12
    assert np.abs(wrapped_difference(array.commanded_joint_angles, q)).max() < 1e-12


# -- messages and bytes ------------------------------------------------------------------------


def test_full_update_is_two_messages_76_bytes_one_stop():
    latches = []

    class Recording(FakeBus):
        def outputs_latched(self, addresses):
            latches.append(set(addresses))

    bus = Recording()
    array = servos(bus)
    q = start_q()
    array.begin(q)
    latches.clear()
    m = bus.mark()
    array.write(q + 0.05)  # 0.05 rad = 2.9° ≈ 4 counts: every one of the 18 servos changes
    assert bus.write_messages_since(m) == 2
    assert bus.wire_bytes_since(m) == 76  # per board: address + register + 9 channels × 4 = 38
    assert bus.transfers_since(m) == 1  # one i2c_rdwr: both boards latch at the same STOP
    assert latches == [{LEFT, RIGHT}]
    msgs = bus.transactions_since(m)
    assert [(t.address, t.register, len(t.data)) for t in msgs] == [(LEFT, LED0_ON_L, 36), (RIGHT, LED0_ON_L, 36)]
    counts = array.counts
    assert msgs[0].data == b"".join(channel_bytes(int(c)) for c in counts[:3].ravel())
    assert msgs[1].data == b"".join(channel_bytes(int(c)) for c in counts[3:].ravel())


def test_partial_updates_cost_only_the_changed_span():
    bus = FakeBus()
    array = servos(bus)
    q = start_q()
    array.begin(q)

    m = bus.mark()
    array.write(q)  # nothing changed: nothing on the wire
    assert bus.transactions_since(m) == []

    q1 = q.copy()
    q1[0, 0] += 0.05  # left_front q1 = left board channel 0
    m = bus.mark()
    array.write(q1)
    assert (bus.write_messages_since(m), bus.wire_bytes_since(m)) == (1, 6)  # address + register + 4

    q2 = q1.copy()
    q2[0, 0] += 0.05
    q2[2, 2] += 0.05  # left_rear q3 = channel 8: the span 0…8 goes, 7 unchanged channels re-sent inside it
    m = bus.mark()
    array.write(q2)
    assert (bus.write_messages_since(m), bus.wire_bytes_since(m)) == (1, 38)

    q3 = q2.copy()
    q3[1, 1] += 0.05  # left_middle q2 = left channel 4
    q3[3, 0] += 0.05  # right_front q1 = right channel 0
    m = bus.mark()
    array.write(q3)
    assert (bus.write_messages_since(m), bus.wire_bytes_since(m), bus.transfers_since(m)) == (2, 12, 1)
    assert (bus.decode_counts(CONFIG) == array.counts).all()


def test_begin_with_q_preloads_the_first_pulses():
    bus = FakeBus()
    array = servos(bus)
    q = start_q()
    array.begin(q)
    assert (bus.decode_counts(CONFIG) == array.counts).all()
    assert (array.counts > 0).all()
    rdwr = [t for t in bus.transactions if t.kind == "i2c_rdwr"]
    assert len(rdwr) == 2 and all(len(t.data) == 64 for t in rdwr)  # only the two preloads


# -- clamping, continuity, bad input -------------------------------------------------------------


def test_clamp_is_counted_every_write_and_logged_once_per_episode(caplog):
    bus = FakeBus()
    array = servos(bus)
    q = start_q()
    array.begin(q)
    too_far = q.copy()
    too_far[0, 2] = np.radians(240)  # left_front q3: α = 45 + 240 = 285° > max 270°
    max_counts = round((500 + 270 * 2000 / 270) * 25 / 122)  # 512
    with caplog.at_level(logging.WARNING, logger="hexapod.drivers.servo"):
        for _ in range(5):
            counts = array.write(too_far)
    assert counts[0, 2] == max_counts and bus.decode_counts(CONFIG)[0, 2] == max_counts
    assert array.clamped[0, 2] and array.clamped.sum() == 1
    assert array.clamp_counts[0, 2] == 5 and array.clamp_episodes[0, 2] == 1
    warnings = [r for r in caplog.records if r.name == "hexapod.drivers.servo"]
    assert len(warnings) == 1
    assert "left_front" in warnings[0].getMessage() and "q3" in warnings[0].getMessage()
    assert "285.0" in warnings[0].getMessage()
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="hexapod.drivers.servo"):
        array.write(q)  # back in range: the episode ends
        array.write(too_far)
        array.write(too_far)
    assert len([r for r in caplog.records if r.name == "hexapod.drivers.servo"]) == 1
    assert array.clamp_counts[0, 2] == 7 and array.clamp_episodes[0, 2] == 2


def test_left_q1_is_continuous_across_180_degrees():
    bus = FakeBus()
    array = servos(bus)
    q = start_q()
    array.begin(q)
    coxa = []
    alphas = []
    for deg in np.arange(170.0, 190.01, 0.25):
        q[0, 0] = np.arctan2(np.sin(np.radians(deg)), np.cos(np.radians(deg)))  # as IK gives it: jumps at 180°
        array.write(q)
        coxa.append(int(bus.decode_counts(CONFIG)[0, 0]))
        alphas.append(array.servo_degrees[0, 0])
    steps = np.diff(coxa)
    assert (steps >= 0).all() and steps.max() <= 1  # 0.25° ≈ 0.38 counts per step: no 360° jump
    # 20° of servo travel = 20 · 2000/270 µs · 25/122 counts/µs = 30.4 counts
    assert 29 <= coxa[-1] - coxa[0] <= 31
    assert np.diff(alphas) == pytest.approx(0.25)
    assert alphas[0] == pytest.approx(-45 + 170) and alphas[-1] == pytest.approx(-45 + 190)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_never_reach_the_bus(bad):
    bus = FakeBus()
    array = servos(bus)
    q = start_q()
    array.begin(q)
    before = array.counts
    q_bad = q.copy()
    q_bad[2, 2] = bad
    m = bus.mark()
    with pytest.raises(ValueError, match=r"q3 \(tibia\) of leg left_rear"):
        array.write(q_bad)
    with pytest.raises(ValueError, match="left_rear"):
        array.write_degrees(np.where(np.isfinite(q_bad), 135.0, bad))
    with pytest.raises(ValueError):
        array.set_servo_degrees("left_rear", 2, bad)
    assert bus.transactions_since(m) == []
    assert (array.counts == before).all() and (bus.decode_counts(CONFIG) == before).all()


def test_bad_shapes_and_names():
    array = servos(FakeBus())
    array.begin()
    with pytest.raises(ValueError, match="shape"):
        array.write(np.zeros((6, 2)))
    with pytest.raises(ValueError, match="unknown leg"):
        array.set_servo_degrees("left_tail", 0, 90)
    with pytest.raises(ValueError, match="joint"):
        array.set_servo_degrees(0, 3, 90)


def test_write_before_begin_raises():
    with pytest.raises(RuntimeError, match="begin"):
        servos(FakeBus()).write(start_q())


# -- single servos (calibration) and off ---------------------------------------------------------------


def test_set_servo_degrees_moves_one_servo():
    bus = FakeBus()
    array = servos(bus)
    array.begin(start_q())
    before = array.counts
    m = bus.mark()
    assert array.set_servo_degrees("right_middle", "femur", 180.0) == 376
    assert (bus.write_messages_since(m), bus.wire_bytes_since(m)) == (1, 6)
    assert array.channel_of("right_middle", "femur") == ("right", 4)
    assert bus.device(RIGHT).high_counts(4) == 376
    after = array.counts
    assert after[4, 1] == 376
    after[4, 1] = before[4, 1]
    assert (after == before).all()
    assert array.set_servo_degrees(0, 0, 300.0) == 512  # clamped to 270°
    assert array.clamp_counts[0, 0] == 1 and array.clamp_counts.sum() == 1


def test_release_servo_and_off():
    bus = FakeBus()
    array = servos(bus)
    array.begin(start_q())
    array.release_servo("left_middle", 1)
    assert np.isnan(bus.decode_pulses_us(CONFIG)[1, 1]) and array.counts[1, 1] == -1
    assert np.isfinite(bus.decode_pulses_us(CONFIG)[1, 0])
    m = bus.mark()
    array.off()
    # Both boards' ALL_LED_OFF_H in one i2c_rdwr: 2 messages of address + register + 1 byte, one STOP.
    assert (bus.write_messages_since(m), bus.wire_bytes_since(m), bus.transfers_since(m)) == (2, 6, 1)
    assert np.isnan(bus.decode_pulses_us(CONFIG)).all()
    assert (array.counts == -1).all() and np.isnan(array.pulses_us).all()
    q = start_q()
    array.write(q)
    assert (bus.decode_counts(CONFIG) == array.counts).all()


def test_sleep_and_wake_keep_the_pulses():
    bus = FakeBus()
    array = servos(bus)
    array.begin(start_q())
    array.sleep()
    assert np.isnan(bus.decode_pulses_us(CONFIG)).all()
    assert array.health_check(now=10.0)  # asleep on purpose is healthy
    array.wake()
    assert (bus.decode_counts(CONFIG) == array.counts).all()


def test_missing_board_names_it_with_bus_address_and_causes():
    bus = FakeBus(addresses=(LEFT,))
    array = servos(bus)
    with pytest.raises(HardwareError) as info:
        array.begin()
    text = str(info.value)
    assert "'right'" in text and "0x41" in text and "I2C bus 1" in text
    assert "i2cdetect -y 1" in text and "raspi-config" in text and "VCC" in text
    assert info.value.board == "right"


def test_from_config_with_a_given_bus():
    array = ServoArray.from_config(CONFIG, FakeBus(), sleep=no_sleep)
    array.begin()
    assert set(array.boards) == {"left", "right"}


# -- faults during a walk ---------------------------------------------------------------------------


def test_random_nack_storm_is_ridden_out_by_retries():
    # 30 % of all messages NACKed. A health read is two messages (register, then read), so one attempt fails
    # with 1 − 0.7² = 51 %; with 10 retries a call fails outright with 0.51¹¹ ≈ 6e-4, and this walk makes
    # ~450 calls (write + two reads per tick: every retried error triggers a health check at once).
    bus = FakeBus(nack_probability=0.3, seed=3)
    clock = Clock()
    array = servos(bus, retries=10, clock=clock)
    array.begin(walk_q(0))
    for k in range(150):
        clock.now = k * 0.02
        array.write(walk_q(k))
        array.health_check()
        assert (bus.decode_counts(CONFIG) == array.counts).all()
    assert bus.nacks > 50 and array.bus_errors > 0
    assert array.recoveries == 0  # retried NACKs are not resets: the health reads find the boards fine


def test_a_board_that_stops_answering_raises_naming_it():
    bus = FakeBus()
    array = servos(bus, retries=3)
    array.begin(start_q())
    bus.nack_probability = 1.0
    bus.nack_addresses = {RIGHT}
    with pytest.raises(HardwareError) as info:
        array.write(walk_q(10))
    assert info.value.board == "right" and info.value.address == RIGHT
    assert "'right' at 0x41" in str(info.value) and info.value.errno == errno.EREMOTEIO
    assert (bus.decode_counts(CONFIG)[:3] == array.counts[:3]).all()  # the left board still got its update


def test_brownout_mid_walk_is_found_within_a_second_and_restored():
    bus = FakeBus()
    clock = Clock()
    array = servos(bus, clock=clock, health_interval=0.5)
    dt = 0.02
    array.begin(walk_q(0))
    browned_out_at = recovered_at = None
    for k in range(1, 120):
        clock.now = k * dt
        array.write(walk_q(k))
        if k == 30:
            bus.brownout(RIGHT)
            browned_out_at = clock.now
            assert np.isnan(bus.decode_pulses_us(CONFIG)[3:]).all()  # the right legs went limp
        if not array.health_check() and recovered_at is None:
            recovered_at = clock.now
            assert (bus.decode_counts(CONFIG) == array.counts).all()  # the latest command, at once
        if recovered_at is None and browned_out_at is not None:
            assert np.isnan(bus.decode_pulses_us(CONFIG)[3:]).all()
        elif recovered_at is not None:
            assert (bus.decode_counts(CONFIG) == array.counts).all()
    assert recovered_at is not None and recovered_at - browned_out_at <= 1.0
    assert array.recoveries == 1 and array.boards["right"].recoveries == 1
    assert bus.device(RIGHT).mode1 == 0x20 and bus.device(RIGHT).prescale == 121
    joint_error = wrapped_difference(bus.decode_joint_angles(CONFIG), walk_q(119))
    assert np.abs(joint_error).max() < np.radians(0.4)


def test_health_checks_are_rate_limited_but_run_at_once_after_an_error():
    bus = FakeBus()
    clock = Clock()
    array = servos(bus, clock=clock, health_interval=0.5)
    array.begin(walk_q(0))
    m = bus.mark()
    for k in range(100):  # 2 s of 20 ms ticks
        clock.now = k * 0.02
        array.write(walk_q(k))
        array.health_check()
    reads = [t for t in bus.transactions_since(m) if t.read]
    assert 3 <= array.health_checks <= 4 and len(reads) == 2 * array.health_checks
    assert all(t.register == 0x00 and t.wire_bytes == 2 for t in reads)  # MODE1
    clock.now += 0.02
    bus.fail_next(1)
    array.write(walk_q(101))
    checks = array.health_checks
    array.health_check()
    assert array.health_checks == checks + 1


def test_decode_joint_angles_matches_servo_degrees_to_joint():
    bus = FakeBus()
    array = servos(bus)
    array.begin(start_q())
    alpha = bus.decode_servo_degrees(CONFIG)
    expected = np.stack([servo_degrees_to_joint(alpha[leg.index], leg) for leg in CONFIG.legs])
    assert bus.decode_joint_angles(CONFIG) == pytest.approx(expected)


def test_smbus_only_adapter_still_drives_every_servo():
    bus = FakeBus(plain_i2c=False)
    array = servos(bus)
    array.begin()
    m = bus.mark()
    array.write(start_q())
    # Without I2C_RDWR a board's 36 data bytes need two SMBus blocks (32 + 4 bytes, whole channels).
    assert bus.write_messages_since(m) == 4 and bus.wire_bytes_since(m) == 2 * (2 + 32 + 2 + 4)
    assert (bus.decode_counts(CONFIG) == array.counts).all()
    array.off()
    assert np.isnan(bus.decode_pulses_us(CONFIG)).all()


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["walk", "hold", "left", "right", "servo", "release", "fail", "brownout"]),
                          st.integers(0, 17), st.integers(1, 5)), min_size=5, max_size=40))
def test_the_usual_ticks_own_staging_sends_what_the_boards_would(steps):
    """The usual tick stages the boards' runs itself (one XOR against what they hold) and lets them catch up
    later: tick after tick, with held poses, one board's legs moving, single servos set or released, NACKs
    (some beyond the retries: a board suspected, its channels re-sent) and brown-outs in between, it puts the
    same bytes on the bus as boards that stage every tick themselves, and the boards end up knowing the same."""
    buses = FakeBus(), FakeBus()
    arrays = [servos(bus, retries=2, lost_after=10.0) for bus in buses]
    for array in arrays:
        array.begin(walk_q(0), now=0.0)
    fast_ticks = 0
    q = walk_q(0)
    for k, (kind, servo, n) in enumerate(steps, start=1):
        i, j = divmod(servo, 3)
        if kind == "walk":
            q = walk_q(k)
        elif kind in ("left", "right"):  # only one board's legs move
            q = q.copy()
            moving = slice(0, 3) if kind == "left" else slice(3, 6)
            q[moving] = walk_q(k)[moving]
        for array, bus in zip(arrays, buses, strict=True):
            if kind == "servo":
                array.set_servo_degrees(i, j, 90.0 + n)
            elif kind == "release":
                array.release_servo(i, j)
            elif kind == "fail":
                bus.fail_next(n)
            elif kind == "brownout":
                bus.brownout(RIGHT if i >= 3 else LEFT)
        fast_ticks += arrays[0]._tick_held is not None
        arrays[1].boards  # noqa: B018 (the property hands the tick to the boards: they stage it themselves)
        for array in arrays:
            array.write(q)
            array.health_check(k * 0.02)
    usual, twin = buses
    assert [(t.address, t.read, t.data) for t in usual.transactions] == \
        [(t.address, t.read, t.data) for t in twin.transactions]
    assert (arrays[0].counts == arrays[1].counts).all()
    assert [b.commanded for b in arrays[0].boards.values()] == [b.commanded for b in arrays[1].boards.values()]
    assert all(b.settled for b in arrays[0].boards.values()) == all(b.settled for b in arrays[1].boards.values())
    if sum(kind == "walk" for kind, _, _ in steps) >= 3 and not {"fail", "brownout", "servo"} & {s[0] for s in steps}:
        assert fast_ticks > 0
