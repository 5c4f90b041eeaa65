//! A resumed run is the same run. A run stopped with Ctrl-C, killed with `kill -9` between an
//! episode's commit and its checkpoint, killed after its metrics row and before its checkpoint,
//! and killed at a fixed moment (BEE all four in turn, every other method two), resumed after
//! each stop, finishes with the same losses in `metrics.csv` and the same actions,
//! observations, rewards and final observations in the dataset as a run that went straight
//! through. The real `beed collect` binary, `tiny` preset, real MuJoCo and libtorch.

use daemon::runs::{RunDir, RunStatus};
use schema::{DatasetReader, VersionSel};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const EPISODES: usize = 6;
/// The metrics columns a resume must reproduce (the timings cannot be the same).
const COLUMNS: [&str; 15] = [
    "episode",
    "interaction",
    "moved_released",
    "progress_m",
    "mean_reward",
    "vae_loss",
    "dynamics_loss",
    "reward_loss",
    "horizon",
    // The encoder probe: its set is rebuilt from the checkpoint, so it reads the same.
    "ch_enc1",
    "ch_fc1",
    "example_spread",
    "frame_spread",
    "encoder_alive",
    "relevance_auc",
];

fn config(dir: &Path, method: &str) -> PathBuf {
    let path = dir.join(format!("{method}.toml"));
    let text = format!(
        "domain = \"drawer\"\nmethod = \"{method}\"\npreset = \"tiny\"\nepisodes = {EPISODES}\n\
         episode_length = 12\nseed = 5\nexamples = 6\nversion_every = 2\ndataset = \"d-{method}\"\n"
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn beed(data: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_beed"));
    c.arg("collect").arg("--data-dir").arg(data);
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

fn start(data: &Path, cfg: &Path, fault: Option<usize>) -> Child {
    start_with(data, cfg, fault, &[])
}

fn start_with(data: &Path, cfg: &Path, fault: Option<usize>, env: &[(&str, &str)]) -> Child {
    let mut c = beed(data);
    c.envs(env.iter().copied());
    c.arg("--config").arg(cfg).args(["--run-id", "same"]);
    if let Some(i) = fault {
        c.env("BEED_FAULT_ABORT_AFTER_COMMIT", i.to_string());
    }
    c.spawn().unwrap()
}

fn finish(child: Child) {
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "beed collect failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Resumes the run in `data` with `env` set.
fn start_resume(data: &Path, env: &[(&str, &str)]) -> Child {
    let mut c = beed(data);
    c.envs(env.iter().copied()).args(["--resume", "same"]);
    c.spawn().unwrap()
}

fn resume(data: &Path) {
    finish(start_resume(data, &[]));
    let state = RunDir::new(data, "same").state().unwrap().unwrap();
    assert_eq!(state.status, RunStatus::Finished);
    assert_eq!(state.episodes_done, EPISODES);
}

fn episodes_done(data: &Path) -> usize {
    RunDir::new(data, "same")
        .state()
        .ok()
        .flatten()
        .map_or(0, |s| s.episodes_done)
}

/// Waits until `n` episodes are done (the child must still be running).
fn wait_for(data: &Path, child: &mut Child, n: usize) {
    wait_until(child, "no progress", || episodes_done(data) >= n);
}

/// Polls `done` while the child runs; fails with `stuck` if it does not hold within 300 s.
fn wait_until(child: &mut Child, stuck: &str, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(t0.elapsed() < Duration::from_secs(300), "{stuck}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Everything a resume must reproduce: the chosen metrics columns, and every stored value of
/// every episode, final observation included.
fn outcome(data: &Path, method: &str) -> (Vec<String>, Vec<String>) {
    let csv = std::fs::read_to_string(RunDir::new(data, "same").metrics_csv()).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let idx: Vec<usize> = COLUMNS
        .iter()
        .map(|c| header.iter().position(|h| h == c).unwrap())
        .collect();
    let metrics = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            idx.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",")
        })
        .collect();
    let r = DatasetReader::open(data, &format!("d-{method}"), VersionSel::Current).unwrap();
    r.verify().unwrap();
    let mut values = Vec::new();
    for e in r.episodes() {
        let steps = r.episode_steps(e.episode_index).unwrap();
        let last = r
            .final_observation(e.episode_index)
            .unwrap()
            .expect("every new episode stores its final observation");
        values.push(format!(
            "episode {} (run index {}, {} steps): {:?} {:?}",
            e.episode_index,
            e.meta.run_episode_index,
            steps.len(),
            steps
                .iter()
                .map(|s| (
                    &s.action,
                    &s.state,
                    &s.env_state,
                    s.reward.to_bits(),
                    s.timestamp.to_bits(),
                    image_digest(&s.image)
                ))
                .collect::<Vec<_>>(),
            (
                &last.state,
                &last.env_state,
                last.timestamp.to_bits(),
                image_digest(&last.image)
            ),
        ));
    }
    (metrics, values)
}

fn image_digest(b: &[u8]) -> String {
    use sha2::Digest;
    format!("{:x}", sha2::Sha256::digest(b))
}

fn assert_same(label: &str, want: &(Vec<String>, Vec<String>), got: &(Vec<String>, Vec<String>)) {
    assert_eq!(want.0.len(), EPISODES, "{label}: reference metrics rows");
    for (i, (w, g)) in want.0.iter().zip(&got.0).enumerate() {
        assert_eq!(w, g, "{label}: metrics row {i} ({})", COLUMNS.join(","));
    }
    assert_eq!(want.0.len(), got.0.len(), "{label}: metrics rows");
    assert_eq!(want.1.len(), got.1.len(), "{label}: episodes");
    for (w, g) in want.1.iter().zip(&got.1) {
        assert!(
            w == g,
            "{label}: the dataset differs:\n want {w:.300}\n  got {g:.300}"
        );
    }
}

/// How a run is stopped before it is resumed. Each stop acts on the run as it finds it, so the
/// stops of one method chain: stopped, resumed, stopped again, and so on.
#[derive(Clone, Copy, Debug)]
enum Stop {
    /// Ctrl-C (SIGINT) once one more episode is done: it stops after the episode in flight.
    CtrlC,
    /// `kill -9` right after the next-but-one episode's commit, before its training and
    /// checkpoint.
    AfterCommit,
    /// `kill -9` after the next-but-one episode's metrics row is written, before the checkpoint
    /// counts it: the resume drops the row and collects that episode again.
    BeforeCheckpoint,
    /// `kill -9` at this fraction of the time the straight run took for the episodes still to
    /// do: fixed, so a failure repeats, and different per method, so together they spread over
    /// a run.
    At(f64),
}

// One test per method, so that the harness runs them side by side. The stops exercise the run
// loop, which every method shares, so BEE (the most state: VAE, dynamics, discriminators) takes
// all four and each other method two, which together cover every stop at least twice. A
// method's stops hit one run in turn, each followed by a resume, so each later stop finds a run
// that was already resumed, and the test costs two runs, not one per stop (CI time).
#[test]
fn bee_resumes_bit_identically_after_ctrl_c_and_kill_9() {
    use Stop::*;
    resumes_bit_identically("bee", &[CtrlC, AfterCommit, BeforeCheckpoint, At(0.5)]);
}

#[test]
fn disagreement_resumes_bit_identically_after_kill_9() {
    resumes_bit_identically("disagreement", &[Stop::At(0.35), Stop::AfterCommit]);
}

#[test]
fn smm_resumes_bit_identically_after_kill_9() {
    resumes_bit_identically("smm", &[Stop::BeforeCheckpoint, Stop::At(0.6)]);
}

#[test]
fn random_resumes_bit_identically_after_ctrl_c_and_kill_9() {
    // Ctrl-C first: a random episode takes milliseconds, so after a kill at a moment too few
    // episodes may be left for Ctrl-C to land before the end.
    resumes_bit_identically("random", &[Stop::CtrlC, Stop::At(0.45)]);
}

/// Runs `method` straight through; then runs it again, stopped each way in `stops` in turn and
/// resumed after each, to the end; and compares the two.
fn resumes_bit_identically(method: &str, stops: &[Stop]) {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(tmp.path(), method);
    let root = tmp.path().join(method);
    let reference = root.join("straight");
    let t0 = Instant::now();
    finish(start(&reference, &cfg, None));
    let took = t0.elapsed();
    let want = outcome(&reference, method);
    let data = root.join("stopped");
    let mut done = Vec::new();
    for &stop in stops {
        let (before, after) = stop_once(&data, &cfg, stop, took);
        done.push(format!("{stop:?} at {before} → {after}"));
    }
    resume(&data);
    assert_same(
        &format!("{method} after {}", done.join(", then ")),
        &want,
        &outcome(&data, method),
    );
}

/// Starts the run in `data`, or resumes it if it exists, and stops it as `stop` says (`took`:
/// the straight run's wall time). Returns the episodes done before and after.
fn stop_once(data: &Path, cfg: &Path, stop: Stop, took: Duration) -> (usize, usize) {
    let exists = RunDir::new(data, "same").state().ok().flatten().is_some();
    let before = episodes_done(data);
    let launch = |env: &[(&str, &str)]| {
        if exists {
            start_resume(data, env)
        } else {
            start_with(data, cfg, None, env)
        }
    };
    // The faults fire at the next-but-one episode, so one resumed episode ends normally first.
    let fault_at = (before + 1).to_string();
    assert!(
        before + 1 < EPISODES,
        "{stop:?}: no episode left to stop at"
    );
    match stop {
        Stop::CtrlC => {
            let mut child = launch(&[]);
            wait_for(data, &mut child, before + 1);
            let pid = child.id().to_string();
            assert!(Command::new("kill")
                .args(["-INT", &pid])
                .status()
                .unwrap()
                .success());
            finish(child);
            assert!(episodes_done(data) < EPISODES, "Ctrl-C stopped too late");
        }
        Stop::AfterCommit => {
            let out = launch(&[("BEED_FAULT_ABORT_AFTER_COMMIT", &fault_at)])
                .wait_with_output()
                .unwrap();
            assert!(!out.status.success(), "the after-commit fault did not fire");
            assert_eq!(
                episodes_done(data),
                before + 1,
                "checkpointed past the after-commit fault"
            );
        }
        Stop::BeforeCheckpoint => {
            let out = launch(&[("BEED_FAULT_ABORT_BEFORE_CHECKPOINT", &fault_at)])
                .wait_with_output()
                .unwrap();
            assert!(
                !out.status.success(),
                "the before-checkpoint fault did not fire"
            );
            assert_eq!(
                episodes_done(data),
                before + 1,
                "checkpointed past the before-checkpoint fault"
            );
        }
        Stop::At(moment) => {
            let mut child = launch(&[]);
            // From the moment the run exists: on a loaded machine the start alone can outlast
            // the moment, and a kill before the run folder exists leaves nothing to resume.
            wait_until(&mut child, "the run never started", || {
                RunDir::new(data, "same").state().ok().flatten().is_some()
            });
            let left = (EPISODES - before) as f64 / EPISODES as f64;
            std::thread::sleep(took.mul_f64(moment * left));
            let _ = child.kill();
            let _ = child.wait();
        }
    }
    (before, episodes_done(data))
}

/// A dataset written before final observations were stored (simulated with a test-only switch
/// that makes the collector omit them, as an old build did) still resumes, and the run's state
/// says the resume cannot be exact.
#[test]
fn a_resume_on_a_dataset_without_final_observations_works_and_says_it_is_not_exact() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(tmp.path(), "bee");
    let data = tmp.path().join("old");
    let old = [("BEED_TEST_OMIT_FINAL_OBSERVATIONS", "1")];
    let out = start_with(&data, &cfg, Some(2), &old)
        .wait_with_output()
        .unwrap();
    assert!(!out.status.success(), "the fault did not fire");
    resume(&data);
    let state = RunDir::new(&data, "same").state().unwrap().unwrap();
    let warning = state.warning.unwrap_or_default();
    assert!(
        warning.contains("predates stored final observations") && warning.contains("not repeat"),
        "{warning}"
    );
    let r = DatasetReader::open(&data, "d-bee", VersionSel::Current).unwrap();
    r.verify().unwrap();
    let finals: Vec<bool> = r
        .episodes()
        .iter()
        .map(|e| r.final_observation(e.episode_index).unwrap().is_some())
        .collect();
    // Episodes 0-2 came from the "old" build; 2 was collected again after the crash, but its
    // commit was already there (idempotent), so it stays as the old build stored it.
    assert_eq!(finals, [false, false, false, true, true, true]);
}
