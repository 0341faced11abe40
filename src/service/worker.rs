//! Workers: a pool that claims jobs from the store, runs the real fill pipeline on the
//! blocking thread pool, renews the job's lease with heartbeats that also carry progress,
//! and records the outcome with writes fenced by the attempt number. A reaper re-queues jobs
//! whose lease expired (their process died) and deletes expired files.
//!
//! **Invariant:** an accepted job always ends `succeeded`, `failed` with a reason, or
//! `canceled`: a crash leaves a lease that expires; a job whose attempts are exhausted fails
//! with `attempts-exhausted`; a graceful shutdown hands running jobs back to the queue.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tokio::sync::Semaphore;
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;
use tracing::{Instrument, info, info_span, warn};

use super::blobs;
use super::meshes;
use super::problem::{Kind, Problem};
use super::store::{Claimed, Finish, Heartbeat};
use super::{AppState, now_ms};
use crate::fill::{Control, FillError, FillParams, Stage, fill_holes_owned};
use crate::mesh::io::{self, Format, MeshIoError, WriteOptions};

/// Progress, stage timing and cancellation shared between the async side and the pipeline.
struct JobControl {
    canceled: AtomicBool,
    delay: Duration,
    inner: Mutex<ControlState>,
}

struct ControlState {
    stage: &'static str,
    stage_started: Instant,
    progress: f64,
    stage_seconds: BTreeMap<&'static str, f64>,
    summary: Option<String>,
}

impl JobControl {
    fn new(delay: Duration) -> JobControl {
        JobControl {
            canceled: AtomicBool::new(false),
            delay,
            inner: Mutex::new(ControlState {
                stage: "load",
                stage_started: Instant::now(),
                progress: 0.0,
                stage_seconds: BTreeMap::new(),
                summary: None,
            }),
        }
    }

    fn cancel(&self) {
        self.canceled.store(true, Ordering::SeqCst);
    }

    /// Enters `stage` (a no-op if it is the current one) and sets the overall progress.
    fn set(&self, stage: &'static str, progress: f64) {
        let changed = {
            let Ok(mut s) = self.inner.lock() else { return };
            s.progress = progress.clamp(0.0, 1.0).max(s.progress);
            if s.stage != stage {
                let now = Instant::now();
                let spent = now.duration_since(s.stage_started).as_secs_f64();
                let prev = s.stage;
                *s.stage_seconds.entry(prev).or_default() += spent;
                s.stage = stage;
                s.stage_started = now;
                true
            } else {
                false
            }
        };
        if changed && !self.delay.is_zero() {
            self.pause();
        }
    }

    /// Testing aid (`MESHMEND_DEBUG_STAGE_DELAY_MS`): sleep, waking early on cancellation.
    fn pause(&self) {
        let until = Instant::now() + self.delay;
        while Instant::now() < until && !self.is_canceled() {
            std::thread::sleep(Duration::from_millis(10).min(until.saturating_duration_since(Instant::now())));
        }
    }

    fn snapshot(&self) -> (&'static str, f64) {
        self.inner.lock().map(|s| (s.stage, s.progress)).unwrap_or(("load", 0.0))
    }

    fn finish_stages(&self) -> BTreeMap<&'static str, f64> {
        let Ok(mut s) = self.inner.lock() else { return BTreeMap::new() };
        let spent = s.stage_started.elapsed().as_secs_f64();
        let cur = s.stage;
        *s.stage_seconds.entry(cur).or_default() += spent;
        s.stage_started = Instant::now();
        s.stage_seconds.clone()
    }
}

impl Control for JobControl {
    fn progress(&self, stage: Stage, fraction: f64) {
        // Loading is the first 5 %, writing the last 5 %.
        self.set(stage.name(), 0.05 + 0.9 * fraction.clamp(0.0, 1.0));
    }

    fn is_canceled(&self) -> bool {
        self.canceled.load(Ordering::Relaxed)
    }
}

/// Why the blocking part of a job stopped without a result.
enum Failure {
    /// A permanent, explained failure (bad mesh, fill error): the job fails.
    Problem(Problem),
    Canceled,
    /// Unexpected trouble worth another attempt.
    Retry(String),
}

struct Done {
    report: serde_json::Value,
    format: Format,
}

