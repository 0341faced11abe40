//! The HTTP API (axum 0.8). `openapi.yaml` describes exactly these routes; [`route_table`]
//! lists them and a test compares the two.

use std::collections::HashMap;
use std::sync::atomic::Ordering;
use std::time::Instant;

use axum::Router;
use axum::body::Body;
use axum::extract::multipart::{Multipart, MultipartRejection};
use axum::extract::rejection::PathRejection;
use axum::extract::{DefaultBodyLimit, Extension, MatchedPath, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{MethodRouter, get};
use serde_json::{Value, json};
use tokio::io::AsyncWriteExt;

use super::auth::Caller;
use super::problem::{Kind, Problem};
use super::store::{Cancel, Insert, JobRow, NewJob, STATES};
use super::{AppState, blobs, meshes, now_ms, rfc3339};
use crate::fill::FillParams;

/// The OpenAPI document, served at `/openapi.yaml`.
pub const OPENAPI_YAML: &str = include_str!("../../openapi.yaml");

/// Largest `params` part accepted, bytes.
const MAX_PARAMS_BYTES: usize = 64 * 1024;

type ApiResult = Result<Response, Problem>;

fn routes() -> Vec<(&'static str, &'static [&'static str], MethodRouter<AppState>)> {
    vec![
        (
            "/v1/jobs",
            &["get", "post"],
            get(list_jobs).post(submit).layer(DefaultBodyLimit::disable()),
        ),
        ("/v1/jobs/{id}", &["get", "delete"], get(get_job).delete(delete_job)),
        ("/v1/jobs/{id}/result", &["get"], get(get_result)),
        ("/healthz", &["get"], get(healthz)),
        ("/readyz", &["get"], get(readyz)),
        ("/metrics", &["get"], get(metrics)),
        ("/openapi.yaml", &["get"], get(openapi)),
    ]
}

/// Every `(path, method)` the router serves, methods lowercase (HEAD is implied by GET).
pub fn route_table() -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (path, methods, _) in routes() {
        for m in methods {
            out.push((path.to_string(), m.to_string()));
        }
    }
    out
}

/// The application router with its state.
pub fn router(st: AppState) -> Router {
    let mut r: Router<AppState> = Router::new();
    for (path, _, mr) in routes() {
        r = r.route(path, mr);
    }
    let r = r
        .route_layer(middleware::from_fn_with_state(st.clone(), authenticate))
        .route_layer(middleware::from_fn_with_state(st.clone(), track))
        .fallback(no_route)
        .method_not_allowed_fallback(method_not_allowed);
    let cors = cors_layer(&st.cfg.cors_origins);
    let r = r.with_state(st);
    match cors {
        Some(c) => r.layer(c),
        None => r,
    }
}

/// CORS for the browser portal: the configured origins (or `*`), the methods and headers the
/// API uses, and the response headers a page needs to read (Location, ETag, …).
fn cors_layer(origins: &[String]) -> Option<tower_http::cors::CorsLayer> {
    use tower_http::cors::{AllowOrigin, CorsLayer};
    if origins.is_empty() {
        return None;
    }
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        AllowOrigin::list(origins.iter().filter_map(|o| HeaderValue::from_str(o).ok()))
    };
    Some(
        CorsLayer::new()
            .allow_origin(allow)
            .allow_methods([axum::http::Method::GET, axum::http::Method::POST, axum::http::Method::DELETE])
            .allow_headers([
                header::AUTHORIZATION,
                header::CONTENT_TYPE,
                header::IF_NONE_MATCH,
                header::HeaderName::from_static("idempotency-key"),
            ])
            .expose_headers([
                header::LOCATION,
                header::RETRY_AFTER,
                header::ETAG,
                header::CONTENT_DISPOSITION,
                header::HeaderName::from_static("idempotent-replayed"),
            ])
            .max_age(std::time::Duration::from_secs(600)),
    )
}

