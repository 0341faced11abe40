//! End-to-end tests of `meshmend serve` over real HTTP on random ports, each with its own
//! temporary data folder and SQLite database. Servers run in-process or, where a process has
//! to die, as child processes of the real binary.

mod common;

use std::collections::HashSet;

use common::*;
use meshmend::mesh::holes::{DEFAULT_OUTER_AREA_FRACTION, boundary_loops, classify_outer};
use meshmend::mesh::io::{Format, ReadLimits, read_bytes};
use meshmend::mesh::validate::prepare;

const SMOOTH: &str = r#"{"mode": "smooth"}"#;

/// Runs an async test `name(db)` twice: `name::sqlite` and `name::postgres` (the latter says
/// it is skipped when `MESHMEND_TEST_POSTGRES_URL` is unset; each run gets a fresh schema).
macro_rules! on_both_stores {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                super::$name(super::Db::Sqlite).await
            }
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                if let Some(db) = super::Db::postgres(concat!(stringify!($name), "::postgres")).await {
                    super::$name(db).await
                }
            }
        }
    )*};
}

/// The same for tests that drive child processes (no runtime of their own).
macro_rules! on_both_stores_sync {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            #[test]
            fn sqlite() {
                super::$name(super::Db::Sqlite)
            }
            #[test]
            fn postgres() {
                if let Some(db) = super::Db::postgres_blocking(concat!(stringify!($name), "::postgres")) {
                    super::$name(db)
                }
            }
        }
    )*};
}

on_both_stores!(
    submit_poll_download_fills_every_hole,
    bad_uploads_get_their_problem,
    cancel_running_and_queued_jobs,
    fifty_concurrent_submissions_all_finish,
    queue_depth_limit_answers_503_with_retry_after,
    health_readiness_metrics_and_healthcheck,
    finished_results_expire,
    large_uploads_are_validated_by_the_worker,
    store_fences_stale_attempts,
    api_keys_separate_tenants,
    idempotency_key_returns_the_first_job,
);

on_both_stores_sync!(
    killed_server_restarts_and_finishes_the_job,
    sigterm_hands_the_running_job_back,
    crash_with_no_attempts_left_fails_the_job_with_the_reason,
    sigterm_lets_a_running_job_finish_within_the_grace_period,
);

/// `env` plus the job store's URL for a child server.
fn with_db(db: &Db, env: &[(&str, &str)]) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = env.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    if let Some(u) = db.url() {
        v.push(("MESHMEND_DATABASE_URL".into(), u));
    }
    v
}

fn holes_grid() -> TestMesh {
    grid_with_holes(24, &[(4, 4, 3), (14, 12, 4)])
}

/// Parses a downloaded mesh and checks: no hole left (only the grid's outer border is a
/// boundary loop) and the original vertices first, bit for bit.
fn check_filled(bytes: &[u8], format: Format, original: &TestMesh) {
    let mesh = read_bytes(bytes, Some(format), &ReadLimits::default()).expect("the result reads back");
    assert!(mesh.vertex_count() >= original.positions.len());
    for (i, p) in original.positions.iter().enumerate() {
        let q = mesh.positions[i];
        assert_eq!(
            [q.x.to_bits(), q.y.to_bits(), q.z.to_bits()],
            [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()],
            "vertex {i} changed"
        );
    }
    let prepared = prepare(mesh).expect("the result is a valid mesh");
    let mut loops = boundary_loops(&prepared.mesh, &prepared.topology);
    let area = prepared.mesh.area();
    classify_outer(&mut loops, area, DEFAULT_OUTER_AREA_FRACTION);
    let holes: Vec<_> = loops.iter().filter(|l| !l.outer).collect();
    assert!(holes.is_empty(), "holes left open: {holes:?}");
    assert_eq!(loops.len(), 1, "only the outer border remains");
}

async fn submit_poll_download_fills_every_hole(db: Db) {
    let srv = InProcess::start_db(&db, |_| {}).await;
    let api = Api::new(&srv.base);
    let mesh = holes_grid();
    // The smooth mode: this test is about the service, not about which fill suits a grid.
    let r = api.submit(to_ply(&mesh), "scan-01.ply", Some(SMOOTH)).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let job = r.json();
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(r.header("location").unwrap(), format!("/v1/jobs/{id}"));
    assert!(matches!(job["state"].as_str(), Some("queued" | "running")));
    // Validated at submission: the summary lists the two holes and the outer border.
    assert_eq!(job["input"]["validated"], true);
    assert_eq!(job["input"]["holes"], 2);
    assert_eq!(job["input"]["vertices"], mesh.positions.len());
    assert_eq!(job["input"]["loops"].as_array().unwrap().len(), 3);

    let done = api.wait_terminal(&id).await;
    assert_eq!(done["state"], "succeeded", "{done:#}");
    assert_eq!(done["progress"], 1.0);
    assert_eq!(done["attempt"], 1);
    assert!(done["report"]["holes"].as_array().unwrap().len() == 2, "{done:#}");
    // the rim report is the relief mode's (the relief tests check its values)
    assert!(
        done["report"]["holes"]
            .as_array()
            .unwrap()
            .iter()
            .all(|h| h.get("rim") == Some(&serde_json::Value::Null)),
        "{done:#}"
    );
    assert!(done["timings"]["run_seconds"].as_f64().unwrap() >= 0.0);
    assert!(done["finished_at"].as_str().is_some());
    assert_eq!(done["result"]["format"], "ply");

    let r = api.get(&format!("/v1/jobs/{id}/result")).await;
    assert_eq!(r.status, 200);
    assert_eq!(
        r.header("content-disposition").unwrap(),
        "attachment; filename=\"scan-01-filled.ply\""
    );
    let etag = r.header("etag").unwrap();
    check_filled(&r.body, Format::Ply, &mesh);
    let again = api.get_with(&format!("/v1/jobs/{id}/result"), &[("if-none-match", &etag)]).await;
    assert_eq!(again.status, 304);

    for (name, format) in [("obj", Format::Obj), ("off", Format::Off), ("stl", Format::Stl)] {
        let r = api.get(&format!("/v1/jobs/{id}/result?format={name}")).await;
        assert_eq!(r.status, 200, "{name}");
        assert!(r.header("content-disposition").unwrap().ends_with(&format!("-filled.{name}\"")));
        assert_ne!(r.header("etag").unwrap(), etag);
        if format != Format::Stl {
            // STL stores f32 triangles and welds vertices: no index identity to check.
            check_filled(&r.body, format, &mesh);
        } else {
            assert!(read_bytes(&r.body, Some(format), &ReadLimits::default()).is_ok());
        }
    }
    let bad = api.get(&format!("/v1/jobs/{id}/result?format=xyz")).await;
    bad.assert_problem(400, "bad-request");

    // Deleting a finished job deletes its files; the record stays, the result is gone.
    let r = api.delete(&format!("/v1/jobs/{id}")).await;
    assert_eq!(r.status, 200);
    assert_eq!(r.json()["files_deleted"], true);
    assert!(!blob_dir(srv.dir.path(), &id).exists());
    api.get(&format!("/v1/jobs/{id}/result")).await.assert_problem(410, "result-gone");
    api.assert_no_5xx();
    srv.stop().await;
}

