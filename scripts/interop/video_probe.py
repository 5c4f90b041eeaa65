"""What video costs in a LeRobot export of beed frames, measured with LeRobot's own converter
(`dataset_tools.convert_image_to_video_dataset`, lerobot 0.4.4) before beed writes video itself
(issue 34, part 2): bytes per episode, encode time, PSNR of the frames LeRobotDataset decodes
(its default backend, torchcodec, on the system FFmpeg) against the PNG frames, and whether a
`delta_timestamps` query at every frame passes LeRobot's tolerance check.

    python scripts/interop/video_probe.py BEED_BIN WORK_DIR OUT_CSV

Runs in the LeRobot venv (scripts/setup.sh --interop) with Debian's ffmpeg installed (torchcodec
loads libavutil and friends from it). Frames are 64×64: the sim renders only the paper's size.
"""
import csv
import glob
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
import numpy as np  # noqa: E402
from beed_data import collect  # noqa: E402
from lerobot.datasets.dataset_tools import convert_image_to_video_dataset  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402
from lerobot.datasets.video_utils import get_safe_default_codec  # noqa: E402

EPISODES, LENGTH = 3, 20
# (codec, pixel format, crf): LeRobot's default (libsvtav1, yuv420p, crf 30) first. SVT-AV1
# encodes 4:2:0 only, so 4:4:4 is tried with h264.
ARMS = [("libsvtav1", "yuv420p", q) for q in (30, 20, 10, 0)] + \
       [("h264", "yuv420p", q) for q in (30, 20, 10, 0)] + \
       [("h264", "yuv444p", q) for q in (30, 20, 10)]


def size(root, sub):
    files = glob.glob(os.path.join(root, sub, "**", "*"), recursive=True)
    return sum(os.path.getsize(f) for f in files if os.path.isfile(f))


def main():
    beed, work, out_csv = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    root = collect(beed, work / "data", "v", EPISODES, LENGTH, 1)
    ds = LeRobotDataset("beed/v", root=root)
    frames = [ds[i]["observation.image"].numpy() for i in range(len(ds))]
    print(f"default video backend: {get_safe_default_codec()}; PNG frames in Parquet: "
          f"{size(root, 'data') / EPISODES:,.0f} B/episode")
    rows = []
    for codec, pix_fmt, crf in ARMS:
        out = work / f"{codec}-{pix_fmt}-crf{crf}"
        t0 = time.time()
        convert_image_to_video_dataset(ds, output_dir=out, repo_id="beed/video", vcodec=codec,
                                       pix_fmt=pix_fmt, g=2, crf=crf)
        encode_s = time.time() - t0
        video = LeRobotDataset("beed/video", root=out)
        psnr = []
        for i, want in enumerate(frames):
            mse = float(((video[i]["observation.image"].numpy() - want) ** 2).mean())
            psnr.append(float("inf") if mse == 0 else 10 * np.log10(1.0 / mse))
        # Raises if a queried timestamp falls outside LeRobot's tolerance.
        q = LeRobotDataset("beed/video", root=out,
                           delta_timestamps={"observation.image": [-0.1, -0.05, 0.0]})
        for i in range(len(q)):
            q[i]
        row = dict(codec=codec, pix_fmt=pix_fmt, crf=crf,
                   png_bytes_per_episode=round(size(root, "data") / EPISODES),
                   video_bytes_per_episode=round(size(out, "videos") / EPISODES),
                   data_bytes_per_episode=round(size(out, "data") / EPISODES),
                   encode_s_per_episode=round(encode_s / EPISODES, 3),
                   psnr_min_db=round(min(psnr), 2), psnr_mean_db=round(float(np.mean(psnr)), 2),
                   delta_timestamps_frames=len(q))
        print(row, flush=True)
        rows.append(row)
    with open(out_csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
