//! The HTTP API of `beed serve` (axum): thin handlers over a typed [`AppState`]. Every route is
//! declared once in [`route_table`], which builds the router and which a test checks against
//! `daemon/openapi.json`.

pub mod auth;
pub mod datasets;
pub mod error;
pub mod examples;
pub mod guard;
pub mod health;
pub mod runs;

use crate::serve::manager::RunManager;
use crate::serve::storage::Downloads;
use axum::extract::DefaultBodyLimit;
use axum::routing::{get, post, MethodRouter};
use axum::Router;
use std::sync::Arc;

/// The OpenAPI description served at `/openapi.json`.
pub const OPENAPI: &str = include_str!("../../../openapi.json");

/// What every handler shares.
#[derive(Clone)]
pub struct AppState {
    /// The runs.
    pub manager: Arc<RunManager>,
    /// Versions being downloaded (retention skips them).
    pub downloads: Arc<Downloads>,
    /// The bearer token, when one is configured (never logged).
    pub token: Option<Arc<str>>,
    /// The `Host` names this daemon answers to.
    pub hosts: guard::AllowedHosts,
}

/// Every route: its path (axum syntax), its methods, and its handlers.
pub fn route_table() -> Vec<(
    &'static str,
    &'static [&'static str],
    MethodRouter<AppState>,
)> {
    vec![
        ("/healthz", &["get"], get(health::healthz)),
        ("/metrics", &["get"], get(health::metrics)),
        ("/openapi.json", &["get"], get(health::openapi)),
        (
            "/v1/runs",
            &["get", "post"],
            get(runs::list).post(runs::start),
        ),
        ("/v1/runs/{id}", &["get"], get(runs::status)),
        ("/v1/runs/{id}/stop", &["post"], post(runs::stop)),
        ("/v1/runs/{id}/resume", &["post"], post(runs::resume)),
        ("/v1/runs/{id}/events", &["get"], get(runs::events)),
        ("/v1/example-sets", &["post"], post(examples::create)),
        ("/v1/example-sets/{id}", &["get"], get(examples::show)),
        (
            "/v1/example-sets/{id}/preview.png",
            &["get"],
            get(examples::preview),
        ),
        ("/v1/datasets", &["get"], get(datasets::list)),
        ("/v1/datasets/{name}", &["get"], get(datasets::show)),
        (
            "/v1/datasets/{name}/versions",
            &["post"],
            post(datasets::cut),
        ),
        (
            "/v1/datasets/{name}/versions/{v}",
            &["get"],
            get(datasets::version),
        ),
        (
            "/v1/datasets/{name}/versions/{v}/files/{*path}",
            &["get"],
            get(datasets::file),
        ),
    ]
}

/// The router with auth, body limit, JSON 404/405 and request tracing.
pub fn router(state: AppState) -> Router {
    let limit = state
        .manager
        .config()
        .upload_limit_mib
        .saturating_mul(1 << 20)
        .min(usize::MAX as u64) as usize;
    let mut r = Router::new();
    for (path, _, handlers) in route_table() {
        r = r.route(path, handlers);
    }
    r.fallback(health::not_found)
        .method_not_allowed_fallback(health::method_not_allowed)
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::require_token,
        ))
        .layer(DefaultBodyLimit::max(limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            guard::browser_safety,
        ))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .with_state(state)
}
