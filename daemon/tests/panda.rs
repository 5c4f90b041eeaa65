//! The Panda backend against the MuJoCo-backed fake bridge, over real gRPC on loopback: each
//! injected fault leads to its documented behaviour (retry, recover, or pause with a reason),
//! and robot runs commit datasets that verify, without losing a committed episode.

use daemon::collect::{self, control::RunControl};
use daemon::location::DataDir;
use daemon::runs::config::RunConfig;
use daemon::runs::{RunDir, RunStatus};
use robot::fake::{self, FakeBridge, FakeConfig, Faults};
use robot::{PandaEnv, RobotConfig};
use schema::{DatasetReader, VersionSel};
use sim::{Env, EnvError};
use std::time::{Duration, Instant};

fn bridge(faults: &[&str]) -> FakeBridge {
    let faults = Faults::parse(&faults.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
    FakeBridge::spawn(FakeConfig {
        faults,
        ..FakeConfig::default()
    })
    .unwrap()
}

/// A robot config for the fake: its workspace box inside the sim's reachable table area.
fn robot(b: &FakeBridge) -> RobotConfig {
    RobotConfig {
        bridge: b.addr.to_string(),
        workspace_low: [0.25, -0.2, 0.02],
        workspace_high: [0.75, 0.28, 0.2],
        rpc_timeout_ms: 150,
        ..RobotConfig::default()
    }
}

fn events(r: &sim::StepResult) -> Vec<f32> {
    r.extras
        .iter()
        .find(|(k, _)| k == "robot.events")
        .unwrap()
        .1
        .clone()
}

const FWD: [f32; 5] = [0.5, 0.2, 0.0, 0.0, -1.0];

fn needs_human(r: Result<sim::StepResult, EnvError>) -> String {
    match r {
        Err(EnvError::NeedsHuman(m)) => m,
        Err(e) => panic!("expected NeedsHuman, got {e}"),
        Ok(_) => panic!("expected NeedsHuman, the step succeeded"),
    }
}

#[test]
fn a_step_moves_the_arm_and_records_requested_and_clipped_actions() {
    let b = bridge(&[]);
    let mut env = PandaEnv::connect(&robot(&b)).unwrap();
    let spec = env.spec();
    assert_eq!(spec.domain, "panda");
    assert_eq!((spec.image.width, spec.image.height), (64, 64));
    let keys: Vec<_> = spec.extras.iter().map(|f| f.key.as_str()).collect();
    assert!(keys.contains(&"action.requested") && keys.contains(&"action.clipped"));
    let o0 = env.reset(1).unwrap();
    assert_eq!(o0.image.len(), 64 * 64 * 3);
    let mut last = o0.clone();
    for _ in 0..10 {
        let r = env.step(&[2.0, 0.0, 0.0, 0.0, -1.0]).unwrap();
        let get = |k: &str| r.extras.iter().find(|(n, _)| n == k).unwrap().1.clone();
        assert_eq!(
            get("action.requested")[0],
            2.0,
            "the request is recorded as given"
        );
        assert!(get("action.clipped")[0] <= 1.0);
        last = r.obs;
    }
    // +x at up to 0.15 m/s for 1 s (rate-limited start): between 5 and 16 cm.
    let dx = last.state[0] - o0.state[0];
    assert!((0.05..0.16).contains(&dx), "moved {dx} m");
    assert_ne!(last.image, o0.image, "the camera sees the motion");
    assert_eq!(b.stats().applied, 10);
}

#[test]
fn dropped_replies_and_latency_are_retried_and_never_applied_twice() {
    let b = bridge(&["drop_every=4", "hold_ms=600", "latency_ms=20"]);
    let mut env = PandaEnv::connect(&robot(&b)).unwrap();
    env.reset(0).unwrap();
    for _ in 0..20 {
        env.step(&FWD).unwrap();
    }
    let s = b.stats();
    assert_eq!(s.applied, 20, "each step applied exactly once: {s:?}");
    assert_eq!(
        s.duplicates, 5,
        "the 5 lost replies were retried with their seq: {s:?}"
    );
}

#[test]
fn reflexes_are_recovered_within_the_hourly_budget_then_the_run_needs_a_person() {
    let b = bridge(&["reflex_at=3,6,9,12"]);
    let mut cfg = robot(&b);
    cfg.max_recoveries_per_hour = 3;
    let mut env = PandaEnv::connect(&cfg).unwrap();
    env.reset(0).unwrap();
    let mut recovered = 0;
    for _ in 0..11 {
        let r = env.step(&FWD).unwrap();
        recovered += events(&r)[0] as u32;
    }
    assert_eq!(recovered, 3);
    assert_eq!(b.stats().recoveries, 3);
    let msg = needs_human(env.step(&FWD));
    assert!(msg.contains("3 automatic recoveries"), "{msg}");
}

#[test]
fn a_user_stop_waits_for_a_person() {
    let b = bridge(&["user_stop_at=4"]);
    let mut env = PandaEnv::connect(&robot(&b)).unwrap();
    env.reset(0).unwrap();
    for _ in 0..3 {
        env.step(&FWD).unwrap();
    }
    let msg = needs_human(env.step(&FWD));
    assert!(msg.contains("user stop"), "{msg}");
    // Recover must not clear it: still stopped, and a reset is refused the same way.
    assert!(needs_human(env.step(&FWD)).contains("user stop"));
    match env.reset(1) {
        Err(EnvError::NeedsHuman(m)) => assert!(m.contains("user stop"), "{m}"),
        other => panic!("a reset under the user stop: {:?}", other.map(|_| ())),
    }
    assert_eq!(b.stats().resets, 1, "only the first reset ran");
    b.release_user_stop();
    env.step(&FWD).unwrap();
    assert_eq!(b.stats().applied, 4);
    assert_eq!(b.stats().recoveries, 0);
}

#[test]
fn a_stalled_gripper_is_commanded_again_until_it_follows() {
    let b = bridge(&["gripper_stall_at=2", "gripper_stall_steps=2"]);
    let mut env = PandaEnv::connect(&robot(&b)).unwrap();
    env.reset(0).unwrap();
    let close = [0.0, 0.0, 0.0, 0.0, 1.0];
    env.step(&[0.0, 0.0, 0.0, 0.0, -1.0]).unwrap(); // open: unchanged, no gripper command
    let stalled: Vec<f32> = (0..4)
        .map(|_| events(&env.step(&close).unwrap())[1])
        .collect();
    assert_eq!(stalled, vec![1.0, 1.0, 0.0, 0.0]);
    // Commanded once when it finally followed, not on every step.
    assert_eq!(b.stats().gripper_commands, 1);
}

#[test]
fn a_frozen_camera_pauses() {
    let b = bridge(&["freeze_camera_at=5"]);
    let mut cfg = robot(&b);
    cfg.camera.frozen_after_steps = 3;
    let mut env = PandaEnv::connect(&cfg).unwrap();
    env.reset(0).unwrap();
    let mut msg = None;
    for t in 0..12 {
        match env.step(&FWD) {
            Ok(_) => assert!(t < 8, "still fine at step {t}"),
            Err(EnvError::NeedsHuman(m)) => {
                msg = Some((t, m));
                break;
            }
            Err(e) => panic!("{e}"),
        }
    }
    let (t, m) = msg.expect("a freeze was detected");
    assert!((6..=8).contains(&t), "detected at step {t}");
    assert!(m.contains("camera") && m.contains("3 steps"), "{m}");
}

#[test]
fn a_bridge_that_dies_mid_episode_becomes_a_pause_within_seconds() {
    let b = bridge(&["exit_at=5"]);
    let mut env = PandaEnv::connect(&robot(&b)).unwrap();
    env.reset(0).unwrap();
    for _ in 0..4 {
        env.step(&FWD).unwrap();
    }
    let t = Instant::now();
    let msg = needs_human(env.step(&FWD));
    assert!(
        msg.contains("did not answer") && msg.contains("resume"),
        "{msg}"
    );
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "took {:?}",
        t.elapsed()
    );
}

