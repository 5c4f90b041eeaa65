//! The API is safe to leave on 127.0.0.1 next to a browser: a hostile page can neither reach
//! it through DNS rebinding (wrong `Host`), nor make it start or delete anything (foreign
//! `Origin` on a POST or a DELETE, or a JSON body sent as a form type), and every response carries a strict
//! Content-Security-Policy and `nosniff`.

use e2e::{tiny_run, Daemon};

fn head(d: &Daemon, method: &str, path: &str, headers: &[String], body: &str) -> (u16, String) {
    let mut req = format!("{method} {path} HTTP/1.1\r\nConnection: close\r\n");
    for h in headers {
        req.push_str(h);
        req.push_str("\r\n");
    }
    req.push_str(&format!("Content-Length: {}\r\n\r\n{body}", body.len()));
    d.raw_request(&req)
}

fn runs(d: &Daemon) -> usize {
    d.get("/v1/runs").json()["runs"].as_array().unwrap().len()
}

#[test]
fn foreign_hosts_origins_and_form_bodies_are_refused_and_nothing_happens() {
    let tmp = tempfile::tempdir().unwrap();
    let d = Daemon::start(&tmp.path().join("data"), &[]);
    let host = format!("Host: {}", d.addr);
    let json = "Content-Type: application/json".to_string();
    let run_v = tiny_run("csrf", "csrf", 1);
    let run = run_v.to_string();

    // DNS rebinding: a name that is not this daemon's, even on the right port.
    let port = d.addr.rsplit(':').next().unwrap();
    let (s, t) = head(
        &d,
        "GET",
        "/v1/runs",
        &[format!("Host: rebound.example:{port}")],
        "",
    );
    assert_eq!(s, 421, "{t}");
    assert!(t.contains("allowed_hosts"), "{t}");
    let (s, _) = head(
        &d,
        "GET",
        "/v1/runs",
        &[format!("Host: localhost:{port}")],
        "",
    );
    assert_eq!(s, 200);

    // A cross-site POST: refused before the body is looked at, and no run exists.
    for origin in [
        "https://evil.example",
        "null",
        &format!("http://localhost:{port}"),
    ] {
        let hs = [host.clone(), json.clone(), format!("Origin: {origin}")];
        let (s, t) = head(&d, "POST", "/v1/runs", &hs, &run);
        assert_eq!(s, 403, "{origin}: {t}");
        assert!(t.contains("cross-site"), "{t}");
    }
    assert_eq!(runs(&d), 0);

    // A JSON body sent as a type a cross-site form can send without a preflight.
    for ct in ["text/plain", "application/x-www-form-urlencoded"] {
        let hs = [host.clone(), format!("Content-Type: {ct}")];
        let (s, t) = head(&d, "POST", "/v1/runs", &hs, &run);
        assert_eq!(s, 415, "{ct}: {t}");
        assert!(t.contains("application/json"), "{t}");
    }
    assert_eq!(runs(&d), 0);

    // The daemon's own page passes (here: a cut of a dataset that does not exist, a 404).
    let own = [host.clone(), format!("Origin: http://{}", d.addr)];
    let (s, t) = head(&d, "POST", "/v1/datasets/none/versions", &own, "");
    assert_eq!(s, 404, "{t}");

    // A cross-site DELETE of a run and of a dataset that exist: refused, and both stay.
    assert_eq!(d.post_json("/v1/runs", &run_v).status, 201);
    d.wait_run("csrf", 120, |v| v["status"] == "finished");
    for path in ["/v1/runs/csrf", "/v1/datasets/csrf"] {
        let hs = [host.clone(), "Origin: https://evil.example".to_string()];
        let (s, t) = head(&d, "DELETE", path, &hs, "");
        assert_eq!(s, 403, "{path}: {t}");
        assert_eq!(d.get(path).status, 200, "{path} was removed");
    }

    // Every response, errors included, carries the security headers.
    for path in ["/healthz", "/v1/runs", "/v1/nothing-here"] {
        let (_, t) = head(&d, "GET", path, std::slice::from_ref(&host), "");
        let t = t.to_ascii_lowercase();
        assert!(
            t.contains("content-security-policy: default-src 'none'; script-src 'self'"),
            "{path}: {t}"
        );
        assert!(!t.contains("unsafe-inline"), "{path}: {t}");
        assert!(t.contains("x-content-type-options: nosniff"), "{path}: {t}");
    }
}
