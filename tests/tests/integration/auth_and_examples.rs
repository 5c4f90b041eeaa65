//! The bearer token (401 without it on mutating routes, reads optionally protected, never in the
//! log) and example-set uploads (real PNG decoding, one size, crop/resize, preview, size limit).

use e2e::{multipart, tiny_run, Daemon};
use serde_json::json;

const TOKEN: &str = "s3cret-token-e2e-0123456789";

#[test]
fn mutating_routes_need_the_token_and_reads_can_too() {
    let tmp = tempfile::tempdir().unwrap();
    let tf = tmp.path().join("token");
    std::fs::write(&tf, format!("{TOKEN}\n")).unwrap();
    let args = ["--token-file", tf.to_str().unwrap()];
    let d = Daemon::start(&tmp.path().join("data"), &args);
    let run = tiny_run("tok", "tok-ds", 1);
    let mutating: Vec<(&str, String)> = vec![
        ("/v1/runs", run.to_string()),
        ("/v1/runs/tok/stop", String::new()),
        ("/v1/runs/tok/resume", String::new()),
        (
            "/v1/example-sets",
            json!({"domain": "door", "count": 2}).to_string(),
        ),
        ("/v1/datasets/tok-ds/versions", String::new()),
    ];
    for (path, body) in &mutating {
        let r = d.request("POST", path, Some(("application/json", body.as_bytes())));
        assert_eq!(r.status, 401, "POST {path} without a token: {}", r.text());
        assert!(r.json()["error"].as_str().unwrap().contains("Bearer"));
    }
    // A wrong token (same length, and another length) is refused too.
    for bad in ["s3cret-token-e2e-0123456780", "x"] {
        let d2 = d.client(Some(bad));
        assert_eq!(d2.post_json("/v1/runs", &run).status, 401);
    }
    // Reads are open by default.
    assert_eq!(d.get("/v1/runs").status, 200);
    assert_eq!(d.get("/v1/datasets").status, 200);
    // With the token: success.
    let authed = d.client(Some(TOKEN));
    let r = authed.post_json("/v1/runs", &run);
    assert_eq!(r.status, 201, "{}", r.text());
    authed.wait_run("tok", 120, |v| v["status"] == "finished");
    assert_eq!(authed.post("/v1/datasets/tok-ds/versions").status, 200);
    assert!(!d.log_text().contains(TOKEN), "the token reached the log");

    // token_protects_reads: every route but /healthz needs it.
    let cfg = tmp.path().join("daemon.toml");
    std::fs::write(&cfg, "token_protects_reads = true\n").unwrap();
    let r = Daemon::start(
        &tmp.path().join("data2"),
        &[
            "--token-file",
            tf.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
        ],
    );
    assert_eq!(r.get("/healthz").status, 200);
    for p in ["/v1/runs", "/v1/datasets", "/metrics", "/openapi.json"] {
        assert_eq!(r.get(p).status, 401, "GET {p}");
    }
    let ra = r.client(Some(TOKEN));
    assert_eq!(ra.get("/v1/runs").status, 200);
}

fn png(w: u32, h: u32, rgb: [u8; 3]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut e = png::Encoder::new(&mut out, w, h);
    e.set_color(png::ColorType::Rgb);
    e.set_depth(png::BitDepth::Eight);
    let mut wr = e.write_header().unwrap();
    let px: Vec<u8> = (0..w * h).flat_map(|_| rgb).collect();
    wr.write_image_data(&px).unwrap();
    wr.finish().unwrap();
    out
}

