"""The PCA9685 emulator itself: register semantics from the datasheet, faults, the log, decoding."""

from __future__ import annotations

import errno

import pytest
from smbus2 import i2c_msg

from hexapod.emulators.pca9685 import FakeBus, FakePCA9685
from hexapod.pca9685 import (
    AI,
    ALL_LED_OFF_H,
    ALL_LED_ON_L,
    ALLCALL,
    LED0_OFF_H,
    LED0_OFF_L,
    LED0_ON_H,
    LED0_ON_L,
    MODE1,
    MODE2,
    OCH,
    OUTDRV,
    PRE_SCALE,
    RESTART,
    SLEEP,
)

A, B = 0x40, 0x41


def led(channel: int) -> int:
    return LED0_ON_L + 4 * channel


def awake_bus(**kwargs) -> FakeBus:
    """Two chips set up by hand (not by the driver): AI on, prescale 121, awake."""
    bus = FakeBus((A, B), **kwargs)
    for address in (A, B):
        bus.write_byte_data(address, MODE1, SLEEP | AI)
        bus.write_byte_data(address, PRE_SCALE, 121)
        bus.write_byte_data(address, MODE1, AI)
    return bus


def test_power_on_state():
    chip = FakePCA9685(A)
    assert chip.mode1 == 0x11 and chip.mode2 == 0x04 and chip.prescale == 0x1E
    assert chip.sleeping and not chip.output_enabled
    assert all(chip.full_off(ch) and chip.high_counts(ch) is None for ch in range(16))
    assert chip.pulse_us(0) is None
    # 25 MHz / (4096 · 31) ≈ 196.9 Hz: the datasheet's "200 Hz" default.
    assert chip.frequency == pytest.approx(25e6 / (4096 * 31))


def test_absent_address_nacks_with_errno_121():
    bus = FakeBus((A,))
    with pytest.raises(OSError) as info:
        bus.write_byte_data(0x42, MODE1, 0)
    assert info.value.errno == errno.EREMOTEIO
    last = bus.transactions[-1]
    assert last.address == 0x42 and last.error == errno.EREMOTEIO and last.wire_bytes == 1 and not last.ok


def test_without_auto_increment_a_block_lands_in_one_register():
    bus = FakeBus((A,))
    bus.write_i2c_block_data(A, led(0), [1, 2, 3, 4])
    chip = bus.device(A)
    assert [chip.register(led(0) + k) for k in range(4)] == [4, 0, 0, 0x10]


def test_auto_increment_wraps_from_0x45_into_mode1():
    bus = FakeBus((A,))
    bus.write_byte_data(A, MODE1, SLEEP | AI)
    # LED15 (0x42…0x45), then the pointer wraps to MODE1 (0x00) and MODE2 (0x01).
    bus.write_i2c_block_data(A, led(15), [0, 0, 0x34, 0x01, SLEEP | AI | ALLCALL, OUTDRV | OCH])
    chip = bus.device(A)
    assert chip.register(0x44) == 0x34 and chip.register(0x45) == 0x01
    assert chip.mode1 == SLEEP | AI | ALLCALL and chip.mode2 == OUTDRV | OCH


def test_auto_increment_past_pre_scale_wraps_to_mode1():
    bus = FakeBus((A,))
    bus.write_byte_data(A, MODE1, SLEEP | AI)
    bus.write_i2c_block_data(A, PRE_SCALE, [100, SLEEP | AI | ALLCALL])
    assert bus.device(A).prescale == 100 and bus.device(A).mode1 == SLEEP | AI | ALLCALL


def test_reserved_registers_are_not_acknowledged():
    bus = FakeBus((A,))
    with pytest.raises(OSError) as info:
        bus.write_byte_data(A, 0x46, 0)
    assert info.value.errno == errno.EREMOTEIO


def test_pre_scale_only_written_in_sleep_and_at_least_3():
    bus = FakeBus((A,))
    chip = bus.device(A)
    bus.write_byte_data(A, PRE_SCALE, 121)  # asleep at power-on: accepted
    assert chip.prescale == 121
    bus.write_byte_data(A, MODE1, AI)  # awake
    bus.write_byte_data(A, PRE_SCALE, 50)  # silently ignored
    assert chip.prescale == 121
    bus.write_byte_data(A, MODE1, SLEEP | AI)
    bus.write_byte_data(A, PRE_SCALE, 1)
    assert chip.prescale == 3


