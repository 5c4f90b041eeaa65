//! Browser safety, for a daemon that any web page on the same machine can reach at
//! `127.0.0.1:7878`:
//! - a request whose `Host` is not a name this daemon listens on is refused (DNS rebinding: a
//!   hostile name that resolves to 127.0.0.1 would otherwise be same-origin with the API);
//! - a `POST` or `DELETE` whose `Origin` is not this daemon's own is refused (cross-site
//!   request forgery); clients that send no `Origin` (curl, `beed pull`, scripts) are not
//!   browsers' cross-site requests and pass;
//! - every response carries a strict `Content-Security-Policy` (no inline script, no other
//!   origins) and `X-Content-Type-Options: nosniff`.
//!
//! JSON bodies must also say `Content-Type: application/json` (checked where they are parsed,
//! [`require_json`]): a cross-site form cannot send that type without a CORS preflight, which
//! this server never grants.

use super::error::ApiError;
use super::AppState;
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::net::{IpAddr, SocketAddr};

/// The policy of every response: only this origin's scripts, styles, images (and blob: images
/// the page makes from authenticated fetches), no frames, no plugins.
pub const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
    img-src 'self' blob: data:; connect-src 'self'; base-uri 'none'; form-action 'self'; \
    frame-ancestors 'none'";

/// The `Host` values this daemon answers to.
#[derive(Clone, Debug)]
pub struct AllowedHosts {
    port: u16,
    names: Vec<String>,
    /// Listening on every address (0.0.0.0 / ::): any IP literal is a name of this machine,
    /// and IP literals cannot be rebound.
    any_ip: bool,
}

impl AllowedHosts {
    /// For a daemon bound to `addr`, also answering to the host names in `extra` (daemon.toml's
    /// `allowed_hosts`, for a machine reached by name).
    pub fn new(addr: SocketAddr, extra: &[String]) -> Self {
        let mut names: Vec<String> = vec!["localhost".into(), "127.0.0.1".into(), "::1".into()];
        if !addr.ip().is_unspecified() {
            names.push(addr.ip().to_string());
        }
        names.extend(extra.iter().map(|n| n.to_ascii_lowercase()));
        Self {
            port: addr.port(),
            names,
            any_ip: addr.ip().is_unspecified(),
        }
    }

    /// Whether `host` (a `Host` header value: `name`, `name:port`, `[v6]:port`) names this
    /// daemon.
    pub fn allows(&self, host: &str) -> bool {
        let host = host.trim().to_ascii_lowercase();
        let (name, port) = match host.strip_prefix('[') {
            Some(rest) => match rest.split_once(']') {
                Some((n, p)) => (n.to_string(), p.strip_prefix(':')),
                None => return false,
            },
            None => match host.rsplit_once(':') {
                Some((n, p)) => (n.to_string(), Some(p)),
                None => (host.clone(), None),
            },
        };
        let port_ok = match port {
            Some(p) => p.parse::<u16>().ok() == Some(self.port),
            None => self.port == 80,
        };
        port_ok && (self.names.contains(&name) || (self.any_ip && name.parse::<IpAddr>().is_ok()))
    }
}

fn refuse(status: StatusCode, msg: String) -> Response {
    ApiError::new(status, msg).into_response()
}

/// The middleware: checks `Host` and `Origin`, and adds the security headers.
pub async fn browser_safety(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    let mut resp = if !st.hosts.allows(&host) {
        refuse(
            StatusCode::MISDIRECTED_REQUEST,
            format!(
                "this daemon does not answer to Host '{host}': use http://127.0.0.1:{}/, or add the name to allowed_hosts in daemon.toml",
                st.hosts.port
            ),
        )
    } else if mutating(req.method()) && !same_origin(req.headers(), &host) {
        refuse(
            StatusCode::FORBIDDEN,
            "cross-site request refused: a POST or DELETE must come from this daemon's own page (its Origin header names another site)".into(),
        )
    } else {
        next.run(req).await
    };
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    resp
}

fn mutating(m: &Method) -> bool {
    !matches!(*m, Method::GET | Method::HEAD | Method::OPTIONS)
}

/// True without an `Origin` header, or when it is `http://<host>` (the `Host` already checked).
fn same_origin(headers: &HeaderMap, host: &str) -> bool {
    match headers.get(header::ORIGIN).map(|v| v.to_str()) {
        None => true,
        Some(Ok(o)) => o.eq_ignore_ascii_case(&format!("http://{host}")),
        Some(Err(_)) => false,
    }
}

/// Refuses a JSON body sent without `Content-Type: application/json` (415).
pub fn require_json(headers: &HeaderMap) -> Result<(), ApiError> {
    let ct = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let essence = ct.split(';').next().unwrap_or("").trim();
    if essence.eq_ignore_ascii_case("application/json") {
        Ok(())
    } else {
        Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            format!("the body must be sent with Content-Type: application/json (got '{ct}')"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_are_this_daemons_names_on_its_port() {
        let h = AllowedHosts::new("127.0.0.1:7878".parse().unwrap(), &["robot-pc".into()]);
        for ok in [
            "127.0.0.1:7878",
            "localhost:7878",
            "[::1]:7878",
            "LOCALHOST:7878",
            "robot-pc:7878",
        ] {
            assert!(h.allows(ok), "{ok}");
        }
        for bad in [
            "evil.example:7878",
            "127.0.0.1:80",
            "127.0.0.1",
            "localhost:7879",
            "",
            "[::1",
            "10.0.0.5:7878",
        ] {
            assert!(!h.allows(bad), "{bad}");
        }
        // Bound to every address: any IP literal, but still no unknown name.
        let h = AllowedHosts::new("0.0.0.0:7878".parse().unwrap(), &[]);
        assert!(h.allows("10.0.0.5:7878"));
        assert!(h.allows("[fe80::1]:7878"));
        assert!(!h.allows("rebound.example:7878"));
    }

    #[test]
    fn origins_must_be_the_page_itself() {
        let mut hm = HeaderMap::new();
        assert!(
            same_origin(&hm, "127.0.0.1:7878"),
            "no Origin: not a browser"
        );
        hm.insert(
            header::ORIGIN,
            HeaderValue::from_static("http://127.0.0.1:7878"),
        );
        assert!(same_origin(&hm, "127.0.0.1:7878"));
        assert!(!same_origin(&hm, "localhost:7878"));
        hm.insert(header::ORIGIN, HeaderValue::from_static("null"));
        assert!(!same_origin(&hm, "127.0.0.1:7878"));
        hm.insert(
            header::ORIGIN,
            HeaderValue::from_static("https://evil.example"),
        );
        assert!(!same_origin(&hm, "127.0.0.1:7878"));
    }

    #[test]
    fn json_bodies_need_their_type() {
        let mut hm = HeaderMap::new();
        assert_eq!(require_json(&hm).unwrap_err().status, 415);
        hm.insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain"));
        assert_eq!(require_json(&hm).unwrap_err().status, 415);
        hm.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json; charset=utf-8"),
        );
        assert!(require_json(&hm).is_ok());
    }
}
