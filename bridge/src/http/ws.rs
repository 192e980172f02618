//! `GET /ws`: one browser's share of the relay.
//!
//! Each socket gets a send task (its own broadcast receiver → the browser) and a receive task
//! (browser → bridge, ignored for now); when either ends, `select!` ends the other.

use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::{IntoResponse as _, Response};
use bytes::{Bytes, BytesMut};
use futures_util::stream::SplitSink;
use futures_util::{SinkExt, StreamExt};
use tokio::sync::broadcast::error::{RecvError, TryRecvError};
use tokio::sync::broadcast::Receiver;

use crate::http::{AppState, ClientGuard};

/// Chunks already waiting are sent as one message up to this size: fewer, larger messages
/// when a client catches up, and no waiting for more when it is not behind.
const MAX_MESSAGE_BYTES: usize = 64 * 1024;

/// A browser that accepts nothing for this long is dropped; it can reconnect.
const SEND_TIMEOUT: Duration = Duration::from_secs(10);

/// The most a browser may send in one message or frame: it sends nothing yet but closes,
/// so a few KiB is plenty (tungstenite would otherwise buffer up to 64 MiB).
pub(crate) const MAX_INBOUND_BYTES: usize = 4 * 1024;

pub(crate) async fn upgrade(ws: WebSocketUpgrade, State(state): State<AppState>) -> Response {
    let client = match state.client_guard() {
        Ok(client) => client,
        Err(busy) => return busy.into_response(),
    };
    ws.max_message_size(MAX_INBOUND_BYTES)
        .max_frame_size(MAX_INBOUND_BYTES)
        .on_upgrade(move |socket| serve_socket(socket, state, client))
}

async fn serve_socket(socket: WebSocket, state: AppState, _client: ClientGuard) {
    // Subscribe before taking the Info snapshot, so no Info falls between the two.
    let live = state.relay.subscribe();
    let greeting = state.relay.info_frames();
    let (sink, mut stream) = socket.split();

    let mut send_task = tokio::spawn(send_loop(sink, greeting, live));
    let mut recv_task = tokio::spawn(async move {
        // Commands from the browser come later; until then only a close or an error matters.
        while let Some(Ok(message)) = stream.next().await {
            if matches!(message, Message::Close(_)) {
                break;
            }
        }
    });
    tokio::select! {
        _ = &mut send_task => recv_task.abort(),
        _ = &mut recv_task => send_task.abort(),
    }
}

/// Sends the Info greeting, then the live stream, until the browser goes or is too slow.
async fn send_loop(
    mut sink: SplitSink<WebSocket, Message>,
    greeting: Vec<u8>,
    mut live: Receiver<Bytes>,
) {
    if !greeting.is_empty() && !send(&mut sink, Bytes::from(greeting)).await {
        return;
    }
    loop {
        let first = match live.recv().await {
            Ok(chunk) => chunk,
            Err(RecvError::Lagged(skipped)) => {
                tracing::debug!("a client fell behind and skipped {skipped} chunks");
                continue;
            }
            Err(RecvError::Closed) => return,
        };
        if !send(&mut sink, take_waiting(first, &mut live)).await {
            return;
        }
    }
}

/// `first` plus whatever chunks are already waiting, up to [`MAX_MESSAGE_BYTES`].
fn take_waiting(first: Bytes, live: &mut Receiver<Bytes>) -> Bytes {
    let mut batch: Option<BytesMut> = None;
    while batch.as_ref().map_or(first.len(), BytesMut::len) < MAX_MESSAGE_BYTES {
        match live.try_recv() {
            Ok(next) => batch
                .get_or_insert_with(|| BytesMut::from(&first[..]))
                .extend_from_slice(&next),
            // Chunks are whole frames, so skipping some loses samples but never tears a frame.
            Err(TryRecvError::Lagged(skipped)) => {
                tracing::debug!("a client fell behind and skipped {skipped} chunks");
            }
            Err(TryRecvError::Empty | TryRecvError::Closed) => break,
        }
    }
    batch.map_or(first, BytesMut::freeze)
}

/// Sends one binary message; false when the browser is gone or stopped reading.
async fn send(sink: &mut SplitSink<WebSocket, Message>, bytes: Bytes) -> bool {
    match tokio::time::timeout(SEND_TIMEOUT, sink.send(Message::Binary(bytes))).await {
        Ok(Ok(())) => true,
        Ok(Err(_closed)) => false,
        Err(_elapsed) => {
            tracing::info!(
                "dropping a client that accepted nothing for {} s",
                SEND_TIMEOUT.as_secs()
            );
            false
        }
    }
}
