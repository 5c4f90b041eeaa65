//! Real collection runs with the `tiny` preset: real MuJoCo, real libtorch, real files.

use daemon::collect::{self, control::RunControl};
use daemon::location::DataDir;
use daemon::runs::config::RunConfig;
use daemon::runs::{RunDir, RunStatus};
use schema::{DatasetReader, VersionSel};
use std::process::Command;
use std::time::{Duration, Instant};

fn tiny(domain: &str, method: &str, episodes: usize) -> RunConfig {
    let mut cfg = RunConfig {
        domain: domain.into(),
        method: method.parse().unwrap(),
        preset: bee::Preset::Tiny,
        episodes,
        episode_length: 12,
        examples: 6,
        version_every: 2,
        run_id: format!("t-{domain}-{method}"),
        ..RunConfig::default()
    };
    cfg.resolve(0).unwrap();
    cfg
}

/// Runs `run` to its end with no stop requested and no event handler.
fn run_to_end(dir: &DataDir, run: &RunDir) -> daemon::runs::RunState {
    collect::run(dir, run, &RunControl::default(), &mut |_| {}).unwrap()
}

/// Every method and every domain, each method on at least one domain and BEE on all three (the
/// collection loop is shared, so the full 4 × 3 grid would repeat these paths at twice the cost).
#[test]
fn every_method_and_every_domain_collect_a_dataset_that_verifies() {
    let data = tempfile::tempdir().unwrap();
    let dir = DataDir::Local(data.path().to_path_buf());
    let grid = [
        ("blocks", "bee"),
        ("blocks", "random"),
        ("door", "bee"),
        ("door", "disagreement"),
        ("drawer", "bee"),
        ("drawer", "smm"),
    ];
    for (domain, method) in grid {
        let cfg = tiny(domain, method, 3);
        let run = RunDir::create(&dir, &cfg).unwrap();
        let state = run_to_end(&dir, &run);
        assert_eq!(state.status, RunStatus::Finished, "{domain}/{method}");
        assert_eq!(state.episodes_done, 3);
        let r = DatasetReader::open(data.path(), &cfg.dataset, VersionSel::Current).unwrap();
        r.verify().unwrap();
        assert_eq!(r.episodes().len(), 3, "{domain}/{method}");
        assert_eq!(r.total_frames(), 36);
        for (i, e) in r.episodes().iter().enumerate() {
            assert_eq!(e.meta.method, method);
            assert_eq!(e.meta.run_episode_index, i as u64);
            assert!(
                e.meta.interaction.is_some(),
                "sim episodes carry the interaction flag"
            );
            let steps = r.episode_steps(e.episode_index).unwrap();
            assert!(
                steps
                    .iter()
                    .all(|s| s.reward.is_finite()
                        && s.action.iter().all(|a| (-1.0..=1.0).contains(a)))
            );
        }
        // Every episode has a metrics row; the plot exists.
        let csv = std::fs::read_to_string(run.metrics_csv()).unwrap();
        assert_eq!(csv.lines().count(), 1 + 3, "{csv}");
        // A sim run logs count.py's rule beside ours, as 0 or 1 on every row.
        let mut rd = csv::Reader::from_reader(csv.as_bytes());
        let col = rd
            .headers()
            .unwrap()
            .iter()
            .position(|h| h == "moved_released");
        let col = col.expect("moved_released column");
        // The held-out relevance gauge: a number in [0, 1] for the methods that score
        // states, empty for the others.
        let auc = rd
            .headers()
            .unwrap()
            .iter()
            .position(|h| h == "relevance_auc")
            .expect("relevance_auc column");
        for r in rd.records() {
            let r = r.unwrap();
            assert!(matches!(&r[col], "0" | "1"), "{csv}");
            let v = r[auc].parse::<f64>().ok();
            match method {
                "bee" | "smm" => assert!(v.is_some_and(|v| (0.0..=1.0).contains(&v)), "{csv}"),
                _ => assert!(r[auc].is_empty(), "{method}: {csv}"),
            }
        }
        assert!(run.plot().exists());
        // A method with an encoder draws its health; Random has none.
        assert_eq!(run.health_plot().exists(), method != "random", "{method}");
        // Models trained (except Random): the checkpoint holds the VAE.
        assert!(run.checkpoint().join("meta.json").exists());
    }
}

