"""sd_notify against real AF_UNIX datagram sockets, and the shipped systemd unit checked by systemd-analyze.

The unit checks need `systemd-analyze` (Debian package "systemd"; .ci/run installs it when missing) and
skip, saying so, only when it cannot be found.

`systemd-analyze verify` refuses a unit whose ExecStart= program does not exist, and
/opt/hexapod/venv/bin/hexapod exists only on an installed robot. So the verify test checks a copy
in which exactly one thing differs: the ExecStart= program path is replaced by the system's `true`
(arguments kept). A second test verifies the shipped file as it is and accepts no message but
that one about the missing program, so the rewrite cannot hide anything else.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from hexapod.app.systemd import MAX_DATAGRAM, Notifier
from hexapod.config import SafetyConfig, TimingConfig, default_config_path, load_config

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "systemd" / "hexapod.service"
INSTALLED_PROGRAM = "/opt/hexapod/venv/bin/hexapod"
MAX_EXPOSURE = 2.5


# -- helpers ------------------------------------------------------------------------------------


class Receiver:
    """The systemd end: a bound AF_UNIX datagram socket."""

    def __init__(self, address: str | bytes) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(address)
        self.sock.settimeout(5.0)

    def recv(self) -> bytes:
        return self.sock.recv(65536)

    def pending(self) -> list[bytes]:
        """Every datagram already queued, without waiting."""
        out = []
        self.sock.setblocking(False)
        try:
            while True:
                out.append(self.sock.recv(65536))
        except BlockingIOError:
            pass
        finally:
            self.sock.settimeout(5.0)
        return out

    def close(self) -> None:
        self.sock.close()


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def sock_path(tmp_path: Path) -> str:
    path = str(tmp_path / "notify")
    assert len(os.fsencode(path)) < 108, "tmp_path too long for an AF_UNIX address"
    return path


@pytest.fixture
def receiver(sock_path: str) -> Iterator[Receiver]:
    r = Receiver(sock_path)
    yield r
    r.close()


# -- the protocol -------------------------------------------------------------------------------


def test_each_call_sends_exactly_one_datagram(receiver: Receiver, sock_path: str) -> None:
    n = Notifier({"NOTIFY_SOCKET": sock_path})
    assert n.enabled
    calls_and_expected = [
        (lambda: n.ready(), b"READY=1"),
        (lambda: n.ready("standing"), b"READY=1\nSTATUS=standing"),
        (lambda: n.status("walking 80 mm/s r=inf"), b"STATUS=walking 80 mm/s r=inf"),
        (lambda: n.stopping(), b"STOPPING=1"),
        (lambda: n.stopping("sitting down"), b"STOPPING=1\nSTATUS=sitting down"),
        (lambda: n.extend_timeout(2.5), b"EXTEND_TIMEOUT_USEC=2500000"),
        (lambda: n.notify(STATUS="standing", ERRNO=121), b"STATUS=standing\nERRNO=121"),
        (lambda: n.notify(READY=True), b"READY=1"),
    ]
    for call, expected in calls_and_expected:
        assert call() is True
        assert receiver.recv() == expected
        assert receiver.pending() == []
    n.close()


def test_a_value_cannot_inject_another_assignment(receiver: Receiver, sock_path: str) -> None:
    n = Notifier({"NOTIFY_SOCKET": sock_path})
    assert n.status("bad\nREADY=1\r\nx")
    assert receiver.recv() == b"STATUS=bad READY=1  x"


def test_bad_field_names_are_programming_errors(sock_path: str) -> None:
    for env in ({"NOTIFY_SOCKET": sock_path}, {}):
        n = Notifier(env)
        with pytest.raises(ValueError, match="status"):
            n.notify(status="x")
        with pytest.raises(ValueError, match="at least one"):
            n.notify()
        with pytest.raises(ValueError, match="positive"):
            n.extend_timeout(0)


def test_abstract_socket_name(tmp_path: Path) -> None:
    if not sys.platform.startswith("linux"):
        pytest.skip("abstract AF_UNIX names are Linux-only")
    name = f"hexapod-test-{uuid.uuid4().hex}"
    r = Receiver(b"\0" + name.encode())
    try:
        n = Notifier({"NOTIFY_SOCKET": "@" + name})
        assert n.ready("standing")
        assert r.recv() == b"READY=1\nSTATUS=standing"
        # The '@' is a stand-in for NUL, not part of the name: a path socket of that name gets nothing.
        assert r.pending() == []
    finally:
        r.close()


# -- the watchdog -------------------------------------------------------------------------------


def test_watchdog_is_rate_limited_to_half_the_timeout(receiver: Receiver, sock_path: str) -> None:
    clock = FakeClock()
    n = Notifier({"NOTIFY_SOCKET": sock_path, "WATCHDOG_USEC": "2000000"}, clock=clock)
    assert n.watchdog_timeout == pytest.approx(2.0)
    assert n.watchdog_interval == pytest.approx(1.0)
    sent_at = []
    for step in range(0, 351):  # 3.5 s of 10 ms ticks
        clock.now = 100.0 + step * 0.01
        if n.watchdog():
            sent_at.append(round(clock.now - 100.0, 2))
    assert sent_at == [0.0, 1.0, 2.0, 3.0]
    assert receiver.pending() == [b"WATCHDOG=1"] * 4


def test_explicit_watchdog_field_restarts_the_interval(receiver: Receiver, sock_path: str) -> None:
    clock = FakeClock()
    n = Notifier({"NOTIFY_SOCKET": sock_path, "WATCHDOG_USEC": "1000000"}, clock=clock)
    assert n.notify(WATCHDOG=1, STATUS="standing")
    clock.now += 0.4
    assert not n.watchdog()
    clock.now += 0.1
    assert n.watchdog()
    assert receiver.pending() == [b"WATCHDOG=1\nSTATUS=standing", b"WATCHDOG=1"]


def test_watchdog_pid_must_be_ours(receiver: Receiver, sock_path: str) -> None:
    ours = Notifier({"NOTIFY_SOCKET": sock_path, "WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(os.getpid())})
    assert ours.watchdog_interval == pytest.approx(0.25)
    assert ours.watchdog()
    other = Notifier({"NOTIFY_SOCKET": sock_path, "WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(os.getpid() + 1)})
    assert other.watchdog_interval is None and other.watchdog_timeout is None
    assert not other.watchdog()
    assert other.ready()  # the rest of the protocol is unaffected
    assert receiver.pending() == [b"WATCHDOG=1", b"READY=1"]


@pytest.mark.parametrize("usec", ["", "0", "-5", "soon"])
def test_no_or_bad_watchdog_usec_means_no_pings(receiver: Receiver, sock_path: str, usec: str,
                                                caplog: pytest.LogCaptureFixture) -> None:
    env = {"NOTIFY_SOCKET": sock_path}
    if usec:
        env["WATCHDOG_USEC"] = usec
    with caplog.at_level(logging.WARNING, logger="hexapod.app.systemd"):
        n = Notifier(env)
    assert n.watchdog_interval is None
    assert not n.watchdog()
    assert receiver.pending() == []
    assert ("WATCHDOG_USEC" in caplog.text) == (usec != "")


# -- not under systemd, and failures ------------------------------------------------------------


def test_unset_notify_socket_is_a_silent_no_op(monkeypatch: pytest.MonkeyPatch,
                                               caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    monkeypatch.setenv("WATCHDOG_USEC", "1000000")
    with caplog.at_level(logging.DEBUG, logger="hexapod.app.systemd"):
        for n in (Notifier(), Notifier({}), Notifier({"NOTIFY_SOCKET": "", "WATCHDOG_USEC": "1000000"})):
            assert not n.enabled
            assert n.watchdog_interval is None
            assert [n.ready("x"), n.status("x"), n.stopping(), n.watchdog(), n.notify(STATUS="x")] == [False] * 5
            assert n._sock is None  # not even a socket was created
    assert caplog.records == []


def test_dead_socket_path_disables_after_one_warning(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    clock = FakeClock()
    n = Notifier({"NOTIFY_SOCKET": str(tmp_path / "nobody-listens"), "WATCHDOG_USEC": "20000"}, clock=clock)
    with caplog.at_level(logging.WARNING, logger="hexapod.app.systemd"):
        assert n.ready() is False
        for _ in range(100):
            clock.now += 0.02
            assert n.watchdog() is False
        assert n.status("x") is False
    assert not n.enabled
    assert len(caplog.records) == 1
    assert "nobody-listens" in caplog.text and "disabled" in caplog.text


def test_receiver_vanishing_mid_run_never_raises(sock_path: str, caplog: pytest.LogCaptureFixture) -> None:
    r = Receiver(sock_path)
    n = Notifier({"NOTIFY_SOCKET": sock_path})
    assert n.ready()
    assert r.recv() == b"READY=1"
    r.close()
    os.unlink(sock_path)
    with caplog.at_level(logging.WARNING, logger="hexapod.app.systemd"):
        assert n.status("walking") is False
        assert n.stopping() is False
    assert not n.enabled
    assert len(caplog.records) == 1


def test_full_queue_drops_without_blocking_or_disabling(receiver: Receiver, sock_path: str,
                                                        caplog: pytest.LogCaptureFixture) -> None:
    n = Notifier({"NOTIFY_SOCKET": sock_path})

    class Stalled(Exception):
        pass

    def stalled(_signum: int, _frame: object) -> None:
        raise Stalled("a send blocked: the control loop would have stalled")

    previous = signal.signal(signal.SIGALRM, stalled)
    signal.setitimer(signal.ITIMER_REAL, 10.0)
    try:
        with caplog.at_level(logging.WARNING, logger="hexapod.app.systemd"):
            sent = 0
            for _ in range(100_000):
                if not n.status("x" * 1000):
                    break
                sent += 1
            else:
                pytest.fail("the receiver's queue never filled")
            assert n.status("still full") is False
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert n.enabled and n.dropped == 2
    assert len(caplog.records) == 1 and "full" in caplog.text
    assert len(receiver.pending()) == sent
    assert n.status("drained")
    assert receiver.recv() == b"STATUS=drained"


def test_oversized_message_is_refused_not_fatal(receiver: Receiver, sock_path: str) -> None:
    n = Notifier({"NOTIFY_SOCKET": sock_path})
    assert n.status("x" * MAX_DATAGRAM) is False
    assert n.enabled
    assert n.status("ok")
    assert receiver.pending() == [b"STATUS=ok"]


def test_unsupported_address_is_ignored_with_a_warning(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="hexapod.app.systemd"):
        n = Notifier({"NOTIFY_SOCKET": "vsock:2:1234"})
    assert not n.enabled and not n.ready()
    assert "vsock:2:1234" in caplog.text


# -- a real process, as systemd sees it --------------------------------------------------------


def _recv_with_pid(sock: socket.socket) -> tuple[bytes, int]:
    ucred = struct.calcsize("3i")
    data, ancdata, _flags, _addr = sock.recvmsg(65536, socket.CMSG_SPACE(ucred))
    for level, kind, payload in ancdata:
        if level == socket.SOL_SOCKET and kind == socket.SCM_CREDENTIALS:
            pid, _uid, _gid = struct.unpack("3i", payload[:ucred])
            return data, pid
    raise AssertionError("no SCM_CREDENTIALS on the datagram")


def test_a_child_process_notifies_from_its_own_pid(receiver: Receiver, sock_path: str) -> None:
    """What systemd's NotifyAccess=main checks: the datagrams come from the main process itself."""
    receiver.sock.setsockopt(socket.SOL_SOCKET, socket.SO_PASSCRED, 1)
    script = (
        "import os, time\n"
        "from hexapod.app.systemd import Notifier\n"
        "n = Notifier()\n"
        "assert n.watchdog_interval == 0.15, n.watchdog_interval\n"
        "assert n.ready('standing')\n"
        "sent = 0\n"
        "deadline = time.monotonic() + 0.4\n"
        "while time.monotonic() < deadline:\n"
        "    sent += n.watchdog()\n"
        "    time.sleep(0.01)\n"
        "assert n.stopping('sitting down')\n"
        "print(sent)\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NOTIFY_", "WATCHDOG_"))}
    env.update(NOTIFY_SOCKET=sock_path, WATCHDOG_USEC="300000")
    proc = subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    pings = int(out)
    assert 2 <= pings <= 3  # at 0, 0.15, 0.3 s of a 0.4 s run; never one per 10 ms tick
    got = [_recv_with_pid(receiver.sock) for _ in range(pings + 2)]
    assert [data for data, _ in got] == ([b"READY=1\nSTATUS=standing"] + [b"WATCHDOG=1"] * pings
                                         + [b"STOPPING=1\nSTATUS=sitting down"])
    assert {pid for _, pid in got} == {proc.pid}
    assert receiver.pending() == []


