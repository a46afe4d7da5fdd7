"""The MuJoCo simulation: the model against the kinematics, the bytes → targets path, and the controller walking.

Physics scenarios run the real controller (`Robot`) on the `SimBus` in
lockstep with the physics; each is simulated once per integration mode and
shared by the tests that look at it.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

from hexapod.gait import Command, Odometry
from hexapod.kinematics import leg_forward, leg_to_body
from hexapod.model.servo_mapping import joint_to_servo_degrees, servo_degrees_to_joint
from hexapod.pca9685 import AI, FULL_BIT, LED0_ON_L, MODE1, PRE_SCALE, RESTART, SLEEP
from hexapod.robot import Robot
from hexapod.sim import (
    KGCM_TO_NM,
    Simulation,
    Terrain,
    command_segments,
    fit_circle,
    model_foot_points,
    stand_up,
    step_lockstep,
)

pytestmark = pytest.mark.slow

WALK_SECONDS = 10.0
SPIN_SECONDS = 6.0
SCENARIOS = {
    "straight": (Command(80.0), WALK_SECONDS),
    "left": (Command(80.0, 500.0), WALK_SECONDS),
    "right": (Command(80.0, -500.0), WALK_SECONDS),
    "spin": (Command.spin(0.5), SPIN_SECONDS),
    "flat": (Command(80.0), WALK_SECONDS),  # step_height = 0
}


def _with_joint(config, leg: int, joint: int, **changes):
    legs = list(config.legs)
    joints = list(legs[leg].joints)
    joints[joint] = dataclasses.replace(joints[joint], **changes)
    legs[leg] = dataclasses.replace(legs[leg], joints=tuple(joints))
    return config.replace(legs=tuple(legs))


def _walk(config, command, seconds, *, mode="jacobian", as_built=None):
    sim = Simulation(config, as_built=as_built)
    robot = Robot(config, sim.bus, integration=mode)
    t0 = stand_up(sim, robot)
    step_lockstep(sim, robot, command, seconds)
    return sim, robot, sim.summary(t0, sim.clock())


@pytest.fixture(scope="module")
def walks(config):
    """walks(mode, scenario) -> (sim, robot, summary), each simulated once."""
    done = {}

    def get(mode: str, name: str, *, imu: bool = False):
        if (mode, name, imu) not in done:
            command, seconds = SCENARIOS[name]
            cfg = config
            if name == "flat":
                cfg = config.replace(gait=dataclasses.replace(config.gait, step_height=0.0))
            if imu:  # the simulated MPU6050 (bias, noise) read by the controller
                cfg = cfg.replace(imu=dataclasses.replace(cfg.imu, enabled=True))
            done[mode, name, imu] = _walk(cfg, command, seconds, mode=mode)
        return done[mode, name, imu]

    return get


MODES = ("jacobian", "exact")


# -- the model ---------------------------------------------------------------------------------------------

def test_model_feet_are_where_forward_kinematics_puts_them(config):
    sim = Simulation(config)
    rng = np.random.default_rng(6)
    worst = 0.0
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, (6, 3))
        expected = leg_to_body(leg_forward(q, config.geometry), config.origins)
        worst = max(worst, float(np.max(np.abs(model_foot_points(sim, q) - expected))))
    assert worst < 1e-6  # mm


def test_joint_axes_are_those_of_spec_section_3(config):
    import mujoco

    sim = Simulation(config)
    m = sim.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, (6, 3))
    d.qpos[3] = 1.0
    d.qpos[sim._qadr] = q
    mujoco.mj_kinematics(m, d)
    for leg in config.legs:
        coxa, femur, tibia = (m.joint(f"{leg.name}_{j}").id for j in ("coxa", "femur", "tibia"))
        np.testing.assert_allclose(d.xanchor[coxa][:2] * 1e3, leg.origin, atol=1e-9)
        np.testing.assert_allclose(d.xaxis[coxa], [0.0, 0.0, 1.0], atol=1e-12)
        q1 = q[leg.index, 0]
        # Rot(X, −π/2) after q1: q2 and q3 turn about the horizontal axis perpendicular to the leg,
        # oriented so that positive q2 lowers the foot.
        perpendicular = np.array([-math.sin(q1), math.cos(q1), 0.0])
        for joint in (femur, tibia):
            np.testing.assert_allclose(d.xaxis[joint], perpendicular, atol=1e-12)


def test_masses_servos_and_feet_come_from_the_sim_section(config):
    sim = Simulation(config)
    m, s = sim.model, config.sim
    assert m.body_mass.sum() == pytest.approx(s.body_mass + 6 * (s.coxa_mass + s.femur_mass + s.tibia_mass))
    for leg in config.legs:
        for joint, kgcm in zip(("coxa", "femur", "tibia"), (s.coxa_torque, s.femur_torque, s.tibia_torque), strict=True):
            act = m.actuator(f"{leg.name}_{joint}")
            np.testing.assert_allclose(act.forcerange, [-kgcm * KGCM_TO_NM, kgcm * KGCM_TO_NM])
        foot = m.geom(f"{leg.name}_foot")
        assert foot.size[0] == pytest.approx(s.foot_radius * 1e-3)
        assert foot.friction[0] == pytest.approx(s.foot_friction)
    assert m.opt.timestep == pytest.approx(s.timestep)


def test_it_starts_resting_limp_in_the_power_on_pose(config):
    sim = Simulation(config)
    assert sim.limp.all()
    sim.advance(0.5)
    # Sitting: the body rests on the floor with the feet just above it, and nothing moves.
    assert abs(sim.body_position[2] - (-sim.model.geom("body").pos[2] + sim.model.geom("body").size[2]) * 1e3) < 2.0
    assert np.max(np.abs(sim.data.qvel)) < 0.05


# -- the bus -----------------------------------------------------------------------------------------------

def test_targets_are_decoded_from_the_boards_bytes(config):
    sim = Simulation(config)
    robot = Robot(config, sim.bus)
    robot.start()
    for _ in range(30):
        robot.step(Command.stop())
        sim.advance(robot.dt)
    assert not sim.limp.any()
    # What the servos were told, brought into each servo's window, agrees to a PCA9685 count (≈ 0.66°).
    wanted = np.stack([servo_degrees_to_joint(joint_to_servo_degrees(robot.joint_angles[leg.index], leg), leg)
                       for leg in config.legs])
    assert np.max(np.abs(sim.targets - wanted)) < math.radians(0.4)
    assert sim.bus.latches > 0


def test_the_sim_bus_decodes_every_register_state_as_the_emulator_does(config):
    """All channels decoded at once give exactly the emulator's channel-by-channel decode, clamped to the travel:
    random pulses (many beyond the travel), full ON, full OFF, another PRE_SCALE, a sleeping board, an absent one."""
    sim = Simulation(config)
    bus = sim.bus
    rng = np.random.default_rng(7)
    addresses = sorted({board.address for board in config.boards.values()})

    def emulator_decode():
        alpha = np.clip(bus.decode_servo_degrees(config), 0.0, config.pwm.travel_deg)
        return np.stack([servo_degrees_to_joint(alpha[leg.index], leg) for leg in config.legs])

    decoded = []
    for trial in range(30):
        for k, address in enumerate(addresses):
            bus.write_byte_data(address, MODE1, SLEEP | AI)
            bus.write_byte_data(address, PRE_SCALE, int(rng.integers(100, 140)))
            bus.write_byte_data(address, MODE1, SLEEP | AI if trial % 5 == k else AI)
            bus.write_byte_data(address, MODE1, RESTART | AI if trial % 5 != k else SLEEP | AI)
            for channel in range(16):
                on, high = int(rng.integers(0, 4096)), int(rng.integers(80, 560))  # ≈ 0.4–2.7 ms
                values = [on & 0xFF, on >> 8, (on + high) & 0xFF, (on + high) >> 8 & 0x0F]
                kind = rng.random()
                if kind < 0.1:
                    values[1] |= FULL_BIT
                elif kind < 0.2:
                    values[3] |= FULL_BIT
                elif kind < 0.3:
                    values = rng.integers(0, 256, 4).tolist()
                for i, value in enumerate(values):
                    bus.write_byte_data(address, LED0_ON_L + 4 * channel + i, int(value))
        decoded.append(bus.decode_targets())
        np.testing.assert_array_equal(decoded[-1], emulator_decode())
    bus.remove_device(addresses[0])
    np.testing.assert_array_equal(bus.decode_targets(), emulator_decode())
    assert np.isnan(bus.decode_targets()).sum() >= 9
    decoded = np.array(decoded)
    assert np.isnan(decoded).any() and np.isfinite(decoded).sum() > 200
    assert len(np.unique(decoded[np.isfinite(decoded)])) > 200


@pytest.mark.parametrize("terrain", ["step:25", "rough:15"])
def test_contacts_and_slip_are_those_of_the_physics_step_by_step(config, terrain):
    """The feet's contacts and slip, booked once a control tick from the model's sensors, are what a scan of
    MuJoCo's contact list and the velocity of each foot sphere's lowest point give at every physics step (on a
    ground of two geoms, and on a height field)."""
    sim = Simulation(config, terrain=Terrain.parse(terrain))
    robot = Robot(config, sim.bus)
    stand_up(sim, robot, settle=0.0)
    mj, m, d = sim._mj, sim.model, sim.data
    ground = {i for i in range(m.ngeom) if m.geom(i).name.startswith("ground")}
    feet = [m.geom(f"{leg.name}_foot").id for leg in config.legs]
    tibias = [m.body(f"{leg.name}_tibia").id for leg in config.legs]
    sites = [m.site(f"{leg.name}_foot").id for leg in config.legs]
    r = config.sim.foot_radius * 1e-3
    slip = sim.record.slip[-1].copy()
    seen = np.zeros((2, 6), dtype=bool)
    for _ in range(100):
        robot.step(Command(80.0))
        for _ in range(round(robot.dt / sim.timestep)):
            mj.mj_forward(m, d)  # what the step will start from
            pairs = {frozenset(g) for g in d.contact.geom[:d.ncon].tolist()}
            touching = np.array([any(frozenset((f, g)) in pairs for g in ground) for f in feet])
            w, v = d.cvel[tibias, :3], d.cvel[tibias, 3:]
            arm = d.site_xpos[sites] - d.subtree_com[m.body("torso").id] - (0.0, 0.0, r)
            speed = np.hypot(v[:, 0] + w[:, 1] * arm[:, 2] - w[:, 2] * arm[:, 1],
                             v[:, 1] + w[:, 2] * arm[:, 0] - w[:, 0] * arm[:, 2])
            slip += np.where(touching, speed, 0.0) * sim.timestep * 1e3
            sim.advance(sim.timestep)
            np.testing.assert_array_equal(sim.contacts, touching)
            seen[0] |= touching
            seen[1] |= ~touching
    assert seen.all()  # every foot touched and left the ground
    np.testing.assert_allclose(sim.record.slip[-1], slip, rtol=1e-9)
    assert slip.min() > 1.0


def test_a_channel_at_full_off_is_a_limp_servo(config):
    sim = Simulation(config)
    robot = Robot(config, sim.bus)
    t0 = stand_up(sim, robot)
    standing = sim.summary(t0 - 0.4, t0)
    robot.release()  # every channel full OFF
    t1 = sim.clock()
    sim.advance(1.5)
    assert sim.limp.all()
    np.testing.assert_allclose(sim.data.actuator_force, 0.0, atol=1e-12)
    collapsed = sim.summary(t1, sim.clock())
    assert not standing["fell"]
    assert collapsed["fell"] and "above the floor" in collapsed["fell_reason"]


# -- walking -----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", MODES)
def test_straight_80_mm_s_for_10_s(walks, mode):
    _, _, s = walks(mode, "straight")
    assert s["forward"] == pytest.approx(800.0, rel=0.10)
    assert abs(s["heading_change"]) < 0.05
    assert not s["fell"]


@pytest.mark.parametrize("mode", MODES)
def test_arc_r_plus_500_turns_left_on_that_radius(walks, mode):
    _, _, s = walks(mode, "left")
    assert s["heading_change"] > 0.5
    assert s["radius"] == pytest.approx(500.0, rel=0.10)
    assert not s["fell"]


@pytest.mark.parametrize("mode", MODES)
def test_arc_r_minus_500_turns_right(walks, mode):
    _, _, s = walks(mode, "right")
    assert s["heading_change"] < -0.5
    assert s["radius"] < 0
    assert not s["fell"]


@pytest.mark.parametrize("mode", MODES)
def test_spin_in_place(walks, mode):
    _, _, s = walks(mode, "spin")
    assert s["yaw_rate"] == pytest.approx(0.5, rel=0.15)
    assert s["drift"] < 30.0
    assert not s["fell"]


@pytest.mark.parametrize("mode", MODES)
def test_without_a_step_height_the_robot_does_not_advance(walks, mode):
    _, _, flat = walks(mode, "flat")
    _, _, stepping = walks(mode, "straight")
    assert abs(flat["forward"]) < 0.15 * stepping["forward"]
    assert flat["slip_speed"] > 2 * stepping["slip_speed"]  # the feet scrub instead of stepping


@pytest.mark.parametrize("mode", MODES)
def test_the_walk_is_steady(walks, mode, config):
    sim, _, s = walks(mode, "straight")
    assert s["max_roll"] < 0.1 and s["max_pitch"] < 0.1
    assert s["height_mean"] == pytest.approx(sim.standing_height, abs=8.0)
    assert s["height_std"] < 4.0
    assert s["contact_agreement"] > 0.85
    assert s["mean_speed"] == pytest.approx(s["commanded_speed"], rel=0.10)


# -- the bytes matter --------------------------------------------------------------------------------------

def test_a_servo_mounted_the_other_way_round_makes_it_walk_wrong(config, walks):
    _, _, good = walks("jacobian", "straight")
    flipped = _with_joint(config, 3, 0, direction=-config.legs[3].joints[0].direction)  # right_front coxa
    _, _, bad = _walk(config, Command(80.0), WALK_SECONDS, as_built=flipped)
    assert bad["forward"] < 0.6 * good["forward"] or abs(bad["heading_change"]) > 0.3
    assert bad["slip_speed"] > 1.3 * good["slip_speed"]


def test_an_uncalibrated_oscillator_makes_it_walk_wrong(config, walks):
    _, _, good = walks("jacobian", "straight")
    boards = dict(config.boards)
    boards["right"] = dataclasses.replace(boards["right"], oscillator_hz=26.5e6)  # the controller assumes 25 MHz
    _, _, bad = _walk(config, Command(80.0), WALK_SECONDS, as_built=config.replace(boards=boards))
    assert abs(bad["heading_change"]) > 0.1 or abs(bad["lateral"]) > 50
    assert abs(bad["height_mean"] - good["height_mean"]) > 5.0  # every pulse on that side 6 % long


# -- the figures -------------------------------------------------------------------------------------------

def test_fit_circle_recovers_an_arc_and_calls_a_line_straight():
    theta = np.linspace(0.2, 1.6, 80)
    pts = np.column_stack((-500 + 500 * np.cos(theta), 30 + 500 * np.sin(theta)))
    cx, cy, r, rms = fit_circle(pts)
    assert (cx, cy, r) == pytest.approx((-500.0, 30.0, 500.0), abs=1e-6) and rms < 1e-6
    line = np.column_stack((np.linspace(0, 800, 50), np.linspace(0, 100, 50)))
    assert fit_circle(line)[2] > 1e6


def test_summary_per_command_segment(config):
    sim = Simulation(config)
    robot = Robot(config, sim.bus)
    stand_up(sim, robot)
    step_lockstep(sim, robot, Command(80.0), 2.4)
    step_lockstep(sim, robot, Command.spin(0.4), 2.4)
    labels = [label for label, _, _ in command_segments(sim.record)]
    assert labels == ["stop", "+80 mm/s straight", "spin +0.40 rad/s"]
    text = sim.summary_text()
    assert "per command:" in text and "spin +0.40 rad/s" in text and "fell: no" in text


# -- the command line --------------------------------------------------------------------------------------

def test_hexapod_run_sim_follows_a_script_on_the_simulated_clock(tmp_path):
    script = tmp_path / "walk.toml"
    script.write_text('[[commands]]\nat = 0.0\naction = "stand"\n\n[[commands]]\nat = 1.2\nspeed = 80.0\n',
                      encoding="utf-8")
    result = subprocess.run([sys.executable, "-m", "hexapod", "run", "--sim", "--duration", "3",
                             "--input", f"script:{script}"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "simulation:" in out and "fell: no" in out
    line = next(row for row in out.splitlines() if "+80 mm/s straight" in row)
    forward = float(line.split("forward")[1].split("mm")[0])
    assert 60 < forward < 200  # ≈ 1.8 s at 80 mm/s: the script ran on simulated time


def test_demo_writes_the_summary_and_the_pictures(tmp_path, capsys):
    import json

    from hexapod.app.demo import TOUR, demo
    from hexapod.config import find_config, load_config

    assert [name.split()[0] for name, _, _ in TOUR] == ["straight", "arc", "arc", "spin", "stop", "pose", "pose",
                                                        "walk", "level,"]
    assert demo(load_config(find_config(None)), str(tmp_path), video=False) == 0
    out = capsys.readouterr().out
    for name, _, _ in TOUR:
        assert f"{name}: " in out
    summary = json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    segments = {s["name"]: s for s in summary["segments"]}
    assert segments["straight"]["forward"] > 0.85 * 80.0 * 8.0
    assert segments["arc left R=+500"]["heading_change"] > 0.5 > -0.5 > segments["arc right R=-500"]["heading_change"]
    assert segments["spin +0.5 rad/s"]["heading_change"] > 2.0
    assert not any(s["fell"] for name, s in segments.items() if name not in ("stand up", "sit down"))
    # The pose segments: the body rolls, pitches, rises and walks lowered (the physics' attitude and height).
    level = segments["stop"]["height_mean"]
    rolled, pitched = segments["pose z +30 mm roll +10°"], segments["pose z +30 mm pitch -8°"]
    assert math.degrees(rolled["max_roll"]) == pytest.approx(10.0, abs=1.0)
    assert rolled["height_mean"] > level + 15.0 and pitched["height_mean"] == pytest.approx(level + 30.0, abs=3.0)
    assert math.degrees(pitched["max_pitch"]) == pytest.approx(8.0, abs=1.0) and pitched["pitch_mean"] < 0
    lowered = segments["walk z -20 mm pitch +5°"]
    assert lowered["forward"] > 0.7 * 80.0 * 6.0 and lowered["pitch_mean"] > 0
    assert segments["level, stop"]["max_roll"] < 0.02
    # The terrain walk: across an 8° slope the sensing robot stays level, the blind one does not.
    terrain = summary["terrain_walk"]
    assert terrain["switches + levelling"]["walking_rms_roll_deg"] < 2.0 < 6.0 < terrain["blind"]["walking_rms_roll_deg"]
    assert "Terrain walk on slope:8" in out
    for picture in ("sim_path", "sim_feet", "sim_joints", "sim_body", "sim_terrain", "fig5_1_velocities_R100"):
        assert (tmp_path / f"{picture}.png").stat().st_size > 20_000


def test_a_physics_step_that_does_not_divide_the_control_period_is_refused(config):
    with pytest.raises(ValueError, match=r"\[sim\] timestep = 0.003 s must divide \[timing\] dt = 0.02 s"):
        Simulation(config, timestep=0.003)


def _ground_truth_odometry(record) -> tuple[float, float, float, float]:
    """The simulated body's pose at the end relative to where it started walking, and the path length.

    REP 103: x forward and y left of the start pose (mm), heading counter-clockwise (rad).
    """
    i0, i1 = int(np.flatnonzero(record.state == "walking")[0]) - 1, len(record) - 1
    dx, dy = record.body[i1, :2] - record.body[i0, :2]
    h0 = record.rpy[i0, 2]
    # The body frame's y axis (forward) in the world is (−sin h0, cos h0); its −x axis (left) is (−cos h0, −sin h0).
    ahead = -math.sin(h0) * dx + math.cos(h0) * dy
    left = -math.cos(h0) * dx - math.sin(h0) * dy
    path = float(np.sum(np.linalg.norm(np.diff(record.body[i0:i1 + 1, :2], axis=0), axis=1)))
    return ahead, left, record.rpy[i1, 2] - h0, path


@pytest.mark.parametrize("imu", [False, True], ids=["dead-reckoning", "gyro"])
@pytest.mark.parametrize("name", ["straight", "left", "right", "spin"])
def test_odometry_position_follows_the_simulated_body_within_5_percent(walks, name, imu):
    """Against MuJoCo's body: ≤ 5 % of the distance walked, by dead reckoning and with the heading from the gyro.
    Spinning in place the body walks nowhere while its feet walk their arcs (mean radius × angle turned): the
    body wanders a few mm on the feet's slip (6 mm in 6 s, 1.8 mm after 12 s), which is what the 5 % are taken of."""
    sim, robot, _ = walks("jacobian", name, imu=imu)
    ahead, left, turned, distance = _ground_truth_odometry(sim.record)
    if name == "spin":
        distance = float(np.mean(np.hypot(*sim.config.start_positions[:, :2].T))) * abs(turned)
    odo = robot.odometry
    assert (robot.odometer.gyro_ticks > 0) is imu
    assert math.hypot(odo.x - ahead, odo.y - left) <= 0.05 * max(distance, 100.0), (odo, (ahead, left), distance)


