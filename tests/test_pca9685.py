"""The PCA9685 driver against the register-level emulator."""

from __future__ import annotations

import errno
import logging

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexapod.emulators.pca9685 import FakeBus
from hexapod.pca9685 import (
    AI,
    ALL_LED_OFF_H,
    ALLCALL,
    LAST_LED_REGISTER,
    LED0_ON_L,
    MODE1,
    MODE2,
    OCH,
    OUTDRV,
    PCA9685,
    PRE_SCALE,
    RESTART,
    SLEEP,
    HardwareError,
    actual_frequency,
    channel_bytes,
    open_i2c_bus,
    prescale_for,
)

A = 0x40


def no_sleep(_seconds: float) -> None:
    pass


def board(bus: FakeBus, **kwargs) -> PCA9685:
    kwargs.setdefault("sleep", no_sleep)
    kwargs.setdefault("name", "left")
    kwargs.setdefault("bus_number", 1)
    return PCA9685(bus, A, **kwargs)


def block_rules_hold(bus: FakeBus, mark: int) -> None:
    """Every channel write is whole channels, inside LED0_ON_L…LED15_OFF_H."""
    for t in bus.transactions_since(mark):
        if t.read or t.register is None or not LED0_ON_L <= t.register <= LAST_LED_REGISTER:
            continue
        assert (t.register - LED0_ON_L) % 4 == 0, t
        assert len(t.data) % 4 == 0 and t.data, t
        assert t.register + len(t.data) - 1 <= LAST_LED_REGISTER, t


def test_prescale_and_actual_frequency():
    # 25e6 / (4096 · 50) = 122.07 → round − 1 = 121 (0x79); 27 MHz → 131.84 → 131; 24 MHz → 117.19 → 116.
    assert prescale_for(25e6, 50.0) == 121
    assert prescale_for(27e6, 50.0) == 131
    assert prescale_for(24e6, 50.0) == 116
    assert actual_frequency(25e6, 121) == pytest.approx(50.0288, abs=1e-4)
    chip = board(FakeBus())
    assert chip.prescale == 121 and chip.actual_frequency == pytest.approx(25e6 / (4096 * 122))
    assert chip.counts_per_us == pytest.approx(25 / 122)  # 4096·f/1e6 = 25e6/(122·1e6) counts per µs
    with pytest.raises(ValueError, match="PRE_SCALE"):
        prescale_for(25e6, 10.0)  # needs 609
    with pytest.raises(ValueError, match="left"):
        PCA9685(FakeBus(), A, frequency=2000.0, name="left")


def test_constructing_touches_nothing():
    bus = FakeBus(addresses=())
    PCA9685(bus, A)
    assert bus.transactions == []


def test_begin_sets_the_registers():
    bus = FakeBus()
    chip = board(bus)
    chip.begin()
    dev = bus.device(A)
    assert dev.prescale == 121  # 0x79 for 50 Hz at 25 MHz
    assert dev.mode1 == AI  # auto-increment on, ALLCALL off, awake (SLEEP clear), no RESTART pending
    assert not dev.mode1 & (ALLCALL | SLEEP | RESTART)
    assert dev.mode2 == OUTDRV  # totem-pole, OCH = 0: outputs change at STOP
    assert not dev.mode2 & OCH
    assert dev.output_enabled
    assert all(dev.full_off(ch) for ch in range(16))  # nothing commanded yet: limp
    assert bus.device(0x41).mode1 == 0x11  # the other board untouched


def test_begin_order_follows_the_datasheet_sequence():
    bus = FakeBus()
    board(bus).begin()
    writes = [(t.register, t.data) for t in bus.transactions if not t.read and t.data]
    assert writes[0] == (MODE1, bytes((SLEEP | AI,)))
    assert writes[1] == (MODE2, bytes((OUTDRV,)))
    assert writes[2] == (PRE_SCALE, bytes((121,)))
    assert writes[3][0] == LED0_ON_L and len(writes[3][1]) == 64  # preload all 16 channels while asleep
    assert writes[4] == (MODE1, bytes((AI,)))  # wake


def test_begin_uses_the_calibrated_oscillator():
    bus = FakeBus(oscillator_hz={A: 27e6, 0x41: 25e6})
    chip = board(bus, oscillator_hz=27e6)
    chip.begin({0: 307})
    assert bus.device(A).prescale == 131
    # 307 counts at 27e6 / (4096·132) = 49.94 Hz: 307·132/27 = 1500.9 µs.
    assert bus.device(A).pulse_us(0) == pytest.approx(307 * 132 / 27)


