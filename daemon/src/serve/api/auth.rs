//! Bearer-token auth: when a token is configured, every mutating route needs
//! `Authorization: Bearer <token>`; `token_protects_reads` extends that to every route
//! but `/healthz` (liveness probes) and the dashboard page and its assets (the page asks for
//! the token and sends it on every call). The comparison is constant-time; the
//! token and the header are never logged. A version's tar can also be opened once with a
//! download ticket (`?ticket=`), since a browser download cannot send a header.

use super::error::ApiError;
use super::AppState;
use axum::extract::{Request, State};
use axum::http::{header, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use schema::VersionId;
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};
use subtle::ConstantTimeEq;

/// How long a download ticket stays valid.
pub const TICKET_TTL: Duration = Duration::from_secs(60);

/// [`TICKET_TTL`], or (test-only) `BEED_FAULT_TICKET_TTL_MS=<ms>`, so that a test can watch a
/// ticket expire without waiting a minute.
pub fn ticket_ttl() -> Duration {
    std::env::var("BEED_FAULT_TICKET_TTL_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .map_or(TICKET_TTL, Duration::from_millis)
}

/// Single-use download tickets: which version's tar each opens, and until when.
#[derive(Debug, Default)]
pub struct Tickets {
    open: Mutex<HashMap<String, (String, VersionId, Instant)>>,
}

impl Tickets {
    /// A new ticket for the tar of `name`@`v`.
    pub fn issue(&self, name: &str, v: VersionId) -> String {
        let t = format!(
            "{}{}",
            uuid::Uuid::new_v4().simple(),
            uuid::Uuid::new_v4().simple()
        );
        let mut m = self.open.lock().expect("tickets lock");
        m.retain(|_, (_, _, until)| *until > Instant::now());
        m.insert(
            t.clone(),
            (name.to_string(), v, Instant::now() + ticket_ttl()),
        );
        t
    }

    /// Whether `path` is the tar of a version and `query` carries a live ticket for it; the
    /// ticket is used up either way once presented for its own tar.
    pub fn redeem(&self, path: &str, query: Option<&str>) -> bool {
        let Some(t) = query
            .into_iter()
            .flat_map(|q| q.split('&'))
            .find_map(|kv| kv.strip_prefix("ticket="))
        else {
            return false;
        };
        let mut m = self.open.lock().expect("tickets lock");
        let Some((name, v, until)) = m.get(t).cloned() else {
            return false;
        };
        if path != format!("/v1/datasets/{name}/versions/{v}.tar") {
            return false;
        }
        m.remove(t);
        until > Instant::now()
    }
}

/// True when `presented` equals `token`, in time independent of where they differ.
pub fn token_matches(presented: &[u8], token: &[u8]) -> bool {
    presented.len() == token.len() && bool::from(presented.ct_eq(token))
}

/// The middleware.
pub async fn require_token(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let Some(token) = &st.token else {
        return next.run(req).await;
    };
    let read = matches!(*req.method(), Method::GET | Method::HEAD);
    let path = req.uri().path();
    let page = path == "/" || path.starts_with("/assets/");
    let open = path == "/healthz" || (read && (page || !st.manager.config().token_protects_reads));
    if open {
        return next.run(req).await;
    }
    if read && st.tickets.redeem(path, req.uri().query()) {
        return next.run(req).await;
    }
    let presented = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    match presented {
        Some(p) if token_matches(p.as_bytes(), token.as_bytes()) => next.run(req).await,
        Some(_) => unauthorized("the bearer token is wrong"),
        None => unauthorized(
            "this route needs `Authorization: Bearer <token>` (the token in the daemon's --token-file)",
        ),
    }
}

fn unauthorized(msg: &str) -> Response {
    let mut r = ApiError::new(StatusCode::UNAUTHORIZED, msg).into_response();
    r.headers_mut().insert(
        header::WWW_AUTHENTICATE,
        header::HeaderValue::from_static("Bearer"),
    );
    r
}
