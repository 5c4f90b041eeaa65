//! The routes the dashboard reads and the deletions it offers, on a real daemon: the page and
//! its assets, plain vs JSON 404s, one event stream for every run, a run's config, frames,
//! examples and charts, deleting runs, versions and datasets (with every refusal, and nothing
//! else touched), and single-use download tickets for the tar.

use e2e::{tiny_run, Daemon};

const TOKEN: &str = "dashboard-test-token-0123456789";

fn finished(d: &Daemon, run: &str) -> serde_json::Value {
    d.wait_run(run, 300, |v| {
        v["status"] == "finished" || v["status"] == "failed"
    })
}

/// A daemon in `dir` whose token protects reads too, with extra environment `envs`.
fn token_daemon(dir: &std::path::Path, envs: &[(String, String)]) -> Daemon {
    let tf = dir.join("token");
    std::fs::write(&tf, TOKEN).unwrap();
    let cfg = dir.join("daemon.toml");
    std::fs::write(&cfg, "token_protects_reads = true\n").unwrap();
    let data = dir.join("data");
    let args = [
        "--token-file",
        tf.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ];
    Daemon::start_with(data.as_os_str(), &data, envs, &args)
}

fn png_size(bytes: &[u8]) -> (u32, u32) {
    let r = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    (r.info().width, r.info().height)
}

