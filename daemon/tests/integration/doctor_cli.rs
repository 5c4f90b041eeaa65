//! `beed doctor` on this machine: the real binary, real libtorch, real headless rendering.

use std::process::Command;

#[test]
fn doctor_passes_and_writes_a_png_frame() {
    let out = tempfile::tempdir().unwrap();
    let beed = env!("CARGO_BIN_EXE_beed");
    let run = Command::new(beed)
        .args(["doctor", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "doctor failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("MuJoCo: 3.17.0"), "{stdout}");
    assert!(stdout.contains("all checks passed"), "{stdout}");
    let png = std::fs::read(out.path().join("doctor-frame.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    // 64×64 RGB: the IHDR chunk holds width and height big-endian at bytes 16..24.
    assert_eq!(&png[16..24], &[0, 0, 0, 64, 0, 0, 0, 64]);
}

/// `beed` bounds libgomp's barrier spin by re-executing itself, and keeps a value you set.
#[test]
fn doctor_reports_the_openmp_wait_that_beed_set_or_kept() {
    let doctor = |env: &[(&str, &str)]| {
        let out = tempfile::tempdir().unwrap();
        let mut c = Command::new(env!("CARGO_BIN_EXE_beed"));
        c.args(["doctor", "--out"]).arg(out.path());
        c.env_remove("OMP_WAIT_POLICY").env_remove("GOMP_SPINCOUNT");
        for (k, v) in env {
            c.env(k, v);
        }
        String::from_utf8_lossy(&c.output().unwrap().stdout).into_owned()
    };
    let bare = doctor(&[]);
    assert!(
        bare.contains("OpenMP waiting: GOMP_SPINCOUNT=10000 (beed's bounded spin)"),
        "{bare}"
    );
    let passive = doctor(&[("OMP_WAIT_POLICY", "PASSIVE")]);
    assert!(
        passive.contains("OpenMP waiting: OMP_WAIT_POLICY=PASSIVE (set by you)"),
        "{passive}"
    );
    let mine = doctor(&[("GOMP_SPINCOUNT", "500")]);
    assert!(mine.contains("GOMP_SPINCOUNT=500 (set by you)"), "{mine}");
}

#[test]
fn doctor_help_explains_itself() {
    let run = Command::new(env!("CARGO_BIN_EXE_beed"))
        .args(["doctor", "--help"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success());
    assert!(
        stdout.contains("libtorch") && stdout.contains("--out"),
        "{stdout}"
    );
}