#[test]
fn the_bridge_watchdog_stops_the_arm_when_commands_stop() {
    let b = bridge(&[]);
    let mut env = PandaEnv::connect(&robot(&b)).unwrap();
    env.reset(0).unwrap();
    env.step(&FWD).unwrap();
    assert_eq!(b.stats().watchdog_trips, 0);
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        b.stats().watchdog_trips,
        1,
        "no command for 500 ms: stopped once"
    );
    // A zero command is not motion: no further trip.
    env.step(&[0.0; 5]).unwrap();
    std::thread::sleep(Duration::from_millis(400));
    assert_eq!(b.stats().watchdog_trips, 1);
}

#[test]
fn no_bridge_is_a_clear_error() {
    let cfg = RobotConfig {
        bridge: "127.0.0.1:9".into(),
        rpc_timeout_ms: 100,
        rpc_attempts: 2,
        ..RobotConfig::default()
    };
    let Err(e) = PandaEnv::connect(&cfg) else {
        panic!("connected to nothing");
    };
    let m = e.to_string();
    assert!(
        m.contains("127.0.0.1:9") && m.contains("is it running"),
        "{m}"
    );
}

/// Runs (or resumes) `run` in the local data folder `data` until it ends, pauses or fails.
fn run_to_end(data: &std::path::Path, run: &RunDir) -> daemon::runs::RunState {
    collect::run(
        &DataDir::Local(data.to_path_buf()),
        run,
        &RunControl::default(),
        &mut |_| {},
    )
    .unwrap()
}

