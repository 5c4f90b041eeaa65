"""A fresh beed dataset for the interop checks: a short Random run on the drawer, written by the
real `beed collect`, and the path of its newest version."""
import glob
import os
import subprocess


def collect(beed, data, name, episodes, length, seed, video="off"):
    """Collects `episodes` Random episodes of `length` steps into DATA/datasets/NAME, with the
    camera stored as `video` (off: PNG frames); returns the newest version folder (a LeRobot
    root)."""
    subprocess.run(
        [beed, "collect", "--data-dir", str(data), "--domain", "drawer", "--preset", "tiny",
         "--method", "random", "--episodes", str(episodes), "--episode-length", str(length),
         "--examples", "2", "--dataset", name, "--run-id", name, "--seed", str(seed),
         "--video", video],
        check=True, env=dict(os.environ, MUJOCO_GL="egl"),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return sorted(glob.glob(os.path.join(str(data), "datasets", name, "versions", "v*")))[-1]
