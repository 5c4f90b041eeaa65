//! The collection loop: drive an env with an explorer, commit every episode through `schema`,
//! train between episodes, checkpoint, and resume where a run stopped.
//!
//! Per episode `i`: reseed (so a resumed run repeats what an uninterrupted one would do), collect,
//! commit (idempotent: the episode uuid is derived from run id and index), cut a version every
//! `version_every` episodes, train, checkpoint (atomic folder swap), append a metrics row, and
//! save the run state. A crash anywhere loses at most the episode in flight.

pub mod backend;
pub mod control;
pub mod episode;
pub mod examples;
pub mod metrics;
pub mod strip;

use crate::location::DataDir;
use crate::runs::config::RunConfig;
use crate::runs::{now_unix, RunDir, RunState, RunStatus};
use anyhow::{anyhow, Context, Result};
use bee::{EpisodeData, Explorer, Replay};
use control::{RunControl, StopMode};
use metrics::EpisodeRow;
use schema::{Provenance, Writer, WriterInfo};
use std::path::Path;
use std::time::Instant;

/// What the loop reports while it runs.
#[derive(Clone, Debug, serde::Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum RunEvent {
    /// The run (re)started at `episode`.
    Started {
        /// First episode index this session collects.
        episode: usize,
        /// Episodes asked for.
        total: usize,
    },
    /// An episode was committed and trained on.
    Episode(Box<EpisodeRow>),
    /// A dataset version was cut.
    Version {
        /// The version id.
        version: String,
        /// Episodes it added.
        new_episodes: u64,
    },
}