/// Bearer-token check for `/v1/…`; sets the [`Caller`] extension. With no keys configured
/// every caller is `anonymous` and sees every job (the server then listens on loopback only).
async fn authenticate(State(st): State<AppState>, mut req: Request, next: Next) -> Response {
    if !req.uri().path().starts_with("/v1/") {
        return next.run(req).await;
    }
    let keys = &st.cfg.keys;
    let caller = if keys.is_empty() {
        Caller::anonymous(st.cfg.key_max_active_jobs)
    } else {
        let value = req.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok());
        let token = value.and_then(|v| {
            let (scheme, token) = v.trim().split_once(' ')?;
            scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
        });
        match (value, token) {
            (None, _) => {
                return Problem::new(Kind::Unauthorized, "an API key is required: send `Authorization: Bearer TOKEN`").into_response();
            }
            (Some(_), None) => {
                return Problem::new(Kind::Unauthorized, "the Authorization header must be `Bearer TOKEN`").into_response();
            }
            (Some(_), Some(t)) => match keys.verify(t) {
                Some(c) => c,
                None => return Problem::new(Kind::Unauthorized, "the API key is not valid").into_response(),
            },
        }
    };
    req.extensions_mut().insert(caller);
    next.run(req).await
}

async fn track(State(st): State<AppState>, req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map(|m| m.as_str().to_string())
        .unwrap_or_default();
    let method = req.method().as_str().to_string();
    let resp = next.run(req).await;
    st.metrics.http(&method, &route, resp.status().as_u16());
    resp
}

async fn no_route() -> Problem {
    Problem::not_found("no such resource")
}

async fn method_not_allowed() -> Problem {
    Problem::new(Kind::MethodNotAllowed, "this resource does not support that method")
}

// ---- job representation -------------------------------------------------------------

fn parse_json(text: &Option<String>) -> Value {
    text.as_deref().and_then(|t| serde_json::from_str(t).ok()).unwrap_or(Value::Null)
}

fn job_href(id: &str) -> String {
    format!("/v1/jobs/{id}")
}

/// The public JSON of a job.
pub fn job_json(j: &JobRow) -> Value {
    let mut input = json!({
        "name": j.input_name,
        "format": j.input_format,
        "bytes": j.input_bytes,
        "validated": j.input_summary.is_some(),
    });
    if let (Value::Object(o), Value::Object(s)) = (&mut input, parse_json(&j.input_summary)) {
        for (k, v) in s {
            if k != "format" {
                o.insert(k, v);
            }
        }
    }
    let queued_s = j.started_at.map(|s| (s - j.created_at) as f64 / 1000.0);
    let run_s = match (j.started_at, j.finished_at) {
        (Some(s), Some(f)) => Some((f - s) as f64 / 1000.0),
        (Some(s), None) if j.state == "running" => Some((now_ms() - s) as f64 / 1000.0),
        _ => None,
    };
    let result = match (&j.state[..], &j.result_format, j.purged_at) {
        ("succeeded", Some(fmt), None) => json!({
            "href": format!("{}/result", job_href(&j.id)),
            "format": fmt,
            "bytes": j.result_bytes,
            "formats": ["ply", "obj", "stl", "off"],
        }),
        _ => Value::Null,
    };
    json!({
        "id": j.id,
        "state": j.state,
        "stage": j.stage,
        "progress": j.progress,
        "attempt": j.attempt,
        "max_attempts": j.max_attempts,
        "cancel_requested": j.cancel_requested_at.is_some(),
        "owner": j.owner,
        "created_at": rfc3339(j.created_at),
        "updated_at": rfc3339(j.updated_at),
        "started_at": j.started_at.map(rfc3339),
        "finished_at": j.finished_at.map(rfc3339),
        "expires_at": j.expires_at.map(rfc3339),
        "files_deleted": j.purged_at.is_some(),
        "timings": {
            "queued_seconds": queued_s,
            "run_seconds": run_s,
            "stages": parse_json(&j.stage_seconds),
        },
        "params": parse_json(&Some(j.params.clone())),
        "input": input,
        "report": parse_json(&j.report),
        "result": result,
        "error": parse_json(&j.error),
        "links": { "self": job_href(&j.id) },
    })
}

fn json_response(status: StatusCode, v: &Value) -> Response {
    let mut r = (status, v.to_string()).into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
    r
}

fn valid_id(id: &str) -> bool {
    uuid::Uuid::parse_str(id).is_ok() && id.len() == 36
}

/// The `{id}` of a job path. A segment that is not UTF-8 once percent-decoded (`/v1/jobs/%FF`)
/// names no job: 404 problem+json like any unknown id, not axum's plain-text 400.
fn job_id(p: Result<Path<String>, PathRejection>) -> Result<String, Problem> {
    p.map(|Path(id)| id)
        .map_err(|_| Problem::not_found("no job with that id (the path segment is not UTF-8)"))
}

