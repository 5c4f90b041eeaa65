//! `/v1/datasets`: list, details, cut a version now, manifests, single files and a streamed
//! `.tar` of a whole version. File paths are checked so they cannot leave the version folder:
//! only files the manifest lists (and the manifest itself) are served, `..`, `.`, absolute and
//! backslash paths are refused, and no path component may be a symlink.

use super::error::{blocking, ApiError};
use super::AppState;
use crate::serve::manager::valid_name;
use crate::serve::storage;
use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use futures_util::StreamExt;
use schema::{DatasetReader, EnvSpec, Manifest, Provenance, VersionId, WriterInfo};
use std::path::{Path as FsPath, PathBuf};

fn dataset_dir(st: &AppState, name: &str) -> Result<PathBuf, ApiError> {
    let dir = schema::Dataset::dir(st.manager.data_dir(), name);
    if !valid_name(name) || !dir.join("dataset.json").is_file() {
        return Err(ApiError::not_found(format!(
            "no dataset '{name}': GET /v1/datasets lists them"
        )));
    }
    Ok(dir)
}

fn read_spec(dir: &FsPath) -> Result<EnvSpec, ApiError> {
    let p = dir.join("dataset.json");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&p).map_err(ApiError::internal)?)
            .map_err(|e| ApiError::internal(format!("{}: {e}", p.display())))?;
    serde_json::from_value(v["spec"].clone())
        .map_err(|e| ApiError::internal(format!("{}: {e}", p.display())))
}

