"""Python-bindings peer of `sim`'s benchmark (sim/examples/env_bench.rs runs it through bench/python).

Loads the same scene XML, and per control step does what TabletopEnv::step does: move the mocap
target by a random bounded displacement interpolated over the substeps, step physics, and (with
--render) render a 64x64 RGB frame from camera `front`. Prints one JSON line.
Needs mujoco==3.17.0 (scripts/setup.sh --bench) and MUJOCO_GL=egl.
"""

import argparse
import json
import time

import mujoco
import numpy as np


def run(model, data, steps, substeps, max_step, renderer):
    rng = np.random.default_rng(0)
    mocap = data.mocap_pos[0].copy()
    t = time.perf_counter()
    for _ in range(steps):
        a = rng.uniform(-1.0, 1.0, size=5)
        start = mocap.copy()
        mocap = np.clip(mocap + a[:3] * max_step, [-0.28, -0.22, 0.012], [0.28, 0.3, 0.2])
        data.ctrl[:] = 0.0 if a[4] > 0 else 0.03
        for k in range(1, substeps + 1):
            data.mocap_pos[0] = start + (mocap - start) * (k / substeps)
            mujoco.mj_step(model, data)
        if renderer is not None:
            renderer.update_scene(data, camera="front")
            renderer.render()
    return steps / (time.perf_counter() - t)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--xml", required=True)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--substeps", type=int, default=10)
    p.add_argument("--max-step", type=float, default=0.05)
    p.add_argument("--size", type=int, default=64)
    args = p.parse_args()
    model = mujoco.MjModel.from_xml_path(args.xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    physics = run(model, data, args.steps, args.substeps, args.max_step, None)
    renderer = mujoco.Renderer(model, args.size, args.size)
    mujoco.mj_resetData(model, data)
    mujoco.mj_forward(model, data)
    rendered = run(model, data, args.steps, args.substeps, args.max_step, renderer)
    print(json.dumps({"physics_steps_per_s": physics, "render_steps_per_s": rendered,
                      "mujoco": mujoco.__version__}))


if __name__ == "__main__":
    main()