/// The job `id` if it exists and `caller` may see it; another key's job is a 404 like a
/// missing one (its existence is not revealed).
async fn load_job(st: &AppState, id: &str, caller: &Caller) -> Result<JobRow, Problem> {
    if !valid_id(id) {
        return Err(Problem::not_found(format!("no job `{id}`")));
    }
    match st.store.get(id).await? {
        Some(j) if caller.may_see(&j.owner) => Ok(j),
        _ => Err(Problem::not_found(format!("no job `{id}`"))),
    }
}

/// The `Idempotency-Key` header: 1 to 255 visible ASCII characters.
fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, Problem> {
    let Some(v) = headers.get("idempotency-key") else { return Ok(None) };
    let s = v.to_str().ok().map(|s| s.trim()).unwrap_or("");
    // The draft's value is a structured-field string ("…"); a bare token is accepted too.
    let s = match s.strip_prefix('"').and_then(|x| x.strip_suffix('"')) {
        Some(inner) if !inner.is_empty() => inner,
        _ => s,
    };
    if s.is_empty() || s.len() > 255 || !s.bytes().all(|b| (0x21..=0x7e).contains(&b)) {
        return Err(Problem::new(
            Kind::BadRequest,
            "`Idempotency-Key` must be 1 to 255 visible ASCII characters",
        ));
    }
    Ok(Some(s.to_string()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// `v` in canonical form, so that two spellings of the same JSON serialize alike: every
/// object's keys in sorted order (whatever order `serde_json`'s maps keep), every number as the
/// double it denotes (`4`, `4.0` and `40e-1` are one value to the params; `-0` is `0`). An
/// integer beyond 2^53, which a double would round, stays as written.
fn canonical_json(v: serde_json::Value) -> serde_json::Value {
    use serde_json::{Number, Value};
    match v {
        Value::Object(m) => {
            let mut entries: Vec<(String, Value)> = m.into_iter().collect();
            entries.sort_by(|a, b| a.0.cmp(&b.0));
            Value::Object(entries.into_iter().map(|(k, v)| (k, canonical_json(v))).collect())
        }
        Value::Array(a) => Value::Array(a.into_iter().map(canonical_json).collect()),
        Value::Number(n) => {
            const EXACT: u64 = 1 << 53;
            let exact = n.as_u64().is_none_or(|u| u <= EXACT) && n.as_i64().is_none_or(|i| i.unsigned_abs() <= EXACT);
            // -0 is 0 to every parameter
            match n
                .as_f64()
                .filter(|_| exact)
                .map(|d| if d == 0.0 { 0.0 } else { d })
                .and_then(Number::from_f64)
            {
                Some(d) => Value::Number(d),
                None => Value::Number(n),
            }
        }
        other => other,
    }
}

// ---- submit ---------------------------------------------------------------------------

/// Removes a scratch file on drop unless disarmed.
struct Scratch(Option<std::path::PathBuf>);

impl Drop for Scratch {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Reads (and discards) up to `cap` more bytes of the body so that the client, still
/// sending, sees our error answer rather than a reset connection.
async fn drain(mp: &mut Multipart, cap: u64) {
    let mut seen = 0u64;
    loop {
        match mp.next_field().await {
            Ok(Some(mut f)) => {
                while let Ok(Some(c)) = f.chunk().await {
                    seen += c.len() as u64;
                    if seen > cap {
                        return;
                    }
                }
            }
            _ => return,
        }
    }
}

fn multipart_problem(e: axum::extract::multipart::MultipartError) -> Problem {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        Problem::new(Kind::UploadTooLarge, e.body_text())
    } else {
        Problem::new(Kind::BadRequest, format!("malformed multipart body: {}", e.body_text()))
    }
}

const DRAIN_CAP: u64 = 32 << 20;

async fn submit(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    headers: HeaderMap,
    mp: Result<Multipart, MultipartRejection>,
) -> ApiResult {
    let t0 = Instant::now();
    let mut received = 0u64;
    let r = submit_inner(&st, &caller, &headers, mp, &mut received).await;
    let outcome = match &r {
        Ok(_) => "accepted".to_string(),
        Err(p) => p.code.clone(),
    };
    st.metrics.upload(&outcome, received, t0.elapsed().as_secs_f64());
    r
}

async fn submit_inner(
    st: &AppState,
    caller: &Caller,
    headers: &HeaderMap,
    mp: Result<Multipart, MultipartRejection>,
    received: &mut u64,
) -> ApiResult {
    let cfg = &st.cfg;
    let idem = idempotency_key(headers)?;
    // A retried upload whose first try was accepted is answered with that job whatever the
    // queue or the server's state (the insert finds it); only new jobs are turned away here.
    let replay = match &idem {
        Some(k) => st.store.has_idempotency_key(&caller.name, k).await?,
        None => false,
    };
    if !replay && !st.accepting.load(Ordering::SeqCst) {
        return Err(Problem::new(
            Kind::ShuttingDown,
            "the server is shutting down; retry on another instance or later",
        )
        .with_retry_after(5));
    }
    let max_upload = caller.max_upload.map_or(cfg.max_upload_bytes, |k| k.min(cfg.max_upload_bytes));
    let mut mp = mp.map_err(|e| {
        Problem::new(
            Kind::BadRequest,
            format!("expected a multipart/form-data body with a `mesh` part: {}", e.body_text()),
        )
    })?;
    let too_large = || {
        Problem::new(
            Kind::UploadTooLarge,
            format!("the upload is larger than the limit of {max_upload} bytes"),
        )
    };
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|len| len > max_upload.saturating_add(64 * 1024)) {
        drain(&mut mp, DRAIN_CAP).await;
        return Err(too_large());
    }
    let queued = st.store.count_queued().await?;
    if !replay && queued as u64 >= cfg.max_queue_depth {
        drain(&mut mp, DRAIN_CAP).await;
        return Err(queue_full(queued));
    }

    let mut params: Option<FillParams> = None;
    // The `params` part as submitted, in canonical JSON ([`canonical_json`]): what a retried
    // Idempotency-Key is compared on, so that a deploy that adds a parameter or changes a
    // default does not turn a retry into "different params".
    let mut params_submitted = String::from("{}");
    let mut mesh: Option<(Scratch, Option<String>, u64)> = None;
    // Fingerprint of the mesh bytes, for a retried Idempotency-Key (only computed with one).
    let mut mesh_hash = idem.as_ref().map(|_| {
        use sha2::Digest;
        sha2::Sha256::new()
    });
    loop {
        let field = match mp.next_field().await {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) => return Err(multipart_problem(e)),
        };
        let name = field.name().unwrap_or("").to_string();
        match name.as_str() {
            "params" => {
                if params.is_some() {
                    return Err(Problem::new(Kind::BadRequest, "more than one `params` part"));
                }
                let mut field = field;
                let mut buf = Vec::new();
                while let Some(c) = field.chunk().await.map_err(multipart_problem)? {
                    *received += c.len() as u64;
                    buf.extend_from_slice(&c);
                    if buf.len() > MAX_PARAMS_BYTES {
                        return Err(Problem::new(
                            Kind::InvalidParams,
                            format!("the `params` part is larger than {MAX_PARAMS_BYTES} bytes"),
                        )
                        .with_field("params"));
                    }
                }
                let text = std::str::from_utf8(&buf)
                    .map_err(|_| Problem::new(Kind::InvalidParams, "the `params` part is not UTF-8 text").with_field("params"))?;
                let p = if text.trim().is_empty() {
                    FillParams::default()
                } else {
                    let p =
                        FillParams::from_json(text).map_err(|e| Problem::new(Kind::InvalidParams, e.to_string()).with_field(e.field))?;
                    // valid params are valid JSON: this parse does not fail, and is not ignored
                    let v = serde_json::from_str::<serde_json::Value>(text).map_err(|e| {
                        Problem::new(Kind::InvalidParams, format!("the `params` part is not JSON: {e}")).with_field("params")
                    })?;
                    params_submitted = canonical_json(v).to_string();
                    p
                };
                params = Some(p);
            }
            "mesh" => {
                if mesh.is_some() {
                    return Err(Problem::new(Kind::BadRequest, "more than one `mesh` part"));
                }
                let file_name = field.file_name().map(|s| s.to_string());
                let path = st.blobs.scratch_path("upload");
                let guard = Scratch(Some(path.clone()));
                let file = tokio::fs::File::create(&path)
                    .await
                    .map_err(|e| Problem::internal(format!("scratch file: {e}")))?;
                let mut w = tokio::io::BufWriter::with_capacity(1 << 20, file);
                let mut field = field;
                let mut n = 0u64;
                loop {
                    let chunk = match field.chunk().await {
                        Ok(Some(c)) => c,
                        Ok(None) => break,
                        Err(e) => return Err(multipart_problem(e)),
                    };
                    n += chunk.len() as u64;
                    *received += chunk.len() as u64;
                    if n > max_upload {
                        // Read (a bounded amount) on so the client sees the 413.
                        let mut skipped = 0u64;
                        while let Ok(Some(c)) = field.chunk().await {
                            skipped += c.len() as u64;
                            if skipped > DRAIN_CAP {
                                break;
                            }
                        }
                        return Err(too_large());
                    }
                    if let Some(h) = mesh_hash.as_mut() {
                        sha2::Digest::update(h, &chunk);
                    }
                    w.write_all(&chunk)
                        .await
                        .map_err(|e| Problem::internal(format!("writing the upload: {e}")))?;
                }
                w.flush().await.map_err(|e| Problem::internal(format!("writing the upload: {e}")))?;
                drop(w);
                mesh = Some((guard, file_name, n));
            }
            other => {
                return Err(Problem::new(
                    Kind::BadRequest,
                    format!("unexpected part `{other}`; the parts are `mesh` (file) and `params` (JSON)"),
                ));
            }
        }
    }
    let params = params.unwrap_or_default();
    let Some((guard, file_name, bytes)) = mesh else {
        return Err(Problem::new(Kind::BadRequest, "missing the `mesh` part (the mesh file)"));
    };
    let path = guard.0.clone().unwrap_or_default();

    // Format from the content; full validation now for uploads that are not too big.
    let inline = bytes <= cfg.inline_validation_bytes;
    let max_vertices = cfg.max_vertices;
    let p2 = path.clone();
    let (format, summary) = tokio::task::spawn_blocking(move || -> Result<_, Problem> {
        let format = meshes::sniff(&p2)?;
        let summary = if inline {
            let prepared = meshes::load(&p2, format, max_vertices)?;
            Some(meshes::summarize(&prepared, format).to_string())
        } else {
            None
        };
        Ok((format, summary))
    })
    .await
    .map_err(|e| {
        // A reader that panics on some input is a bug, but the input is what triggers it:
        // answer 422 rather than 500 (and log it loudly).
        tracing::error!(error = %e, "the mesh reader failed unexpectedly");
        Problem::new(Kind::InvalidMesh, "the mesh could not be read (the reader failed on this input)")
    })??;

    let params_json = serde_json::to_string(&params).unwrap_or_else(|_| "{}".into());
    // The fingerprint, and the one jobs stored before params were compared as sent carry
    // (their resolved params), which a retry of such a job is still recognized by.
    let (fingerprint, legacy_fingerprint) = match mesh_hash {
        Some(h) => {
            use sha2::Digest;
            let mesh = hex(&h.finalize());
            let of = |params: &str| {
                let p = hex(&sha2::Sha256::digest(params.as_bytes()));
                hex(&sha2::Sha256::digest(format!("params:{p}\nmesh:{mesh}").as_bytes()))
            };
            (Some(of(&params_submitted)), Some(of(&params_json)))
        }
        None => (None, None),
    };
    let id = uuid::Uuid::now_v7().to_string();
    let ext = meshes::format_name(format);
    let key = blobs::input_key(&id, ext);
    st.blobs.put_file(&key, &path).await?;
    let mut guard = guard;
    guard.0 = None;
    let job = NewJob {
        id: id.clone(),
        params: params_json,
        input_key: key,
        input_name: file_name.map(|n| n.chars().take(255).collect()),
        input_format: ext.to_string(),
        input_bytes: bytes as i64,
        input_summary: summary,
        max_attempts: cfg.max_attempts as i64,
        now: now_ms(),
        owner: caller.name.clone(),
        idempotency_key: idem.clone(),
        request_fingerprint: fingerprint.clone(),
        max_active: caller.max_active.min(i64::MAX as u64) as i64,
    };
    let inserted = st.store.insert(job, cfg.max_queue_depth as i64).await;
    match inserted {
        Ok(Insert::Inserted) => {}
        Ok(Insert::QueueFull) => {
            let _ = st.blobs.delete_prefix(&blobs::job_prefix(&id)).await;
            return Err(queue_full(cfg.max_queue_depth as i64));
        }
        Ok(Insert::TooManyActive) => {
            let _ = st.blobs.delete_prefix(&blobs::job_prefix(&id)).await;
            return Err(Problem::new(
                Kind::TooManyJobs,
                format!(
                    "the API key `{}` already has {} jobs queued or running; retry when one has finished",
                    caller.name, caller.max_active
                ),
            )
            .with_retry_after(10));
        }
        Ok(Insert::Existing(first)) => {
            // A retry of a request already accepted: answer with the first job, if it is the
            // same request (draft-ietf-httpapi-idempotency-key-header: 422 otherwise).
            let _ = st.blobs.delete_prefix(&blobs::job_prefix(&id)).await;
            if first.request_fingerprint != fingerprint && first.request_fingerprint != legacy_fingerprint {
                return Err(Problem::new(
                    Kind::IdempotencyKeyReused,
                    format!(
                        "the Idempotency-Key was already used for job {} with different params or a different mesh",
                        first.id
                    ),
                ));
            }
            tracing::info!(job = %first.id, "idempotent retry: answering with the first job");
            let mut resp = json_response(StatusCode::ACCEPTED, &job_json(&first));
            let h = resp.headers_mut();
            if let Ok(v) = HeaderValue::from_str(&job_href(&first.id)) {
                h.insert(header::LOCATION, v);
            }
            h.insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
            h.insert("idempotent-replayed", HeaderValue::from_static("true"));
            return Ok(resp);
        }
        Err(e) => {
            let _ = st.blobs.delete_prefix(&blobs::job_prefix(&id)).await;
            return Err(e.into());
        }
    }
    st.wake.notify_one();
    tracing::info!(job = %id, bytes, format = ext, validated = inline, "job accepted");
    let row = st.store.get(&id).await?.ok_or_else(|| Problem::internal("the new job vanished"))?;
    let mut resp = json_response(StatusCode::ACCEPTED, &job_json(&row));
    let h = resp.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&job_href(&id)) {
        h.insert(header::LOCATION, v);
    }
    h.insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
    Ok(resp)
}

