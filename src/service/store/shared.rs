//! The [`JobStore`](super::JobStore) methods that the SQLite and PostgreSQL stores share word
//! for word, written once. They differ only in how a submission's transaction begins
//! (`begin_submission`), in how a claim picks its row (`CLAIM`) and in their pools; the
//! statements themselves live in [`super::queries`].
//!
//! A macro rather than a function generic over `sqlx::Database`: the bodies are the same text
//! for both drivers, and sqlx's generic executor bounds (one `Encode + Type` bound per bound
//! value's type, `FromRow` over the driver's row) would outweigh the code they replace.
//! Names in the bodies (`queries`, `COLUMNS`, `INSERT_JOB`, `CLAIM`, `sql`, the store's
//! `begin_submission`) resolve in the module that invokes the macro.

/// `impl JobStore for $store`: `$kind` is its `kind()`, `$reader` and `$writer` name the pools
/// (fields of `$store`) that reads and writes go through.
macro_rules! impl_job_store {
    ($store:ty, kind: $kind:literal, reader: $reader:ident, writer: $writer:ident) => {
        impl JobStore for $store {
            fn kind(&self) -> &'static str {
                $kind
            }

            fn ping(&self) -> BoxFuture<'_, StoreResult<()>> {
                Box::pin(async move {
                    sqlx::query("SELECT 1").execute(&self.$reader).await?;
                    Ok(())
                })
            }

            fn insert(&self, j: NewJob, max_queued: i64) -> BoxFuture<'_, StoreResult<Insert>> {
                Box::pin(async move {
                    let mut tx = self.begin_submission(&j.owner).await?;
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
                        .fetch_one(&self.$reader)
                        .await?
                        .try_get("n")?;
                    Ok(n > 0)
                })
            }

            fn get<'a>(&'a self, id: &'a str) -> BoxFuture<'a, StoreResult<Option<JobRow>>> {
                Box::pin(async move {
                    let q = sql(format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"));
                    Ok(sqlx::query_as::<_, JobRow>(q).bind(id).fetch_optional(&self.$reader).await?)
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
                        .fetch_all(&self.$reader)
                        .await?)
                })
            }

            fn count_queued(&self) -> BoxFuture<'_, StoreResult<i64>> {
                Box::pin(async move {
                    let r = sqlx::query(queries::COUNT_QUEUED).fetch_one(&self.$reader).await?;
                    Ok(r.try_get::<i64, _>("n")?)
                })
            }

            fn count_by_state(&self) -> BoxFuture<'_, StoreResult<Vec<(String, i64)>>> {
                Box::pin(async move {
                    let rows = sqlx::query(queries::COUNT_BY_STATE).fetch_all(&self.$reader).await?;
                    rows.iter()
                        .map(|r| Ok((r.try_get::<String, _>("state")?, r.try_get::<i64, _>("n")?)))
                        .collect()
                })
            }

            fn claim<'a>(&'a self, now: i64, owner: &'a str, lease_ms: i64) -> BoxFuture<'a, StoreResult<Option<Claimed>>> {
                Box::pin(async move {
                    let row = sqlx::query(CLAIM)
                    .bind(now)
                    .bind(owner)
                    .bind(lease_ms)
                    .fetch_optional(&self.$writer)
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
                        .fetch_optional(&self.$writer)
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
                        .execute(&self.$writer)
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
                                .execute(&self.$writer)
                                .await?
                        }
                        Finish::Failed { error } => {
                            sqlx::query(queries::FINISH_FAILED)
                                .bind(now)
                                .bind(id)
                                .bind(attempt)
                                .bind(ttl_ms)
                                .bind(error)
                                .execute(&self.$writer)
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
                                .execute(&self.$writer)
                                .await?
                        }
                        Finish::Canceled => {
                            sqlx::query(queries::FINISH_CANCELED)
                                .bind(now)
                                .bind(id)
                                .bind(attempt)
                                .bind(ttl_ms)
                                .execute(&self.$writer)
                                .await?
                        }
                        Finish::Release => {
                            sqlx::query(queries::FINISH_RELEASE)
                                .bind(now)
                                .bind(id)
                                .bind(attempt)
                                .execute(&self.$writer)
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
                        .fetch_optional(&self.$writer)
                        .await?;
                    let state: Option<String> = row.map(|r| r.try_get("state")).transpose()?;
                    let q = sql(format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"));
                    let job = sqlx::query_as::<_, JobRow>(q).bind(id).fetch_optional(&self.$writer).await?;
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
                        .fetch_all(&self.$writer)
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
                    let rows = sqlx::query(queries::EXPIRED).bind(now).bind(limit).fetch_all(&self.$reader).await?;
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
                    sqlx::query(queries::MARK_PURGED).bind(now).bind(id).execute(&self.$writer).await?;
                    Ok(())
                })
            }
        }
    };
}

pub(super) use impl_job_store;
