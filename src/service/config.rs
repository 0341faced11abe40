//! `meshmend serve` configuration: every option is a flag and an environment variable, with
//! defaults that need nothing else on the machine (SQLite and a folder under `./data`).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// `meshmend serve` arguments (each also an environment variable).
#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "MESHMEND_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,

    /// Folder for the database (SQLite default), uploads and results.
    #[arg(long, env = "MESHMEND_DATA_DIR", default_value = "./data")]
    pub data_dir: PathBuf,

    /// Job store URL: `sqlite://PATH` (default: `meshmend.db` in the data folder).
    #[arg(long, env = "MESHMEND_DATABASE_URL")]
    pub database_url: Option<String>,

    /// Jobs processed at the same time (default: the number of CPU cores).
    #[arg(long, env = "MESHMEND_WORKERS")]
    pub workers: Option<usize>,

    /// Lease of a running job, renewed by heartbeats; a job whose lease expires (its process
    /// died) is queued again.
    #[arg(long, env = "MESHMEND_LEASE_SECONDS", default_value_t = 30)]
    pub lease_seconds: u64,

    /// Largest accepted upload (the whole multipart body), bytes.
    #[arg(long, env = "MESHMEND_MAX_UPLOAD_BYTES", default_value_t = 2 << 30)]
    pub max_upload_bytes: u64,

    /// Largest accepted mesh, vertices.
    #[arg(long, env = "MESHMEND_MAX_VERTICES", default_value_t = 20_000_000)]
    pub max_vertices: usize,

    /// Most jobs waiting in the queue; beyond it submissions get 503 with Retry-After.
    #[arg(long, env = "MESHMEND_MAX_QUEUE_DEPTH", default_value_t = 1000)]
    pub max_queue_depth: u64,

    /// How long finished jobs keep their files (results); then they are deleted (410 Gone).
    #[arg(long, env = "MESHMEND_RESULT_TTL_SECONDS", default_value_t = 86_400)]
    pub result_ttl_seconds: u64,

    /// Attempts per job (a crash or lost lease counts as one) before it fails.
    #[arg(long, env = "MESHMEND_MAX_ATTEMPTS", default_value_t = 3)]
    pub max_attempts: u32,

    /// Uploads up to this size are read and validated while the request is open, so a bad
    /// mesh is a 4xx at submission; larger ones are validated by the worker (the job then
    /// fails with the same problem) so the server's memory does not grow with the upload.
    #[arg(long, env = "MESHMEND_INLINE_VALIDATION_BYTES", default_value_t = 64 << 20)]
    pub inline_validation_bytes: u64,

    /// On SIGTERM/SIGINT, how long running jobs may go on before they are handed back to the
    /// queue.
    #[arg(long, env = "MESHMEND_SHUTDOWN_GRACE_SECONDS", default_value_t = 20)]
    pub shutdown_grace_seconds: u64,

    /// Log format: `text` or `json`.
    #[arg(long, env = "MESHMEND_LOG_FORMAT", default_value = "text")]
    pub log_format: String,

    /// Do not serve: check that a server on `--bind` answers `/healthz`, exit 0 if so
    /// (for container health checks).
    #[arg(long)]
    pub healthcheck: bool,

    /// API keys, `name:TOKEN[,name:TOKEN…]` (an entry may add `:active=N:upload=BYTES`).
    /// With no keys the server refuses to listen on a non-loopback address.
    #[arg(long, env = "MESHMEND_API_KEYS", hide_env_values = true)]
    pub api_keys: Option<String>,

    /// A file of API keys, one `name:TOKEN[:active=N][:upload=BYTES]` a line (`#` comments).
    #[arg(long, env = "MESHMEND_API_KEYS_FILE")]
    pub api_keys_file: Option<PathBuf>,

    /// Names of the keys that see every job (besides a key named `admin`), comma-separated.
    #[arg(long, env = "MESHMEND_ADMIN_KEYS")]
    pub admin_keys: Option<String>,

    /// Most jobs one key may have queued or running at once (0: no limit but the queue
    /// depth); an entry's `active=N` overrides it.
    #[arg(long, env = "MESHMEND_KEY_MAX_ACTIVE_JOBS", default_value_t = 0)]
    pub key_max_active_jobs: u64,

    /// Browser origins allowed by CORS, comma-separated (`https://portal.example.com`), or
    /// `*`; none by default (no CORS headers).
    #[arg(long, env = "MESHMEND_CORS_ORIGINS")]
    pub cors_origins: Option<String>,

    /// Blob storage: unset for the local folder (`blobs/` in the data folder), or
    /// `s3://BUCKET[/PREFIX]` for an S3-compatible object store (credentials and region from
    /// the standard `AWS_*` variables).
    #[arg(long, env = "MESHMEND_BLOB_URL")]
    pub blob_url: Option<String>,

    /// Endpoint of an S3-compatible store (MinIO, Ceph, moto…), e.g. `http://127.0.0.1:9000`;
    /// unset for AWS itself.
    #[arg(long, env = "MESHMEND_S3_ENDPOINT")]
    pub s3_endpoint: Option<String>,

    /// Testing aid: sleep this long at every stage change of the pipeline (never set it in
    /// production). Lets tests observe and interrupt a running job.
    #[arg(long, env = "MESHMEND_DEBUG_STAGE_DELAY_MS", default_value_t = 0, hide = true)]
    pub debug_stage_delay_ms: u64,
}