#[test]
fn example_sets_are_decoded_checked_fitted_and_usable_by_a_run() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("daemon.toml");
    std::fs::write(&cfg, "upload_limit_mib = 1\n").unwrap();
    let d = Daemon::start(
        &tmp.path().join("data"),
        &["--config", cfg.to_str().unwrap()],
    );
    let post = |parts: &[(&str, &str, &[u8])]| {
        let (ct, body) = multipart(parts);
        d.request("POST", "/v1/example-sets", Some((&ct, &body)))
    };
    let (a, b, odd) = (
        png(120, 80, [255, 0, 0]),
        png(120, 80, [0, 0, 255]),
        png(64, 64, [0; 3]),
    );
    // Failures, each with a reason.
    let r = post(&[("file", "x.png", b"not a png at all")]);
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(
        r.text().contains("x.png") && r.text().contains("PNG"),
        "{}",
        r.text()
    );
    let mut cut = a.clone();
    cut.truncate(a.len() / 2);
    assert_eq!(post(&[("file", "cut.png", &cut)]).status, 422);
    let r = post(&[("file", "a.png", &a), ("file", "odd.png", &odd)]);
    assert_eq!(r.status, 422);
    assert!(r.text().contains("same dimensions"), "{}", r.text());
    assert_eq!(post(&[]).status, 422);
    assert_eq!(
        post(&[("file", "a.png", &a), ("width", "", b"huge")]).status,
        422
    );
    // Over upload_limit_mib: refused from the announced length, before the body is sent.
    let (status, text) = d.raw_request(&format!(
        "POST /v1/example-sets HTTP/1.1\r\nHost: {}\r\nContent-Type: multipart/form-data; boundary=b\r\nContent-Length: {}\r\nExpect: 100-continue\r\nConnection: close\r\n\r\n",
        d.addr,
        2 << 20
    ));
    assert_eq!(status, 413, "{text}");
    assert!(text.contains("upload_limit_mib"), "{text}");
    let r = d.request("POST", "/v1/example-sets", Some(("text/plain", b"hello")));
    assert_eq!(r.status, 415);
    let r = d.post_json("/v1/example-sets", &json!({"domain": "moon", "count": 2}));
    assert_eq!(r.status, 422);
    assert_eq!(r.json()["field"], "domain");

    // A good upload: 120×80 photos become 64×64 (centre crop, resize).
    let r = post(&[("file", "a.png", &a), ("file", "b.png", &b)]);
    assert_eq!(r.status, 201, "{}", r.text());
    let set = r.json();
    assert_eq!(
        (set["count"].as_u64(), set["width"].as_u64()),
        (Some(2), Some(64))
    );
    assert_eq!(set["originals"][0]["width"], 120);
    let id = set["id"].as_str().unwrap();
    assert_eq!(d.get(&format!("/v1/example-sets/{id}")).json()["count"], 2);
    let stored = std::fs::read(tmp.path().join(format!("data/example-sets/{id}/000.png"))).unwrap();
    let dec = png::Decoder::new(&stored[..]).read_info().unwrap();
    assert_eq!((dec.info().width, dec.info().height), (64, 64));
    let p = d.get(&format!("/v1/example-sets/{id}/preview.png"));
    assert_eq!((p.status, p.content_type.as_str()), (200, "image/png"));
    assert!(png::Decoder::new(&p.body[..]).read_info().is_ok());

    // The sim generates a set.
    let g = d.post_json(
        "/v1/example-sets",
        &json!({"domain": "blocks", "count": 3, "seed": 1}),
    );
    assert_eq!(g.status, 201, "{}", g.text());
    assert_eq!(g.json()["source"], "generated");

    // A run uses the uploaded set; the run folder holds exactly those examples.
    let mut run = tiny_run("ex", "ex-ds", 1);
    run["example_set"] = json!(id);
    run.as_object_mut().unwrap().remove("examples");
    let r = d.post_json("/v1/runs", &run);
    assert_eq!(r.status, 201, "{}", r.text());
    let v = d.wait_run("ex", 120, |v| v["active"] == false);
    assert_eq!(v["status"], "finished", "{v}");
    let n = std::fs::read_dir(tmp.path().join("data/runs/ex/examples"))
        .unwrap()
        .count();
    assert_eq!(n, 2);
    // A set of another size does not fit a 32×32 camera.
    let mut small = tiny_run("ex2", "ex2-ds", 1);
    small["example_set"] = json!(id);
    small["sim"] = json!({"image": {"width": 32, "height": 32}});
    let r = d.post_json("/v1/runs", &small);
    assert_eq!(r.status, 422);
    assert_eq!(r.json()["field"], "example_set");
}
