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
