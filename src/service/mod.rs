//! The HTTP service (DESIGN §4): upload, queue, process, poll, download.
//!
//! - [`api`]: the axum routes; the only module that knows HTTP status codes (with
//!   [`problem`], RFC 9457 errors);
//! - [`store`]: the job store trait and its SQLite implementation; the only module with SQL;
//! - [`blobs`]: upload and result files behind a trait (a local folder);
//! - [`worker`]: the pool running the fill pipeline with leases, and the reaper;
//! - [`meshes`]: reading, validating and summarizing uploads (blocking);
//! - [`config`], [`metrics`].
//!
//! See `docs/service.md` for operation and `openapi.yaml` for the API.

// `Problem` is an error *response*: it is built once per failed request, and its size does
// not matter next to the I/O around it.
#![allow(clippy::result_large_err)]

pub mod api;
pub mod auth;
pub mod blobs;
pub mod config;
pub mod meshes;
pub mod metrics;
pub mod problem;
pub mod store;
pub mod worker;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

use tokio::sync::Notify;
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

pub use config::{Config, ServeArgs};

/// Everything a handler or worker needs; cheap to clone.
#[derive(Clone)]
pub struct AppState {
    pub cfg: Arc<Config>,
    pub store: Arc<dyn store::JobStore>,
    pub blobs: Arc<dyn blobs::BlobStore>,
    pub metrics: Arc<metrics::Metrics>,
    /// Poked when a job is queued or a worker slot frees up.
    pub wake: Arc<Notify>,
    /// Jobs running in this process.
    pub busy: Arc<AtomicUsize>,
    /// Cleared at shutdown: submissions get 503 and `/readyz` fails.
    pub accepting: Arc<AtomicBool>,
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// RFC 3339 UTC timestamp with milliseconds for Unix milliseconds.
pub fn rfc3339(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let milli = ms.rem_euclid(1000);
    let days = secs.div_euclid(86_400);
    let tod = secs.rem_euclid(86_400);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{milli:03}Z",
        tod / 3600,
        tod / 60 % 60,
        tod % 60
    )
}

/// A server started in this process (see [`start`]).
pub struct Server {
    /// The address actually bound (useful with port 0).
    pub addr: SocketAddr,
    shutdown: CancellationToken,
    done: tokio::task::JoinHandle<()>,
}

impl Server {
    /// Begins a graceful shutdown (as SIGTERM does) and waits for it to complete.
    pub async fn shutdown(self) {
        self.shutdown.cancel();
        let _ = self.done.await;
    }

    /// Waits until the server stops (after a signal or [`Server::trigger`]).
    pub async fn wait(self) {
        let _ = self.done.await;
    }

    /// A token that starts a graceful shutdown when cancelled.
    pub fn trigger(&self) -> CancellationToken {
        self.shutdown.clone()
    }
}

fn init_logging(format: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_env("MESHMEND_LOG").unwrap_or_else(|_| EnvFilter::new("info,sqlx=warn"));
    use std::io::IsTerminal;
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    let _ = if format == "json" {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}

/// Opens the store and blobs, binds, and starts the API, the workers and the reaper. The
/// server runs until [`Server::shutdown`] or the trigger is cancelled; it does not listen
/// for signals itself ([`serve`] does).
pub async fn start(cfg: Config) -> Result<Server, String> {
    if cfg.keys.is_empty() && !cfg.bind.ip().is_loopback() {
        let msg = format!(
            "refusing to listen on {} with no API keys configured: anyone who can reach it could read every \
             scan. Set MESHMEND_API_KEYS or MESHMEND_API_KEYS_FILE, or listen on loopback (127.0.0.1)",
            cfg.bind
        );
        tracing::error!("{msg}");
        return Err(msg);
    }
    std::fs::create_dir_all(&cfg.data_dir).map_err(|e| format!("cannot create data folder {}: {e}", cfg.data_dir.display()))?;
    let db = store::redact_url(&cfg.database_url);
    let store = store::open(&cfg.database_url).await.map_err(|e| format!("job store `{db}`: {e}"))?;
    let blobs: Arc<dyn blobs::BlobStore> = match &cfg.blob_url {
        None => Arc::new(blobs::LocalBlobs::open(&cfg.data_dir).map_err(|e| format!("blob folder in {}: {e}", cfg.data_dir.display()))?),
        Some(url) => Arc::new(blobs::ObjectBlobs::open(url, cfg.s3_endpoint.as_deref(), &cfg.data_dir)?),
    };
    let listener = tokio::net::TcpListener::bind(cfg.bind)
        .await
        .map_err(|e| format!("cannot listen on {}: {e}", cfg.bind))?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    let cfg = Arc::new(cfg);
    let st = AppState {
        cfg: cfg.clone(),
        store,
        blobs,
        metrics: Arc::new(metrics::Metrics::default()),
        wake: Arc::new(Notify::new()),
        busy: Arc::new(AtomicUsize::new(0)),
        accepting: Arc::new(AtomicBool::new(true)),
    };
    info!(
        listen = %format!("http://{addr}"),
        data_dir = %cfg.data_dir.display(),
        database = %db,
        store = st.store.kind(),
        blobs = %cfg.blob_url.as_deref().unwrap_or("local"),
        workers = cfg.workers,
        lease_seconds = cfg.lease.as_secs(),
        "meshmend service started"
    );
    if cfg.keys.is_empty() {
        warn!("no API keys configured: authentication is off and every caller sees every job; listening on loopback only");
    } else {
        info!(keys = ?cfg.keys.names(), "API keys required (Authorization: Bearer)");
    }
    if !cfg.cors_origins.is_empty() {
        info!(origins = ?cfg.cors_origins, "CORS enabled");
    }
    // A stable line for scripts and tests that start the server on port 0.
    println!("meshmend: listening on http://{addr}");
    let _ = std::io::stdout().flush();

    let shutdown = CancellationToken::new();
    let stop_claims = CancellationToken::new();
    let abort_jobs = CancellationToken::new();
    let app = api::router(st.clone());
    let http_stop = CancellationToken::new();
    let server = {
        let http_stop = http_stop.clone();
        tokio::spawn(async move {
            let r = axum::serve(listener, app.into_make_service())
                .with_graceful_shutdown(async move { http_stop.cancelled().await })
                .await;
            if let Err(e) = r {
                warn!(error = %e, "HTTP server error");
            }
        })
    };
    let pool = tokio::spawn(worker::run_pool(st.clone(), stop_claims.clone(), abort_jobs.clone()));
    let reaper = tokio::spawn(worker::run_reaper(st.clone(), stop_claims.clone()));

    let done = {
        let shutdown = shutdown.clone();
        let st = st.clone();
        tokio::spawn(async move {
            shutdown.cancelled().await;
            let grace = st.cfg.shutdown_grace;
            info!(
                running = st.busy.load(Ordering::Relaxed),
                grace_seconds = grace.as_secs(),
                "shutting down"
            );
            // The API keeps answering while running jobs finish: uploads get `503
            // shutting-down` with Retry-After, /readyz fails (a load balancer drains this
            // replica), and clients can still poll their jobs and download results. Closing
            // the listener at once refused every connection for the whole grace period.
            st.accepting.store(false, Ordering::SeqCst);
            stop_claims.cancel();
            let mut pool = pool;
            tokio::select! {
                _ = &mut pool => {}
                _ = tokio::time::sleep(grace) => {
                    info!("grace period over; handing running jobs back to the queue");
                    abort_jobs.cancel();
                    if tokio::time::timeout(Duration::from_secs(10), &mut pool).await.is_err() {
                        warn!("some jobs did not stop; their leases will expire");
                    }
                }
            }
            let _ = reaper.await;
            http_stop.cancel();
            // Open uploads or downloads get a little longer, then the process goes anyway.
            let _ = tokio::time::timeout(Duration::from_secs(5), server).await;
            info!("stopped");
        })
    };
    Ok(Server { addr, shutdown, done })
}

async fn signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => info!("SIGINT received"),
        _ = term => info!("SIGTERM received"),
    }
}

