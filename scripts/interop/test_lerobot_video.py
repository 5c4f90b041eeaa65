"""Video in beed's LeRobot versions (`beed collect --video h264 | av1`), read by LeRobot itself:
LeRobotDataset decodes every frame with its default video backend, each within a stated PSNR of
the PNG frames of the same run collected without video, and a `delta_timestamps` query at every
frame raises no tolerance error. Prints bytes per episode with and without video. Runs in the
LeRobot venv of scripts/interop.sh; needs the release `beed` (or $BEED_BIN) and ffmpeg."""
import os

import numpy as np
import pytest
from beed_data import collect

os.environ.setdefault("HF_HUB_OFFLINE", "1")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BEED = os.environ.get("BEED_BIN", os.path.join(ROOT, "target", "release", "beed"))
EPISODES, LENGTH, FPS = 3, 20, 20
# What each codec keeps of 64×64 sim frames (docs/results/video/README.md): h264 stores full
# chroma (yuv444p) and passes the 35 dB; AV1 (LeRobot's default) is 4:2:0 only.
MIN_PSNR = {"h264": 35.0, "av1": 25.0}


def psnr(a, b):
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 10 * np.log10(1.0 / max(mse, 1e-12))


def size(root, sub):
    total = 0
    for d, _, files in os.walk(os.path.join(root, sub)):
        total += sum(os.path.getsize(os.path.join(d, f)) for f in files)
    return total


@pytest.fixture(scope="module")
def png(tmp_path_factory):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    root = collect(BEED, tmp_path_factory.mktemp("png"), "png", EPISODES, LENGTH, 7)
    return root, LeRobotDataset("beed/png", root=root)


@pytest.mark.parametrize("codec", ["h264", "av1"])
def test_lerobot_decodes_every_video_frame_close_to_the_png_frame(tmp_path, png, codec):
    import lerobot
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    png_root, ref = png
    root = collect(BEED, tmp_path, codec, EPISODES, LENGTH, 7, video=codec)
    ds = LeRobotDataset(f"beed/{codec}", root=root)
    assert ds.meta.features["observation.image"]["dtype"] == "video"
    assert ds.num_frames == EPISODES * LENGTH == ref.num_frames
    worst, scores = np.inf, []
    for i in range(len(ds)):
        got, want = ds[i], ref[i]
        # The same seed: the same run, so only the camera's storage differs.
        np.testing.assert_array_equal(got["action"].numpy(), want["action"].numpy())
        assert float(got["timestamp"]) == float(want["timestamp"])
        s = psnr(got["observation.image"].numpy(), want["observation.image"].numpy())
        scores.append(s)
        worst = min(worst, s)
    assert worst >= MIN_PSNR[codec], f"{codec}: worst frame {worst:.1f} dB"

    # Three frames back at every frame, as a policy's observation history asks: LeRobot checks
    # every queried timestamp against the decoded frames' within its tolerance (1e-4 s).
    hist = {"observation.image": [-2 / FPS, -1 / FPS, 0.0], "action": [0.0, 1 / FPS]}
    dd = LeRobotDataset(f"beed/{codec}", root=root, delta_timestamps=hist)
    for i in range(len(dd)):
        item = dd[i]
        assert tuple(item["observation.image"].shape) == (3, 3, 64, 64)
    per_ep = lambda r, sub: size(r, sub) / EPISODES
    # The default backend (none was asked for): torchcodec where it is installed.
    backend = getattr(ds, "video_backend", None) or getattr(ds, "_video_backend", "?")
    print(f"\nlerobot {lerobot.__version__}, backend {backend}: {codec} "
          f"{len(ds)} frames decoded, PSNR min {worst:.1f} / mean {np.mean(scores):.1f} dB; "
          f"delta_timestamps at all {len(dd)} frames passed; bytes/episode: "
          f"video {per_ep(root, 'videos'):,.0f} + data {per_ep(root, 'data'):,.0f}, "
          f"PNG data {per_ep(png_root, 'data'):,.0f}")
