//! The main flow over HTTP: start a tiny run, follow its events, stop it, list datasets, pull
//! one version file by file and as a tar, and check every byte against the manifest.

use e2e::{sha256_hex, tiny_run, Daemon};
use std::collections::BTreeMap;
use std::io::Read;

#[test]
fn a_tiny_run_is_started_followed_stopped_and_pulled_over_http() {
    let tmp = tempfile::tempdir().unwrap();
    let mut d = Daemon::start(&tmp.path().join("data"), &[]);
    assert_eq!(d.get("/healthz").json()["status"], "ok");

    let r = d.post_json("/v1/runs", &tiny_run("flow", "flow-ds", 40));
    assert_eq!(r.status, 201, "{}", r.text());
    let v = r.json();
    assert_eq!(v["status"], "running");
    assert_eq!(v["active"], true);

    // Follow the events: the state first, then episodes; stop after two.
    let mut ev = d.events("flow");
    let (name, first) = ev.next_event().expect("first event");
    assert_eq!(name, "state");
    assert_eq!(first["run_id"], "flow");
    let mut episodes = Vec::new();
    let mut versions = Vec::new();
    let end = loop {
        let (name, data) = ev.next_event().expect("the stream ended before `end`");
        match name.as_str() {
            "episode" => {
                episodes.push(data["episode"].as_u64().unwrap());
                assert!(data["train_s"].as_f64().unwrap() >= 0.0);
                if episodes.len() == 2 {
                    let s = d.post("/v1/runs/flow/stop?mode=finish");
                    assert_eq!(s.status, 202, "{}", s.text());
                    assert_eq!(s.json()["stop_requested"], "finish");
                }
            }
            "version" => versions.push(data["version"].as_str().unwrap().to_string()),
            "end" => break data,
            "started" => {}
            other => panic!("unexpected event {other}: {data}"),
        }
        assert!(episodes.len() < 40, "the run did not stop");
    };
    assert!(ev.next_event().is_none(), "the stream closes after `end`");
    assert_eq!(end["status"], "stopped");
    let done = end["episodes_done"].as_u64().unwrap();
    assert!((2..40).contains(&done), "{end}");
    assert_eq!(
        episodes,
        (0..done).collect::<Vec<_>>(),
        "every episode once, in order"
    );
    assert!(!versions.is_empty());

    let st = d.get("/v1/runs/flow").json();
    assert_eq!(st["status"], "stopped");
    assert_eq!(st["active"], false);
    assert!(st["last_episode"]["vae_loss"].is_number(), "{st}");
    assert!(st["episode_seconds"].as_f64().unwrap() > 0.0);
    let list = d.get("/v1/runs").json();
    assert_eq!(list["runs"].as_array().unwrap().len(), 1);

    // Datasets.
    let ds = d.get("/v1/datasets").json();
    let entry = &ds["datasets"][0];
    assert_eq!(entry["name"], "flow-ds");
    assert_eq!(entry["total_episodes"].as_u64(), Some(done));
    let cur = entry["current"].as_str().unwrap().to_string();
    assert_eq!(cur, *versions.last().unwrap());
    let detail = d.get("/v1/datasets/flow-ds").json();
    assert_eq!(detail["spec"]["image"]["width"], 64);
    assert_eq!(
        detail["version_details"].as_array().unwrap().len(),
        versions.len()
    );

    // The manifest, byte for byte, and its checksum file.
    let m = d.get(&format!("/v1/datasets/flow-ds/versions/{cur}"));
    assert_eq!(m.status, 200);
    let manifest = m.json();
    assert_eq!(manifest["total_episodes"].as_u64(), Some(done));
    let sha_file = d.get(&format!(
        "/v1/datasets/flow-ds/versions/{cur}/files/manifest.sha256"
    ));
    assert_eq!(sha_file.text().trim(), sha256_hex(&m.body));

    // Every file, one by one.
    let files = manifest["files"].as_array().unwrap();
    assert!(files
        .iter()
        .any(|f| f["path"].as_str().unwrap().starts_with("data/")));
    let mut want = BTreeMap::new();
    for f in files {
        let path = f["path"].as_str().unwrap();
        let r = d.get(&format!("/v1/datasets/flow-ds/versions/{cur}/files/{path}"));
        assert_eq!(r.status, 200, "{path}: {}", r.text());
        assert_eq!(r.body.len() as u64, f["bytes"].as_u64().unwrap(), "{path}");
        assert_eq!(sha256_hex(&r.body), f["sha256"].as_str().unwrap(), "{path}");
        assert_eq!(
            r.sha256.as_deref(),
            f["sha256"].as_str(),
            "{path}: X-Sha256"
        );
        want.insert(
            format!("{cur}/{path}"),
            f["sha256"].as_str().unwrap().to_string(),
        );
    }
    want.insert(format!("{cur}/manifest.json"), sha256_hex(&m.body));
    want.insert(format!("{cur}/manifest.sha256"), sha256_hex(&sha_file.body));

    // The whole version as a tar: the same files, the same bytes.
    let t = d.get(&format!("/v1/datasets/flow-ds/versions/{cur}.tar"));
    assert_eq!(t.status, 200);
    assert_eq!(t.content_type, "application/x-tar");
    let mut got = BTreeMap::new();
    let mut ar = tar::Archive::new(&t.body[..]);
    for e in ar.entries().unwrap() {
        let mut e = e.unwrap();
        let name = e.path().unwrap().to_string_lossy().to_string();
        let mut b = Vec::new();
        e.read_to_end(&mut b).unwrap();
        got.insert(name, sha256_hex(&b));
    }
    assert_eq!(got, want);

    // The same version on disk verifies through the reader, and holds the run's episodes.
    let r =
        schema::DatasetReader::open(&d.data_dir, "flow-ds", schema::VersionSel::Current).unwrap();
    r.verify().unwrap();
    assert_eq!(r.episodes().len() as u64, done);

    // Nothing pending: cutting now returns the current version.
    let c = d.post("/v1/datasets/flow-ds/versions");
    assert_eq!(c.status, 200, "{}", c.text());
    assert_eq!(c.json()["created"], false);
    assert_eq!(c.json()["version"], cur.as_str());

    // Metrics and the OpenAPI document.
    let metrics = d.get("/metrics").text();
    assert!(metrics.contains("beed_free_bytes "), "{metrics}");
    assert!(
        metrics.contains("beed_runs{status=\"stopped\"} 1"),
        "{metrics}"
    );
    assert!(d.get("/openapi.json").json()["paths"]["/v1/runs"].is_object());

    assert!(d.terminate(60), "clean exit on SIGTERM");
}

