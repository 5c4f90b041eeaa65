//! The dashboard: one static page with its script and style sheet, embedded in the binary (no
//! build step, no CDN: it works on a machine without internet). The page reads everything
//! through `/v1`, with the bearer token when one is configured.

use axum::extract::Path;
use axum::http::{header, StatusCode, Uri};
use axum::response::{Html, IntoResponse, Response};

const INDEX: &str = include_str!("../../../assets/index.html");

/// The assets: name, content type, bytes.
const ASSETS: [(&str, &str, &str); 2] = [
    (
        "app.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../assets/app.js"),
    ),
    (
        "style.css",
        "text/css; charset=utf-8",
        include_str!("../../../assets/style.css"),
    ),
];

/// `GET /`: the page.
pub async fn index() -> Html<&'static str> {
    Html(INDEX)
}

/// `GET /assets/{file}`.
pub async fn asset(Path(file): Path<String>) -> Response {
    match ASSETS.iter().find(|(n, _, _)| *n == file) {
        Some((_, ctype, body)) => ([(header::CONTENT_TYPE, *ctype)], *body).into_response(),
        None => not_found_page(&format!("/assets/{file}")),
    }
}

/// A plain 404 page for paths outside `/v1` (the API's own 404s are JSON).
pub fn not_found_page(path: &str) -> Response {
    let esc = path
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;");
    let body = format!(
        "<!doctype html><meta charset=utf-8><title>Not found</title>\
         <h1>Not found</h1><p>Nothing is at <code>{esc}</code>. \
         The dashboard is at <a href=\"/\">/</a>; the API is under /v1 (GET /openapi.json).</p>"
    );
    (StatusCode::NOT_FOUND, Html(body)).into_response()
}

/// The fallback for unknown paths: JSON under `/v1`, a page elsewhere.
pub async fn fallback(uri: Uri) -> Response {
    if uri.path().starts_with("/v1/") || uri.path() == "/v1" {
        super::health::not_found(uri).await.into_response()
    } else {
        not_found_page(uri.path())
    }
}