@pytest.mark.parametrize("name", ["straight", "left", "right", "spin"])
def test_odometry_heading_from_the_gyro_follows_the_simulated_body_within_5_degrees_per_turn(walks, name):
    """With the [imu] the heading is the simulated MPU6050's (zero-rate offset, noise, the 2 s bias calibration):
    the feet's slip on turns is seen (gyro: +0.2, +1.3, +1.0 °/360°; dead reckoning: +5.7, −11.3 and +6.6 °/360°
    on R +500, R −500 and the spin; benchmarks/odometry.py walks)."""
    sim, robot, _ = walks("jacobian", name, imu=True)
    _, _, turned, _ = _ground_truth_odometry(sim.record)
    # Per 360° turned; a straight walk gets the allowance of a quarter turn (1.25°).
    assert abs(robot.odometry.heading - turned) <= math.radians(5.0) * max(abs(turned) / (2 * math.pi), 0.25)


def test_without_an_imu_the_odometry_is_the_executed_twist_exactly_and_misses_the_slip_on_a_right_turn(walks):
    """No [imu]: the odometry is the recorded executed twist integrated along its arcs, bit for bit; on R −500 the
    simulated robot turns short of it by more than the 5 °/360° the gyro's heading keeps to."""
    sim, robot, _ = walks("jacobian", "right")
    dead_reckoning = Odometry()
    for twist in sim.record.executed:
        if np.isfinite(twist).all():
            dead_reckoning = dead_reckoning.advance(twist, robot.dt)
    assert robot.odometry == dead_reckoning and robot.odometer.gyro_ticks == 0
    _, _, turned, _ = _ground_truth_odometry(sim.record)
    assert abs(robot.odometry.heading - turned) > math.radians(5.0) * abs(turned) / (2 * math.pi)


