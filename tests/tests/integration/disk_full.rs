//! Disk full, for real: a collector writes into a 256 MiB tmpfs (room for the two `tiny`
//! checkpoints of the checkpoint swap) that fills up mid-run (a real
//! ENOSPC, no reserve to stop it first). The run fails with a clear error, every published
//! version still verifies, and once space is freed `--resume` finishes the run.
//!
//! Mounting needs root. Outside CI a refused mount skips the test with a message; under
//! `CI=true` a skip is a failure.

use e2e::workspace_bin;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A tmpfs mounted at a temporary folder, unmounted on drop.
struct Tmpfs(tempfile::TempDir);

impl Tmpfs {
    fn mount(mib: u64) -> Option<Tmpfs> {
        let dir = tempfile::tempdir().unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mib}m"), "tmpfs"])
            .arg(dir.path())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "mount -t tmpfs was refused under CI=true: this test must run in CI (as root)"
            );
            eprintln!("skipped: cannot mount a tmpfs here (needs root)");
            return None;
        }
        Some(Tmpfs(dir))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.0.path()).status();
    }
}

fn collect(data: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(workspace_bin("beed"));
    c.args(["collect", "--data-dir", data.to_str().unwrap()])
        .args(extra)
        .env("MUJOCO_GL", "egl")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

fn episodes_done(data: &Path) -> u64 {
    std::fs::read(data.join("runs/full/state.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|v| v["episodes_done"].as_u64())
        .unwrap_or(0)
}

/// Fills the filesystem of `dir` with one file until ENOSPC.
fn fill(dir: &Path) -> std::path::PathBuf {
    use std::io::Write;
    let p = dir.join("filler");
    let mut f = std::fs::File::create(&p).unwrap();
    let block = vec![0u8; 1 << 16];
    while f.write_all(&block).is_ok() {}
    let _ = f.sync_all();
    p
}

#[test]
fn a_full_disk_fails_the_run_clearly_keeps_versions_intact_and_resume_finishes() {
    let Some(fs) = Tmpfs::mount(256) else { return };
    let data = fs.0.path().join("data");
    let cfg_dir = tempfile::tempdir().unwrap();
    let cfg = cfg_dir.path().join("run.toml");
    std::fs::write(&cfg, "version_every = 10\n").unwrap();
    let mut child = collect(
        &data,
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--domain",
            "drawer",
            "--preset",
            "tiny",
            "--method",
            "random",
            "--episodes",
            "150",
            "--episode-length",
            "20",
            "--examples",
            "4",
            "--run-id",
            "full",
            "--dataset",
            "full-ds",
        ],
    )
    .spawn()
    .unwrap();
    let t0 = Instant::now();
    while episodes_done(&data) < 20 {
        assert!(t0.elapsed() < Duration::from_secs(600), "no progress");
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Mid-episode: fill every byte that is left.
    let filler = fill(fs.0.path());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the run should fail on a full disk");
    assert!(
        err.contains("No space left on device") && err.contains("free"),
        "the error says the disk is full and what to do: {err}"
    );
    // Every published version verifies.
    let verify = Command::new(workspace_bin("beed"))
        .args(["verify", data.to_str().unwrap(), "full-ds"])
        .output()
        .unwrap();
    assert!(
        verify.status.success(),
        "{}",
        String::from_utf8_lossy(&verify.stdout)
    );
    // Space freed: the run resumes and finishes, each episode once.
    std::fs::remove_file(filler).unwrap();
    let out = collect(&data, &["--resume", "full"]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = schema::DatasetReader::open(&data, "full-ds", schema::VersionSel::Current).unwrap();
    r.verify().unwrap();
    let idx = r.run_episode_indices();
    assert_eq!(idx, (0..150).collect::<Vec<u64>>());
}
