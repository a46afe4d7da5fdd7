"""Network operators: one controller per channel, the wall-clock watchdog, and the local input's precedence."""

from __future__ import annotations

import threading

import pytest

from hexapod.control.state import Request
from hexapod.control.telemetry import TelemetryHub
from hexapod.gait import Command
from hexapod.inputs import NullInput
from hexapod.inputs.remote import PriorityInput, RemoteTeleop
from hexapod.model.body_pose import BodyPose


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class Local:
    """A local source whose command and connection the test sets (stands in for a gamepad)."""

    def __init__(self) -> None:
        self.command = Command.stop()
        self.connected = True
        self.events: list[Request] = []

    def poll(self) -> Command:
        return self.command if self.connected else Command.stop()

    def pop_events(self) -> list[Request]:
        events, self.events = self.events, []
        return events

    def close(self) -> None:
        pass


def test_a_command_times_out_after_half_a_second_of_silence():
    clock = Clock()
    remote = RemoteTeleop("web", clock=clock)
    assert remote.submit("a", Command(80.0))
    clock.t = 0.5
    assert remote.poll() == Command(80.0) and remote.active
    clock.t = 0.5001
    assert remote.poll() == Command.stop() and not remote.active


def test_one_client_controls_and_a_claim_stops_the_robot_until_the_new_controller_speaks():
    clock = Clock()
    remote = RemoteTeleop("web", clock=clock)
    assert remote.submit("a", Command(80.0))
    assert not remote.submit("b", Command(-80.0))
    assert remote.poll() == Command(80.0)
    remote.claim("b")
    assert remote.controller == "b" and remote.poll() == Command.stop()
    assert not remote.submit("a", Command(80.0))
    assert remote.submit("b", Command(40.0)) and remote.poll() == Command(40.0)


def test_release_by_the_controller_stops_but_release_by_a_watcher_does_not():
    remote = RemoteTeleop("web", clock=Clock())
    remote.submit("a", Command(80.0))
    remote.release("b")
    assert remote.poll() == Command(80.0)
    remote.release("a")
    assert remote.poll() == Command.stop() and remote.controller is None


def test_requests_come_only_from_the_controller():
    remote = RemoteTeleop("web", clock=Clock())
    assert remote.request("a", Request.STAND)
    assert not remote.request("b", Request.SIT)
    assert remote.pop_events() == [Request.STAND] and remote.pop_events() == []


def test_the_local_input_wins_when_not_neutral_and_the_latest_live_remote_otherwise():
    clock = Clock()
    local = Local()
    fox, web = RemoteTeleop("foxglove", clock=clock), RemoteTeleop("web", clock=clock)
    inputs = PriorityInput(local, [fox, web])
    assert inputs.poll() == Command.stop() and inputs.driver == "local"
    fox.submit("f", Command(30.0))
    clock.t = 0.1
    web.submit("w", Command(50.0))
    assert inputs.poll() == Command(50.0) and inputs.driver == "web"
    local.command = Command(80.0, 500.0)
    assert inputs.poll() == Command(80.0, 500.0) and inputs.driver == "local"
    local.command = Command.stop()
    clock.t = 0.2
    fox.submit("f", Command(30.0))
    assert inputs.poll() == Command(30.0) and inputs.driver == "foxglove"
    clock.t = 1.0
    assert inputs.poll() == Command.stop()


def test_a_pose_held_on_the_gamepad_stays_while_a_remote_drives():
    clock = Clock()
    local = Local()
    web = RemoteTeleop("web", clock=clock)
    inputs = PriorityInput(local, [web])
    web.submit("w", Command(50.0, 400.0, gait="wave", pose=BodyPose(z=-10.0)))
    local.command = Command.stop(pose=BodyPose(z=25.0, pitch=0.1))  # no motion, a raised and tilted body
    assert inputs.poll() == Command(50.0, 400.0, gait="wave", pose=BodyPose(z=25.0, pitch=0.1))
    assert inputs.driver == "web"
    local.command = Command.stop()  # let go: the remote's own pose again
    assert inputs.poll() == Command(50.0, 400.0, gait="wave", pose=BodyPose(z=-10.0))
    local.connected = False  # a lost gamepad's last pose is not held
    local.command = Command.stop(pose=BodyPose(z=25.0))
    assert inputs.poll().pose == BodyPose(z=-10.0)


