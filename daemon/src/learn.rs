//! `beed learn`: the learner of a one-learner, many-collector job. It follows the dataset that
//! collectors (`beed collect --learner <this run>`) write, trains the method's models on every
//! committed episode in the order it finds them (commit stamp order among those found at
//! once), `updates_per_episode` updates per episode as `beed collect` does, and publishes the
//! weights after each as a model snapshot (`schema::snapshot`, seq = episodes trained on).
//!
//! With one collector and `max_policy_lag = 0` this is `beed collect` split in two: the same
//! replay, schedule, seeds and therefore the same models, episodes and losses
//! (`daemon/tests/integration/learner.rs`). The order it trained in is kept in `trained.json`
//! (written before each checkpoint), so a resumed learner rebuilds exactly the replay it had.

use crate::collect::charts;
use crate::collect::control::RunControl;
use crate::collect::metrics::{self, EpisodeRow};
use crate::collect::session::Models;
use crate::collect::RunEvent;
use crate::location::DataDir;
use crate::runs::config::Role;
use crate::runs::{checkpoint, now_unix, LearnerState, RunDir, RunState, RunStatus};
use anyhow::{Context, Result};
use bee::{EpisodeData, Replay};
use schema::WriterInfo;
use std::collections::{HashSet, VecDeque};
use std::time::{Duration, Instant};

/// How often the learner looks for newly committed episodes when it has none.
const POLL: Duration = Duration::from_millis(20);