def test_frequency_follows_the_chips_own_oscillator_and_prescale():
    bus = FakeBus((A, B), oscillator_hz={A: 25e6, B: 27e6})
    for address in (A, B):
        bus.write_byte_data(address, MODE1, SLEEP | AI)
        bus.write_byte_data(address, PRE_SCALE, 121)
        bus.write_i2c_block_data(address, led(0), [0, 0, 307 & 0xFF, 307 >> 8])
        bus.write_byte_data(address, MODE1, AI)
    # 307 counts at 25 MHz / (4096·122) = 50.03 Hz: 307·122/25 = 1498.2 µs; the same registers on a
    # 27 MHz chip run at 54.03 Hz: 307·122/27 = 1387.2 µs (HARDWARE.md: "near 1389 µs").
    assert bus.device(A).pulse_us(0) == pytest.approx(307 * 122 / 25)
    assert bus.device(B).pulse_us(0) == pytest.approx(307 * 122 / 27)


def test_all_led_registers_load_every_channel_and_read_zero():
    bus = awake_bus()
    bus.write_i2c_block_data(A, ALL_LED_ON_L, [0, 0, 0x2C, 0x01])  # every channel ON=0, OFF=300
    chip = bus.device(A)
    assert all(chip.channel_counts(ch) == (0, 300) and chip.high_counts(ch) == 300 for ch in range(16))
    assert bus.read_i2c_block_data(A, ALL_LED_ON_L, 4) == [0, 0, 0, 0]
    bus.write_byte_data(A, ALL_LED_OFF_H, 0x10)  # orderly shutdown
    assert all(chip.full_off(ch) and chip.pulse_us(ch) is None for ch in range(16))


def test_full_on_and_full_off_bits_full_off_wins():
    bus = awake_bus()
    chip = bus.device(A)
    bus.write_i2c_block_data(A, led(3), [0, 0x10, 0, 0])
    assert chip.full_on(3) and chip.high_counts(3) == 4096
    assert chip.pulse_us(3) == pytest.approx(1e6 / chip.frequency)
    bus.write_i2c_block_data(A, led(3), [0, 0x10, 0, 0x10])
    assert chip.full_off(3) and not chip.full_on(3) and chip.high_counts(3) is None


def test_on_count_delays_the_pulse_but_the_width_is_off_minus_on():
    bus = awake_bus()
    bus.write_i2c_block_data(A, led(1), [0x00, 0x0F, 0x2C, 0x01])  # ON = 3840, OFF = 300: wraps around
    assert bus.device(A).high_counts(1) == (300 - 3840) % 4096 == 556


def test_outputs_latch_at_stop_with_och_0():
    bus = awake_bus()
    chip = bus.device(A)
    chip.write(bytes((led(0), 0, 0, 0x2C, 0x01)))  # bus-side: registers written, no STOP yet
    assert chip.register(led(0) + 2) == 0x2C
    assert chip.high_counts(0) is None  # the output still uses the old (power-on, full OFF) values
    assert chip.stop()
    assert chip.high_counts(0) == 300


def test_outputs_change_on_ack_of_the_fourth_register_with_och_1():
    bus = awake_bus()
    bus.write_byte_data(A, MODE2, OUTDRV | OCH)
    chip = bus.device(A)
    chip.write(bytes((led(0), 0, 0, 0x2C)))  # three of four registers
    assert chip.high_counts(0) is None
    chip.write(bytes((led(0) + 3, 0x01)))
    assert chip.high_counts(0) == 300  # latched without a STOP


def test_one_i2c_rdwr_latches_both_chips_at_the_same_stop():
    latches: list[set[int]] = []

    class Recording(FakeBus):
        def outputs_latched(self, addresses):
            latches.append(set(addresses))

    bus = Recording((A, B))
    for address in (A, B):
        bus.write_byte_data(address, MODE1, AI)
    latches.clear()
    bus.i2c_rdwr(i2c_msg.write(A, [led(0), 0, 0, 0x2C, 0x01]), i2c_msg.write(B, [led(0), 0, 0, 0x2D, 0x01]))
    assert latches == [{A, B}]
    assert bus.device(A).high_counts(0) == 300 and bus.device(B).high_counts(0) == 301
    assert bus.transfers_since(bus.mark() - 2) == 1


