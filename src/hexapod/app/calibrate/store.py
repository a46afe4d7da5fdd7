"""The editable calibration numbers and saving them into the robot description.

`Calibration` holds per servo offset, direction, min and max and per board
oscillator_hz; `save_calibration` writes changed values into the TOML file with
tomlkit, keeping every comment and the layout, after a backup, validated with
`load_config` before the file is replaced.

Units: servo angles and offsets in degrees, oscillators Hz.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import os
import shutil
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hexapod.config import ConfigError, JointConfig, RobotConfig, load_config

__all__ = ["Calibration", "SaveResult", "ServoCalibration", "save_calibration"]


@dataclass
class ServoCalibration:
    """One servo's calibration: offset (deg), direction (±1), min and max (deg)."""

    offset: float
    direction: int
    min: float
    max: float


@dataclass
class Calibration:
    """Every servo's calibration ([leg][joint], legs in config order) and every board's oscillator (Hz)."""

    servos: list[list[ServoCalibration]]
    oscillators: dict[str, float]

    @classmethod
    def from_config(cls, config: RobotConfig) -> Calibration:
        return cls([[ServoCalibration(j.offset, j.direction, j.min, j.max) for j in leg.joints] for leg in config.legs],
                   {name: board.oscillator_hz for name, board in config.boards.items()})

    def copy(self) -> Calibration:
        return copy.deepcopy(self)

    def joints(self, config: RobotConfig, leg: int) -> tuple[JointConfig, JointConfig, JointConfig]:
        """The leg's three JointConfig with these numbers (channels from `config`)."""
        return tuple(dataclasses.replace(joint, offset=s.offset, direction=s.direction, min=s.min, max=s.max)
                     for joint, s in zip(config.legs[leg].joints, self.servos[leg], strict=True))

    def apply(self, config: RobotConfig, *, full_travel: bool = False) -> RobotConfig:
        """`config` with these numbers; `full_travel` widens every servo's range to 0…travel_deg."""
        legs = []
        for leg in config.legs:
            joints = self.joints(config, leg.index)
            if full_travel:
                joints = tuple(dataclasses.replace(j, min=0.0, max=config.pwm.travel_deg) for j in joints)
            legs.append(dataclasses.replace(leg, joints=joints))
        boards = {name: dataclasses.replace(board, oscillator_hz=self.oscillators[name])
                  for name, board in config.boards.items()}
        return config.replace(legs=tuple(legs), boards=boards)

    def changes(self, config: RobotConfig, baseline: Calibration) -> list[tuple[tuple, float | int]]:
        """(TOML key path, new value) for every number that differs from `baseline`."""
        out: list[tuple[tuple, float | int]] = []
        for leg in config.legs:
            for j in range(3):
                now, was = self.servos[leg.index][j], baseline.servos[leg.index][j]
                for name in ("offset", "direction", "min", "max"):
                    if getattr(now, name) != getattr(was, name):
                        out.append((("legs", leg.name, "joints", j, name), getattr(now, name)))
        for name, hz in self.oscillators.items():
            if hz != baseline.oscillators[name]:
                out.append((("boards", name, "oscillator_hz"), hz))
        return out


def _key_text(key: tuple) -> str:
    text = ""
    for part in key:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


@dataclass(frozen=True)
class SaveResult:
    """What `save_calibration` did: the file written, its backup, and the keys changed."""

    path: Path
    backup: Path | None
    changed: tuple[str, ...]


def _toml_value(old: Any, key: tuple, value: float | int):
    import tomlkit

    if key[-1] == "direction":
        return tomlkit.item(int(value))
    if key[-1] == "oscillator_hz":
        hz = round(float(value))
        underscores = old is not None and "_" in old.as_string()
        return tomlkit.value(f"{hz:_}" if underscores else str(hz))
    return tomlkit.item(round(float(value), 3) + 0.0)  # + 0.0: never write -0.0


def _backup_path(target: Path, now: float) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    candidate = target.with_name(f"{target.name}.{stamp}.bak")
    n = 1
    while candidate.exists():
        candidate = target.with_name(f"{target.name}.{stamp}-{n}.bak")
        n += 1
    return candidate


def save_calibration(path: str | os.PathLike, changes: Iterable[tuple[tuple, float | int]], *,
                     backup: bool = True, now: float | None = None) -> SaveResult:
    """Write calibration values into the robot description at `path`, keeping its comments and layout.

    `changes` are (key path, value) pairs as from `Calibration.changes`, e.g.
    (("legs", "left_front", "joints", 1, "offset"), 137.0). The file is read
    afresh (edits made meanwhile by others survive), changed with tomlkit,
    written to a temporary file next to it, validated with `load_config`
    (ConfigError, and the file is left alone, if the result is not a usable
    description), then the original is copied to ``NAME.YYYYmmdd-HHMMSS.bak``
    and atomically replaced (os.replace). A symlinked description is written
    through to its target. No changes: nothing is written.
    """
    import tomlkit

    changes = list(changes)
    target = Path(path).resolve()
    if not changes:
        return SaveResult(target, None, ())
    text = target.read_text(encoding="utf-8")
    doc = tomlkit.parse(text)
    for key, value in changes:
        node: Any = doc
        for part in key[:-1]:
            try:
                node = node[part]
            except (KeyError, IndexError):
                raise ConfigError(f"{target}: {_key_text(key[:-1])}: not in the file, cannot save") from None
        node[key[-1]] = _toml_value(node.get(key[-1]), key, value)
    new_text = tomlkit.dumps(doc)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(new_text)
            f.flush()
            os.fsync(f.fileno())
        try:
            load_config(tmp)
        except ConfigError as exc:
            raise ConfigError(str(exc).replace(str(tmp), str(target)) + " — not saved, the file is unchanged") from None
        shutil.copymode(target, tmp)
        backup_file = None
        if backup:
            backup_file = _backup_path(target, time.time() if now is None else now)
            shutil.copy2(target, backup_file)
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    with contextlib.suppress(OSError):  # make the rename itself durable (power loss on an SD card)
        dir_fd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    return SaveResult(target, backup_file, tuple(_key_text(k) for k, _ in changes))
