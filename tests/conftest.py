"""Shared fixtures: the packaged robot description and helpers to write variants of it."""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

import pytest

from hexapod.config import RobotConfig, default_config_path, load_config

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def config() -> RobotConfig:
    return load_config(default_config_path())


@pytest.fixture()
def config_text() -> str:
    return default_config_path().read_text(encoding="utf-8")


def edit_config(text: str, pattern: str, replacement: str, count: int = 1) -> str:
    """Replace a regex in the default description; fails loudly if the pattern is not there."""
    new, n = re.subn(pattern, replacement, text, count=count, flags=re.MULTILINE)
    assert n == count, f"pattern {pattern!r} not found in robot.toml"
    return new


@pytest.fixture()
def write_config(tmp_path):
    def write(text: str, name: str = "robot.toml") -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return write


@pytest.fixture()
def terminal():
    """(master, slave) of a fresh pty; the slave plays the operator's terminal."""
    master, slave = os.openpty()
    yield master, slave
    for fd in (master, slave):
        with contextlib.suppress(OSError):
            os.close(fd)
