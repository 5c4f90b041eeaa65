//! `beed learn`: the learner of a one-learner, many-collector job. It follows the dataset that
//! collectors (`beed collect --learner <this run>`) write, trains the method's models on every
//! committed episode in the order it finds them (commit stamp order among those found at
//! once), `updates_per_episode` updates per episode as `beed collect` does, and publishes the
//! weights after each as a model snapshot (`schema::snapshot`, seq = episodes trained on).
//!
//! With one collector and `max_policy_lag = 0` this is `beed collect` split in two: the same
//! replay, schedule, seeds and therefore the same models, episodes and losses
//! (`tests/tests/learner.rs`). The order it trained in is kept in `trained.json` (written
//! before each checkpoint), so a resumed learner rebuilds exactly the replay it had.

use crate::collect::control::RunControl;
use crate::collect::metrics::{self, EpisodeRow};
use crate::collect::session::Models;
use crate::location::DataDir;
use crate::runs::{checkpoint, now_unix, RunDir, RunState, RunStatus};
use anyhow::{Context, Result};
use bee::{EpisodeData, Replay};
use schema::WriterInfo;
use std::time::{Duration, Instant};

/// How often the learner looks for newly committed episodes when it has none.
const POLL: Duration = Duration::from_millis(20);

/// Runs (or resumes) the learner run in `run` until it has trained on `episodes` episodes or
/// is asked to stop; `on_row` sees each trained episode's row. Returns the final state.
pub fn run(
    data: &DataDir,
    run: &RunDir,
    control: &RunControl,
    on_row: &mut dyn FnMut(&EpisodeRow),
) -> Result<RunState> {
    let cfg = run.config()?;
    anyhow::ensure!(
        cfg.learner.is_none(),
        "run {} acts with learner {:?}'s snapshots: a learner cannot follow another learner",
        cfg.run_id,
        cfg.learner
    );
    anyhow::ensure!(
        cfg.method.learns(),
        "method {} trains no models: it needs no learner",
        cfg.method.as_str()
    );
    let mut state = run.state()?.unwrap_or_else(|| RunState::pending(&cfg));
    let out = learn(data, run, &cfg, control, on_row, &mut state);
    if let Err(e) = &out {
        run.save_failure(&mut state, e);
    }
    out.map(|()| state)
}

fn learn(
    data: &DataDir,
    run: &RunDir,
    cfg: &crate::runs::config::RunConfig,
    control: &RunControl,
    on_row: &mut dyn FnMut(&EpisodeRow),
    state: &mut RunState,
) -> Result<()> {
    let (
        Models {
            spec, mut explorer, ..
        },
        writer,
    ) = Models::open(run, cfg, state, |spec| {
        data.open_writer(
            &cfg.dataset,
            spec,
            WriterInfo::new("beed-learn", env!("CARGO_PKG_VERSION")),
        )
    })?;
    let snaps = data.snapshots(&cfg.run_id)?;
    snaps.set_run_models(&schema::snapshot::RunModels {
        kind: "learner".into(),
        keep_snapshots: None,
    })?;
    // Where it stopped: the checkpoint's count, and the episodes it trained on, in order.
    let mut n = match checkpoint::find(run) {
        Some((dir, n)) => {
            explorer
                .load(&dir)
                .with_context(|| format!("restoring the checkpoint in {}", dir.display()))?;
            n
        }
        None => 0,
    };
    let mut trained = read_trained(run)?;
    anyhow::ensure!(
        trained.len() >= n,
        "{}: lists {} episodes, the checkpoint counts {n}",
        trained_path(run).display(),
        trained.len()
    );
    trained.truncate(n);
    let (h, w) = (spec.image.height as usize, spec.image.width as usize);
    let mut replay = Replay::new(
        explorer.config().recent_episodes,
        h * w * 3,
        spec.action_dim(),
    );
    for u in &trained[n.saturating_sub(replay.capacity())..] {
        replay.push(episode_data(&writer.read_committed(u)?.episode)?.0);
    }
    let mut rows = metrics::load_and_truncate(&run.metrics_csv(), n)?;
    publish(run, &snaps, &explorer, n)?;
    state.status = RunStatus::Running;
    state.episodes_done = n;
    state.error = None;
    run.save_state(state)?;
    tracing::info!(run = %cfg.run_id, from = n, total = cfg.episodes, dataset = %cfg.dataset, "learning");
    let mut seen: std::collections::HashSet<uuid::Uuid> = trained.iter().copied().collect();
    let (mut busy, t0) = (0.0f64, Instant::now());
    while n < cfg.episodes {
        if control.mode().is_some() {
            break;
        }
        let mut new = Vec::new();
        for u in writer.committed_uuids()? {
            if !seen.contains(&u) {
                new.push(writer.read_committed(&u)?);
            }
        }
        if new.is_empty() {
            std::thread::sleep(POLL);
            continue;
        }
        new.sort_by(|a, b| {
            (a.stamp.unix_ms, &a.stamp.writer, a.stamp.seq).cmp(&(
                b.stamp.unix_ms,
                &b.stamp.writer,
                b.stamp.seq,
            ))
        });
        for raw in new.into_iter().take(cfg.episodes - n) {
            let tb = Instant::now();
            let uuid = raw.episode.meta.uuid;
            let (data_i, mean_reward) = episode_data(&raw.episode)?;
            replay.push(data_i);
            let tt = Instant::now();
            let stats = explorer.train(&replay, n + 1);
            let train_s = tt.elapsed().as_secs_f64();
            let tk = Instant::now();
            checkpoint::prepare(run, n + 1, |d| Ok(explorer.save(d)?))?;
            trained.push(uuid);
            seen.insert(uuid);
            write_trained(run, &trained)?;
            let row = EpisodeRow {
                train_s,
                checkpoint_s: tk.elapsed().as_secs_f64(),
                ..EpisodeRow::trained(n, mean_reward, &stats)
            };
            metrics::append(&run.metrics_csv(), &row)?;
            run.push("metrics.csv")?;
            checkpoint::publish(run, n + 1)?;
            n += 1;
            publish(run, &snaps, &explorer, n)?;
            rows.push(row.clone());
            busy += tb.elapsed().as_secs_f64();
            state.episodes_done = n;
            state.updated_unix = now_unix();
            run.save_state(state)?;
            on_row(&row);
        }
    }
    if !rows.is_empty() {
        metrics::write_charts(run, &crate::collect::chart_label(cfg), &rows, false)?;
    }
    let wall = t0.elapsed().as_secs_f64();
    tracing::info!(
        run = %cfg.run_id, trained = n,
        busy_fraction = if wall > 0.0 { busy / wall } else { 0.0 },
        "learner stopped"
    );
    state.status = if n >= cfg.episodes {
        RunStatus::Finished
    } else {
        RunStatus::Stopped
    };
    state.updated_unix = now_unix();
    run.save_state(state)?;
    Ok(())
}

