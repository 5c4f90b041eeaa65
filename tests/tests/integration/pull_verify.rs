//! `beed pull` from a real `beed serve` on loopback and `beed verify`: a pulled version is a
//! checked copy; an interrupted or damaged copy is repaired; a corrupt source is named, and
//! nothing unlisted is touched.

use e2e::{tiny_run, workspace_bin, Daemon};
use std::path::Path;
use std::process::{Command, Output};

fn beed(args: &[&str]) -> Output {
    Command::new(workspace_bin("beed"))
        .args(args)
        .env("MUJOCO_GL", "egl")
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn manifest_files(dir: &Path) -> Vec<(String, String)> {
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    m["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["path"].as_str().unwrap().to_string(),
                f["sha256"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn pull_copies_checks_repairs_and_verify_names_bad_files() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let d = Daemon::start(&data, &[]);
    let mut run = tiny_run("p", "pull-ds", 3);
    // Long enough for one SV2P training window of the cpu preset (2 context + 10 predicted).
    run["episode_length"] = serde_json::json!(14);
    assert_eq!(d.post_json("/v1/runs", &run).status, 201);
    let fin = d.wait_run("p", 180, |v| v["active"] == false);
    assert_eq!(fin["status"], "finished", "{fin}");
    let base = format!("http://{}", d.addr);
    let out = tmp.path().join("copy");
    let o = beed(&["pull", &base, "pull-ds", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let cur = std::fs::read_to_string(data.join("datasets/pull-ds/CURRENT")).unwrap();
    let vdir = data.join("datasets/pull-ds/versions").join(cur.trim());
    // Byte for byte the daemon's version, manifest included, and nothing half-done left over.
    let files = manifest_files(&out);
    assert!(files.len() >= 5, "{files:?}");
    for (p, _) in &files {
        assert_eq!(
            std::fs::read(out.join(p)).unwrap(),
            std::fs::read(vdir.join(p)).unwrap(),
            "{p}"
        );
    }
    assert_eq!(
        std::fs::read(out.join("manifest.json")).unwrap(),
        std::fs::read(vdir.join("manifest.json")).unwrap()
    );
    assert!(!out.join(".beed-pull").exists());
    // The copy is a readable version folder.
    let r = schema::DatasetReader::open_version_dir(&out).unwrap();
    assert_eq!(r.episodes().len(), 3);
    r.verify().unwrap();

    // bee-offline trains from the pulled folder.
    let sv2p = tmp.path().join("sv2p");
    let o = Command::new(workspace_bin("bee-offline"))
        .args([
            "train",
            "sv2p",
            "--dataset",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .args(["--iterations", "2", "--out", sv2p.to_str().unwrap()])
        .env("MUJOCO_GL", "egl")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(tmp.path().join("sv2p/model.safetensors").is_file());

    // Damage: a truncated file, a file with a flipped byte, a partial download left behind,
    // and a file of the user's. The next pull fetches exactly the damaged files again.
    let (a, b) = (&files[0].0, &files[files.len() - 1].0);
    let la = std::fs::metadata(out.join(a)).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(out.join(a))
        .unwrap()
        .set_len(la / 2)
        .unwrap();
    let mut bytes = std::fs::read(out.join(b)).unwrap();
    bytes[0] ^= 0xff;
    std::fs::write(out.join(b), &bytes).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let o = beed(&["pull", &base, "pull-ds", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("2 files fetched"), "{t}");
    assert!(
        t.contains("notes.txt"),
        "the unlisted file is reported: {t}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    for (p, _) in &files {
        assert_eq!(
            std::fs::read(out.join(p)).unwrap(),
            std::fs::read(vdir.join(p)).unwrap(),
            "{p}"
        );
    }

    // A partial download is resumed with a range request and ends identical.
    std::fs::remove_file(out.join(a)).unwrap();
    let part = out.join(".beed-pull").join(format!("{a}.part"));
    std::fs::create_dir_all(part.parent().unwrap()).unwrap();
    std::fs::write(
        &part,
        &std::fs::read(vdir.join(a)).unwrap()[..(la / 3) as usize],
    )
    .unwrap();
    let o = beed(&["pull", &base, "pull-ds", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read(out.join(a)).unwrap(),
        std::fs::read(vdir.join(a)).unwrap()
    );

    // The daemon answers a range request with the tail of the file (what the resume relied on).
    let url = format!(
        "{base}/v1/datasets/pull-ds/versions/{}/files/{a}",
        cur.trim()
    );
    let r = ureq::get(&url).set("Range", "bytes=10-").call().unwrap();
    assert_eq!(r.status(), 206);
    assert_eq!(
        r.header("content-range").unwrap(),
        format!("bytes 10-{}/{la}", la - 1)
    );
    let mut tail = Vec::new();
    std::io::Read::read_to_end(&mut r.into_reader(), &mut tail).unwrap();
    assert_eq!(tail, std::fs::read(vdir.join(a)).unwrap()[10..]);
    match ureq::get(&url).set("Range", &format!("bytes={la}-")).call() {
        Err(ureq::Error::Status(416, _)) => {}
        other => panic!("a range past the end: {other:?}"),
    }

    // verify: the daemon's data is good; then a corrupt byte in the source is named by both
    // verify and pull, and the pull leaves the good copy of that file alone.
    let o = beed(&["verify", data.to_str().unwrap(), "pull-ds"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains(": ok ("));
    let mut bytes = std::fs::read(vdir.join(b)).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x55;
    std::fs::write(vdir.join(b), &bytes).unwrap();
    let o = beed(&[
        "verify",
        data.to_str().unwrap(),
        &format!("pull-ds@{}", cur.trim()),
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains(b.as_str()), "{}", text(&o));
    let good = std::fs::read(out.join(b)).unwrap();
    std::fs::write(out.join(b), b"stale").unwrap();
    let o = beed(&["pull", &base, "pull-ds", out.to_str().unwrap(), "--quiet"]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains(b.as_str()) && t.contains("do not match the manifest"),
        "{t}"
    );
    assert_ne!(
        std::fs::read(out.join(b)).unwrap(),
        good,
        "nothing wrong was moved into place"
    );

    // Bad arguments say what to do.
    let o = beed(&["pull", "gs://bucket/x", "pull-ds", out.to_str().unwrap()]);
    assert!(
        !o.status.success() && text(&o).contains("unknown location scheme"),
        "{}",
        text(&o)
    );
    let o = beed(&["pull", &base, "no-such-ds", out.to_str().unwrap()]);
    assert!(
        !o.status.success() && text(&o).contains("404"),
        "{}",
        text(&o)
    );
}
