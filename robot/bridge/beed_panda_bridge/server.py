"""The `beed.panda.v1.PandaBridge` servicer: command semantics, watchdog, gripper, velocity caps.

Semantics (see `robot/proto/panda.proto`):

- `Step` answers at once with the state at receipt. A `seq` is applied at most once: a retry of
  a seq applied within the last `DUPLICATE_WINDOW_S` answers `duplicate=true` (and
  `applied=true`, since the original was applied) without commanding anything. A seq at or below
  the highest applied one that was *not* seen recently means a new client session (beed
  restarted and counts from 1 again): it is applied, `last_seq` starts over from it, and a line
  is logged. `seq = 0` is rejected (INVALID_ARGUMENT): every Step must carry one.
- Each command is valid for min(deadline_ms, watchdog_ms) (deadline_ms = 0: the watchdog). The
  velocity motion itself lasts exactly that long, so the arm stops on its own; the watchdog
  thread also stops it when no new Step came in time, and counts a trip.
- Commands above `max_linear` (norm of the linear velocity) or `max_yaw` are clipped, with a
  warning (defence in depth: the client limits them too).
- The gripper is commanded on a worker thread (Step never waits for it) only when
  `gripper_closed` differs from the last *successfully* commanded value, so a stalled or failed
  command is retried by the next Step; while the last command failed, `errors` has
  "gripper_stalled".
- In a reflex (mode REFLEX, libfranka's error names in `errors`), a user stop (USER_STOPPED),
  another mode, or during a Reset, Step is refused (`applied=false`). `Recover` clears reflexes
  but never a user stop.
- `Reset` (blocking) stops, moves to the joint pose (plus seeded noise) and opens the gripper;
  its `applied` says whether the motion succeeded.
"""

from __future__ import annotations

import logging
import math
import random
import threading
import time
from collections import OrderedDict
from concurrent import futures
from typing import List, Optional, Tuple

import grpc

from . import PROTOCOL_VERSION, __version__
from .protocol import load
from .robot import READY_MODES, Mode, RobotAdapter, RobotError, RobotSnapshot

log = logging.getLogger(__name__)

pb2, pb2_grpc = load()

# How long an applied seq is remembered for duplicate detection (client retries come within
# rpc_timeout × attempts, well under a second).
DUPLICATE_WINDOW_S = 10.0
# How often the watchdog looks, seconds.
WATCHDOG_TICK_S = 0.005
# At most one clipping warning per this many seconds (Steps come at 10–20 Hz).
CLIP_WARN_EVERY_S = 1.0

USER_STOP_MESSAGE = (
    "the user stop is engaged: a person must release it (the enabling device / external "
    "activation button) before the arm can move; Recover never clears it"
)