fn fill_problem(e: FillError) -> Failure {
    match e {
        FillError::Canceled => Failure::Canceled,
        FillError::Param(p) => Failure::Problem(Problem::new(Kind::InvalidParams, p.to_string()).with_field(p.field.clone())),
        other => Failure::Problem(Problem::new(Kind::FillFailed, other.to_string())),
    }
}

/// The blocking part: read and validate, fill, write the result to `out`.
fn process(
    ctl: &JobControl,
    input: &std::path::Path,
    format: Format,
    params: &FillParams,
    need_summary: bool,
    max_vertices: usize,
    out: &std::path::Path,
) -> Result<Done, Failure> {
    ctl.set("load", 0.0);
    let prepared = meshes::load(input, format, max_vertices).map_err(|p| {
        if p.status >= 500 {
            Failure::Retry(p.detail)
        } else {
            Failure::Problem(p)
        }
    })?;
    if need_summary {
        let s = meshes::summarize(&prepared, format).to_string();
        if let Ok(mut st) = ctl.inner.lock() {
            st.summary = Some(s);
        }
    }
    if ctl.is_canceled() {
        return Err(Failure::Canceled);
    }
    ctl.set("load", 0.05);
    let outcome = fill_holes_owned(prepared, params, ctl).map_err(fill_problem)?;
    if ctl.is_canceled() {
        return Err(Failure::Canceled);
    }
    ctl.set("write", 0.95);
    let out_format = params.output.format.unwrap_or(format);
    io::write_path(
        &outcome.mesh,
        out,
        out_format,
        &WriteOptions {
            binary: params.output.binary,
        },
    )
    .map_err(|e| match e {
        MeshIoError::Io(e) => Failure::Retry(format!("writing the result: {e}")),
        other => Failure::Problem(Problem::new(
            Kind::FillFailed,
            format!("the result cannot be written as {}: {other}", meshes::format_name(out_format)),
        )),
    })?;
    ctl.set("write", 1.0);
    let report = serde_json::to_value(&outcome.report).unwrap_or(serde_json::Value::Null);
    Ok(Done {
        report,
        format: out_format,
    })
}

fn backoff_ms(attempt: i64) -> i64 {
    (1000i64 << (attempt.clamp(1, 7) - 1)).min(60_000)
}

