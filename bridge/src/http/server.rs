//! The HTTP server loop: the router on hyper's HTTP/1.1 connections, with the limits a shared
//! hospital network needs and `axum::serve` does not give:
//!
//! - at most [`Limits::max_connections`] connections at once; the next one is answered
//!   `503 Service Unavailable` with `Retry-After` and closed, so a flood of idle sockets
//!   cannot use up the process's file descriptors;
//! - a client must send a request's headers within [`Limits::header_read_timeout`], the next
//!   request's on a kept-alive connection too, so a slow or idle client (slowloris) does not
//!   hold a connection for longer than that.
//!
//! WebSocket upgrades leave this loop's count when they are upgraded: the WebSocket handlers
//! have their own cap ([`crate::http::MAX_VIEWERS`]).

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, Semaphore};

use crate::throttle::Throttle;

/// What one bridge accepts at once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Open HTTP connections (WebSockets, once upgraded, no longer count).
    pub max_connections: usize,
    /// Longest wait for a request's headers, from the connection's start or the end of its
    /// previous response.
    pub header_read_timeout: Duration,
}

impl Default for Limits {
    /// 256 connections: a lab's few browsers and scripts with room to spare, far below a
    /// service's usual 1024 file descriptors. 10 s: a browser sends its headers in one
    /// packet; a kept-alive connection idle for longer is reopened at no cost.
    fn default() -> Self {
        Self {
            max_connections: 256,
            header_read_timeout: Duration::from_secs(10),
        }
    }
}

/// Seconds a refused client is told to wait (`Retry-After`), here and in every 503 of
/// [`crate::AppError::Busy`].
pub const RETRY_AFTER_S: u64 = 5;

/// Serves `router` on `listener` until `shutdown` completes, then waits for the requests in
/// progress to finish (the caller bounds that wait).
pub async fn serve(
    listener: TcpListener,
    router: Router,
    limits: Limits,
    shutdown: impl Future<Output = ()>,
) {
    let permits = Arc::new(Semaphore::new(limits.max_connections));
    // Each connection holds a receiver: `closed()` resolves once every one has ended.
    let (stopping, stop_rx) = watch::channel(false);
    // At most one warning about refused connections every 10 s.
    let refusals = Throttle::new(Duration::from_secs(10));
    tokio::pin!(shutdown);
    loop {
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _peer)) => stream,
                Err(e) => {
                    // EMFILE and the like: wait for connections to close rather than spin.
                    tracing::warn!("accepting a connection: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            if let Some(n) = refusals.event() {
                tracing::warn!(
                    "{n} connection(s) refused with 503: {} already open (at most one such warning every {} s)",
                    limits.max_connections,
                    refusals.period().as_secs()
                );
            }
            tokio::spawn(refuse_busy(stream));
            continue;
        };
        let _ = stream.set_nodelay(true);
        let connection = http1::Builder::new()
            .timer(TokioTimer::new())
            .header_read_timeout(limits.header_read_timeout)
            .serve_connection(
                TokioIo::new(stream),
                TowerToHyperService::new(router.clone()),
            )
            .with_upgrades();
        let mut stop = stop_rx.clone();
        tokio::spawn(async move {
            let mut connection = std::pin::pin!(connection);
            // Errors here are the client's (a reset, a timeout, a malformed request).
            tokio::select! {
                _ = connection.as_mut() => {}
                _ = async { let _ = stop.wait_for(|&s| s).await; } => {
                    // Finish the request in progress, then close.
                    connection.as_mut().graceful_shutdown();
                    let _ = connection.await;
                }
            }
            drop(permit);
        });
    }
    drop(stop_rx);
    stopping.send_replace(true);
    stopping.closed().await;
}

/// Answers 503 with `Retry-After` and closes, reading what the client sent meanwhile so the
/// close does not reset the connection before it reads the answer.
async fn refuse_busy(mut stream: TcpStream) {
    let body = "the bridge has too many connections open; try again in a few seconds\n";
    let answer = format!(
        "HTTP/1.1 503 Service Unavailable\r\nRetry-After: {RETRY_AFTER_S}\r\n\
         Content-Type: text/plain; charset=utf-8\r\nContent-Length: {}\r\n\
         Connection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = tokio::time::timeout(Duration::from_secs(2), async {
        stream.write_all(answer.as_bytes()).await?;
        stream.shutdown().await?;
        let mut sink = [0u8; 1024];
        while stream.read(&mut sink).await? > 0 {}
        Ok::<_, std::io::Error>(())
    })
    .await;
}
