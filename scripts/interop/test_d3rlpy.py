"""d3rlpy trains from a beed dataset: a freshly collected version, exported with `beed export
minari`, becomes a d3rlpy MDPDataset of the proprio state, and IQL's losses over 300 steps are
finite and fall. Runs in the interop venv (scripts/interop.sh), not in CI: d3rlpy needs the full
torch wheel. Needs the release `beed` (cargo build --release) or $BEED_BIN."""
import os
import subprocess
import sys

import numpy as np
from beed_data import collect

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BEED = os.environ.get("BEED_BIN", os.path.join(ROOT, "target", "release", "beed"))
EPISODES, LENGTH = 8, 20


def beed(*args):
    subprocess.run([BEED, *args], check=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_iql_trains_from_a_minari_export_and_its_losses_fall(tmp_path):
    data, out = tmp_path / "data", tmp_path / "minari"
    collect(BEED, data, "dx", EPISODES, LENGTH, 3)
    # The exporter runs in this venv's Python, which has minari and pyarrow too.
    beed("export", "minari", str(data), "dx", str(out), "--python", sys.executable)

    os.environ["MINARI_DATASETS_PATH"] = str(out)
    import d3rlpy
    import minari

    episodes = list(minari.load_dataset("beed/drawer/dx-v1").iterate_episodes())
    assert len(episodes) == EPISODES
    assert all(len(e.observations["state"]) == LENGTH + 1 for e in episodes)
    # MDPDataset holds one observation per action: the final one (T + 1) has no slot, and d3rlpy
    # drops the last transition of a truncated episode, whose next observation it lacks.
    dataset = d3rlpy.dataset.MDPDataset(
        observations=np.concatenate([e.observations["state"][:-1] for e in episodes]),
        actions=np.concatenate([e.actions for e in episodes]),
        rewards=np.concatenate([e.rewards for e in episodes]),
        terminals=np.concatenate([e.terminations for e in episodes]),
        timeouts=np.concatenate([e.truncations for e in episodes]),
    )
    assert dataset.size() == EPISODES
    assert dataset.transition_count == EPISODES * (LENGTH - 1)

    d3rlpy.seed(0)
    iql = d3rlpy.algos.IQLConfig(batch_size=64).create(device="cpu:0")
    history = iql.fit(dataset, n_steps=300, n_steps_per_epoch=100, show_progress=False,
                      logger_adapter=d3rlpy.logging.NoopAdapterFactory())
    (_, first), (_, last) = history[0], history[-1]
    print(f"IQL on {dataset.transition_count} transitions: critic_loss {first['critic_loss']:.3g} "
          f"→ {last['critic_loss']:.3g}, actor_loss {first['actor_loss']:.3g} → {last['actor_loss']:.3g}")
    for _, m in history:
        assert all(np.isfinite(m[k]) for k in ("critic_loss", "q_loss", "v_loss", "actor_loss")), m
    assert last["critic_loss"] < 0.5 * first["critic_loss"], (first, last)
    assert last["actor_loss"] < first["actor_loss"], (first, last)