/// Publishes the explorer's weights as the snapshot trained on `n` episodes.
fn publish(
    run: &RunDir,
    snaps: &schema::Snapshots,
    explorer: &bee::Explorer,
    n: usize,
) -> Result<()> {
    let dir = run.policy_dir();
    let _ = std::fs::remove_dir_all(&dir);
    explorer.save_policy(&dir)?;
    let (id, moved) = snaps.publish(n as u64, &dir)?;
    tracing::debug!(snapshot = %id, moved, "published");
    Ok(())
}

/// An episode as the replay buffer holds it (T + 1 frames, T actions), and its mean reward.
fn episode_data(e: &schema::Episode) -> Result<(EpisodeData, f32)> {
    let last = e.final_observation.as_ref().with_context(|| {
        format!(
            "episode {} predates stored final observations: a learner needs each episode's last transition",
            e.meta.uuid
        )
    })?;
    let mut frames: Vec<u8> = e
        .steps
        .iter()
        .flat_map(|s| s.image.iter().copied())
        .collect();
    frames.extend_from_slice(&last.image);
    let actions = e
        .steps
        .iter()
        .flat_map(|s| s.action.iter().copied())
        .collect();
    let mean = e.steps.iter().map(|s| s.reward).sum::<f32>() / e.len().max(1) as f32;
    Ok((EpisodeData { frames, actions }, mean))
}

fn trained_path(run: &RunDir) -> std::path::PathBuf {
    run.path.join("trained.json")
}

fn read_trained(run: &RunDir) -> Result<Vec<uuid::Uuid>> {
    let p = trained_path(run);
    if !p.exists() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not a list of uuids", p.display()))
}

fn write_trained(run: &RunDir, trained: &[uuid::Uuid]) -> Result<()> {
    crate::runs::write_atomic(&trained_path(run), &serde_json::to_vec(trained)?)?;
    run.push("trained.json")
}

/// Runs `beed learn` in the foreground, with a progress bar; Ctrl-C stops after the episode
/// in training.
pub fn command(a: crate::collect::args::CollectArgs) -> Result<()> {
    anyhow::ensure!(
        a.learner.is_none(),
        "--learner is for the collectors; the learner is the run `beed learn` starts"
    );
    let run = crate::collect::cli::open_run(&a)?;
    let cfg = run.config()?;
    let control = std::sync::Arc::new(RunControl::default());
    let c2 = control.clone();
    crate::collect::cli::ctrlc_stop(move || {
        c2.request_stop(crate::collect::control::StopMode::Finish)
    });
    println!(
        "learner {}  ({} on {}, {} episodes) following dataset '{}'; snapshots: {}/models/{}/",
        cfg.run_id,
        cfg.method.as_str(),
        cfg.domain,
        cfg.episodes,
        cfg.dataset,
        a.data_dir,
        cfg.run_id
    );
    let bar = indicatif::ProgressBar::new(cfg.episodes as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} trained  {msg}",
        )
        .expect("template"),
    );
    let state = self::run(&a.data_dir, &run, &control, &mut |r| {
        bar.set_position(r.episode as u64 + 1);
        bar.set_message(format!("train {:.1}s", r.train_s));
    })?;
    bar.finish();
    println!(
        "learner {}: {:?}, trained on {} of {} episodes\n  metrics: {}",
        state.run_id,
        state.status,
        state.episodes_done,
        state.episodes_total,
        run.metrics_csv().display()
    );
    Ok(())
}
