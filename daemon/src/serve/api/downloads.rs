//! Downloads of a version: one file (with `Range: bytes=N-`) or the whole version as a
//! streamed tar, read from the store in 1 MiB ranges on a blocking thread and sent through a
//! small channel, so a slow client holds little memory. Each holds its version against
//! retention and deletion until the last byte is sent.

use super::error::{blocking, ApiError};
use super::versions::{
    check_local_file, check_rel_path, parse_version, version_files, version_manifest,
};
use super::AppState;
use crate::serve::storage::DownloadGuard;
use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::Response;
use schema::store::Store;
use std::sync::Arc;

/// Bytes per read from the store while streaming (and per chunk sent).
const CHUNK: u64 = 1 << 20;

/// A stored object from `at` to `end`, in ranges of [`CHUNK`].
type StoreRanges = schema::store::Ranges<Arc<dyn Store>>;

/// The next range as a body chunk (empty at the end).
fn next_chunk(r: &mut StoreRanges) -> Result<Bytes, schema::Error> {
    Ok(r.next_range()?.map(Bytes::from).unwrap_or_default())
}

/// [`StoreRanges`] as a `Read`, for the tar builder.
struct StoreReader {
    ranges: StoreRanges,
    buf: Bytes,
}

impl std::io::Read for StoreReader {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.buf.is_empty() {
            self.buf = next_chunk(&mut self.ranges).map_err(std::io::Error::other)?;
        }
        let n = out.len().min(self.buf.len());
        out[..n].copy_from_slice(&self.buf.split_to(n));
        Ok(n)
    }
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
    let opened = blocking(move || open_file(&st, &name, &v, &rel, from)).await?;
    let (len, sha) = (opened.len, opened.sha256.clone());
    let mut resp = Response::new(stream_file(opened));
    file_headers(&mut resp, from, len, sha.as_deref());
    Ok(resp)
}

/// One version file, held against retention and open for reading from `from`, with its first
/// chunk already read (so that a store error is a clean error response, before any header).
struct OpenFile {
    reader: StoreRanges,
    first: Bytes,
    sha256: Option<String>,
    len: u64,
    guard: DownloadGuard,
}

/// Finds `rel` in version `v` of `name` (blocking): holds the version first, then checks the
/// manifest lists it, its local copy, its size against the range, and reads the first chunk.
fn open_file(
    st: &AppState,
    name: &str,
    v: &str,
    rel: &str,
    from: Option<u64>,
) -> Result<OpenFile, ApiError> {
    let id = parse_version(v)?;
    let guard = st.downloads.hold(name, id);
    let (m, _) = version_manifest(st, name, id)?;
    if !version_files(&m).iter().any(|f| f == rel) {
        return Err(ApiError::not_found(format!(
            "version {id} of '{name}' has no file '{rel}' (its manifest lists them)"
        )));
    }
    let store = st.manager.store().clone();
    let prefix = schema::Dataset::prefix(name);
    check_local_file(store.as_ref(), &schema::layout::version(&prefix, id), rel)?;
    let key = schema::layout::version_file(&prefix, id, rel);
    let len = store
        .head(&key)?
        .ok_or_else(|| ApiError::not_found(format!("no file '{rel}' in this version")))?
        .size;
    if let Some(n) = from.filter(|n| *n >= len && len > 0) {
        return Err(ApiError::new(
            StatusCode::RANGE_NOT_SATISFIABLE,
            format!("'{rel}' has {len} bytes; the range starts at {n}"),
        ));
    }
    let mut reader = StoreRanges::new(store, key, from.unwrap_or(0), len, CHUNK);
    let first = next_chunk(&mut reader)?;
    Ok(OpenFile {
        reader,
        first,
        sha256: m.file(rel).map(|e| e.sha256.clone()),
        len,
        guard,
    })
}

