"""The `hexapod calibrate` command: open the backend, run the calibration screen, release every servo."""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path
from typing import IO

from hexapod.app.backend import BusKind, open_backend
from hexapod.app.calibrate.session import CalibrationSession
from hexapod.app.calibrate.tui import CalibrationTUI, Hangup, Terminal
from hexapod.app.exitcode import ExitCode
from hexapod.config import default_config_path, load_config
from hexapod.pca9685 import HardwareError

__all__ = ["calibrate"]


def calibrate(path: str | os.PathLike, bus: BusKind, *, stdin: IO | None = None,
              stdout: IO[str] | None = None) -> int:
    """`hexapod calibrate [--config FILE] [--bus i2c|fake|sim] [--sim]` on the description at `path`.

    Returns the exit status: OK after a normal quit (saved or not), HARDWARE on
    a hardware error or a terminal that closed, CONFIG without a terminal or
    with a bad description, 128 + signal on SIGTERM/SIGHUP (the servos are
    released and nothing is saved).
    """
    stdin = stdin if stdin is not None else sys.stdin
    stdout = stdout if stdout is not None else sys.stdout
    if not os.isatty(stdin.fileno()):
        print("hexapod calibrate: needs an interactive terminal (over ssh: ssh -t)", file=sys.stderr)
        return ExitCode.CONFIG
    config = load_config(path)
    with contextlib.ExitStack() as stack:
        try:
            backend = open_backend(bus, config, stack)
            session = CalibrationSession(config, backend.bus, path=path, emulator=backend.emulator)
            session.begin()
        except HardwareError as exc:
            print(f"hexapod calibrate: {exc}", file=sys.stderr)
            return ExitCode.HARDWARE
        sim = backend.simulation
        idle = sim.advance if sim is not None else None
        code = ExitCode.OK
        summary = ""
        try:
            with Terminal(stdin.fileno(), stdout) as term:
                tui = CalibrationTUI(session, term, idle=idle, simulation=sim)
                if Path(path).resolve() == default_config_path().resolve():
                    tui.message = ("Note: this is the packaged default description; copy it to /etc/hexapod/robot.toml "
                                   "(or use --config) so that the calibration survives reinstalls. " + tui.message)
                tui.run()
        except Hangup as exc:
            code = 128 + exc.signum
            summary = f"stopped by {exc}: "
        except EOFError:
            code = ExitCode.HARDWARE
            summary = "the terminal closed: "
        finally:
            try:
                session.close()
                released = "every servo released"
            except Exception as exc:  # the bus may be gone: say so, nothing more can be done
                released = f"could not release the servos: {exc}"
        if session.dirty:
            summary += f"unsaved changes discarded, {path} unchanged since " + (
                "the last save" if session.last_save else "start")
        elif session.last_save:
            backup = f"; backup {session.last_save.backup}" if session.last_save.backup else ""
            summary += f"saved to {session.last_save.path}{backup}"
        else:
            summary += f"nothing changed; {path} untouched"
        with contextlib.suppress(OSError, ValueError):
            print(f"hexapod calibrate: {summary}; {released}", file=stdout)
        return code
