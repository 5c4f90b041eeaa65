//! `beed serve`: loads `daemon.toml` and the token, recovers the run manager (runs cut off
//! while running become `interrupted`), binds the listener (loopback by default) and serves the
//! API until SIGTERM/SIGINT, which stops every run gracefully (finish mode) before exiting.

use crate::collect::control::StopMode;
use crate::location::DataDir;
use crate::serve::api::{self, AppState};
use crate::serve::config::DaemonConfig;
use crate::serve::manager::RunManager;
use crate::serve::storage::{self, Downloads};
use anyhow::{bail, Context, Result};
use axum::serve::ListenerExt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// What `beed serve` is given on the command line.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// Data location: a folder (datasets/, runs/, example-sets/), or a bucket.
    pub data_dir: DataDir,
    /// Address to listen on; port 0 picks a free port (the bound address is printed).
    pub listen: SocketAddr,
    /// File holding the bearer token.
    pub token_file: Option<PathBuf>,
    /// `daemon.toml`.
    pub config: Option<PathBuf>,
}

/// Reads the token: the file's content without surrounding whitespace, which must not be empty.
pub fn read_token(path: &std::path::Path) -> Result<Arc<str>> {
    let t = std::fs::read_to_string(path)
        .with_context(|| format!("reading the token file {}", path.display()))?;
    let t = t.trim();
    if t.is_empty() || t.contains(char::is_whitespace) {
        bail!(
            "the token file {} must hold one token without spaces (e.g. `openssl rand -hex 32 > {}`)",
            path.display(),
            path.display()
        );
    }
    Ok(Arc::from(t))
}

/// Builds the app for `data` (used by `serve` and by tests that drive the router directly).
pub fn app(
    data: DataDir,
    cfg: DaemonConfig,
    token: Option<Arc<str>>,
    addr: SocketAddr,
) -> Result<(AppState, axum::Router)> {
    let hosts = api::guard::AllowedHosts::new(addr, &cfg.allowed_hosts);
    let root = data.local_root();
    std::fs::create_dir_all(root)
        .with_context(|| format!("creating the data folder {}", root.display()))?;
    let downloads = Arc::new(Downloads::default());
    let manager = RunManager::open(data, cfg.clone(), downloads.clone())?;
    // Apply retention once at start (and clear leftovers of an interrupted prune).
    let store = manager.store().as_ref();
    let names = schema::published::datasets(store)
        .with_context(|| format!("listing the datasets in {}", manager.data()))?;
    for name in names {
        if let Err(err) = storage::prune(store, &name, cfg.keep_versions, &downloads) {
            tracing::warn!(dataset = name, error = %err, "retention failed");
        }
    }
    let state = AppState {
        manager,
        downloads,
        token,
        hosts,
        tickets: Default::default(),
    };
    let router = api::router(state.clone());
    Ok((state, router))
}

/// Runs the daemon until a signal; returns once every run has stopped.
pub fn serve(opts: ServeOptions) -> Result<()> {
    let cfg = DaemonConfig::load(opts.config.as_deref())?;
    let token = opts.token_file.as_deref().map(read_token).transpose()?;
    if !opts.listen.ip().is_loopback() && token.is_none() {
        tracing::warn!(addr = %opts.listen, "listening beyond loopback without --token-file: anyone who can reach it can start runs");
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("beed-http")
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(opts.listen)
            .await
            .with_context(|| format!("binding {}", opts.listen))?;
        let addr = listener.local_addr()?;
        // Opening reads the data location (requests, for a bucket): off the async threads.
        let (state, router) =
            tokio::task::block_in_place(|| app(opts.data_dir.clone(), cfg, token, addr))?;
        // Tests and scripts read this line to find the port when given port 0.
        println!("beed serve: listening on http://{addr} (data {})", opts.data_dir);
        use std::io::Write;
        let _ = std::io::stdout().flush();
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        // Without TCP_NODELAY, small responses wait on delayed ACKs (~40 ms per request).
        let listener = listener.tap_io(|tcp| {
            let _ = tcp.set_nodelay(true);
        });
        let server = tokio::spawn(async move {
            axum::serve(listener, router)
                .with_graceful_shutdown(async {
                    let _ = stop_rx.await;
                })
                .await
        });
        wait_for_signal().await;
        eprintln!("beed serve: stopping every run after its episode in flight (signal again to abandon it)");
        let reg = state.manager.clone();
        let graceful = reg.shutdown(StopMode::Finish);
        tokio::pin!(graceful);
        tokio::select! {
            _ = &mut graceful => {}
            _ = wait_for_signal() => {
                eprintln!("beed serve: abandoning the episodes in flight");
                reg.stop_all(StopMode::Abandon);
                graceful.await;
            }
        }
        let _ = stop_tx.send(());
        // Open event streams and downloads get a moment to finish, then the process exits.
        let _ = tokio::time::timeout(Duration::from_secs(5), server).await;
        eprintln!("beed serve: stopped");
        Ok(())
    })
}

async fn wait_for_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    let (Ok(mut term), Ok(mut int)) = (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) else {
        // Without signal handlers the daemon can only be killed; keep serving.
        std::future::pending::<()>().await;
        return;
    };
    tokio::select! {
        _ = term.recv() => {}
        _ = int.recv() => {}
    }
}
