//! Bad input gets the documented 4xx with a JSON error naming the field, conflicts get 409 with
//! the reason, a full disk fails the run visibly, and the daemon keeps serving throughout.

use e2e::{tiny_run, Daemon};
use serde_json::json;

/// `(method, path, body, status, field or error substring)`.
type Case = (
    &'static str,
    String,
    Option<&'static str>,
    u16,
    &'static str,
);

fn check(d: &Daemon, cases: &[Case]) {
    for (method, path, body, status, expect) in cases {
        let r = d.request(
            method,
            path,
            body.map(|b| ("application/json", b.as_bytes())),
        );
        assert_eq!(r.status, *status, "{method} {path} {body:?}: {}", r.text());
        let v = r.json();
        let err = v["error"]
            .as_str()
            .unwrap_or_else(|| panic!("no error text: {v}"));
        assert!(!err.is_empty());
        let field = v["field"].as_str().unwrap_or("");
        assert!(
            field == *expect || err.contains(expect),
            "{method} {path} {body:?}: expected field or text {expect:?}, got {v}"
        );
    }
}

#[test]
fn bad_requests_get_their_documented_status_and_the_daemon_keeps_serving() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let d = Daemon::start(&data, &[]);
    // A dataset to aim the file routes at.
    assert_eq!(
        d.post_json("/v1/runs", &tiny_run("ok", "ds", 2)).status,
        201
    );
    d.wait_run("ok", 120, |v| v["status"] == "finished");
    let files = "/v1/datasets/ds/versions/v1/files";
    let runs = "/v1/runs".to_string();
    let cases: Vec<Case> = vec![
        ("POST", runs.clone(), Some("{"), 400, "malformed JSON"),
        ("POST", runs.clone(), Some(""), 400, "empty body"),
        ("POST", runs.clone(), Some("[1]"), 400, "JSON object"),
        (
            "POST",
            runs.clone(),
            Some(r#"{"colour": "red"}"#),
            422,
            "colour",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"domain": "moon"}"#),
            422,
            "domain",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"method": "magic"}"#),
            422,
            "method",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"preset": "huge"}"#),
            422,
            "preset",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"episodes": 0}"#),
            422,
            "episodes",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"episodes": -3}"#),
            422,
            "episodes",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"episodes": "many"}"#),
            422,
            "episodes",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"episodes": 1e12}"#),
            422,
            "episodes",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"episode_length": 0}"#),
            422,
            "episode_length",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"episode_length": 99999999}"#),
            422,
            "episode_length",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"examples": 50000000}"#),
            422,
            "examples",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"sim": {"image": {"width": 100000}}}"#),
            422,
            "sim.image.width",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"sim": {"image": {"depth": 3}}}"#),
            422,
            "sim.image.depth",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"bee": {"nonsense": 1}}"#),
            422,
            "bee",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"examples_dir": "/etc"}"#),
            422,
            "examples_dir",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"dataset": "../escape"}"#),
            422,
            "dataset",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"run_id": "a/b"}"#),
            422,
            "run_id",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"example_set": "es-missing"}"#),
            422,
            "example_set",
        ),
        (
            "POST",
            runs.clone(),
            Some(r#"{"run_id": "ok", "dataset": "other"}"#),
            409,
            "already exists",
        ),
        ("GET", "/v1/runs/nope".into(), None, 404, "no run"),
        ("GET", "/v1/runs/..%2F..%2Fetc".into(), None, 404, "no run"),
        ("POST", "/v1/runs/nope/stop".into(), None, 404, "no run"),
        (
            "POST",
            "/v1/runs/ok/stop?mode=gently".into(),
            None,
            422,
            "mode",
        ),
        ("POST", "/v1/runs/ok/stop".into(), None, 409, "not running"),
        ("POST", "/v1/runs/nope/resume".into(), None, 404, "no run"),
        ("GET", "/v1/runs/nope/events".into(), None, 404, "no run"),
        ("GET", "/v1/datasets/nope".into(), None, 404, "no dataset"),
        (
            "POST",
            "/v1/datasets/nope/versions".into(),
            None,
            404,
            "no dataset",
        ),
        (
            "GET",
            "/v1/datasets/ds/versions/v99".into(),
            None,
            404,
            "no version",
        ),
        (
            "GET",
            "/v1/datasets/ds/versions/v99.tar".into(),
            None,
            404,
            "no version",
        ),
        (
            "GET",
            "/v1/datasets/ds/versions/latest".into(),
            None,
            404,
            "not a version",
        ),
        (
            "GET",
            format!("{files}/..%2F..%2Fdataset.json"),
            None,
            400,
            "path",
        ),
        ("GET", format!("{files}/%2Fetc%2Fpasswd"), None, 400, "path"),
        (
            "GET",
            format!("{files}/meta%5Cinfo.json"),
            None,
            400,
            "path",
        ),
        ("GET", format!("{files}/meta//info.json"), None, 400, "path"),
        (
            "GET",
            format!("{files}/meta/nothing.json"),
            None,
            404,
            "no file",
        ),
        (
            "GET",
            format!("{files}/..%252F..%252Fdataset.json"),
            None,
            404,
            "no file",
        ),
        (
            "GET",
            "/v1/example-sets/nope".into(),
            None,
            404,
            "no example set",
        ),
        ("GET", "/v1/everything".into(), None, 404, "no route"),
        ("DELETE", "/v1/runs".into(), None, 405, "method"),
    ];
    check(&d, &cases);
    // Outside /v1, an unknown path is a plain page (the dashboard's), not JSON.
    let r = d.get("/v2/everything");
    assert_eq!(r.status, 404);
    assert!(
        r.content_type.starts_with("text/html"),
        "{}",
        r.content_type
    );
    // Unnormalised traversal, as raw bytes (HTTP clients would collapse the `..`).
    for p in [
        format!("{files}/../../dataset.json"),
        format!("{files}/meta/../../../../../../etc/passwd"),
        format!("{files}/%2e%2e/%2e%2e/dataset.json"),
    ] {
        let (status, text) = d.raw_status(&p);
        assert!(status == 400 || status == 404, "{p}: {text}");
        assert!(!text.contains("root:"), "{p} leaked a file");
        assert!(!text.contains("\"spec\""), "{p} leaked dataset.json");
    }
    // A symlink planted inside a published version is never followed.
    let vdir = schema::Dataset::dir(&data, "ds").join("versions/v000001");
    std::fs::rename(
        vdir.join("meta/stats.json"),
        vdir.join("meta/stats.json.orig"),
    )
    .unwrap();
    std::os::unix::fs::symlink("/etc/passwd", vdir.join("meta/stats.json")).unwrap();
    let r = d.get(&format!("{files}/meta/stats.json"));
    assert_eq!(r.status, 403, "{}", r.text());
    assert!(!r.text().contains("root:"));
    // The tar stream stops at the symlink (the transfer ends early, without it).
    let (_, t) = d.raw_status("/v1/datasets/ds/versions/v1.tar");
    assert!(!t.contains("root:x:"), "the tar followed a symlink");
    // Still serving.
    assert_eq!(d.get("/healthz").status, 200);
    assert_eq!(d.get("/v1/runs/ok").json()["status"], "finished");
}

