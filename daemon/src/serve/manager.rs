//! The run manager of `beed serve`: starts, resumes and stops runs, each on its own OS thread
//! (the env owns a GL context and is `!Send`, and libtorch work must never stall the async
//! runtime), fans their progress out to event subscribers, and enforces the concurrency limit
//! before a run touches anything (several runs may write one dataset: schema/DATASET.md).

use crate::collect::metrics::EpisodeRow;
use crate::collect::{self, control::RunControl, control::StopMode, RunEvent};
use crate::location::DataDir;
use crate::runs::config::RunConfig;
use crate::runs::{self, RunDir, RunState, RunStatus};
use crate::serve::config::DaemonConfig;
use crate::serve::storage::{self, Downloads};
use schema::store::{LocalStore, Store};
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{broadcast, oneshot, watch};

/// What an event subscriber receives.
#[derive(Clone, Debug)]
pub enum ServerEvent {
    /// Progress from the collection loop.
    Run(RunEvent),
    /// The run's thread ended; its final state.
    End(Box<RunState>),
}

/// Why a run operation was refused.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// No such run.
    #[error("{0}")]
    NotFound(String),
    /// It conflicts with the daemon's state (limit reached, dataset busy, wrong status).
    #[error("{0}")]
    Conflict(String),
    /// The daemon is shutting down.
    #[error("{0}")]
    Unavailable(String),
    /// The request names a bad value.
    #[error("{message}")]
    Invalid {
        /// The offending field, dotted (`sim.image.width`).
        field: Option<String>,
        /// What is wrong and what to do.
        message: String,
    },
    /// Something failed on the server side.
    #[error("{0:#}")]
    Internal(anyhow::Error),
}

/// A run as the API shows it: its saved state plus what only the live run knows.
#[derive(Clone, Debug, Serialize)]
pub struct RunView {
    /// `state.json` (status, episodes, dataset, error, interaction rate, last version).
    #[serde(flatten)]
    pub state: RunState,
    /// True while its thread runs in this daemon.
    pub active: bool,
    /// The stop requested so far (`finish` / `abandon`), while active.
    pub stop_requested: Option<&'static str>,
    /// Domain, method and preset of its config.
    pub domain: String,
    /// Exploration method.
    pub method: String,
    /// Model preset.
    pub preset: String,
    /// The newest `metrics.csv` row: losses and seconds of the last episode.
    pub last_episode: Option<EpisodeRow>,
    /// Wall seconds of the last episode (plan + step + train + commit + checkpoint).
    pub episode_seconds: Option<f64>,
}

struct Active {
    control: Arc<RunControl>,
    dataset: String,
    events: broadcast::Sender<ServerEvent>,
    last: Option<EpisodeRow>,
    /// Its thread saved `running` and began collecting, so a later final status on disk
    /// means it is ending (before, the disk still holds a resumed run's old status).
    started: bool,
}

/// Every run of the data location and the ones running now.
pub struct RunManager {
    data: DataDir,
    store: Arc<dyn Store>,
    cfg: DaemonConfig,
    downloads: Arc<Downloads>,
    active: Mutex<HashMap<String, Active>>,
    accepting: AtomicBool,
    running: watch::Sender<usize>,
    /// Every run's events, tagged with its id (`/v1/events`).
    all: broadcast::Sender<(String, ServerEvent)>,
}

/// Seconds after which a bucket's run that still says `running` is taken for dead.
pub const STALE_REMOTE_RUN_S: u64 = 15 * 60;

fn stop_name(m: StopMode) -> &'static str {
    match m {
        StopMode::Finish => "finish",
        StopMode::Abandon => "abandon",
    }
}

/// The last data row of a run's `metrics.csv`.
fn last_metrics_row(path: &Path) -> Option<EpisodeRow> {
    let mut rd = csv::Reader::from_path(path).ok()?;
    rd.deserialize::<EpisodeRow>().filter_map(|r| r.ok()).last()
}

pub use crate::runs::valid_name;