def test_the_daemon_imports_under_memory_deny_write_execute() -> None:
    """MemoryDenyWriteExecute=yes in the unit: nothing the daemon loads may need writable+executable memory.

    Linux ≥ 6.3 offers the same rule per process (prctl PR_SET_MDWE); the child turns it on, proves it
    holds (a W+X mapping is refused), then imports what the daemon runs on.
    """
    core = ["numpy", "smbus2", "pygame", "hexapod.config", "hexapod.kinematics", "hexapod.drivers.servo", "hexapod.app.systemd"]
    # The rest of the daemon, as far as it exists and imports at all (a module that does not import
    # without MDWE is another test's failure, not this one's).
    others = ["hexapod.app.cli", "hexapod.robot", "hexapod.gait", "hexapod.gamepad", "hexapod.pca9685",
              "hexapod.bus", "hexapod.control.loop", "hexapod.inputs"]
    script = (
        "import ctypes, importlib, mmap, os, sys\n"
        "mode, mods = sys.argv[1], sys.argv[2:]\n"
        "if mode == 'mdwe':\n"
        "    libc = ctypes.CDLL(None, use_errno=True)\n"
        "    if libc.prctl(65, 1, 0, 0, 0) != 0:\n"  # PR_SET_MDWE, PR_MDWE_REFUSE_EXEC_GAIN
        "        print('unsupported', os.strerror(ctypes.get_errno())); sys.exit(3)\n"
        "    try:\n"
        "        mmap.mmap(-1, 4096, prot=mmap.PROT_READ | mmap.PROT_WRITE | mmap.PROT_EXEC)\n"
        "        sys.exit('MDWE is not in force')\n"
        "    except OSError:\n"
        "        pass\n"
        "ok = []\n"
        "for m in mods:\n"
        "    try:\n"
        "        importlib.import_module(m)\n"
        "    except Exception:\n"
        "        if mode == 'mdwe':\n"
        "            raise\n"
        "        continue\n"
        "    ok.append(m)\n"
        "import numpy as np, pygame\n"
        "pygame.joystick.init(); pygame.joystick.get_count()\n"
        "np.linalg.solve(np.eye(3) * 2.0, np.ones(3))\n"
        "print(' '.join(ok))\n"
    )
    env = dict(os.environ, PYGAME_HIDE_SUPPORT_PROMPT="1", SDL_JOYSTICK_DISABLE_UDEV="1", SDL_JOYSTICK_HIDAPI="0")
    plain = subprocess.run([sys.executable, "-c", script, "plain", *core, *others], env=env, capture_output=True,
                           text=True, timeout=120)
    assert plain.returncode == 0, plain.stderr
    importable = plain.stdout.split()
    assert importable[:len(core)] == core, plain.stdout
    mdwe = subprocess.run([sys.executable, "-c", script, "mdwe", *importable], env=env, capture_output=True,
                          text=True, timeout=120)
    if mdwe.returncode == 3:
        pytest.skip(f"kernel without PR_SET_MDWE (Linux < 6.3): {mdwe.stdout.strip()}")
    assert mdwe.returncode == 0, mdwe.stderr
    assert mdwe.stdout.split() == importable


