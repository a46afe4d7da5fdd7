"""`hexapod urdf`: the URDF loads in real parsers (yourdfpy, MuJoCo's URDF compiler) and reproduces leg_forward."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexapod.app.cli import main
from hexapod.bridges.frames import (
    body_in_odom,
    body_to_base,
    compose,
    imu_to_base,
    multiply,
    quaternion_rpy,
    rotate,
    yaw_quaternion,
)
from hexapod.bridges.urdf import build_urdf, joint_names, joint_positions, kinematic_tree, link_transforms
from hexapod.gait import Odometry
from hexapod.kinematics import leg_forward, leg_to_body
from hexapod.model.body_pose import BodyPose
from hexapod.model.servo_mapping import servo_degrees_to_joint
from hexapod.robot import pose_joint_angles

yourdfpy = pytest.importorskip("yourdfpy")


@pytest.fixture(scope="module")
def urdf_path(tmp_path_factory, config):
    path = tmp_path_factory.mktemp("urdf") / "hexapod.urdf"
    path.write_text(build_urdf(config), encoding="utf-8")
    return path


def _random_q(config, rng, n):
    """n random (6, 3) joint configurations, each joint uniform within its URDF limits."""
    limits = np.array([[j.limits for j in kinematic_tree(config) if j.revolute]])[0].reshape(6, 3, 2)
    return rng.uniform(limits[..., 0], limits[..., 1], size=(n, 6, 3))


def _expected_feet_m(config, q):
    return body_to_base(leg_to_body(leg_forward(q, config.geometry), config.origins)) * 1e-3


def test_yourdfpy_forward_kinematics_matches_leg_forward_to_a_nanometre(config, urdf_path):
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    names = joint_names(config)
    assert set(robot.actuated_joint_names) == set(names)
    assert robot.base_link == "base_link"
    for q in _random_q(config, np.random.default_rng(17), 25):
        robot.update_cfg(dict(zip(names, q.reshape(-1), strict=True)))
        feet = np.array([robot.get_transform(f"{leg.name}_foot", "base_link")[:3, 3] for leg in config.legs])
        assert np.max(np.abs(feet - _expected_feet_m(config, q))) < 1e-9  # m: 1e-6 mm


def test_the_body_link_is_base_link_turned_so_that_the_robot_faces_x(config, urdf_path):
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    body = robot.get_transform("body", "base_link")
    assert np.allclose(body[:3, :3] @ [0, 1, 0], [1, 0, 0])  # the body's forward (y) is base_link's x
    assert np.allclose(body[:3, :3] @ [1, 0, 0], [0, -1, 0])  # its right (x) is base_link's −y
    front = next(leg for leg in config.legs if leg.name == "left_front")
    coxa = robot.get_transform("left_front_coxa", "base_link")[:3, 3]
    assert coxa[0] > 0 and coxa[1] > 0 and np.allclose(coxa[:2], [front.origin[1] * 1e-3, -front.origin[0] * 1e-3])


def test_limits_are_the_calibrated_servo_windows_and_the_poses_lie_inside(config, urdf_path):
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=False, load_meshes=False)
    for leg in config.legs:
        lo = servo_degrees_to_joint([j.min for j in leg.joints], leg.joints)
        hi = servo_degrees_to_joint([j.max for j in leg.joints], leg.joints)
        for k, joint in enumerate(("coxa", "femur", "tibia")):
            limit = robot.joint_map[f"{leg.name}_{joint}"].limit
            assert (limit.lower, limit.upper) == pytest.approx(sorted((lo[k], hi[k])), abs=1e-12)
    for pose in ("stand", "sit", "transport"):
        q = pose_joint_angles(config, pose)
        wrapped = joint_positions(config, q)
        assert np.allclose(np.cos(wrapped), np.cos(q)) and np.allclose(np.sin(wrapped), np.sin(q))
        for name, value in zip(joint_names(config), wrapped.reshape(-1), strict=True):
            limit = robot.joint_map[name].limit
            assert limit.lower <= value <= limit.upper, (pose, name, value)


def test_masses_and_shapes_come_from_the_sim_section(config, urdf_path):
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=False, load_meshes=False)
    s = config.sim
    total = sum(link.inertial.mass for link in robot.robot.links if link.inertial is not None)
    assert total == pytest.approx(s.body_mass + 6 * (s.coxa_mass + s.femur_mass + s.tibia_mass))
    foot = robot.link_map["right_rear_foot"]
    assert foot.visuals[0].geometry.sphere.radius == pytest.approx(s.foot_radius * 1e-3)
    tibia = robot.link_map["right_rear_tibia"].visuals[0].geometry.cylinder
    assert tibia.length == pytest.approx(config.geometry.tibia * 1e-3)


def test_mujoco_compiles_it_and_agrees(config, urdf_path):
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_path(str(urdf_path))
    data = mujoco.MjData(model)
    s = config.sim
    # base_link has no joint to the world in a URDF: MuJoCo fuses it into the world body; the legs keep theirs.
    legs = [model.body(f"{leg.name}_{part}").mass[0] for leg in config.legs for part in ("coxa", "femur", "tibia")]
    assert sum(legs) == pytest.approx(6 * (s.coxa_mass + s.femur_mass + s.tibia_mass))
    names = joint_names(config)
    assert model.njnt == len(names)
    for q in _random_q(config, np.random.default_rng(3), 10):
        for name, value in zip(names, q.reshape(-1), strict=True):
            data.qpos[model.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(model, data)
        # The fixed foot is fused into the tibia body by MuJoCo: the foot point is the tibia's tip.
        feet = []
        for leg in config.legs:
            tibia = data.body(f"{leg.name}_tibia")
            feet.append(tibia.xpos + tibia.xmat.reshape(3, 3) @ [config.geometry.tibia * 1e-3, 0.0, 0.0])
        assert np.max(np.abs(np.array(feet) - _expected_feet_m(config, q))) < 1e-9


def test_the_tf_transforms_are_the_urdf_chain(config):
    """Composing `link_transforms` (what /tf publishes) from base_link reaches leg_forward's feet."""
    tree = kinematic_tree(config)
    for q in _random_q(config, np.random.default_rng(5), 10):
        poses = {"base_link": (np.zeros(3), (0.0, 0.0, 0.0, 1.0))}
        for parent, child, xyz, rotation in link_transforms(tree, q):
            p, r = poses[parent]
            poses[child] = (p + rotate(r, xyz), multiply(r, rotation))
        feet = np.array([poses[f"{leg.name}_foot"][0] for leg in config.legs])
        assert np.max(np.abs(feet - _expected_feet_m(config, q))) < 1e-12
        assert all(math.isclose(sum(c * c for c in r), 1.0) for _, r in poses.values())


