//! `/v1/example-sets`: upload PNG photos (multipart, fields named `file`, optional `width` and
//! `height` fields for the camera size, default the sim's 64×64), or ask the sim to generate a
//! set (JSON `{"domain": "drawer", "count": 20, "seed": 0, "sim": {...}}`); show a set and its
//! preview (a contact sheet of the processed images).

use super::error::{blocking, ApiError};
use super::AppState;
use crate::runs::valid_name;
use crate::serve::example_sets::{self as sets, SetError, SetInfo};
use axum::body::Bytes;
use axum::extract::{FromRequest, Multipart, Path, Request, State};
use axum::http::{header, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use serde::Deserialize;

/// A request to generate a set with the sim's example-state generator.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GenerateRequest {
    domain: String,
    count: usize,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    sim: sim::SimConfig,
}

impl From<SetError> for ApiError {
    fn from(e: SetError) -> Self {
        match e {
            SetError::Store(_) | SetError::Generate(_) => ApiError::internal(e.to_string()),
            e => ApiError::invalid("file", e.to_string()),
        }
    }
}

/// The camera size a set is made for, within a run's bounds (`sim.image`).
fn check_camera(w: u32, h: u32) -> Result<(), ApiError> {
    let max = crate::runs::config::MAX_IMAGE_SIDE;
    for (f, v) in [("width", w), ("height", h)] {
        if !(8..=max).contains(&v) {
            return Err(ApiError::invalid(
                f,
                format!("{f} = {v} must be between 8 and {max} (the run's sim.image size)"),
            ));
        }
    }
    Ok(())
}

/// `POST /v1/example-sets`: 201 with the stored set's `set.json`.
pub async fn create(
    State(st): State<AppState>,
    req: Request,
) -> Result<impl IntoResponse, ApiError> {
    let ctype = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    // Refuse an announced oversize body before reading it: with `Expect: 100-continue` (curl
    // sends it for large uploads) the client then never sends the body at all.
    let limit = st.manager.config().upload_limit_mib.saturating_mul(1 << 20);
    let announced = req
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if announced.is_some_and(|n| n > limit) {
        return Err(too_large());
    }
    let data = st.manager.data_dir().to_path_buf();
    let max = st.manager.config().max_examples_per_set;
    let info = if ctype.starts_with("multipart/form-data") {
        let (files, w, h) = read_upload(req).await?;
        blocking(move || Ok(sets::create_uploaded(&data, &files, w, h, max)?)).await?
    } else if ctype.starts_with("application/json") {
        let g = read_generate(req, max).await?;
        blocking(move || {
            Ok(sets::create_generated(
                &data, &g.domain, g.count, g.seed, &g.sim,
            )?)
        })
        .await?
    } else {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "send multipart/form-data with PNG `file` fields, or application/json asking the sim to generate a set",
        ));
    };
    Ok((StatusCode::CREATED, Json(info)))
}

/// An upload's PNG `file` fields `(name, bytes)` and its camera size.
async fn read_upload(req: Request) -> Result<(Vec<(String, Vec<u8>)>, u32, u32), ApiError> {
    let mut mp = Multipart::from_request(req, &())
        .await
        .map_err(|e| ApiError::bad_request(e.body_text()))?;
    let (mut w, mut h) = (64u32, 64u32);
    let mut files = Vec::new();
    while let Some(field) = mp.next_field().await.map_err(multipart_error)? {
        let name = field.name().unwrap_or("").to_string();
        let fname = field.file_name().unwrap_or("").to_string();
        let bytes = field.bytes().await.map_err(multipart_error)?;
        match name.as_str() {
            "file" => {
                let fname = if fname.is_empty() { format!("file {}", files.len() + 1) } else { fname };
                files.push((fname, bytes.to_vec()));
            }
            "width" | "height" => {
                let v: u32 = std::str::from_utf8(&bytes)
                    .ok()
                    .and_then(|s| s.trim().parse().ok())
                    .ok_or_else(|| ApiError::invalid(name.clone(), format!("{name} must be a whole number of pixels")))?;
                if name == "width" { w = v } else { h = v }
            }
            other => return Err(ApiError::invalid(other, format!("unknown multipart field '{other}': send `file` (repeatable), `width`, `height`"))),
        }
    }
    check_camera(w, h)?;
    Ok((files, w, h))
}

/// A generate request, checked.
async fn read_generate(req: Request, max: usize) -> Result<GenerateRequest, ApiError> {
    let body = Bytes::from_request(req, &())
        .await
        .map_err(|e| ApiError::bad_request(e.body_text()))?;
    let g: GenerateRequest = serde_json::from_slice(&body).map_err(|e| match e.classify() {
        serde_json::error::Category::Data => {
            ApiError::invalid("body", format!("invalid generate request: {e}"))
        }
        _ => ApiError::bad_request(format!("malformed JSON: {e}")),
    })?;
    sim::check_domain(&g.domain).map_err(|e| ApiError::invalid("domain", e.to_string()))?;
    if g.count == 0 || g.count > max {
        return Err(ApiError::invalid(
            "count",
            format!("count = {} must be between 1 and {max}", g.count),
        ));
    }
    check_camera(g.sim.image.width, g.sim.image.height)?;
    g.sim
        .validate()
        .map_err(|e| ApiError::invalid("sim", e.to_string()))?;
    Ok(g)
}

fn multipart_error(e: axum::extract::multipart::MultipartError) -> ApiError {
    let status = e.status();
    if status == StatusCode::PAYLOAD_TOO_LARGE {
        return too_large();
    }
    ApiError::new(
        status,
        format!("malformed multipart body: {}", e.body_text()),
    )
}

fn too_large() -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "the upload is larger than upload_limit_mib in daemon.toml: send fewer or smaller images",
    )
}

fn set_info(st: &AppState, id: &str) -> Result<SetInfo, ApiError> {
    let missing = || ApiError::not_found(format!("no example set '{id}'"));
    if !valid_name(id) {
        return Err(missing());
    }
    sets::load_info(st.manager.data_dir(), id).ok_or_else(missing)
}

/// `GET /v1/example-sets/{id}`.
pub async fn show(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    Ok(Json(blocking(move || set_info(&st, &id)).await?))
}

/// `GET /v1/example-sets/{id}/preview.png`: the processed images as one contact sheet.
pub async fn preview(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    let bytes = blocking(move || {
        set_info(&st, &id)?;
        std::fs::read(sets::preview_path(&sets::set_dir(
            st.manager.data_dir(),
            &id,
        )))
        .map_err(ApiError::internal)
    })
    .await?;
    Ok(([(header::CONTENT_TYPE, "image/png")], bytes))
}
