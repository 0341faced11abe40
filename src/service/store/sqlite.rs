//! The embedded SQLite job store (the default).
//!
//! WAL journal, a busy timeout, `synchronous=FULL` (a `202` promises the job is stored), the
//! database file created if missing. Writes go through a pool of exactly one connection, so
//! SQLite's single writer never sees two write transactions racing (and a claim needs no
//! `FOR UPDATE SKIP LOCKED`, which SQLite lacks); reads use a separate read-only pool.
//! The SQL is written to be valid on PostgreSQL too (`$n` placeholders, integer times,
//! `RETURNING`), so the PostgreSQL store can reuse most of it.

use std::str::FromStr;
use std::time::Duration;

use futures::future::BoxFuture;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous};
use sqlx::Row;

use super::*;

/// Migrations for SQLite, embedded at compile time and applied at start.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/sqlite");

pub(crate) const COLUMNS: &str = "id, state, stage, progress, attempt, max_attempts, run_at, lease_owner, lease_expires_at, \
    cancel_requested_at, params, input_key, input_name, input_format, input_bytes, input_summary, report, \
    stage_seconds, result_key, result_format, result_bytes, error, created_at, updated_at, started_at, \
    finished_at, expires_at, purged_at, owner, idempotency_key, request_fingerprint";

pub struct SqliteStore {
    writer: SqlitePool,
    reader: SqlitePool,
}

impl SqliteStore {
    pub async fn open(url: &str) -> StoreResult<SqliteStore> {
        let base = SqliteConnectOptions::from_str(url)?.busy_timeout(Duration::from_secs(10)).foreign_keys(true);
        let write_opts = base
            .clone()
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full);
        let writer = SqlitePoolOptions::new()
            .max_connections(1)
            .min_connections(1)
            .acquire_timeout(Duration::from_secs(30))
            .connect_with(write_opts)
            .await?;
        MIGRATOR.run(&writer).await?;
        let reader = SqlitePoolOptions::new()
            .max_connections(4)
            .acquire_timeout(Duration::from_secs(30))
            .connect_with(base.read_only(true))
            .await?;
        Ok(SqliteStore { writer, reader })
    }
}

/// The insert of a new queued job (shared with the PostgreSQL store).
pub(crate) const INSERT_JOB: &str = "INSERT INTO jobs (id, state, progress, attempt, max_attempts, run_at, params, \
    input_key, input_name, input_format, input_bytes, input_summary, created_at, updated_at, owner, idempotency_key, \
    request_fingerprint) VALUES ($1, 'queued', 0, 0, $2, $3, $4, $5, $6, $7, $8, $9, $3, $3, $10, $11, $12)";

fn sql(s: String) -> sqlx::AssertSqlSafe<String> {
    sqlx::AssertSqlSafe(s)
}

