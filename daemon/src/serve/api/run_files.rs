//! What a run's folder shows people, read-only: its resolved config, the last episode's
//! frames, its example images, and its charts as SVG (drawn by the `plot` crate, the same code
//! as the folder's PNGs).

use super::error::{blocking, ApiError};
use super::AppState;
use crate::collect::charts::{self, RunChart};
use crate::collect::metrics::EpisodeRow;
use crate::runs::valid_name;
use crate::runs::RunDir;
use axum::extract::{Path, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};

/// The folder of an existing run `id`, or a 404.
fn run_dir(st: &AppState, id: &str) -> Result<RunDir, ApiError> {
    let run = RunDir::in_data(st.manager.data(), id);
    if !valid_name(id) || !run.path.join("config.toml").is_file() {
        return Err(ApiError::not_found(format!(
            "no run '{id}': GET /v1/runs lists them"
        )));
    }
    Ok(run)
}

fn png(bytes: Vec<u8>) -> Response {
    (
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        bytes,
    )
        .into_response()
}

/// `GET /v1/runs/{id}/config`: the resolved `config.toml`, as text.
pub async fn config(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let text = blocking(move || {
        let run = run_dir(&st, &id)?;
        std::fs::read_to_string(run.path.join("config.toml")).map_err(ApiError::internal)
    })
    .await?;
    Ok(([(header::CONTENT_TYPE, "text/plain; charset=utf-8")], text).into_response())
}

/// `GET /v1/runs/{id}/last-episode.png`: frames of the newest committed episode, side by side.
pub async fn last_episode(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let bytes = blocking(move || {
        let run = run_dir(&st, &id)?;
        std::fs::read(run.last_frames()).map_err(|_| {
            ApiError::not_found(format!("run '{id}' has not committed an episode yet"))
        })
    })
    .await?;
    Ok(png(bytes))
}

/// `GET /v1/runs/{id}/examples.png`: the run's example images as one contact sheet.
pub async fn examples(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let bytes = blocking(move || {
        let run = run_dir(&st, &id)?;
        let none = || ApiError::not_found(format!("run '{id}' has no example images yet"));
        let mut names: Vec<std::path::PathBuf> = std::fs::read_dir(run.examples())
            .map_err(|_| none())?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect();
        names.sort();
        let (mut frames, mut size) = (Vec::new(), None);
        for p in &names {
            let bytes = std::fs::read(p).map_err(ApiError::internal)?;
            let (rgb, w, h) = schema::image::decode_png(&bytes)
                .map_err(|e| ApiError::internal(format!("{}: {e}", p.display())))?;
            if *size.get_or_insert((w, h)) == (w, h) {
                frames.extend_from_slice(&rgb);
            }
        }
        let (w, h) = size.ok_or_else(none)?;
        let (rgb, sw, sh) =
            crate::serve::example_sets::contact_sheet(&frames, w as usize, h as usize);
        schema::image::encode_png(&rgb, sw, sh).map_err(ApiError::internal)
    })
    .await?;
    Ok(png(bytes))
}

/// `GET /v1/runs/{id}/charts/{interaction|losses|health}.svg`: the run's chart, drawn now from its
/// `metrics.csv`.
pub async fn chart(
    State(st): State<AppState>,
    Path((id, file)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let svg = blocking(move || {
        let kind = file
            .strip_suffix(".svg")
            .and_then(RunChart::parse)
            .ok_or_else(|| {
                ApiError::not_found(format!(
                    "no chart '{file}': use interaction.svg, losses.svg or health.svg"
                ))
            })?;
        let run = run_dir(&st, &id)?;
        let cfg = run
            .config()
            .map_err(|e| ApiError::internal(format!("{e:#}")))?;
        let rows: Vec<EpisodeRow> = match csv::Reader::from_path(run.metrics_csv()) {
            Ok(mut r) => r.deserialize().filter_map(|r| r.ok()).collect(),
            Err(_) => Vec::new(),
        };
        let label = crate::collect::chart_label(&cfg);
        charts::draw_chart(kind, &label, &rows, None)
            .map_err(|e| ApiError::internal(format!("{e:#}")))?
            .ok_or_else(|| ApiError::internal("no SVG drawn"))
    })
    .await?;
    Ok((
        [
            (header::CONTENT_TYPE, "image/svg+xml"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        svg,
    )
        .into_response())
}