/// Runs one claimed job to the end of its attempt.
async fn run_job(st: AppState, job: Claimed, abort: CancellationToken) {
    let t0 = Instant::now();
    let ttl = st.cfg.result_ttl.as_millis() as i64;
    let ctl = Arc::new(JobControl::new(st.cfg.debug_stage_delay));
    let id = job.id.clone();
    let attempt = job.attempt;
    info!("claimed");

    let fail_now = |p: Problem| Finish::Failed { error: p.to_json() };
    let params = match FillParams::from_json(&job.params) {
        Ok(p) => p,
        Err(e) => {
            let how = fail_now(Problem::new(Kind::InvalidParams, e.to_string()).with_field(e.field));
            end(&st, &id, attempt, ttl, how, "failed", t0).await;
            return;
        }
    };
    let Some(format) = meshes::parse_format(&job.input_format) else {
        let how = fail_now(Problem::new(
            Kind::UnsupportedFormat,
            format!("unknown input format `{}`", job.input_format),
        ));
        end(&st, &id, attempt, ttl, how, "failed", t0).await;
        return;
    };
    // With an object store this downloads the upload: keep the lease alive meanwhile.
    let input = match with_heartbeat(&st, &id, attempt, "load", st.blobs.local_path(&job.input_key)).await {
        Ok(p) => p,
        Err(blobs::BlobError::NotFound(_)) => {
            let how = fail_now(Problem::new(Kind::Internal, "the uploaded mesh is missing from storage"));
            end(&st, &id, attempt, ttl, how, "failed", t0).await;
            return;
        }
        Err(e) => {
            retry(&st, &id, attempt, ttl, Problem::from(e), now_ms(), t0).await;
            return;
        }
    };
    let out = st.blobs.scratch_path(&format!("result-{id}"));
    let handle = {
        let ctl = ctl.clone();
        let out = out.clone();
        let max_vertices = st.cfg.max_vertices;
        let need_summary = !job.has_summary;
        // `input` (a temporary download with an object store) lives until the pipeline ends.
        tokio::task::spawn_blocking(move || process(&ctl, input.path(), format, &params, need_summary, max_vertices, &out))
    };
    tokio::pin!(handle);

    let lease = st.cfg.lease_ms();
    let mut tick = tokio::time::interval(st.cfg.heartbeat().min(Duration::from_secs(1)));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut user_cancel = false;
    let mut lost = false;
    let mut shutting_down = false;
    let joined = loop {
        tokio::select! {
            r = &mut handle => break r,
            _ = tick.tick() => {
                let summary = ctl.inner.lock().ok().and_then(|mut s| s.summary.take());
                if let Some(s) = summary
                    && let Err(e) = st.store.set_input_summary(&id, attempt, &s).await
                {
                    warn!(error = %e, "could not store the input summary");
                }
                let (stage, progress) = ctl.snapshot();
                match st.store.heartbeat(&id, attempt, now_ms(), lease, Some(stage), progress).await {
                    Ok(Heartbeat::Continue) => {}
                    Ok(Heartbeat::CancelRequested) => {
                        if !user_cancel { info!("cancel requested"); }
                        user_cancel = true;
                        ctl.cancel();
                    }
                    Ok(Heartbeat::Lost) => {
                        if !lost { warn!("lease lost; stopping"); }
                        lost = true;
                        ctl.cancel();
                    }
                    Err(e) => warn!(error = %e, "heartbeat failed"),
                }
            }
            _ = abort.cancelled(), if !shutting_down => {
                info!("shutdown grace period over; stopping the job to hand it back");
                shutting_down = true;
                ctl.cancel();
            }
        }
    };
    let stages = ctl.finish_stages();
    for (s, secs) in &stages {
        st.metrics.stage(s, *secs);
    }
    let summary = ctl.inner.lock().ok().and_then(|mut s| s.summary.take());
    if let Some(s) = summary {
        let _ = st.store.set_input_summary(&id, attempt, &s).await;
    }
    let now = now_ms();
    if lost {
        let _ = tokio::fs::remove_file(&out).await;
        st.metrics.job_finished("lost", t0.elapsed().as_secs_f64());
        return;
    }
    match joined {
        Ok(Ok(done)) => {
            let ext = meshes::format_name(done.format);
            let key = blobs::result_key(&id, attempt, ext);
            let bytes = match with_heartbeat(&st, &id, attempt, "write", st.blobs.put_file(&key, &out)).await {
                Ok(b) => b,
                Err(e) => {
                    let _ = tokio::fs::remove_file(&out).await;
                    retry(&st, &id, attempt, ttl, Problem::from(e), now, t0).await;
                    return;
                }
            };
            let stage_json = serde_json::to_string(&stages).unwrap_or_else(|_| "{}".into());
            let how = Finish::Succeeded {
                result_key: key.clone(),
                result_format: ext.to_string(),
                result_bytes: bytes as i64,
                report: done.report.to_string(),
                stage_seconds: stage_json,
            };
            // A database error here would leave the job running until its lease expired, and
            // on the last attempt the reaper would then fail it and delete the finished result:
            // a transient error gets three more tries within the lease.
            let mut recorded = st.store.finish(&id, attempt, now, ttl, how.clone()).await;
            for delay_ms in [250, 1_000, 4_000] {
                let Err(e) = &recorded else { break };
                warn!(error = %e, "could not record success; trying again");
                tokio::time::sleep(Duration::from_millis(delay_ms)).await;
                recorded = st.store.finish(&id, attempt, now, ttl, how.clone()).await;
            }
            match recorded {
                Ok(true) => {
                    info!(seconds = t0.elapsed().as_secs_f64(), "succeeded");
                    st.metrics.job_finished("succeeded", t0.elapsed().as_secs_f64());
                    // The upload is no longer needed once the result is stored.
                    let _ = st.blobs.delete_prefix(&job.input_key).await;
                }
                Ok(false) => {
                    // Canceled meanwhile (the success write is refused once a cancel is
                    // requested), or the lease was lost.
                    if end_quiet(&st, &id, attempt, ttl, Finish::Canceled).await {
                        info!("canceled");
                        st.metrics.job_finished("canceled", t0.elapsed().as_secs_f64());
                        if st.blobs.delete_prefix(&blobs::job_prefix(&id)).await.is_ok() {
                            let _ = st.store.mark_purged(&id, now_ms()).await;
                        }
                    } else {
                        let _ = st.blobs.delete_prefix(&key).await;
                        st.metrics.job_finished("lost", t0.elapsed().as_secs_f64());
                    }
                }
                Err(e) => {
                    // The lease will expire and the job will run again.
                    warn!(error = %e, "could not record success");
                }
            }
        }
        Ok(Err(failure)) => {
            let _ = tokio::fs::remove_file(&out).await;
            match failure {
                Failure::Canceled if user_cancel || !shutting_down => {
                    end(&st, &id, attempt, ttl, Finish::Canceled, "canceled", t0).await;
                }
                Failure::Canceled => {
                    // Shutdown: hand it back (refused if a cancel was requested meanwhile).
                    if end_quiet(&st, &id, attempt, ttl, Finish::Release).await {
                        info!("handed back to the queue");
                        st.metrics.job_finished("released", t0.elapsed().as_secs_f64());
                    } else {
                        end(&st, &id, attempt, ttl, Finish::Canceled, "canceled", t0).await;
                    }
                }
                Failure::Problem(p) => {
                    info!(code = %p.code, detail = %p.detail, "failed");
                    end(&st, &id, attempt, ttl, Finish::Failed { error: p.to_json() }, "failed", t0).await;
                }
                Failure::Retry(msg) => {
                    warn!(%msg, "attempt failed; will retry");
                    retry(&st, &id, attempt, ttl, Problem::internal(msg), now, t0).await;
                }
            }
        }
        Err(join) => {
            let _ = tokio::fs::remove_file(&out).await;
            let msg = if join.is_panic() {
                let p = join.into_panic();
                let text = p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".into());
                format!("the pipeline panicked: {text}")
            } else {
                "the pipeline task was cancelled".into()
            };
            warn!(%msg, "attempt failed; will retry");
            retry(&st, &id, attempt, ttl, Problem::internal(msg), now, t0).await;
        }
    }
}