async fn bad_uploads_get_their_problem(db: Db) {
    let srv = InProcess::start_db(&db, |a| {
        a.max_upload_bytes = 1 << 20;
        a.max_vertices = 400;
    })
    .await;
    let api = Api::new(&srv.base);
    let small = to_ply(&grid_with_holes(8, &[(2, 2, 2)]));

    // Not a mesh.
    let r = api.submit(b"hello, this is not a mesh\n".to_vec(), "notes.ply", None).await;
    r.assert_problem(415, "unsupported-format");
    // Empty.
    api.submit(Vec::new(), "empty.ply", None)
        .await
        .assert_problem(415, "unsupported-format");
    // Truncated: the header promises more vertices than the file holds.
    let cut = small[..small.len() / 2].to_vec();
    let p = api.submit(cut, "cut.ply", None).await.assert_problem(422, "invalid-mesh");
    assert!(p["detail"].as_str().unwrap().contains("PLY"), "{p}");
    // Too large (upload bytes).
    let big = vec![b'#'; 2 << 20];
    api.submit(big, "big.obj", None).await.assert_problem(413, "upload-too-large");
    // Too large, sent chunked (no Content-Length): caught while streaming.
    let chunks = (0..32).map(|_| Ok::<_, std::io::Error>(bytes::Bytes::from(vec![b'#'; 64 * 1024])));
    let part = reqwest::multipart::Part::stream(reqwest::Body::wrap_stream(futures::stream::iter(chunks))).file_name("big.obj");
    let form = reqwest::multipart::Form::new().part("mesh", part);
    let r = api
        .send("POST chunked big", api.http.post(format!("{}/v1/jobs", api.base)).multipart(form))
        .await;
    r.assert_problem(413, "upload-too-large");
    // Too many vertices.
    let many = to_ply(&grid_with_holes(30, &[(5, 5, 3)]));
    api.submit(many, "many.ply", None).await.assert_problem(422, "mesh-too-large");
    // Invalid mesh: an edge shared by three faces.
    let nm = b"OFF\n5 3 0\n0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n3 0 1 2\n3 1 0 3\n3 0 1 4\n".to_vec();
    api.submit(nm, "nm.off", None).await.assert_problem(422, "invalid-mesh");
    // Bad params: out of range, unknown field, not JSON, wrong type.
    let p = api
        .submit(small.clone(), "a.ply", Some(r#"{"smoothing": {"lambda": 5}}"#))
        .await
        .assert_problem(422, "invalid-params");
    assert_eq!(p["field"], "smoothing.lambda");
    let p = api
        .submit(small.clone(), "a.ply", Some(r#"{"colour": "red"}"#))
        .await
        .assert_problem(422, "invalid-params");
    assert!(p["detail"].as_str().unwrap().contains("colour"), "{p}");
    api.submit(small.clone(), "a.ply", Some("{mode: smooth"))
        .await
        .assert_problem(422, "invalid-params");
    api.submit(small.clone(), "a.ply", Some(r#"{"mode": 3}"#))
        .await
        .assert_problem(422, "invalid-params");
    // Malformed requests.
    let form = reqwest::multipart::Form::new().text("params", SMOOTH);
    let r = api
        .send("POST no mesh", api.http.post(format!("{}/v1/jobs", api.base)).multipart(form))
        .await;
    r.assert_problem(400, "bad-request");
    let r = api
        .send("POST json", api.http.post(format!("{}/v1/jobs", api.base)).body("{}"))
        .await;
    r.assert_problem(400, "bad-request");
    let form = reqwest::multipart::Form::new()
        .part("mesh", reqwest::multipart::Part::bytes(small.clone()))
        .text("extra", "x");
    let r = api
        .send("POST extra", api.http.post(format!("{}/v1/jobs", api.base)).multipart(form))
        .await;
    r.assert_problem(400, "bad-request");
    // Unknown job, bad ids, bad list queries, unknown route, wrong method.
    api.get("/v1/jobs/0190b1d2-0000-7000-8000-000000000000")
        .await
        .assert_problem(404, "not-found");
    api.get("/v1/jobs/not-a-uuid").await.assert_problem(404, "not-found");
    api.delete("/v1/jobs/not-a-uuid").await.assert_problem(404, "not-found");
    // a segment that is not UTF-8 once decoded names no job either (axum alone answers it
    // with a plain-text 400)
    for path in ["/v1/jobs/%FF", "/v1/jobs/%FF/result"] {
        api.get(path).await.assert_problem(404, "not-found");
    }
    api.delete("/v1/jobs/%C3%28").await.assert_problem(404, "not-found");
    api.get("/v1/jobs?state=done").await.assert_problem(400, "bad-request");
    api.get("/v1/jobs?limit=0").await.assert_problem(400, "bad-request");
    api.get("/v1/jobs?cursor=xyz").await.assert_problem(400, "bad-request");
    api.get("/v2/nothing").await.assert_problem(404, "not-found");
    let r = api.send("PUT", api.http.put(format!("{}/v1/jobs", api.base))).await;
    r.assert_problem(405, "method-not-allowed");
    // Nothing was accepted.
    let list = api.get("/v1/jobs").await.json();
    assert_eq!(list["jobs"].as_array().unwrap().len(), 0);
    // A mesh after a comment block longer than the first look (512 bytes) is one.
    let obj = {
        let m = grid_with_holes(8, &[(2, 2, 2)]);
        let mut s = "# exported with a long settings block\n".repeat(40);
        for p in &m.positions {
            s.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
        }
        for f in &m.faces {
            s.push_str(&format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1));
        }
        s.into_bytes()
    };
    let r = api.submit(obj, "commented.obj", Some(SMOOTH)).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    api.assert_no_5xx();
    srv.stop().await;
}

async fn cancel_running_and_queued_jobs(db: Db) {
    // One worker, and a pause at every stage so the job is observably running.
    let srv = InProcess::start_db(&db, |a| {
        a.workers = Some(1);
        a.debug_stage_delay_ms = 400;
    })
    .await;
    let api = Api::new(&srv.base);
    let mesh = to_ply(&holes_grid());
    let a = api.submit(mesh.clone(), "a.ply", Some(SMOOTH)).await.json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let b = api.submit(mesh.clone(), "b.ply", Some(SMOOTH)).await.json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let running = api
        .poll_until(&a, "running with a stage", |j| j["state"] == "running" && j["stage"].is_string())
        .await;
    assert!((0.0..=1.0).contains(&running["progress"].as_f64().unwrap()));
    assert!(running["started_at"].as_str().is_some());

    // b waits behind a: canceled at once.
    let r = api.delete(&format!("/v1/jobs/{b}")).await;
    assert_eq!(r.status, 200);
    assert_eq!(r.json()["state"], "canceled");
    assert!(!blob_dir(srv.dir.path(), &b).exists());

    // a is running: the cancel reaches the pipeline, the job ends canceled, files deleted.
    let r = api.delete(&format!("/v1/jobs/{a}")).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(r.json()["cancel_requested"], true);
    let done = api.wait_terminal(&a).await;
    assert_eq!(done["state"], "canceled", "{done:#}");
    assert!(done["finished_at"].as_str().is_some());
    let p = api.get(&format!("/v1/jobs/{a}/result")).await.assert_problem(409, "no-result");
    assert!(p["detail"].as_str().unwrap().contains("canceled"));
    for _ in 0..200 {
        if !blob_dir(srv.dir.path(), &a).exists() {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    assert!(!blob_dir(srv.dir.path(), &a).exists());
    let j = api.poll_until(&a, "files deleted", |j| j["files_deleted"] == true).await;
    assert_eq!(j["state"], "canceled");
    // Canceling again is harmless.
    assert_eq!(api.delete(&format!("/v1/jobs/{a}")).await.status, 200);
    let canceled = api.get("/v1/jobs?state=canceled").await.json();
    assert_eq!(canceled["jobs"].as_array().unwrap().len(), 2);
    api.assert_no_5xx();
    srv.stop().await;
}

async fn fifty_concurrent_submissions_all_finish(db: Db) {
    let srv = InProcess::start_db(&db, |a| a.workers = Some(2)).await;
    let api = Api::new(&srv.base);
    let mesh = grid_with_holes(10, &[(3, 3, 2)]);
    let body = to_ply(&mesh);
    let mut tasks = Vec::new();
    for i in 0..50 {
        let (api, body) = (api.clone(), body.clone());
        tasks.push(tokio::spawn(
            async move { api.submit(body, &format!("m{i}.ply"), Some(SMOOTH)).await },
        ));
    }
    let mut ids = Vec::new();
    for t in tasks {
        let r = t.await.unwrap();
        assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
        ids.push(r.json()["id"].as_str().unwrap().to_string());
    }
    assert_eq!(ids.iter().collect::<HashSet<_>>().len(), 50);
    for id in &ids {
        let j = api.wait_terminal(id).await;
        assert_eq!(j["state"], "succeeded", "{j:#}");
    }
    // Cursor pagination over all of them, newest first, no duplicates.
    let mut seen = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let q = match &cursor {
            Some(c) => format!("/v1/jobs?state=succeeded&limit=7&cursor={c}"),
            None => "/v1/jobs?state=succeeded&limit=7".to_string(),
        };
        let page = api.get(&q).await.json();
        for j in page["jobs"].as_array().unwrap() {
            seen.push(j["id"].as_str().unwrap().to_string());
        }
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_string()),
            None => break,
        }
    }
    assert_eq!(seen.len(), 50);
    let mut sorted = seen.clone();
    sorted.sort();
    sorted.reverse();
    assert_eq!(seen, sorted, "newest first");
    assert_eq!(seen.iter().collect::<HashSet<_>>(), ids.iter().collect::<HashSet<_>>());
    let m = String::from_utf8(api.get("/metrics").await.body).unwrap();
    assert!(m.contains("meshmend_jobs{state=\"succeeded\"} 50"), "{m}");
    assert!(m.contains("meshmend_uploads_total{outcome=\"accepted\"} 50"), "{m}");
    api.assert_no_5xx();
    srv.stop().await;
}

async fn queue_depth_limit_answers_503_with_retry_after(db: Db) {
    let srv = InProcess::start_db(&db, |a| {
        a.workers = Some(1);
        a.max_queue_depth = 1;
        a.debug_stage_delay_ms = 1000;
    })
    .await;
    let api = Api::new(&srv.base);
    let body = to_ply(&grid_with_holes(8, &[(2, 2, 2)]));
    let a = api.submit(body.clone(), "a.ply", Some(SMOOTH)).await.json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    api.poll_until(&a, "running", |j| j["state"] == "running").await;
    let key = [("idempotency-key", "b-upload")];
    let b = api.submit_with(body.clone(), "b.ply", Some(SMOOTH), &key).await;
    assert_eq!(b.status, 202);
    let c = api.submit(body.clone(), "c.ply", Some(SMOOTH)).await;
    let p = c.assert_problem(503, "queue-full");
    assert!(p["retry_after"].as_u64().is_some());
    assert!(c.header("retry-after").is_some());
    // A retry of the accepted upload is answered with its job, full queue or not.
    let again = api.submit_with(body.clone(), "b.ply", Some(SMOOTH), &key).await;
    assert_eq!(again.status, 202, "{}", String::from_utf8_lossy(&again.body));
    assert_eq!(again.json()["id"], b.json()["id"]);
    assert_eq!(again.header("idempotent-replayed").as_deref(), Some("true"));
    // 503 is the intended backpressure answer here, not a server error; clear it.
    api.statuses.lock().unwrap().clear();
    for id in [a, b.json()["id"].as_str().unwrap().to_string()] {
        assert_eq!(api.delete(&format!("/v1/jobs/{id}")).await.status / 100, 2);
    }
    api.assert_no_5xx();
    srv.stop().await;
}

fn killed_server_restarts_and_finishes_the_job(db: Db) {
    let dir = tempfile::tempdir().unwrap();
    let env = [("MESHMEND_LEASE_SECONDS", "3"), ("MESHMEND_DEBUG_STAGE_DELAY_MS", "700")];
    let server = ChildServer::start_env(dir.path(), &with_db(&db, &env));
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    let mesh = holes_grid();
    let id = rt.block_on(async {
        let api = Api::new(&server.base);
        let r = api.submit(to_ply(&mesh), "k.ply", Some(SMOOTH)).await;
        assert_eq!(r.status, 202);
        let id = r.json()["id"].as_str().unwrap().to_string();
        api.poll_until(&id, "running", |j| j["state"] == "running").await;
        id
    });
    server.kill9();

    let server = ChildServer::start_env(dir.path(), &with_db(&db, &[("MESHMEND_LEASE_SECONDS", "3")]));
    rt.block_on(async {
        let api = Api::new(&server.base);
        let j = api.wait_terminal(&id).await;
        assert_eq!(j["state"], "succeeded", "{j:#}");
        assert_eq!(j["attempt"], 2, "the second attempt finished it");
        let r = api.get(&format!("/v1/jobs/{id}/result")).await;
        assert_eq!(r.status, 200);
        check_filled(&r.body, Format::Ply, &mesh);
        api.assert_no_5xx();
    });
    assert!(server.terminate(), "clean exit on SIGTERM");
}

fn sigterm_hands_the_running_job_back(db: Db) {
    let dir = tempfile::tempdir().unwrap();
    let env = [("MESHMEND_SHUTDOWN_GRACE_SECONDS", "0"), ("MESHMEND_DEBUG_STAGE_DELAY_MS", "3000")];
    let server = ChildServer::start_env(dir.path(), &with_db(&db, &env));
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    let id = rt.block_on(async {
        let api = Api::new(&server.base);
        let r = api.submit(to_ply(&holes_grid()), "t.ply", Some(SMOOTH)).await;
        let id = r.json()["id"].as_str().unwrap().to_string();
        api.poll_until(&id, "running", |j| j["state"] == "running").await;
        id
    });
    assert!(server.terminate(), "clean exit on SIGTERM");

    let server = ChildServer::start_env(dir.path(), &with_db(&db, &[]));
    rt.block_on(async {
        let api = Api::new(&server.base);
        let j = api.get(&format!("/v1/jobs/{id}")).await.json();
        assert!(matches!(j["state"].as_str(), Some("queued" | "running" | "succeeded")), "{j:#}");
        let j = api.wait_terminal(&id).await;
        assert_eq!(j["state"], "succeeded", "{j:#}");
        assert_eq!(j["attempt"], 1, "a handed-back attempt does not count");
        api.assert_no_5xx();
    });
}

/// Every route of the router is in openapi.yaml and every operation of openapi.yaml is
/// served (checked both from the route table and against the live server).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn routes_match_openapi() {
    let spec = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml")).unwrap();
    assert_eq!(spec, meshmend::service::api::OPENAPI_YAML, "the served spec is the file");
    // `paths:` entries are at two spaces, operations at four (this file's layout).
    let mut in_paths = false;
    let mut path = String::new();
    let mut spec_ops = HashSet::new();
    for line in spec.lines() {
        if !line.starts_with(' ') && !line.is_empty() {
            in_paths = line.trim_end() == "paths:";
            continue;
        }
        if !in_paths {
            continue;
        }
        if let Some(p) = line.strip_prefix("  ").filter(|l| !l.starts_with(' ')) {
            path = p.trim_end().trim_end_matches(':').trim_matches('"').trim_matches('\'').to_string();
        } else if let Some(m) = line.strip_prefix("    ").filter(|l| !l.starts_with(' ')) {
            let m = m.trim_end().trim_end_matches(':');
            if ["get", "put", "post", "delete", "patch", "head", "options", "trace"].contains(&m) {
                spec_ops.insert((path.clone(), m.to_string()));
            }
        }
    }
    let routes: HashSet<(String, String)> = meshmend::service::api::route_table().into_iter().collect();
    let missing_in_spec: Vec<_> = routes.difference(&spec_ops).collect();
    let missing_in_router: Vec<_> = spec_ops.difference(&routes).collect();
    assert!(missing_in_spec.is_empty(), "served but not in openapi.yaml: {missing_in_spec:?}");
    assert!(
        missing_in_router.is_empty(),
        "in openapi.yaml but not served: {missing_in_router:?}"
    );

    let srv = InProcess::start(|_| {}).await;
    let api = Api::new(&srv.base);
    for (path, method) in &spec_ops {
        let url = format!("{}{}", srv.base, path.replace("{id}", "0190b1d2-0000-7000-8000-000000000000"));
        let m = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
        let r = api.send(&format!("{method} {path}"), api.http.request(m, url)).await;
        assert_ne!(r.status, 405, "{method} {path}");
        if r.status == 404 {
            // Only "no such job" may be a 404, never "no such route".
            let p = r.json();
            assert!(p["detail"].as_str().unwrap().starts_with("no job"), "{method} {path}: {p}");
        }
    }
    api.assert_no_5xx();
    srv.stop().await;
}

async fn health_readiness_metrics_and_healthcheck(db: Db) {
    let srv = InProcess::start_db(&db, |_| {}).await;
    let api = Api::new(&srv.base);
    assert_eq!(api.get("/healthz").await.json()["status"], "ok");
    assert_eq!(api.get("/readyz").await.json()["status"], "ready");
    let m = api.get("/metrics").await;
    assert!(m.header("content-type").unwrap().starts_with("text/plain"));
    let text = String::from_utf8(m.body).unwrap();
    for needle in [
        "meshmend_jobs{state=\"queued\"} 0",
        "meshmend_queue_depth 0",
        "meshmend_upload_bytes_total",
    ] {
        assert!(text.contains(needle), "{needle} missing from:\n{text}");
    }
    let base = srv.base.clone();
    let ok = tokio::task::spawn_blocking(move || meshmend::service::healthcheck(&format!("{base}/healthz")))
        .await
        .unwrap();
    assert!(ok.is_ok(), "{ok:?}");
    let bad = tokio::task::spawn_blocking(|| meshmend::service::healthcheck("http://127.0.0.1:9/healthz"))
        .await
        .unwrap();
    assert!(bad.is_err());
    api.assert_no_5xx();
    srv.stop().await;
}

async fn finished_results_expire(db: Db) {
    let srv = InProcess::start_db(&db, |a| {
        a.result_ttl_seconds = 1;
        a.lease_seconds = 1;
    })
    .await;
    let api = Api::new(&srv.base);
    let body = to_ply(&grid_with_holes(8, &[(2, 2, 2)]));
    let id = api.submit(body, "e.ply", Some(SMOOTH)).await.json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let j = api.wait_terminal(&id).await;
    assert_eq!(j["state"], "succeeded", "{j:#}");
    let j = api.poll_until(&id, "expired", |j| j["files_deleted"] == true).await;
    assert!(j["result"].is_null());
    api.get(&format!("/v1/jobs/{id}/result")).await.assert_problem(410, "result-gone");
    assert!(!blob_dir(srv.dir.path(), &id).exists());
    api.assert_no_5xx();
    srv.stop().await;
}

/// Uploads above the inline-validation size are only sniffed at submission; the worker reads
/// them, records the input summary, and fails a bad one with the reason (no retry).
async fn large_uploads_are_validated_by_the_worker(db: Db) {
    let srv = InProcess::start_db(&db, |a| a.inline_validation_bytes = 0).await;
    let api = Api::new(&srv.base);
    let mesh = grid_with_holes(10, &[(3, 3, 2)]);
    let r = api.submit(to_ply(&mesh), "late.ply", Some(SMOOTH)).await;
    assert_eq!(r.status, 202);
    let job = r.json();
    // Not validated at submission; a fast worker may already have claimed (and read) it by
    // the time the answer is written, so only a still-queued job must show `false`.
    if job["state"] == "queued" {
        assert_eq!(job["input"]["validated"], false, "{job:#}");
    }
    let id = job["id"].as_str().unwrap().to_string();
    let done = api.wait_terminal(&id).await;
    assert_eq!(done["state"], "succeeded", "{done:#}");
    assert_eq!(done["input"]["validated"], true);
    assert_eq!(done["input"]["holes"], 1);

    // Not a mesh at all is still caught at submission (format sniffing).
    api.submit(b"garbage".to_vec(), "g.ply", None)
        .await
        .assert_problem(415, "unsupported-format");
    // A truncated PLY passes the sniff; the worker fails the job with the reason.
    let full = to_ply(&mesh);
    let cut = full[..full.len() * 2 / 3].to_vec();
    let r = api.submit(cut, "cut.ply", Some(SMOOTH)).await;
    assert_eq!(r.status, 202);
    let id = r.json()["id"].as_str().unwrap().to_string();
    let done = api.wait_terminal(&id).await;
    assert_eq!(done["state"], "failed", "{done:#}");
    assert_eq!(done["attempt"], 1, "a bad mesh is not retried");
    assert_eq!(done["error"]["code"], "invalid-mesh", "{done:#}");
    assert_eq!(done["error"]["status"], 422);
    api.get(&format!("/v1/jobs/{id}/result")).await.assert_problem(409, "no-result");
    assert!(!blob_dir(srv.dir.path(), &id).exists(), "a failed job's files are deleted");
    api.assert_no_5xx();
    srv.stop().await;
}

/// With one attempt allowed, a crash mid-job fails the job with `attempts-exhausted` once
/// its lease expires: it never stays `running` forever.
fn crash_with_no_attempts_left_fails_the_job_with_the_reason(db: Db) {
    let dir = tempfile::tempdir().unwrap();
    let env = [
        ("MESHMEND_LEASE_SECONDS", "3"),
        ("MESHMEND_MAX_ATTEMPTS", "1"),
        ("MESHMEND_DEBUG_STAGE_DELAY_MS", "2000"),
    ];
    let server = ChildServer::start_env(dir.path(), &with_db(&db, &env));
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    let id = rt.block_on(async {
        let api = Api::new(&server.base);
        let r = api.submit(to_ply(&holes_grid()), "x.ply", Some(SMOOTH)).await;
        let id = r.json()["id"].as_str().unwrap().to_string();
        api.poll_until(&id, "running", |j| j["state"] == "running").await;
        id
    });
    server.kill9();
    let server = ChildServer::start_env(dir.path(), &with_db(&db, &[("MESHMEND_LEASE_SECONDS", "3")]));
    rt.block_on(async {
        let api = Api::new(&server.base);
        let j = api.wait_terminal(&id).await;
        assert_eq!(j["state"], "failed", "{j:#}");
        assert_eq!(j["error"]["code"], "attempts-exhausted", "{j:#}");
        assert!(j["error"]["detail"].as_str().unwrap().contains("lease expired"));
        api.assert_no_5xx();
    });
}

/// openapi.yaml's `FillParams` names every field the Rust parameters have (the fill's
/// parameters grow; the contract must follow). Checked on the serialized defaults.
#[test]
fn openapi_fill_params_cover_every_field() {
    let spec = meshmend::service::api::OPENAPI_YAML;
    // The schema's lines: from `    FillParams:` to the next schema (4 spaces) or section (2).
    let block: Vec<&str> = spec
        .lines()
        .skip_while(|l| *l != "    FillParams:")
        .skip(1)
        .take_while(|l| l.is_empty() || l.starts_with("     "))
        .collect();
    assert!(!block.is_empty(), "FillParams schema not found");
    let defaults = serde_json::to_value(meshmend::fill::FillParams::default()).unwrap();
    fn keys(v: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
        if let serde_json::Value::Object(m) = v {
            for (k, v) in m {
                out.push(format!("{prefix}{k}"));
                keys(v, &format!("{prefix}{k}."), out);
            }
        }
    }
    let mut all = Vec::new();
    keys(&defaults, "", &mut all);
    let names: HashSet<String> = block
        .iter()
        .filter_map(|l| l.trim_start().strip_suffix(':'))
        .map(|s| s.to_string())
        .collect();
    let missing: Vec<_> = all.iter().filter(|k| !names.contains(k.rsplit('.').next().unwrap())).collect();
    assert!(missing.is_empty(), "FillParams fields missing from openapi.yaml: {missing:?}");
}

/// With a grace period longer than the job, SIGTERM lets the running job finish before the
/// process exits.
fn sigterm_lets_a_running_job_finish_within_the_grace_period(db: Db) {
    let dir = tempfile::tempdir().unwrap();
    let env = [("MESHMEND_SHUTDOWN_GRACE_SECONDS", "60"), ("MESHMEND_DEBUG_STAGE_DELAY_MS", "1000")];
    let server = ChildServer::start_env(dir.path(), &with_db(&db, &env));
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    let id = rt.block_on(async {
        let api = Api::new(&server.base);
        let r = api.submit(to_ply(&holes_grid()), "g.ply", Some(SMOOTH)).await;
        let id = r.json()["id"].as_str().unwrap().to_string();
        api.poll_until(&id, "running", |j| j["state"] == "running").await;
        // While the job finishes, the API still answers: readiness fails, uploads are turned
        // away with a reason, and the job can be polled.
        server.send_sigterm();
        let mut ready = 200;
        for _ in 0..200 {
            ready = api.get("/readyz").await.status;
            if ready == 503 {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        }
        assert_eq!(ready, 503, "/readyz still ready after SIGTERM");
        let p = api
            .submit(to_ply(&holes_grid()), "late.ply", Some(SMOOTH))
            .await
            .assert_problem(503, "shutting-down");
        assert!(p["retry_after"].as_u64().is_some(), "{p}");
        let j = api.get(&format!("/v1/jobs/{id}")).await.json();
        assert_eq!(j["state"], "running", "{j:#}");
        id
    });
    assert!(server.wait(), "clean exit on SIGTERM");
    let server = ChildServer::start_env(dir.path(), &with_db(&db, &[]));
    rt.block_on(async {
        let api = Api::new(&server.base);
        let j = api.get(&format!("/v1/jobs/{id}")).await.json();
        assert_eq!(j["state"], "succeeded", "finished before the exit: {j:#}");
        assert_eq!(j["attempt"], 1);
    });
}

/// A 160 MiB upload streams to disk: the server's peak memory stays far below the file size.
#[test]
fn big_upload_does_not_grow_server_memory() {
    let dir = tempfile::tempdir().unwrap();
    // The worker rejects it from the header at once (vertex limit), so only the upload counts.
    let env = [("MESHMEND_MAX_VERTICES", "1000")];
    let server = ChildServer::start(dir.path(), &env);
    let pid = server.child.id();
    let vertices: u64 = 14_000_000; // 12 bytes each: 168 MB
    let header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n"
    );
    let total = header.len() as u64 + vertices * 12;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let api = Api::new(&server.base);
        let chunk = bytes::Bytes::from(vec![0u8; 1 << 20]);
        let body_len = vertices * 12;
        let chunks = body_len.div_ceil(1 << 20);
        let head = futures::stream::once(futures::future::ready(Ok::<_, std::io::Error>(bytes::Bytes::from(header))));
        let data = futures::stream::iter((0..chunks).map(move |i| {
            let n = if i + 1 == chunks {
                (body_len - i * (1 << 20)) as usize
            } else {
                1 << 20
            };
            Ok::<_, std::io::Error>(chunk.slice(..n))
        }));
        use futures::StreamExt;
        let body = reqwest::Body::wrap_stream(head.chain(data));
        let part = reqwest::multipart::Part::stream_with_length(body, total).file_name("big.ply");
        let form = reqwest::multipart::Form::new().part("mesh", part);
        let r = api
            .send("POST big", api.http.post(format!("{}/v1/jobs", api.base)).multipart(form))
            .await;
        assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
        let j = r.json();
        assert_eq!(j["input"]["bytes"], total);
        assert_eq!(j["input"]["validated"], false, "above the inline-validation size");
        let id = j["id"].as_str().unwrap().to_string();
        let done = api.wait_terminal(&id).await;
        assert_eq!(done["state"], "failed");
        assert_eq!(done["error"]["code"], "mesh-too-large", "{done:#}");
        api.assert_no_5xx();
    });
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    if let Some(kb) = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
    {
        assert!(kb < 64 * 1024, "server peak RSS {kb} kB during a {} MB upload", total >> 20);
    }
}

/// The job store's lease and fencing rules, on the store directly (the PostgreSQL store will
/// have to pass the same): a worker whose lease was reaped and re-claimed cannot record its
/// outcome; the current one can; a handed-back attempt does not count.
async fn store_fences_stale_attempts(db: Db) {
    use meshmend::service::store::{self, Finish, Heartbeat, Insert, NewJob};
    let dir = tempfile::tempdir().unwrap();
    let url = db
        .url()
        .unwrap_or_else(|| format!("sqlite://{}", dir.path().join("jobs.db").display()));
    let s = store::open(&url).await.unwrap();
    let inserted = |r: Insert| matches!(r, Insert::Inserted);
    let new = |id: &str| NewJob {
        id: id.into(),
        params: "{}".into(),
        input_key: format!("jobs/{id}/input.ply"),
        input_name: None,
        input_format: "ply".into(),
        input_bytes: 1,
        input_summary: None,
        max_attempts: 3,
        now: 1_000,
        owner: "portal".into(),
        idempotency_key: None,
        request_fingerprint: None,
        max_active: 0,
    };
    let id = "0190b1d2-0000-7000-8000-000000000001";
    assert!(inserted(s.insert(new(id), 10).await.unwrap()));
    let c1 = s.claim(2_000, "w1", 1_000).await.unwrap().unwrap();
    assert_eq!((c1.id.as_str(), c1.attempt), (id, 1));
    assert!(s.claim(2_000, "w2", 1_000).await.unwrap().is_none(), "claimed once");
    assert_eq!(
        s.heartbeat(id, 1, 2_500, 1_000, Some("load"), 0.1).await.unwrap(),
        Heartbeat::Continue
    );
    // w1 stalls; its lease (renewed to 3_500) expires and the reaper queues the job again.
    assert!(s.reap(3_000, 0, "x").await.unwrap().is_empty());
    assert_eq!(s.get(id).await.unwrap().unwrap().state, "running");
    assert!(s.reap(4_000, 0, "x").await.unwrap().is_empty(), "re-queued, not terminal");
    assert_eq!(s.get(id).await.unwrap().unwrap().state, "queued");
    let c2 = s.claim(4_100, "w2", 1_000).await.unwrap().unwrap();
    assert_eq!(c2.attempt, 2);
    // The stale worker is fenced out of every write.
    assert_eq!(s.heartbeat(id, 1, 4_200, 1_000, None, 0.5).await.unwrap(), Heartbeat::Lost);
    let ok = |k: &str| Finish::Succeeded {
        result_key: k.into(),
        result_format: "ply".into(),
        result_bytes: 1,
        report: "{}".into(),
        stage_seconds: "{}".into(),
    };
    assert!(!s.finish(id, 1, 4_300, 10, ok("stale")).await.unwrap());
    assert!(s.finish(id, 2, 4_400, 10, ok("fresh")).await.unwrap());
    let j = s.get(id).await.unwrap().unwrap();
    assert_eq!(
        (j.state.as_str(), j.result_key.as_deref(), j.expires_at),
        ("succeeded", Some("fresh"), Some(4_410))
    );

    // Hand-back at shutdown: the attempt is given back.
    let id2 = "0190b1d2-0000-7000-8000-000000000002";
    assert!(inserted(s.insert(new(id2), 10).await.unwrap()));
    let c = s.claim(5_000, "w1", 1_000).await.unwrap().unwrap();
    assert_eq!(c.attempt, 1);
    assert!(s.finish(id2, 1, 5_100, 10, Finish::Release).await.unwrap());
    assert_eq!(s.claim(5_200, "w1", 1_000).await.unwrap().unwrap().attempt, 1);
    // A cancel request reaches the running worker through its heartbeat, and blocks success.
    assert!(matches!(
        s.request_cancel(id2, 5_300, 10).await.unwrap(),
        store::Cancel::Requested(_)
    ));
    assert_eq!(
        s.heartbeat(id2, 1, 5_400, 1_000, None, 0.2).await.unwrap(),
        Heartbeat::CancelRequested
    );
    assert!(!s.finish(id2, 1, 5_500, 10, ok("late")).await.unwrap());
    assert!(s.finish(id2, 1, 5_500, 10, Finish::Canceled).await.unwrap());
    assert_eq!(s.get(id2).await.unwrap().unwrap().state, "canceled");
    // Queue depth is enforced by the insert itself.
    assert!(inserted(s.insert(new("0190b1d2-0000-7000-8000-000000000003"), 1).await.unwrap()));
    assert!(matches!(
        s.insert(new("0190b1d2-0000-7000-8000-000000000004"), 1).await.unwrap(),
        Insert::QueueFull
    ));
    assert_eq!(s.count_queued().await.unwrap(), 1);

    // An idempotency key is unique per owner: the second insert returns the first job.
    let keyed = |id: &str, owner: &str| NewJob {
        owner: owner.into(),
        idempotency_key: Some("k-1".into()),
        request_fingerprint: Some("f".into()),
        ..new(id)
    };
    let a = "0190b1d2-0000-7000-8000-00000000000a";
    assert!(inserted(s.insert(keyed(a, "lab"), 10).await.unwrap()));
    match s.insert(keyed("0190b1d2-0000-7000-8000-00000000000b", "lab"), 10).await.unwrap() {
        Insert::Existing(j) => assert_eq!((j.id.as_str(), j.owner.as_str()), (a, "lab")),
        other => panic!("expected the first job, got {other:?}"),
    }
    // Another owner may use the same key.
    assert!(inserted(
        s.insert(keyed("0190b1d2-0000-7000-8000-00000000000c", "portal"), 10).await.unwrap()
    ));
    // The per-owner limit of active jobs.
    let limited = |id: &str| NewJob {
        owner: "lab".into(),
        max_active: 2,
        ..new(id)
    };
    assert!(inserted(
        s.insert(limited("0190b1d2-0000-7000-8000-00000000000d"), 10).await.unwrap()
    ));
    assert!(matches!(
        s.insert(limited("0190b1d2-0000-7000-8000-00000000000e"), 10).await.unwrap(),
        Insert::TooManyActive
    ));
    // Listing by owner.
    let lab = s.list(Some("lab"), None, None, 10).await.unwrap();
    assert_eq!(lab.len(), 2);
    assert!(lab.iter().all(|j| j.owner == "lab"));
    assert_eq!(s.list(None, None, None, 100).await.unwrap().len(), 6);

    // Two workers racing for the queue never get the same job.
    let fresh = if db.url().is_some() {
        store::open(&url).await.unwrap()
    } else {
        s.clone()
    };
    let mut claimed = HashSet::new();
    loop {
        let (x, y) = tokio::join!(s.claim(9_000, "w1", 1_000), fresh.claim(9_000, "w2", 1_000));
        let got: Vec<_> = [x.unwrap(), y.unwrap()].into_iter().flatten().collect();
        if got.is_empty() {
            break;
        }
        for c in got {
            assert!(claimed.insert(c.id.clone()), "{} claimed twice", c.id);
        }
    }
    assert_eq!(claimed.len(), 4, "every queued job claimed once");

    // A retried attempt's error does not outlive the attempt that succeeds.
    let retry = || Finish::Retry {
        error: r#"{"code":"internal"}"#.into(),
        run_at: 10_200,
    };
    let r = "0190b1d2-0000-7000-8000-000000000010";
    assert!(inserted(s.insert(new(r), 10).await.unwrap()));
    assert_eq!(s.claim(10_000, "w1", 1_000).await.unwrap().unwrap().id, r);
    assert!(s.finish(r, 1, 10_100, 10, retry()).await.unwrap());
    let j = s.get(r).await.unwrap().unwrap();
    assert_eq!((j.state.as_str(), j.error.is_some()), ("queued", true));
    assert_eq!(s.claim(10_300, "w1", 1_000).await.unwrap().unwrap().attempt, 2);
    assert!(s.finish(r, 2, 10_400, 10, ok("second")).await.unwrap());
    let j = s.get(r).await.unwrap().unwrap();
    assert_eq!((j.state.as_str(), j.error.as_deref()), ("succeeded", None));
    // Once a cancel is requested, a retryable failure is refused (the worker then ends the job
    // canceled) instead of queueing the job to run again.
    let rc = "0190b1d2-0000-7000-8000-000000000011";
    assert!(inserted(s.insert(new(rc), 10).await.unwrap()));
    assert_eq!(s.claim(11_000, "w1", 1_000).await.unwrap().unwrap().id, rc);
    assert!(matches!(
        s.request_cancel(rc, 11_100, 10).await.unwrap(),
        store::Cancel::Requested(_)
    ));
    assert!(!s.finish(rc, 1, 11_200, 10, retry()).await.unwrap(), "retry after a cancel request");
    assert_eq!(s.get(rc).await.unwrap().unwrap().state, "running");
    assert!(s.finish(rc, 1, 11_200, 10, Finish::Canceled).await.unwrap());
    let j = s.get(rc).await.unwrap().unwrap();
    assert_eq!((j.state.as_str(), j.error.as_deref()), ("canceled", None));
}

const PORTAL: &str = "portal-token-0123456789";
const LAB: &str = "lab-service-token-0123456789";
const ADMIN: &str = "admin-token-0123456789";

fn keys(a: &mut meshmend::service::ServeArgs) {
    a.api_keys = Some(format!("portal:{PORTAL},lab-service:{LAB}:active=1:upload=200k,admin:{ADMIN}"));
}

/// API keys: no or a wrong key is 401 problem+json; a job belongs to the key that created it
/// (another key gets 404 on every route, and does not see it in the list); the admin sees all;
/// per-key limits (active jobs, upload size).
async fn api_keys_separate_tenants(db: Db) {
    let srv = InProcess::start_db(&db, |a| {
        keys(a);
        a.workers = Some(1);
        a.debug_stage_delay_ms = 300;
    })
    .await;
    let anon = Api::new(&srv.base);
    let portal = anon.with_token(PORTAL);
    let lab = anon.with_token(LAB);
    let admin = anon.with_token(ADMIN);
    let body = to_ply(&grid_with_holes(8, &[(2, 2, 2)]));

    let r = anon.submit(body.clone(), "a.ply", Some(SMOOTH)).await;
    let p = r.assert_problem(401, "unauthorized");
    assert!(r.header("www-authenticate").unwrap().starts_with("Bearer"), "{p}");
    anon.get("/v1/jobs").await.assert_problem(401, "unauthorized");
    anon.with_token("not-a-key-0123456789")
        .get("/v1/jobs")
        .await
        .assert_problem(401, "unauthorized");
    let r = anon.get_with("/v1/jobs", &[("authorization", &format!("Basic {PORTAL}"))]).await;
    r.assert_problem(401, "unauthorized");
    // Operations endpoints stay open.
    assert_eq!(anon.get("/healthz").await.status, 200);
    assert_eq!(anon.get("/openapi.yaml").await.status, 200);

    let r = portal.submit(body.clone(), "p.ply", Some(SMOOTH)).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let pid = r.json()["id"].as_str().unwrap().to_string();
    let r = lab.submit(body.clone(), "l.ply", Some(SMOOTH)).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let lid = r.json()["id"].as_str().unwrap().to_string();
    // lab-service may have one active job: a second is 429 with Retry-After.
    let r = lab.submit(body.clone(), "l2.ply", Some(SMOOTH)).await;
    r.assert_problem(429, "too-many-jobs");
    assert!(r.header("retry-after").is_some());
    // lab-service's uploads are limited to 200 KiB.
    lab.submit(vec![b'#'; 300 << 10], "big.obj", None)
        .await
        .assert_problem(413, "upload-too-large");

    // Another tenant's job does not exist for you.
    for path in [format!("/v1/jobs/{pid}"), format!("/v1/jobs/{pid}/result")] {
        lab.get(&path).await.assert_problem(404, "not-found");
    }
    lab.delete(&format!("/v1/jobs/{pid}")).await.assert_problem(404, "not-found");
    portal.get(&format!("/v1/jobs/{lid}")).await.assert_problem(404, "not-found");
    let mine = portal.get("/v1/jobs").await.json();
    let ids: Vec<_> = mine["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(ids, vec![pid.clone()]);
    // The admin sees both.
    let all = admin.get("/v1/jobs").await.json();
    assert_eq!(all["jobs"].as_array().unwrap().len(), 2);
    assert_eq!(admin.get(&format!("/v1/jobs/{lid}")).await.status, 200);
    for (api, id) in [(&portal, &pid), (&lab, &lid)] {
        let j = api.wait_terminal(id).await;
        assert_eq!(j["state"], "succeeded", "{j:#}");
        assert_eq!(api.get(&format!("/v1/jobs/{id}/result")).await.status, 200);
    }
    assert_eq!(admin.get(&format!("/v1/jobs/{pid}/result")).await.status, 200);
    // The job finished, so lab-service may submit again.
    assert_eq!(lab.submit(body.clone(), "l3.ply", Some(SMOOTH)).await.status, 202);
    for a in [&anon, &portal, &lab, &admin] {
        a.assert_no_5xx();
    }
    srv.stop().await;
}

/// Overwrites a job's stored request fingerprint, as an older release would have written it.
async fn set_request_fingerprint(db: &Db, data_dir: &std::path::Path, id: &str, fingerprint: &str) {
    use sqlx::Connection;
    let sql = "UPDATE jobs SET request_fingerprint = $1 WHERE id = $2";
    let updated = match db {
        Db::Sqlite => {
            let url = format!("sqlite://{}", data_dir.join("meshmend.db").display());
            let mut c = sqlx::SqliteConnection::connect(&url).await.unwrap();
            sqlx::query(sql)
                .bind(fingerprint)
                .bind(id)
                .execute(&mut c)
                .await
                .unwrap()
                .rows_affected()
        }
        Db::Postgres(url) => {
            let mut c = sqlx::PgConnection::connect(url).await.unwrap();
            sqlx::query(sql)
                .bind(fingerprint)
                .bind(id)
                .execute(&mut c)
                .await
                .unwrap()
                .rows_affected()
        }
    };
    assert_eq!(updated, 1, "job {id} not found");
}

/// `Idempotency-Key`: a retried submission returns the first job (no second job); the same
/// key with other params is 422; keys are per tenant.
async fn idempotency_key_returns_the_first_job(db: Db) {
    let srv = InProcess::start_db(&db, keys).await;
    let anon = Api::new(&srv.base);
    let portal = anon.with_token(PORTAL);
    let lab = anon.with_token(LAB);
    let body = to_ply(&grid_with_holes(8, &[(2, 2, 2)]));
    let key = [("idempotency-key", "\"scan-0042-upload\"")];
    let first = portal.submit_with(body.clone(), "s.ply", Some(SMOOTH), &key).await;
    assert_eq!(first.status, 202, "{}", String::from_utf8_lossy(&first.body));
    let id = first.json()["id"].as_str().unwrap().to_string();
    let again = portal.submit_with(body.clone(), "s.ply", Some(SMOOTH), &key).await;
    assert_eq!(again.status, 202);
    assert_eq!(again.json()["id"], id.as_str());
    assert_eq!(again.header("idempotent-replayed").as_deref(), Some("true"));
    assert_eq!(again.header("location").unwrap(), format!("/v1/jobs/{id}"));
    // A job stored before params were compared as sent carries the fingerprint of its resolved
    // params: its retry still replays (the stored fingerprint now matches no other rule).
    let legacy = {
        use sha2::Digest;
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        let resolved = serde_json::to_string(&meshmend::fill::FillParams::from_json(SMOOTH).unwrap()).unwrap();
        let (p, m) = (hex(&sha2::Sha256::digest(resolved.as_bytes())), hex(&sha2::Sha256::digest(&body)));
        hex(&sha2::Sha256::digest(format!("params:{p}\nmesh:{m}").as_bytes()))
    };
    set_request_fingerprint(&db, srv.dir.path(), &id, &legacy).await;
    let old = portal.submit_with(body.clone(), "s.ply", Some(SMOOTH), &key).await;
    assert_eq!(old.status, 202, "{}", String::from_utf8_lossy(&old.body));
    assert_eq!(old.json()["id"], id.as_str());
    // The retry is compared on the params as sent, whatever their key order and spacing (not
    // on the resolved params, which a deploy's new defaults would change).
    let spelled = portal
        .submit_with(
            body.clone(),
            "s2.ply",
            Some(r#"{"seam_repair":true, "mode":"smooth"}"#),
            &[("idempotency-key", "k-2")],
        )
        .await;
    assert_eq!(spelled.status, 202);
    let respelled = portal
        .submit_with(
            body.clone(),
            "s2.ply",
            Some("{\n  \"mode\": \"smooth\",\n  \"seam_repair\": true\n}"),
            &[("idempotency-key", "k-2")],
        )
        .await;
    assert_eq!(respelled.status, 202, "{}", String::from_utf8_lossy(&respelled.body));
    assert_eq!(respelled.json()["id"], spelled.json()["id"]);
    assert_eq!(respelled.header("idempotent-replayed").as_deref(), Some("true"));
    // No params part, an empty one and `{}` are the same request.
    let k3 = [("idempotency-key", "k-3")];
    let bare = portal.submit_with(body.clone(), "s3.ply", None, &k3).await;
    assert_eq!(bare.status, 202, "{}", String::from_utf8_lossy(&bare.body));
    for p in [" \n", "{}", "{ }"] {
        let again = portal.submit_with(body.clone(), "s3.ply", Some(p), &k3).await;
        assert_eq!(again.status, 202, "params {p:?}: {}", String::from_utf8_lossy(&again.body));
        assert_eq!(again.json()["id"], bare.json()["id"], "params {p:?}");
    }
    // A number is the value it spells: 4, 4.0 and 40e-1 are one radius.
    let k4 = [("idempotency-key", "k-4")];
    let four = portal
        .submit_with(body.clone(), "s4.ply", Some(r#"{"mode": "smooth", "offset_radius": 4}"#), &k4)
        .await;
    assert_eq!(four.status, 202, "{}", String::from_utf8_lossy(&four.body));
    for r in ["4.0", "40e-1", "4.000"] {
        let p = format!(r#"{{"mode": "smooth", "offset_radius": {r}}}"#);
        let again = portal.submit_with(body.clone(), "s4.ply", Some(&p), &k4).await;
        assert_eq!(again.status, 202, "radius {r}: {}", String::from_utf8_lossy(&again.body));
        assert_eq!(again.json()["id"], four.json()["id"], "radius {r}");
    }
    portal
        .submit_with(body.clone(), "s4.ply", Some(r#"{"mode": "smooth", "offset_radius": 4.5}"#), &k4)
        .await
        .assert_problem(422, "idempotency-key-reused");
    // ... and only on them: an explicit default is another request, though it resolves alike.
    portal
        .submit_with(
            body.clone(),
            "s2.ply",
            Some(r#"{"seam_repair":true, "mode":"smooth", "fairing_continuity": 1}"#),
            &[("idempotency-key", "k-2")],
        )
        .await
        .assert_problem(422, "idempotency-key-reused");
    // Different params (or mesh) under the same key: 422.
    let p = portal
        .submit_with(
            body.clone(),
            "s.ply",
            Some(r#"{"mode": "smooth", "debug_intermediates": true}"#),
            &key,
        )
        .await;
    p.assert_problem(422, "idempotency-key-reused");
    let mut other = body.clone();
    other.extend_from_slice(b"\n");
    portal
        .submit_with(other, "s.ply", Some(SMOOTH), &key)
        .await
        .assert_problem(422, "idempotency-key-reused");
    // Another tenant's key space is its own.
    let theirs = lab.submit_with(body.clone(), "s.ply", Some(SMOOTH), &key).await;
    assert_eq!(theirs.status, 202);
    assert_ne!(theirs.json()["id"], id.as_str());
    // A malformed key is a 400.
    let bad = [("idempotency-key", "")];
    portal
        .submit_with(body.clone(), "s.ply", Some(SMOOTH), &bad)
        .await
        .assert_problem(400, "bad-request");
    assert_eq!(
        portal.get("/v1/jobs").await.json()["jobs"].as_array().unwrap().len(),
        4,
        "four jobs for the portal (one per key)"
    );
    let j = portal.wait_terminal(&id).await;
    assert_eq!(j["state"], "succeeded", "{j:#}");
    // The retry after completion still answers with the (finished) first job.
    let late = portal.submit_with(body.clone(), "s.ply", Some(SMOOTH), &key).await;
    assert_eq!(late.json()["state"], "succeeded");
    portal.assert_no_5xx();
    lab.assert_no_5xx();
    srv.stop().await;
}

/// With no keys the server refuses a non-loopback address and says why; CORS answers the
/// configured origins' preflight.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_keys_means_loopback_only_and_cors_follows_config() {
    let dir = tempfile::tempdir().unwrap();
    let mut a = args(dir.path());
    a.bind = "0.0.0.0:0".parse().unwrap();
    let err = match meshmend::service::start(meshmend::service::Config::from_args(&a).unwrap()).await {
        Ok(_) => panic!("started on 0.0.0.0 without keys"),
        Err(e) => e,
    };
    assert!(err.contains("MESHMEND_API_KEYS") && err.contains("loopback"), "{err}");
    // With keys it may listen anywhere (checked on the wildcard address, reached on loopback).
    keys(&mut a);
    let srv = meshmend::service::start(meshmend::service::Config::from_args(&a).unwrap())
        .await
        .unwrap();
    srv.shutdown().await;

    let srv = InProcess::start(|a| a.cors_origins = Some("https://portal.example.com".into())).await;
    let http = reqwest::Client::new();
    let pre = http
        .request(reqwest::Method::OPTIONS, format!("{}/v1/jobs", srv.base))
        .header("origin", "https://portal.example.com")
        .header("access-control-request-method", "POST")
        .header("access-control-request-headers", "authorization,idempotency-key")
        .send()
        .await
        .unwrap();
    assert!(pre.status().is_success(), "{}", pre.status());
    let h = pre.headers();
    assert_eq!(h["access-control-allow-origin"], "https://portal.example.com");
    let allowed = h["access-control-allow-headers"].to_str().unwrap().to_ascii_lowercase();
    assert!(
        allowed.contains("authorization") && allowed.contains("idempotency-key"),
        "{allowed}"
    );
    let r = http
        .get(format!("{}/v1/jobs", srv.base))
        .header("origin", "https://portal.example.com")
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["access-control-allow-origin"], "https://portal.example.com");
    assert!(
        r.headers()["access-control-expose-headers"]
            .to_str()
            .unwrap()
            .to_ascii_lowercase()
            .contains("location")
    );
    let r = http
        .get(format!("{}/v1/jobs", srv.base))
        .header("origin", "https://evil.example.com")
        .send()
        .await
        .unwrap();
    assert!(r.headers().get("access-control-allow-origin").is_none());
    srv.stop().await;
}

/// Key parsing: names, tokens, limits, admins, and the mistakes that stop the server.
#[test]
fn api_keys_parse_and_verify() {
    use meshmend::service::auth::Keys;
    let k = Keys::parse(
        Some("portal:0123456789abcdef0123, lab-service:fedcba9876543210fedc:active=2:upload=1m"),
        Some("# comment\nadmin:aaaaaaaaaaaaaaaaaaaa\n\nops:bbbbbbbbbbbbbbbbbbbb\n"),
        &["ops".to_string()],
        5,
    )
    .unwrap();
    let p = k.verify("0123456789abcdef0123").unwrap();
    assert_eq!((p.name.as_str(), p.admin, p.max_active, p.max_upload), ("portal", false, 5, None));
    let l = k.verify("fedcba9876543210fedc").unwrap();
    assert_eq!((l.max_active, l.max_upload), (2, Some(1 << 20)));
    assert!(k.verify("aaaaaaaaaaaaaaaaaaaa").unwrap().admin);
    assert!(k.verify("bbbbbbbbbbbbbbbbbbbb").unwrap().admin);
    assert!(k.verify("0123456789abcdef012").is_none());
    assert!(k.verify("").is_none());
    assert!(Keys::parse(Some("x"), None, &[], 0).is_err());
    assert!(Keys::parse(Some("a:short"), None, &[], 0).is_err());
    assert!(Keys::parse(Some("a:0123456789abcdef,b:0123456789abcdef"), None, &[], 0).is_err());
    assert!(Keys::parse(Some("a:0123456789abcdef"), None, &["b".into()], 0).is_err());
    assert!(Keys::parse(None, None, &[], 0).unwrap().is_empty());
}
