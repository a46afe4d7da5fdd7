"""Raw keys from a terminal: the decoder on its own, and `RawTerminal` through a real pseudo-terminal."""

from __future__ import annotations

import os
import termios
import threading
import time

import pytest

from hexapod.inputs.terminal import ESCAPE_TIMEOUT, KeyDecoder, RawTerminal


def decode(*chunks: bytes, dt: float = 0.0) -> list[str]:
    """Keys from byte chunks arriving `dt` s apart (the decoder's own time)."""
    decoder = KeyDecoder()
    keys: list[str] = []
    for n, chunk in enumerate(chunks):
        decoder.feed(chunk)
        keys += decoder.keys(n * dt)
    return keys


def test_sequences_and_control_keys():
    assert decode(b"\x1b[A\x1b[B\x1b[C\x1b[D\x1bOA\x1b[Z") == ["up", "down", "right", "left", "up", "btab"]
    assert decode(b"\x1b[5~\x1b[6~\x1b[3~\x1b[H\x1bOF") == ["pgup", "pgdn", "delete", "home", "end"]
    assert decode(b"\x1b[1;5A\x1b[1;2B") == ["up", "down"]  # Ctrl-Up, Shift-Down: modifiers dropped
    assert decode(b"\x1b[99~\x1b[1;5Q") == ["unknown", "unknown"]
    assert decode(b"\t\x7f\x08\x03\x04") == ["tab", "backspace", "backspace", "ctrl-c", "ctrl-d"]
    assert decode(b"aZ \xc2\xb5") == ["a", "Z", " ", "µ"]  # case kept, UTF-8 decoded


def test_enter_cr_lf_is_one_key_even_split():
    assert decode(b"\r", b"\n", b"\n", b"\r\n\r") == ["enter", "enter", "enter", "enter"]


def test_alt_key_is_esc_then_the_key():
    assert decode(b"\x1bw") == ["esc", "w"]
    assert decode(b"\x1b\x1b[A") == ["esc", "up"]


def test_a_sequence_split_across_reads_waits_for_its_rest():
    assert decode(b"\x1b", b"[", b"1;", b"5", b"A", dt=ESCAPE_TIMEOUT / 2) == ["up"]
    assert decode(b"\xc2", b"\xb5", dt=ESCAPE_TIMEOUT / 2) == ["µ"]


def test_an_incomplete_sequence_is_given_up_after_the_escape_timeout():
    decoder = KeyDecoder()
    decoder.feed(b"\x1b")
    assert decoder.keys(10.0) == [] and decoder.deadline == pytest.approx(10.0 + ESCAPE_TIMEOUT)
    assert decoder.keys(10.0 + 0.99 * ESCAPE_TIMEOUT) == []
    assert decoder.keys(10.0 + ESCAPE_TIMEOUT) == ["esc"] and decoder.deadline is None
    decoder.feed(b"\x1b[1;")
    assert decoder.keys(20.0) == []
    assert decoder.keys(21.0) == ["unknown"]  # dropped whole: "1;" is not typed text
    decoder.feed(b"A")
    assert decoder.keys(21.0) == ["A"]


def test_raw_mode_is_set_and_restored(terminal):
    master, slave = terminal
    before = termios.tcgetattr(slave)
    with RawTerminal(slave) as term:
        mode = termios.tcgetattr(slave)
        assert not mode[3] & (termios.ICANON | termios.ECHO | termios.ISIG | termios.IEXTEN)
        assert not mode[0] & (termios.IXON | termios.ICRNL)
        os.write(master, b"\x03")
        assert term.read_key(1.0) == "ctrl-c"  # a key, not SIGINT
    assert termios.tcgetattr(slave) == before
    term.close()  # idempotent


def test_read_key_waits_for_a_split_arrow_and_times_out_a_lone_escape(terminal):
    master, slave = terminal
    with RawTerminal(slave) as term:
        writer = threading.Timer(ESCAPE_TIMEOUT / 4, os.write, (master, b"[A"))
        os.write(master, b"\x1b")
        writer.start()
        assert term.read_key(2.0) == "up"
        writer.join()
        os.write(master, b"\x1b")
        start = time.monotonic()
        assert term.read_key(2.0) == "esc"
        assert ESCAPE_TIMEOUT * 0.9 <= time.monotonic() - start < 1.5
        assert term.read_key(0.05) is None
        os.write(master, b"k")
        assert term.keys() == ["k"] or term.read_key(1.0) == "k"


def test_end_of_input_is_eof(terminal):
    master, slave = terminal
    with RawTerminal(slave) as term:
        os.close(master)
        with pytest.raises((EOFError, OSError)):
            term.read_key(1.0)
