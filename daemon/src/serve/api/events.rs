//! Server-sent events: one stream per run (`/v1/runs/{id}/events`), and one for every run
//! (`/v1/events`), which is what a page listing many runs subscribes to (browsers allow about
//! six connections per origin, so one stream per run does not scale to a list).

use super::error::{blocking, ApiError};
use super::AppState;
use crate::serve::manager::ServerEvent;
use axum::extract::{Path, State};
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::{self, Stream};
use std::convert::Infallible;
use tokio::sync::broadcast::error::RecvError;

/// Where an event stream is: events queued to send first, then the live receiver, if any.
struct Sub {
    queued: std::collections::VecDeque<Event>,
    rx: Option<tokio::sync::broadcast::Receiver<ServerEvent>>,
}

fn json_event(name: &str, v: &impl serde::Serialize) -> Event {
    Event::default()
        .event(name)
        .json_data(v)
        .unwrap_or_else(|_| Event::default().event(name))
}

/// `GET /v1/runs/{id}/events`: `state` first, then `started` / `episode` / `version` as they
/// happen, and `end` with the final state when the run's thread ends (for a run that is not
/// running: `state` and `end` at once).
pub async fn run(
    State(st): State<AppState>,
    Path(id): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let reg = st.manager.clone();
    let rx = reg.subscribe(&id);
    let view = blocking(move || Ok(reg.view(&id)?)).await?;
    let mut queued = std::collections::VecDeque::from([json_event("state", &view)]);
    if rx.is_none() {
        queued.push_back(json_event("end", &view.state));
    }
    let s = stream::unfold(Sub { queued, rx }, |mut sub| async move {
        if let Some(ev) = sub.queued.pop_front() {
            return Some((Ok(ev), sub));
        }
        let rx = sub.rx.as_mut()?;
        let ev = match rx.recv().await {
            Ok(ServerEvent::Run(ev)) => {
                let v = serde_json::to_value(&ev).unwrap_or_default();
                let name = v["event"].as_str().unwrap_or("event").to_string();
                json_event(&name, &v)
            }
            Ok(ServerEvent::End(state)) => {
                sub.rx = None;
                json_event("end", &state)
            }
            Err(RecvError::Lagged(n)) => {
                Event::default().comment(format!("{n} events dropped (slow reader)"))
            }
            Err(RecvError::Closed) => return None,
        };
        Some((Ok(ev), sub))
    });
    Ok(Sse::new(s).keep_alive(KeepAlive::default()))
}

/// The SSE event of one run's `ev`, its data tagged with `run_id`.
fn tagged(run_id: &str, ev: &ServerEvent) -> Event {
    match ev {
        ServerEvent::Run(ev) => {
            let mut v = serde_json::to_value(ev).unwrap_or_default();
            let name = v["event"].as_str().unwrap_or("event").to_string();
            v["run_id"] = run_id.into();
            json_event(&name, &v)
        }
        ServerEvent::End(state) => json_event("end", state),
    }
}

/// `GET /v1/events`: `runs` (every run, as `GET /v1/runs` lists them) first, then every run's
/// `started` / `episode` / `version` / `end` as they happen, each with its `run_id`.
pub async fn all(
    State(st): State<AppState>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let reg = st.manager.clone();
    // Subscribe before the snapshot, so nothing falls between the two.
    let rx = reg.subscribe_all();
    let runs = blocking(move || Ok(reg.list()?)).await?;
    let first = json_event("runs", &serde_json::json!({ "runs": runs }));
    let s = stream::unfold((Some(first), rx), |(first, mut rx)| async move {
        if let Some(ev) = first {
            return Some((Ok(ev), (None, rx)));
        }
        let ev = match rx.recv().await {
            Ok((id, ev)) => tagged(&id, &ev),
            Err(RecvError::Lagged(n)) => Event::default().event("lagged").data(format!(
                "{n} events dropped (slow reader): GET /v1/runs to catch up"
            )),
            Err(RecvError::Closed) => return None,
        };
        Some((Ok(ev), (None, rx)))
    });
    Ok(Sse::new(s).keep_alive(KeepAlive::default()))
}
