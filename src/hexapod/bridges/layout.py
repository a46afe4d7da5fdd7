"""The Foxglove layout shipped in the package (data/foxglove-layout.json), built with foxglove-sdk's layout classes.

A 3D view (the URDF from the server's asset, following base_link in the odom
frame, the odometry pose and, in --sim, the true body), plots of the commanded
against the executed speed and yaw rate, the state and who drives, the legs in
swing, the stability margin, the body pose against the IMU's attitude and the levelling,
the battery, the log and a Teleop panel on /cmd_vel at 10 Hz (above the 2 Hz the
0.5 s watchdog needs).

Regenerate after a change: ``python -m hexapod.bridges.layout > src/hexapod/data/foxglove-layout.json``
(tests/test_foxglove.py checks the shipped file is this one).
"""

from __future__ import annotations

import json

from hexapod.bridges.frames import BASE_FRAME, ODOM_FRAME
from hexapod.bridges.urdf import URDF_PACKAGE_URL

__all__ = ["TELEOP_SPEED", "TELEOP_YAW_RATE", "build_layout"]

TELEOP_SPEED = 0.08
"""m/s the Teleop panel's up and down buttons send (80 mm/s)."""
TELEOP_YAW_RATE = 0.4
"""rad/s its left and right buttons send."""


def build_layout() -> str:
    """The layout as JSON text (needs the foxglove-sdk package)."""
    import foxglove.layouts as fl

    def plot(title: str, series: list[tuple[str, str]], unit: str) -> fl.PlotPanel:
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=path, id=label) for path, label in series], show_legend=True,
            legend_display="top", y_axis_label=unit, following_view_width=20.0))

    three_d = fl.ThreeDeePanel(title="hexapod", config=fl.ThreeDeeConfig(
        follow_tf=BASE_FRAME, fixed_frame=ODOM_FRAME, follow_mode="follow-position",
        layers={
            "grid": fl.BaseRendererGridLayerSettings(layer_id="foxglove.Grid", frame_id=ODOM_FRAME, size=4.0,
                                                     divisions=40),
            "urdf": fl.BaseRendererUrdfLayerSettings(label="hexapod (URDF asset)", source_type="url", url=URDF_PACKAGE_URL,
                                                     control_mode="transforms", display_mode="visual"),
        },
        topics={
            "/odom": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#3b82f6"),
            "/sim/body": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#22c55e"),
            "/hexapod/body_pose": fl.BaseRendererPoseTopicSettings(visible=True, type="axis"),
        },
    ))
    teleop = fl.TeleopPanel(title="drive (Twist on /cmd_vel)", config=fl.TeleopConfig(
        topic="/cmd_vel", publish_rate=10.0,
        up_button=fl.TeleopButton(field="linear-x", value=TELEOP_SPEED),
        down_button=fl.TeleopButton(field="linear-x", value=-TELEOP_SPEED),
        left_button=fl.TeleopButton(field="angular-z", value=TELEOP_YAW_RATE),
        right_button=fl.TeleopButton(field="angular-z", value=-TELEOP_YAW_RATE),
        stop_button=fl.TeleopButton(field="linear-x", value=0.0),
        auto_send_stop_on_release=True))
    states = fl.StateTransitionsPanel(title="state", config=fl.StateTransitionsConfig(paths=[
        fl.StateTransitionsSeries(value="/hexapod/state.state", label="state"),
        fl.StateTransitionsSeries(value="/hexapod/state.driver", label="driver"),
        *(fl.StateTransitionsSeries(value=f"/hexapod/legs.legs[{i}].swing", label=f"leg {i + 1} swing")
          for i in range(6)),
    ]))
    speed = plot("speed: commanded vs executed", [("/hexapod/command.forward", "commanded"),
                                                  ("/hexapod/executed.forward", "executed")], "mm/s")
    yaw = plot("yaw rate: commanded vs executed", [("/hexapod/command.yaw_rate", "commanded"),
                                                   ("/hexapod/executed.yaw_rate", "executed")], "rad/s")
    margin = plot("stability margin", [("/hexapod/state.stability_margin", "margin")], "mm")
    body = plot("body pose vs IMU (REP 103: roll + right down, pitch + nose down)",
                [("/hexapod/state.pose.roll", "pose roll"), ("/hexapod/state.pose.pitch", "pose pitch"),
                 ("/hexapod/state.imu.roll", "IMU roll"), ("/hexapod/state.imu.pitch", "IMU pitch"),
                 ("/hexapod/state.levelling.roll", "levelling roll"),
                 ("/hexapod/state.levelling.pitch", "levelling pitch"),
                 ("/hexapod/state.pose_scale", "pose scale")], "rad")
    battery = plot("battery", [("/hexapod/power.battery.average", "average"), ("/hexapod/power.battery.volts", "V"),
                               ("/hexapod/power.battery.amps", "A")], "V, A")
    logs = fl.LogPanel(title="log", config=fl.LogConfig(topic_to_render="/log"))
    raw = fl.RawMessagesPanel(title="state (raw)", config=fl.RawMessagesConfig(topic_path="/hexapod/state"))

    def row(*items, proportions=None):
        proportions = proportions or [1] * len(items)
        return fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=p, content=c)
                                                          for p, c in zip(proportions, items, strict=True)])

    def column(*items, proportions=None):
        proportions = proportions or [1] * len(items)
        return fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=p, content=c)
                                                             for p, c in zip(proportions, items, strict=True)])

    layout = fl.Layout(content=row(
        column(three_d, row(teleop, raw), proportions=[3, 1]),
        column(speed, yaw, margin, body, battery, states, logs),
        proportions=[3, 2]))
    return json.dumps(json.loads(layout.to_json()), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    print(build_layout(), end="")