fn queue_full(queued: i64) -> Problem {
    Problem::new(Kind::QueueFull, format!("{queued} jobs are waiting; the queue is full")).with_retry_after(10)
}

// ---- read, list, cancel -----------------------------------------------------------------

async fn get_job(State(st): State<AppState>, Extension(caller): Extension<Caller>, id: Result<Path<String>, PathRejection>) -> ApiResult {
    let id = job_id(id)?;
    let j = load_job(&st, &id, &caller).await?;
    let mut resp = json_response(StatusCode::OK, &job_json(&j));
    if matches!(j.state.as_str(), "queued" | "running") {
        resp.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
    }
    Ok(resp)
}

async fn list_jobs(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    q: Result<Query<HashMap<String, String>>, axum::extract::rejection::QueryRejection>,
) -> ApiResult {
    let Query(q) = q.map_err(|e| Problem::new(Kind::BadRequest, format!("bad query string: {e}")))?;
    let state = match q.get("state").map(|s| s.as_str()) {
        None => None,
        Some(s) if STATES.contains(&s) => Some(s.to_string()),
        Some(s) => {
            return Err(Problem::new(
                Kind::BadRequest,
                format!("`state` must be one of queued, running, succeeded, failed, canceled; got `{s}`"),
            ));
        }
    };
    let cursor = match q.get("cursor") {
        None => None,
        Some(c) if valid_id(c) => Some(c.to_string()),
        Some(c) => {
            return Err(Problem::new(
                Kind::BadRequest,
                format!("`cursor` is not a cursor returned by this API: `{c}`"),
            ));
        }
    };
    let limit = match q.get("limit") {
        None => 20,
        Some(l) => match l.parse::<i64>() {
            Ok(n) if (1..=100).contains(&n) => n,
            _ => {
                return Err(Problem::new(
                    Kind::BadRequest,
                    format!("`limit` must be an integer in 1..=100; got `{l}`"),
                ));
            }
        },
    };
    let owner = if caller.admin { None } else { Some(caller.name.as_str()) };
    let mut rows = st.store.list(owner, state.as_deref(), cursor.as_deref(), limit + 1).await?;
    let more = rows.len() as i64 > limit;
    rows.truncate(limit as usize);
    let next = if more { rows.last().map(|r| r.id.clone()) } else { None };
    let jobs: Vec<Value> = rows.iter().map(job_json).collect();
    Ok(json_response(StatusCode::OK, &json!({ "jobs": jobs, "next_cursor": next })))
}

