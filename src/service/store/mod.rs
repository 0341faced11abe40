//! The job store: a trait the API and the workers use, with no knowledge of the database
//! behind it. Only this module (and its implementations) contains SQL.
//!
//! Jobs move `queued → running → succeeded | failed | canceled`, and `running → queued` when
//! a lease expires (the process died) or a worker hands the job back at shutdown. A running
//! job holds a *lease* (`lease_expires_at`) renewed by heartbeats; every write a worker makes
//! is *fenced* by the attempt number it claimed, so a worker that lost its lease cannot
//! overwrite the state written by the one that took the job over.
//!
//! Times are Unix milliseconds (`i64`) passed in by the caller, ids are UUIDv7 text, JSON is
//! text: the same SQL runs on SQLite and PostgreSQL.

pub mod postgres;
mod queries;
mod shared;
pub mod sqlite;

use futures::future::BoxFuture;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database error: {0}")]
    Db(#[from] sqlx::Error),
    #[error("migration error: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("{0}")]
    Config(String),
}

pub type StoreResult<T> = Result<T, StoreError>;

/// Job states as stored and as shown by the API.
pub const STATES: [&str; 5] = ["queued", "running", "succeeded", "failed", "canceled"];

/// A job to insert, in state `queued`.
#[derive(Clone, Debug)]
pub struct NewJob {
    pub id: String,
    pub params: String,
    pub input_key: String,
    pub input_name: Option<String>,
    pub input_format: String,
    pub input_bytes: i64,
    /// JSON summary of the input (counts, loops), when it was validated at submission.
    pub input_summary: Option<String>,
    pub max_attempts: i64,
    pub now: i64,
    /// The API key (its name) that created the job; `anonymous` when no keys are configured.
    pub owner: String,
    /// The client's `Idempotency-Key`, unique per owner.
    pub idempotency_key: Option<String>,
    /// SHA-256 (hex) of the request's params and mesh bytes, compared on a retried key.
    pub request_fingerprint: Option<String>,
    /// Most jobs this owner may have queued or running at once (0: no limit).
    pub max_active: i64,
}

/// What [`JobStore::insert`] did.
#[derive(Clone, Debug)]
pub enum Insert {
    Inserted,
    /// `max_queued` jobs are already waiting.
    QueueFull,
    /// The owner already has `max_active` jobs queued or running.
    TooManyActive,
    /// The owner already has a job with this idempotency key: that job, not inserted again.
    Existing(Box<JobRow>),
}

/// One job row, as stored.
#[derive(Clone, Debug, sqlx::FromRow)]
pub struct JobRow {
    pub id: String,
    pub state: String,
    pub stage: Option<String>,
    pub progress: f64,
    pub attempt: i64,
    pub max_attempts: i64,
    pub run_at: i64,
    pub lease_owner: Option<String>,
    pub lease_expires_at: Option<i64>,
    pub cancel_requested_at: Option<i64>,
    pub params: String,
    pub input_key: String,
    pub input_name: Option<String>,
    pub input_format: String,
    pub input_bytes: i64,
    pub input_summary: Option<String>,
    pub report: Option<String>,
    pub stage_seconds: Option<String>,
    pub result_key: Option<String>,
    pub result_format: Option<String>,
    pub result_bytes: Option<i64>,
    pub error: Option<String>,
    pub created_at: i64,
    pub updated_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub expires_at: Option<i64>,
    pub purged_at: Option<i64>,
    pub owner: String,
    pub idempotency_key: Option<String>,
    pub request_fingerprint: Option<String>,
}

/// A job a worker has just claimed.
#[derive(Clone, Debug)]
pub struct Claimed {
    pub id: String,
    pub attempt: i64,
    pub max_attempts: i64,
    pub params: String,
    pub input_key: String,
    pub input_format: String,
    pub has_summary: bool,
}

/// What a heartbeat learned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Heartbeat {
    /// Lease renewed; go on.
    Continue,
    /// Lease renewed, and a cancel was requested: stop the pipeline.
    CancelRequested,
    /// The job is no longer ours (reaped and maybe reclaimed, or gone): stop, discard output.
    Lost,
}

/// What a cancel request did.
#[derive(Clone, Debug)]
pub enum Cancel {
    NotFound,
    /// The job was queued and is now canceled.
    Canceled(JobRow),
    /// The job is running; its worker will stop at the next check.
    Requested(JobRow),
    /// The job had already finished; nothing to cancel.
    Finished(JobRow),
}

/// How a job attempt ended, for [`JobStore::finish`].
#[derive(Clone, Debug)]
pub enum Finish {
    Succeeded {
        result_key: String,
        result_format: String,
        result_bytes: i64,
        report: String,
        stage_seconds: String,
    },
    /// A permanent failure (bad mesh, fill error): `failed` at once.
    Failed {
        error: String,
    },
    /// A failure worth retrying (panic): `queued` again unless attempts are exhausted; refused
    /// once a cancel is requested.
    Retry {
        error: String,
        run_at: i64,
    },
    Canceled,
    /// Shutdown: hand the job back to the queue; the attempt does not count.
    Release,
}