def test_begin_preloads_commanded_counts_before_waking():
    bus = FakeBus()
    chip = board(bus)
    chip.begin({0: 300, 5: 400})
    dev = bus.device(A)
    assert dev.high_counts(0) == 300 and dev.high_counts(5) == 400 and dev.full_off(1)
    m = bus.mark()
    assert chip.write_counts({0: 300, 5: 400}) == 0  # already there
    assert bus.transactions_since(m) == []


def test_missing_board_names_bus_and_address_and_lists_causes():
    bus = FakeBus(addresses=(0x41,))
    chip = board(bus, retries=2)
    with pytest.raises(HardwareError) as info:
        chip.begin()
    text = str(info.value)
    for needle in ("'left'", "0x40", "I2C bus 1", "/dev/i2c-1", "does not answer", "raspi-config",
                   "dtparam=i2c_arm=on", "i2cdetect -y 1", "VCC", "SDA/SCL", "Errno 121"):
        assert needle in text, needle
    assert info.value.address == A and info.value.bus_number == 1 and info.value.errno == errno.EREMOTEIO
    assert [t.error for t in bus.transactions] == [errno.EREMOTEIO] * 3  # first try + 2 retries


def test_verification_catches_a_chip_that_ignores_pre_scale():
    class Stubborn(FakeBus):
        def write_byte_data(self, i2c_addr, register, value, force=None):
            if register == PRE_SCALE:
                value = 30
            super().write_byte_data(i2c_addr, register, value)

    with pytest.raises(HardwareError, match=r"PRE_SCALE reads back 30, expected 121"):
        board(Stubborn()).begin()


def test_write_requires_begin():
    with pytest.raises(RuntimeError, match="begin"):
        board(FakeBus()).write_counts({0: 300})


def test_write_counts_sends_one_block_over_the_changed_span():
    bus = FakeBus()
    chip = board(bus)
    chip.begin({ch: 300 for ch in range(9)})
    m = bus.mark()
    assert chip.write_counts({2: 310, 6: 320, 4: 300}) == 5  # 4 unchanged: the span is channels 2…6
    (t,) = bus.transactions_since(m)
    assert t.register == LED0_ON_L + 4 * 2
    assert t.data == channel_bytes(310) + channel_bytes(300) * 3 + channel_bytes(320)
    assert t.wire_bytes == 1 + 1 + 5 * 4
    m = bus.mark()
    assert chip.write_counts({2: 310, 6: 320}) == 0
    assert bus.transactions_since(m) == []


def test_channel_15_block_ends_at_0x45_and_mode1_is_untouched():
    bus = FakeBus()
    chip = board(bus)
    chip.begin()
    m = bus.mark()
    chip.write_counts({15: 511, 14: 200})
    (t,) = bus.transactions_since(m)
    assert t.register == 0x3E and t.register + len(t.data) - 1 == LAST_LED_REGISTER
    dev = bus.device(A)
    assert dev.mode1 == AI and dev.high_counts(15) == 511 and dev.high_counts(14) == 200


def test_full_off_per_channel_with_none():
    bus = FakeBus()
    chip = board(bus)
    chip.begin({0: 300, 1: 300})
    chip.write_counts({1: None})
    assert bus.device(A).full_off(1) and bus.device(A).high_counts(0) == 300


@pytest.mark.parametrize("bad", [{16: 300}, {-1: 300}, {0: 4096}, {0: -1}, {0: 1.5}, {0: True}])
def test_bad_channels_or_counts_raise(bad):
    chip = board(FakeBus())
    chip.begin()
    with pytest.raises(ValueError, match="left"):
        chip.write_counts(bad)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.dictionaries(st.integers(0, 15), st.one_of(st.none(), st.integers(0, 4095)), max_size=6),
                max_size=8))
def test_random_writes_keep_chip_equal_to_command_and_blocks_whole(updates):
    bus = FakeBus()
    chip = board(bus)
    chip.begin()
    m = bus.mark()
    expected: dict[int, int | None] = dict.fromkeys(range(16))
    for update in updates:
        before = bus.mark()
        chip.write_counts(update)
        assert bus.write_messages_since(before) <= 1
        expected.update(update)
        dev = bus.device(A)
        assert [dev.high_counts(ch) for ch in range(16)] == [expected[ch] for ch in range(16)]
    block_rules_hold(bus, m)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 12), st.lists(st.lists(st.integers(300, 303), min_size=4, max_size=4), min_size=1, max_size=10),
       st.lists(st.dictionaries(st.integers(0, 15), st.one_of(st.none(), st.integers(0, 4095)), max_size=2),
                min_size=10, max_size=10), st.lists(st.booleans(), min_size=10, max_size=10))
