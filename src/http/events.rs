//! `GET /api/v1/events`: server-sent events, with a keep-alive comment every 15 s; the
//! stream ends when the service shuts down.

use super::AppState;
use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures::{Stream, StreamExt};
use std::convert::Infallible;
use std::time::Duration;
use tokio_stream::wrappers::BroadcastStream;

pub(super) async fn stream(
    State(state): State<AppState>,
) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let events = BroadcastStream::new(state.events.subscribe())
        // A lagging subscriber skips what it missed.
        .filter_map(|e| async move {
            e.ok()
                .map(|e| Ok(Event::default().event(e.name).data(e.data.to_string())))
        })
        .take_until(state.on_shutdown());
    Sse::new(events).keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
}
