//! The robot path end to end through the binaries: `beed fake-bridge` (the MuJoCo-backed fake
//! Panda, a separate process speaking the bridge protocol), `beed collect --robot`, and the HTTP
//! API with a `robot` section, including a bridge that dies mid-episode.

use e2e::{
    fake_robot_examples, fake_robot_section, multipart, test_python, workspace_bin, Daemon,
    Listening,
};
use schema::{DatasetReader, VersionSel};
use std::path::Path;
use std::process::Command;

/// `beed collect --robot ROBOT --examples-dir PHOTOS --preset tiny` into `data`.
fn collect_on_robot(
    robot: &Path,
    photos: &Path,
    data: &Path,
    episodes: usize,
    length: usize,
) -> std::process::Output {
    Command::new(workspace_bin("beed"))
        .arg("collect")
        .arg("--robot")
        .arg(robot)
        .arg("--examples-dir")
        .arg(photos)
        .args(["--preset", "tiny", "--episodes", &episodes.to_string()])
        .args(["--episode-length", &length.to_string()])
        .arg("--data-dir")
        .arg(data)
        .output()
        .expect("running beed collect")
}

#[test]
fn beed_collect_with_a_robot_file_fills_a_dataset_that_verifies() {
    let tmp = tempfile::tempdir().unwrap();
    let photos = tmp.path().join("photos");
    fake_robot_examples(&photos, 8);
    let bridge = Listening::fake_bridge("127.0.0.1:0", &[], &tmp.path().join("bridge.log"));
    let robot = tmp.path().join("panda.toml");
    let section = fake_robot_section(&bridge.addr);
    let toml_text = format!(
        "[robot]\nbridge = \"{}\"\nworkspace_low = {}\nworkspace_high = {}\n",
        bridge.addr, section["workspace_low"], section["workspace_high"]
    );
    std::fs::write(&robot, toml_text).unwrap();
    let data = tmp.path().join("data");
    let out = collect_on_robot(&robot, &photos, &data, 2, 100);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("bee on panda"), "{stdout}");
    let r = DatasetReader::open(&data, "panda-bee", VersionSel::Current).unwrap();
    r.verify().unwrap();
    assert_eq!(r.episodes().len(), 2);
    assert_eq!(r.total_frames(), 200);
    let keys: Vec<_> = r.spec().extras.iter().map(|f| f.key.clone()).collect();
    for k in [
        "action.requested",
        "action.clipped",
        "robot.q",
        "robot.stamps",
    ] {
        assert!(keys.iter().any(|x| x == k), "{k} missing from {keys:?}");
    }
}

