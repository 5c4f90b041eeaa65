"""Camera frames for `StateReply.image`: an OpenCV camera (`--camera N`) or, with
`--fake-robot` and no camera, a synthetic top-down picture of the fake arm.

A camera exposes `latest() -> Frame | None` and `close()`. Frames are RGB8, row 0 at the top,
stamped with the bridge's monotonic clock; `frame_seq` increments with every captured frame.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Optional, Union

from .robot import RobotSnapshot

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Frame:
    width: int
    height: int
    rgb: bytes
    stamp_ns: int
    frame_seq: int


class OpenCVCamera:
    """Grabs frames continuously on its own thread and keeps the newest one.

    `device` is an OpenCV index (0, 1, …) or a device path such as /dev/video2. OpenCV is
    imported here, lazily, so the bridge runs without it when no camera is asked for.
    """

    def __init__(self, device: Union[int, str], width: int = 640, height: int = 480):
        try:
            import cv2  # noqa: PLC0415 (optional dependency)
        except ImportError as e:
            raise RuntimeError(
                "--camera needs OpenCV: pip install 'beed-panda-bridge[camera]' "
                "(opencv-python-headless)"
            ) from e
        self._cv2 = cv2
        self._cap = cv2.VideoCapture(device)
        if not self._cap.isOpened():
            raise RuntimeError(f"cannot open camera {device!r}")
        self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self._device = device
        self._lock = threading.Lock()
        self._latest: Optional[Frame] = None
        self._seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()
        # Wait briefly for the first frame so that Health's camera flag means something.
        deadline = time.monotonic() + 3.0
        while self.latest() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        if self.latest() is None:
            log.warning("camera %r opened but delivered no frame within 3 s", device)

    def _run(self) -> None:
        failures = 0
        while not self._stop.is_set():
            ok, bgr = self._cap.read()
            stamp = time.monotonic_ns()
            if not ok or bgr is None:
                failures += 1
                if failures in (1, 10) or failures % 100 == 0:
                    log.warning("camera %r: read failed (%d in a row)", self._device, failures)
                time.sleep(0.01)
                continue
            failures = 0
            rgb = self._cv2.cvtColor(bgr, self._cv2.COLOR_BGR2RGB)
            h, w = rgb.shape[:2]
            with self._lock:
                self._seq += 1
                self._latest = Frame(w, h, rgb.tobytes(), stamp, self._seq)

    def latest(self) -> Optional[Frame]:
        with self._lock:
            return self._latest

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._cap.release()


class SyntheticCamera:
    """A small rendered top-down view of the workspace whose content follows the arm.

    The end effector is a disc (green when the gripper is open, red when closed) at its x/y
    position, larger the higher it is, with a bar showing its yaw; the table has a checker
    texture so crops keep some detail. Every `latest()` call renders a new frame.
    """

    # Workspace shown: x (rows, far at the top) and y (columns, +y on the left), metres.
    X_RANGE = (0.15, 0.85)
    Y_RANGE = (-0.40, 0.40)

    def __init__(self, state: Callable[[], RobotSnapshot], width: int = 160, height: int = 120):
        self._state = state
        self.width = width
        self.height = height
        self._lock = threading.Lock()
        self._seq = 0
        self._background = self._render_background()

    def _render_background(self) -> bytearray:
        w, h = self.width, self.height
        img = bytearray(w * h * 3)
        for r in range(h):
            for c in range(w):
                dark = ((r // 10) + (c // 10)) % 2 == 0
                base = 150 if dark else 170
                i = (r * w + c) * 3
                img[i] = base
                img[i + 1] = base - 20 + (r * 40) // h
                img[i + 2] = base - 40 + (c * 40) // w
        return img

    def _pixel(self, x: float, y: float):
        (x0, x1), (y0, y1) = self.X_RANGE, self.Y_RANGE
        row = (x1 - x) / (x1 - x0) * (self.height - 1)
        col = (y1 - y) / (y1 - y0) * (self.width - 1)
        return row, col

    def latest(self) -> Optional[Frame]:
        s = self._state()
        w, h = self.width, self.height
        img = bytearray(self._background)
        row, col = self._pixel(s.x, s.y)
        radius = max(2.0, 3.0 + 25.0 * max(0.0, s.z))
        closed = not math.isnan(s.gripper_width) and s.gripper_width < 0.04
        color = (200, 40, 40) if closed else (40, 180, 60)
        r0, r1 = max(0, int(row - radius)), min(h - 1, int(row + radius))
        for r in range(r0, r1 + 1):
            half = radius * radius - (r - row) ** 2
            if half < 0:
                continue
            half = math.sqrt(half)
            c0, c1 = max(0, int(col - half)), min(w - 1, int(col + half))
            if c1 < c0:
                continue
            i0 = (r * w + c0) * 3
            img[i0 : (r * w + c1 + 1) * 3] = bytes(color) * (c1 - c0 + 1)
        # Yaw bar: from the centre along the tool's x axis seen from above.
        for k in range(int(radius * 1.6)):
            r = int(round(row - k * math.cos(s.yaw)))
            c = int(round(col - k * math.sin(s.yaw)))
            if 0 <= r < h and 0 <= c < w:
                i = (r * w + c) * 3
                img[i : i + 3] = b"\x20\x20\xd0"
        with self._lock:
            self._seq += 1
            seq = self._seq
        return Frame(w, h, bytes(img), time.monotonic_ns(), seq)

    def close(self) -> None:
        pass