# -- the unit file ------------------------------------------------------------------------------


def _unit_entries(text: str) -> dict[str, list[tuple[str, str]]]:
    """[Section] -> [(key, value)…] in order, repeated keys kept, comments dropped."""
    sections: dict[str, list[tuple[str, str]]] = {}
    current = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], [])
            continue
        assert current is not None, f"entry outside a section: {line!r}"
        key, _, value = line.partition("=")
        current.append((key.strip(), value.strip()))
    return sections


def _one(entries: list[tuple[str, str]], key: str) -> str:
    values = [v for k, v in entries if k == key]
    assert len(values) == 1, f"{key}= appears {len(values)} times"
    return values[0]


def _seconds(span: str) -> float:
    m = re.fullmatch(r"([0-9.]+)\s*(ms|s|sec|min)?", span)
    assert m, f"unexpected time span {span!r}"
    return float(m.group(1)) * {"ms": 1e-3, "min": 60.0}.get(m.group(2) or "s", 1.0)


def test_unit_settings_match_the_daemon() -> None:
    unit = _unit_entries(UNIT.read_text())
    svc = unit["Service"]
    assert _one(svc, "Type") == "notify" and _one(svc, "NotifyAccess") == "main"
    exec_start = _one(svc, "ExecStart").split()
    assert exec_start[0] == INSTALLED_PROGRAM and exec_start[1] == "run"
    assert exec_start[exec_start.index("--input") + 1] == "gamepad"
    env = dict(v.split("=", 1) for k, v in svc if k == "Environment")
    assert env["HEXAPOD_CONFIG"] == "/etc/hexapod/robot.toml" and env["PYTHONUNBUFFERED"] == "1"
    assert _one(svc, "Restart") == "on-failure" and _one(svc, "KillMode") == "mixed"
    assert 1 <= _seconds(_one(svc, "RestartSec")) <= 10
    # The stop the daemon does on SIGTERM must finish before systemd's SIGKILL, with margin for the
    # interpreter's own exit; both the dataclass default and the shipped robot description count.
    stop_timeout = max({f.name: f.default for f in dataclasses.fields(SafetyConfig)}["stop_timeout"],
                       load_config(default_config_path()).safety.stop_timeout)
    assert _seconds(_one(svc, "TimeoutStopSec")) >= stop_timeout + 5
    # The pings come from the loop: its interval must be many ticks, so a late tick is no kill.
    watchdog = _seconds(_one(svc, "WatchdogSec"))
    dt = load_config(default_config_path()).timing.dt
    assert watchdog / 2 >= 25 * dt and watchdog / 2 >= 25 * {f.name: f.default
                                                             for f in dataclasses.fields(TimingConfig)}["dt"]
    assert (_one(svc, "User"), _one(svc, "Group")) == ("hexapod", "hexapod")
    assert set(_one(svc, "SupplementaryGroups").split()) == {"i2c", "input", "gpio"}
    assert _one(svc, "DevicePolicy") == "closed"
    assert sorted(v for k, v in svc if k == "DeviceAllow") == ["char-gpiochip rw", "char-i2c rw", "char-input r"]
    assert "PrivateDevices" not in {k for k, _ in svc}
    assert _one(unit["Unit"], "Wants") == _one(unit["Unit"], "After") == "modprobe@i2c_dev.service"


