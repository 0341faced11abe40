//! The PostgreSQL job store, for several replicas sharing one queue.
//!
//! The same table, statements and method bodies as the SQLite store (integer millisecond
//! times, text ids and JSON; the bodies are written once, in `shared`), with the differences a
//! shared database needs:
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

use super::queries::{self, COLUMNS, INSERT_JOB, sql};
use super::shared::impl_job_store;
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

    /// A submission's transaction, holding a transaction-scoped advisory lock on the owner:
    /// it serializes this owner's submissions across replicas (idempotency key and
    /// active-job checks) and is released at commit or rollback.
    async fn begin_submission(&self, owner: &str) -> StoreResult<sqlx::Transaction<'_, sqlx::Postgres>> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("SELECT pg_advisory_xact_lock(hashtextextended($1, 0))")
            .bind(owner)
            .execute(&mut *tx)
            .await?;
        Ok(tx)
    }
}

/// Claims the oldest ready job. `FOR UPDATE SKIP LOCKED` lets concurrent workers of any
/// replica pass over a row another one is claiming; the outer `state = 'queued'` re-checks it.
const CLAIM: &str = "UPDATE jobs SET state = 'running', attempt = attempt + 1, lease_owner = $2, \
     lease_expires_at = $1 + $3, started_at = COALESCE(started_at, $1), updated_at = $1, \
     stage = NULL, progress = 0 \
     WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND run_at <= $1 ORDER BY run_at, id LIMIT 1 \
                 FOR UPDATE SKIP LOCKED) \
       AND state = 'queued' \
     RETURNING id, attempt, max_attempts, params, input_key, input_format, input_summary";

// One pool serves reads and writes: PostgreSQL needs no single-writer discipline.
impl_job_store!(PgStore, kind: "postgres", reader: pool, writer: pool);
