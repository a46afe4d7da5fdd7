"""The `hexapod` command line: parses the arguments once, then calls the library functions with typed values.

Exit status (`ExitCode`): 0 done, 1 hardware error, 2 bad configuration or usage.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
from pathlib import Path

import numpy as np

from hexapod.app.backend import BusKind
from hexapod.app.exitcode import ExitCode
from hexapod.app.tables import format_gait_table, format_velocity_table
from hexapod.config import ConfigError, RobotConfig, find_config, load_config
from hexapod.gait import Command

__all__ = ["main"]


def _load(args: argparse.Namespace) -> RobotConfig:
    return load_config(find_config(args.config))


def _bus(args: argparse.Namespace) -> BusKind:
    """The backend `--bus KIND` / `--sim` name (--sim wins)."""
    return BusKind.SIM if args.sim else BusKind(args.bus)


def cmd_plan(args) -> int:
    config = _load(args)
    if args.gait is not None and args.gait not in config.gaits:
        raise ConfigError(f"--gait {args.gait}: unknown gait; known: {', '.join(config.gaits)}")
    command = Command.spin(args.spin) if args.spin is not None else Command(args.speed, args.radius)
    print(format_velocity_table(config, command))
    from hexapod.gait import GaitPlanner

    limited = GaitPlanner.from_config(config).set_command(command)
    if limited.limited:
        print(f"\nThe gait's limits scale this command by {limited.scale:.3f} to {limited.command.describe()}: "
              + "; ".join(limited.reasons))
    if args.drift:
        print()
        print(format_drift_table(config, limited.command))
    if args.gait is not None:
        print()
        print(format_gait_table(config, args.gait, command))
    return ExitCode.OK


def format_drift_table(config: RobotConfig, command: Command) -> str:
    """How far each integration mode's feet stray from the planned trajectory, without the period reset:
    for the thesis' tripod (its figure) and for the gait the robot walks."""
    from hexapod.gait import THESIS_TRIPOD, simulate_gait

    lines = [f"Integration drift without the reset, {command.describe()}, T = {config.timing.gait_period:g} s, "
             f"Δt = {config.timing.dt * 1e3:g} ms (max over all feet and ticks, mm):",
             f"{'gait':<34}{'mode':<10}{'1 period':>12}{'10 periods':>12}"]
    walked = config.gaits[config.gait.gait]
    for label, cfg in (("the thesis' tripod", config.with_gait(THESIS_TRIPOD)),
                       (f"{walked.name} (strides at the {walked.anchor.value})", config)):
        for mode in ("jacobian", "exact"):
            row = []
            for periods in (1, 10):
                run = simulate_gait(cfg, command, periods=periods, mode=mode, reset_each_period=False)
                row.append(float(np.max(np.linalg.norm(run["actual"] - run["planned"], axis=-1))))
            lines.append(f"{label:<34}{mode:<10}{row[0]:12.3f}{row[1]:12.3f}")
    return "\n".join(lines)


def cmd_plot(args) -> int:
    config = _load(args)
    from hexapod.app.plots import write_thesis_figures

    for path in write_thesis_figures(config, Path(args.out)):
        print(f"wrote {path}")
    return ExitCode.OK


def cmd_urdf(args) -> int:
    config = _load(args)
    from hexapod.bridges.urdf import build_urdf

    text = build_urdf(config)
    if args.out in (None, "-"):
        sys.stdout.write(text)
    else:
        Path(args.out).write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")
    return ExitCode.OK


def cmd_run(args) -> int:
    config = _load(args)
    from hexapod.app.daemon import RunOptions, run

    bus = _bus(args)
    options = RunOptions(bus=bus, input=args.input, duration=args.duration, record=args.record,
                         record_max_bytes=round(args.record_max * 1024 * 1024), restore_signals=False,
                         realtime=args.realtime if bus is BusKind.SIM else True, integration=args.integration,
                         responsiveness=args.responsiveness, foxglove=args.foxglove, ros=args.ros,
                         battery=args.battery, web=args.web,
                         terrain=args.terrain)
    if args.terrain != "flat" and bus is not BusKind.SIM:
        print("hexapod run: --terrain needs --sim (the real robot walks on the real ground)", file=sys.stderr)
        return ExitCode.CONFIG
    return run(config, options)