#[test]
fn page_events_run_files_and_deletions() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let d = Daemon::start(&data, &[]);

    // The page: HTML without inline script, its assets, and the two kinds of 404.
    let page = d.get("/");
    assert_eq!(page.status, 200);
    assert!(page.content_type.starts_with("text/html"));
    let html = page.text();
    assert!(html.contains(r#"<script src="/assets/app.js" defer></script>"#));
    assert_eq!(
        html.matches("<script").count(),
        1,
        "inline script in the page"
    );
    let js = d.get("/assets/app.js");
    assert_eq!(js.status, 200);
    assert!(js.content_type.starts_with("text/javascript"));
    assert!(
        !js.text().contains("innerHTML"),
        "the page builds DOM from text only"
    );
    assert_eq!(d.get("/assets/style.css").status, 200);
    let nf = d.get("/no-such-page");
    assert_eq!(nf.status, 404);
    assert!(
        nf.content_type.starts_with("text/html"),
        "{}",
        nf.content_type
    );
    let nf = d.get("/v1/no-such-route");
    assert_eq!(nf.status, 404);
    assert!(nf.json()["error"].as_str().unwrap().contains("no route"));

    // A first run, then a second one watched on the one stream for every run.
    assert_eq!(d.post_json("/v1/runs", &tiny_run("a", "ds", 3)).status, 201);
    assert_eq!(finished(&d, "a")["status"], "finished");
    assert_eq!(
        d.post_json("/v1/runs", &tiny_run("keep", "other", 2))
            .status,
        201
    );
    assert_eq!(finished(&d, "keep")["status"], "finished");
    let mut ev = d.all_events();
    let (name, v) = ev.next_event().unwrap();
    assert_eq!(name, "runs");
    let ids: Vec<&str> = v["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["run_id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["a", "keep"]);
    assert_eq!(d.post_json("/v1/runs", &tiny_run("b", "ds", 2)).status, 201);
    let mut seen = Vec::new();
    while let Some((name, v)) = ev.next_event() {
        assert_eq!(v["run_id"], "b", "{name}: {v}");
        seen.push(name.clone());
        if name == "end" {
            assert_eq!(v["status"], "finished", "{v}");
            break;
        }
    }
    assert_eq!(
        seen.first().map(String::as_str),
        Some("started"),
        "{seen:?}"
    );
    assert_eq!(
        seen.iter().filter(|n| *n == "episode").count(),
        2,
        "{seen:?}"
    );

    // A run's files.
    let cfg = d.get("/v1/runs/a/config");
    assert_eq!(cfg.status, 200);
    assert!(cfg.text().contains("run_id = \"a\""), "{}", cfg.text());
    let strip = d.get("/v1/runs/a/last-episode.png");
    assert_eq!(strip.status, 200);
    assert_eq!(strip.content_type, "image/png");
    let spec = &d.get("/v1/datasets/ds").json()["spec"];
    let (w, h) = (
        spec["image"]["width"].as_u64().unwrap() as u32,
        spec["image"]["height"].as_u64().unwrap() as u32,
    );
    assert_eq!(
        png_size(&strip.body),
        (8 * w, h),
        "8 frames of a 10-step episode"
    );
    let ex = d.get("/v1/runs/a/examples.png");
    assert_eq!(ex.status, 200);
    let (ew, eh) = png_size(&ex.body);
    assert!(
        ew >= 2 * w && eh >= 2 * h,
        "4 examples on a 2×2 sheet: {ew}×{eh}"
    );
    for chart in ["interaction", "losses", "health"] {
        let r = d.get(&format!("/v1/runs/a/charts/{chart}.svg"));
        assert_eq!(r.status, 200, "{chart}");
        assert_eq!(r.content_type, "image/svg+xml");
        assert!(r.text().starts_with("<svg"), "{chart}");
    }
    assert_eq!(d.get("/v1/runs/a/charts/other.svg").status, 404);
    assert!(
        data.join("runs/a/losses.png").is_file(),
        "the folder's PNG twin"
    );

    // Versions: CURRENT cannot go; an older one can, and only it.
    let ds = d.get("/v1/datasets/ds").json();
    let versions: Vec<String> = ds["versions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().into())
        .collect();
    assert!(versions.len() >= 3, "{ds}");
    let current = ds["current"].as_str().unwrap().to_string();
    let r = d.request(
        "DELETE",
        &format!("/v1/datasets/ds/versions/{current}"),
        None,
    );
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.text().contains("CURRENT"));
    assert_eq!(
        d.request("DELETE", "/v1/datasets/ds/versions/v999", None)
            .status,
        404
    );
    let old = &versions[0];
    assert_eq!(
        d.request("DELETE", &format!("/v1/datasets/ds/versions/{old}"), None)
            .status,
        204
    );
    let after = d.get("/v1/datasets/ds").json();
    assert!(
        !after["versions"]
            .as_array()
            .unwrap()
            .iter()
            .any(|v| v == old.as_str()),
        "{after}"
    );
    assert_eq!(after["current"], current.as_str());
    assert!(!data.join(format!("datasets/ds/versions/{old}")).exists());
    let store = schema::store::LocalStore::new(&data);
    for v in schema::verify::versions(&store, "ds").unwrap() {
        assert!(
            schema::verify::check_version(&store, "ds", v)
                .problems
                .is_empty(),
            "{v}"
        );
    }

    // Runs: refused while collecting, then removed with their folder; the dataset stays.
    let mut long = tiny_run("long", "ds", 500);
    long["episode_length"] = 5.into();
    assert_eq!(d.post_json("/v1/runs", &long).status, 201);
    let r = d.request("DELETE", "/v1/runs/long", None);
    assert_eq!(r.status, 409, "{}", r.text());
    // …and its dataset cannot be deleted while it writes it.
    let r = d.request("DELETE", "/v1/datasets/ds", None);
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.text().contains("long"), "{}", r.text());
    assert_eq!(d.post("/v1/runs/long/stop?mode=abandon").status, 202);
    d.wait_run("long", 120, |v| v["active"] == false);
    assert_eq!(d.request("DELETE", "/v1/runs/a", None).status, 204);
    assert!(!data.join("runs/a").exists());
    assert_eq!(d.get("/v1/runs/a").status, 404);
    assert_eq!(d.request("DELETE", "/v1/runs/a", None).status, 404);
    assert_eq!(d.get("/v1/datasets/ds").status, 200);

    // The dataset goes; its runs and the other dataset stay.
    assert_eq!(d.request("DELETE", "/v1/datasets/ds", None).status, 204);
    assert_eq!(d.get("/v1/datasets/ds").status, 404);
    assert!(!data.join("datasets/ds").exists());
    assert_eq!(d.get("/v1/runs/b").json()["status"], "finished");
    let other = d.get("/v1/datasets/other").json();
    assert_eq!(other["total_episodes"], 2, "{other}");
    for v in schema::verify::versions(&store, "other").unwrap() {
        assert!(
            schema::verify::check_version(&store, "other", v)
                .problems
                .is_empty(),
            "{v}"
        );
    }
}

