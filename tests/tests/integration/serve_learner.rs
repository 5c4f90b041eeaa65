//! `beed serve` runs a learner (`role = "learner"`) and two collectors that act with its
//! snapshots like any runs: started and watched through the API, each to the end. The
//! learner's view reports its busy fraction, backlog and newest snapshot, its snapshots route
//! lists what it kept and pruned, and each collector's view names the snapshot it acts with.

use e2e::{tiny_run, Daemon};

#[test]
fn serve_runs_a_learner_and_the_collectors_that_act_with_it() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let cfg = tmp.path().join("daemon.toml");
    std::fs::write(&cfg, "max_concurrent_runs = 3\n").unwrap();
    let d = Daemon::start_with(
        data.as_os_str(),
        &data,
        &[],
        &["--config", cfg.to_str().unwrap()],
    );

    // A learner for a method that trains nothing is refused, naming the field.
    let mut bad = tiny_run("l", "shared", 4);
    bad["role"] = "learner".into();
    bad["method"] = "random".into();
    let r = d.post_json("/v1/runs", &bad);
    assert_eq!(r.status, 422, "{}", r.text());
    assert_eq!(r.json()["field"], "method", "{}", r.text());

    let mut learner = tiny_run("l", "shared", 4);
    learner["role"] = "learner".into();
    learner["keep_snapshots"] = 1.into();
    let r = d.post_json("/v1/runs", &learner);
    assert_eq!(r.status, 201, "{}", r.text());
    for w in 0..2u64 {
        let mut c = tiny_run(&format!("c{w}"), "shared", 2);
        c["seed"] = w.into();
        c["learner"] = "l".into();
        c["max_policy_lag"] = 1.into();
        let r = d.post_json("/v1/runs", &c);
        assert_eq!(r.status, 201, "{}", r.text());
    }
    let done = |v: &serde_json::Value| v["status"] == "finished" || v["status"] == "failed";
    for id in ["c0", "c1", "l"] {
        let v = d.wait_run(id, 600, done);
        assert_eq!(v["status"], "finished", "{id}: {v}");
    }

    let l = d.get("/v1/runs/l").json();
    assert_eq!(l["episodes_done"], 4, "{l}");
    let fig = &l["learner"];
    assert!(fig["busy_fraction"].as_f64().unwrap() > 0.0, "{l}");
    assert_eq!(fig["latest_snapshot"]["seq"], 4, "{l}");
    let s = d.get("/v1/runs/l/snapshots").json();
    assert_eq!(s["latest"]["seq"], 4, "{s}");
    assert_eq!(s["models"]["keep_snapshots"], 1, "{s}");
    let kept = s["snapshots"].as_array().unwrap();
    assert!(kept.iter().any(|k| k["seq"] == 4), "{s}");
    assert!(
        s["acting"].as_array().unwrap().is_empty(),
        "finished collectors hold no lease: {s}"
    );
    for id in ["c0", "c1"] {
        let c = d.get(&format!("/v1/runs/{id}")).json();
        assert_eq!(c["acting"]["learner"], "l", "{c}");
        assert!(
            c["acting"]["snapshot"]["seq"].as_u64().is_some(),
            "{id} acted with the learner's snapshot: {c}"
        );
        let lag = c["acting"]["lag"].as_u64().unwrap();
        assert!(lag <= 1, "max_policy_lag = 1, lag {lag}: {c}");
        assert!(c.get("learner").is_none(), "{c}");
    }
    // A collector's snapshots route is empty, not an error; an unknown run is a 404.
    let s = d.get("/v1/runs/c0/snapshots").json();
    assert!(s["snapshots"].as_array().unwrap().is_empty(), "{s}");
    assert_eq!(d.get("/v1/runs/nope/snapshots").status, 404);
}
