//! The PostgreSQL job store, for several replicas sharing one queue.
//!
//! The same table and the same statements as the SQLite store (integer millisecond times,
//! text ids and JSON), with the differences a shared database needs:
//!
//! - **claim** picks the oldest ready job with `FOR UPDATE SKIP LOCKED` inside the `UPDATE`,
//!   so concurrent workers of any replica never claim the same row and never wait on each
//!   other; the outer `AND state = 'queued'` re-checks the row after the lock;
//! - **leases** are renewed by the worker's heartbeat; the reaper of *any* replica re-queues a
//!   job whose lease expired (its process died), counting the attempt;
//! - every worker write is **fenced** by `attempt` (`WHERE id = $ AND attempt = $ AND state =
//!   'running'`): a worker that lost its lease cannot overwrite the outcome of the attempt that
//!   took over, and results are stored under per-attempt keys, so its late file cannot
//!   clobber the winner's either;
//! - **submissions** of one owner are serialized by a transaction-scoped advisory lock, so the
//!   idempotency-key lookup and the per-key active-job limit hold across replicas;
//! - migrations (`migrations/postgres`) run at start under sqlx's advisory lock, so replicas
//!   starting together apply them once.
//!
//! A schema other than `public` can be chosen in the URL with
//! `?options[search_path]=NAME` (the tests give each test its own schema this way).

use std::time::Duration;

use futures::future::BoxFuture;
use sqlx::Row;
use sqlx::postgres::{PgPool, PgPoolOptions};

use super::queries::{self, COLUMNS, INSERT_JOB};
use super::*;

/// Migrations for PostgreSQL, embedded at compile time and applied at start.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/postgres");

pub struct PgStore {
    pool: PgPool,
}

impl PgStore {
    pub async fn open(url: &str) -> StoreResult<PgStore> {
        let pool = PgPoolOptions::new()
            .max_connections(16)
            .min_connections(1)
            .acquire_timeout(Duration::from_secs(30))
            .connect(url)
            .await?;
        MIGRATOR.run(&pool).await?;
        Ok(PgStore { pool })
    }
}

fn sql(s: String) -> sqlx::AssertSqlSafe<String> {
    sqlx::AssertSqlSafe(s)
}

