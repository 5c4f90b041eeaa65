"""Command line: `python -m beed_panda_bridge` (or the `beed-panda-bridge` script)."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from typing import List, Optional

from . import PROTOCOL_VERSION, __version__
from .robot import PANDA_READY_Q

log = logging.getLogger("beed_panda_bridge")

DESCRIPTION = f"""\
The beed <-> Franka Panda bridge (protocol beed.panda.v{PROTOCOL_VERSION}). Serves the
PandaBridge gRPC service of robot/proto/panda.proto on --listen and drives the arm through
franky (pip package franky-control). Run it on the robot's real-time PC, with FCI enabled in
Desk and the brakes open. With --fake-robot it serves a kinematic stand-in instead, for testing
the bridge without an arm.
"""

EPILOG = """\
safety: every Step is valid for min(its deadline_ms, --watchdog-ms); the velocity command
itself ends then, and the watchdog stops the arm and counts a trip when no new Step came.
Commands above --max-linear / --max-yaw are clipped (and logged). SIGTERM or Ctrl-C stops
the arm and exits.

examples:
  python -m beed_panda_bridge --robot-ip 172.16.0.2 --listen 0.0.0.0:50051
  python -m beed_panda_bridge --robot-ip 172.16.0.2 --camera 0
  python -m beed_panda_bridge --fake-robot --listen 127.0.0.1:50051