impl JobStore for SqliteStore {
    fn kind(&self) -> &'static str {
        "sqlite"
    }

    fn ping(&self) -> BoxFuture<'_, StoreResult<()>> {
        Box::pin(async move {
            sqlx::query("SELECT 1").execute(&self.reader).await?;
            Ok(())
        })
    }

    fn insert(&self, j: NewJob, max_queued: i64) -> BoxFuture<'_, StoreResult<Insert>> {
        Box::pin(async move {
            // One writer connection: this transaction is serialized with every other write.
            let mut tx = self.writer.begin_with("BEGIN IMMEDIATE").await?;
            if let Some(key) = &j.idempotency_key {
                let q = sql(format!("SELECT {COLUMNS} FROM jobs WHERE owner = $1 AND idempotency_key = $2"));
                if let Some(row) = sqlx::query_as::<_, JobRow>(q).bind(&j.owner).bind(key).fetch_optional(&mut *tx).await? {
                    tx.commit().await?;
                    return Ok(Insert::Existing(Box::new(row)));
                }
            }
            let queued: i64 = sqlx::query("SELECT COUNT(*) AS n FROM jobs WHERE state = 'queued'")
                .fetch_one(&mut *tx)
                .await?
                .try_get("n")?;
            if queued >= max_queued {
                return Ok(Insert::QueueFull);
            }
            if j.max_active > 0 {
                let active: i64 =
                    sqlx::query("SELECT COUNT(*) AS n FROM jobs WHERE owner = $1 AND state IN ('queued', 'running')")
                        .bind(&j.owner)
                        .fetch_one(&mut *tx)
                        .await?
                        .try_get("n")?;
                if active >= j.max_active {
                    return Ok(Insert::TooManyActive);
                }
            }
            sqlx::query(INSERT_JOB)
                .bind(&j.id)
                .bind(j.max_attempts)
                .bind(j.now)
                .bind(&j.params)
                .bind(&j.input_key)
                .bind(&j.input_name)
                .bind(&j.input_format)
                .bind(j.input_bytes)
                .bind(&j.input_summary)
                .bind(&j.owner)
                .bind(&j.idempotency_key)
                .bind(&j.request_fingerprint)
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
            Ok(Insert::Inserted)
        })
    }

    fn get<'a>(&'a self, id: &'a str) -> BoxFuture<'a, StoreResult<Option<JobRow>>> {
        Box::pin(async move {
            let q = sql(format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"));
            Ok(sqlx::query_as::<_, JobRow>(q).bind(id).fetch_optional(&self.reader).await?)
        })
    }

    fn list<'a>(
        &'a self,
        owner: Option<&'a str>,
        state: Option<&'a str>,
        before: Option<&'a str>,
        limit: i64,
    ) -> BoxFuture<'a, StoreResult<Vec<JobRow>>> {
        Box::pin(async move {
            let q = sql(format!(
                "SELECT {COLUMNS} FROM jobs WHERE ($1 IS NULL OR state = $1) AND ($2 IS NULL OR id < $2) \
                 AND ($4 IS NULL OR owner = $4) ORDER BY id DESC LIMIT $3"
            ));
            Ok(sqlx::query_as::<_, JobRow>(q)
                .bind(state)
                .bind(before)
                .bind(limit)
                .bind(owner)
                .fetch_all(&self.reader)
                .await?)
        })
    }

    fn count_queued(&self) -> BoxFuture<'_, StoreResult<i64>> {
        Box::pin(async move {
            let r = sqlx::query("SELECT COUNT(*) AS n FROM jobs WHERE state = 'queued'").fetch_one(&self.reader).await?;
            Ok(r.try_get::<i64, _>("n")?)
        })
    }

    fn count_by_state(&self) -> BoxFuture<'_, StoreResult<Vec<(String, i64)>>> {
        Box::pin(async move {
            let rows = sqlx::query("SELECT state, COUNT(*) AS n FROM jobs GROUP BY state").fetch_all(&self.reader).await?;
            rows.iter().map(|r| Ok((r.try_get::<String, _>("state")?, r.try_get::<i64, _>("n")?))).collect()
        })
    }

    fn claim<'a>(&'a self, now: i64, owner: &'a str, lease_ms: i64) -> BoxFuture<'a, StoreResult<Option<Claimed>>> {
        Box::pin(async move {
            let row = sqlx::query(
                "UPDATE jobs SET state = 'running', attempt = attempt + 1, lease_owner = $2, \
                 lease_expires_at = $1 + $3, started_at = COALESCE(started_at, $1), updated_at = $1, \
                 stage = NULL, progress = 0 \
                 WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND run_at <= $1 ORDER BY run_at, id LIMIT 1) \
                   AND state = 'queued' \
                 RETURNING id, attempt, max_attempts, params, input_key, input_format, input_summary",
            )
            .bind(now)
            .bind(owner)
            .bind(lease_ms)
            .fetch_optional(&self.writer)
            .await?;
            let Some(r) = row else { return Ok(None) };
            Ok(Some(Claimed {
                id: r.try_get("id")?,
                attempt: r.try_get("attempt")?,
                max_attempts: r.try_get("max_attempts")?,
                params: r.try_get("params")?,
                input_key: r.try_get("input_key")?,
                input_format: r.try_get("input_format")?,
                has_summary: r.try_get::<Option<String>, _>("input_summary")?.is_some(),
            }))
        })
    }

    fn heartbeat<'a>(
        &'a self,
        id: &'a str,
        attempt: i64,
        now: i64,
        lease_ms: i64,
        stage: Option<&'a str>,
        progress: f64,
    ) -> BoxFuture<'a, StoreResult<Heartbeat>> {
        Box::pin(async move {
            let row = sqlx::query(
                "UPDATE jobs SET lease_expires_at = $1 + $4, stage = COALESCE($5, stage), progress = $6, updated_at = $1 \
                 WHERE id = $2 AND attempt = $3 AND state = 'running' RETURNING cancel_requested_at",
            )
            .bind(now)
            .bind(id)
            .bind(attempt)
            .bind(lease_ms)
            .bind(stage)
            .bind(progress.clamp(0.0, 1.0))
            .fetch_optional(&self.writer)
            .await?;
            Ok(match row {
                None => Heartbeat::Lost,
                Some(r) if r.try_get::<Option<i64>, _>("cancel_requested_at")?.is_some() => Heartbeat::CancelRequested,
                Some(_) => Heartbeat::Continue,
            })
        })
    }

    fn set_input_summary<'a>(&'a self, id: &'a str, attempt: i64, summary: &'a str) -> BoxFuture<'a, StoreResult<()>> {
        Box::pin(async move {
            sqlx::query("UPDATE jobs SET input_summary = $3 WHERE id = $1 AND attempt = $2 AND state = 'running'")
                .bind(id)
                .bind(attempt)
                .bind(summary)
                .execute(&self.writer)
                .await?;
            Ok(())
        })
    }

    fn finish<'a>(
        &'a self,
        id: &'a str,
        attempt: i64,
        now: i64,
        ttl_ms: i64,
        how: Finish,
    ) -> BoxFuture<'a, StoreResult<bool>> {
        Box::pin(async move {
            let r = match how {
                Finish::Succeeded { result_key, result_format, result_bytes, report, stage_seconds } => {
                    sqlx::query(
                        "UPDATE jobs SET state = 'succeeded', result_key = $5, result_format = $6, result_bytes = $7, \
                         report = $8, stage_seconds = $9, progress = 1.0, stage = NULL, lease_owner = NULL, \
                         lease_expires_at = NULL, finished_at = $1, updated_at = $1, expires_at = $1 + $4 \
                         WHERE id = $2 AND attempt = $3 AND state = 'running' AND cancel_requested_at IS NULL",
                    )
                    .bind(now)
                    .bind(id)
                    .bind(attempt)
                    .bind(ttl_ms)
                    .bind(result_key)
                    .bind(result_format)
                    .bind(result_bytes)
                    .bind(report)
                    .bind(stage_seconds)
                    .execute(&self.writer)
                    .await?
                }
                Finish::Failed { error } => {
                    sqlx::query(
                        "UPDATE jobs SET state = 'failed', error = $5, lease_owner = NULL, lease_expires_at = NULL, \
                         finished_at = $1, updated_at = $1, expires_at = $1 + $4 \
                         WHERE id = $2 AND attempt = $3 AND state = 'running'",
                    )
                    .bind(now)
                    .bind(id)
                    .bind(attempt)
                    .bind(ttl_ms)
                    .bind(error)
                    .execute(&self.writer)
                    .await?
                }
                Finish::Retry { error, run_at } => {
                    sqlx::query(
                        "UPDATE jobs SET state = CASE WHEN attempt >= max_attempts THEN 'failed' ELSE 'queued' END, \
                         error = $5, run_at = $6, lease_owner = NULL, lease_expires_at = NULL, updated_at = $1, \
                         stage = NULL, progress = 0, \
                         finished_at = CASE WHEN attempt >= max_attempts THEN $1 ELSE NULL END, \
                         expires_at = CASE WHEN attempt >= max_attempts THEN $1 + $4 ELSE NULL END \
                         WHERE id = $2 AND attempt = $3 AND state = 'running'",
                    )
                    .bind(now)
                    .bind(id)
                    .bind(attempt)
                    .bind(ttl_ms)
                    .bind(error)
                    .bind(run_at)
                    .execute(&self.writer)
                    .await?
                }
                Finish::Canceled => {
                    sqlx::query(
                        "UPDATE jobs SET state = 'canceled', lease_owner = NULL, lease_expires_at = NULL, \
                         finished_at = $1, updated_at = $1, expires_at = $1 + $4 \
                         WHERE id = $2 AND attempt = $3 AND state = 'running'",
                    )
                    .bind(now)
                    .bind(id)
                    .bind(attempt)
                    .bind(ttl_ms)
                    .execute(&self.writer)
                    .await?
                }
                Finish::Release => {
                    sqlx::query(
                        "UPDATE jobs SET state = 'queued', attempt = attempt - 1, lease_owner = NULL, \
                         lease_expires_at = NULL, run_at = $1, updated_at = $1, stage = NULL, progress = 0 \
                         WHERE id = $2 AND attempt = $3 AND state = 'running' AND cancel_requested_at IS NULL",
                    )
                    .bind(now)
                    .bind(id)
                    .bind(attempt)
                    .execute(&self.writer)
                    .await?
                }
            };
            Ok(r.rows_affected() == 1)
        })
    }

    fn request_cancel<'a>(&'a self, id: &'a str, now: i64, ttl_ms: i64) -> BoxFuture<'a, StoreResult<Cancel>> {
        Box::pin(async move {
            let row = sqlx::query(
                "UPDATE jobs SET \
                   state = CASE WHEN state = 'queued' THEN 'canceled' ELSE state END, \
                   finished_at = CASE WHEN state = 'queued' THEN $1 ELSE finished_at END, \
                   expires_at = CASE WHEN state = 'queued' THEN $1 + $3 ELSE expires_at END, \
                   cancel_requested_at = COALESCE(cancel_requested_at, $1), updated_at = $1 \
                 WHERE id = $2 AND state IN ('queued', 'running') RETURNING state",
            )
            .bind(now)
            .bind(id)
            .bind(ttl_ms)
            .fetch_optional(&self.writer)
            .await?;
            let state: Option<String> = row.map(|r| r.try_get("state")).transpose()?;
            let q = sql(format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"));
            let job = sqlx::query_as::<_, JobRow>(q).bind(id).fetch_optional(&self.writer).await?;
            Ok(match (state.as_deref(), job) {
                (_, None) => Cancel::NotFound,
                (Some("canceled"), Some(j)) => Cancel::Canceled(j),
                (Some(_), Some(j)) => Cancel::Requested(j),
                (None, Some(j)) => Cancel::Finished(j),
            })
        })
    }

    fn reap<'a>(&'a self, now: i64, ttl_ms: i64, error: &'a str) -> BoxFuture<'a, StoreResult<Vec<Swept>>> {
        Box::pin(async move {
            let rows = sqlx::query(
                "UPDATE jobs SET \
                   state = CASE WHEN cancel_requested_at IS NOT NULL THEN 'canceled' \
                                WHEN attempt >= max_attempts THEN 'failed' ELSE 'queued' END, \
                   error = CASE WHEN cancel_requested_at IS NULL AND attempt >= max_attempts THEN $3 ELSE error END, \
                   finished_at = CASE WHEN cancel_requested_at IS NOT NULL OR attempt >= max_attempts THEN $1 ELSE NULL END, \
                   expires_at = CASE WHEN cancel_requested_at IS NOT NULL OR attempt >= max_attempts THEN $1 + $2 ELSE NULL END, \
                   run_at = $1, lease_owner = NULL, lease_expires_at = NULL, updated_at = $1, stage = NULL, progress = 0 \
                 WHERE state = 'running' AND lease_expires_at < $1 \
                 RETURNING id, state",
            )
            .bind(now)
            .bind(ttl_ms)
            .bind(error)
            .fetch_all(&self.writer)
            .await?;
            let mut out = Vec::new();
            for r in rows {
                let state: String = r.try_get("state")?;
                let id: String = r.try_get("id")?;
                tracing::warn!(job = %id, %state, "lease expired");
                if state != "queued" {
                    out.push(Swept { id, state });
                }
            }
            Ok(out)
        })
    }

    fn expired(&self, now: i64, limit: i64) -> BoxFuture<'_, StoreResult<Vec<Swept>>> {
        Box::pin(async move {
            let rows = sqlx::query(
                "SELECT id, state FROM jobs WHERE expires_at < $1 AND purged_at IS NULL \
                 AND state IN ('succeeded', 'failed', 'canceled') ORDER BY expires_at LIMIT $2",
            )
            .bind(now)
            .bind(limit)
            .fetch_all(&self.reader)
            .await?;
            rows.iter().map(|r| Ok(Swept { id: r.try_get("id")?, state: r.try_get("state")? })).collect()
        })
    }

    fn mark_purged<'a>(&'a self, id: &'a str, now: i64) -> BoxFuture<'a, StoreResult<()>> {
        Box::pin(async move {
            sqlx::query(
                "UPDATE jobs SET purged_at = $1, updated_at = $1 WHERE id = $2 AND state IN ('succeeded', 'failed', 'canceled')",
            )
            .bind(now)
            .bind(id)
            .execute(&self.writer)
            .await?;
            Ok(())
        })
    }
}