# -- health checks in robot time ------------------------------------------------------------------------

def test_a_brownout_in_the_simulation_is_restored_in_robot_time_without_a_fall(config):
    """The right board resets mid-walk (MODE1 0x11, outputs off, legs 4–6 limp): the health check on
    the robot's own clock restores it within one health interval of simulated time, and the body does
    not roll over (with the wall-clock interval the model stepped faster than real time fell: roll 0.3 rad)."""
    sim = Simulation(config)
    robot = Robot(config, sim.bus)
    stand_up(sim, robot)
    step_lockstep(sim, robot, Command(80.0), 2.0)
    t_brownout = sim.clock()
    sim.bus.brownout(config.boards["right"].address)
    assert np.isnan(sim.targets[3:]).all() and np.isfinite(sim.targets[:3]).all()  # legs 4–6 go limp
    restored = None
    while sim.clock() - t_brownout < 1.0:
        robot.step(Command(80.0))
        sim.advance(robot.dt)
        if restored is None and np.isfinite(sim.targets).all():
            restored = sim.clock() - t_brownout
    assert restored is not None and restored <= config.i2c.health_interval + robot.dt + 1e-9
    assert np.allclose(sim.bus.decode_pulses_us(config), robot.servos.pulses_us, rtol=0.0, atol=1e-9)
    step_lockstep(sim, robot, Command(80.0), 1.0)
    record = sim.record
    after = record.t >= t_brownout
    roll = np.abs(record.rpy[after, 0])
    tilted = float(np.sum(roll > 0.1)) * robot.dt  # s the body leaned more than 0.1 rad (5.7°)
    assert roll.max() < 0.3 and tilted <= 0.4, (roll.max(), tilted)
    assert roll[-10:].max() < 0.02 and record.body[-1, 2] > 0.95 * sim.standing_height  # walking upright again
    assert robot.state == "walking" and robot.servos.recoveries == 1
