//! The version helpers the dataset and download handlers share: a dataset's existence, version
//! names in paths, checked manifests, and the checks that keep a file path inside its version.

use super::error::ApiError;
use super::AppState;
use crate::runs::valid_name;
use axum::http::StatusCode;
use schema::store::Store;
use schema::{Manifest, VersionId};

/// Checks that dataset `name` exists; its key prefix.
pub(super) fn dataset_prefix(st: &AppState, name: &str) -> Result<String, ApiError> {
    let missing =
        || ApiError::not_found(format!("no dataset '{name}': GET /v1/datasets lists them"));
    if !valid_name(name) {
        return Err(missing());
    }
    let prefix = schema::Dataset::prefix(name);
    match st
        .manager
        .store()
        .head(&schema::layout::dataset_json(&prefix))?
    {
        Some(_) => Ok(prefix),
        None => Err(missing()),
    }
}

/// The checked manifest of `name`@`id`, and its bytes.
pub(super) fn load_manifest(
    store: &dyn Store,
    name: &str,
    id: VersionId,
) -> Result<(Manifest, Vec<u8>), ApiError> {
    schema::published::manifest(store, name, id)?
        .ok_or_else(|| ApiError::not_found(format!("dataset '{name}' has no version {id}")))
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
