//! `/v1/datasets`: list, details, cut a version now, manifests, deletions and download
//! tickets, all read through the data location's store (a local folder or a bucket). File paths
//! are checked so they cannot leave the version: only files the manifest lists (and the
//! manifest itself) are served, `..`, `.`, absolute and backslash paths are refused, and
//! locally no path component may be a symlink. The streams (files, tars) are in `downloads`.

use super::error::{blocking, ApiError};
use super::versions::{dataset_prefix, load_manifest, parse_version, version_manifest};
use super::AppState;
use crate::serve::storage;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use schema::store::Store;
use schema::{EnvSpec, Provenance, WriterInfo};

fn read_spec(store: &dyn Store, name: &str) -> Result<EnvSpec, ApiError> {
    schema::published::spec(store, name)?
        .ok_or_else(|| ApiError::not_found(format!("dataset '{name}' vanished")))
}

fn summary(st: &AppState, name: &str) -> Result<serde_json::Value, ApiError> {
    let store = st.manager.store().as_ref();
    let versions = schema::verify::versions(store, name)?;
    let current = schema::published::current(store, name)?;
    let cur = match current {
        Some(v) => Some(load_manifest(store, name, v)?.0),
        None => None,
    };
    Ok(serde_json::json!({
        "name": name,
        "current": current,
        "versions": versions,
        "total_episodes": cur.as_ref().map_or(0, |m| m.total_episodes),
        "total_frames": cur.as_ref().map_or(0, |m| m.total_frames),
        "writing_run": st.manager.writer_of(name),
    }))
}

/// `GET /v1/datasets`.
pub async fn list(State(st): State<AppState>) -> Result<impl IntoResponse, ApiError> {
    let out = blocking(move || {
        let names = schema::published::datasets(st.manager.store().as_ref())?;
        names
            .iter()
            .map(|n| summary(&st, n))
            .collect::<Result<Vec<_>, _>>()
    })
    .await?;
    Ok(Json(serde_json::json!({ "datasets": out })))
}

/// `GET /v1/datasets/{name}`: spaces, and every version with its size and provenance.
pub async fn show(
    State(st): State<AppState>,
    Path(name): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    let out = blocking(move || {
        dataset_prefix(&st, &name)?;
        let store = st.manager.store().as_ref();
        let mut v = summary(&st, &name)?;
        v["spec"] = serde_json::to_value(read_spec(store, &name)?).map_err(ApiError::internal)?;
        let mut versions = Vec::new();
        for id in schema::verify::versions(store, &name)? {
            let (m, _) = load_manifest(store, &name, id)?;
            versions.push(serde_json::json!({
                "version": m.version,
                "parent": m.parent,
                "created_unix_ms": m.created_unix_ms,
                "total_episodes": m.total_episodes,
                "total_frames": m.total_frames,
                "bytes": m.files.iter().map(|f| f.bytes).sum::<u64>(),
                "reason": m.provenance.reason,
                "run_id": m.provenance.run_id,
            }));
        }
        v["version_details"] = versions.into();
        Ok(v)
    })
    .await?;
    Ok(Json(out))
}

/// `POST /v1/datasets/{name}/versions`: publishes every committed episode not yet in a version,
/// also while runs write the dataset (cuts go through the dataset's claim protocol, so this
/// cut and theirs never collide).
pub async fn cut(
    State(st): State<AppState>,
    Path(name): Path<String>,
) -> Result<Response, ApiError> {
    blocking(move || {
        dataset_prefix(&st, &name)?;
        let store = st.manager.store().clone();
        let mut w = schema::Dataset::open_existing(
            store.clone(),
            &name,
            WriterInfo::new("beed serve", env!("CARGO_PKG_VERSION")),
        )?;
        let cut = w
            .cut_version(Provenance {
                reason: "request".into(),
                git_rev: Some(env!("BEED_GIT_REV").to_string()),
                ..Default::default()
            })
            .map_err(|e| match e {
                schema::Error::Empty { .. } => ApiError::conflict(format!("{e}")),
                e => e.into(),
            })?;
        drop(w);
        let keep = st.manager.config().keep_versions;
        if let Err(e) = storage::prune(store.as_ref(), &name, keep, &st.downloads) {
            tracing::warn!(dataset = name, error = %e, "retention failed");
        }
        let status = if cut.created {
            StatusCode::CREATED
        } else {
            StatusCode::OK
        };
        Ok((
            status,
            Json(serde_json::json!({
                "version": cut.version,
                "created": cut.created,
                "new_episodes": cut.new_episodes,
            })),
        )
            .into_response())
    })
    .await
}

/// `DELETE /v1/datasets/{name}`: removes the dataset, every version and raw episode (409
/// while a run writes it or a download reads it). Its runs stay.
pub async fn delete(
    State(st): State<AppState>,
    Path(name): Path<String>,
) -> Result<Response, ApiError> {
    blocking(move || {
        dataset_prefix(&st, &name)?;
        Ok(st.manager.delete_dataset(&name)?)
    })
    .await?;
    Ok(StatusCode::NO_CONTENT.into_response())
}

/// `DELETE /v1/datasets/{name}/versions/{v}`: removes one published version; refused (409)
/// for the one `CURRENT` names and for one being downloaded.
pub async fn delete_version(
    State(st): State<AppState>,
    Path((name, v)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    blocking(move || {
        let id = parse_version(&v)?;
        version_manifest(&st, &name, id)?;
        let store = st.manager.store().as_ref();
        if schema::published::current(store, &name)? == Some(id) {
            return Err(ApiError::conflict(format!(
                "{id} is the version CURRENT names: it cannot be deleted (cut a newer one first)"
            )));
        }
        if !storage::remove_published(store, &name, id, &st.downloads)
            .map_err(|e| ApiError::internal(format!("{e:#}")))?
        {
            return Err(ApiError::conflict(format!(
                "{id} of '{name}' is being downloaded: delete it once the download ends"
            )));
        }
        tracing::info!(dataset = name, version = %id, "version deleted");
        Ok(())
    })
    .await?;
    Ok(StatusCode::NO_CONTENT.into_response())
}

/// `POST /v1/datasets/{name}/versions/{v}/download-ticket`: a single-use ticket, valid for
/// [`super::auth::ticket_ttl`], that opens `GET …/{v}.tar?ticket=…` without the bearer
/// header (a browser download cannot send one).
pub async fn ticket(
    State(st): State<AppState>,
    Path((name, v)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let st2 = st.clone();
    let (name, id) = blocking(move || {
        let id = parse_version(&v)?;
        version_manifest(&st2, &name, id)?;
        Ok((name, id))
    })
    .await?;
    let t = st.tickets.issue(&name, id);
    Ok(Json(serde_json::json!({
        "ticket": t,
        "expires_in_s": super::auth::ticket_ttl().as_secs(),
        "url": format!("/v1/datasets/{name}/versions/{id}.tar?ticket={t}"),
    }))
    .into_response())
}

/// `GET /v1/datasets/{name}/versions/{v}`: the manifest, byte for byte (checked against
/// `manifest.sha256`); `{v}.tar` streams the whole version instead.
pub async fn version(
    State(st): State<AppState>,
    Path((name, v)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    if let Some(v) = v.strip_suffix(".tar") {
        return super::downloads::tar(st, name, v.to_string()).await;
    }
    let bytes = blocking(move || Ok(version_manifest(&st, &name, parse_version(&v)?)?.1)).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}