/// Runs `fut` (a blob transfer, which may take a while for a big mesh on an object store)
/// while renewing the job's lease. A lost lease is not acted on here: the fenced write that
/// follows the transfer finds out.
async fn with_heartbeat<T>(st: &AppState, id: &str, attempt: i64, stage: &'static str, fut: impl std::future::Future<Output = T>) -> T {
    tokio::pin!(fut);
    let mut tick = tokio::time::interval(st.cfg.heartbeat());
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tick.tick().await;
    loop {
        tokio::select! {
            r = &mut fut => return r,
            _ = tick.tick() => {
                let progress = if stage == "write" { 0.95 } else { 0.0 };
                if let Err(e) = st.store.heartbeat(id, attempt, now_ms(), st.cfg.lease_ms(), Some(stage), progress).await {
                    warn!(error = %e, "heartbeat failed");
                }
            }
        }
    }
}

async fn end_quiet(st: &AppState, id: &str, attempt: i64, ttl: i64, how: Finish) -> bool {
    match st.store.finish(id, attempt, now_ms(), ttl, how).await {
        Ok(b) => b,
        Err(e) => {
            warn!(error = %e, "could not record the end of the attempt");
            false
        }
    }
}

/// Ends an attempt that failed in a way worth retrying: back to the queue after a backoff
/// (failed when out of attempts). The retry write is refused once a cancel was requested, and
/// the job then ends canceled: a DELETE answered 202 must stop the job, not see it run again
/// (and, on its last attempt, end failed).
async fn retry(st: &AppState, id: &str, attempt: i64, ttl: i64, error: Problem, now: i64, t0: Instant) {
    let how = Finish::Retry {
        error: error.to_json(),
        run_at: now + backoff_ms(attempt),
    };
    if end_quiet(st, id, attempt, ttl, how).await {
        info!(outcome = "retried", "attempt ended");
        st.metrics.job_finished("retried", t0.elapsed().as_secs_f64());
    } else {
        end(st, id, attempt, ttl, Finish::Canceled, "canceled", t0).await;
    }
}

/// Records the end of an attempt; deletes the job's files when it became failed/canceled.
async fn end(st: &AppState, id: &str, attempt: i64, ttl: i64, how: Finish, outcome: &str, t0: Instant) {
    let terminal = matches!(how, Finish::Failed { .. } | Finish::Canceled);
    if end_quiet(st, id, attempt, ttl, how).await {
        info!(outcome, "attempt ended");
        st.metrics.job_finished(outcome, t0.elapsed().as_secs_f64());
        if terminal && st.blobs.delete_prefix(&blobs::job_prefix(id)).await.is_ok() {
            let _ = st.store.mark_purged(id, now_ms()).await;
        }
    }
}

