//! The HTTP API of `beed serve` (axum): thin handlers over a typed [`AppState`]. Every API
//! route is declared once in [`route_table`], which builds the router and which a test checks
//! against `daemon/openapi.json`; the dashboard's page and assets ([`PAGE_ROUTES`]) are not API
//! and are exempt.

pub mod auth;
pub mod catalog;
pub mod dashboard;
pub mod datasets;
pub mod downloads;
pub mod error;
pub mod events;
pub mod examples;
pub mod guard;
pub mod health;
pub mod run_files;
pub mod runs;
pub mod versions;

use crate::serve::manager::RunManager;
use crate::serve::storage::Downloads;
use axum::extract::DefaultBodyLimit;
use axum::routing::{get, post, MethodRouter};
use axum::Router;
use std::sync::Arc;

/// The OpenAPI description as written, without the registries' enums (see
/// [`catalog::openapi_document`], which `/openapi.json` serves).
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
    /// Download tickets for tars.
    pub tickets: Arc<auth::Tickets>,
}

/// The dashboard's routes, outside the API (and outside `daemon/openapi.json`).
pub const PAGE_ROUTES: [&str; 2] = ["/", "/assets/{file}"];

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
        ("/v1/events", &["get"], get(events::all)),
        ("/v1/catalog", &["get"], get(catalog::show)),
        (
            "/v1/runs/{id}",
            &["get", "delete"],
            get(runs::status).delete(runs::delete),
        ),
        ("/v1/runs/{id}/stop", &["post"], post(runs::stop)),
        ("/v1/runs/{id}/resume", &["post"], post(runs::resume)),
        ("/v1/runs/{id}/events", &["get"], get(events::run)),
        ("/v1/runs/{id}/config", &["get"], get(run_files::config)),
        ("/v1/runs/{id}/snapshots", &["get"], get(runs::snapshots)),
        (
            "/v1/runs/{id}/last-episode.png",
            &["get"],
            get(run_files::last_episode),
        ),
        (
            "/v1/runs/{id}/examples.png",
            &["get"],
            get(run_files::examples),
        ),
        (
            "/v1/runs/{id}/charts/{file}",
            &["get"],
            get(run_files::chart),
        ),
        ("/v1/example-sets", &["post"], post(examples::create)),
        ("/v1/example-sets/{id}", &["get"], get(examples::show)),
        (
            "/v1/example-sets/{id}/preview.png",
            &["get"],
            get(examples::preview),
        ),
        ("/v1/datasets", &["get"], get(datasets::list)),
        (
            "/v1/datasets/{name}",
            &["get", "delete"],
            get(datasets::show).delete(datasets::delete),
        ),
        (
            "/v1/datasets/{name}/versions",
            &["post"],
            post(datasets::cut),
        ),
        (
            "/v1/datasets/{name}/versions/{v}",
            &["get", "delete"],
            get(datasets::version).delete(datasets::delete_version),
        ),
        (
            "/v1/datasets/{name}/versions/{v}/download-ticket",
            &["post"],
            post(datasets::ticket),
        ),
        (
            "/v1/datasets/{name}/versions/{v}/files/{*path}",
            &["get"],
            get(downloads::file),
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
    r = r
        .route(PAGE_ROUTES[0], get(dashboard::index))
        .route(PAGE_ROUTES[1], get(dashboard::asset));
    r.fallback(dashboard::fallback)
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