impl JobStore for PgStore {
    fn kind(&self) -> &'static str {
        "postgres"
    }

    fn ping(&self) -> BoxFuture<'_, StoreResult<()>> {
        Box::pin(async move {
            sqlx::query("SELECT 1").execute(&self.pool).await?;
            Ok(())
        })
    }

    fn insert(&self, j: NewJob, max_queued: i64) -> BoxFuture<'_, StoreResult<Insert>> {
        Box::pin(async move {
            let mut tx = self.pool.begin().await?;
            // Serializes this owner's submissions across replicas (idempotency key and
            // active-job checks); released at commit or rollback.
            sqlx::query("SELECT pg_advisory_xact_lock(hashtextextended($1, 0))")
                .bind(&j.owner)
                .execute(&mut *tx)
                .await?;
            if let Some(key) = &j.idempotency_key {
                let q = sql(format!("SELECT {COLUMNS} FROM jobs WHERE owner = $1 AND idempotency_key = $2"));
                if let Some(row) = sqlx::query_as::<_, JobRow>(q)
                    .bind(&j.owner)
                    .bind(key)
                    .fetch_optional(&mut *tx)
                    .await?
                {
                    tx.commit().await?;
                    return Ok(Insert::Existing(Box::new(row)));
                }
            }
            let queued: i64 = sqlx::query(queries::COUNT_QUEUED).fetch_one(&mut *tx).await?.try_get("n")?;
            if queued >= max_queued {
                return Ok(Insert::QueueFull);
            }
            if j.max_active > 0 {
                let active: i64 = sqlx::query(queries::COUNT_ACTIVE_OF_OWNER)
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

    fn has_idempotency_key<'a>(&'a self, owner: &'a str, key: &'a str) -> BoxFuture<'a, StoreResult<bool>> {
        Box::pin(async move {
            let n: i64 = sqlx::query(queries::HAS_IDEMPOTENCY_KEY)
                .bind(owner)
                .bind(key)
                .fetch_one(&self.pool)
                .await?
                .try_get("n")?;
            Ok(n > 0)
        })
    }

    fn get<'a>(&'a self, id: &'a str) -> BoxFuture<'a, StoreResult<Option<JobRow>>> {
        Box::pin(async move {
            let q = sql(format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"));
            Ok(sqlx::query_as::<_, JobRow>(q).bind(id).fetch_optional(&self.pool).await?)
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
                .fetch_all(&self.pool)
                .await?)
        })
    }

    fn count_queued(&self) -> BoxFuture<'_, StoreResult<i64>> {
        Box::pin(async move {
            let r = sqlx::query(queries::COUNT_QUEUED).fetch_one(&self.pool).await?;
            Ok(r.try_get::<i64, _>("n")?)
        })
    }

    fn count_by_state(&self) -> BoxFuture<'_, StoreResult<Vec<(String, i64)>>> {
        Box::pin(async move {
            let rows = sqlx::query(queries::COUNT_BY_STATE).fetch_all(&self.pool).await?;
            rows.iter()
                .map(|r| Ok((r.try_get::<String, _>("state")?, r.try_get::<i64, _>("n")?)))
                .collect()
        })
    }

    fn claim<'a>(&'a self, now: i64, owner: &'a str, lease_ms: i64) -> BoxFuture<'a, StoreResult<Option<Claimed>>> {
        Box::pin(async move {
            let row = sqlx::query(
                "UPDATE jobs SET state = 'running', attempt = attempt + 1, lease_owner = $2, \
                 lease_expires_at = $1 + $3, started_at = COALESCE(started_at, $1), updated_at = $1, \
                 stage = NULL, progress = 0 \
                 WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND run_at <= $1 ORDER BY run_at, id LIMIT 1 \
                             FOR UPDATE SKIP LOCKED) \
                   AND state = 'queued' \
                 RETURNING id, attempt, max_attempts, params, input_key, input_format, input_summary",
            )
            .bind(now)
            .bind(owner)
            .bind(lease_ms)
            .fetch_optional(&self.pool)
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
            let row = sqlx::query(queries::HEARTBEAT)
                .bind(now)
                .bind(id)
                .bind(attempt)
                .bind(lease_ms)
                .bind(stage)
                .bind(progress.clamp(0.0, 1.0))
                .fetch_optional(&self.pool)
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
            sqlx::query(queries::SET_INPUT_SUMMARY)
                .bind(id)
                .bind(attempt)
                .bind(summary)
                .execute(&self.pool)
                .await?;
            Ok(())
        })
    }

    fn finish<'a>(&'a self, id: &'a str, attempt: i64, now: i64, ttl_ms: i64, how: Finish) -> BoxFuture<'a, StoreResult<bool>> {
        Box::pin(async move {
            let r = match how {
                Finish::Succeeded {
                    result_key,
                    result_format,
                    result_bytes,
                    report,
                    stage_seconds,
                } => {
                    sqlx::query(queries::FINISH_SUCCEEDED)
                        .bind(now)
                        .bind(id)
                        .bind(attempt)
                        .bind(ttl_ms)
                        .bind(result_key)
                        .bind(result_format)
                        .bind(result_bytes)
                        .bind(report)
                        .bind(stage_seconds)
                        .execute(&self.pool)
                        .await?
                }
                Finish::Failed { error } => {
                    sqlx::query(queries::FINISH_FAILED)
                        .bind(now)
                        .bind(id)
                        .bind(attempt)
                        .bind(ttl_ms)
                        .bind(error)
                        .execute(&self.pool)
                        .await?
                }
                Finish::Retry { error, run_at } => {
                    sqlx::query(queries::FINISH_RETRY)
                        .bind(now)
                        .bind(id)
                        .bind(attempt)
                        .bind(ttl_ms)
                        .bind(error)
                        .bind(run_at)
                        .execute(&self.pool)
                        .await?
                }
                Finish::Canceled => {
                    sqlx::query(queries::FINISH_CANCELED)
                        .bind(now)
                        .bind(id)
                        .bind(attempt)
                        .bind(ttl_ms)
                        .execute(&self.pool)
                        .await?
                }
                Finish::Release => {
                    sqlx::query(queries::FINISH_RELEASE)
                        .bind(now)
                        .bind(id)
                        .bind(attempt)
                        .execute(&self.pool)
                        .await?
                }
            };
            Ok(r.rows_affected() == 1)
        })
    }

    fn request_cancel<'a>(&'a self, id: &'a str, now: i64, ttl_ms: i64) -> BoxFuture<'a, StoreResult<Cancel>> {
        Box::pin(async move {
            let row = sqlx::query(queries::REQUEST_CANCEL)
                .bind(now)
                .bind(id)
                .bind(ttl_ms)
                .fetch_optional(&self.pool)
                .await?;
            let state: Option<String> = row.map(|r| r.try_get("state")).transpose()?;
            let q = sql(format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"));
            let job = sqlx::query_as::<_, JobRow>(q).bind(id).fetch_optional(&self.pool).await?;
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
            let rows = sqlx::query(queries::REAP)
                .bind(now)
                .bind(ttl_ms)
                .bind(error)
                .fetch_all(&self.pool)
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
            let rows = sqlx::query(queries::EXPIRED).bind(now).bind(limit).fetch_all(&self.pool).await?;
            rows.iter()
                .map(|r| {
                    Ok(Swept {
                        id: r.try_get("id")?,
                        state: r.try_get("state")?,
                    })
                })
                .collect()
        })
    }

    fn mark_purged<'a>(&'a self, id: &'a str, now: i64) -> BoxFuture<'a, StoreResult<()>> {
        Box::pin(async move {
            sqlx::query(queries::MARK_PURGED).bind(now).bind(id).execute(&self.pool).await?;
            Ok(())
        })
    }
}
