"""Raw keys from a terminal (also over ssh): the raw mode and the decoder of the bytes keys send.

Shared by the keyboard input (`KeyboardInput`, read without waiting once per
control tick) and `hexapod calibrate` (which waits for keys). Times are s.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import select
import termios
import time

from hexapod.inputs.base import Clock

__all__ = ["ESCAPE_TIMEOUT", "KeyDecoder", "RawTerminal"]

ESCAPE_TIMEOUT = 0.2
"""s an incomplete escape sequence waits for its rest before it is given up (a lone ESC is then the Esc key).

Over ssh a sequence may arrive split across packets; too short a wait would
read an arrow as Esc, '[' and a letter (on the keyboard input: a turn)."""

_CSI_KEYS = {"A": "up", "B": "down", "C": "right", "D": "left", "Z": "btab", "H": "home", "F": "end",
             "5~": "pgup", "6~": "pgdn", "3~": "delete", "1~": "home", "4~": "end"}
"""CSI / SS3 final byte (with its number for the "~" keys) → key name."""

_CONTROL_KEYS = {"\r": "enter", "\n": "enter", "\t": "tab", "\x7f": "backspace", "\x08": "backspace",
                 "\x03": "ctrl-c", "\x04": "ctrl-d"}

_ESC, _CR, _LF = 0x1B, 0x0D, 0x0A
_MAX_SEQUENCE = 16  # bytes; a longer "escape sequence" is garbage


class KeyDecoder:
    """The bytes a terminal sends → key names, fed as they arrive; the time comes with each call.

    A key is a single character as typed (case kept, UTF-8 decoded) or one of
    the names up down left right home end pgup pgdn delete btab (Shift-Tab)
    tab enter backspace esc ctrl-c ctrl-d, and "unknown" for any other escape
    sequence. Sequences are CSI (ESC [ parameters final) and SS3 (ESC O
    final); modifiers are dropped (ESC [1;5A, Ctrl-Up, is up). CR LF is one
    Enter. ESC followed by anything but [ or O is the Esc key (so Alt+w gives
    esc, then w). A sequence still incomplete `escape_timeout` s after its last
    byte arrived is given up: a lone ESC becomes esc, a longer one "unknown".
    """

    def __init__(self, escape_timeout: float = ESCAPE_TIMEOUT) -> None:
        self.escape_timeout = escape_timeout
        self._buffer = bytearray()
        self._since: float | None = None  # when the incomplete rest of the buffer began to wait
        self._last = 0  # the last byte decoded (CR LF)

    def feed(self, data: bytes) -> None:
        """Bytes that arrived; `keys()` decodes them."""
        if data:
            self._buffer += data
            self._since = None

    @property
    def deadline(self) -> float | None:
        """When the incomplete sequence waiting now is given up (None: nothing waits)."""
        return None if self._since is None else self._since + self.escape_timeout

    def keys(self, now: float) -> list[str]:
        """Every key complete at time `now`, in order."""
        buf = self._buffer
        out: list[str] = []
        i = 0
        while i < len(buf):
            key, used = self._decode(buf, i)
            if not used:
                break
            i += used
            if key is not None:
                out.append(key)
        del buf[:i]
        if not buf:
            self._since = None
        elif self._since is None:
            self._since = now
        elif now >= self._since + self.escape_timeout:
            out.append("esc" if buf == b"\x1b" else "unknown")
            buf.clear()
            self._since = None
        return out

    def _decode(self, buf: bytearray, i: int) -> tuple[str | None, int]:
        """(key or None, bytes used) of the key starting at buf[i]; 0 bytes used: incomplete."""
        byte = buf[i]
        if byte == _ESC:
            self._last = _ESC
            if i + 1 >= len(buf):
                return None, 0
            intro = buf[i + 1]
            if intro == ord("["):
                j = i + 2
                while j < len(buf) and 0x20 <= buf[j] <= 0x3F and j - i < _MAX_SEQUENCE:
                    j += 1
                if j >= len(buf):
                    return None, 0
                if not 0x40 <= buf[j] <= 0x7E:  # not a sequence after all: drop the ESC [ and read on
                    return "unknown", 2
                final = chr(buf[j])
                number = buf[i + 2:j].decode("ascii")
                return _CSI_KEYS.get(number + final if final == "~" else final, "unknown"), j + 1 - i
            if intro == ord("O"):
                if i + 2 >= len(buf):
                    return None, 0
                return _CSI_KEYS.get(chr(buf[i + 2]), "unknown"), 3
            return "esc", 1
        if byte == _LF and self._last == _CR:  # CR LF (a paste) is one Enter
            self._last = byte
            return None, 1
        self._last = byte
        length = 1 if byte < 0x80 else 2 if byte >> 5 == 0b110 else 3 if byte >> 4 == 0b1110 \
            else 4 if byte >> 3 == 0b11110 else 1
        if i + length > len(buf):
            return None, 0
        char = bytes(buf[i:i + length]).decode("utf-8", errors="replace")
        return _CONTROL_KEYS.get(char, char), length


class RawTerminal:
    """A terminal in raw mode, and the keys typed on it.

    Raw: no echo, no line editing, no signals from keys (Ctrl-C, Ctrl-Z and
    Ctrl-\\ arrive as keys instead of interrupting), no XON/XOFF, CR not turned
    into NL; input typed before `open()` is discarded. `close()` — also
    leaving a ``with`` block, on an exception, and at interpreter exit — puts
    back the settings found (idempotent; a terminal that is gone is fine).
    `clock` times the escape timeout (`KeyDecoder`).
    """

    def __init__(self, fd: int, *, clock: Clock = time.monotonic, escape_timeout: float = ESCAPE_TIMEOUT) -> None:
        self.fd = fd
        self._clock = clock
        self._decoder = KeyDecoder(escape_timeout)
        self._queue: list[str] = []
        self._saved: list | None = None

    def open(self) -> RawTerminal:
        """Switch to raw mode (termios errors propagate: not a terminal)."""
        if self._saved is None:
            saved = termios.tcgetattr(self.fd)
            mode = termios.tcgetattr(self.fd)
            mode[0] &= ~(termios.IXON | termios.ICRNL | termios.INLCR | termios.ISTRIP)
            mode[3] &= ~(termios.ICANON | termios.ECHO | termios.ISIG | termios.IEXTEN)
            mode[6] = list(mode[6])
            mode[6][termios.VMIN] = 1
            mode[6][termios.VTIME] = 0
            termios.tcsetattr(self.fd, termios.TCSAFLUSH, mode)
            self._saved = saved
            atexit.register(self.close)
        return self

    def close(self) -> None:
        """Restore the terminal's settings (idempotent)."""
        if self._saved is None:
            return
        with contextlib.suppress(termios.error, OSError):  # the terminal may already be gone
            termios.tcsetattr(self.fd, termios.TCSANOW, self._saved)
        self._saved = None
        atexit.unregister(self.close)

    def __enter__(self) -> RawTerminal:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read(self, timeout: float | None) -> bool:
        """Wait at most `timeout` s (None: for ever) for bytes and decode them; False when none came.

        EOFError at the end of input (the other side of a pty closed); OSError when reading fails.
        """
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if not ready:
            return False
        data = os.read(self.fd, 1024)
        if not data:
            raise EOFError("the terminal closed")
        self._decoder.feed(data)
        return True

    def keys(self) -> list[str]:
        """Every key typed since the last call, without waiting (EOFError / OSError as `read_key`)."""
        while self._read(0):
            pass
        keys, self._queue = self._queue + self._decoder.keys(self._clock()), []
        return keys

    def read_key(self, timeout: float | None = None) -> str | None:
        """The next key, waiting at most `timeout` s (None: for ever); None when none came.

        EOFError at the end of input (the other side of a pty closed); OSError when reading fails.
        """
        end = None if timeout is None else self._clock() + timeout
        while not self._queue:
            now = self._clock()
            waits = [t - now for t in (end, self._decoder.deadline) if t is not None]
            self._read(max(0.0, min(waits)) if waits else None)
            self._queue += self._decoder.keys(self._clock())
            if not self._queue and end is not None and self._clock() >= end:
                return None
        return self._queue.pop(0)