/// The file's bytes as a body, read on a blocking thread that holds the version until the
/// last chunk is sent or the client goes away.
fn stream_file(f: OpenFile) -> Body {
    let OpenFile {
        mut reader,
        first,
        guard,
        ..
    } = f;
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Result<Bytes, std::io::Error>>(4);
    tokio::task::spawn_blocking(move || {
        let _held = guard;
        let mut chunk = Ok(first);
        loop {
            match chunk {
                Ok(b) if b.is_empty() => break,
                Ok(b) => {
                    if tx.blocking_send(Ok(b)).is_err() {
                        break; // the client went away
                    }
                }
                Err(e) => {
                    tracing::warn!(error = %e, "file stream aborted");
                    let _ = tx.blocking_send(Err(std::io::Error::other(e)));
                    break;
                }
            }
            chunk = next_chunk(&mut reader);
        }
    });
    Body::from_stream(futures_util::stream::poll_fn(move |cx| rx.poll_recv(cx)))
}

/// Content type, length and range, and the sha256 as `X-Sha256` and `ETag`; 206 for a range.
fn file_headers(resp: &mut Response, from: Option<u64>, len: u64, sha: Option<&str>) {
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        header::HeaderValue::from_static("application/octet-stream"),
    );
    h.insert(
        header::ACCEPT_RANGES,
        header::HeaderValue::from_static("bytes"),
    );
    match from.filter(|n| *n > 0) {
        Some(n) => {
            h.insert(header::CONTENT_LENGTH, (len - n).into());
            if let Ok(v) = header::HeaderValue::from_str(&format!("bytes {n}-{}/{len}", len - 1)) {
                h.insert(header::CONTENT_RANGE, v);
            }
        }
        None => {
            h.insert(header::CONTENT_LENGTH, len.into());
        }
    }
    if let Some(sha) = sha {
        if let Ok(v) = header::HeaderValue::from_str(sha) {
            h.insert("x-sha256", v);
        }
        if let Ok(v) = header::HeaderValue::from_str(&format!("\"{sha}\"")) {
            h.insert(header::ETAG, v);
        }
    }
    if from.is_some_and(|n| n > 0) {
        *resp.status_mut() = StatusCode::PARTIAL_CONTENT;
    }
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

/// Test-only: `BEED_FAULT_TAR_FILE_DELAY_MS=<ms>` pauses a tar stream before each file, so that
/// a test can act while a download is in flight (zero when unset).
fn tar_file_delay() -> std::time::Duration {
    let ms = std::env::var("BEED_FAULT_TAR_FILE_DELAY_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    std::time::Duration::from_millis(ms)
}

/// Streams version `v` of dataset `name` as a tar (`GET …/{v}.tar`).
pub async fn tar(st: AppState, name: String, v: String) -> Result<Response, ApiError> {
    let downloads = st.downloads.clone();
    let (id, m, guard) = {
        let name = name.clone();
        let st = st.clone();
        blocking(move || {
            let id = parse_version(&v)?;
            let guard = downloads.hold(&name, id);
            let (m, _) = version_manifest(&st, &name, id)?;
            Ok((id, m, guard))
        })
        .await?
    };
    let store = st.manager.store().clone();
    let prefix = schema::Dataset::prefix(&name);
    let vprefix = schema::layout::version(&prefix, id);
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Result<Bytes, std::io::Error>>(8);
    tokio::task::spawn_blocking(move || {
        let _held = guard;
        let mut b = tar::Builder::new(ChannelWriter {
            tx: tx.clone(),
            buf: Vec::new(),
        });
        let delay = tar_file_delay();
        let res = (|| -> Result<(), String> {
            for rel in version_files(&m) {
                std::thread::sleep(delay);
                check_local_file(store.as_ref(), &vprefix, &rel).map_err(|e| e.error)?;
                let key = schema::layout::version_file(&prefix, id, &rel);
                let size = store
                    .head(&key)
                    .map_err(|e| e.to_string())?
                    .ok_or_else(|| format!("{rel}: missing"))?
                    .size;
                let mut h = tar::Header::new_gnu();
                h.set_size(size);
                h.set_mode(0o644);
                h.set_mtime(m.created_unix_ms / 1000);
                let reader = StoreReader {
                    ranges: StoreRanges::new(store.clone(), key, 0, size, CHUNK),
                    buf: Bytes::new(),
                };
                b.append_data(&mut h, format!("{id}/{rel}"), reader)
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
