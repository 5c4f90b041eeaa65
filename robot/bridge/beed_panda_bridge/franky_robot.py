"""The real arm, through franky (pip package franky-control; the one named `franky` is unrelated).

`FrankyRobot` is the thin adapter the servicer drives. What it relies on in franky (checked
against franky-control 2.0.0, and run against franky-sim 1.0.4 by tests/test_franky_sim.py):

- `franky.Robot(ip, realtime_config=...)`; `robot.relative_dynamics_factor` scales velocity,
  acceleration and jerk limits of every motion. For Cartesian velocity motions franky checks
  the target twist against the robot's absolute velocity limits and uses the acceleration and
  jerk factors for the ramp, so `--dynamics-factor` sets how hard the arm accelerates and how
  fast Reset's joint motion is.
- `CartesianVelocityMotion(Twist(linear, angular), duration=Duration(ms))`: the twist is the
  end effector's, in the base frame; it is held for `duration` and then ramped to zero, so
  every command stops by itself even if this process hangs. `robot.move(m, asynchronous=True)`
  returns at once and a new motion of the same control type preempts the running one smoothly.
  An exception of an asynchronous motion (a reflex) is raised by the next `move`/`join_motion`.
- `CartesianVelocityStopMotion()` decelerates a velocity motion; `robot.stop()` (libfranka's)
  aborts any motion; `JointMotion(q)` for Reset (a joint motion cannot preempt a velocity
  motion: the control type may not change while moving, so the arm is stopped first).
- `robot.state`: libfranka's RobotState (`O_T_EE` as an Affine, `q`, `dq`, `O_F_ext_hat_K`,
  `robot_mode`, `current_errors` with one boolean attribute per libfranka error name,
  `last_motion_errors`); `robot.recover_from_errors()` returns whether errors are gone.
- `franky.Gripper(ip)`: `grasp_async(width, speed, force, epsilon_inner, epsilon_outer)`,
  `open_async(speed)` return a future with `wait(timeout)` / `get()`; `gripper.width`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import List, Optional, Sequence, Tuple

from .robot import PANDA_READY_Q, Mode, RobotError, RobotSnapshot, yaw_of_rotation

log = logging.getLogger(__name__)

# franka::RobotMode names (as franky's enum spells them) → the protocol's mode.
_MODES = {
    "Idle": Mode.IDLE,
    "Move": Mode.MOVE,
    "Reflex": Mode.REFLEX,
    "UserStopped": Mode.USER_STOPPED,
    "Guiding": Mode.OTHER,
    "Other": Mode.OTHER,
    "AutomaticErrorRecovery": Mode.OTHER,
}

# The Franka Hand's usual orientation at the ready pose (x forward, z down), used when the
# model cannot compute the home orientation.
_DOWN = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))


def _error_names(errors) -> List[str]:
    """The names of the active flags of a franky `Errors` object."""
    if errors is None:
        return []
    names = []
    for name in dir(errors):
        if name.startswith("_"):
            continue
        try:
            value = getattr(errors, name)
        except Exception:  # noqa: BLE001 (a binding quirk must not break state reads)
            continue
        if value is True:
            names.append(name)
    return names


def _rows(matrix) -> Tuple[Tuple[float, ...], ...]:
    m = matrix.tolist() if hasattr(matrix, "tolist") else matrix
    return tuple(tuple(float(v) for v in row[:3]) for row in m[:3])


def franky_version() -> str:
    try:
        from importlib.metadata import version

        return version("franky-control")
    except Exception:  # noqa: BLE001
        return "unknown"


class FrankyRobot:
    """A Franka Panda (or FR3) and its Franka Hand, through franky."""

    def __init__(
        self,
        ip: str,
        *,
        model: str = "panda",
        home_q: Sequence[float] = PANDA_READY_Q,
        dynamics_factor: float = 0.1,
        realtime: bool = True,
        gripper: bool = True,
        gripper_speed: float = 0.05,
        gripper_force: float = 20.0,
        gripper_timeout_s: float = 3.0,
    ):
        try:
            import franky  # noqa: PLC0415 (lazy: the package imports without franky)
        except ImportError as e:
            raise RobotError(
                "franky is not installed: pip install 'beed-panda-bridge[robot]' "
                "(the pip package franky-control, built for your robot's libfranka version; "
                "the package named 'franky' is unrelated)"
            ) from e
        self._f = franky
        self.model = model
        self.home_q = tuple(float(v) for v in home_q)
        self.description = f"franky {franky_version()}"
        self._gripper_speed = gripper_speed
        self._gripper_force = gripper_force
        self._gripper_timeout_s = gripper_timeout_s
        # Serializes motion commands (move/stop); state reads do not take it.
        self._lock = threading.Lock()

        kwargs = {}
        if not realtime:
            kwargs["realtime_config"] = franky.RealtimeConfig.Ignore
        log.info("connecting to the arm at %s (franky %s)", ip, franky_version())
        self._robot = franky.Robot(ip, **kwargs)
        f = float(dynamics_factor)
        self._robot.relative_dynamics_factor = franky.RelativeDynamicsFactor(f, f, f)
        self._home_rotation = self._compute_home_rotation()

        self._gripper = None
        self._gripper_width = math.nan
        self._stop_polling = threading.Event()
        self._poller: Optional[threading.Thread] = None
        if gripper:
            log.info("connecting to the gripper at %s", ip)
            self._gripper = franky.Gripper(ip)
            self._gripper_width = float(self._gripper.width)
            # The width is read on a thread so that state() never waits for the gripper.
            self._poller = threading.Thread(target=self._poll_gripper, name="gripper-width", daemon=True)
            self._poller.start()

    # ---- state ---------------------------------------------------------------------------------

    def _compute_home_rotation(self):
        try:
            s = self._robot.state
            pose = self._robot.model.pose(self._f.Frame.EndEffector, list(self.home_q), s.F_T_EE, s.EE_T_K)
            return _rows(pose.matrix)
        except Exception as e:  # noqa: BLE001
            log.warning("cannot compute the home orientation from the model (%s); assuming tool down", e)
            return _DOWN

    def _poll_gripper(self) -> None:
        while not self._stop_polling.wait(0.1):
            try:
                self._gripper_width = float(self._gripper.width)
            except Exception as e:  # noqa: BLE001
                log.debug("gripper width read failed: %s", e)

    def state(self) -> RobotSnapshot:
        s = self._robot.state
        stamp = time.monotonic_ns()
        m = _rows(s.O_T_EE.matrix)
        t = [float(v) for v in s.O_T_EE.translation]
        mode = _MODES.get(getattr(s.robot_mode, "name", str(s.robot_mode)), Mode.OTHER)
        errors = _error_names(s.current_errors)
        if mode == Mode.REFLEX and not errors:
            errors = _error_names(s.last_motion_errors)
        if errors and mode in (Mode.IDLE, Mode.MOVE):
            # Active libfranka errors refuse motion whatever the mode says; Recover clears them.
            mode = Mode.REFLEX
        return RobotSnapshot(
            x=t[0],
            y=t[1],
            z=t[2],
            yaw=yaw_of_rotation(m, self._home_rotation),
            q=tuple(float(v) for v in s.q),
            dq=tuple(float(v) for v in s.dq),
            f_ext=tuple(float(v) for v in s.O_F_ext_hat_K),
            gripper_width=self._gripper_width,
            mode=mode,
            errors=tuple(errors),
            stamp_ns=stamp,
        )

    # ---- motion --------------------------------------------------------------------------------

    def _move_async(self, motion) -> None:
        """robot.move(asynchronous=True), surfacing a previous motion's stored exception once."""
        f = self._f
        try:
            self._robot.move(motion, asynchronous=True)
            return
        except f.InvalidMotionTypeException:
            raise
        except Exception as e:  # noqa: BLE001 (franky.Exception and friends)
            # The previous asynchronous motion ended with an exception, raised now instead of
            # starting the new motion. Retry once if the robot is fine again.
            log.warning("the previous motion ended with: %s", e)
            if self._robot.has_errors:
                raise RobotError(str(e)) from e
        try:
            self._robot.move(motion, asynchronous=True)
        except Exception as e:  # noqa: BLE001
            raise RobotError(str(e)) from e

    def send_velocity(self, v_xyz: Sequence[float], w_yaw: float, duration_s: float) -> None:
        f = self._f
        ms = max(1, int(round(duration_s * 1000.0)))
        twist = f.Twist([float(v) for v in v_xyz], [0.0, 0.0, float(w_yaw)])
        with self._lock:
            try:
                self._move_async(f.CartesianVelocityMotion(twist, duration=f.Duration(ms)))
            except f.InvalidMotionTypeException:
                # A joint motion is still running (a Reset the client gave up on): stop it first.
                self._stop_locked(wait_s=2.0)
                try:
                    self._move_async(f.CartesianVelocityMotion(twist, duration=f.Duration(ms)))
                except Exception as e:  # noqa: BLE001
                    raise RobotError(str(e)) from e

    def _join(self, timeout_s: float) -> bool:
        try:
            return bool(self._robot.join_motion(timeout=timeout_s))
        except Exception as e:  # noqa: BLE001 (the stopped motion's exception)
            log.info("motion ended with: %s", e)
            return True

    def _stop_locked(self, wait_s: float = 0.0) -> None:
        f = self._f
        try:
            ctype = self._robot.current_control_signal_type
        except Exception:  # noqa: BLE001
            ctype = None
        try:
            if ctype == f.ControlSignalType.CartesianVelocities:
                self._robot.move(f.CartesianVelocityStopMotion(), asynchronous=True)
            elif ctype is not None:
                self._robot.stop()
        except Exception as e:  # noqa: BLE001
            log.warning("stop motion failed (%s); aborting the motion", e)
            try:
                self._robot.stop()
            except Exception as e2:  # noqa: BLE001
                log.error("robot.stop() failed: %s", e2)
        if wait_s > 0:
            self._join(wait_s)

    def stop(self) -> None:
        with self._lock:
            self._stop_locked()

    def move_to_joints(self, q: Sequence[float], timeout_s: float) -> None:
        f = self._f
        with self._lock:
            self._stop_locked(wait_s=2.0)
            self._move_async(f.JointMotion([float(v) for v in q]))
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                if self._robot.join_motion(timeout=0.1):
                    return
            except Exception as e:  # noqa: BLE001
                raise RobotError(f"joint motion failed: {e}") from e
            if time.monotonic() > deadline:
                self.stop()
                raise RobotError(f"joint motion did not finish within {timeout_s:.0f} s")

    def recover(self) -> bool:
        with self._lock:
            self._join(0.0)
            try:
                return bool(self._robot.recover_from_errors())
            except Exception as e:  # noqa: BLE001
                log.warning("recover_from_errors failed: %s", e)
                return False

    # ---- gripper -------------------------------------------------------------------------------

    def set_gripper(self, closed: bool) -> bool:
        g = self._gripper
        if g is None:
            return True
        try:
            if closed:
                # A grasp of unknown width: any final opening counts, as long as the fingers stop.
                fut = g.grasp_async(0.0, self._gripper_speed, self._gripper_force, 0.005, 1.0)
            else:
                fut = g.open_async(self._gripper_speed)
            if not fut.wait(self._gripper_timeout_s):
                log.warning("gripper did not finish within %.1f s; stopping it", self._gripper_timeout_s)
                g.stop()
                return False
            return bool(fut.get())
        except Exception as e:  # noqa: BLE001
            log.warning("gripper command failed: %s", e)
            return False

    def close(self) -> None:
        self.stop()
        with self._lock:
            self._join(2.0)
        self._stop_polling.set()
        if self._poller is not None:
            self._poller.join(timeout=1.0)
