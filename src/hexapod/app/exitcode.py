"""The exit status of every `hexapod` command (systemd/hexapod.service's RestartPreventExitStatus= is CONFIG)."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["ExitCode"]


class ExitCode(IntEnum):
    """0 done; 1 a hardware error (systemd restarts the service); 2 a bad description or usage (it does not).

    A command stopped by a signal exits 128 + the signal's number, as a shell reports it.
    """

    OK = 0
    HARDWARE = 1
    CONFIG = 2
