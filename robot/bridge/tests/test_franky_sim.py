"""The real adapter (FrankyRobot) behind the gRPC server, against franky-sim: a MuJoCo FR3 that
speaks libfranka's network protocol on loopback. Skipped unless franky-control and franky-sim
are installed (they are not in the CI test venv: the 1 kHz loop wants a quiet machine):

    pip install franky-control franky-sim
    python -m pytest robot/bridge/tests/test_franky_sim.py
"""

from __future__ import annotations

import time

import pytest

franky = pytest.importorskip("franky")
franky_sim = pytest.importorskip("franky_sim")
pytest.importorskip("franky_sim.mujoco_simulator")

import grpc  # noqa: E402

from beed_panda_bridge.franky_robot import FrankyRobot  # noqa: E402
from beed_panda_bridge.robot import PANDA_READY_Q  # noqa: E402
from beed_panda_bridge.server import BridgeServer, PandaBridgeServicer, pb2, pb2_grpc  # noqa: E402


@pytest.fixture(scope="module")
def sim_bridge():
    from franky_sim import SimulationServer
    from franky_sim.mujoco_simulator import MujocoSimulator

    with MujocoSimulator() as sim:
        model = sim.add_robot(initial_q=PANDA_READY_Q)
        with SimulationServer(sim) as sim_server:
            sim_server.run_async()
            robot = FrankyRobot(model.hostname, model="fr3", realtime=False)
            servicer = PandaBridgeServicer(robot, watchdog_ms=200, max_linear=0.2, max_yaw=0.5)
            server = BridgeServer(servicer, "127.0.0.1:0")
            server.start()
            with grpc.insecure_channel(server.address) as ch:
                yield robot, servicer, pb2_grpc.PandaBridgeStub(ch)
            server.stop(grace_s=0)
            robot.close()


def test_health_and_state(sim_bridge):
    robot, _, stub = sim_bridge
    h = stub.Health(pb2.HealthRequest(), timeout=5)
    assert h.protocol_version == 1 and h.robot_model == "fr3" and "franky" in h.bridge
    assert h.mode == pb2.ROBOT_MODE_IDLE
    s = stub.GetState(pb2.GetStateRequest(), timeout=5).state
    assert s.q == pytest.approx(PANDA_READY_Q, abs=0.02)
    assert s.ee.yaw == pytest.approx(0.0, abs=0.01)
    assert 0.2 < s.ee.x < 0.4 and 0.3 < s.ee.z < 0.6


def test_steps_move_the_arm_and_the_watchdog_stops_it(sim_bridge):
    robot, servicer, stub = sim_bridge
    stub.Reset(pb2.ResetRequest(), timeout=30)
    s0 = stub.GetState(pb2.GetStateRequest(), timeout=5).state
    for seq in range(1, 11):
        r = stub.Step(pb2.StepRequest(seq=seq, vy=0.05, w_yaw=0.2, deadline_ms=200), timeout=5)
        assert r.applied
        time.sleep(0.1)
    trips = stub.Health(pb2.HealthRequest(), timeout=5).watchdog_trips
    t_last = time.monotonic()
    # No more Steps: the watchdog trips 200 ms after the last one and the arm comes to rest.
    while stub.Health(pb2.HealthRequest(), timeout=5).watchdog_trips == trips:
        assert time.monotonic() - t_last < 1.0, "the watchdog never tripped"
        time.sleep(0.01)
    while robot.state().mode.name == "MOVE":
        assert time.monotonic() - t_last < 1.5, "the arm did not stop"
        time.sleep(0.01)
    s1 = stub.GetState(pb2.GetStateRequest(), timeout=5).state
    assert s1.ee.y - s0.ee.y > 0.02
    assert s1.ee.yaw - s0.ee.yaw > 0.1
    assert abs(s1.ee.x - s0.ee.x) < 0.01 and abs(s1.ee.z - s0.ee.z) < 0.01


def test_gripper_reset_and_recover(sim_bridge):
    robot, servicer, stub = sim_bridge
    stub.Step(pb2.StepRequest(seq=100, gripper_closed=True, deadline_ms=200), timeout=5)
    deadline = time.monotonic() + 10
    while stub.GetState(pb2.GetStateRequest(), timeout=5).state.gripper_width > 0.01:
        assert time.monotonic() < deadline, "the gripper did not close"
        time.sleep(0.05)
    r = stub.Reset(pb2.ResetRequest(randomize_rad=0.05, seed=3), timeout=30)
    assert r.applied
    assert r.state.gripper_width > 0.07
    assert all(abs(a - b) < 0.08 for a, b in zip(r.state.q, PANDA_READY_Q))
    rec = stub.Recover(pb2.RecoverRequest(), timeout=10)
    assert rec.recovered, rec.message
