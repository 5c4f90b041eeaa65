//! `beed serve --data-dir s3://…` on a real S3 server (SeaweedFS `weed mini`): a run started
//! over HTTP writes its dataset and run folder into the bucket; the dataset routes list and
//! serve what the bucket holds (manifest, ranged file, tar), byte for byte; a daemon on a new
//! machine (a fresh cache) finds the run again; and retention (`keep_versions`) removes old
//! versions from the bucket without touching `CURRENT`.

use e2e::{sha256_hex, tiny_run, Daemon};
use s3test::Weed;
use schema::store::{S3Store, Store};
use std::path::Path;

fn daemon(weed: &Weed, machine: &Path, args: &[&str]) -> Daemon {
    let mut envs = weed.vars();
    envs.push((
        "BEED_CACHE".into(),
        machine.join("cache").display().to_string(),
    ));
    std::fs::create_dir_all(machine).unwrap();
    Daemon::start_with(
        "s3://beed-test/lab".as_ref(),
        &machine.join("serve"),
        &envs,
        args,
    )
}

fn finished(d: &Daemon, run: &str) -> serde_json::Value {
    d.wait_run(run, 300, |v| {
        v["status"] == "finished" || v["status"] == "failed"
    })
}

#[test]
fn serve_on_a_bucket_lists_and_serves_its_datasets_and_finds_its_runs_on_a_new_machine() {
    let Some(weed) = Weed::start() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let store = S3Store::from_vars(s3test::BUCKET, "lab", weed.vars()).unwrap();
    let cfg = tmp.path().join("daemon.toml");
    std::fs::write(&cfg, "keep_versions = 1\n").unwrap();
    let cfg_arg = ["--config", cfg.to_str().unwrap()];

    let d = daemon(&weed, &tmp.path().join("machine-a"), &cfg_arg);
    let r = d.post_json("/v1/runs", &tiny_run("r1", "ds", 3));
    assert_eq!(r.status, 201, "{}", r.text());
    let v = finished(&d, "r1");
    assert_eq!(v["status"], "finished", "{v}");

    // The run folder lives in the bucket.
    let (state, _) = store
        .get("runs/r1/state.json")
        .unwrap()
        .expect("state.json");
    let state: serde_json::Value = serde_json::from_slice(&state).unwrap();
    assert_eq!(state["episodes_done"], 3);
    assert!(store.head("runs/r1/metrics.csv").unwrap().is_some());

    // The dataset routes read the bucket.
    let list = d.get("/v1/datasets").json();
    let ds = &list["datasets"][0];
    assert_eq!(ds["name"], "ds", "{list}");
    assert_eq!(ds["total_episodes"], 3, "{list}");
    let current = ds["current"].as_str().unwrap().to_string();
    // keep_versions = 1: only CURRENT is left (the run cut every 2 episodes, then at the end).
    assert_eq!(ds["versions"], serde_json::json!([current]), "{list}");
    let older: Vec<String> = store
        .list("datasets/ds/versions/")
        .unwrap()
        .into_iter()
        .map(|o| o.key)
        .filter(|k| !k.contains(&current))
        .collect();
    assert!(older.is_empty(), "pruned versions left objects: {older:?}");
    let show = d.get("/v1/datasets/ds").json();
    assert_eq!(show["spec"]["fps"], state_fps(&store), "{show}");
    assert_eq!(show["version_details"][0]["total_episodes"], 3, "{show}");

    // The manifest, byte for byte.
    let vkey = format!("datasets/ds/versions/{current}");
    let (manifest_bytes, _) = store
        .get(&format!("{vkey}/manifest.json"))
        .unwrap()
        .unwrap();
    let r = d.get(&format!("/v1/datasets/ds/versions/{current}"));
    assert_eq!(r.status, 200);
    assert_eq!(r.body, manifest_bytes);
    let manifest: serde_json::Value = serde_json::from_slice(&manifest_bytes).unwrap();
    let files = manifest["files"].as_array().unwrap();

    // One file whole and from an offset: the bucket's bytes, with their sha256.
    let f = files
        .iter()
        .max_by_key(|f| f["bytes"].as_u64().unwrap())
        .unwrap();
    let rel = f["path"].as_str().unwrap();
    let (want, _) = store.get(&format!("{vkey}/{rel}")).unwrap().unwrap();
    let url = format!("/v1/datasets/ds/versions/{current}/files/{rel}");
    let whole = d.get(&url);
    assert_eq!(whole.status, 200);
    assert_eq!(whole.body, want);
    assert_eq!(whole.sha256.as_deref(), f["sha256"].as_str());
    let from = want.len() / 3;
    let part = d.request_with("GET", &url, &[("Range", format!("bytes={from}-").as_str())]);
    assert_eq!(part.status, 206);
    assert_eq!(part.body, want[from..]);

    // The tar holds every listed file with the manifest's sha256.
    let tar = d.get(&format!("/v1/datasets/ds/versions/{current}.tar"));
    assert_eq!(tar.status, 200);
    let mut seen = 0;
    for e in tar::Archive::new(&tar.body[..]).entries().unwrap() {
        let mut e = e.unwrap();
        let name = e.path().unwrap().to_string_lossy().into_owned();
        let mut b = Vec::new();
        std::io::Read::read_to_end(&mut e, &mut b).unwrap();
        let rel = name
            .strip_prefix(&format!("{current}/"))
            .unwrap()
            .to_string();
        if let Some(f) = files.iter().find(|f| f["path"] == rel.as_str()) {
            assert_eq!(f["sha256"].as_str().unwrap(), sha256_hex(&b), "{rel}");
            seen += 1;
        }
    }
    assert_eq!(seen, files.len());

    // Nothing new to cut: the current version again.
    let r = d.post("/v1/datasets/ds/versions");
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["version"], current.as_str());
    drop(d);

    // A daemon on another machine finds the run in the bucket, and a second run there
    // appends to the same dataset.
    let d = daemon(&weed, &tmp.path().join("machine-b"), &cfg_arg);
    let v = d.get("/v1/runs/r1").json();
    assert_eq!(v["status"], "finished", "{v}");
    assert_eq!(v["episodes_done"], 3, "{v}");
    let r = d.post_json("/v1/runs", &tiny_run("r1", "ds", 1));
    assert_eq!(r.status, 409, "a run id taken in the bucket: {}", r.text());
    let r = d.post_json("/v1/runs", &tiny_run("r2", "ds", 2));
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(finished(&d, "r2")["status"], "finished");
    let ds = d.get("/v1/datasets/ds").json();
    assert_eq!(ds["total_episodes"], 5, "{ds}");
    assert_eq!(ds["versions"].as_array().unwrap().len(), 1, "{ds}");
    for v in schema::verify::versions(&store, "ds").unwrap() {
        let c = schema::verify::check_version(&store, "ds", v);
        assert!(c.problems.is_empty(), "{v}: {:?}", c.problems);
    }
}

/// The fps recorded in the bucket's `dataset.json`.
fn state_fps(store: &S3Store) -> serde_json::Value {
    let (b, _) = store.get("datasets/ds/dataset.json").unwrap().unwrap();
    serde_json::from_slice::<serde_json::Value>(&b).unwrap()["spec"]["fps"].clone()
}
