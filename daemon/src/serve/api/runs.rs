//! `/v1/runs`: start (a JSON run config), list, status, stop, resume and delete.

use super::error::{blocking, ApiError};
use super::AppState;
use crate::collect::control::StopMode;
use crate::runs::config::RunConfig;
use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::Json;
use std::collections::HashMap;

/// Parses and validates a run config from a JSON body: 400 for malformed JSON, 422 naming the
/// field for a wrong type, an unknown field or a bad value.
pub fn parse_run_config(body: &[u8], data_dir: &std::path::Path) -> Result<RunConfig, ApiError> {
    if body.iter().all(u8::is_ascii_whitespace) {
        return Err(ApiError::bad_request(
            "empty body: send a run config as a JSON object",
        ));
    }
    let v: serde_json::Value = serde_json::from_slice(body)
        .map_err(|e| ApiError::bad_request(format!("malformed JSON: {e}")))?;
    if !v.is_object() {
        return Err(ApiError::bad_request(
            "the run config must be a JSON object",
        ));
    }
    let mut cfg: RunConfig = serde_path_to_error::deserialize(v).map_err(|e| {
        // The path names the offending key, unknown keys included (`sim.image.widthx`).
        let field = e.path().to_string();
        let msg = e.inner().to_string();
        ApiError::invalid(field, format!("invalid run config: {msg}"))
    })?;
    let invalid = |e: crate::runs::config::FieldError| ApiError::invalid(e.field, e.message);
    cfg.validate().map_err(invalid)?;
    if cfg.examples_dir.is_some() {
        return Err(ApiError::invalid(
            "examples_dir",
            "examples_dir (a server path) is not accepted over HTTP: upload the images with POST /v1/example-sets and pass its id as example_set",
        ));
    }
    if let Some(id) = cfg.example_set.clone() {
        cfg.resolve_example_set(data_dir)
            .map_err(|e| ApiError::invalid("example_set", format!("{e:#}")))?;
        let info = crate::serve::example_sets::load_info(data_dir, &id).ok_or_else(|| {
            ApiError::invalid("example_set", format!("example set '{id}' is unreadable"))
        })?;
        let (w, h) = (cfg.sim.image.width, cfg.sim.image.height);
        if (info.width, info.height) != (w, h) {
            return Err(ApiError::invalid(
                "example_set",
                format!("example set '{id}' is {}×{}, the run's camera is {w}×{h}: make a set for this size", info.width, info.height),
            ));
        }
    }
    cfg.resolve(crate::runs::now_unix()).map_err(invalid)?;
    Ok(cfg)
}

/// `POST /v1/runs`: 201 with the run once it is collecting.
pub async fn start(
    State(st): State<AppState>,
    headers: axum::http::HeaderMap,
    body: Bytes,
) -> Result<impl IntoResponse, ApiError> {
    super::guard::require_json(&headers)?;
    let data = st.manager.data_dir().to_path_buf();
    let cfg = blocking(move || parse_run_config(&body, &data)).await?;
    let view = st.manager.start(cfg).await?;
    Ok((StatusCode::CREATED, Json(view)))
}

/// `GET /v1/runs`.
pub async fn list(State(st): State<AppState>) -> Result<impl IntoResponse, ApiError> {
    let reg = st.manager.clone();
    let runs = blocking(move || Ok(reg.list()?)).await?;
    Ok(Json(serde_json::json!({ "runs": runs })))
}

/// `GET /v1/runs/{id}`.
pub async fn status(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    let reg = st.manager.clone();
    Ok(Json(blocking(move || Ok(reg.view(&id)?)).await?))
}

/// `GET /v1/runs/{id}/snapshots`: a learner's model snapshots, the pruned ones, and what each
/// collector acts with.
pub async fn snapshots(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    let reg = st.manager.clone();
    Ok(Json(blocking(move || Ok(reg.snapshots(&id)?)).await?))
}

/// `POST /v1/runs/{id}/stop?mode=finish|abandon`: 202; the run stops after (finish) or during
/// (abandon) the episode in flight, commits what is complete and cuts a version.
pub async fn stop(
    State(st): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<HashMap<String, String>>,
) -> Result<impl IntoResponse, ApiError> {
    let mode = match q.get("mode").map(String::as_str) {
        None | Some("finish") => StopMode::Finish,
        Some("abandon") => StopMode::Abandon,
        Some(other) => {
            return Err(ApiError::invalid(
                "mode",
                format!("unknown stop mode '{other}': use finish or abandon"),
            ))
        }
    };
    let reg = st.manager.clone();
    let view = blocking(move || {
        reg.stop(&id, mode)?;
        Ok(reg.view(&id)?)
    })
    .await?;
    Ok((StatusCode::ACCEPTED, Json(view)))
}

/// `POST /v1/runs/{id}/resume`: continues a stopped, failed or interrupted run.
pub async fn resume(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    Ok(Json(st.manager.resume(&id).await?))
}

/// `DELETE /v1/runs/{id}`: removes a run that is not collecting (its folder; its datasets stay).
pub async fn delete(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    let reg = st.manager.clone();
    blocking(move || Ok(reg.delete(&id)?)).await?;
    Ok(StatusCode::NO_CONTENT)
}