#[test]
fn sigterm_stops_a_running_run_gracefully() {
    let tmp = tempfile::tempdir().unwrap();
    let mut d = Daemon::start(&tmp.path().join("data"), &[]);
    let r = d.post_json("/v1/runs", &tiny_run("term", "term-ds", 200));
    assert_eq!(r.status, 201, "{}", r.text());
    d.wait_run("term", 120, |v| v["episodes_done"].as_u64() >= Some(1));
    assert!(d.terminate(120), "clean exit on SIGTERM");
    // The run stopped cleanly (not interrupted), every complete episode is in a version.
    let st: serde_json::Value = serde_json::from_slice(
        &std::fs::read(tmp.path().join("data/runs/term/state.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(st["status"], "stopped", "{st}");
    let r = schema::DatasetReader::open(
        &tmp.path().join("data"),
        "term-ds",
        schema::VersionSel::Current,
    )
    .unwrap();
    r.verify().unwrap();
    assert_eq!(
        r.episodes().len() as u64,
        st["episodes_done"].as_u64().unwrap()
    );
}

#[test]
fn retention_keeps_the_newest_versions_and_current() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("daemon.toml");
    std::fs::write(&cfg, "keep_versions = 2\n").unwrap();
    let d = Daemon::start(
        &tmp.path().join("data"),
        &["--config", cfg.to_str().unwrap()],
    );
    let mut run = tiny_run("ret", "ret-ds", 5);
    run["version_every"] = serde_json::json!(1);
    assert_eq!(d.post_json("/v1/runs", &run).status, 201);
    let fin = d.wait_run("ret", 180, |v| v["active"] == false);
    assert_eq!(fin["status"], "finished", "{fin}");
    let ds = d.get("/v1/datasets/ret-ds").json();
    let versions: Vec<&str> = ds["versions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(versions, ["v000004", "v000005"], "{ds}");
    assert_eq!(ds["current"], "v000005");
    // The newest version is complete on its own (data files are hard links, not references).
    let r =
        schema::DatasetReader::open(&d.data_dir, "ret-ds", schema::VersionSel::Current).unwrap();
    r.verify().unwrap();
    assert_eq!(r.episodes().len(), 5);
    assert_eq!(d.get("/v1/datasets/ret-ds/versions/v1").status, 404);
}