"""


def _joint_pose(text: str) -> List[float]:
    q = [float(v) for v in text.replace(",", " ").split()]
    if len(q) != 7:
        raise argparse.ArgumentTypeError(f"expected 7 joint angles, got {len(q)}")
    return q


def _camera(text: str):
    return int(text) if text.isdigit() else text


def _positive(kind):
    def parse(text: str):
        v = kind(text)
        if v <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return v

    return parse


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m beed_panda_bridge",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"beed-panda-bridge {__version__}")
    robot = p.add_argument_group("robot")
    robot.add_argument("--robot-ip", metavar="IP", help="the arm's FCI address (e.g. 172.16.0.2); required unless --fake-robot")
    robot.add_argument(
        "--fake-robot",
        action="store_true",
        help="serve a kinematic stand-in instead of an arm (for testing the bridge without an arm); "
        "without --camera it also serves a synthetic camera frame that follows the arm",
    )
    robot.add_argument("--robot-model", choices=["panda", "fr3"], default="panda", help="reported in Health (default: panda)")
    robot.add_argument(
        "--home-q",
        type=_joint_pose,
        default=list(PANDA_READY_Q),
        metavar="Q",
        help="home joint pose for Reset without q, 7 radians, comma- or space-separated "
        "(default: the Panda ready pose %s)" % ",".join(str(v) for v in PANDA_READY_Q),
    )
    robot.add_argument(
        "--dynamics-factor",
        type=_positive(float),
        default=0.1,
        metavar="F",
        help="franky relative_dynamics_factor (0-1] for velocity, acceleration and jerk: how hard "
        "the arm ramps velocity commands and how fast Reset moves (default: 0.1)",
    )
    robot.add_argument(
        "--no-realtime",
        action="store_true",
        help="let libfranka run without a real-time kernel (RealtimeConfig.Ignore); only for bench tests, "
        "expect communication_constraints_violation reflexes",
    )
    robot.add_argument("--no-gripper", action="store_true", help="the arm has no Franka Hand: gripper commands succeed without effect")
    robot.add_argument("--gripper-speed", type=_positive(float), default=0.05, metavar="M_S", help="finger speed, m/s (default: 0.05)")
    robot.add_argument("--gripper-force", type=_positive(float), default=20.0, metavar="N", help="grasp force, newtons (default: 20)")
    robot.add_argument(
        "--gripper-timeout",
        type=_positive(float),
        default=3.0,
        metavar="S",
        help="a gripper command taking longer counts as stalled and is retried by the next Step (default: 3)",
    )
    safety = p.add_argument_group("safety")
    safety.add_argument(
        "--watchdog-ms",
        type=_positive(int),
        default=200,
        metavar="MS",
        help="stop the arm when no Step arrives within min(deadline_ms, this) (default: 200)",
    )
    safety.add_argument(
        "--max-linear",
        type=_positive(float),
        default=0.2,
        metavar="M_S",
        help="hard cap on the commanded linear speed (norm), m/s; above it commands are clipped (default: 0.2)",
    )
    safety.add_argument(
        "--max-yaw",
        type=_positive(float),
        default=0.5,
        metavar="RAD_S",
        help="hard cap on the commanded yaw rate, rad/s (default: 0.5)",
    )
    safety.add_argument(
        "--reset-timeout",
        type=_positive(float),
        default=60.0,
        metavar="S",
        help="a Reset joint motion not done by then is stopped and reported failed (default: 60)",
    )
    net = p.add_argument_group("server")
    net.add_argument(
        "--listen",
        default="0.0.0.0:50051",
        metavar="HOST:PORT",
        help="address to serve on (port 0 picks a free one; default: 0.0.0.0:50051)",
    )
    cam = p.add_argument_group("camera")
    cam.add_argument(
        "--camera",
        type=_camera,
        metavar="N",
        help="serve frames of this OpenCV camera (index or /dev/videoN) in StateReply.image (needs opencv-python-headless)",
    )
    cam.add_argument("--camera-width", type=_positive(int), default=640, metavar="PX", help="capture width asked of the camera (default: 640)")
    cam.add_argument("--camera-height", type=_positive(int), default=480, metavar="PX", help="capture height asked of the camera (default: 480)")
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="default: INFO")
    return p


def main(argv: Optional[List[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=getattr(logging, args.log_level),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if not args.fake_robot and not args.robot_ip:
        print("error: --robot-ip is required (or --fake-robot to test without an arm)", file=sys.stderr)
        return 2

    # Imported here so that --help works without grpc installed.
    from .robot import RobotError
    from .server import BridgeServer, PandaBridgeServicer

    stop_requested = threading.Event()

    def on_signal(signum, _frame):
        log.info("%s: stopping the arm and exiting", signal.Signals(signum).name)
        stop_requested.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    camera = None
    try:
        if args.fake_robot:
            from .fake_robot import FakeRobot

            robot = FakeRobot(home_q=args.home_q)
            log.info("serving the fake robot (no arm)")
        else:
            from .franky_robot import FrankyRobot

            robot = FrankyRobot(
                args.robot_ip,
                model=args.robot_model,
                home_q=args.home_q,
                dynamics_factor=min(1.0, args.dynamics_factor),
                realtime=not args.no_realtime,
                gripper=not args.no_gripper,
                gripper_speed=args.gripper_speed,
                gripper_force=args.gripper_force,
                gripper_timeout_s=args.gripper_timeout,
            )
        if args.camera is not None:
            from .camera import OpenCVCamera

            camera = OpenCVCamera(args.camera, args.camera_width, args.camera_height)
            log.info("camera %r open", args.camera)
        elif args.fake_robot:
            from .camera import SyntheticCamera

            camera = SyntheticCamera(robot.state)
    except (RobotError, RuntimeError) as e:
        log.error("%s", e)
        return 1
    except Exception as e:  # noqa: BLE001 (franky's connection errors)
        log.error("cannot connect to the robot: %s", e)
        return 1

    servicer = PandaBridgeServicer(
        robot,
        watchdog_ms=args.watchdog_ms,
        max_linear=args.max_linear,
        max_yaw=args.max_yaw,
        camera=camera,
        reset_timeout_s=args.reset_timeout,
    )
    try:
        server = BridgeServer(servicer, args.listen)
    except OSError as e:
        log.error("%s", e)
        servicer.close()
        robot.close()
        return 1
    server.start()
    log.info(
        "watchdog %d ms, caps %.3f m/s and %.3f rad/s, robot %s (%s), camera %s",
        args.watchdog_ms,
        args.max_linear,
        args.max_yaw,
        robot.model,
        robot.description,
        "yes" if camera is not None else "no",
    )
    # The line a supervisor (or a test) waits for.
    print(f"listening on {server.address}", file=sys.stderr, flush=True)
    try:
        while not stop_requested.wait(0.5):
            pass
    finally:
        server.stop(grace_s=0.5)
        try:
            robot.close()
        finally:
            if camera is not None:
                camera.close()
        log.info("stopped")
    return 0
