//! SQL shared by the SQLite and PostgreSQL stores, word for word: both take `$n`
//! placeholders, and keeping one text keeps the two state machines from drifting apart.

/// Marks a statement assembled from the constants below (never from input) as safe to send.
pub(super) fn sql(s: String) -> sqlx::AssertSqlSafe<String> {
    sqlx::AssertSqlSafe(s)
}

/// The columns of a [`super::JobRow`], in its order.
pub(super) const COLUMNS: &str = "id, state, stage, progress, attempt, max_attempts, run_at, lease_owner, lease_expires_at, \
    cancel_requested_at, params, input_key, input_name, input_format, input_bytes, input_summary, report, \
    stage_seconds, result_key, result_format, result_bytes, error, created_at, updated_at, started_at, \
    finished_at, expires_at, purged_at, owner, idempotency_key, request_fingerprint";
/// The insert of a new queued job.
pub(super) const INSERT_JOB: &str = "INSERT INTO jobs (id, state, progress, attempt, max_attempts, run_at, params, \
    input_key, input_name, input_format, input_bytes, input_summary, created_at, updated_at, owner, idempotency_key, \
    request_fingerprint) VALUES ($1, 'queued', 0, 0, $2, $3, $4, $5, $6, $7, $8, $9, $3, $3, $10, $11, $12)";
/// An owner's job with an idempotency key.
pub(super) const HAS_IDEMPOTENCY_KEY: &str = "SELECT COUNT(*) AS n FROM jobs WHERE owner = $1 AND idempotency_key = $2";
/// Queued jobs.
pub(super) const COUNT_QUEUED: &str = "SELECT COUNT(*) AS n FROM jobs WHERE state = 'queued'";
/// An owner's queued and running jobs.
pub(super) const COUNT_ACTIVE_OF_OWNER: &str = "SELECT COUNT(*) AS n FROM jobs WHERE owner = $1 AND state IN ('queued', 'running')";
/// Jobs per state.
pub(super) const COUNT_BY_STATE: &str = "SELECT state, COUNT(*) AS n FROM jobs GROUP BY state";
/// Lease renewal with progress, by the lease holder.
pub(super) const HEARTBEAT: &str = "UPDATE jobs SET lease_expires_at = $1 + $4, stage = COALESCE($5, stage), progress = $6, updated_at = $1 \
    WHERE id = $2 AND attempt = $3 AND state = 'running' RETURNING cancel_requested_at";
/// The worker's input summary (late validation).
pub(super) const SET_INPUT_SUMMARY: &str = "UPDATE jobs SET input_summary = $3 WHERE id = $1 AND attempt = $2 AND state = 'running'";
/// Running → succeeded, with the result.
pub(super) const FINISH_SUCCEEDED: &str = "UPDATE jobs SET state = 'succeeded', result_key = $5, result_format = $6, result_bytes = $7, \
    report = $8, stage_seconds = $9, progress = 1.0, stage = NULL, lease_owner = NULL, error = NULL, \
    lease_expires_at = NULL, finished_at = $1, updated_at = $1, expires_at = $1 + $4 \
    WHERE id = $2 AND attempt = $3 AND state = 'running' AND cancel_requested_at IS NULL";
/// Running → failed for good.
pub(super) const FINISH_FAILED: &str = "UPDATE jobs SET state = 'failed', error = $5, lease_owner = NULL, lease_expires_at = NULL, \
    finished_at = $1, updated_at = $1, expires_at = $1 + $4 \
    WHERE id = $2 AND attempt = $3 AND state = 'running'";
/// Running → queued again after a transient failure, or failed when out of attempts; refused
/// once a cancel is requested (the worker then ends the job canceled, as DELETE promised,
/// instead of running it again).
pub(super) const FINISH_RETRY: &str = "UPDATE jobs SET state = CASE WHEN attempt >= max_attempts THEN 'failed' ELSE 'queued' END, \
    error = $5, run_at = $6, lease_owner = NULL, lease_expires_at = NULL, updated_at = $1, \
    stage = NULL, progress = 0, \
    finished_at = CASE WHEN attempt >= max_attempts THEN $1 ELSE NULL END, \
    expires_at = CASE WHEN attempt >= max_attempts THEN $1 + $4 ELSE NULL END \
    WHERE id = $2 AND attempt = $3 AND state = 'running' AND cancel_requested_at IS NULL";
/// Running → canceled (the worker saw the cancel request). Success and cancel clear the
/// `error` an earlier attempt left (a job's `error` says why it failed, and only then).
pub(super) const FINISH_CANCELED: &str = "UPDATE jobs SET state = 'canceled', error = NULL, lease_owner = NULL, lease_expires_at = NULL, \
    finished_at = $1, updated_at = $1, expires_at = $1 + $4 \
    WHERE id = $2 AND attempt = $3 AND state = 'running'";
/// Running → queued, the attempt given back (shutdown).
pub(super) const FINISH_RELEASE: &str = "UPDATE jobs SET state = 'queued', attempt = attempt - 1, lease_owner = NULL, \
    lease_expires_at = NULL, run_at = $1, updated_at = $1, stage = NULL, progress = 0 \
    WHERE id = $2 AND attempt = $3 AND state = 'running' AND cancel_requested_at IS NULL";
/// Cancel: queued jobs end at once, running ones are flagged for their worker.
pub(super) const REQUEST_CANCEL: &str = "UPDATE jobs SET \
    state = CASE WHEN state = 'queued' THEN 'canceled' ELSE state END, \
    finished_at = CASE WHEN state = 'queued' THEN $1 ELSE finished_at END, \
    error = CASE WHEN state = 'queued' THEN NULL ELSE error END, \
    expires_at = CASE WHEN state = 'queued' THEN $1 + $3 ELSE expires_at END, \
    cancel_requested_at = COALESCE(cancel_requested_at, $1), updated_at = $1 \
    WHERE id = $2 AND state IN ('queued', 'running') RETURNING state";
/// Jobs whose lease expired: requeued, failed or canceled.
pub(super) const REAP: &str = "UPDATE jobs SET \
    state = CASE WHEN cancel_requested_at IS NOT NULL THEN 'canceled' \
    WHEN attempt >= max_attempts THEN 'failed' ELSE 'queued' END, \
    error = CASE WHEN cancel_requested_at IS NOT NULL THEN NULL WHEN attempt >= max_attempts THEN $3 ELSE error END, \
    finished_at = CASE WHEN cancel_requested_at IS NOT NULL OR attempt >= max_attempts THEN $1 ELSE NULL END, \
    expires_at = CASE WHEN cancel_requested_at IS NOT NULL OR attempt >= max_attempts THEN $1 + $2 ELSE NULL END, \
    run_at = $1, lease_owner = NULL, lease_expires_at = NULL, updated_at = $1, stage = NULL, progress = 0 \
    WHERE state = 'running' AND lease_expires_at < $1 \
    RETURNING id, state";
/// Finished jobs past their retention.
pub(super) const EXPIRED: &str = "SELECT id, state FROM jobs WHERE expires_at < $1 AND purged_at IS NULL \
    AND state IN ('succeeded', 'failed', 'canceled') ORDER BY expires_at LIMIT $2";
/// A finished job's blobs are gone.
pub(super) const MARK_PURGED: &str =
    "UPDATE jobs SET purged_at = $1, updated_at = $1 WHERE id = $2 AND state IN ('succeeded', 'failed', 'canceled')";