impl RunManager {
    /// Opens the run manager of `data`: runs whose state says `running` were cut off by a crash
    /// or a kill and become `interrupted` (resumable). With a bucket, the runs stored there
    /// that have no working copy here are pulled first (a daemon moved to a new machine gets
    /// its runs back), and a run that says `running` becomes `interrupted` only once its state
    /// is [`STALE_REMOTE_RUN_S`] old: it may be a collector alive on another machine.
    pub fn open(
        data: DataDir,
        cfg: DaemonConfig,
        downloads: Arc<Downloads>,
    ) -> anyhow::Result<Arc<Self>> {
        let store: Arc<dyn Store> = match &data {
            DataDir::Local(p) => Arc::new(LocalStore::new(p)),
            DataDir::Remote { store, .. } => store.clone(),
        };
        if let DataDir::Remote { .. } = &data {
            for id in store.list_dirs("runs/")? {
                let run = RunDir::in_data(&data, &id);
                if valid_name(&id) && !run.path.join("config.toml").exists() && run.exists()? {
                    tracing::info!(run = %id, "pulling the run folder from the bucket");
                    run.pull()?;
                }
            }
        }
        let remote = data.remote().is_some();
        for run in runs::list(&data)? {
            if let Ok(Some(mut st)) = run.state() {
                let age = runs::now_unix().saturating_sub(st.updated_unix);
                if st.status == RunStatus::Running && (!remote || age >= STALE_REMOTE_RUN_S) {
                    st.status = RunStatus::Interrupted;
                    st.updated_unix = runs::now_unix();
                    run.save_state(&st)?;
                    tracing::warn!(run = %st.run_id, episodes = st.episodes_done, "run was interrupted; resume it with POST /v1/runs/{{id}}/resume");
                }
            }
        }
        Ok(Arc::new(Self {
            data,
            store,
            cfg,
            downloads,
            active: Mutex::new(HashMap::new()),
            accepting: AtomicBool::new(true),
            running: watch::channel(0).0,
            all: broadcast::channel(1024).0,
        }))
    }

    /// The local folder: the data folder, or the working copy of a bucket (run folders,
    /// example sets).
    pub fn data_dir(&self) -> &Path {
        self.data.local_root()
    }

    /// The data location.
    pub fn data(&self) -> &DataDir {
        &self.data
    }

    /// The store holding the datasets (the data folder, or the bucket).
    pub fn store(&self) -> &Arc<dyn Store> {
        &self.store
    }

    /// The daemon settings.
    pub fn config(&self) -> &DaemonConfig {
        &self.cfg
    }

    /// The run writing dataset `name` in this daemon, if any.
    pub fn writer_of(&self, name: &str) -> Option<String> {
        let act = self.active.lock().expect("run manager lock");
        act.iter()
            .find(|(_, a)| a.dataset == name)
            .map(|(id, _)| id.clone())
    }

    /// Runs active now.
    pub fn active_count(&self) -> usize {
        self.active.lock().expect("run manager lock").len()
    }

    /// One run's view (blocking: reads its files).
    pub fn view(&self, id: &str) -> Result<RunView, RunError> {
        let missing = || RunError::NotFound(format!("no run '{id}': GET /v1/runs lists them"));
        if !valid_name(id) {
            return Err(missing());
        }
        let run = RunDir::in_data(&self.data, id);
        if !run.path.join("config.toml").is_file() {
            return Err(missing());
        }
        let cfg = run.config().map_err(RunError::Internal)?;
        let state = run
            .state()
            .map_err(RunError::Internal)?
            .unwrap_or_else(|| RunState::pending(&cfg));
        let (active, stop_requested, live) = {
            let act = self.active.lock().expect("run manager lock");
            match act.get(id) {
                Some(a) => (true, a.control.mode().map(stop_name), a.last.clone()),
                None => (false, None, None),
            }
        };
        let last = live.or_else(|| last_metrics_row(&run.metrics_csv()));
        Ok(RunView {
            episode_seconds: last
                .as_ref()
                .map(|r| r.plan_s + r.step_s + r.train_s + r.commit_s + r.checkpoint_s),
            last_episode: last,
            state,
            active,
            stop_requested,
            domain: cfg.domain,
            method: cfg.method.as_str().to_string(),
            preset: format!("{:?}", cfg.preset).to_lowercase(),
        })
    }

    /// The model snapshots run `id` published (a learner's; empty for any other run), the ones
    /// it pruned, and which snapshot each of its collectors acts with (blocking).
    pub fn snapshots(&self, id: &str) -> Result<serde_json::Value, RunError> {
        self.view(id)?;
        let snaps = self.data.snapshots(id).map_err(RunError::Internal)?;
        let read = || -> schema::Result<serde_json::Value> {
            Ok(serde_json::json!({
                "run": id,
                "models": snaps.run_models()?,
                "latest": snaps.latest()?,
                "snapshots": snaps.list()?,
                "pruned": snaps.pruned()?,
                "acting": snaps.leases()?,
            }))
        };
        read().map_err(|e| RunError::Internal(e.into()))
    }

