"""A franky stand-in for testing the bridge without an arm (`--fake-robot`).

`FakeRobot` is a pure-Python kinematic model with the same adapter interface as `FrankyRobot`:
it integrates the commanded end-effector twist over wall-clock time (no dynamics, no
acceleration limits), stops by itself when a command's duration runs out, and has switches for
the faults the bridge must handle: `trigger_reflex()`, `engage_user_stop()` /
`release_user_stop()`, and `stall_gripper`. It also counts what it was asked to do
(`gripper_calls`, `stop_calls`, `velocity_calls`) so tests can check the servicer's behaviour.

The joint positions it reports are a fixed linear map of the end-effector displacement from the
home pose, not a real inverse kinematics: plausible numbers that move when the arm moves.
"""

from __future__ import annotations

import math
import threading
import time
from typing import List, Optional, Sequence, Tuple

from .robot import PANDA_READY_Q, Mode, RobotError, RobotSnapshot

# The end-effector pose at PANDA_READY_Q with the Franka Hand (base frame, metres).
HOME_POSE = (0.307, 0.0, 0.487)
GRIPPER_OPEN_WIDTH = 0.08

# How the (fake) joints follow the end effector: column j is dq per unit of
# (dx, dy, dz, dyaw). The columns are orthogonal, so a joint pose maps back to a pose by
# projection (used by Reset with a target or randomized q).
_JOINT_MAP = (
    # dx   dy            dz    dyaw
    (0.0, 1.0 / 0.307, 0.0, 0.0),
    (2.0, 0.0, -2.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
    (2.0, 0.0, 2.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, -1.0),
)
_COL_NORM2 = tuple(sum(row[j] ** 2 for row in _JOINT_MAP) for j in range(4))

# Reach of the fake arm: leaving this sphere around the base, or going below the table
# (z < 0), is a Cartesian reflex, like a real Panda driven into its limits or the table.
MAX_REACH_M = 0.855


class FakeRobot:
    """Kinematic stand-in for the arm and its gripper. Thread-safe."""

    model = "fake"
    description = "fake robot (kinematic stand-in, no arm)"

    def __init__(
        self,
        home_q: Sequence[float] = PANDA_READY_Q,
        gripper_delay_s: float = 0.0,
        reset_delay_s: float = 0.0,
        clock=time.monotonic,
    ):
        self.home_q: Tuple[float, ...] = tuple(float(v) for v in home_q)
        self.gripper_delay_s = gripper_delay_s
        self.reset_delay_s = reset_delay_s
        self._clock = clock
        self._lock = threading.RLock()
        # Fault switches and test knobs.
        self.stall_gripper = False
        # When False, a velocity command never ends by itself: only `stop()` (the bridge's
        # watchdog) ends it. Lets tests tell the watchdog apart from the command's duration.
        self.honor_duration = True
        # Counters.
        self.gripper_calls: List[bool] = []
        self.stop_calls = 0
        self.velocity_calls = 0
        self.last_velocity: Optional[Tuple[float, float, float, float, float]] = None
        self._reset_pose(self.home_q)
        self._gripper_width = GRIPPER_OPEN_WIDTH
        self._fault: Optional[Mode] = None
        self._errors: Tuple[str, ...] = ()
        self._f_ext = (0.0,) * 6

    # ---- the adapter interface ---------------------------------------------------------------

    def state(self) -> RobotSnapshot:
        with self._lock:
            now = self._clock()
            self._advance(now)
            moving = self._cmd is not None and any(abs(c) > 0 for c in self._cmd)
            if self._fault is not None:
                mode = self._fault
            else:
                mode = Mode.MOVE if moving else Mode.IDLE
            dq = self._joint_velocity() if moving else (0.0,) * 7
            return RobotSnapshot(
                x=self._p[0],
                y=self._p[1],
                z=self._p[2],
                yaw=self._yaw,
                q=tuple(self._q),
                dq=dq,
                f_ext=self._f_ext,
                gripper_width=self._gripper_width,
                mode=mode,
                errors=self._errors,
                stamp_ns=time.monotonic_ns(),
            )

    def send_velocity(self, v_xyz: Sequence[float], w_yaw: float, duration_s: float) -> None:
        with self._lock:
            now = self._clock()
            self._advance(now)
            self._refuse_if_faulted()
            vx, vy, vz = (float(v) for v in v_xyz)
            self._cmd = (vx, vy, vz, float(w_yaw))
            self._cmd_until = now + max(0.0, float(duration_s))
            self.velocity_calls += 1
            self.last_velocity = (vx, vy, vz, float(w_yaw), float(duration_s))

    def stop(self) -> None:
        with self._lock:
            self._advance(self._clock())
            self._cmd = None
            self.stop_calls += 1

    def move_to_joints(self, q: Sequence[float], timeout_s: float = 30.0) -> None:
        with self._lock:
            self._advance(self._clock())
            self._refuse_if_faulted()
            self._cmd = None
        if self.reset_delay_s > 0:
            time.sleep(min(self.reset_delay_s, timeout_s))
        with self._lock:
            self._refuse_if_faulted()
            self._reset_pose(q)

    def recover(self) -> bool:
        with self._lock:
            if self._fault == Mode.USER_STOPPED:
                return False
            self._fault = None
            self._errors = ()
            self._f_ext = (0.0,) * 6
            return True

    def set_gripper(self, closed: bool) -> bool:
        with self._lock:
            self.gripper_calls.append(bool(closed))
            stalled = self.stall_gripper
        if self.gripper_delay_s > 0:
            time.sleep(self.gripper_delay_s)
        if stalled:
            return False
        with self._lock:
            self._gripper_width = 0.0 if closed else GRIPPER_OPEN_WIDTH
        return True

    def close(self) -> None:
        self.stop()

    # ---- fault switches ----------------------------------------------------------------------

    def trigger_reflex(self, error: str = "cartesian_reflex") -> None:
        """Stop the arm as a collision reflex would; `recover()` clears it."""
        with self._lock:
            self._advance(self._clock())
            self._cmd = None
            self._fault = Mode.REFLEX
            self._errors = (error,)

    def engage_user_stop(self) -> None:
        """Press the user stop: the arm stops and refuses everything until it is released."""
        with self._lock:
            self._advance(self._clock())
            self._cmd = None
            self._fault = Mode.USER_STOPPED
            self._errors = ()

    def release_user_stop(self) -> None:
        with self._lock:
            if self._fault == Mode.USER_STOPPED:
                self._fault = None

    # ---- internals ---------------------------------------------------------------------------

    def _refuse_if_faulted(self) -> None:
        if self._fault == Mode.USER_STOPPED:
            raise RobotError("the user stop is engaged")
        if self._fault is not None:
            raise RobotError("reflex: " + ", ".join(self._errors))

    def _reset_pose(self, q: Sequence[float]) -> None:
        """Puts the arm at joint pose q (the pose follows from the joint map)."""
        self._q = [float(v) for v in q]
        dq = [self._q[i] - PANDA_READY_Q[i] for i in range(7)]
        delta = [
            sum(_JOINT_MAP[i][j] * dq[i] for i in range(7)) / _COL_NORM2[j] for j in range(4)
        ]
        self._p = [HOME_POSE[0] + delta[0], HOME_POSE[1] + delta[1], HOME_POSE[2] + delta[2]]
        self._yaw = delta[3]
        self._cmd: Optional[Tuple[float, float, float, float]] = None
        self._cmd_until = 0.0
        self._t = self._clock()

    def _joint_velocity(self) -> Tuple[float, ...]:
        if self._cmd is None:
            return (0.0,) * 7
        return tuple(sum(_JOINT_MAP[i][j] * self._cmd[j] for j in range(4)) for i in range(7))

    def _advance(self, now: float) -> None:
        """Integrates the commanded twist from the last update to `now`."""
        if self._cmd is not None:
            end = self._cmd_until if self.honor_duration else math.inf
            t1 = min(now, end)
            dt = t1 - self._t
            if dt > 0:
                dq = self._joint_velocity()
                for k in range(3):
                    self._p[k] += self._cmd[k] * dt
                self._yaw += self._cmd[3] * dt
                for i in range(7):
                    self._q[i] += dq[i] * dt
                self._check_limits()
            if now >= end:
                self._cmd = None
        self._t = now

    def _check_limits(self) -> None:
        reach = math.sqrt(self._p[0] ** 2 + self._p[1] ** 2 + max(0.0, self._p[2] - 0.333) ** 2)
        if self._p[2] < 0.0:
            self._p[2] = 0.0
            self._cmd = None
            self._fault = Mode.REFLEX
            self._errors = ("cartesian_reflex",)
            self._f_ext = (0.0, 0.0, 25.0, 0.0, 0.0, 0.0)
        elif reach > MAX_REACH_M:
            self._cmd = None
            self._fault = Mode.REFLEX
            self._errors = ("cartesian_position_limits_violation",)
