//! The embedded SQLite job store (the default).
//!
//! WAL journal, a busy timeout, `synchronous=FULL` (a `202` promises the job is stored), the
//! database file created if missing. Writes go through a pool of exactly one connection, so
//! SQLite's single writer never sees two write transactions racing (and a claim needs no
//! `FOR UPDATE SKIP LOCKED`, which SQLite lacks); reads use a separate read-only pool.
//! The SQL is written to be valid on PostgreSQL too (`$n` placeholders, integer times,
//! `RETURNING`), so the two stores share their statements (`queries`) and their method
//! bodies (`shared`).

use std::str::FromStr;
use std::time::Duration;

use futures::future::BoxFuture;
use sqlx::Row;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous};

use super::queries::{self, COLUMNS, INSERT_JOB, sql};
use super::shared::impl_job_store;
use super::*;

/// Migrations for SQLite, embedded at compile time and applied at start.
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/sqlite");

pub struct SqliteStore {
    writer: SqlitePool,
    reader: SqlitePool,
}

impl SqliteStore {
    pub async fn open(url: &str) -> StoreResult<SqliteStore> {
        let base = SqliteConnectOptions::from_str(url)?
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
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

    /// A submission's transaction. `BEGIN IMMEDIATE` takes the write lock at once: with one
    /// writer connection it is serialized with every other write.
    async fn begin_submission(&self, _owner: &str) -> StoreResult<sqlx::Transaction<'_, sqlx::Sqlite>> {
        Ok(self.writer.begin_with("BEGIN IMMEDIATE").await?)
    }
}

/// Claims the oldest ready job. The single writer connection serializes claims, so the
/// subquery needs no row lock (SQLite has no `FOR UPDATE SKIP LOCKED`).
const CLAIM: &str = "UPDATE jobs SET state = 'running', attempt = attempt + 1, lease_owner = $2, \
     lease_expires_at = $1 + $3, started_at = COALESCE(started_at, $1), updated_at = $1, \
     stage = NULL, progress = 0 \
     WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND run_at <= $1 ORDER BY run_at, id LIMIT 1) \
       AND state = 'queued' \
     RETURNING id, attempt, max_attempts, params, input_key, input_format, input_summary";

impl_job_store!(SqliteStore, kind: "sqlite", reader: reader, writer: writer);