    /// Every run, sorted by id (blocking).
    pub fn list(&self) -> Result<Vec<RunView>, RunError> {
        let dirs = runs::list(&self.data).map_err(RunError::Internal)?;
        Ok(dirs
            .iter()
            .filter_map(|d| self.view(&d.id()).ok())
            .collect())
    }

    /// Waits (at most a minute) while every slot is taken and one of its runs has already saved
    /// its last status: that run is only pruning versions and sending its end event, so a
    /// client that saw `finished` and starts the next run gets a slot rather than a 409.
    async fn wait_for_ending_runs(&self) {
        let mut rx = self.running.subscribe();
        let _ = tokio::time::timeout(Duration::from_secs(60), async {
            while self.slot_held_by_ending_run() {
                if rx.changed().await.is_err() {
                    return;
                }
            }
        })
        .await;
    }

    fn slot_held_by_ending_run(&self) -> bool {
        let ids: Vec<String> = {
            let act = self.active.lock().expect("run manager lock");
            if act.len() < self.cfg.max_concurrent_runs {
                return false;
            }
            act.iter()
                .filter(|(_, a)| a.started)
                .map(|(id, _)| id.clone())
                .collect()
        };
        ids.iter().any(|id| {
            matches!(
                RunDir::in_data(&self.data, id).state(),
                Ok(Some(s)) if !matches!(s.status, RunStatus::Pending | RunStatus::Running)
            )
        })
    }

    /// Checks the limit and the dataset's writer, then reserves a slot (under the lock).
    fn admit(&self, id: &str, dataset: &str) -> Result<Arc<RunControl>, RunError> {
        if !self.accepting.load(Ordering::SeqCst) {
            return Err(RunError::Unavailable(
                "the daemon is shutting down; start the run after it restarts".into(),
            ));
        }
        let mut act = self.active.lock().expect("run manager lock");
        if act.contains_key(id) {
            return Err(RunError::Conflict(format!("run '{id}' is already running")));
        }
        if act.len() >= self.cfg.max_concurrent_runs {
            let ids: Vec<&str> = act.keys().map(String::as_str).collect();
            return Err(RunError::Conflict(format!(
                "{} of at most {} runs are running ({}): stop one, or raise max_concurrent_runs in daemon.toml",
                act.len(),
                self.cfg.max_concurrent_runs,
                ids.join(", ")
            )));
        }
        // Several runs may write one dataset: commits are put-if-absent under unique keys and
        // cuts go through the dataset's claim protocol (schema/DATASET.md). The dataset's
        // spec check refuses a run whose spaces differ.
        let control = Arc::new(RunControl::default());
        act.insert(
            id.to_string(),
            Active {
                control: control.clone(),
                dataset: dataset.to_string(),
                events: broadcast::channel(256).0,
                last: None,
                started: false,
            },
        );
        self.running.send_replace(act.len());
        Ok(control)
    }

    fn release(&self, id: &str) {
        let mut act = self.active.lock().expect("run manager lock");
        act.remove(id);
        self.running.send_replace(act.len());
    }

    /// Starts a new run from a resolved config; returns once it has opened its dataset and
    /// begun collecting, or with the reason it could not (a 409 leaves no run behind).
    pub async fn start(self: &Arc<Self>, cfg: RunConfig) -> Result<RunView, RunError> {
        self.wait_for_ending_runs().await;
        let control = self.admit(&cfg.run_id, &cfg.dataset)?;
        // Blocking: with a bucket these are requests (on the store's own runtime).
        let created = tokio::task::block_in_place(|| {
            let run = RunDir::in_data(&self.data, &cfg.run_id);
            if run.path.join("config.toml").exists() || run.exists().unwrap_or(false) {
                return Err(RunError::Conflict(format!(
                    "run '{}' already exists: resume it with POST /v1/runs/{}/resume, or pick another run_id",
                    cfg.run_id, cfg.run_id
                )));
            }
            RunDir::create(&self.data, &cfg).map_err(RunError::Internal)
        });
        let run = match created {
            Ok(r) => r,
            Err(e) => {
                self.release(&cfg.run_id);
                return Err(e);
            }
        };
        let res = self.launch(run.clone(), control).await;
        if let Err(RunError::Conflict(_)) = &res {
            // Refused before it collected anything: leave no run behind.
            if let Err(e) = tokio::task::block_in_place(|| run.remove()) {
                tracing::warn!(run = %cfg.run_id, error = %format!("{e:#}"), "removing a refused run");
            }
        }
        res
    }