/// Every episode names the weights that acted in it: episode i those of the checkpoint after i
/// episodes, by content id. Checked against an independent run stopped after 3 episodes, whose
/// checkpoint must carry the id that episode 3 of the longer run names, and against
/// `metrics.csv`; Random names none, and `verify`'s snapshot check accepts both.
#[test]
fn every_episode_names_the_checkpoint_that_acted() {
    // Separate processes: libtorch's generator is global, and the other tests of this binary
    // run beside this one.
    let data = tempfile::tempdir().unwrap();
    let dd = DataDir::Local(data.path().to_path_buf());
    let mut runs = Vec::new();
    for (id, method, episodes) in [
        ("long", "bee", 5),
        ("short", "bee", 3),
        ("rand", "random", 2),
    ] {
        let out = beed(data.path())
            .args([
                "--domain",
                "drawer",
                "--preset",
                "tiny",
                "--episode-length",
                "12",
            ])
            .args(["--examples", "6", "--method", method, "--run-id", id])
            .args([
                "--dataset",
                &format!("d-{id}"),
                "--episodes",
                &episodes.to_string(),
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        runs.push(((), RunDir::in_data(&dd, id)));
    }
    let policies = |name: &str| -> Vec<Option<schema::PolicyRef>> {
        let r = DatasetReader::open(data.path(), name, VersionSel::Current).unwrap();
        r.episodes().iter().map(|e| e.meta.policy.clone()).collect()
    };
    let long = policies("d-long");
    for (i, p) in long.iter().enumerate() {
        let p = p.as_ref().expect("a bee episode names its model");
        assert_eq!((p.run.as_str(), p.seq), ("long", i as u64));
        assert_eq!(p.sha256.len(), 64);
    }
    let ids: std::collections::HashSet<_> =
        long.iter().map(|p| &p.as_ref().unwrap().sha256).collect();
    assert_eq!(
        ids.len(),
        5,
        "training changes the weights every episode: {long:?}"
    );
    let short_ck = runs[1].1.checkpoint();
    assert_eq!(
        daemon::collect::policy::id_of(&short_ck).unwrap(),
        long[3].as_ref().unwrap().sha256,
        "the same seed trained on the same 3 episodes is the same snapshot"
    );
    let ids_of = |ps: &[Option<schema::PolicyRef>]| -> Vec<(u64, String)> {
        ps.iter()
            .map(|p| p.as_ref().map(|p| (p.seq, p.sha256.clone())).unwrap())
            .collect()
    };
    assert_eq!(
        ids_of(&policies("d-short")),
        ids_of(&long[..3]),
        "the same episodes name the same models"
    );
    assert!(
        policies("d-rand").iter().all(Option::is_none),
        "Random has no models"
    );
    // metrics.csv names the same snapshot per episode.
    let mut rd = csv::Reader::from_path(runs[0].1.metrics_csv()).unwrap();
    let h = rd.headers().unwrap().clone();
    let (seq, sha) = (
        h.iter().position(|c| c == "policy_seq").unwrap(),
        h.iter().position(|c| c == "policy_sha256").unwrap(),
    );
    for (i, r) in rd.records().enumerate() {
        let r = r.unwrap();
        let p = long[i].as_ref().unwrap();
        assert_eq!(
            (&r[seq], &r[sha]),
            (p.seq.to_string().as_str(), p.sha256.as_str())
        );
    }
    // Named, not kept (a single-process run replaces its checkpoint), and said so.
    let store = schema::store::LocalStore::new(data.path());
    for name in ["d-long", "d-rand"] {
        let v = schema::published::current(&store, name).unwrap().unwrap();
        let problems = schema::verify::check_policies(&store, name, v);
        assert!(problems.is_empty(), "{name}: {problems:?}");
    }
}

/// Generated examples: the run trains on the generator's first k states, exactly those a
/// run with no held-out set would get, and keeps the next 20 (saved, never the same images).
#[test]
fn generated_runs_hold_out_the_next_states_of_the_example_stream() {
    let data = tempfile::tempdir().unwrap();
    let dir = DataDir::Local(data.path().to_path_buf());
    let cfg = tiny("door", "random", 1);
    let run = RunDir::create(&dir, &cfg).unwrap();
    run_to_end(&dir, &run);
    let (train, held) = (run.examples(), run.held_out_examples());
    let pngs = |d: &std::path::Path| std::fs::read_dir(d).unwrap().count();
    assert_eq!((pngs(&train), pngs(&held)), (6, 20));
    let mut env = sim::make_env("door", &cfg.sim).unwrap();
    let alone = collect::examples::generate(&mut env, 6, cfg.seed, cfg.example_style).unwrap();
    let saved = collect::examples::load_dir(&train, 64, 64).unwrap();
    assert_eq!(saved.frames, alone.frames, "the training examples changed");
    let held = collect::examples::load_dir(&held, 64, 64).unwrap();
    for h in held.frames.chunks(64 * 64 * 3) {
        assert!(!saved.frames.chunks(64 * 64 * 3).any(|t| t == h));
    }
}

#[test]
fn a_stopped_run_commits_what_is_complete_and_resumes() {
    let data = tempfile::tempdir().unwrap();
    let cfg = tiny("blocks", "bee", 4);
    let run = RunDir::create(&DataDir::Local(data.path().to_path_buf()), &cfg).unwrap();
    let control = RunControl::default();
    let mut seen = 0;
    let state = collect::run(
        &DataDir::Local(data.path().to_path_buf()),
        &run,
        &control,
        &mut |ev| {
            if let collect::RunEvent::Episode(_) = ev {
                seen += 1;
                if seen == 2 {
                    control.request_stop(collect::control::StopMode::Finish);
                }
            }
        },
    )
    .unwrap();
    assert_eq!(state.status, RunStatus::Stopped);
    assert_eq!(state.episodes_done, 2);
    let r = DatasetReader::open(data.path(), &cfg.dataset, VersionSel::Current).unwrap();
    assert_eq!(
        r.episodes().len(),
        2,
        "the stop cut a version with both episodes"
    );
    let state = run_to_end(&DataDir::Local(data.path().to_path_buf()), &run);
    assert_eq!(state.status, RunStatus::Finished);
    let r = DatasetReader::open(data.path(), &cfg.dataset, VersionSel::Current).unwrap();
    let idx = r.run_episode_indices();
    assert_eq!(idx, [0, 1, 2, 3]);
}

fn beed(data: &std::path::Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_beed"));
    c.arg("collect").arg("--data-dir").arg(data);
    c
}

#[test]
fn a_killed_run_resumes_with_no_duplicate_or_lost_episode() {
    let data = tempfile::tempdir().unwrap();
    let total = 8;
    let mut child = beed(data.path())
        .args([
            "--domain",
            "drawer",
            "--method",
            "bee",
            "--preset",
            "tiny",
            "--examples",
            "6",
            "--run-id",
            "k",
        ])
        .args(["--episodes", &total.to_string()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill -9 in the middle of the run, once a few episodes are in.
    let run = RunDir::new(data.path(), "k");
    let t0 = Instant::now();
    loop {
        let done = run.state().ok().flatten().map_or(0, |s| s.episodes_done);
        if done >= 3 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the run made no progress"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(150));
    child.kill().unwrap();
    child.wait().unwrap();
    let before = run.state().unwrap().unwrap().episodes_done;
    assert!(before < total, "killed too late to test anything");

    let out = beed(data.path()).args(["--resume", "k"]).output().unwrap();
    assert!(
        out.status.success(),
        "resume failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let state = run.state().unwrap().unwrap();
    assert_eq!(state.status, RunStatus::Finished);
    assert_eq!(state.episodes_done, total);
    let r = DatasetReader::open(data.path(), "drawer-bee", VersionSel::Current).unwrap();
    r.verify().unwrap();
    let idx = r.run_episode_indices();
    assert_eq!(
        idx,
        (0..total as u64).collect::<Vec<_>>(),
        "each episode exactly once, in order"
    );
    let csv = std::fs::read_to_string(run.metrics_csv()).unwrap();
    let eps: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(
        eps,
        (0..total).map(|i| i.to_string()).collect::<Vec<_>>(),
        "metrics rows without duplicates"
    );
}

#[test]
fn bad_arguments_get_clear_errors() {
    let data = tempfile::tempdir().unwrap();
    let out = beed(data.path())
        .args(["--method", "curiosity"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown method 'curiosity'"));
    let out = beed(data.path())
        .args(["--domain", "kitchen"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown domain 'kitchen'"));
    let out = beed(data.path())
        .args(["--resume", "nope"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("no run 'nope'"));
}
