"""What the bridge needs from a robot: the adapter interface, its state snapshot and its errors.

Two adapters implement it: `FrankyRobot` (the real arm, through franky) and `FakeRobot` (a
pure-Python kinematic stand-in for testing the bridge without an arm). The servicer only ever
talks to this interface, so both serve exactly the same gRPC surface.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Protocol, Sequence, Tuple

# The Franka Panda's usual "ready" joint pose, radians (the bridge's default home pose; the
# same as beed's `PANDA_READY_Q`).
PANDA_READY_Q: Tuple[float, ...] = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)


class Mode(enum.IntEnum):
    """The robot's mode, numbered like `beed.panda.v1.RobotMode`."""

    UNSPECIFIED = 0
    IDLE = 1
    MOVE = 2
    REFLEX = 3
    USER_STOPPED = 4
    OTHER = 5


# Modes in which the arm accepts motion commands.
READY_MODES = (Mode.IDLE, Mode.MOVE)


class RobotError(Exception):
    """A command the robot layer refused or that failed; the message says why."""


@dataclass(frozen=True)
class RobotSnapshot:
    """The robot's state at one instant."""

    # End-effector position in the base frame, metres.
    x: float
    y: float
    z: float
    # Rotation about the base z axis relative to the home orientation, radians.
    yaw: float
    # Joint positions and velocities (7 each), rad and rad/s.
    q: Tuple[float, ...]
    dq: Tuple[float, ...]
    # Estimated external wrench on the end effector, base frame (fx fy fz tx ty tz).
    f_ext: Tuple[float, ...]
    # Finger opening, metres (NaN when unknown).
    gripper_width: float
    mode: Mode
    # Active errors, libfranka's names (e.g. "cartesian_reflex").
    errors: Tuple[str, ...] = field(default_factory=tuple)
    # The bridge's monotonic clock when the state was read, nanoseconds.
    stamp_ns: int = 0


class RobotAdapter(Protocol):
    """The thin robot layer the servicer drives. All methods are called from several threads."""

    # "panda", "fr3" or "fake" (HealthReply.robot_model).
    model: str
    # Free text for HealthReply.bridge, e.g. "franky 2.0.0" or "fake robot".
    description: str
    # The joint pose Reset uses when the request names none.
    home_q: Tuple[float, ...]

    def state(self) -> RobotSnapshot:
        """The current state (cheap; called at 10–20 Hz and by every RPC)."""

    def send_velocity(self, v_xyz: Sequence[float], w_yaw: float, duration_s: float) -> None:
        """Move the end effector at this base-frame twist for `duration_s`, then stop by itself.

        Returns at once; a new command preempts the previous one. Raises RobotError when the
        robot refuses (reflex, user stop, another mode).
        """

    def stop(self) -> None:
        """Stop any motion now (decelerating within the robot's limits). Never raises."""

    def move_to_joints(self, q: Sequence[float], timeout_s: float) -> None:
        """Stop, then move to the joint pose `q` and wait until it is reached (RobotError if not)."""

    def recover(self) -> bool:
        """Clear reflex errors (never a user stop). True when the robot is ready again."""

    def set_gripper(self, closed: bool) -> bool:
        """Close (grasp) or open the gripper and wait for it. False when it stalled or failed."""

    def close(self) -> None:
        """Stop the arm and release the connection."""


def yaw_of_rotation(r_current: Sequence[Sequence[float]], r_home: Sequence[Sequence[float]]) -> float:
    """Rotation about the base z axis that takes the home orientation to the current one.

    Both arguments are 3×3 rotation matrices (rows) of the end effector in the base frame. The
    relative rotation R = R_current · R_homeᵀ is expressed in the base frame; its yaw is
    atan2(R[1][0], R[0][0]) (exact when the tool only turned about the vertical).
    """
    r00 = sum(r_current[0][k] * r_home[0][k] for k in range(3))
    r10 = sum(r_current[1][k] * r_home[0][k] for k in range(3))
    return math.atan2(r10, r00)