/// A job that reached a terminal state by the reaper or has expired, whose files can go.
#[derive(Clone, Debug)]
pub struct Swept {
    pub id: String,
    pub state: String,
}

/// Persisted jobs. Object safe: used as `Arc<dyn JobStore>`.
pub trait JobStore: Send + Sync + 'static {
    /// Short name for logs (`sqlite`, `postgres`).
    fn kind(&self) -> &'static str;

    /// Checks the database answers.
    fn ping(&self) -> BoxFuture<'_, StoreResult<()>>;

    /// Inserts a queued job unless the owner already has a job with the same idempotency key
    /// (returned instead), `max_queued` jobs are queued, or the owner has `job.max_active`
    /// jobs queued or running. The checks and the insert are one serialized step per owner.
    fn insert(&self, job: NewJob, max_queued: i64) -> BoxFuture<'_, StoreResult<Insert>>;

    fn get<'a>(&'a self, id: &'a str) -> BoxFuture<'a, StoreResult<Option<JobRow>>>;

    /// Whether the owner has a job with this idempotency key (a retried upload, which is
    /// answered with that job even while new jobs are refused).
    fn has_idempotency_key<'a>(&'a self, owner: &'a str, key: &'a str) -> BoxFuture<'a, StoreResult<bool>>;

    /// Jobs newest first, of one owner (all with `None`), optionally in one state, strictly
    /// older than the job `before`.
    fn list<'a>(
        &'a self,
        owner: Option<&'a str>,
        state: Option<&'a str>,
        before: Option<&'a str>,
        limit: i64,
    ) -> BoxFuture<'a, StoreResult<Vec<JobRow>>>;

    /// Number of queued jobs.
    fn count_queued(&self) -> BoxFuture<'_, StoreResult<i64>>;

    /// Number of jobs in each state (states with no job may be missing).
    fn count_by_state(&self) -> BoxFuture<'_, StoreResult<Vec<(String, i64)>>>;

    /// Claims the oldest ready queued job for `owner` with a lease until `now + lease_ms`.
    fn claim<'a>(&'a self, now: i64, owner: &'a str, lease_ms: i64) -> BoxFuture<'a, StoreResult<Option<Claimed>>>;

    /// Renews the lease and records progress.
    fn heartbeat<'a>(
        &'a self,
        id: &'a str,
        attempt: i64,
        now: i64,
        lease_ms: i64,
        stage: Option<&'a str>,
        progress: f64,
    ) -> BoxFuture<'a, StoreResult<Heartbeat>>;

    /// Records the input summary found by the worker (uploads validated late).
    fn set_input_summary<'a>(&'a self, id: &'a str, attempt: i64, summary: &'a str) -> BoxFuture<'a, StoreResult<()>>;

    /// Ends an attempt; `false` if the attempt was no longer the job's current one (fenced).
    /// Terminal states get `expires_at = now + ttl_ms`.
    fn finish<'a>(&'a self, id: &'a str, attempt: i64, now: i64, ttl_ms: i64, how: Finish) -> BoxFuture<'a, StoreResult<bool>>;

    /// Cancels a queued job at once, or asks the worker of a running one to stop.
    fn request_cancel<'a>(&'a self, id: &'a str, now: i64, ttl_ms: i64) -> BoxFuture<'a, StoreResult<Cancel>>;

    /// Re-queues running jobs whose lease expired before `now`; those with attempts exhausted
    /// fail with `error`, those with a cancel request become canceled. Returns the jobs that
    /// became terminal.
    fn reap<'a>(&'a self, now: i64, ttl_ms: i64, error: &'a str) -> BoxFuture<'a, StoreResult<Vec<Swept>>>;

    /// Terminal jobs whose files expired before `now` and are not yet purged.
    fn expired(&self, now: i64, limit: i64) -> BoxFuture<'_, StoreResult<Vec<Swept>>>;

    /// Marks a terminal job's files deleted (results answer 410 afterwards).
    fn mark_purged<'a>(&'a self, id: &'a str, now: i64) -> BoxFuture<'a, StoreResult<()>>;
}

/// Opens the store named by `url`'s scheme (`sqlite:` or `postgres:`/`postgresql:`) and
/// applies its migrations.
pub async fn open(url: &str) -> StoreResult<std::sync::Arc<dyn JobStore>> {
    if url.starts_with("sqlite:") {
        Ok(std::sync::Arc::new(sqlite::SqliteStore::open(url).await?))
    } else if url.starts_with("postgres:") || url.starts_with("postgresql:") {
        Ok(std::sync::Arc::new(postgres::PgStore::open(url).await?))
    } else {
        Err(StoreError::Config(format!(
            "unsupported database URL scheme in `{}` (use sqlite://PATH or postgres://USER@HOST/DB)",
            redact_url(url)
        )))
    }
}

/// `url` with any password replaced by `***` (for logs and error messages).
pub fn redact_url(url: &str) -> String {
    if let Some((scheme, rest)) = url.split_once("://")
        && let Some((userinfo, host)) = rest.split_once('@')
        && let Some((user, _)) = userinfo.split_once(':')
    {
        return format!("{scheme}://{user}:***@{host}");
    }
    url.to_string()
}