def test_a_lost_gamepad_lets_a_remote_drive_and_events_merge_in_order():
    local = Local()
    local.connected = False
    remote = RemoteTeleop("ros", clock=Clock())
    inputs = PriorityInput(local, [remote])
    remote.submit("r", Command(20.0))
    assert inputs.poll() == Command(20.0) and inputs.driver == "ros"
    local.events = [Request.SIT]
    remote.request("r", Request.STAND)
    assert inputs.pop_events() == [Request.SIT, Request.STAND]


def test_priority_over_a_null_input_and_a_bad_timeout():
    inputs = PriorityInput(NullInput(), [RemoteTeleop("web", clock=Clock())])
    inputs.remotes[0].submit("w", Command.spin(0.3))
    assert inputs.poll() == Command.spin(0.3)
    with pytest.raises(ValueError, match="web"):
        RemoteTeleop("web", timeout=float("nan"))


def test_the_hub_hands_the_newest_sample_to_a_waiting_reader_and_skips_what_it_missed():
    hub = TelemetryHub()
    assert hub.latest() is None and hub.wait_newer(-1, timeout=0.01) is None
    got = []
    reader = threading.Thread(target=lambda: got.append(hub.wait_newer(-1, timeout=5.0)))
    reader.start()
    hub.publish("report-0", 0.0, driver="local")
    reader.join(5.0)
    assert got[0].tick == 0 and got[0].report == "report-0" and got[0].extra == {"driver": "local"}
    for k in range(1, 5):
        hub.publish(f"report-{k}", k * 0.02)
    newest = hub.wait_newer(0, timeout=0.01)
    assert newest.tick == 4 and newest.t == pytest.approx(0.08)
    hub.close()
    assert hub.closed and hub.wait_newer(4, timeout=5.0) is None


def test_a_subscription_gets_every_sample_in_order_and_drops_the_oldest_when_behind():
    hub = TelemetryHub()
    sub = hub.subscribe(maxlen=3)
    assert sub.drain(0.0) == []
    for k in range(2):
        hub.publish(f"r{k}", k * 0.02)
    assert [s.report for s in sub.drain(0.1)] == ["r0", "r1"]
    for k in range(2, 7):
        hub.publish(f"r{k}", k * 0.02)
    assert [s.tick for s in sub.drain(0.1)] == [4, 5, 6] and sub.dropped == 2
    got = []
    reader = threading.Thread(target=lambda: got.extend(sub.drain(5.0)))
    reader.start()
    hub.publish("late", 1.0)
    reader.join(5.0)
    assert [s.report for s in got] == ["late"]
    sub.close()
    hub.publish("after", 2.0)
    assert sub.drain(0.0) == []
    threading.Timer(0.05, hub.close).start()
    assert hub.subscribe().drain(5.0) == []  # a close wakes a waiting reader
    with pytest.raises(ValueError, match="at least one"):
        hub.subscribe(0)


def test_a_silent_controller_is_replaced_by_the_next_sender_but_a_live_one_is_not():
    clock = Clock()
    remote = RemoteTeleop("foxglove", clock=clock)
    assert remote.submit("a", Command(80.0))
    clock.t = 0.4
    assert not remote.submit("b", Command(-50.0))  # a is live: one publisher at a time
    clock.t = 0.9
    assert remote.submit("b", Command(-50.0)) and remote.controller == "b"  # a has been silent 0.9 s
    assert remote.poll() == Command(-50.0)
    assert not remote.submit("a", Command(80.0))
    remote.claim("c")  # a claim counts as activity: c holds the channel for a timeout before it speaks
    clock.t = 1.3
    assert not remote.submit("b", Command(-50.0)) and remote.poll() == Command.stop()
    clock.t = 1.5
    assert remote.request("b", Request.SIT) and remote.controller == "b"