    /// Resumes a stopped, failed, interrupted or never-started run from its checkpoint.
    pub async fn resume(self: &Arc<Self>, id: &str) -> Result<RunView, RunError> {
        let view = tokio::task::block_in_place(|| self.view(id))?;
        if view.active {
            return Err(RunError::Conflict(format!("run '{id}' is already running")));
        }
        if view.state.status == RunStatus::Finished {
            return Err(RunError::Conflict(format!(
                "run '{id}' is finished ({} episodes): start a new run to collect more",
                view.state.episodes_done
            )));
        }
        self.wait_for_ending_runs().await;
        let control = self.admit(id, &view.state.dataset)?;
        let run = RunDir::in_data(&self.data, id);
        // The bucket's folder is the truth: another machine may have advanced the run.
        if self.data.remote().is_some() {
            if let Err(e) = tokio::task::block_in_place(|| run.pull()) {
                self.release(id);
                return Err(RunError::Internal(e.context("pulling the run folder")));
            }
        }
        self.launch(run, control).await
    }

    async fn launch(
        self: &Arc<Self>,
        run: RunDir,
        control: Arc<RunControl>,
    ) -> Result<RunView, RunError> {
        let id = run.id();
        let reserve = self.cfg.reserve_bytes();
        let dir = self.data_dir().to_path_buf();
        control.set_preflight(move || storage::check_reserve(&dir, reserve));
        let (ready_tx, ready_rx) = oneshot::channel();
        let reg = self.clone();
        let thread_id = id.clone();
        let spawned = std::thread::Builder::new()
            .name(format!("run-{id}"))
            .spawn(move || reg.run_thread(&thread_id, &run, &control, ready_tx));
        if let Err(e) = spawned {
            self.release(&id);
            return Err(RunError::Internal(anyhow::anyhow!(
                "spawning the run thread: {e}"
            )));
        }
        match tokio::time::timeout(Duration::from_secs(600), ready_rx).await {
            Ok(Ok(Err(e))) => Err(start_error(&e)),
            // Started, or still preparing after 10 minutes (its status says so).
            _ => tokio::task::block_in_place(|| self.view(&id)),
        }
    }

