//! The `bee-offline` binary end to end on small inputs: every command rejects a missing or
//! incompatible dataset version or checkpoint with a message saying what is wrong, and the
//! happy paths (a 3-iteration SV2P, a PNG-folder reward model, a one-trial sim evaluation)
//! write what they promise.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bee-offline"))
        .args(args)
        .env("LP_NUM_THREADS", "0")
        .output()
        .expect("run bee-offline")
}

fn fails_with(args: &[&str], needles: &[&str]) {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} should fail; stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: stderr lacks {n:?}:\n{err}");
    }
}

fn ok(args: &[&str]) -> String {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{args:?} failed:\n{err}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn write_pngs(dir: &Path, n: usize, x: f32) {
    std::fs::create_dir_all(dir).unwrap();
    for i in 0..n {
        let img = common::Square {
            x: x + i as f32,
            y: 20.0,
        }
        .render();
        let png = schema::image::encode_png(&img, 64, 64).unwrap();
        std::fs::write(dir.join(format!("{i}.png")), png).unwrap();
    }
}

#[test]
fn every_command_rejects_bad_datasets_and_checkpoints_clearly() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let d = root.to_str().unwrap();
    common::make_dataset(root, "sq", 3, 14, 1);
    common::make_dataset(root, "short", 2, 5, 1);
    let ck = root.join("ck");
    let ck_s = ck.to_str().unwrap();

    // Datasets: missing, missing version, malformed argument, episodes too short.
    fails_with(
        &[
            "train",
            "sv2p",
            "--data-dir",
            d,
            "--dataset",
            "nope",
            "--out",
            ck_s,
        ],
        &["cannot open dataset 'nope'", "CURRENT"],
    );
    fails_with(
        &[
            "train",
            "sv2p",
            "--data-dir",
            d,
            "--dataset",
            "sq@v9",
            "--out",
            ck_s,
        ],
        &["no version v000009", "datasets/sq/versions"],
    );
    fails_with(
        &[
            "train",
            "sv2p",
            "--data-dir",
            d,
            "--dataset",
            "sq@latest",
            "--out",
            ck_s,
        ],
        &["bad --dataset 'sq@latest'", "NAME@vN"],
    );
    fails_with(
        &[
            "train",
            "sv2p",
            "--data-dir",
            d,
            "--dataset",
            "short",
            "--out",
            ck_s,
        ],
        &["no episode has the 12 frames", "longest: 5"],
    );
    fails_with(
        &[
            "train",
            "sv2p",
            "--data-dir",
            d,
            "--dataset",
            "sq",
            "--preset",
            "huge",
            "--out",
            ck_s,
        ],
        &["unknown --preset 'huge'"],
    );
    fails_with(
        &[
            "train",
            "reward",
            "--data-dir",
            d,
            "--dataset",
            "sq@v1",
            "--task",
            "open-drawer",
            "--out",
            ck_s,
        ],
        &["square data", "drawer domain"],
    );
    fails_with(
        &[
            "train",
            "reward",
            "--data-dir",
            d,
            "--dataset",
            "sq@v2",
            "--task",
            "open-drawer",
            "--out",
            ck_s,
        ],
        &["no version v000002"],
    );
    fails_with(
        &[
            "train",
            "reward",
            "--positives",
            "/nonexistent",
            "--negatives",
            "/nonexistent",
            "--out",
            ck_s,
        ],
        &["labelled images /nonexistent"],
    );

    // A real (tiny) SV2P checkpoint through the CLI: pinned v1 recorded, loss curve written.
    let out = ok(&[
        "train",
        "sv2p",
        "--data-dir",
        d,
        "--dataset",
        "sq@v1",
        "--iterations",
        "3",
        "--batch",
        "2",
        "--out",
        ck_s,
        "--quiet",
    ]);
    assert!(out.contains("copy-last-frame"), "{out}");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ck.join("model.json")).unwrap()).unwrap();
    assert_eq!(meta["dataset"]["name"], "sq");
    assert_eq!(meta["dataset"]["version"], "v000001");
    assert_eq!(meta["config"]["preset"], "cpu");
    assert!(ck.join("loss.png").is_file() && ck.join("loss.csv").is_file());
    fails_with(
        &[
            "train",
            "sv2p",
            "--data-dir",
            d,
            "--dataset",
            "sq",
            "--iterations",
            "3",
            "--out",
            ck_s,
        ],
        &["already holds a checkpoint", "--force"],
    );

    // Foresight: the domain check, cost flags, then checkpoints that are missing or broken.
    let ev = |model: &str, extra: &[&str], needles: &[&str]| {
        let mut a = vec![
            "eval",
            "foresight",
            "--model",
            model,
            "--task",
            "open-drawer",
            "--trials",
            "1",
        ];
        a.extend_from_slice(extra);
        fails_with(&a, needles);
    };
    ev(
        ck_s,
        &[],
        &["trained on square data", "--allow-domain-mismatch"],
    );
    ev(
        ck_s,
        &["--cost", "reward"],
        &["--cost reward needs --reward"],
    );
    ev(ck_s, &["--cost", "money"], &["unknown --cost 'money'"]);
    ev("/nonexistent/ck", &[], &["no such folder"]);
    ev(d, &[], &["cannot read model.json"]);

    // A reward checkpoint from PNG folders, then used where an SV2P model is expected.
    write_pngs(&root.join("pos"), 4, 40.0);
    write_pngs(&root.join("neg"), 4, 2.0);
    let rk = root.join("rk");
    let out = ok(&[
        "train",
        "reward",
        "--positives",
        root.join("pos").to_str().unwrap(),
        "--negatives",
        root.join("neg").to_str().unwrap(),
        "--iterations",
        "3",
        "--precision",
        "bf16",
        "--out",
        rk.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.contains("checkpoint"), "{out}");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rk.join("model.json")).unwrap()).unwrap();
    let want = if bee::cpu_has_bf16() { "bf16" } else { "fp32" };
    assert_eq!(meta["training"]["precision"], want, "{meta}");
    fails_with(
        &["train", "reward", "--precision", "bf17", "--out", "x"],
        &["bf16"],
    );
    ev(
        rk.to_str().unwrap(),
        &[],
        &["holds a 'reward' model", "needs a 'sv2p' model"],
    );
    ev(
        ck_s,
        &[
            "--cost",
            "reward",
            "--reward",
            ck_s,
            "--allow-domain-mismatch",
        ],
        &["holds a 'sv2p' model", "needs a 'reward' model"],
    );

    // Damaged copies of the SV2P checkpoint.
    let copy = |name: &str| {
        let p = root.join(name);
        std::fs::create_dir_all(&p).unwrap();
        for f in ["model.json", "model.safetensors"] {
            std::fs::copy(ck.join(f), p.join(f)).unwrap();
        }
        p
    };
    let future = copy("future");
    let text = std::fs::read_to_string(future.join("model.json"))
        .unwrap()
        .replace("\"format\": 1", "\"format\": 99");
    std::fs::write(future.join("model.json"), text).unwrap();
    ev(
        future.to_str().unwrap(),
        &[],
        &["format 99 is not the supported 1"],
    );
    let noweights = copy("noweights");
    std::fs::remove_file(noweights.join("model.safetensors")).unwrap();
    ev(
        noweights.to_str().unwrap(),
        &["--allow-domain-mismatch"],
        &["model.safetensors is missing"],
    );
    let wide = copy("wide");
    let text = std::fs::read_to_string(wide.join("model.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["config"]["lstm"][0] = 12.into();
    std::fs::write(wide.join("model.json"), v.to_string()).unwrap();
    ev(
        wide.to_str().unwrap(),
        &["--allow-domain-mismatch"],
        &["does not match the config"],
    );
}

#[test]
fn one_sim_trial_writes_the_tables() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let d = root.to_str().unwrap();
    common::make_dataset(root, "sq", 2, 14, 3);
    let ck = root.join("ck");
    ok(&[
        "train",
        "sv2p",
        "--data-dir",
        d,
        "--dataset",
        "sq",
        "--iterations",
        "2",
        "--batch",
        "2",
        "--out",
        ck.to_str().unwrap(),
        "--quiet",
    ]);
    // One tiny foresight evaluation of the SV2P checkpoint: these arguments, then others.
    let base = [
        "eval",
        "foresight",
        "--model",
        ck.to_str().unwrap(),
        "--task",
        "open-drawer",
        "--elites",
        "2",
        "--horizon",
        "2",
        "--replans",
        "1",
        "--allow-domain-mismatch",
    ];
    let eval = |extra: &[&str]| ok(&[&base[..], &["--samples", "4"], extra].concat());
    let out = root.join("eval");
    let text = eval(&[
        "--trials",
        "1",
        "--random-baseline",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(text.contains("| random actions |"), "{text}");
    let csv = std::fs::read_to_string(out.join("foresight.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3, "{csv}");
    assert!(lines[0].starts_with("policy,dataset,task,cost,trials,successes,rate,ci_low,ci_high"));
    assert!(
        lines[1].contains(",sq@v000001,open-drawer,pixel,1,"),
        "{csv}"
    );
    assert!(std::fs::read_to_string(out.join("foresight.md"))
        .unwrap()
        .contains("95% CI (Wilson)"));
    assert_eq!(
        std::fs::read_to_string(out.join("trials.csv"))
            .unwrap()
            .lines()
            .count(),
        3
    );

    // The reward classifier as the planning cost.
    write_pngs(&root.join("pos"), 3, 40.0);
    write_pngs(&root.join("neg"), 3, 2.0);
    let rk = root.join("rk");
    let (pos, neg) = (root.join("pos"), root.join("neg"));
    ok(&[
        "train",
        "reward",
        "--positives",
        pos.to_str().unwrap(),
        "--negatives",
        neg.to_str().unwrap(),
        "--iterations",
        "2",
        "--out",
        rk.to_str().unwrap(),
        "--quiet",
    ]);
    let out2 = root.join("eval2");
    eval(&[
        "--trials",
        "1",
        "--cost",
        "reward",
        "--reward",
        rk.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    let csv = std::fs::read_to_string(out2.join("foresight.csv")).unwrap();
    assert!(
        csv.lines()
            .nth(1)
            .unwrap()
            .contains(",open-drawer,reward,1,"),
        "{csv}"
    );

    // Resuming: 2 trials, then the same command with 3 gives the rows of 3 uninterrupted trials.
    let rows = |dir: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(dir.join("trials.csv")).unwrap();
        // Every column but the seconds.
        (text
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string()))
        .collect()
    };
    let (whole, resumed) = (root.join("whole"), root.join("resumed"));
    let with = |n: &'static str, dir: &Path| {
        eval(&[
            "--trials",
            n,
            "--random-baseline",
            "--out",
            dir.to_str().unwrap(),
        ])
    };
    with("3", &whole);
    with("2", &resumed);
    assert_eq!(rows(&resumed).len(), 1 + 2 * 2);
    assert!(with("3", &resumed).contains("resuming: 4 trials already in"));
    assert_eq!(rows(&resumed), rows(&whole));
    assert_eq!(rows(&whole).len(), 1 + 2 * 3);
    assert_eq!(
        std::fs::read_to_string(resumed.join("foresight.csv"))
            .unwrap()
            .lines()
            .count(),
        3
    );
    // A row a crash cut short is dropped and its trial run again.
    let csv_path = resumed.join("trials.csv");
    let mut text = std::fs::read_to_string(&csv_path).unwrap();
    let kept: Vec<&str> = text.lines().take(6).collect();
    text = kept.join("\n") + "\nrandom actions,2,2,tr";
    std::fs::write(&csv_path, text).unwrap();
    assert!(with("3", &resumed).contains("resuming: 5 trials already in"));
    assert_eq!(rows(&resumed), rows(&whole));
    // So is a header a crash cut short, beside its settings.
    let torn = root.join("torn");
    std::fs::create_dir_all(&torn).unwrap();
    std::fs::copy(resumed.join("trials.json"), torn.join("trials.json")).unwrap();
    std::fs::write(torn.join("trials.csv"), "policy,tri").unwrap();
    assert!(!with("3", &torn).contains("resuming"));
    assert_eq!(rows(&torn), rows(&whole));
    // Other settings, or rows of unknown settings, are refused rather than mixed.
    let r = resumed.to_str().unwrap();
    let args = |extra: &[&'static str]| {
        [
            &base[..],
            &["--trials", "3", "--random-baseline", "--out", r],
            extra,
        ]
        .concat()
    };
    fails_with(
        &args(&["--samples", "5"]),
        &["its planner was", "choose another --out"],
    );
    fails_with(
        &args(&["--samples", "4", "--seed", "7"]),
        &["its seed was 0 and is 7 now"],
    );
    std::fs::remove_file(resumed.join("trials.json")).unwrap();
    fails_with(
        &args(&["--samples", "4"]),
        &["trials.json is missing", "choose another --out"],
    );
}
