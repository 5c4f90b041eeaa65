"""The bridge's gRPC surface, served in-process with the FakeRobot and driven with the generated
stubs, plus one run of the real command line as a subprocess."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import grpc
import pytest

from beed_panda_bridge import fake_robot, server
from beed_panda_bridge.fake_robot import FakeRobot
from beed_panda_bridge.robot import PANDA_READY_Q
from beed_panda_bridge.camera import SyntheticCamera
from beed_panda_bridge.server import BridgeServer, PandaBridgeServicer, pb2, pb2_grpc

PKG_ROOT = Path(__file__).resolve().parent.parent
WATCHDOG_MS = 200
MAX_LINEAR = 0.2
MAX_YAW = 0.5


def wait_for(cond, timeout=2.0, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.005)
    raise AssertionError(f"timed out waiting for {what}")


class Bridge:
    """One in-process server with its fake robot and a client stub."""

    def __init__(self, **kwargs):
        self.robot = FakeRobot()
        camera = SyntheticCamera(self.robot.state)
        opts = dict(watchdog_ms=WATCHDOG_MS, max_linear=MAX_LINEAR, max_yaw=MAX_YAW, camera=camera)
        opts.update(kwargs)
        self.servicer = PandaBridgeServicer(self.robot, **opts)
        self.server = BridgeServer(self.servicer, "127.0.0.1:0")
        self.server.start()
        self.channel = grpc.insecure_channel(self.server.address)
        self.stub = pb2_grpc.PandaBridgeStub(self.channel)
        self.seq = 0

    def step(self, vx=0.0, vy=0.0, vz=0.0, w_yaw=0.0, gripper_closed=False, deadline_ms=WATCHDOG_MS, seq=None, **kw):
        if seq is None:
            self.seq += 1
            seq = self.seq
        req = pb2.StepRequest(
            seq=seq, vx=vx, vy=vy, vz=vz, w_yaw=w_yaw, gripper_closed=gripper_closed, deadline_ms=deadline_ms, **kw
        )
        return self.stub.Step(req, timeout=2.0)

    def state(self, want_image=False):
        return self.stub.GetState(pb2.GetStateRequest(want_image=want_image), timeout=2.0)

    def health(self):
        return self.stub.Health(pb2.HealthRequest(), timeout=2.0)

    def close(self):
        self.channel.close()
        self.server.stop(grace_s=0)


@pytest.fixture
def bridge():
    b = Bridge()
    yield b
    b.close()


def test_health(bridge):
    h = bridge.health()
    assert h.protocol_version == 1
    assert h.bridge.startswith("beed-panda-bridge ")
    assert h.robot_model == "fake"
    assert h.camera is True
    assert h.watchdog_ms == WATCHDOG_MS
    assert h.sim_time is False
    assert h.mode == pb2.ROBOT_MODE_IDLE
    assert h.watchdog_trips == 0
    assert h.commands_applied == 0


def test_get_state_and_frames_follow_the_arm(bridge):
    r = bridge.state(want_image=True)
    s = r.state
    assert len(s.q) == 7 and len(s.dq) == 7 and len(s.f_ext) == 6
    assert s.q == pytest.approx(PANDA_READY_Q)
    assert (s.ee.x, s.ee.y, s.ee.z, s.ee.yaw) == pytest.approx(fake_robot.HOME_POSE + (0.0,))
    assert s.gripper_width == pytest.approx(0.08)
    assert s.mode == pb2.ROBOT_MODE_IDLE and list(s.errors) == []
    assert r.HasField("image")
    img = r.image
    assert len(img.rgb) == img.width * img.height * 3 and img.width > 0
    assert bridge.state().HasField("image") is False  # only when asked for
    bridge.step(vy=0.2, deadline_ms=150)
    time.sleep(0.2)
    r2 = bridge.state(want_image=True)
    assert r2.image.frame_seq > img.frame_seq
    assert r2.image.stamp_ns > img.stamp_ns
    assert r2.image.rgb != img.rgb  # the arm moved, so did the picture
    assert r2.state.stamp_ns > s.stamp_ns


def test_step_moves_in_the_commanded_direction(bridge):
    home = bridge.state().state.ee
    r = bridge.step(vx=0.1, deadline_ms=100)
    assert r.applied and not r.duplicate
    # The reply carries the state at receipt: nothing has moved yet.
    assert r.state.ee.x == pytest.approx(home.x, abs=1e-3)
    assert r.state.last_seq == 1
    time.sleep(0.05)
    mid = bridge.state().state
    assert mid.mode == pb2.ROBOT_MODE_MOVE
    assert any(abs(v) > 0 for v in mid.dq)
    time.sleep(0.15)
    s = bridge.state().state
    assert s.mode == pb2.ROBOT_MODE_IDLE  # the command's 100 ms ran out
    assert s.ee.x - home.x == pytest.approx(0.1 * 0.1, abs=2e-3)
    assert s.ee.y == pytest.approx(home.y) and s.ee.z == pytest.approx(home.z)
    assert s.q != pytest.approx(PANDA_READY_Q)

    bridge.step(vz=-0.1, w_yaw=-0.4, deadline_ms=100)
    time.sleep(0.15)
    s2 = bridge.state().state
    assert s2.ee.z - s.ee.z == pytest.approx(-0.01, abs=2e-3)
    assert s2.ee.yaw == pytest.approx(-0.04, abs=8e-3)
    assert s2.ee.x == pytest.approx(s.ee.x)
    assert bridge.health().commands_applied == 2


def test_duplicate_seq_is_not_applied_twice(bridge):
    first = bridge.step(vx=0.05, seq=7)
    assert first.applied and not first.duplicate
    again = bridge.step(vx=0.05, seq=7)
    assert again.duplicate and again.applied
    assert bridge.robot.velocity_calls == 1
    assert bridge.health().commands_applied == 1
    nxt = bridge.step(vx=0.05, seq=8)
    assert nxt.applied and not nxt.duplicate and nxt.state.last_seq == 8
    assert bridge.health().commands_applied == 2
    assert bridge.robot.velocity_calls == 2


def test_seq_zero_and_non_finite_commands_are_rejected(bridge):
    with pytest.raises(grpc.RpcError) as e:
        bridge.step(vx=0.1, seq=0)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    with pytest.raises(grpc.RpcError) as e:
        bridge.step(vx=math.nan)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert bridge.robot.velocity_calls == 0


def test_a_restarted_client_counting_from_one_is_served(bridge, monkeypatch):
    monkeypatch.setattr(server, "DUPLICATE_WINDOW_S", 0.05)
    for seq in (1, 2, 3):
        assert bridge.step(seq=seq).applied
    time.sleep(0.1)
    r = bridge.step(vx=0.01, seq=1)
    assert r.applied and not r.duplicate
    assert r.state.last_seq == 1
    assert bridge.step(seq=1).duplicate


def test_watchdog_stops_the_arm_when_steps_stop(bridge):
    # The fake no longer ends commands by itself: only the bridge's watchdog can stop it.
    bridge.robot.honor_duration = False
    x0 = bridge.state().state.ee.x
    bridge.step(vx=0.1, deadline_ms=100)
    time.sleep(0.3)
    h = bridge.health()
    assert h.watchdog_trips == 1
    assert h.mode == pb2.ROBOT_MODE_IDLE
    assert bridge.robot.stop_calls >= 1
    x1 = bridge.state().state.ee.x
    # Stopped about 100 ms after the Step (the watchdog looks every 5 ms).
    assert x1 - x0 == pytest.approx(0.1 * 0.1, abs=5e-3)
    time.sleep(0.05)
    assert bridge.state().state.ee.x == pytest.approx(x1)


def test_watchdog_caps_a_long_deadline_and_steady_steps_never_trip(bridge):
    bridge.robot.honor_duration = False
    # Steps at 20 Hz keep the arm going without a trip.
    for _ in range(8):
        assert bridge.step(vy=0.05, deadline_ms=150).applied
        time.sleep(0.05)
    assert bridge.health().watchdog_trips == 0
    # A deadline longer than the watchdog gets the watchdog's window.
    bridge.step(vy=0.05, deadline_ms=5000)
    assert bridge.robot.last_velocity[4] == pytest.approx(WATCHDOG_MS / 1000.0)
    t0 = time.monotonic()
    wait_for(lambda: bridge.health().watchdog_trips == 1, timeout=1.0, what="a watchdog trip")
    assert time.monotonic() - t0 < 0.4
    # Stop at the end of an episode: no trip.
    bridge.step(vy=0.05, deadline_ms=100)
    stopped = bridge.stub.Stop(pb2.StopRequest(), timeout=2.0)
    assert stopped.state.mode == pb2.ROBOT_MODE_IDLE
    time.sleep(0.2)
    assert bridge.health().watchdog_trips == 1


def test_gripper_is_commanded_only_on_change_and_retried_after_a_stall(bridge):
    calls = bridge.robot.gripper_calls
    bridge.step(gripper_closed=False)
    wait_for(lambda: calls == [False], what="the first gripper command")
    for _ in range(3):
        bridge.step(gripper_closed=False)
    time.sleep(0.05)
    assert calls == [False]

    bridge.step(gripper_closed=True)
    wait_for(lambda: calls == [False, True], what="close")
    wait_for(lambda: bridge.state().state.gripper_width < 0.01, what="the fingers to close")
    for _ in range(3):
        bridge.step(gripper_closed=True)
    time.sleep(0.05)
    assert calls == [False, True]

    # A stalled open is retried by the next Step, and only reported while it fails.
    bridge.robot.stall_gripper = True
    bridge.step(gripper_closed=False)
    wait_for(lambda: len(calls) == 3, what="the stalled open")
    wait_for(lambda: "gripper_stalled" in bridge.state().state.errors, what="gripper_stalled")
    r = bridge.step(gripper_closed=False)
    assert r.applied  # a stalled gripper does not stop the arm
    wait_for(lambda: len(calls) == 4, what="the retry")
    bridge.robot.stall_gripper = False
    wait_for(lambda: bridge.servicer._gripper_inflight is None, what="the retry to finish")
    bridge.step(gripper_closed=False)
    wait_for(lambda: len(calls) == 5, what="the successful retry")
    wait_for(lambda: "gripper_stalled" not in bridge.state().state.errors, what="the stall to clear")
    assert bridge.state().state.gripper_width == pytest.approx(0.08)
    bridge.step(gripper_closed=False)
    time.sleep(0.05)
    assert calls == [False, True, False, False, False]


def test_reflex_refuses_steps_until_recover(bridge):
    bridge.step(vx=0.05)
    bridge.robot.trigger_reflex("cartesian_reflex")
    s = bridge.state().state
    assert s.mode == pb2.ROBOT_MODE_REFLEX
    assert list(s.errors) == ["cartesian_reflex"]
    refused = bridge.step(vx=0.05, seq=2)
    assert not refused.applied and not refused.duplicate
    assert refused.state.mode == pb2.ROBOT_MODE_REFLEX
    assert bridge.health().commands_applied == 1
    rr = bridge.stub.Reset(pb2.ResetRequest(), timeout=5.0)
    assert not rr.applied  # no Reset in a reflex either
    rec = bridge.stub.Recover(pb2.RecoverRequest(), timeout=2.0)
    assert rec.recovered and rec.message == ""
    assert rec.state.mode == pb2.ROBOT_MODE_IDLE and list(rec.state.errors) == []
    # The refused seq was never applied, so its retry goes through.
    again = bridge.step(vx=0.05, seq=2)
    assert again.applied and not again.duplicate
    assert bridge.health().commands_applied == 2


def test_user_stop_is_never_cleared_by_recover(bridge):
    bridge.robot.engage_user_stop()
    assert bridge.health().mode == pb2.ROBOT_MODE_USER_STOPPED
    assert not bridge.step(vx=0.05).applied
    rec = bridge.stub.Recover(pb2.RecoverRequest(), timeout=2.0)
    assert not rec.recovered
    assert "user stop" in rec.message and "person" in rec.message
    assert rec.state.mode == pb2.ROBOT_MODE_USER_STOPPED
    assert not bridge.step(vx=0.05).applied
    bridge.robot.release_user_stop()
    rec = bridge.stub.Recover(pb2.RecoverRequest(), timeout=2.0)
    assert rec.recovered
    assert bridge.step(vx=0.05).applied


def test_velocity_caps_are_enforced(bridge):
    bridge.step(vx=1.0, vy=-1.0, vz=0.0, w_yaw=2.0, deadline_ms=50)
    vx, vy, vz, w, _ = bridge.robot.last_velocity
    assert math.hypot(vx, vy, vz) == pytest.approx(MAX_LINEAR)
    assert vx == pytest.approx(-vy) and vx > 0  # direction kept
    assert w == pytest.approx(MAX_YAW)
    bridge.step(vz=-0.1, w_yaw=-3.0, deadline_ms=50)
    vx, vy, vz, w, _ = bridge.robot.last_velocity
    assert (vx, vy, vz) == pytest.approx((0.0, 0.0, -0.1))  # under the cap: untouched
    assert w == pytest.approx(-MAX_YAW)
    assert bridge.servicer.clipped_commands == 2


def test_reset_goes_home_opens_the_gripper_and_randomizes_by_seed(bridge):
    bridge.step(vx=0.2, vy=0.1, gripper_closed=True, deadline_ms=100)
    wait_for(lambda: bridge.robot.gripper_calls == [True], what="close")
    time.sleep(0.12)
    r = bridge.stub.Reset(pb2.ResetRequest(want_image=True), timeout=5.0)
    assert r.applied
    assert r.HasField("image")
    assert r.state.q == pytest.approx(PANDA_READY_Q)
    assert (r.state.ee.x, r.state.ee.y, r.state.ee.z) == pytest.approx(fake_robot.HOME_POSE)
    assert bridge.robot.gripper_calls[-1] is False
    assert r.state.gripper_width == pytest.approx(0.08)
    # The gripper counts as open now: an open Step commands nothing.
    n = len(bridge.robot.gripper_calls)
    bridge.step(gripper_closed=False)
    time.sleep(0.05)
    assert len(bridge.robot.gripper_calls) == n

    a = bridge.stub.Reset(pb2.ResetRequest(randomize_rad=0.1, seed=7), timeout=5.0).state.q
    b = bridge.stub.Reset(pb2.ResetRequest(randomize_rad=0.1, seed=7), timeout=5.0).state.q
    c = bridge.stub.Reset(pb2.ResetRequest(randomize_rad=0.1, seed=8), timeout=5.0).state.q
    assert list(a) == pytest.approx(list(b))
    assert list(a) != pytest.approx(list(c))
    assert all(abs(qa - qh) <= 0.1 + 1e-9 for qa, qh in zip(a, PANDA_READY_Q))
    target = [0.1, -0.6, 0.0, -2.2, 0.0, 1.6, 0.7]
    assert bridge.stub.Reset(pb2.ResetRequest(q=target), timeout=5.0).state.q == pytest.approx(target)
    with pytest.raises(grpc.RpcError) as e:
        bridge.stub.Reset(pb2.ResetRequest(q=[0.0] * 6), timeout=5.0)
    assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT


def test_the_fake_arm_has_a_floor():
    robot = FakeRobot()
    robot.send_velocity((0.0, 0.0, -0.2), 0.0, 10.0)
    robot._t -= 3.0  # pretend 3 s went by: 0.6 m down from 0.487 m
    s = robot.state()
    assert s.mode.name == "REFLEX" and s.errors == ("cartesian_reflex",)
    assert s.z == pytest.approx(0.0)
    assert robot.recover() and robot.state().mode.name == "IDLE"


def test_command_line_serves_and_exits_cleanly_on_sigterm():
    env = dict(os.environ, PYTHONPATH=str(PKG_ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "beed_panda_bridge", "--fake-robot", "--listen", "127.0.0.1:0"],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        env=env,
        text=True,
    )
    try:
        address = None
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            m = re.fullmatch(r"listening on (127\.0\.0\.1:\d+)\n", line)
            if m:
                address = m.group(1)
                break
        assert address, "the server never said where it listens"
        with grpc.insecure_channel(address) as ch:
            stub = pb2_grpc.PandaBridgeStub(ch)
            assert stub.Health(pb2.HealthRequest(), timeout=5.0).robot_model == "fake"
            assert stub.Step(pb2.StepRequest(seq=1, vx=0.05, deadline_ms=5000), timeout=5.0).applied
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10.0) == 0
        rest = proc.stderr.read()
        assert "stopped" in rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
