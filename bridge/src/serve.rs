//! `laptrace serve`: start the sources, listen, print the URL, serve until Ctrl-C/SIGTERM.

use std::io::Write as _;
use std::net::SocketAddr;
use std::time::Duration;

use anyhow::Context as _;
use tokio::net::TcpListener;

use crate::cli::ServeArgs;
use crate::http::{app, AppState};
use crate::relay::Relay;
use crate::source;

/// After Ctrl-C, open HTTP connections get this long to finish before the process exits.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(3);

/// Runs the bridge until a shutdown signal. Every port is opened before listening, so a
/// wrong path fails at once with advice instead of after the browser is open.
pub async fn serve(args: ServeArgs) -> anyhow::Result<()> {
    let relay = Relay::new();
    if args.simulate {
        source::sim::spawn(&relay);
    }
    for path in &args.ports {
        let port = source::serial::open(path, args.baud_bd)?;
        tracing::info!("{}: open at {} baud", path.display(), args.baud_bd);
        source::serial::spawn(&relay, path.clone(), args.baud_bd, port);
    }
    if !args.simulate && args.ports.is_empty() {
        tracing::warn!("no source: serving the app only (pass --simulate or --port PATH)");
    }

    let listener = TcpListener::bind(args.listen)
        .await
        .map_err(|e| bind_error(args.listen, e))?;
    let addr = listener
        .local_addr()
        .context("reading the listening address")?;
    if !addr.ip().is_loopback() {
        tracing::warn!("listening on {addr}: other machines on the network can connect");
    }
    // Tests and scripts read this line to find the port when `--listen` asked for port 0.
    println!("LapTrace is serving on http://{addr}/");
    std::io::stdout().flush().context("writing to stdout")?;

    let (signalled_tx, signalled_rx) = tokio::sync::oneshot::channel::<()>();
    let server = axum::serve(listener, app(AppState::new(relay))).with_graceful_shutdown(async {
        shutdown_signal().await;
        tracing::info!("shutting down");
        let _ = signalled_tx.send(());
    });
    tokio::select! {
        result = server => result.context("serving HTTP")?,
        () = async {
            // Only after the signal: the server is then finishing its open requests.
            if signalled_rx.await.is_ok() {
                tokio::time::sleep(SHUTDOWN_GRACE).await;
            } else {
                std::future::pending::<()>().await;
            }
        } => tracing::warn!("closing connections still open after {} s", SHUTDOWN_GRACE.as_secs()),
    }
    Ok(())
}

fn bind_error(addr: SocketAddr, e: std::io::Error) -> anyhow::Error {
    let advice = match e.kind() {
        std::io::ErrorKind::AddrInUse => {
            "; is another laptrace running? Pass --listen with another port (port 0 picks a free one)"
        }
        std::io::ErrorKind::AddrNotAvailable => "; is that address one of this machine's?",
        std::io::ErrorKind::PermissionDenied => "; ports below 1024 need privileges, use 8080",
        _ => "",
    };
    anyhow::anyhow!("cannot listen on {addr}: {e}{advice}")
}

/// Resolves on Ctrl-C, or on SIGTERM (systemd, `docker stop`, `kill`).
async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::warn!("cannot listen for Ctrl-C: {e}");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut signal) => {
                signal.recv().await;
            }
            Err(e) => {
                tracing::warn!("cannot listen for SIGTERM: {e}");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
}
