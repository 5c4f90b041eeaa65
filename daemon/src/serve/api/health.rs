//! `/healthz`, `/metrics` (Prometheus text), `/openapi.json`, and the JSON 404/405 fallbacks.

use super::error::{blocking, ApiError};
use super::AppState;
use crate::runs::{self, RunStatus};
use axum::extract::State;
use axum::http::{header, StatusCode, Uri};
use axum::response::IntoResponse;
use axum::Json;
use std::fmt::Write;

/// Liveness: 200 while the daemon serves.
pub async fn healthz(State(st): State<AppState>) -> impl IntoResponse {
    Json(serde_json::json!({
        "status": "ok",
        "version": env!("CARGO_PKG_VERSION"),
        "active_runs": st.manager.active_count(),
    }))
}

/// Prometheus metrics: free space, the reserve, runs by status, downloads in flight.
pub async fn metrics(State(st): State<AppState>) -> Result<impl IntoResponse, ApiError> {
    let reg = st.manager.clone();
    let downloads = st.downloads.in_flight();
    let text = blocking(move || {
        let data = reg.data_dir();
        let free = crate::serve::storage::free_bytes(data).map_err(ApiError::internal)?;
        let mut by_status = std::collections::BTreeMap::new();
        for s in [
            RunStatus::Pending,
            RunStatus::Running,
            RunStatus::Finished,
            RunStatus::Stopped,
            RunStatus::Failed,
            RunStatus::Interrupted,
            RunStatus::Paused,
        ] {
            by_status.insert(status_name(s), 0u64);
        }
        let mut episodes = 0u64;
        for r in runs::list(reg.data()).map_err(ApiError::internal)? {
            let st = r.state().ok().flatten();
            let s = st.as_ref().map_or(RunStatus::Pending, |s| s.status);
            *by_status.entry(status_name(s)).or_default() += 1;
            episodes += st.map_or(0, |s| s.episodes_done as u64);
        }
        let datasets = schema::published::datasets(reg.store().as_ref()).map_or(0, |d| d.len());
        let mut t = String::new();
        let mut gauge = |name: &str, help: &str, lines: Vec<(String, u64)>| {
            let _ = writeln!(t, "# HELP {name} {help}\n# TYPE {name} gauge");
            for (labels, v) in lines {
                let _ = writeln!(t, "{name}{labels} {v}");
            }
        };
        gauge(
            "beed_up",
            "1 while the daemon serves.",
            vec![(String::new(), 1)],
        );
        gauge(
            "beed_free_bytes",
            "Bytes free on the data folder's filesystem.",
            vec![(String::new(), free)],
        );
        gauge(
            "beed_free_space_reserve_bytes",
            "Free space a run keeps; below it the run fails before its next episode.",
            vec![(String::new(), reg.config().reserve_bytes())],
        );
        gauge(
            "beed_runs",
            "Runs in the data folder by status.",
            by_status
                .into_iter()
                .map(|(k, v)| (format!("{{status=\"{k}\"}}"), v))
                .collect(),
        );
        gauge(
            "beed_runs_active",
            "Runs collecting in this daemon now.",
            vec![(String::new(), reg.active_count() as u64)],
        );
        gauge(
            "beed_episodes_collected",
            "Episodes committed, summed over all runs.",
            vec![(String::new(), episodes)],
        );
        gauge(
            "beed_datasets",
            "Datasets in the data location (folder or bucket).",
            vec![(String::new(), datasets as u64)],
        );
        gauge(
            "beed_downloads_in_flight",
            "Dataset file and tar downloads being streamed.",
            vec![(String::new(), downloads as u64)],
        );
        Ok(t)
    })
    .await?;
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text))
}

fn status_name(s: RunStatus) -> &'static str {
    match s {
        RunStatus::Pending => "pending",
        RunStatus::Running => "running",
        RunStatus::Finished => "finished",
        RunStatus::Stopped => "stopped",
        RunStatus::Failed => "failed",
        RunStatus::Interrupted => "interrupted",
        RunStatus::Paused => "paused",
    }
}

/// The OpenAPI description of this API.
pub async fn openapi() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "application/json")],
        super::catalog::openapi_document(),
    )
}

/// JSON 404 for unknown paths.
pub async fn not_found(uri: Uri) -> ApiError {
    ApiError::not_found(format!(
        "no route {}: GET /openapi.json lists the API",
        uri.path()
    ))
}

/// JSON 405 for a known path with the wrong method.
pub async fn method_not_allowed(uri: Uri) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!(
            "{} does not take this method: GET /openapi.json lists the API",
            uri.path()
        ),
    )
}