#[test]
fn conflicts_get_409_with_the_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let cfg = tmp.path().join("daemon.toml");
    std::fs::write(&cfg, "max_concurrent_runs = 2\n").unwrap();
    let d = Daemon::start(&data, &["--config", cfg.to_str().unwrap()]);
    assert_eq!(
        d.post_json("/v1/runs", &tiny_run("a", "shared", 500))
            .status,
        201
    );
    // A second run may write the same dataset (the commit protocol allows many writers); it
    // ends after its 5 episodes, and a cut on request works while `a` writes.
    assert_eq!(
        d.post_json("/v1/runs", &tiny_run("b", "shared", 5)).status,
        201
    );
    let v = d.wait_run("b", 300, |v| v["active"] == false);
    assert_eq!(v["status"], "finished", "{v}");
    let r = d.post("/v1/datasets/shared/versions");
    assert!(r.status == 200 || r.status == 201, "{}", r.text());
    // A second run on another dataset fits the limit of 2; a third does not.
    assert_eq!(
        d.post_json("/v1/runs", &tiny_run("c", "other", 500)).status,
        201
    );
    let r = d.post_json("/v1/runs", &tiny_run("e", "third", 5));
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.text().contains("max_concurrent_runs"), "{}", r.text());
    // Resuming a running run.
    assert_eq!(d.post("/v1/runs/a/resume").status, 409);
    // Stop both (abandon drops the episode in flight), then differing spaces on `shared`.
    for id in ["a", "c"] {
        assert_eq!(
            d.post(&format!("/v1/runs/{id}/stop?mode=abandon")).status,
            202
        );
    }
    for id in ["a", "c"] {
        let v = d.wait_run(id, 120, |v| v["active"] == false);
        assert_eq!(v["status"], "stopped", "{v}");
    }
    let mut small = tiny_run("f", "shared", 2);
    small["sim"] = json!({ "image": { "width": 32, "height": 32 } });
    let r = d.post_json("/v1/runs", &small);
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.text().contains("spaces differ"), "{}", r.text());
    assert!(!data.join("runs/f").exists());
    // Nothing published was touched: every version of `shared` verifies.
    let dir = schema::Dataset::dir(&data, "shared");
    for v in schema::DatasetReader::versions(&dir).unwrap() {
        schema::DatasetReader::open(&data, "shared", schema::VersionSel::Pinned(v.to_string()))
            .unwrap()
            .verify()
            .unwrap();
    }
    assert_eq!(d.get("/healthz").status, 200);
}

#[test]
fn a_run_below_the_free_space_reserve_fails_with_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("daemon.toml");
    // 100 TiB: more than any test machine has free.
    std::fs::write(&cfg, "free_space_reserve_mib = 104857600\n").unwrap();
    let d = Daemon::start(
        &tmp.path().join("data"),
        &["--config", cfg.to_str().unwrap()],
    );
    assert_eq!(
        d.post_json("/v1/runs", &tiny_run("full", "full-ds", 3))
            .status,
        201
    );
    let v = d.wait_run("full", 120, |v| v["active"] == false);
    assert_eq!(v["status"], "failed", "{v}");
    let err = v["error"].as_str().unwrap();
    assert!(err.contains("reserve") && err.contains("resume"), "{err}");
    assert_eq!(v["episodes_done"], 0);
    let m = d.get("/metrics").text();
    assert!(
        m.contains("beed_free_space_reserve_bytes 109951162777600"),
        "{m}"
    );
    assert!(m.contains("beed_runs{status=\"failed\"} 1"), "{m}");
}