/// Runs the server until SIGTERM/SIGINT. Returns a message on a fatal start-up error.
/// With `--healthcheck`, checks a running server instead (see [`healthcheck`]).
pub fn serve(args: ServeArgs) -> Result<(), String> {
    if args.healthcheck {
        let mut addr = args.bind;
        if addr.ip().is_unspecified() {
            addr.set_ip(if addr.is_ipv4() {
                [127, 0, 0, 1].into()
            } else {
                std::net::Ipv6Addr::LOCALHOST.into()
            });
        }
        return healthcheck(&format!("http://{addr}/healthz"));
    }
    init_logging(&args.log_format);
    let cfg = Config::from_args(&args)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("meshmend")
        .build()
        .map_err(|e| format!("cannot start the runtime: {e}"))?;
    let result = rt.block_on(async move {
        let server = start(cfg).await?;
        let trigger = server.trigger();
        tokio::spawn(async move {
            signal().await;
            trigger.cancel();
        });
        server.wait().await;
        Ok::<(), String>(())
    });
    // Blocking pipeline threads that ignored cancellation must not keep the process alive.
    rt.shutdown_timeout(Duration::from_secs(2));
    result
}

/// `GET url` (plain `http://host:port/path`) and succeed on a 2xx answer within 3 s. Used by
/// the container health check: `meshmend serve --healthcheck` checks `MESHMEND_BIND`.
pub fn healthcheck(url: &str) -> Result<(), String> {
    let rest = url
        .strip_prefix("http://")
        .ok_or_else(|| format!("healthcheck: only http:// URLs, got `{url}`"))?;
    let (hostport, path) = match rest.find('/') {
        Some(i) => (&rest[..i], &rest[i..]),
        None => (rest, "/"),
    };
    use std::net::ToSocketAddrs;
    let addr = hostport
        .to_socket_addrs()
        .map_err(|e| format!("healthcheck: {hostport}: {e}"))?
        .next()
        .ok_or_else(|| format!("healthcheck: {hostport}: no address"))?;
    let timeout = Duration::from_secs(3);
    let mut s = TcpStream::connect_timeout(&addr, timeout).map_err(|e| format!("healthcheck: {addr}: {e}"))?;
    s.set_read_timeout(Some(timeout)).ok();
    s.set_write_timeout(Some(timeout)).ok();
    write!(s, "GET {path} HTTP/1.0\r\nHost: {hostport}\r\nConnection: close\r\n\r\n").map_err(|e| format!("healthcheck: {e}"))?;
    let mut buf = Vec::new();
    let _ = s.take(4096).read_to_end(&mut buf);
    let head = String::from_utf8_lossy(&buf);
    let status = head.split_whitespace().nth(1).and_then(|c| c.parse::<u16>().ok());
    match status {
        Some(c) if (200..300).contains(&c) => Ok(()),
        Some(c) => Err(format!("healthcheck: {url} answered {c}")),
        None => Err(format!("healthcheck: {url}: no HTTP answer")),
    }
}