/// Runs (or resumes) the learner run in `run` until it has trained on `episodes` episodes or
/// is asked to stop; `on_event` sees `Started` once its models are ready, then each trained
/// episode's row (as `beed collect`'s loop reports them). Returns the final state.
pub fn run(
    data: &DataDir,
    run: &RunDir,
    control: &RunControl,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunState> {
    let cfg = run.config()?;
    anyhow::ensure!(
        cfg.role == Role::Learner,
        "run {} is a {}: start it with `beed {}`",
        cfg.run_id,
        cfg.role.as_str(),
        cfg.role.command()
    );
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
    let out = learn(data, run, &cfg, control, on_event, &mut state);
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
    on_event: &mut dyn FnMut(&RunEvent),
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
            WriterInfo::new("beed-learn", env!("CARGO_PKG_VERSION"))
                .with_video(cfg.video.codec(cfg.robot.is_some())),
        )
    })?;
    let snaps = data.snapshots(&cfg.run_id)?;
    snaps.set_run_models(&schema::snapshot::RunModels {
        kind: "learner".into(),
        keep_snapshots: Some(cfg.keep_snapshots),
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
    let mut named = Named::new(&cfg.run_id);
    for u in &trained[n.saturating_sub(replay.capacity())..] {
        let raw = writer.read_committed(u)?;
        named.note(&raw.episode.meta);
        replay.push(episode_data(&raw.episode)?.0);
    }
    let mut rows = metrics::load_and_truncate(&run.metrics_csv(), n)?;
    let mut figures = Figures::new(publish(run, &snaps, &explorer, n)?);
    state.status = RunStatus::Running;
    state.episodes_done = n;
    state.error = None;
    run.save_state(state)?;
    on_event(&RunEvent::Started {
        episode: n,
        total: cfg.episodes,
    });
    tracing::info!(run = %cfg.run_id, from = n, total = cfg.episodes, dataset = %cfg.dataset, "learning");
    let mut seen: std::collections::HashSet<uuid::Uuid> = trained.iter().copied().collect();
    while n < cfg.episodes {
        if control.mode().is_some() {
            break;
        }
        let committed = writer.committed_uuids()?;
        let mut new = Vec::new();
        for u in &committed {
            if !seen.contains(u) {
                let raw = writer.read_committed(u)?;
                named.note(&raw.episode.meta);
                new.push(raw);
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
            let latest = publish(run, &snaps, &explorer, n)?;
            let pruned = snaps
                .prune(cfg.keep_snapshots, || named.ids(&writer))
                .context("pruning old snapshots")?;
            rows.push(row.clone());
            figures.episode(tb.elapsed().as_secs_f64(), latest, pruned.len());
            state.learner = Some(figures.state((committed.len() as u64).saturating_sub(n as u64)));
            state.episodes_done = n;
            state.updated_unix = now_unix();
            run.save_state(state)?;
            on_event(&RunEvent::Episode(Box::new(row)));
        }
    }
    if !rows.is_empty() {
        charts::write_charts(run, &crate::collect::chart_label(cfg), &rows, false)?;
    }
    let busy = figures.state(0);
    tracing::info!(
        run = %cfg.run_id, trained = n, busy_fraction = busy.busy_fraction,
        pruned = busy.pruned, "learner stopped"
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
) -> Result<schema::SnapshotId> {
    let dir = run.policy_dir();
    let _ = std::fs::remove_dir_all(&dir);
    explorer.save_policy(&dir)?;
    let (id, moved) =
        snaps.publish_with(n as u64, &dir, || crate::collect::faults::mid_publish(n))?;
    tracing::debug!(snapshot = %id, moved, "published");
    Ok(id)
}

/// The snapshots of this learner that committed episodes name (pruning keeps them), from
/// each episode's metadata, read once.
struct Named {
    run: String,
    by_episode: std::collections::HashMap<uuid::Uuid, Option<String>>,
}

impl Named {
    fn new(run: &str) -> Self {
        Self {
            run: run.to_string(),
            by_episode: Default::default(),
        }
    }

    fn note(&mut self, meta: &schema::EpisodeMeta) {
        let id = meta
            .policy
            .as_ref()
            .filter(|p| p.run == self.run)
            .map(|p| p.sha256.clone());
        self.by_episode.insert(meta.uuid, id);
    }

    /// Every id named by an episode committed now (reading the ones not seen yet).
    fn ids(&mut self, writer: &schema::Writer) -> schema::Result<HashSet<String>> {
        for u in writer.committed_uuids()? {
            if !self.by_episode.contains_key(&u) {
                let raw = writer.read_committed(&u)?;
                self.note(&raw.episode.meta);
            }
        }
        Ok(self.by_episode.values().flatten().cloned().collect())
    }
}

/// The learner's busy fraction (overall and over its last episodes) and snapshots.
struct Figures {
    t0: Instant,
    busy: f64,
    recent: VecDeque<(Instant, f64)>,
    latest: schema::SnapshotId,
    pruned: u64,
}

impl Figures {
    fn new(latest: schema::SnapshotId) -> Self {
        Self {
            t0: Instant::now(),
            busy: 0.0,
            recent: VecDeque::new(),
            latest,
            pruned: 0,
        }
    }

    /// One more episode trained, in `busy_s` seconds, published as `latest`.
    fn episode(&mut self, busy_s: f64, latest: schema::SnapshotId, pruned: usize) {
        self.busy += busy_s;
        self.recent.push_back((Instant::now(), busy_s));
        if self.recent.len() > LearnerState::WINDOW {
            self.recent.pop_front();
        }
        self.latest = latest;
        self.pruned += pruned as u64;
    }

    /// The state to report, with `backlog` committed episodes not trained on yet.
    fn state(&self, backlog: u64) -> LearnerState {
        let wall = self.t0.elapsed().as_secs_f64();
        // The window starts where the episode before its first one ended (or at the start).
        let recent_wall = match self.recent.len() {
            0 => 0.0,
            k if k < LearnerState::WINDOW => wall,
            _ => self.recent[0].0.elapsed().as_secs_f64() + self.recent[0].1,
        };
        let recent_busy: f64 = self.recent.iter().map(|r| r.1).sum();
        let frac = |b: f64, w: f64| if w > 0.0 { (b / w).min(1.0) } else { 0.0 };
        let recent_busy_fraction = frac(recent_busy, recent_wall);
        LearnerState {
            backlog,
            busy_fraction: frac(self.busy, wall),
            recent_busy_fraction,
            bottleneck: backlog > 0 && recent_busy_fraction >= LearnerState::BOTTLENECK_BUSY,
            latest_snapshot: Some(self.latest.clone()),
            pruned: self.pruned,
        }
    }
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
    let run = crate::collect::cli::open_run(&a, crate::runs::config::Role::Learner)?;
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
    let state = self::run(&a.data_dir, &run, &control, &mut |ev| {
        if let RunEvent::Episode(r) = ev {
            bar.set_position(r.episode as u64 + 1);
            bar.set_message(format!("train {:.1}s", r.train_s));
        }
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