fn summary(st: &AppState, name: &str, dir: &FsPath) -> Result<serde_json::Value, ApiError> {
    let versions = DatasetReader::versions(dir)?;
    let current = storage::current_version(dir);
    let cur = match current {
        Some(v) => Some(Manifest::load(&dir.join("versions").join(v.to_string()))?),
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
        let root = st.manager.data_dir().join("datasets");
        let mut names: Vec<String> = match std::fs::read_dir(&root) {
            Ok(rd) => rd
                .flatten()
                .filter(|e| e.path().join("dataset.json").is_file())
                .filter_map(|e| e.file_name().to_str().map(str::to_string))
                .collect(),
            Err(_) => Vec::new(),
        };
        names.sort();
        let mut out = Vec::new();
        for n in names {
            let dir = root.join(&n);
            out.push(summary(&st, &n, &dir)?);
        }
        Ok(out)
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
        let dir = dataset_dir(&st, &name)?;
        let mut v = summary(&st, &name, &dir)?;
        v["spec"] = serde_json::to_value(read_spec(&dir)?).map_err(ApiError::internal)?;
        let mut versions = Vec::new();
        for id in DatasetReader::versions(&dir)? {
            let m = Manifest::load(&dir.join("versions").join(id.to_string()))?;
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
        let dir = dataset_dir(&st, &name)?;
        let spec = read_spec(&dir)?;
        let mut w = schema::Writer::open(
            &dir,
            &spec,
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
        if let Err(e) = storage::prune(&dir, &name, keep, &st.downloads) {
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

fn version_dir(st: &AppState, name: &str, v: &str) -> Result<(PathBuf, VersionId), ApiError> {
    let dir = dataset_dir(st, name)?;
    let id: VersionId = v.parse().map_err(|_| {
        ApiError::not_found(format!(
            "'{v}' is not a version name (use v000001, v1, or v000001.tar)"
        ))
    })?;
    let vdir = dir.join("versions").join(id.to_string());
    if !vdir.join(schema::manifest::MANIFEST).is_file() {
        return Err(ApiError::not_found(format!(
            "dataset '{name}' has no version {id}"
        )));
    }
    Ok((vdir, id))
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

/// Opens `rel` inside `vdir`, refusing symlinks on the way and anything resolving outside.
fn open_in_version(vdir: &FsPath, rel: &str) -> Result<std::fs::File, ApiError> {
    let mut p = vdir.to_path_buf();
    for c in rel.split('/') {
        p.push(c);
        let md = std::fs::symlink_metadata(&p)
            .map_err(|_| ApiError::not_found(format!("no file '{rel}' in this version")))?;
        if md.file_type().is_symlink() {
            return Err(ApiError::new(
                StatusCode::FORBIDDEN,
                format!("'{rel}' goes through a symlink; only regular files are served"),
            ));
        }
    }
    let real = std::fs::canonicalize(&p).map_err(ApiError::internal)?;
    let root = std::fs::canonicalize(vdir).map_err(ApiError::internal)?;
    if !real.starts_with(&root) || !real.is_file() {
        return Err(ApiError::new(
            StatusCode::FORBIDDEN,
            format!("'{rel}' is not a regular file of this version"),
        ));
    }
    std::fs::File::open(&real).map_err(ApiError::internal)
}

/// The files of a version: the manifest, its checksum, and every file it lists.
fn version_files(m: &Manifest) -> Vec<String> {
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
        return tar(st, name, v.to_string()).await;
    }
    let bytes = blocking(move || {
        let (vdir, _) = version_dir(&st, &name, &v)?;
        Manifest::load(&vdir)?;
        std::fs::read(vdir.join(schema::manifest::MANIFEST)).map_err(ApiError::internal)
    })
    .await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}

/// `GET /v1/datasets/{name}/versions/{v}/files/{*path}`: one file, streamed, with its sha256 in
/// `ETag` and `X-Sha256`.
pub async fn file(
    State(st): State<AppState>,
    Path((name, v, rel)): Path<(String, String, String)>,
    headers: axum::http::HeaderMap,
) -> Result<Response, ApiError> {
    check_rel_path(&rel)?;
    let from = range_start(&headers)?;
    let shown = rel.clone();
    let downloads = st.downloads.clone();
    let (file, sha, len, guard) = blocking(move || {
        let (vdir, id) = version_dir(&st, &name, &v)?;
        // Hold the version before opening, so retention cannot remove it mid-download.
        let guard = downloads.hold(&name, id);
        let m = Manifest::load(&vdir)?;
        if !version_files(&m).contains(&rel) {
            return Err(ApiError::not_found(format!(
                "version {id} of '{name}' has no file '{rel}' (its manifest lists them)"
            )));
        }
        let f = open_in_version(&vdir, &rel)?;
        let len = f.metadata().map_err(ApiError::internal)?.len();
        Ok((f, m.file(&rel).map(|e| e.sha256.clone()), len, guard))
    })
    .await?;
    let mut file = file;
    let from = match from {
        Some(n) if n >= len && len > 0 => {
            return Err(ApiError::new(
                StatusCode::RANGE_NOT_SATISFIABLE,
                format!("'{shown}' has {len} bytes; the range starts at {n}"),
            ))
        }
        Some(n) if n > 0 => {
            use std::io::Seek;
            file.seek(std::io::SeekFrom::Start(n))
                .map_err(ApiError::internal)?;
            Some(n)
        }
        _ => None,
    };
    let stream =
        tokio_util::io::ReaderStream::with_capacity(tokio::fs::File::from_std(file), 64 << 10).map(
            move |chunk| {
                let _held = &guard;
                chunk
            },
        );
    let mut resp = Response::new(Body::from_stream(stream));
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        header::HeaderValue::from_static("application/octet-stream"),
    );
    h.insert(
        header::ACCEPT_RANGES,
        header::HeaderValue::from_static("bytes"),
    );
    match from {
        Some(n) => {
            h.insert(header::CONTENT_LENGTH, (len - n).into());
            if let Ok(v) = header::HeaderValue::from_str(&format!("bytes {n}-{}/{len}", len - 1)) {
                h.insert(header::CONTENT_RANGE, v);
            }
            *resp.status_mut() = StatusCode::PARTIAL_CONTENT;
        }
        None => {
            h.insert(header::CONTENT_LENGTH, len.into());
        }
    }
    let h = resp.headers_mut();
    if let Some(sha) = sha {
        if let Ok(v) = header::HeaderValue::from_str(&sha) {
            h.insert("x-sha256", v.clone());
        }
        if let Ok(v) = header::HeaderValue::from_str(&format!("\"{sha}\"")) {
            h.insert(header::ETAG, v);
        }
    }
    Ok(resp)
}

/// The start of a `Range: bytes=N-` request (the one form `beed pull` sends); `None` without a
/// range header. Other forms are refused with 416 rather than answered wrongly.
fn range_start(headers: &axum::http::HeaderMap) -> Result<Option<u64>, ApiError> {
    let Some(v) = headers.get(header::RANGE) else {
        return Ok(None);
    };
    let bad = || {
        ApiError::new(
            StatusCode::RANGE_NOT_SATISFIABLE,
            format!("unsupported Range {v:?}: only 'bytes=N-' is served"),
        )
    };
    let s = v.to_str().map_err(|_| bad())?;
    let n = s
        .strip_prefix("bytes=")
        .and_then(|r| r.strip_suffix('-'))
        .and_then(|n| n.parse::<u64>().ok())
        .ok_or_else(bad)?;
    Ok(Some(n))
}

/// Sends what `tar::Builder` writes to the response body in 64 KiB chunks.
struct ChannelWriter {
    tx: tokio::sync::mpsc::Sender<Result<Bytes, std::io::Error>>,
    buf: Vec<u8>,
}

impl std::io::Write for ChannelWriter {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        self.buf.extend_from_slice(data);
        if self.buf.len() >= 64 << 10 {
            self.flush()?;
        }
        Ok(data.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let chunk = Bytes::from(std::mem::take(&mut self.buf));
        self.tx
            .blocking_send(Ok(chunk))
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::BrokenPipe, "client went away"))
    }
}

async fn tar(st: AppState, name: String, v: String) -> Result<Response, ApiError> {
    let downloads = st.downloads.clone();
    let (vdir, id, m, guard) = {
        let name = name.clone();
        blocking(move || {
            let (vdir, id) = version_dir(&st, &name, &v)?;
            let guard = downloads.hold(&name, id);
            let m = Manifest::load(&vdir)?;
            Ok((vdir, id, m, guard))
        })
        .await?
    };
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Result<Bytes, std::io::Error>>(8);
    tokio::task::spawn_blocking(move || {
        let _held = guard;
        let mut b = tar::Builder::new(ChannelWriter {
            tx: tx.clone(),
            buf: Vec::new(),
        });
        b.follow_symlinks(false);
        let res = (|| -> Result<(), String> {
            for rel in version_files(&m) {
                let mut f = open_in_version(&vdir, &rel).map_err(|e| e.error)?;
                b.append_file(format!("{id}/{rel}"), &mut f)
                    .map_err(|e| format!("{rel}: {e}"))?;
            }
            b.into_inner()
                .and_then(|mut w| std::io::Write::flush(&mut w))
                .map_err(|e| e.to_string())
        })();
        if let Err(e) = res {
            tracing::warn!(error = %e, "tar stream aborted");
            let _ = tx.blocking_send(Err(std::io::Error::other(e)));
        }
    });
    let stream = futures_util::stream::poll_fn(move |cx| rx.poll_recv(cx));
    let mut resp = Response::new(Body::from_stream(stream));
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        header::HeaderValue::from_static("application/x-tar"),
    );
    if let Ok(v) =
        header::HeaderValue::from_str(&format!("attachment; filename=\"{name}-{id}.tar\""))
    {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(resp)
}