/// Validated configuration derived from [`ServeArgs`].
#[derive(Debug, Clone)]
pub struct Config {
    pub bind: SocketAddr,
    pub data_dir: PathBuf,
    pub database_url: String,
    pub workers: usize,
    pub lease: Duration,
    pub max_upload_bytes: u64,
    pub max_vertices: usize,
    pub max_queue_depth: u64,
    pub result_ttl: Duration,
    pub max_attempts: u32,
    pub inline_validation_bytes: u64,
    pub shutdown_grace: Duration,
    pub debug_stage_delay: Duration,
    pub keys: std::sync::Arc<super::auth::Keys>,
    pub key_max_active_jobs: u64,
    pub cors_origins: Vec<String>,
    pub blob_url: Option<String>,
    pub s3_endpoint: Option<String>,
}

impl Config {
    pub fn from_args(a: &ServeArgs) -> Result<Config, String> {
        if a.lease_seconds == 0 {
            return Err("MESHMEND_LEASE_SECONDS must be at least 1".into());
        }
        if a.max_attempts == 0 {
            return Err("MESHMEND_MAX_ATTEMPTS must be at least 1".into());
        }
        let workers = a
            .workers
            .unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1))
            .max(1);
        let database_url = match &a.database_url {
            Some(u) if !u.trim().is_empty() => u.trim().to_string(),
            _ => format!("sqlite://{}", a.data_dir.join("meshmend.db").display()),
        };
        let file = match &a.api_keys_file {
            Some(p) => Some(std::fs::read_to_string(p).map_err(|e| format!("MESHMEND_API_KEYS_FILE {}: {e}", p.display()))?),
            None => None,
        };
        let admins: Vec<String> = list(a.admin_keys.as_deref());
        let keys = super::auth::Keys::parse(a.api_keys.as_deref(), file.as_deref(), &admins, a.key_max_active_jobs)?;
        let blob_url = a.blob_url.as_ref().map(|u| u.trim().to_string()).filter(|u| !u.is_empty());
        if let Some(u) = &blob_url
            && !u.starts_with("s3://")
        {
            return Err(format!(
                "MESHMEND_BLOB_URL `{u}`: only s3://BUCKET[/PREFIX] is supported (unset it for the local folder)"
            ));
        }
        Ok(Config {
            bind: a.bind,
            data_dir: a.data_dir.clone(),
            database_url,
            workers,
            lease: Duration::from_secs(a.lease_seconds),
            max_upload_bytes: a.max_upload_bytes,
            max_vertices: a.max_vertices.max(1),
            max_queue_depth: a.max_queue_depth,
            result_ttl: Duration::from_secs(a.result_ttl_seconds),
            max_attempts: a.max_attempts,
            inline_validation_bytes: a.inline_validation_bytes,
            shutdown_grace: Duration::from_secs(a.shutdown_grace_seconds),
            debug_stage_delay: Duration::from_millis(a.debug_stage_delay_ms),
            keys: std::sync::Arc::new(keys),
            key_max_active_jobs: a.key_max_active_jobs,
            cors_origins: list(a.cors_origins.as_deref()),
            blob_url,
            s3_endpoint: a.s3_endpoint.as_ref().map(|u| u.trim().to_string()).filter(|u| !u.is_empty()),
        })
    }

    pub fn lease_ms(&self) -> i64 {
        self.lease.as_millis() as i64
    }

    /// Heartbeat (and progress write) period: a third of the lease, between 100 ms and 5 s.
    pub fn heartbeat(&self) -> Duration {
        (self.lease / 3).clamp(Duration::from_millis(100), Duration::from_secs(5))
    }
}

/// A comma-separated list, trimmed, without empty items.
fn list(s: Option<&str>) -> Vec<String> {
    s.unwrap_or("")
        .split(',')
        .map(|x| x.trim().to_string())
        .filter(|x| !x.is_empty())
        .collect()
}