fn checkpoint_meta(dir: &Path) -> Option<usize> {
    let text = std::fs::read_to_string(dir.join("meta.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()?
        .get("episodes_done")?
        .as_u64()
        .map(|v| v as usize)
}

/// Writes the checkpoint after `episodes_done` episodes to `checkpoint.tmp`, fsynced; nothing
/// refers to it until [`publish_checkpoint`].
fn prepare_checkpoint(run: &RunDir, explorer: &Explorer, episodes_done: usize) -> Result<()> {
    let tmp = run.checkpoint().with_extension("tmp");
    let _ = std::fs::remove_dir_all(&tmp);
    explorer.save(&tmp)?;
    let meta = serde_json::json!({ "episodes_done": episodes_done });
    crate::runs::write_atomic(&tmp.join("meta.json"), meta.to_string().as_bytes())?;
    for e in std::fs::read_dir(&tmp)? {
        std::fs::File::open(e?.path())?.sync_all()?;
    }
    Ok(())
}

/// Swaps the prepared checkpoint in (`checkpoint` → `checkpoint.old`, `checkpoint.tmp` →
/// `checkpoint`; a crash in between leaves `.old`, which [`find_checkpoint`] takes), and
/// mirrors it to the bucket when the run lives in one.
fn publish_checkpoint(run: &RunDir, episodes_done: usize) -> Result<()> {
    let dir = run.checkpoint();
    let (tmp, old) = (dir.with_extension("tmp"), dir.with_extension("old"));
    let _ = std::fs::remove_dir_all(&old);
    if dir.exists() {
        std::fs::rename(&dir, &old)?;
    }
    std::fs::rename(&tmp, &dir)?;
    std::fs::File::open(&run.path)?.sync_all()?;
    let _ = std::fs::remove_dir_all(&old);
    run.push_checkpoint(episodes_done)
}

/// Writes and swaps in the checkpoint after `episodes_done` episodes.
fn save_checkpoint(run: &RunDir, explorer: &Explorer, episodes_done: usize) -> Result<()> {
    prepare_checkpoint(run, explorer, episodes_done)?;
    publish_checkpoint(run, episodes_done)
}

/// Finds the newest complete checkpoint (a crash during the swap leaves `checkpoint.old`).
fn find_checkpoint(run: &RunDir) -> Option<(std::path::PathBuf, usize)> {
    let dir = run.checkpoint();
    [dir.clone(), dir.with_extension("old")]
        .into_iter()
        .find_map(|d| checkpoint_meta(&d).map(|n| (d, n)))
}

/// One committed episode read back: run index, replay data, mean reward.
type Committed = (usize, EpisodeData, f32);

/// This run's committed episodes with index in `range`, as the replay buffer holds them, with
/// each one's run index and mean reward, read back from the dataset (cutting a version first if some are not yet published). The second
/// value is false when some episode predates stored final observations: it then gives T − 1
/// transitions where the live buffer held T, and a resume cannot be exact.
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

/// What [`committed_episodes`] could not restore exactly, said once in the log and the state.
const INEXACT_RESUME: &str = "this dataset predates stored final observations: the resumed \
    replay buffer lacks each old episode's last transition, so this run will not repeat an \
    uninterrupted one exactly (the data already committed is intact)";

/// Test-only fault injection: `BEED_FAULT_ABORT_AFTER_COMMIT=<episode index>` aborts the process
/// right after that episode is committed, before its version cut, training and checkpoint, as a
/// `kill -9` there would.
fn fault_after_commit(index: usize) {
    fault("BEED_FAULT_ABORT_AFTER_COMMIT", index);
}

/// Test-only: aborts the process when the variable `var` holds `index`.
fn fault(var: &str, index: usize) {
    if std::env::var(var).ok().and_then(|v| v.parse().ok()) == Some(index) {
        std::process::abort();
    }
}

/// The reason, when `e` is (caused by) a robot that needs a person.
fn needs_human(e: &anyhow::Error) -> Option<String> {
    e.chain()
        .find_map(|c| match c.downcast_ref::<sim::EnvError>() {
            Some(sim::EnvError::NeedsHuman(why)) => Some(why.clone()),
            _ => None,
        })
}

fn provenance(
    run_id: &str,
    reason: &str,
    config: serde_json::Value,
    seed: Option<u64>,
) -> Provenance {
    Provenance {
        run_id: Some(run_id.to_string()),
        config,
        seed,
        git_rev: Some(env!("BEED_GIT_REV").to_string()),
        reason: reason.to_string(),
    }
}

/// Runs (or resumes) the run in `run`, until it has every episode or is asked to stop.
/// `on_event` sees progress. Returns the final state, which is also saved in the run folder.
pub fn run(
    data: &DataDir,
    run: &RunDir,
    control: &RunControl,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunState> {
    let cfg = run.config()?;
    let mut state = run.state()?.unwrap_or_else(|| RunState::pending(&cfg));
    match run_inner(data, run, &cfg, control, on_event, &mut state) {
        Ok(()) => Ok(state),
        Err(e) => {
            state.status = RunStatus::Failed;
            state.error = Some(format!("{e:#}"));
            state.updated_unix = now_unix();
            let _ = run.save_state(&state);
            Err(e)
        }
    }
}

fn run_inner(
    data: &DataDir,
    run: &RunDir,
    cfg: &RunConfig,
    control: &RunControl,
    on_event: &mut dyn FnMut(&RunEvent),
    state: &mut RunState,
) -> Result<()> {
    let bee_cfg = cfg.bee_config()?;
    let threads = bee::set_torch_threads(bee_cfg.torch_threads);
    let mut env = backend::Backend::open(&cfg.domain, &cfg.sim, cfg.robot.as_ref())?;
    let is_robot = cfg.robot.is_some();
    let spec = env.env().spec();
    let (h, w) = (spec.image.height as usize, spec.image.width as usize);
    let mut writer = data.open_writer(
        &cfg.dataset,
        &spec,
        WriterInfo::new("beed", env!("CARGO_PKG_VERSION")),
    )?;
    let ex = examples::for_run(
        &mut env,
        &run.examples(),
        cfg.examples_dir.as_deref(),
        cfg.examples,
        cfg.seed,
        cfg.example_style,
    )?;
    run.push_dir("examples")?;
    let recent = bee_cfg.recent_episodes;
    let mut explorer = Explorer::new(bee_cfg, (h, w), spec.action_dim(), ex.frames, cfg.seed)?;
    state.warning = explorer.precision_warning().map(str::to_string);
    if let Some(w) = &state.warning {
        tracing::warn!(run = %cfg.run_id, "{w}");
    }
    tracing::info!(
        run = %cfg.run_id,
        precision = explorer.precision().as_str(),
        threads,
        "models ready"
    );
    let start = match find_checkpoint(run) {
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
        while writer.is_committed(&episode::episode_uuid(&cfg.run_id, start as u64))? {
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
    let mut replay = Replay::new(recent, h * w * 3, spec.action_dim());
    let from = trained.saturating_sub(replay.capacity());
    // One read of the dataset gives both the buffer's episodes and those ahead of the checkpoint.
    let (episodes, exact) =
        committed_episodes(&mut writer, data, &cfg.dataset, &cfg.run_id, from..start)?;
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
        prepare_checkpoint(run, &explorer, j + 1)?;
        // Nothing measures interaction on a robot; the timings were lost with the crash.
        let row = EpisodeRow::trained(j, mean_reward, &stats);
        rows.push(row.clone());
        metrics::append(&run.metrics_csv(), &row)?;
        run.push("metrics.csv")?;
        publish_checkpoint(run, j + 1)?;
    }
    let config_json = serde_json::to_value(cfg)?;
    state.status = RunStatus::Running;
    state.episodes_done = start;
    state.error = None;
    state.updated_unix = now_unix();
    run.save_state(state)?;
    on_event(&RunEvent::Started {
        episode: start,
        total: cfg.episodes,
    });
    tracing::info!(run = %cfg.run_id, start, total = cfg.episodes, "collecting");

    let mut stop = None;
    let mut paused: Option<String> = None;
    for i in start..cfg.episodes {
        if let Some(m) = control.mode() {
            stop = Some(m);
            break;
        }
        // E.g. the daemon's free-space reserve: failing here, between episodes, leaves every
        // committed episode intact (the next open of the dataset publishes any not yet cut).
        control
            .preflight()
            .map_err(|e| anyhow!("before episode {i}: {e}"))?;
        explorer.begin_episode(i as u64);
        let id = episode::EpisodeIdentity {
            run_id: &cfg.run_id,
            method: cfg.method.as_str(),
            task: &cfg.task,
            index: i as u64,
            seed: cfg.seed.wrapping_add(i as u64),
        };
        let c = match episode::collect(&mut env, &mut explorer, &id, cfg.episode_length, control) {
            Ok(Some(c)) => c,
            Ok(None) => {
                stop = Some(StopMode::Abandon);
                break;
            }
            Err(e) => match needs_human(&e) {
                Some(why) => {
                    paused = Some(why);
                    break;
                }
                None => return Err(e),
            },
        };
        let tc = Instant::now();
        writer
            .commit_episode(&c.episode)
            .context("committing the episode")?;
        fault_after_commit(i);
        // A picture for people: a failure to draw it never stops the run.
        if let Err(e) = write_strip(run, &c.episode, writer.spec()) {
            tracing::warn!(run = %cfg.run_id, error = %format!("{e:#}"), "could not write last-episode.png");
        }
        if (i + 1) % cfg.version_every == 0 {
            let cut = writer.cut_version(provenance(
                &cfg.run_id,
                &format!("every {} episodes", cfg.version_every),
                config_json.clone(),
                Some(cfg.seed),
            ))?;
            state.last_version = Some(cut.version.to_string());
            on_event(&RunEvent::Version {
                version: cut.version.to_string(),
                new_episodes: cut.new_episodes,
            });
        }
        let commit_s = tc.elapsed().as_secs_f64();
        let mean_reward =
            c.episode.steps.iter().map(|s| s.reward).sum::<f32>() / c.episode.len() as f32;
        if let Some(why) = c.paused {
            // Committed as truncated; the checkpoint must count it, or a resume would collect
            // index i again under the same episode uuid.
            save_checkpoint(run, &explorer, i + 1)?;
            state.episodes_done = i + 1;
            paused = Some(why);
            break;
        }
        replay.push(EpisodeData {
            frames: c.frames,
            actions: c.actions,
        });
        let tt = Instant::now();
        let stats = explorer.train(&replay, i + 1);
        let train_s = tt.elapsed().as_secs_f64();
        let tk = Instant::now();
        prepare_checkpoint(run, &explorer, i + 1)?;
        let checkpoint_s = tk.elapsed().as_secs_f64();
        let mut row = EpisodeRow {
            interaction: c.interaction.map(u8::from),
            moved_released: c.moved_released.map(u8::from),
            progress_m: c.progress_m,
            plan_s: c.plan_s,
            step_s: c.step_s,
            train_s,
            commit_s,
            checkpoint_s,
            ..EpisodeRow::trained(i, mean_reward, &stats)
        };
        rows.push(row.clone());
        row.interaction_rate_100 = metrics::rate_100(&rows);
        *rows.last_mut().expect("just pushed") = row.clone();
        // The row goes in before the checkpoint that counts its episode: a crash between the
        // two leaves the row ahead of the checkpoint, which the resume drops and collects
        // again; the other order could leave a checkpointed episode without its row.
        metrics::append(&run.metrics_csv(), &row)?;
        run.push("metrics.csv")?;
        fault("BEED_FAULT_ABORT_BEFORE_CHECKPOINT", i);
        publish_checkpoint(run, i + 1)?;
        // Each warning goes to the log once, when it first holds, and stays in state.json.
        let health = [
            (
                cfg.method == bee::Method::Bee && metrics::discriminators_at_chance(&rows),
                metrics::DISCRIMINATORS_AT_CHANCE,
            ),
            (metrics::encoder_dead(&rows), metrics::ENCODER_DEAD),
        ];
        for (holds, msg) in health {
            if holds && !state.warning.as_deref().is_some_and(|w| w.contains(msg)) {
                tracing::warn!(run = %cfg.run_id, episode = i, "{msg}");
                state.add_warning(msg);
            }
        }
        if (i + 1) % 10 == 0 {
            metrics::write_charts(run, &chart_label(cfg), &rows, !is_robot)?;
        }
        state.episodes_done = i + 1;
        state.interaction_rate_100 = (!is_robot).then_some(row.interaction_rate_100);
        state.updated_unix = now_unix();
        run.save_state(state)?;
        on_event(&RunEvent::Episode(Box::new(row)));
    }
    let reason = match (&paused, stop) {
        (Some(_), _) => "paused: the robot needs a person",
        (None, Some(_)) => "stop",
        (None, None) => "end of run",
    };
    // A run stopped before its first episode into a new dataset has nothing to publish: that
    // is a stop, not a failure (cut_version would fail with `Empty`).
    if writer.episode_count()? > 0 {
        let cut =
            writer.cut_version(provenance(&cfg.run_id, reason, config_json, Some(cfg.seed)))?;
        if cut.created {
            on_event(&RunEvent::Version {
                version: cut.version.to_string(),
                new_episodes: cut.new_episodes,
            });
        }
    }
    if writer.current_version().is_some() {
        state.last_version = writer.current_version().map(|v| v.to_string());
    }
    if !rows.is_empty() {
        metrics::write_charts(run, &chart_label(cfg), &rows, !is_robot)?;
    }
    if let Some(why) = paused {
        // Stop the arm before anyone walks up to it (the bridge's watchdog would too).
        let _ = env.stop();
        tracing::warn!(run = %cfg.run_id, reason = %why, "run paused: the robot needs a person");
        state.status = RunStatus::Paused;
        state.error = Some(format!(
            "paused: {why}. Committed episodes are safe; resume the run when it is fixed"
        ));
    } else {
        state.status = if state.episodes_done >= cfg.episodes {
            RunStatus::Finished
        } else {
            RunStatus::Stopped
        };
    }
    state.updated_unix = now_unix();
    run.save_state(state)?;
    Ok(())
}

/// The legend label of a run's charts: method and domain.
pub fn chart_label(cfg: &RunConfig) -> String {
    format!("{} ({})", cfg.method.as_str(), cfg.domain)
}

/// Replaces the run's `last-episode.png` with a strip of `ep`'s frames (and mirrors it).
fn write_strip(run: &RunDir, ep: &schema::Episode, spec: &schema::EnvSpec) -> Result<()> {
    let frames: Vec<&[u8]> = ep.steps.iter().map(|s| s.image.as_slice()).collect();
    let (w, h) = (spec.image.width as usize, spec.image.height as usize);
    let png = strip::encode(&frames, w, h)?;
    crate::runs::write_atomic(&run.last_frames(), &png)?;
    run.push("last-episode.png")
}