async fn delete_job(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    id: Result<Path<String>, PathRejection>,
) -> ApiResult {
    let id = job_id(id)?;
    load_job(&st, &id, &caller).await?;
    let ttl = st.cfg.result_ttl.as_millis() as i64;
    let now = now_ms();
    match st.store.request_cancel(&id, now, ttl).await? {
        Cancel::NotFound => Err(Problem::not_found(format!("no job `{id}`"))),
        Cancel::Canceled(_) => {
            st.blobs.delete_prefix(&blobs::job_prefix(&id)).await?;
            st.store.mark_purged(&id, now).await?;
            tracing::info!(job = %id, "canceled while queued");
            let j = load_job(&st, &id, &caller).await?;
            Ok(json_response(StatusCode::OK, &job_json(&j)))
        }
        Cancel::Requested(j) => {
            tracing::info!(job = %id, "cancel requested");
            st.wake.notify_one();
            Ok(json_response(StatusCode::ACCEPTED, &job_json(&j)))
        }
        Cancel::Finished(_) => {
            st.blobs.delete_prefix(&blobs::job_prefix(&id)).await?;
            st.store.mark_purged(&id, now).await?;
            let j = load_job(&st, &id, &caller).await?;
            Ok(json_response(StatusCode::OK, &job_json(&j)))
        }
    }
}

