//! `laptrace serve`: open the session library (recovering what a crash left open), start
//! the sources, listen, print the URL, serve until Ctrl-C/SIGTERM, then stop the recording.

use std::io::{IsTerminal as _, Write as _};
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use tokio::net::TcpListener;

use crate::cmd::config::{PortSpec, ServeConfig};
use crate::http::access::{Hosts, Lab, SIGN_IN_TTL};
use crate::http::lab_token;
use crate::http::server::{self, Limits};
use crate::http::{app, AppState};
use crate::relay::Relay;
use crate::source;
use crate::store::sessions::Sessions;
use crate::store::RecordingLimits;
use crate::tracking::igtl;
use crate::tracking::Tracking;

/// After Ctrl-C, open HTTP connections get this long to finish before the process exits.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(3);

/// Runs the bridge until a shutdown signal. Every named port is opened before listening, so
/// a wrong path fails at once with advice instead of after the browser is open.
pub async fn serve(config: ServeConfig) -> anyhow::Result<()> {
    if let Some(file) = &config.config_file {
        tracing::info!("settings from {}", file.display());
    }
    let relay = Relay::new();
    let sessions = match &config.data_dir {
        None => None,
        Some(dir) => {
            let sessions = Arc::new(
                open_sessions(dir, &relay, &config.tracking, &config.limits)?
                    .with_trash_keep(config.trash_keep),
            );
            tokio::spawn(sessions.clone().watch());
            Some(sessions)
        }
    };
    // Before the sources start, so the tracker sees their first Info.
    let tracking = if config.track {
        Some(
            Tracking::spawn(&relay, config.tracking.clone())
                .context("starting the tracking thread")?,
        )
    } else {
        None
    };

    if config.simulate {
        source::sim::spawn(&relay, config.simulate_trainee);
    } else if config.simulate_trainee {
        tracing::warn!("--simulate-trainee does nothing without --simulate");
    }
    let mut named = Vec::new();
    for spec in &config.ports {
        if let PortSpec::Path(path) = spec {
            let port = source::serial::open(path, config.baud_bd)?;
            tracing::info!("{}: open at {} baud", path.display(), config.baud_bd);
            source::serial::spawn(&relay, path.clone(), config.baud_bd, port);
            named.push(path.clone());
        }
    }
    if config.ports.contains(&PortSpec::Auto) {
        source::auto::spawn(&relay, config.baud_bd, &named);
    }
    if !config.simulate && config.ports.is_empty() {
        tracing::warn!("no source: serving the app only (pass --simulate or --port PATH|auto)");
    }

    let listener = TcpListener::bind(config.listen)
        .await
        .map_err(|e| bind_error(config.listen, e))?;
    let addr = listener
        .local_addr()
        .context("reading the listening address")?;
    let igtl_listener =
        match config.igtl {
            None => None,
            Some(igtl_addr) => Some(igtl::bind(igtl_addr).await.map_err(|e| {
                bind_error(igtl_addr, e).context("the OpenIGTLink port (--igtl-port)")
            })?),
        };
    let mut state = AppState::new(relay.clone());
    let mut igtl_line = None;
    if let Some(tracking) = tracking {
        let igtl_stats = match igtl_listener {
            None => None,
            Some(listener) => {
                let igtl_addr = listener
                    .local_addr()
                    .context("reading the OpenIGTLink address")?;
                let stats = Arc::new(igtl::IgtlStats::default());
                igtl::spawn(listener, tracking.clone(), stats.clone());
                igtl_line = Some(format!(
                    "OpenIGTLink on {igtl_addr} ({} poses/s per instrument)",
                    config.tracking.rate_hz
                ));
                Some(stats)
            }
        };
        state = state.with_tracking(tracking, igtl_stats);
    }
    let mut token_line = None;
    let machine_name = lab_token::host_name();
    state = state.with_hosts(Hosts::new(addr.ip(), &config.allow_hosts, &machine_name));
    if let Some(sessions) = &sessions {
        state = state.with_sessions(sessions.clone());
    }
    if !addr.ip().is_loopback() {
        tracing::warn!("listening on {addr}: other machines on the network can connect; everything but the page and share links needs the lab token");
        let host = if addr.ip().is_unspecified() {
            machine_name.clone()
        } else {
            addr.ip().to_string()
        };
        let (dir, kept) = match &config.data_dir {
            Some(dir) => (dir.clone(), true),
            None => (lab_token::run_dir()?, false),
        };
        let (token, created) = lab_token::load_or_create(&dir)?;
        let path = dir.join(lab_token::LAB_TOKEN_FILE);
        let file = lab_token::TokenFile {
            path: &path,
            created,
            kept,
        };
        let base_url = format!("http://{host}:{}", addr.port());
        token_line = Some(lab_token::sign_in_line(
            &token,
            file,
            &base_url,
            std::io::stdout().is_terminal(),
        ));
        state = state.with_lab(Lab::new(token, SIGN_IN_TTL, config.secure_cookie));
    }
    // Tests and scripts read this line to find the port when `--listen` asked for port 0.
    println!("LapTrace is serving on http://{addr}/");
    if let Some(line) = token_line {
        println!("{line}");
    }
    // Tests read this line to find the port when `--igtl-port 0` asked for a free one.
    if let Some(line) = igtl_line {
        println!("{line}");
    }
    std::io::stdout().flush().context("writing to stdout")?;

    let (signalled_tx, signalled_rx) = tokio::sync::oneshot::channel::<()>();
    let server = server::serve(listener, app(state), Limits::default(), async {
        shutdown_signal().await;
        tracing::info!("shutting down");
        let _ = signalled_tx.send(());
    });
    tokio::select! {
        () = server => {}
        () = async {
            // Only after the signal: the server is then finishing its open requests.
            if signalled_rx.await.is_ok() {
                tokio::time::sleep(SHUTDOWN_GRACE).await;
            } else {
                std::future::pending::<()>().await;
            }
        } => tracing::warn!("closing connections still open after {} s", SHUTDOWN_GRACE.as_secs()),
    }
    if let Some(sessions) = sessions {
        if let Some(stopped) = sessions.stop_current().await? {
            tracing::info!("stopped session {} at shutdown", stopped.id);
        }
    }
    Ok(())
}

/// Opens the library in `dir` and prints what start-up recovery found; sessions' metrics
/// fall back on `instruments` for geometry, and recordings run under `limits`.
fn open_sessions(
    dir: &Path,
    relay: &Relay,
    instruments: &crate::tracking::TrackingConfig,
    limits: &RecordingLimits,
) -> anyhow::Result<Sessions> {
    let (sessions, recovered) = Sessions::open_with(dir, relay, instruments.clone())?;
    let sessions = sessions.with_limits(*limits);
    tracing::info!("recording into {}", dir.display());
    if !recovered.is_empty() {
        println!(
            "Recovered {} session{} left open by a crash or power cut:",
            recovered.len(),
            if recovered.len() == 1 { "" } else { "s" }
        );
        for r in &recovered {
            println!("{}", r.describe());
        }
    }
    Ok(sessions)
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