/// Claims and runs jobs until `stop` fires; then waits for running jobs, which are asked
/// to stop (and are handed back to the queue) once `abort` fires.
pub async fn run_pool(st: AppState, stop: CancellationToken, abort: CancellationToken) {
    let sem = Arc::new(Semaphore::new(st.cfg.workers));
    let owner = format!("{}-{}", std::process::id(), uuid::Uuid::new_v4().simple());
    let mut tasks = JoinSet::new();
    let poll = Duration::from_millis(500);
    loop {
        while tasks.try_join_next().is_some() {}
        let permit = tokio::select! {
            p = sem.clone().acquire_owned() => match p { Ok(p) => p, Err(_) => break },
            _ = stop.cancelled() => break,
        };
        if stop.is_cancelled() {
            break;
        }
        match st.store.claim(now_ms(), &owner, st.cfg.lease_ms()).await {
            Ok(Some(job)) => {
                let span = info_span!("job", id = %job.id, attempt = job.attempt);
                let (st2, abort2) = (st.clone(), abort.clone());
                st.busy.fetch_add(1, Ordering::Relaxed);
                tasks.spawn(
                    async move {
                        run_job(st2.clone(), job, abort2).await;
                        st2.busy.fetch_sub(1, Ordering::Relaxed);
                        drop(permit);
                        st2.wake.notify_one();
                    }
                    .instrument(span),
                );
            }
            Ok(None) => {
                drop(permit);
                tokio::select! {
                    _ = st.wake.notified() => {}
                    _ = tokio::time::sleep(poll) => {}
                    _ = stop.cancelled() => break,
                }
            }
            Err(e) => {
                drop(permit);
                warn!(error = %e, "claim failed");
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_secs(1)) => {}
                    _ = stop.cancelled() => break,
                }
            }
        }
    }
    while tasks.join_next().await.is_some() {}
}

/// Re-queues expired leases and deletes expired files, until `stop` fires.
pub async fn run_reaper(st: AppState, stop: CancellationToken) {
    let period = (st.cfg.lease / 2).clamp(Duration::from_millis(250), Duration::from_secs(10));
    let ttl = st.cfg.result_ttl.as_millis() as i64;
    let mut last_orphan_sweep: Option<Instant> = None;
    loop {
        if last_orphan_sweep.is_none_or(|t| t.elapsed() > Duration::from_secs(3600)) {
            last_orphan_sweep = Some(Instant::now());
            sweep_orphans(&st).await;
        }
        let now = now_ms();
        let exhausted = Problem::new(
            Kind::AttemptsExhausted,
            "the job's process stopped while it was running (its lease expired) and it has used all its attempts",
        )
        .to_json();
        match st.store.reap(now, ttl, &exhausted).await {
            Ok(swept) => {
                for s in swept {
                    info!(job = %s.id, state = %s.state, "reaped");
                    if st.blobs.delete_prefix(&blobs::job_prefix(&s.id)).await.is_ok() {
                        let _ = st.store.mark_purged(&s.id, now).await;
                    }
                }
                st.wake.notify_one();
            }
            Err(e) => warn!(error = %e, "reaper failed"),
        }
        match st.store.expired(now, 100).await {
            Ok(list) => {
                for s in list {
                    match st.blobs.delete_prefix(&blobs::job_prefix(&s.id)).await {
                        Ok(()) => {
                            let _ = st.store.mark_purged(&s.id, now).await;
                            info!(job = %s.id, "expired files deleted");
                        }
                        Err(e) => warn!(job = %s.id, error = %e, "could not delete expired files"),
                    }
                }
            }
            Err(e) => warn!(error = %e, "expiry sweep failed"),
        }
        tokio::select! {
            _ = tokio::time::sleep(period) => {}
            _ = stop.cancelled() => break,
        }
    }
}

/// Deletes job folders older than an hour that have no job row (a crash between storing an
/// upload and inserting its job).
async fn sweep_orphans(st: &AppState) {
    let Ok(dirs) = st.blobs.list_jobs().await else { return };
    for (id, age) in dirs {
        if age < Duration::from_secs(3600) {
            continue;
        }
        if let Ok(None) = st.store.get(&id).await {
            info!(job = %id, "deleting the files of an upload that never became a job");
            let _ = st.blobs.delete_prefix(&blobs::job_prefix(&id)).await;
        }
    }
}
