//! `/v1/datasets`: list, details, cut a version now, manifests, deletions and download
//! tickets, all read through the data location's store (a local folder or a bucket). File paths
//! are checked so they cannot leave the version: only files the manifest lists (and the
//! manifest itself) are served, `..`, `.`, absolute and backslash paths are refused, and
//! locally no path component may be a symlink. The streams (files, tars) are in `downloads`.

use super::error::{blocking, ApiError};
use super::AppState;
use crate::serve::manager::valid_name;
use crate::serve::storage;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use schema::store::Store;
use schema::{EnvSpec, Manifest, Provenance, VersionId, WriterInfo};

/// Checks that dataset `name` exists; its key prefix.
fn dataset_prefix(st: &AppState, name: &str) -> Result<String, ApiError> {
    let missing =
        || ApiError::not_found(format!("no dataset '{name}': GET /v1/datasets lists them"));
    if !valid_name(name) {
        return Err(missing());
    }
    let prefix = schema::Dataset::prefix(name);
    match st.manager.store().head(&format!("{prefix}/dataset.json"))? {
        Some(_) => Ok(prefix),
        None => Err(missing()),
    }
}

fn read_spec(store: &dyn Store, prefix: &str) -> Result<EnvSpec, ApiError> {
    let key = format!("{prefix}/dataset.json");
    let path = store.display_path(&key);
    let (bytes, _) = store
        .get(&key)?
        .ok_or_else(|| ApiError::not_found(format!("{} vanished", path.display())))?;
    let v: serde_json::Value = serde_json::from_slice(&bytes)
        .map_err(|e| ApiError::internal(format!("{}: {e}", path.display())))?;
    serde_json::from_value(v["spec"].clone())
        .map_err(|e| ApiError::internal(format!("{}: {e}", path.display())))
}

/// The checked manifest of `name`@`id`, and its bytes.
fn load_manifest(
    store: &dyn Store,
    name: &str,
    id: VersionId,
) -> Result<(Manifest, Vec<u8>), ApiError> {
    schema::published::manifest(store, name, id)?
        .ok_or_else(|| ApiError::not_found(format!("dataset '{name}' has no version {id}")))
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
        let prefix = dataset_prefix(&st, &name)?;
        let store = st.manager.store().as_ref();
        let mut v = summary(&st, &name)?;
        v["spec"] = serde_json::to_value(read_spec(store, &prefix)?).map_err(ApiError::internal)?;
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
/// [`super::auth::TICKET_TTL`], that opens `GET …/{v}.tar?ticket=…` without the bearer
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
        "expires_in_s": super::auth::TICKET_TTL.as_secs(),
        "url": format!("/v1/datasets/{name}/versions/{id}.tar?ticket={t}"),
    }))
    .into_response())
}

/// Parses a version name from a path (`v000001`, `v1`).
pub(super) fn parse_version(v: &str) -> Result<VersionId, ApiError> {
    v.parse().map_err(|_| {
        ApiError::not_found(format!(
            "'{v}' is not a version name (use v000001, v1, or v000001.tar)"
        ))
    })
}

/// The checked manifest of version `id` of dataset `name`, and its bytes.
pub(super) fn version_manifest(
    st: &AppState,
    name: &str,
    id: VersionId,
) -> Result<(Manifest, Vec<u8>), ApiError> {
    dataset_prefix(st, name)?;
    load_manifest(st.manager.store().as_ref(), name, id)
}

/// Checks a request path: relative, `/`-separated, no empty, `.` or `..` component.
pub fn check_rel_path(p: &str) -> Result<(), ApiError> {
    let bad =
        |why: &str| Err(ApiError::bad_request(format!("file path '{p}' {why}")).with_field("path"));
    if p.is_empty() {
        return bad("is empty");
    }
    if p.starts_with('/') || p.contains('\\') || p.contains('\0') || p.contains(':') {
        return bad("must be relative to the version folder, with '/' separators");
    }
    if p.split('/').any(|c| c.is_empty() || c == "." || c == "..") {
        return bad("must not contain empty, '.' or '..' components");
    }
    Ok(())
}

/// In a local folder, refuses `rel` inside version folder `vprefix` if a component of it is a
/// symlink or it is not a regular file: beed never makes one, so one was planted there.
pub(super) fn check_local_file(
    store: &dyn Store,
    vprefix: &str,
    rel: &str,
) -> Result<(), ApiError> {
    let Some(root) = store.local_root() else {
        return Ok(());
    };
    let mut p = root.join(vprefix);
    let parts: Vec<&str> = rel.split('/').collect();
    for (i, c) in parts.iter().enumerate() {
        p.push(c);
        let md = std::fs::symlink_metadata(&p)
            .map_err(|_| ApiError::not_found(format!("no file '{rel}' in this version")))?;
        let last = i + 1 == parts.len();
        if md.file_type().is_symlink() || (last && !md.is_file()) {
            return Err(ApiError::new(
                StatusCode::FORBIDDEN,
                format!("'{rel}' goes through a symlink or is not a regular file; only regular files are served"),
            ));
        }
    }
    Ok(())
}

/// The files of a version: the manifest, its checksum, and every file it lists.
pub(super) fn version_files(m: &Manifest) -> Vec<String> {
    let mut v = vec![
        schema::manifest::MANIFEST.to_string(),
        schema::manifest::MANIFEST_SHA.to_string(),
    ];
    v.extend(m.files.iter().map(|f| f.path.clone()));
    v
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