    fn run_thread(
        &self,
        id: &str,
        run: &RunDir,
        control: &RunControl,
        ready: oneshot::Sender<Result<(), anyhow::Error>>,
    ) {
        let events = self.active.lock().expect("run manager lock")[id]
            .events
            .clone();
        let mut ready = Some(ready);
        let res = {
            let mut on_event = |ev: &RunEvent| {
                match ev {
                    RunEvent::Started { .. } => {
                        if let Some(a) = self.active.lock().expect("run manager lock").get_mut(id) {
                            a.started = true;
                        }
                        if let Some(tx) = ready.take() {
                            let _ = tx.send(Ok(()));
                        }
                    }
                    RunEvent::Episode(row) => {
                        if let Some(a) = self.active.lock().expect("run manager lock").get_mut(id) {
                            a.last = Some((**row).clone());
                        }
                    }
                    RunEvent::Version { .. } => self.apply_retention(id),
                }
                let _ = events.send(ServerEvent::Run(ev.clone()));
                let _ = self
                    .all
                    .send((id.to_string(), ServerEvent::Run(ev.clone())));
            };
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                // A learner (role = "learner") trains for the collectors that name it.
                match run.config().map(|c| c.role) {
                    Ok(crate::runs::config::Role::Learner) => {
                        crate::learn::run(&self.data, run, control, &mut on_event)
                    }
                    _ => collect::run(&self.data, run, control, &mut on_event),
                }
            }))
            .unwrap_or_else(|p| {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                Err(anyhow::anyhow!("the run thread panicked: {msg}"))
            })
        };
        let state = match &res {
            Ok(s) => Some(s.clone()),
            Err(e) => {
                tracing::error!(run = id, error = %format!("{e:#}"), "run failed");
                // collect::run saves `failed` itself; a panic does not, so save it here.
                let mut st = run.state().ok().flatten();
                if let Some(s) = st.as_mut() {
                    if s.status != RunStatus::Failed {
                        s.status = RunStatus::Failed;
                        s.error = Some(format!("{e:#}"));
                        let _ = run.save_state(s);
                    }
                }
                st
            }
        };
        self.apply_retention(id);
        self.release(id);
        if let Some(s) = state {
            let _ = self
                .all
                .send((id.to_string(), ServerEvent::End(Box::new(s.clone()))));
            let _ = events.send(ServerEvent::End(Box::new(s)));
        }
        if let (Some(tx), Err(e)) = (ready, res) {
            let _ = tx.send(Err(e));
        }
    }

    fn apply_retention(&self, id: &str) {
        let keep = self.cfg.keep_versions;
        if keep == 0 {
            return;
        }
        let dataset = match self.active.lock().expect("run manager lock").get(id) {
            Some(a) => a.dataset.clone(),
            None => return,
        };
        if let Err(e) = storage::prune(self.store.as_ref(), &dataset, keep, &self.downloads) {
            tracing::warn!(dataset, error = %e, "retention failed");
        }
    }

    /// Asks run `id` to stop; it commits what is complete and cuts a version.
    pub fn stop(&self, id: &str, mode: StopMode) -> Result<(), RunError> {
        let act = self.active.lock().expect("run manager lock");
        match act.get(id) {
            Some(a) => {
                a.control.request_stop(mode);
                Ok(())
            }
            None => {
                drop(act);
                let v = self.view(id)?;
                let status = serde_json::to_value(v.state.status).unwrap_or_default();
                Err(RunError::Conflict(format!(
                    "run '{id}' is not running (status {}): nothing to stop",
                    status.as_str().unwrap_or("?")
                )))
            }
        }
    }

    /// Subscribes to run `id`'s events, if it is active.
    pub fn subscribe(&self, id: &str) -> Option<broadcast::Receiver<ServerEvent>> {
        let act = self.active.lock().expect("run manager lock");
        act.get(id).map(|a| a.events.subscribe())
    }

    /// Subscribes to every run's events, tagged with the run id.
    pub fn subscribe_all(&self) -> broadcast::Receiver<(String, ServerEvent)> {
        self.all.subscribe()
    }

    /// Removes run `id` (its folder, and its objects in the bucket), refused while it runs
    /// (blocking). Its datasets stay.
    pub fn delete(&self, id: &str) -> Result<(), RunError> {
        let view = self.view(id)?;
        // Under the lock, so that no resume starts it while its files go.
        let act = self.active.lock().expect("run manager lock");
        if act.contains_key(id) {
            return Err(RunError::Conflict(format!(
                "run '{id}' is collecting: stop it (POST /v1/runs/{id}/stop) before deleting it"
            )));
        }
        RunDir::in_data(&self.data, id)
            .remove()
            .map_err(RunError::Internal)?;
        drop(act);
        tracing::info!(run = id, dataset = %view.state.dataset, "run deleted; its dataset stays");
        Ok(())
    }

    /// Removes dataset `name` from the data location, refused while a run of this daemon
    /// writes it or one of its versions is being downloaded (blocking).
    pub fn delete_dataset(&self, name: &str) -> Result<(), RunError> {
        // Under the lock, so that no run starts writing it meanwhile.
        let act = self.active.lock().expect("run manager lock");
        if let Some((id, _)) = act.iter().find(|(_, a)| a.dataset == name) {
            return Err(RunError::Conflict(format!(
                "run '{id}' writes dataset '{name}': stop it before deleting the dataset"
            )));
        }
        if storage::downloading(&self.downloads, name) {
            return Err(RunError::Conflict(format!(
                "a version of '{name}' is being downloaded: delete it once the download ends"
            )));
        }
        storage::remove_dataset(self.store.as_ref(), name)
            .map_err(|e| RunError::Internal(e.into()))?;
        drop(act);
        tracing::info!(dataset = name, "dataset deleted");
        Ok(())
    }

    /// Refuses new runs, asks every run to stop with `mode`, and waits until all have ended.
    pub async fn shutdown(&self, mode: StopMode) {
        self.accepting.store(false, Ordering::SeqCst);
        self.stop_all(mode);
        let mut rx = self.running.subscribe();
        let _ = rx.wait_for(|n| *n == 0).await;
    }

    /// Asks every active run to stop with `mode`.
    pub fn stop_all(&self, mode: StopMode) {
        for a in self.active.lock().expect("run manager lock").values() {
            a.control.request_stop(mode);
        }
    }
}

/// Maps an error from before a run started: a mismatched dataset is a 409.
fn start_error(e: &anyhow::Error) -> RunError {
    match e.chain().find_map(|c| c.downcast_ref::<schema::Error>()) {
        Some(schema::Error::SpecMismatch { differences, .. }) => RunError::Conflict(format!(
            "the run's spaces differ from the existing dataset's ({}): choose another dataset name",
            differences.join("; ")
        )),
        _ => RunError::Internal(anyhow::anyhow!("the run could not start: {e:#}")),
    }
}