// ---- result -------------------------------------------------------------------------------

fn download_name(input_name: Option<&str>, ext: &str) -> String {
    let stem = input_name
        .map(|n| {
            std::path::Path::new(n)
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("")
                .to_string()
        })
        .unwrap_or_default();
    let safe: String = stem
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        .take(100)
        .collect();
    let safe = if safe.is_empty() { "mesh".to_string() } else { safe };
    format!("{safe}-filled.{ext}")
}

async fn get_result(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    id: Result<Path<String>, PathRejection>,
    headers: HeaderMap,
    q: Result<Query<HashMap<String, String>>, axum::extract::rejection::QueryRejection>,
) -> ApiResult {
    let id = job_id(id)?;
    let Query(q) = q.map_err(|e| Problem::new(Kind::BadRequest, format!("bad query string: {e}")))?;
    let j = load_job(&st, &id, &caller).await?;
    let want = match q.get("format") {
        None => None,
        Some(f) => Some(
            meshes::parse_format(f)
                .ok_or_else(|| Problem::new(Kind::BadRequest, format!("`format` must be one of ply, obj, stl, off; got `{f}`")))?,
        ),
    };
    if j.state != "succeeded" {
        let detail = match j.state.as_str() {
            "queued" | "running" => format!("the job is {}; poll {} until it has succeeded", j.state, job_href(&id)),
            "failed" => format!(
                "the job failed: {}",
                parse_json(&j.error)
                    .get("detail")
                    .and_then(|d| d.as_str())
                    .unwrap_or("see the job's `error`")
            ),
            other => format!("the job is {other}"),
        };
        return Err(Problem::new(Kind::NoResult, detail));
    }
    let (Some(stored_key), Some(stored_fmt)) = (j.result_key.clone(), j.result_format.clone()) else {
        return Err(Problem::new(Kind::ResultGone, "the result is not available"));
    };
    if j.purged_at.is_some() {
        return Err(Problem::new(Kind::ResultGone, "the result expired or was deleted"));
    }
    let stored = meshes::parse_format(&stored_fmt).ok_or_else(|| Problem::internal("bad stored result format"))?;
    let format = want.unwrap_or(stored);
    let ext = meshes::format_name(format);
    let key = if format == stored {
        stored_key.clone()
    } else {
        blobs::result_key(&id, j.attempt, ext)
    };
    let etag = format!("\"{}-{}-{}\"", j.id, j.attempt, ext);
    if let Some(inm) = headers.get(header::IF_NONE_MATCH).and_then(|v| v.to_str().ok())
        && inm.split(',').any(|t| t.trim() == etag || t.trim() == "*")
    {
        let mut r = StatusCode::NOT_MODIFIED.into_response();
        if let Ok(v) = HeaderValue::from_str(&etag) {
            r.headers_mut().insert(header::ETAG, v);
        }
        return Ok(r);
    }
    if format != stored && !st.blobs.exists(&key).await? {
        // Convert once and keep the conversion beside the result.
        let src = st.blobs.local_path(&stored_key).await.map_err(|e| match e {
            blobs::BlobError::NotFound(_) => Problem::new(Kind::ResultGone, "the result expired or was deleted"),
            other => other.into(),
        })?;
        let out = st.blobs.scratch_path(&format!("convert.{ext}"));
        let out2 = out.clone();
        let binary = FillParams::from_json(&j.params).map(|p| p.output.binary).unwrap_or(true);
        let max_vertices = usize::MAX / 8;
        // The scratch file's guard lives in the blocking task and comes back with its result:
        // when this handler is dropped mid-conversion (the client hung up), the task still
        // runs to its end and the guard, dropped with the unclaimed result, removes the file.
        let converted = tokio::task::spawn_blocking(move || -> Result<Scratch, Problem> {
            let guard = Scratch(Some(out2.clone()));
            let mesh = crate::mesh::io::read_path(src.path(), &meshes::limits(max_vertices))
                .map_err(|e| Problem::internal(format!("reading the result: {e}")))?;
            crate::mesh::io::write_path(&mesh, &out2, format, &crate::mesh::io::WriteOptions { binary }).map_err(|e| match e {
                // a full disk is the server's trouble, not the request's
                crate::mesh::io::MeshIoError::Io(e) => Problem::internal(format!("writing the {ext} conversion: {e}")),
                e => Problem::new(Kind::BadRequest, format!("the result cannot be written as {ext}: {e}")),
            })?;
            Ok(guard)
        })
        .await
        .map_err(|e| Problem::internal(format!("conversion task: {e}")))?;
        let _guard = converted?;
        st.blobs.put_file(&key, &out).await?;
        // A DELETE or the expiry sweep may have removed the job's files while the conversion
        // ran; the put above then made the folder again, and a purged job is never swept
        // again: take the conversion back out.
        if st.store.get(&id).await?.is_none_or(|j| j.purged_at.is_some()) {
            let _ = st.blobs.delete_prefix(&key).await;
            return Err(Problem::new(Kind::ResultGone, "the result expired or was deleted"));
        }
    }
    let reader = st.blobs.open(&key).await.map_err(|e| match e {
        blobs::BlobError::NotFound(_) => Problem::new(Kind::ResultGone, "the result expired or was deleted"),
        other => other.into(),
    })?;
    let name = download_name(j.input_name.as_deref(), ext);
    let mut resp = Response::new(Body::from_stream(reader.stream));
    let h = resp.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(meshes::media_type(format)));
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(reader.len));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{name}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    if let Ok(v) = HeaderValue::from_str(&etag) {
        h.insert(header::ETAG, v);
    }
    h.insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static("private, max-age=0, must-revalidate"),
    );
    Ok(resp)
}