fn robot_run(b: &FakeBridge, examples: &std::path::Path, id: &str, episodes: usize) -> RunConfig {
    let mut cfg = RunConfig {
        preset: bee::Preset::Tiny,
        episodes,
        episode_length: 100,
        version_every: 1,
        run_id: id.into(),
        examples_dir: Some(examples.to_path_buf()),
        robot: Some(robot(b)),
        ..RunConfig::default()
    };
    cfg.bee
        .insert("replan_every".into(), toml::Value::Integer(10));
    cfg.resolve(0).unwrap();
    cfg
}

fn examples(b: &FakeBridge, dir: &std::path::Path) {
    let _ = b;
    fake::write_examples(&FakeConfig::default(), 8, dir).unwrap();
}

#[test]
fn a_tiny_bee_run_on_the_fake_robot_commits_a_dataset_that_verifies() {
    let data = tempfile::tempdir().unwrap();
    let b = bridge(&[]);
    examples(&b, &data.path().join("photos"));
    let cfg = robot_run(&b, &data.path().join("photos"), "panda-ok", 3);
    assert_eq!(cfg.domain, "panda");
    let run = RunDir::create(&DataDir::Local(data.path().to_path_buf()), &cfg).unwrap();
    let st = run_to_end(data.path(), &run);
    assert_eq!(st.status, RunStatus::Finished, "{:?}", st.error);
    assert_eq!(
        st.interaction_rate_100, None,
        "nothing measures interaction on a robot"
    );
    let r = DatasetReader::open(data.path(), &cfg.dataset, VersionSel::Current).unwrap();
    r.verify().unwrap();
    assert_eq!(r.episodes().len(), 3);
    assert_eq!(r.total_frames(), 300);
    assert_eq!(r.spec().fps, 10);
    assert_eq!(
        r.video(),
        Some(schema::VideoCodec::H264),
        "a robot's camera is stored as video unless the config says video = \"off\""
    );
    let mut clipped_somewhere = false;
    for e in r.episodes() {
        assert_eq!(e.meta.interaction, None);
        assert_eq!(e.meta.truncation, None);
        for s in r.episode_steps(e.episode_index).unwrap() {
            let req = &s.extras["action.requested"];
            let clip = &s.extras["action.clipped"];
            assert_eq!(
                req, &s.action,
                "the dataset action is the explorer's request"
            );
            assert_eq!(clip.len(), 5);
            clipped_somewhere |= req.iter().zip(clip).any(|(a, b)| (a - b).abs() > 1e-3);
        }
    }
    assert!(
        clipped_somewhere,
        "rate limits shape random-ish early actions"
    );
    assert_eq!(b.stats().applied, 300);
    assert_eq!(b.stats().resets, 3);
    // Each episode ends with a Stop, so the arm never coasts into the watchdog while the
    // models train.
    assert_eq!(b.stats().watchdog_trips, 0);
}