/// The Python bridge (`robot/bridge`, the one that runs on the robot PC) with its
/// stand-in robot, driven by `beed collect --robot`: the Rust client and the Python server
/// agree on the protocol, in real time (10 Hz pacing, no simulated time).
#[test]
fn beed_collects_through_the_python_bridge() {
    let tmp = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let py = test_python();
    assert!(
        py.exists(),
        "{} is missing: run scripts/setup.sh --test",
        py.display()
    );
    let mut cmd = Command::new(&py);
    cmd.args([
        "-m",
        "beed_panda_bridge",
        "--fake-robot",
        "--listen",
        "127.0.0.1:0",
    ])
    .env("PYTHONPATH", root.join("robot/bridge"));
    let bridge = Listening::start(cmd, &tmp.path().join("pybridge.log"));
    let photos = tmp.path().join("photos");
    fake_robot_examples(&photos, 4);
    let robot = tmp.path().join("panda.toml");
    std::fs::write(&robot, format!("bridge = \"{}\"\n", bridge.addr)).unwrap();
    let data = tmp.path().join("data");
    let t0 = std::time::Instant::now();
    let out = collect_on_robot(&robot, &photos, &data, 2, 20);
    let log = std::fs::read_to_string(&bridge.log).unwrap_or_default();
    assert!(
        out.status.success(),
        "{}\n{}\nbridge log:\n{log}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // 40 steps at 10 Hz cannot take less than 4 s: the client paced a real-time bridge.
    assert!(t0.elapsed().as_secs_f64() >= 4.0, "{:?}", t0.elapsed());
    let r = DatasetReader::open(&data, "panda-bee", VersionSel::Current).unwrap();
    r.verify().unwrap();
    assert_eq!(r.total_frames(), 40);
    let steps = r.episode_steps(0).unwrap();
    let first = &steps[0].state;
    let moved = steps.iter().any(|s| {
        s.state[..3]
            .iter()
            .zip(&first[..3])
            .any(|(a, b)| (a - b).abs() > 1e-3)
    });
    assert!(moved, "the stand-in arm moved under the commands");
    // Every command acts for a full period before the next observation, the first one after
    // the reset included (the bridge's own state clock says so).
    for e in r.episodes() {
        let stamps: Vec<f32> = r
            .episode_steps(e.episode_index)
            .unwrap()
            .iter()
            .map(|s| s.extras["robot.stamps"][0])
            .collect();
        let mut prev = 0.0;
        for (t, s) in stamps.iter().enumerate() {
            assert!(
                s - prev >= 0.095,
                "episode {} step {t}: {stamps:?}",
                e.episode_index
            );
            prev = *s;
        }
    }
}

#[test]
fn an_api_run_whose_bridge_dies_mid_episode_pauses_and_resumes_on_a_new_bridge() {
    let tmp = tempfile::tempdir().unwrap();
    let photos = tmp.path().join("photos");
    fake_robot_examples(&photos, 8);
    // Command 150 is step 50 of the second 100-step episode; the process exits there.
    let mut bridge = Listening::fake_bridge(
        "127.0.0.1:0",
        &["exit_at=150"],
        &tmp.path().join("bridge1.log"),
    );
    let addr = bridge.addr.clone();
    let data = tmp.path().join("data");
    let d = Daemon::start(&data, &[]);
    // Photos reach a daemon as an uploaded example set (it fits them to the camera size).
    let files: Vec<(String, Vec<u8>)> = (0..8)
        .map(|i| {
            let name = format!("{i:03}.png");
            let bytes = std::fs::read(photos.join(&name)).unwrap();
            (name, bytes)
        })
        .collect();
    let parts: Vec<(&str, &str, &[u8])> = files
        .iter()
        .map(|(n, b)| ("file", n.as_str(), b.as_slice()))
        .collect();
    let (ct, body) = multipart(&parts);
    let set = d.request("POST", "/v1/example-sets", Some((&ct, &body)));
    assert_eq!(set.status, 201, "{}", set.text());
    let set_id = set.json()["id"].as_str().unwrap().to_string();
    let cfg = serde_json::json!({
        "run_id": "arm",
        "dataset": "arm-ds",
        "preset": "tiny",
        "episodes": 3,
        "episode_length": 100,
        "version_every": 1,
        "example_set": set_id,
        "robot": fake_robot_section(&addr),
    });
    let r = d.post_json("/v1/runs", &cfg);
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["dataset"], "arm-ds", "{}", r.text());
    let st = d.wait_run("arm", 120, |v| v["active"] == false);
    assert_eq!(st["status"], "paused", "{st}");
    let why = st["error"].as_str().unwrap();
    assert!(
        why.contains("did not answer") && why.contains(&addr),
        "{why}"
    );
    assert!(bridge.wait_exit(10).is_some(), "the fake bridge exited");

    // Nothing committed was lost: episode 0 whole, episode 1 truncated where the bridge died.
    let r = DatasetReader::open(&data, "arm-ds", VersionSel::Current).unwrap();
    r.verify().unwrap();
    let lens: Vec<u64> = r.episodes().iter().map(|e| e.length).collect();
    assert_eq!(lens, vec![100, 49]);
    let t = r.episodes()[1].meta.truncation.clone().unwrap();
    assert!(t.contains("did not answer"), "{t}");

    // A new bridge on the same address; the run resumes from episode 2 and finishes.
    let _bridge2 = Listening::fake_bridge(&addr, &[], &tmp.path().join("bridge2.log"));
    let r = d.post("/v1/runs/arm/resume");
    assert_eq!(r.status, 200, "{}", r.text());
    let fin = d.wait_run("arm", 120, |v| v["active"] == false);
    assert_eq!(fin["status"], "finished", "{fin}");
    let r = DatasetReader::open(&data, "arm-ds", VersionSel::Current).unwrap();
    r.verify().unwrap();
    let idx = r.run_episode_indices();
    assert_eq!(idx, vec![0, 1, 2]);
    assert_eq!(r.total_frames(), 249);
}