// ---- operations ---------------------------------------------------------------------------

async fn healthz() -> Response {
    json_response(StatusCode::OK, &json!({ "status": "ok" }))
}

async fn readyz(State(st): State<AppState>) -> ApiResult {
    if !st.accepting.load(Ordering::SeqCst) {
        return Err(Problem::new(Kind::ShuttingDown, "the server is shutting down").with_retry_after(5));
    }
    if let Err(e) = st.store.ping().await {
        return Err(Problem::new(Kind::NotReady, format!("the job store does not answer: {e}")).with_retry_after(5));
    }
    if let Err(e) = st.blobs.check_writable().await {
        return Err(Problem::new(Kind::NotReady, format!("blob storage is not writable: {e}")).with_retry_after(5));
    }
    Ok(json_response(StatusCode::OK, &json!({ "status": "ready" })))
}

async fn metrics(State(st): State<AppState>) -> ApiResult {
    let states = st.store.count_by_state().await?;
    let text = st.metrics.render(&states, st.busy.load(Ordering::Relaxed), st.cfg.workers);
    let mut r = text.into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
    );
    Ok(r)
}

async fn openapi() -> Response {
    let mut r = OPENAPI_YAML.into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static("application/yaml"));
    r
}

#[cfg(test)]
mod tests {
    use super::canonical_json;
    use serde_json::json;

    #[test]
    fn canonical_params_ignore_key_order_spacing_and_number_spelling() {
        let canon = |t: &str| canonical_json(serde_json::from_str(t).unwrap()).to_string();
        assert_eq!(
            canon(r#"{"b": 4, "a": {"y": -0, "x": 40e-1}}"#),
            canon(r#"{"a":{"x":4.0,"y":0},"b":4.000}"#)
        );
        assert_eq!(canon(r#"{"a": [1, 2.5]}"#), json!({"a": [1.0, 2.5]}).to_string());
        assert_ne!(canon(r#"{"r": 4}"#), canon(r#"{"r": 4.5}"#));
        assert_ne!(canon(r#"{"r": [1, 2]}"#), canon(r#"{"r": [2, 1]}"#), "arrays keep their order");
        // integers a double would round stay apart
        assert_ne!(canon(r#"{"n": 9007199254740993}"#), canon(r#"{"n": 9007199254740992}"#));
    }
}