def test_a_nack_in_a_transfer_still_latches_the_messages_before_it():
    bus = awake_bus()
    with pytest.raises(OSError):
        bus.i2c_rdwr(i2c_msg.write(A, [led(0), 0, 0, 0x2C, 0x01]), i2c_msg.write(0x55, [led(0), 0, 0, 0, 0]))
    assert bus.device(A).high_counts(0) == 300


def test_restart_holds_the_outputs_after_sleep_until_restart_is_written():
    bus = awake_bus()
    chip = bus.device(A)
    bus.write_i2c_block_data(A, led(0), [0, 0, 0x2C, 0x01])
    bus.write_byte_data(A, MODE1, SLEEP | AI)  # sleep while channel 0 runs
    assert chip.restart_pending and not chip.output_enabled
    bus.write_byte_data(A, MODE1, AI)  # awake, but held
    assert chip.mode1 & RESTART and chip.pulse_us(0) is None
    bus.write_byte_data(A, MODE1, RESTART | AI)
    assert not chip.restart_pending and chip.high_counts(0) == 300 and chip.pulse_us(0) is not None


def test_orderly_shutdown_before_sleep_leaves_restart_clear():
    bus = awake_bus()
    bus.write_i2c_block_data(A, led(0), [0, 0, 0x2C, 0x01])
    bus.write_byte_data(A, ALL_LED_OFF_H, 0x10)
    bus.write_byte_data(A, MODE1, SLEEP | AI)
    assert not bus.device(A).restart_pending


def test_writing_pwm_registers_clears_restart():
    bus = awake_bus()
    chip = bus.device(A)
    bus.write_i2c_block_data(A, led(0), [0, 0, 0x2C, 0x01])
    bus.write_byte_data(A, MODE1, SLEEP | AI)
    bus.write_byte_data(A, MODE1, AI)
    assert chip.restart_pending
    bus.write_i2c_block_data(A, led(0), [0, 0, 0x40, 0x01])
    assert not chip.restart_pending and chip.high_counts(0) == 320 and chip.output_enabled


def test_software_reset_by_general_call_resets_every_chip():
    bus = awake_bus()
    bus.write_i2c_block_data(B, led(2), [0, 0, 0x2C, 0x01])
    bus.write_byte(0x00, 0x06)
    for address in (A, B):
        chip = bus.device(address)
        assert chip.mode1 == 0x11 and chip.mode2 == 0x04 and chip.prescale == 0x1E
        assert all(chip.full_off(ch) for ch in range(16))
    bus2 = awake_bus()
    bus2.i2c_rdwr(i2c_msg.write(0x00, [0x06]))
    assert bus2.device(A).mode1 == 0x11


def test_allcall_address_reaches_chips_with_allcall_set():
    bus = FakeBus((A, B))
    bus.write_byte_data(0x70, MODE1, SLEEP | AI | ALLCALL)  # both answer 0x70 at power-on
    assert bus.device(A).mode1 == bus.device(B).mode1 == SLEEP | AI | ALLCALL
    bus.write_byte_data(0x70, MODE1, SLEEP | AI)  # ALLCALL off: nobody listens any more
    with pytest.raises(OSError):
        bus.write_byte_data(0x70, MODE1, SLEEP)


def test_word_and_block_access_and_smbus_limits():
    bus = awake_bus()
    bus.write_word_data(A, led(0) + 2, 0x0123)  # OFF_L then OFF_H, little-endian
    assert bus.read_word_data(A, led(0) + 2) == 0x0123
    assert bus.read_i2c_block_data(A, led(0), 4) == [0, 0, 0x23, 0x01]
    assert bus.read_byte_data(A, LED0_OFF_L) == 0x23 and bus.read_byte_data(A, LED0_OFF_H) == 0x01
    bus.write_byte(A, LED0_ON_H)  # sets the register pointer
    assert bus.read_byte(A) == 0
    with pytest.raises(ValueError):
        bus.write_i2c_block_data(A, led(0), [0] * 33)
    with pytest.raises(ValueError):
        bus.read_i2c_block_data(A, led(0), 33)


def test_i2c_rdwr_read_message_is_filled_in():
    bus = awake_bus()
    read = i2c_msg.read(A, 3)
    bus.i2c_rdwr(i2c_msg.write(A, [MODE1]), read)
    assert list(read) == [AI, OUTDRV, 0xE2]  # MODE1, MODE2, SUBADR1 with auto-increment