#[test]
fn a_user_stop_mid_run_pauses_keeps_every_episode_and_resumes() {
    let data = tempfile::tempdir().unwrap();
    // Command 150 is step 50 of the second episode.
    let b = bridge(&["user_stop_at=150"]);
    examples(&b, &data.path().join("photos"));
    let cfg = robot_run(&b, &data.path().join("photos"), "panda-stop", 3);
    let run = RunDir::create(&DataDir::Local(data.path().to_path_buf()), &cfg).unwrap();
    let st = run_to_end(data.path(), &run);
    assert_eq!(st.status, RunStatus::Paused);
    let why = st.error.clone().unwrap();
    assert!(why.contains("user stop") && why.contains("resume"), "{why}");
    assert_eq!(run.state().unwrap().unwrap().status, RunStatus::Paused);
    let r = DatasetReader::open(data.path(), &cfg.dataset, VersionSel::Current).unwrap();
    r.verify().unwrap();
    let eps = r.episodes();
    assert_eq!(
        eps.len(),
        2,
        "the full first episode and the truncated second"
    );
    assert_eq!(eps[0].length, 100);
    assert_eq!(eps[1].length, 49);
    let t = eps[1].meta.truncation.as_deref().unwrap();
    assert!(t.contains("49 of 100") && t.contains("user stop"), "{t}");
    // A person releases the stop; the run goes on with the next episode index.
    b.release_user_stop();
    let st = run_to_end(data.path(), &run);
    assert_eq!(st.status, RunStatus::Finished, "{:?}", st.error);
    let r = DatasetReader::open(data.path(), &cfg.dataset, VersionSel::Current).unwrap();
    r.verify().unwrap();
    let idx = r.run_episode_indices();
    assert_eq!(idx, vec![0, 1, 2]);
    assert_eq!(r.total_frames(), 249);
}