def _terrain(text: str) -> str:
    """--terrain: checked by `Terrain.parse` (flat, slope:DEG, step:MM, rough:MM)."""
    from hexapod.sim import Terrain

    try:
        return str(Terrain.parse(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def cmd_check(args) -> int:
    from hexapod.app.check import check

    return check(find_config(args.config), _bus(args))


def cmd_demo(args) -> int:
    from hexapod.app.demo import demo

    return demo(_load(args), args.out)


def cmd_pose(args) -> int:
    from hexapod.app.bringup import pose

    if args.hold and args.release:
        print("hexapod pose: --hold and --release exclude each other", file=sys.stderr)
        return ExitCode.CONFIG
    return pose(_load(args), _bus(args), args.name, release=args.release)


def cmd_servo(args) -> int:
    from hexapod.app.bringup import servo

    return servo(_load(args), _bus(args), args.leg, args.joint, args.degrees)


def cmd_off(args) -> int:
    from hexapod.app.bringup import off

    return off(_load(args), _bus(args))


def cmd_calibrate(args) -> int:
    from hexapod.app.calibrate import calibrate

    return calibrate(find_config(args.config), _bus(args))


def _positive(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _radius(text: str) -> float:
    value = text.strip().lower()
    if value in ("inf", "straight", "+inf"):
        return math.inf
    return float(value)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hexapod", description="Gait controller for a six-legged robot.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", required=True)

    def with_config(p):
        p.add_argument("--config", metavar="FILE",
                       help="robot description (default: $HEXAPOD_CONFIG, /etc/hexapod/robot.toml, the packaged one)")
        return p

    def with_bus(p, default="i2c"):
        p.add_argument("--bus", choices=("i2c", "fake", "sim"), default=default,
                       help="i2c: the real boards; fake: the built-in emulator; sim: MuJoCo physics")
        p.add_argument("--sim", action="store_true", help="same as --bus sim")
        return p

    p = with_config(sub.add_parser("plan", help="print the foot-velocity table (thesis Tables 5.1–5.3)"))
    p.add_argument("--speed", type=float, default=80.0, help="body speed, mm/s (negative: backwards)")
    p.add_argument("--radius", type=_radius, default=math.inf, help="arc radius, mm (+ left, − right, inf straight)")
    p.add_argument("--spin", type=float, default=None, help="turn in place instead, rad/s (+ counter-clockwise)")
    p.add_argument("--drift", action="store_true", help="also measure each integration mode's drift from the plan")
    p.add_argument("--gait", metavar="NAME", default=None,
                   help="also print this gait's cycle time, limits and stability margin (tripod, tetrapod, ripple, "
                        "wave or one of [gaits.NAME])")
    p.set_defaults(func=cmd_plan)

    p = with_config(sub.add_parser("plot", help="write the thesis' figures 5.1–5.5 as PNG"))
    p.add_argument("--out", default="plots", help="output directory")
    p.set_defaults(func=cmd_plot)

    p = with_config(sub.add_parser("urdf", help="write the robot's URDF (REP 103 base_link) generated from the description"))
    p.add_argument("--out", default=None, metavar="FILE", help="output file (default: standard output)")
    p.set_defaults(func=cmd_urdf)

    p = with_bus(with_config(sub.add_parser("run", help="run the robot")))
    p.add_argument("--input", default="gamepad", help="gamepad, keyboard, script:FILE or none")
    p.add_argument("--duration", type=float, default=None, help="stop (sit down, release) after this many seconds")
    p.add_argument("--record", type=Path, default=None, metavar="FILE",
                   help="FILE.jsonl: one JSON line per tick (≈ 1.8 MB/min; rotated to FILE.1 at --record-max); "
                        "FILE.mcap: the Foxglove channels, for Foxglove to open")
    p.add_argument("--record-max", type=_positive, default=64.0, metavar="MB",
                   help="size at which the --record file is rotated to FILE.1 (default 64 MB: at most 2 × this on disk)")
    p.add_argument("--foxglove", nargs="?", const="127.0.0.1:8765", default=None, metavar="[HOST:]PORT",
                   help="serve a Foxglove live view and teleop (default 127.0.0.1:8765, this machine only; "
                        "another host must be named, e.g. 0.0.0.0:8765: the protocol has no authentication)")
    p.add_argument("--web", nargs="?", const="127.0.0.1:8080", default=None, metavar="[HOST:]PORT",
                   help="serve the phone page (default 127.0.0.1:8080, this machine only; 0.0.0.0:8080 for phones "
                        "on the network); its address with the access token is printed at start")
    p.add_argument("--realtime", action="store_true", help="with --sim: pace the simulation at wall-clock speed")
    p.add_argument("--ros", nargs="?", const="tcp/localhost:7447", default=None, metavar="ENDPOINT",
                   help="join a ROS 2 graph over Zenoh (rmw_zenoh) via the router at ENDPOINT "
                        "(default tcp/localhost:7447); needs the 'ros' extra")
    p.add_argument("--terrain", type=_terrain, default="flat", metavar="KIND",
                   help="with --sim: the ground — flat, slope:DEG (rising to the left), step:MM (300 mm ahead) "
                        "or rough:MM (±MM bumps)")
    p.add_argument("--integration", choices=("jacobian", "exact"), default=None, help="override [timing] integration")
    p.add_argument("--responsiveness", choices=("tick", "period"), default=None,
                   help="override [timing] responsiveness")
    p.add_argument("--battery", type=Path, default=None, metavar="FILE",
                   help="with --bus fake or --sim: the pack's voltage over time (TOML [[voltage]] at = s, volts = V) "
                        "for the emulated [power] sensor")
    p.set_defaults(func=cmd_run)

    p = with_bus(with_config(sub.add_parser("check", help="validate the configuration, probe the boards, list gamepads")))
    p.set_defaults(func=cmd_check)

    p = with_config(sub.add_parser("demo", help="the Quick-start demo: a scripted tour in simulation"))
    p.add_argument("--out", default="demo", help="output directory for the summary and pictures")
    p.set_defaults(func=cmd_demo)

    p = with_bus(with_config(sub.add_parser("pose", help="move to a named pose at a limited joint speed")))
    p.add_argument("name", choices=("sit", "stand", "transport", "zero"))
    p.add_argument("--hold", action="store_true", help="keep the servos powered afterwards (default: hold)")
    p.add_argument("--release", action="store_true", help="release the servos afterwards")
    p.set_defaults(func=cmd_pose)

    p = with_bus(with_config(sub.add_parser("servo", help="move one servo to a servo angle")))
    p.add_argument("leg", help="leg name (left_front …) or number 1–6")
    p.add_argument("joint", help="coxa, femur, tibia or 1–3")
    p.add_argument("degrees", type=float, help="servo angle in degrees (0 … travel_deg)")
    p.set_defaults(func=cmd_servo)

    p = with_bus(with_config(sub.add_parser("off", help="release every servo (all channels full OFF)")))
    p.set_defaults(func=cmd_off)

    p = with_bus(with_config(sub.add_parser("calibrate", help="interactive servo calibration in the terminal")))
    p.set_defaults(func=cmd_calibrate)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"hexapod: configuration error: {exc}", file=sys.stderr)
        return ExitCode.CONFIG
    except KeyboardInterrupt:
        return 128 + signal.SIGINT