def test_unit_command_line_parses_with_the_real_cli() -> None:
    cli = pytest.importorskip("hexapod.app.cli")
    exec_start = _one(_unit_entries(UNIT.read_text())["Service"], "ExecStart").split()
    args = cli.build_parser().parse_args(exec_start[1:])
    assert (args.input, args.bus, args.config) == ("gamepad", "i2c", None)  # config from $HEXAPOD_CONFIG


def _systemd_analyze() -> str:
    found = shutil.which("systemd-analyze") or next(
        (p for p in ("/usr/bin/systemd-analyze", "/bin/systemd-analyze") if os.access(p, os.X_OK)), None)
    if found is None:
        pytest.skip("systemd-analyze not found (Debian package 'systemd'; .ci/run installs it)")
    return found


def _analyze(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, SYSTEMD_PAGER="", SYSTEMD_COLORS="0", LC_ALL="C.UTF-8")
    return subprocess.run([_systemd_analyze(), *args], capture_output=True, text=True, timeout=120, env=env)


def test_systemd_analyze_verify_prints_nothing(tmp_path: Path) -> None:
    true = shutil.which("true")
    assert true, "no `true` program on PATH"
    text = UNIT.read_text()
    copy = tmp_path / UNIT.name  # verify derives the unit's name from the file name
    rewritten = text.replace(f"ExecStart={INSTALLED_PROGRAM} ", f"ExecStart={true} ", 1)
    changed = [(a, b) for a, b in zip(text.splitlines(), rewritten.splitlines(), strict=True) if a != b]
    assert len(changed) == 1 and changed[0][0].startswith("ExecStart="), changed
    copy.write_text(rewritten)
    result = _analyze("verify", str(copy))
    assert (result.returncode, result.stdout, result.stderr) == (0, "", "")


def test_systemd_analyze_verify_of_the_shipped_file_only_misses_the_program() -> None:
    result = _analyze("verify", str(UNIT))
    output = (result.stdout + result.stderr).strip()
    if os.access(INSTALLED_PROGRAM, os.X_OK):
        assert (result.returncode, output) == (0, "")
    else:
        assert output.splitlines() == [f"hexapod.service: Command {INSTALLED_PROGRAM} is not executable: "
                                       "No such file or directory"]


def test_systemd_analyze_security_exposure() -> None:
    result = _analyze("security", "--offline=yes", "--no-pager", str(UNIT))
    assert result.returncode == 0, result.stderr
    m = re.search(r"Overall exposure level for hexapod\.service:\s*([0-9]+(?:\.[0-9]+)?)", result.stdout)
    assert m, result.stdout[-2000:]
    exposure = float(m.group(1))
    assert exposure <= MAX_EXPOSURE, result.stdout
