//! Bearer-token auth: when a token is configured, every mutating route needs
//! `Authorization: Bearer <token>`; `token_protects_reads` extends that to every route except
//! `/healthz` (liveness probes stay open). The comparison is constant-time; the token and the
//! header are never logged.

use super::error::ApiError;
use super::AppState;
use axum::extract::{Request, State};
use axum::http::{header, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use subtle::ConstantTimeEq;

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
    let open =
        req.uri().path() == "/healthz" || (read && !st.manager.config().token_protects_reads);
    if open {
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