def test_hexapod_urdf_writes_the_file(tmp_path, capsys, config):
    out = tmp_path / "robot.urdf"
    assert main(["urdf", "--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == build_urdf(config)
    assert main(["urdf"]) == 0
    assert capsys.readouterr().out.endswith(build_urdf(config))


@pytest.mark.parametrize("pose", [BodyPose(), BodyPose(z=30.0, roll=0.1745, pitch=-0.1396),
                                  BodyPose(x=12.0, y=-8.0, z=-15.0, roll=-0.05, pitch=0.2, yaw=0.3)])
def test_odom_to_base_link_puts_the_posed_body_over_feet_that_stay_on_the_floor(config, pose):
    """stance ∘ pose (REP 103) maps the feet, given in the posed body frame, back to where they stand on the floor."""
    height = 95.0
    neutral = np.array(config.start_positions, dtype=float)
    neutral[:, 2] = -height  # every foot on the floor, `height` mm under the neutral body
    odometry = Odometry(250.0, -40.0, 0.7)
    stance, body = body_in_odom(odometry, pose, pose.feet_in_body(neutral))
    assert stance[0][2] == pytest.approx(height * 1e-3) and stance[1] == yaw_quaternion(0.7)
    translation, rotation = compose(stance, body)
    world = np.array([rotate(rotation, foot) for foot in body_to_base(pose.feet_in_body(neutral)) * 1e-3]) + translation
    expected = np.array([rotate(yaw_quaternion(0.7), foot) for foot in body_to_base(neutral) * 1e-3])
    expected += (0.25, -0.04, height * 1e-3)
    np.testing.assert_allclose(world, expected, atol=1e-12)
    np.testing.assert_allclose(world[:, 2], 0.0, atol=1e-12)


@pytest.mark.parametrize(("roll", "pitch", "yaw"), [(0.0, 0.0, 0.0), (0.1745, -0.1396, 0.0), (-0.3, 0.2, 1.1)])
def test_an_imu_reading_turns_into_rep_103_with_the_body_poses_signs(roll, pitch, yaw):
    """A body at (roll, pitch, yaw) in the body pose's convention reads, in REP 103, roll, −pitch (nose down +), yaw."""
    pose = BodyPose(roll=roll, pitch=pitch, yaw=yaw)
    body_q = np.array(_quaternion_of(pose.rotation))  # (w, x, y, z) body axes → earth (body-style axes)
    q, gyro, accel = imu_to_base(body_q, (0.1, 0.2, 0.3), (0.0, 0.0, 9.8))
    assert quaternion_rpy(q) == pytest.approx((roll, -pitch, yaw), abs=1e-12)
    np.testing.assert_allclose(gyro, (0.2, -0.1, 0.3))  # about forward, left, up
    np.testing.assert_allclose(accel, (0.0, 0.0, 9.8))


def _quaternion_of(m):
    """(w, x, y, z) of a rotation matrix (its trace is > −1 for the angles above)."""
    w = math.sqrt(1.0 + m[0, 0] + m[1, 1] + m[2, 2]) / 2
    return w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w)