#[test]
fn tar_downloads_take_a_single_use_ticket_when_reads_need_the_token() {
    let tmp = tempfile::tempdir().unwrap();
    let d = token_daemon(tmp.path(), &[]);
    let a = d.client(Some(TOKEN));
    // The page is open; the API is not.
    assert_eq!(d.get("/").status, 200);
    assert_eq!(d.get("/assets/app.js").status, 200);
    assert_eq!(d.get("/v1/runs").status, 401);
    assert_eq!(a.post_json("/v1/runs", &tiny_run("t", "ds", 2)).status, 201);
    a.wait_run("t", 300, |v| v["status"] == "finished");
    let v = a.get("/v1/datasets/ds").json()["current"]
        .as_str()
        .unwrap()
        .to_string();
    let tar = format!("/v1/datasets/ds/versions/{v}.tar");
    assert_eq!(d.get(&tar).status, 401);
    // A ticket needs the token itself.
    let ticket_path = format!("/v1/datasets/ds/versions/{v}/download-ticket");
    assert_eq!(d.post(&ticket_path).status, 401);
    let t = a.post(&ticket_path).json();
    assert_eq!(t["expires_in_s"], 60);
    let url = t["url"].as_str().unwrap().to_string();
    assert!(url.starts_with(&tar), "{url}");
    // Not for another path, and then once only.
    let token = t["ticket"].as_str().unwrap();
    assert_eq!(
        d.get(&format!("/v1/datasets/ds?ticket={token}")).status,
        401
    );
    let r = d.get(&url);
    assert_eq!(r.status, 200, "{}", r.text());
    assert!(tar::Archive::new(&r.body[..]).entries().unwrap().count() > 3);
    assert_eq!(d.get(&url).status, 401, "a ticket is single-use");
    assert_eq!(d.get(&format!("{tar}?ticket=made-up")).status, 401);
    // Deleting needs the token too; nothing goes without it.
    for p in [
        format!("/v1/datasets/ds/versions/{v}"),
        "/v1/datasets/ds".into(),
        "/v1/runs/t".into(),
    ] {
        assert_eq!(d.request("DELETE", &p, None).status, 401, "DELETE {p}");
    }
    assert_eq!(a.get("/v1/datasets/ds").json()["current"], v.as_str());
    assert_eq!(a.get("/v1/runs/t").status, 200);
    assert_eq!(a.request("DELETE", "/v1/runs/t", None).status, 204);
}

/// A download ticket stops opening its tar once its lifetime is over (a test-only lifetime of
/// 400 ms stands for the minute), and a fresh one still opens it.
#[test]
fn a_download_ticket_expires() {
    let tmp = tempfile::tempdir().unwrap();
    let d = token_daemon(
        tmp.path(),
        &[("BEED_FAULT_TICKET_TTL_MS".into(), "400".into())],
    );
    let a = d.client(Some(TOKEN));
    assert_eq!(a.post_json("/v1/runs", &tiny_run("t", "ds", 1)).status, 201);
    a.wait_run("t", 300, |v| v["status"] == "finished");
    let v = a.get("/v1/datasets/ds").json()["current"]
        .as_str()
        .unwrap()
        .to_string();
    let ticket_path = format!("/v1/datasets/ds/versions/{v}/download-ticket");
    let stale = a.post(&ticket_path).json()["url"]
        .as_str()
        .unwrap()
        .to_string();
    std::thread::sleep(std::time::Duration::from_millis(900));
    assert_eq!(
        d.get(&stale).status,
        401,
        "an expired ticket opened the tar"
    );
    let fresh = a.post(&ticket_path).json()["url"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(d.get(&fresh).status, 200, "a live ticket was refused");
}