def test_stage_run_sends_the_bytes_stage_sends(first, runs, others, lost):
    """A run of four channels staged tick after tick (few counts: often unchanged), with other channels
    written in between and some blocks lost on the way: the same bytes as `stage` with the same update, and a
    kept block is re-packed each time."""
    bus, twin_bus = FakeBus(), FakeBus()
    chip, twin = board(bus), board(twin_bus)
    chip.begin()
    twin.begin()
    for values, other, dropped in zip(runs, others, lost, strict=False):
        msg = chip.stage_run(PCA9685.run_registers(first, 4), b"".join(channel_bytes(v) for v in values))
        twin_msg = twin.stage(dict(zip(range(first, first + 4), values, strict=True)))
        assert (msg is None) == (twin_msg is None)
        if msg is not None:
            assert bytes(msg) == bytes(twin_msg)
            if not dropped:  # else the chip never got it: the next stage re-sends those channels
                chip.transfer([msg])
                chip.confirm()
                twin.transfer([twin_msg])
                twin.confirm()
        chip.write_counts(other)
        twin.write_counts(other)
    dev, twin_dev = bus.device(A), twin_bus.device(A)
    assert [dev.high_counts(ch) for ch in range(16)] == [twin_dev.high_counts(ch) for ch in range(16)]
    assert [t.data for t in bus.transactions] == [t.data for t in twin_bus.transactions]


def test_off_sends_all_led_off_and_forgets_the_cache():
    bus = FakeBus()
    chip = board(bus)
    chip.begin({ch: 300 for ch in range(9)})
    m = bus.mark()
    chip.off()
    (t,) = bus.transactions_since(m)
    assert (t.register, t.data, t.wire_bytes) == (ALL_LED_OFF_H, b"\x10", 3)
    dev = bus.device(A)
    assert all(dev.full_off(ch) for ch in range(16))
    m = bus.mark()
    chip.write_counts({0: 300})
    (t,) = bus.transactions_since(m)
    assert t.register == LED0_ON_L and len(t.data) == 64  # all PWM registers reloaded
    assert dev.high_counts(0) == 300 and dev.full_off(1)


def test_sleep_and_wake_resume_the_same_pulses_without_resending():
    bus = FakeBus()
    chip = board(bus)
    chip.begin({0: 300})
    chip.sleep()
    dev = bus.device(A)
    assert dev.sleeping and dev.pulse_us(0) is None and dev.restart_pending
    assert chip.health_check()  # asleep on purpose: nothing to recover
    m = bus.mark()
    chip.wake()
    assert dev.output_enabled and dev.high_counts(0) == 300
    assert not any(t.register is not None and LED0_ON_L <= t.register <= LAST_LED_REGISTER
                   for t in bus.transactions_since(m))
    assert any(t.register == MODE1 and t.data == bytes((RESTART | AI,)) for t in bus.transactions_since(m))


def test_begin_on_a_running_chip_restores_it():
    bus = FakeBus()
    board(bus).begin({0: 300})
    second = board(bus)  # a new program run: the chip still runs the old pulses
    second.begin({0: 350})
    dev = bus.device(A)
    assert dev.mode1 == AI and dev.high_counts(0) == 350 and dev.output_enabled


def test_transient_nacks_are_retried(caplog):
    bus = FakeBus()
    chip = board(bus, retries=3)
    chip.begin()
    bus.fail_next(2)
    bus.fail_next(1, errno=errno.EIO)
    with caplog.at_level(logging.WARNING, logger="hexapod.pca9685"):
        chip.write_counts({0: 300})
    assert bus.device(A).high_counts(0) == 300
    assert chip.errors == 3 and chip.suspect
    assert "retries" in caplog.text


def test_persistent_nacks_raise_hardware_error_naming_the_board():
    bus = FakeBus()
    chip = board(bus, retries=3)
    chip.begin()
    bus.fail_next(4)
    with pytest.raises(HardwareError) as info:
        chip.write_counts({0: 300})
    assert "'left' at 0x40" in str(info.value) and "4 attempts" in str(info.value)
    assert "power or ground" in str(info.value)
    chip.write_counts({0: 300})  # nothing was lost: the next write still sends it
    assert bus.device(A).high_counts(0) == 300


def test_other_os_errors_are_not_retried():
    bus = FakeBus()
    chip = board(bus)
    chip.begin()
    bus.fail_next(1, errno=errno.EINVAL)
    m = bus.mark()
    with pytest.raises(HardwareError, match="Errno 22"):
        chip.write_counts({0: 300})
    assert len(bus.transactions_since(m)) == 1


def test_health_check_is_one_read_and_recovers_a_brownout(caplog):
    bus = FakeBus()
    chip = board(bus)
    chip.begin({0: 300, 8: 400})
    m = bus.mark()
    assert chip.health_check()
    assert bus.wire_bytes_since(m) == 4 and bus.transfers_since(m) == 1
    chip.write_counts({8: 410})
    bus.brownout(A)
    dev = bus.device(A)
    assert dev.pulse_us(0) is None
    with caplog.at_level(logging.WARNING, logger="hexapod.pca9685"):
        assert not chip.health_check()
    assert "0x11" in caplog.text and "brown-out" in caplog.text
    assert chip.recoveries == 1
    assert dev.mode1 == AI and dev.prescale == 121
    assert dev.high_counts(0) == 300 and dev.high_counts(8) == 410  # the latest command
    assert chip.health_check()


