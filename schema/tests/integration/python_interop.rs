//! Python users' view: pyarrow, pandas, Pillow and the mcap readers (from the test venv that
//! `scripts/setup.sh --test` builds) read the Rust-written files and check every value, final
//! observations included; `examples/transitions.py` builds the (s, a, r, s', done) transitions;
//! where the venv has `lerobot`, `LeRobotDataset` loads the version.

use crate::common::{episode, spec, test_python, writer};
use schema::{Dataset, Provenance};
use serde_json::json;
use sha2::Digest;
use std::path::PathBuf;
use std::process::Command;

#[test]
fn pyarrow_pandas_pillow_and_mcap_read_what_rust_wrote() {
    let py = test_python();
    let root = tempfile::tempdir().unwrap();
    let s = spec();
    let eps: Vec<_> = (0..6).map(|k| episode(&s, k, 8 + k as usize)).collect();
    let mut w = Dataset::create_or_open(root.path(), "d", &s, writer()).unwrap();
    for (i, e) in eps.iter().enumerate() {
        w.commit_episode(e).unwrap();
        if i == 2 {
            w.cut_version(Provenance::default()).unwrap();
        }
    }
    w.cut_version(Provenance::default()).unwrap();
    let expected: Vec<_> = eps
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let col = |f: &dyn Fn(&schema::Step) -> Vec<f32>| e.steps.iter().map(f).collect::<Vec<_>>();
            json!({
                "episode_index": k,
                "uuid": e.meta.uuid.to_string(),
                "seed": e.meta.seed,
                "method": e.meta.method,
                "task": e.meta.task,
                "interaction": e.meta.interaction,
                "length": e.len(),
                "observation.state": col(&|s| s.state.clone()),
                "observation.environment_state": col(&|s| s.env_state.clone()),
                "action": col(&|s| s.action.clone()),
                "action.clipped": col(&|s| s.extras["action.clipped"].clone()),
                "reward": e.steps.iter().map(|s| s.reward).collect::<Vec<_>>(),
                "timestamp": e.steps.iter().map(|s| s.timestamp).collect::<Vec<_>>(),
                "image_sha256": e.steps.iter().map(|s| format!("{:x}", sha2::Sha256::digest(&s.image))).collect::<Vec<_>>(),
                "final": e.final_observation.as_ref().map(|o| json!({
                    "observation.state": o.state,
                    "observation.environment_state": o.env_state,
                    "timestamp": o.timestamp,
                    "image_sha256": format!("{:x}", sha2::Sha256::digest(&o.image)),
                })),
            })
        })
        .collect();
    let exp_path = root.path().join("expected.json");
    std::fs::write(
        &exp_path,
        serde_json::to_vec(&json!({"episodes": expected, "data_files": 2, "final_files": 2}))
            .unwrap(),
    )
    .unwrap();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(&py)
        .arg(dir.join("tests/interop.py"))
        .arg(Dataset::dir(root.path(), "d"))
        .arg(&exp_path)
        .arg(dir.join("examples/transitions.py"))
        .output()
        .unwrap_or_else(|e| panic!("running {}: {e}: run scripts/setup.sh --test", py.display()));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "the Python readers disagree with Rust:\n{text}"
    );
    assert!(text.contains("interop: ok"), "{text}");
    // Shown with --nocapture: says whether the LeRobotDataset check ran.
    println!("{text}");
}
