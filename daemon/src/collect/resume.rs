//! Where a (re)started run stands: the models from the newest checkpoint, the replay buffer as
//! the live run held it (read back from the dataset), the metrics rows up to the checkpoint, and
//! on a robot the episodes committed after it, trained on as the uninterrupted run would have.

use super::metrics::{self, EpisodeRow};
use super::provenance;
use crate::location::DataDir;
use crate::runs::config::RunConfig;
use crate::runs::{checkpoint, RunDir, RunState};
use anyhow::{Context, Result};
use bee::{EpisodeData, Explorer, Replay};
use schema::Writer;

/// One committed episode read back: run index, replay data, mean reward.
type Committed = (usize, EpisodeData, f32);

/// What [`committed_episodes`] could not restore exactly, said once in the log and the state.
const INEXACT_RESUME: &str = "this dataset predates stored final observations: the resumed \
    replay buffer lacks each old episode's last transition, so this run will not repeat an \
    uninterrupted one exactly (the data already committed is intact)";

/// The run restored.
pub(super) struct Restored {
    /// The first episode this session collects.
    pub start: usize,
    /// The replay buffer after training on episode `start − 1`.
    pub replay: Replay,
    /// The metrics rows of episodes `0..start`.
    pub rows: Vec<EpisodeRow>,
}

/// Restores `explorer` and the buffer of the run in `run` from its checkpoint and dataset.
pub(super) fn restore(
    data: &DataDir,
    run: &RunDir,
    cfg: &RunConfig,
    writer: &mut Writer,
    explorer: &mut Explorer,
    state: &mut RunState,
    replay: Replay,
) -> Result<Restored> {
    let is_robot = cfg.robot.is_some();
    if cfg.learner.is_some() {
        // A collector of a learner trains nothing: its checkpoint only counts its episodes,
        // and its models come from the learner's snapshots.
        let start = checkpoint::find(run).map_or(0, |(_, n)| n);
        let rows = metrics::load_and_truncate(&run.metrics_csv(), start)?;
        if run.metrics_csv().exists() {
            run.push("metrics.csv")?;
        }
        return Ok(Restored {
            start,
            replay,
            rows,
        });
    }
    let start = match checkpoint::find(run) {
        Some((dir, n)) => {
            explorer
                .load(&dir)
                .with_context(|| format!("restoring the checkpoint in {}", dir.display()))?;
            n
        }
        None => 0,
    };
    // A robot never repeats an episode: one committed just before a crash, ahead of its
    // checkpoint, is kept rather than collected again, and trained on below exactly as the
    // uninterrupted run would have. (A sim episode is collected again: the same seeds and
    // models give the same episode, and its commit is idempotent.)
    let trained = start;
    let mut start = start;
    if is_robot {
        while writer.is_committed(&super::episode::episode_uuid(&cfg.run_id, start as u64))? {
            start += 1;
        }
        if start > trained {
            tracing::warn!(
                run = %cfg.run_id, from = trained, to = start,
                "episodes were committed after the last checkpoint; training on them and going on"
            );
        }
    }
    // The buffer as the live run held it after training on episode `trained − 1`: its most
    // recent `recent` episodes, complete with their final observations.
    let mut replay = replay;
    let from = trained.saturating_sub(replay.capacity());
    // One read of the dataset gives both the buffer's episodes and those ahead of the checkpoint.
    let (episodes, exact) =
        committed_episodes(writer, data, &cfg.dataset, &cfg.run_id, from..start)?;
    let (held, ahead): (Vec<_>, Vec<_>) = episodes.into_iter().partition(|e| e.0 < trained);
    for (_, e, _) in held {
        replay.push(e);
    }
    if !exact {
        tracing::warn!(run = %cfg.run_id, "{INEXACT_RESUME}");
        state.add_warning(INEXACT_RESUME);
    }
    let mut rows = metrics::load_and_truncate(&run.metrics_csv(), trained)?;
    if run.metrics_csv().exists() {
        run.push("metrics.csv")?;
    }
    for (j, e, mean_reward) in ahead {
        replay.push(e);
        let stats = explorer.train(&replay, j + 1);
        checkpoint::prepare(run, j + 1, |d| Ok(explorer.save(d)?))?;
        // Nothing measures interaction on a robot; the timings were lost with the crash.
        let row = EpisodeRow::trained(j, mean_reward, &stats);
        rows.push(row.clone());
        metrics::append(&run.metrics_csv(), &row)?;
        run.push("metrics.csv")?;
        checkpoint::publish(run, j + 1)?;
    }
    Ok(Restored {
        start,
        replay,
        rows,
    })
}

/// This run's committed episodes with index in `range`, as the replay buffer holds them, with
/// each one's run index and mean reward, read back from the dataset (cutting a version first if
/// some are not yet published). The second value is false when some episode predates stored
/// final observations: it then gives T − 1 transitions where the live buffer held T, and a
/// resume cannot be exact.
fn committed_episodes(
    writer: &mut Writer,
    data: &DataDir,
    dataset: &str,
    run_id: &str,
    range: std::ops::Range<usize>,
) -> Result<(Vec<Committed>, bool)> {
    if range.is_empty() {
        return Ok((Vec::new(), true));
    }
    if writer.pending_count()? > 0 {
        writer.cut_version(provenance(run_id, "resume", serde_json::Value::Null, None))?;
    }
    if writer.current_version().is_none() {
        return Ok((Vec::new(), true));
    }
    let reader = data.open_reader(dataset)?;
    let mut out = Vec::new();
    let mut exact = true;
    for e in reader
        .episodes()
        .iter()
        .filter(|e| e.meta.run_id == run_id && range.contains(&(e.meta.run_episode_index as usize)))
    {
        let steps = reader.episode_steps(e.episode_index)?;
        let last = reader.final_observation(e.episode_index)?;
        exact &= last.is_some();
        let mut frames: Vec<u8> = steps.iter().flat_map(|s| s.image.iter().copied()).collect();
        let acted = match &last {
            Some(f) => {
                frames.extend_from_slice(&f.image);
                steps.len()
            }
            // Without the final observation the last action has no outcome.
            None => steps.len().saturating_sub(1),
        };
        if acted == 0 {
            continue;
        }
        let actions = steps[..acted]
            .iter()
            .flat_map(|s| s.action.iter().copied())
            .collect();
        let mean_reward = steps.iter().map(|s| s.reward).sum::<f32>() / steps.len() as f32;
        let index = e.meta.run_episode_index as usize;
        out.push((index, EpisodeData { frames, actions }, mean_reward));
    }
    Ok((out, exact))
}