class PandaBridgeServicer(pb2_grpc.PandaBridgeServicer):
    def __init__(
        self,
        robot: RobotAdapter,
        *,
        watchdog_ms: int = 200,
        max_linear: float = 0.2,
        max_yaw: float = 0.5,
        camera=None,
        reset_timeout_s: float = 60.0,
    ):
        if watchdog_ms <= 0:
            raise ValueError("watchdog_ms must be positive")
        self.robot = robot
        self.camera = camera
        self.watchdog_ms = int(watchdog_ms)
        self.max_linear = float(max_linear)
        self.max_yaw = float(max_yaw)
        self.reset_timeout_s = reset_timeout_s
        self._lock = threading.RLock()
        # seq bookkeeping
        self._applied: "OrderedDict[int, float]" = OrderedDict()  # seq -> monotonic time applied
        self._last_seq = 0
        self.commands_applied = 0
        # watchdog
        self._moving = False
        self._expires_at = 0.0
        self.watchdog_trips = 0
        # gripper
        self._gripper_ok: Optional[bool] = None  # last successfully commanded state
        self._gripper_inflight: Optional[bool] = None
        self._gripper_thread: Optional[threading.Thread] = None
        self._gripper_stalled = False
        # misc
        self._resetting = False
        self.clipped_commands = 0
        self._last_clip_warn = -math.inf
        self._closed = threading.Event()
        self._watchdog = threading.Thread(target=self._watchdog_loop, name="watchdog", daemon=True)
        self._watchdog.start()

    # ---- helpers -------------------------------------------------------------------------------

    def _bridge_errors(self) -> List[str]:
        errs = []
        if self._gripper_stalled:
            errs.append("gripper_stalled")
        if self._resetting:
            errs.append("reset_in_progress")
        return errs

    def _state_msg(self, s: RobotSnapshot, extra_errors: Tuple[str, ...] = ()):
        errors = list(s.errors) + self._bridge_errors() + [e for e in extra_errors if e]
        return pb2.RobotState(
            ee=pb2.Pose(x=s.x, y=s.y, z=s.z, yaw=s.yaw),
            q=list(s.q),
            dq=list(s.dq),
            f_ext=list(s.f_ext),
            gripper_width=0.0 if math.isnan(s.gripper_width) else s.gripper_width,
            mode=int(s.mode),
            errors=errors,
            stamp_ns=s.stamp_ns,
            last_seq=self._last_seq,
        )

    def _image(self, want: bool):
        if not want or self.camera is None:
            return None
        f = self.camera.latest()
        if f is None:
            return None
        return pb2.Image(width=f.width, height=f.height, rgb=f.rgb, stamp_ns=f.stamp_ns, frame_seq=f.frame_seq)

    def _reply(self, s: RobotSnapshot, want_image: bool, extra_errors=(), **flags):
        reply = pb2.StateReply(state=self._state_msg(s, tuple(extra_errors)), **flags)
        img = self._image(want_image)
        if img is not None:
            reply.image.CopyFrom(img)
        return reply

    def _clip(self, vx: float, vy: float, vz: float, w: float):
        norm = math.sqrt(vx * vx + vy * vy + vz * vz)
        clipped = False
        if norm > self.max_linear:
            k = self.max_linear / norm
            vx, vy, vz = vx * k, vy * k, vz * k
            clipped = True
        if abs(w) > self.max_yaw:
            w = math.copysign(self.max_yaw, w)
            clipped = True
        if clipped:
            self.clipped_commands += 1
            now = time.monotonic()
            if now - self._last_clip_warn >= CLIP_WARN_EVERY_S:
                self._last_clip_warn = now
                log.warning(
                    "command above the bridge's caps (|v| %.3f m/s > %.3f or |w_yaw| > %.3f rad/s): "
                    "clipped (%d so far)",
                    norm,
                    self.max_linear,
                    self.max_yaw,
                    self.clipped_commands,
                )
        return vx, vy, vz, w

    def _seen(self, seq: int, now: float) -> bool:
        while self._applied:
            t = next(iter(self._applied.values()))
            if now - t <= DUPLICATE_WINDOW_S:
                break
            self._applied.popitem(last=False)
        return seq in self._applied

    def _stop_motion(self) -> None:
        self._moving = False
        self.robot.stop()

    # ---- watchdog ------------------------------------------------------------------------------

    def _watchdog_loop(self) -> None:
        while not self._closed.wait(WATCHDOG_TICK_S):
            with self._lock:
                if self._moving and time.monotonic() >= self._expires_at:
                    self.watchdog_trips += 1
                    late_ms = (time.monotonic() - self._expires_at) * 1000.0
                    log.warning(
                        "watchdog: no Step within the command's deadline (+%.0f ms); stopping the arm "
                        "(trip %d)",
                        late_ms,
                        self.watchdog_trips,
                    )
                    try:
                        self._stop_motion()
                    except Exception:  # noqa: BLE001
                        log.exception("watchdog: stopping the arm failed")

    # ---- gripper -------------------------------------------------------------------------------

    def _maybe_command_gripper(self, closed: bool) -> None:
        """Called with the lock held: starts a gripper command when the wish changed."""
        if self._gripper_inflight is not None or closed == self._gripper_ok:
            return
        self._gripper_inflight = closed
        t = threading.Thread(target=self._gripper_worker, args=(closed,), name="gripper", daemon=True)
        self._gripper_thread = t
        t.start()

    def _gripper_worker(self, closed: bool) -> None:
        try:
            ok = bool(self.robot.set_gripper(closed))
        except Exception:  # noqa: BLE001
            log.exception("gripper command raised")
            ok = False
        with self._lock:
            self._gripper_inflight = None
            self._record_gripper(closed, ok)

    def _record_gripper(self, closed: bool, ok: bool) -> None:
        if ok:
            self._gripper_ok = closed
            self._gripper_stalled = False
        else:
            self._gripper_stalled = True
            log.warning("gripper %s failed or stalled; the next Step retries", "close" if closed else "open")

    def _wait_gripper(self, timeout_s: float = 10.0) -> None:
        t = self._gripper_thread
        if t is not None:
            t.join(timeout=timeout_s)

    # ---- RPCs ----------------------------------------------------------------------------------

    def Health(self, request, context):
        s = self.robot.state()
        with self._lock:
            return pb2.HealthReply(
                protocol_version=PROTOCOL_VERSION,
                bridge=f"beed-panda-bridge {__version__} ({self.robot.description})",
                robot_model=self.robot.model,
                camera=self.camera is not None,
                watchdog_ms=self.watchdog_ms,
                sim_time=False,
                mode=int(s.mode),
                watchdog_trips=self.watchdog_trips,
                commands_applied=self.commands_applied,
            )

    def GetState(self, request, context):
        s = self.robot.state()
        with self._lock:
            return self._reply(s, request.want_image)

    def Step(self, request, context):
        seq = request.seq
        if seq == 0:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "Step.seq must be > 0")
        v = (request.vx, request.vy, request.vz, request.w_yaw)
        if not all(math.isfinite(c) for c in v):
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"non-finite velocity {v}")
        with self._lock:
            now = time.monotonic()
            s = self.robot.state()
            if self._seen(seq, now):
                return self._reply(s, request.want_image, applied=True, duplicate=True)
            if self._resetting or s.mode not in READY_MODES or s.errors:
                if not self._resetting:
                    # The robot stopped by itself (reflex, user stop): nothing for the watchdog.
                    self._moving = False
                return self._reply(s, request.want_image, applied=False)
            if seq <= self._last_seq:
                # Not a retry of anything applied recently: a new client session (beed
                # restarted and counts from 1 again). The recent seqs stay remembered, so a late
                # retry of one of them is still a duplicate.
                log.info("Step seq %d after %d, not seen recently: a new client session", seq, self._last_seq)
                self._last_seq = 0
            vx, vy, vz, w = self._clip(*v)
            window_ms = self.watchdog_ms if request.deadline_ms == 0 else min(request.deadline_ms, self.watchdog_ms)
            try:
                self.robot.send_velocity((vx, vy, vz), w, window_ms / 1000.0)
            except RobotError as e:
                log.warning("Step %d refused by the robot: %s", seq, e)
                self._moving = False
                return self._reply(self.robot.state(), request.want_image, extra_errors=(str(e),), applied=False)
            self._applied[seq] = now
            self._last_seq = max(self._last_seq, seq)
            self.commands_applied += 1
            # A zero command is a stop already; only motion needs the watchdog.
            self._moving = any(c != 0.0 for c in (vx, vy, vz, w))
            self._expires_at = now + window_ms / 1000.0
            self._maybe_command_gripper(bool(request.gripper_closed))
            return self._reply(s, request.want_image, applied=True)

    def Stop(self, request, context):
        with self._lock:
            self._stop_motion()
        s = self.robot.state()
        with self._lock:
            return self._reply(s, False)

    def Recover(self, request, context):
        s = self.robot.state()
        if s.mode == Mode.USER_STOPPED:
            with self._lock:
                return pb2.RecoverReply(state=self._state_msg(s), recovered=False, message=USER_STOP_MESSAGE)
        with self._lock:
            self._moving = False
        ok = self.robot.recover()
        s = self.robot.state()
        recovered = ok and s.mode in READY_MODES and not s.errors
        if recovered:
            message = ""
            log.info("recovered")
        elif s.mode == Mode.USER_STOPPED:
            message = USER_STOP_MESSAGE
        else:
            message = "recover_from_errors did not clear the errors: mode %s, errors [%s]" % (
                s.mode.name,
                ", ".join(s.errors),
            )
            log.warning("%s", message)
        with self._lock:
            return pb2.RecoverReply(state=self._state_msg(s), recovered=recovered, message=message)

    def Reset(self, request, context):
        q = list(request.q) if len(request.q) else list(self.robot.home_q)
        if len(q) != 7 or not all(math.isfinite(v) for v in q):
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"Reset.q must be 7 finite joint angles, got {q}")
        r = request.randomize_rad
        if not math.isfinite(r) or r < 0:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "Reset.randomize_rad must be >= 0")
        if r > 0:
            rng = random.Random(request.seed)
            q = [v + rng.uniform(-r, r) for v in q]
        with self._lock:
            if self._resetting:
                context.abort(grpc.StatusCode.FAILED_PRECONDITION, "a Reset is already running")
            s = self.robot.state()
            if s.mode not in READY_MODES or s.errors:
                return self._reply(s, request.want_image, applied=False)
            self._resetting = True
            self._moving = False
        extra: List[str] = []
        ok = True
        try:
            log.info("Reset to q=[%s]", ", ".join(f"{v:.3f}" for v in q))
            try:
                self.robot.move_to_joints(q, self.reset_timeout_s)
            except RobotError as e:
                log.warning("Reset failed: %s", e)
                extra.append(f"reset_failed: {e}")
                ok = False
            if ok:
                # Steps are refused while resetting, so no other gripper command can start.
                self._wait_gripper()
                opened = False
                try:
                    opened = bool(self.robot.set_gripper(False))
                except Exception:  # noqa: BLE001
                    log.exception("gripper open raised")
                with self._lock:
                    self._record_gripper(False, opened)
        finally:
            with self._lock:
                self._resetting = False
        s = self.robot.state()
        with self._lock:
            return self._reply(s, request.want_image, extra_errors=tuple(extra), applied=ok)

    # ---- lifecycle -----------------------------------------------------------------------------

    def close(self) -> None:
        """Stops the watchdog and the arm."""
        if self._closed.is_set():
            return
        self._closed.set()
        self._watchdog.join(timeout=1.0)
        with self._lock:
            try:
                self._stop_motion()
            except Exception:  # noqa: BLE001
                log.exception("stopping the arm failed")


class BridgeServer:
    """The gRPC server around one servicer."""

    def __init__(self, servicer: PandaBridgeServicer, listen: str, max_workers: int = 8):
        self.servicer = servicer
        self._server = grpc.server(
            futures.ThreadPoolExecutor(max_workers=max_workers, thread_name_prefix="rpc"),
            options=[("grpc.max_send_message_length", 64 * 1024 * 1024)],
        )
        pb2_grpc.add_PandaBridgeServicer_to_server(servicer, self._server)
        try:
            port = self._server.add_insecure_port(listen)
        except RuntimeError as e:
            raise OSError(f"cannot listen on {listen}: {e}") from e
        if not port:
            raise OSError(f"cannot listen on {listen}")
        self.port = port
        host = listen.rsplit(":", 1)[0]
        self.address = f"{host}:{port}"

    def start(self) -> None:
        self._server.start()

    def wait(self, timeout: Optional[float] = None) -> bool:
        return self._server.wait_for_termination(timeout)

    def stop(self, grace_s: float = 0.5) -> None:
        """Stops serving, then stops the arm."""
        self._server.stop(grace_s).wait()
        self.servicer.close()