def test_health_check_recovers_a_software_reset():
    bus = FakeBus()
    chip = board(bus)
    chip.begin({3: 333})
    bus.write_byte(0x00, 0x06)
    assert not chip.health_check()
    assert bus.device(A).high_counts(3) == 333


def test_smbus_only_adapter_gets_whole_channel_chunks():
    bus = FakeBus(plain_i2c=False)
    chip = board(bus)
    chip.begin()
    m = bus.mark()
    chip.write_counts({ch: 300 + ch for ch in range(9)})
    # SMBus blocks carry at most 32 data bytes: 8 whole channels, then the 9th.
    assert [(t.kind, t.register, len(t.data)) for t in bus.transactions_since(m)] == [
        ("write_i2c_block_data", LED0_ON_L, 32), ("write_i2c_block_data", LED0_ON_L + 32, 4)]
    assert [bus.device(A).high_counts(ch) for ch in range(9)] == [300 + ch for ch in range(9)]
    block_rules_hold(bus, 0)


def test_open_i2c_bus_explains_a_missing_device_file():
    with pytest.raises(HardwareError, match="raspi-config") as info:
        open_i2c_bus(250)  # no /dev/i2c-250 here
    assert "/dev/i2c-250" in str(info.value) and info.value.bus_number == 250


def test_adapter_refusing_i2c_rdwr_falls_back_to_smbus_blocks():
    class Liar(FakeBus):
        """Claims plain I2C in funcs, but I2C_RDWR fails (as some SMBus-only drivers do)."""

        def i2c_rdwr(self, *msgs):
            raise OSError(errno.EOPNOTSUPP, "Operation not supported")

    bus = Liar()
    chip = board(bus)
    chip.begin({0: 300})
    chip.write_counts({ch: 300 + ch for ch in range(9)})
    assert [bus.device(A).high_counts(ch) for ch in range(9)] == [300 + ch for ch in range(9)]
    block_rules_hold(bus, 0)


def test_probe_reads_mode1_and_changes_nothing():
    bus = FakeBus()
    chip = board(bus)
    assert chip.probe() == 0x11  # power-on MODE1
    assert bus.device(A).mode1 == 0x11 and all(not t.read or t.register == MODE1 for t in bus.transactions)
    assert [t.read for t in bus.transactions] == [False, True]
    with pytest.raises(HardwareError, match=r"does not answer(.|\n)*i2cdetect -y 1"):
        PCA9685(bus, 0x42, name="spare", bus_number=1, sleep=no_sleep).probe()


# -- reading a board back ----------------------------------------------------------------------------------------


def test_read_back_of_a_fresh_board_reads_only_the_mode_registers():
    bus = FakeBus()
    state = board(bus).read_back()
    assert (state.mode1, state.mode2, state.prescale) == (0x11, OUTDRV, 0x1E)  # power-on values
    assert not state.awake and not state.running and "asleep" in state.reason
    assert state.counts == (None,) * 16
    assert all(t.read or t.register in (MODE1, MODE2, PRE_SCALE) for t in bus.transactions)
    assert [t.read for t in bus.transactions] == [False, True] * 3  # three register reads, nothing written


def test_read_back_of_a_running_board_decodes_every_channel():
    bus = FakeBus()
    chip = board(bus)
    chip.begin({0: 307, 5: 250, 15: 410})
    chip.write_counts({5: None})  # full OFF: no position
    mark = bus.mark()
    state = board(bus).read_back()  # a new driver (a new process) on the same chip
    assert state.awake and state.running and state.reason == ""
    assert state.mode1 & ~RESTART == AI and state.prescale == state.expected_prescale == 121
    assert state.counts == tuple({0: 307, 15: 410}.get(ch) for ch in range(16))
    assert not [t for t in bus.transactions_since(mark) if not t.read and t.data], "read_back writes nothing"
    # A board set up for another oscillator is not trusted: its registers are not the pulses this one means.
    other = PCA9685(bus, A, oscillator_hz=27e6, sleep=no_sleep).read_back()
    assert not other.running and "PRE_SCALE 121" in other.reason and other.counts == (None,) * 16


def test_read_back_of_a_missing_board_names_it():
    with pytest.raises(HardwareError, match=r"'left' at 0x40 on I2C bus 1(.|\n)*does not answer(.|\n)*i2cdetect"):
        board(FakeBus(addresses=[0x41])).read_back()