/// Faults, the expected status, words in its reason, lengths of the committed episodes.
type FaultCase<'a> = (&'a [&'a str], RunStatus, &'a [&'a str], &'a [u64]);

/// Every fault, in a whole run: the run ends as documented (finished after retries, or paused
/// with its reason), every version verifies, and every committed episode is still there, whole
/// or truncated at the fault.
#[test]
fn no_fault_loses_a_committed_episode() {
    // (faults, expected status, words in the reason, lengths of the committed episodes)
    let cases: &[FaultCase] = &[
        (
            &["latency_ms=15", "drop_every=37", "hold_ms=400"],
            RunStatus::Finished,
            &[],
            &[100, 100],
        ),
        (
            &["gripper_stall_at=20", "gripper_stall_steps=5"],
            RunStatus::Finished,
            &[],
            &[100, 100],
        ),
        (
            &["reflex_at=30,60,90,130"],
            RunStatus::Paused,
            &["reflex", "3 automatic"],
            &[100, 29],
        ),
        (
            &["user_stop_at=150"],
            RunStatus::Paused,
            &["user stop"],
            &[100, 49],
        ),
        (
            &["freeze_camera_at=120"],
            RunStatus::Paused,
            &["camera", "10 steps"],
            &[100, 29],
        ),
        (
            &["exit_at=150"],
            RunStatus::Paused,
            &["did not answer"],
            &[100, 49],
        ),
    ];
    for (i, (faults, status, words, lens)) in cases.iter().enumerate() {
        let data = tempfile::tempdir().unwrap();
        let b = bridge(faults);
        examples(&b, &data.path().join("photos"));
        let cfg = robot_run(&b, &data.path().join("photos"), &format!("fault-{i}"), 2);
        let run = RunDir::create(&DataDir::Local(data.path().to_path_buf()), &cfg).unwrap();
        let st = run_to_end(data.path(), &run);
        assert_eq!(st.status, *status, "{faults:?}: {:?}", st.error);
        let why = st.error.clone().unwrap_or_default();
        for w in *words {
            assert!(why.contains(w), "{faults:?}: '{w}' not in: {why}");
        }
        let dir = schema::Dataset::dir(data.path(), &cfg.dataset);
        for v in DatasetReader::versions(&dir).unwrap() {
            let r =
                DatasetReader::open(data.path(), &cfg.dataset, VersionSel::Pinned(v.to_string()))
                    .unwrap();
            r.verify().unwrap_or_else(|e| panic!("{faults:?} {v}: {e}"));
        }
        let r = DatasetReader::open(data.path(), &cfg.dataset, VersionSel::Current).unwrap();
        let got: Vec<u64> = r.episodes().iter().map(|e| e.length).collect();
        assert_eq!(&got, lens, "{faults:?}");
        let truncated = r
            .episodes()
            .iter()
            .filter(|e| e.meta.truncation.is_some())
            .count();
        assert_eq!(
            truncated,
            (*status == RunStatus::Paused) as usize,
            "{faults:?}"
        );
    }
}

/// The rate limit ramps from the arm's real velocity: after a pause longer than the command
/// deadline (the bridge stopped the arm), or after `hold` before a slow plan, it starts from
/// rest again.
#[test]
fn after_a_pause_or_a_hold_the_rate_limit_starts_from_rest() {
    let b = bridge(&[]);
    let mut cfg = robot(&b);
    cfg.max_linear_accel_m_s2 = 0.5; // 0.05 m/s per 0.1 s step: 1/3 of full speed
    let mut env = PandaEnv::connect(&cfg).unwrap();
    env.reset(0).unwrap();
    let full = [1.0, 0.0, 0.0, 0.0, -1.0];
    let clipped = |r: &sim::StepResult| {
        r.extras
            .iter()
            .find(|(k, _)| k == "action.clipped")
            .unwrap()
            .1[0]
    };
    let ramp: Vec<f32> = (0..4).map(|_| clipped(&env.step(&full).unwrap())).collect();
    for (got, want) in ramp.iter().zip([1.0 / 3.0, 2.0 / 3.0, 1.0, 1.0]) {
        assert!((got - want).abs() < 1e-4, "ramp {ramp:?}");
    }
    std::thread::sleep(Duration::from_millis(300));
    let after_pause = clipped(&env.step(&full).unwrap());
    assert!((after_pause - 1.0 / 3.0).abs() < 1e-4, "{after_pause}");
    env.step(&full).unwrap();
    let obs = env.hold().unwrap();
    assert_eq!(obs.image.len(), 64 * 64 * 3);
    let after_hold = clipped(&env.step(&full).unwrap());
    assert!((after_hold - 1.0 / 3.0).abs() < 1e-4, "{after_hold}");
}

/// Drives the fake arm at full speed into one face of a workspace box smaller than the scene's
/// reach, and checks that it stops at that face (within the sim's tracking error) and that the
/// steps at the wall are marked as clipped.
fn stops_at_face(axis: usize, positive: bool) {
    let b = bridge(&[]);
    let mut cfg = robot(&b);
    // Free space in the drawer scene (beyond y ≈ 0.05 the hand meets the cabinet, whose
    // contact pushes it around like any real obstacle would).
    cfg.workspace_low = [0.35, -0.2, 0.05];
    cfg.workspace_high = [0.65, 0.02, 0.15];
    let mut env = PandaEnv::connect(&cfg).unwrap();
    let o = env.reset(0).unwrap();
    let face = if positive {
        cfg.workspace_high[axis]
    } else {
        cfg.workspace_low[axis]
    };
    let mut a = [0.0f32, 0.0, 0.0, 0.0, -1.0];
    a[axis] = if positive { 3.0 } else { -3.0 };
    let mut last = o.state.clone();
    let mut wall_steps = 0;
    for _ in 0..40 {
        let r = env.step(&a).unwrap();
        wall_steps += events(&r)[2] as usize;
        last = r.obs.state;
    }
    let p = last[axis] as f64;
    assert!(
        (p - face).abs() < 0.006,
        "axis {axis} positive {positive}: ended at {p}, face {face}"
    );
    assert!(
        wall_steps >= 20,
        "only {wall_steps} steps were clipped at the wall"
    );
    for i in (0..3).filter(|&i| i != axis) {
        assert!(
            (last[i] - o.state[i]).abs() < 0.01,
            "axis {i} drifted: {last:?} from {:?}",
            o.state
        );
    }
}

#[test]
fn stops_at_the_x_low_face() {
    stops_at_face(0, false);
}

#[test]
fn stops_at_the_x_high_face() {
    stops_at_face(0, true);
}

#[test]
fn stops_at_the_y_low_face() {
    stops_at_face(1, false);
}

#[test]
fn stops_at_the_y_high_face() {
    stops_at_face(1, true);
}

#[test]
fn stops_at_the_z_low_face() {
    stops_at_face(2, false);
}

#[test]
fn stops_at_the_z_high_face() {
    stops_at_face(2, true);
}

/// A crash after an episode was committed but before its checkpoint: the resumed robot run
/// keeps that episode instead of collecting its index again (a robot never repeats an episode,
/// so the second one could not be stored under the same uuid).
#[test]
fn an_episode_committed_ahead_of_its_checkpoint_is_kept_on_resume() {
    let data = tempfile::tempdir().unwrap();
    let b = bridge(&["user_stop_at=150"]);
    examples(&b, &data.path().join("photos"));
    let cfg = robot_run(&b, &data.path().join("photos"), "panda-crash", 3);
    let run = RunDir::create(&DataDir::Local(data.path().to_path_buf()), &cfg).unwrap();
    let st = run_to_end(data.path(), &run);
    assert_eq!(st.status, RunStatus::Paused);
    // As if the process had died before the checkpoint counted the truncated episode.
    let meta = run.checkpoint().join("meta.json");
    std::fs::write(&meta, r#"{"episodes_done": 1}"#).unwrap();
    b.release_user_stop();
    let st = run_to_end(data.path(), &run);
    assert_eq!(st.status, RunStatus::Finished, "{:?}", st.error);
    let r = DatasetReader::open(data.path(), &cfg.dataset, VersionSel::Current).unwrap();
    r.verify().unwrap();
    let lens: Vec<u64> = r.episodes().iter().map(|e| e.length).collect();
    assert_eq!(lens, vec![100, 49, 100]);
}

/// A second client session that starts counting seqs from 1 without a reset (its seqs look
/// like retries of the first session's): it resyncs instead of having its commands dropped.
#[test]
fn a_new_session_behind_the_bridge_seq_resyncs_and_is_applied() {
    let b = bridge(&[]);
    let mut first = PandaEnv::connect(&robot(&b)).unwrap();
    first.reset(0).unwrap();
    for _ in 0..5 {
        first.step(&FWD).unwrap();
    }
    drop(first);
    let mut second = PandaEnv::connect(&robot(&b)).unwrap();
    second.look().unwrap();
    second.step(&FWD).unwrap();
    second.step(&FWD).unwrap();
    assert_eq!(b.stats().applied, 7, "{:?}", b.stats());
}
