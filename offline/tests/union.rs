//! SV2P on several datasets (the paper trains on a method's seeds plus random data):
//! `Sequences::append` keeps every episode, and the validation split takes the last episodes of
//! each dataset in proportion to its size; through the CLI, the checkpoint names them all.

mod common;

use offline::data::{DatasetArg, Sequences};
use std::process::Command;

fn load(root: &std::path::Path, name: &str, seq: usize) -> Sequences {
    let r = name.parse::<DatasetArg>().unwrap().open(root).unwrap();
    Sequences::load(&r, name, seq).unwrap()
}

fn same(a: &Sequences, i: usize, b: &Sequences, j: usize) -> bool {
    let ((fa, aa), (fb, ab)) = (a.window(i), b.window(j));
    fa.equal(&fb) && aa.equal(&ab)
}

#[test]
fn union_keeps_every_episode_and_validates_on_each_dataset() {
    let dir = tempfile::tempdir().unwrap();
    common::make_dataset(dir.path(), "sq-a", 8, 6, 1);
    common::make_dataset(dir.path(), "sq-b", 4, 6, 2);
    let seq = 4;
    let (a, b) = (load(dir.path(), "sq-a", seq), load(dir.path(), "sq-b", seq));
    let mut u = load(dir.path(), "sq-a", seq);
    u.append(load(dir.path(), "sq-b", seq), "sq-b").unwrap();
    assert_eq!(u.episodes(), 12);
    assert_eq!(u.parts(), &[8, 4]);
    assert_eq!(u.windows(), a.windows() + b.windows());
    // 3 held out of 12: 2 from sq-a (its episodes 6, 7), 1 from sq-b (its episode 3).
    let (train, val) = u.split(3);
    let per = a.windows() / 8;
    assert_eq!(val.len(), 3 * per);
    assert_eq!(train.len() + val.len(), u.windows());
    let (_, a_val) = a.split(2);
    let (_, b_val) = b.split(1);
    for (k, &i) in a_val.iter().enumerate() {
        assert!(same(&u, val[k], &a, i), "sq-a's held-out window {k}");
    }
    for (k, &i) in b_val.iter().enumerate() {
        assert!(
            same(&u, val[a_val.len() + k], &b, i),
            "sq-b's held-out window {k}"
        );
    }
    // One dataset: the old split, its last episodes.
    assert_eq!(a.split(2).1.len(), 2 * per);
}

#[test]
fn the_cli_trains_on_several_datasets_and_records_them() {
    let dir = tempfile::tempdir().unwrap();
    common::make_dataset(dir.path(), "sq-a", 6, 14, 1);
    common::make_dataset(dir.path(), "sq-b", 3, 14, 2);
    let ck = dir.path().join("ck");
    let out = Command::new(env!("CARGO_BIN_EXE_bee-offline"))
        .args(["train", "sv2p", "--data-dir"])
        .arg(dir.path())
        .args([
            "--dataset",
            "sq-a",
            "--dataset",
            "sq-b@v1",
            "--iterations",
            "2",
        ])
        .args(["--batch", "2", "--quiet", "--out"])
        .arg(&ck)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("sq-a@v000001 + sq-b@v000001") && err.contains("[6, 3]"),
        "{err}"
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ck.join("model.json")).unwrap()).unwrap();
    assert_eq!(meta["dataset"]["name"], "sq-a");
    assert_eq!(meta["more_datasets"][0]["name"], "sq-b");
    assert_eq!(meta["more_datasets"][0]["episodes"], 3);
    // Its evaluation's table names both datasets.
    let eval = dir.path().join("eval");
    let out = Command::new(env!("CARGO_BIN_EXE_bee-offline"))
        .args(["eval", "foresight", "--model"])
        .arg(&ck)
        .args([
            "--task",
            "open-drawer",
            "--trials",
            "1",
            "--samples",
            "4",
            "--elites",
            "2",
        ])
        .args([
            "--horizon",
            "2",
            "--replans",
            "1",
            "--allow-domain-mismatch",
            "--out",
        ])
        .arg(&eval)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(eval.join("foresight.csv")).unwrap();
    assert!(
        csv.contains(",sq-a@v000001 + sq-b@v000001,open-drawer,"),
        "{csv}"
    );
}