def test_fail_next_and_seeded_nacks():
    bus = awake_bus()
    bus.fail_next(2, errno=errno.EIO, address=B)
    bus.write_byte_data(A, MODE2, OUTDRV)  # other address: unaffected
    for _ in range(2):
        with pytest.raises(OSError) as info:
            bus.write_byte_data(B, MODE2, OUTDRV)
        assert info.value.errno == errno.EIO
    bus.write_byte_data(B, MODE2, OUTDRV)

    def pattern(seed):
        b = FakeBus((A,), nack_probability=0.3, seed=seed)
        out = []
        for _ in range(200):
            try:
                b.write_byte_data(A, MODE2, OUTDRV)
                out.append(True)
            except OSError:
                out.append(False)
        return out

    first = pattern(7)
    assert first == pattern(7)
    assert 0.2 < first.count(False) / len(first) < 0.4
    only_b = FakeBus((A, B), nack_probability=1.0, nack_addresses={B})
    only_b.write_byte_data(A, MODE2, OUTDRV)
    with pytest.raises(OSError):
        only_b.write_byte_data(B, MODE2, OUTDRV)


def test_brownout_returns_to_power_on_but_keeps_acking():
    bus = awake_bus()
    bus.write_i2c_block_data(A, led(0), [0, 0, 0x2C, 0x01])
    bus.brownout(A)
    chip = bus.device(A)
    assert chip.mode1 == 0x11 and chip.pulse_us(0) is None and chip.full_off(0)
    bus.write_i2c_block_data(A, led(0), [0, 0, 0x2C, 0x01])  # ACKed, but AI is off now: lands in one register
    assert chip.register(led(0)) == 0x01 and chip.full_off(0)
    assert bus.device(B).mode1 == AI  # the other board is untouched


def test_log_counts_wire_bytes_and_survives_clear():
    bus = FakeBus((A,))
    m = bus.mark()
    bus.write_byte_data(A, MODE2, OUTDRV)  # address + register + data = 3
    bus.read_byte_data(A, MODE1)  # address + register, repeated START, address + data = 4
    assert bus.wire_bytes_since(m) == 7
    assert bus.write_messages_since(m) == 2  # the read's register-pointer write is a write message
    assert bus.transfers_since(m) == 2
    kinds = [(t.kind, t.read, t.register, t.data) for t in bus.transactions_since(m)]
    assert kinds == [("write_byte_data", False, MODE2, bytes((OUTDRV,))),
                     ("read_byte_data", False, MODE1, b""), ("read_byte_data", True, MODE1, bytes((0x11,)))]
    bus.clear_log()
    m2 = bus.mark()
    bus.write_byte_data(A, MODE2, OUTDRV)
    assert bus.transactions == bus.transactions_since(m2) and bus.wire_bytes_since(m2) == 3
    assert bus.wire_bytes_since(m) == 3  # a mark from before the clear sees what is left
    assert bus.message_count == 4 and bus.wire_byte_count == 10


def test_record_false_keeps_only_totals():
    bus = FakeBus((A,), record=False)
    bus.write_byte_data(A, MODE2, OUTDRV)
    assert bus.transactions == [] and bus.message_count == 1 and bus.wire_byte_count == 3


def test_close_and_context_manager():
    with FakeBus((A,)) as bus:
        bus.write_byte_data(A, MODE2, OUTDRV)
    assert bus.closed
    with pytest.raises(OSError) as info:
        bus.write_byte_data(A, MODE2, OUTDRV)
    assert info.value.errno == errno.EBADF


def test_smbus_only_adapter_refuses_i2c_rdwr():
    bus = FakeBus((A,), plain_i2c=False)
    assert not bus.funcs & 1
    with pytest.raises(OSError) as info:
        bus.i2c_rdwr(i2c_msg.write(A, [MODE2, OUTDRV]))
    assert info.value.errno == errno.EOPNOTSUPP


def test_device_lookup_names_the_addresses_present():
    with pytest.raises(ValueError, match="0x40"):
        FakeBus((A,)).device(0x41)


def test_log_is_bounded_and_marks_stay_valid():
    bus = FakeBus((A,), log_limit=10)
    m = bus.mark()
    for _ in range(25):
        bus.write_byte_data(A, MODE2, OUTDRV)
    assert len(bus.transactions) <= 10 and bus.message_count == 25
    assert bus.mark() == 25
    recent = bus.mark() - 3
    assert len(bus.transactions_since(recent)) == 3
    assert len(bus.transactions_since(m)) == len(bus.transactions)
