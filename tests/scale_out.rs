//! Scale-out: several `meshmend serve` processes (the real binary) on one PostgreSQL queue
//! and one S3-compatible object store (moto on loopback, started by scripts/ci-services.sh).
//! Each replica has its own data folder, so a result read from the other replica can only
//! have come through the shared store.
//!
//! Needs `MESHMEND_TEST_POSTGRES_URL` and `MESHMEND_TEST_S3_ENDPOINT`; each test says it is
//! skipped when one is unset. Every test gets a fresh schema and a fresh bucket.

mod common;

use std::collections::{HashMap, HashSet};
use std::time::{Duration, Instant};

use common::*;
use meshmend::mesh::io::{Format, ReadLimits, read_bytes};

const SMOOTH: &str = r#"{"mode":"smooth"}"#;
const PORTAL: &str = "portal-token-0123456789";
const LAB: &str = "lab-service-token-0123456789";
const ADMIN: &str = "admin-token-0123456789";

/// A fresh schema and bucket, or `None` (skipped, with the reason printed).
async fn shared_services(test: &str) -> Option<(Db, String, String)> {
    let db = Db::postgres(test).await?;
    let endpoint = s3_endpoint(test)?;
    let bucket = create_bucket(&endpoint).await;
    Some((db, endpoint, bucket))
}

/// The environment of one replica: the shared queue and store, keys, and `extra`.
fn replica_env(db: &Db, endpoint: &str, bucket: &str, extra: &[(&str, &str)]) -> Vec<(String, String)> {
    let mut env = s3_env(endpoint, &format!("s3://{bucket}/meshmend"));
    env.push(("MESHMEND_DATABASE_URL".into(), db.url().unwrap()));
    env.push((
        "MESHMEND_API_KEYS".into(),
        format!("portal:{PORTAL},lab-service:{LAB},admin:{ADMIN}"),
    ));
    for (k, v) in extra {
        env.push((k.to_string(), v.to_string()));
    }
    env
}

/// One number from a replica's `/metrics` (0 when the series is absent).
async fn metric(api: &Api, series: &str) -> f64 {
    let text = String::from_utf8(api.get("/metrics").await.body).unwrap();
    text.lines()
        .find_map(|l| l.strip_prefix(series).and_then(|rest| rest.strip_prefix(' ')))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0.0)
}

fn small_mesh() -> Vec<u8> {
    to_ply(&grid_with_holes(10, &[(3, 3, 2)]))
}

/// 40 jobs submitted across two replicas by two tenants: each is done exactly once (one
/// attempt, and the replicas' success counters add up to 40 with both working), each result
/// is readable, identical, from either replica; tenants are kept apart on both replicas,
/// the admin sees all, and an idempotent retry sent to the *other* replica returns the first
/// job.
#[test]
fn two_replicas_share_one_queue_and_one_store() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let Some((db, endpoint, bucket)) = rt.block_on(shared_services("two_replicas_share_one_queue_and_one_store")) else {
        return;
    };
    let extra = [("MESHMEND_LEASE_SECONDS", "5"), ("MESHMEND_DEBUG_STAGE_DELAY_MS", "40")];
    let (da, dbb) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let a = ChildServer::start_env(da.path(), &replica_env(&db, &endpoint, &bucket, &extra));
    let b = ChildServer::start_env(dbb.path(), &replica_env(&db, &endpoint, &bucket, &extra));
    rt.block_on(async {
        let (anon_a, anon_b) = (Api::new(&a.base), Api::new(&b.base));
        let replicas = [anon_a.clone(), anon_b.clone()];
        // Auth holds on both replicas.
        for r in &replicas {
            r.get("/v1/jobs").await.assert_problem(401, "unauthorized");
            r.with_token("wrong-token-0123456789")
                .get("/v1/jobs")
                .await
                .assert_problem(401, "unauthorized");
        }
        let body = small_mesh();
        let mut tasks = Vec::new();
        for i in 0..40usize {
            let token = if i % 4 < 2 { PORTAL } else { LAB };
            let api = replicas[i % 2].with_token(token);
            let body = body.clone();
            tasks.push(tokio::spawn(async move {
                let r = api.submit(body, &format!("m{i}.ply"), Some(SMOOTH)).await;
                assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
                (i, r.json()["id"].as_str().unwrap().to_string())
            }));
        }
        let mut jobs: Vec<(usize, String)> = Vec::new();
        for t in tasks {
            jobs.push(t.await.unwrap());
        }
        assert_eq!(jobs.iter().map(|(_, id)| id).collect::<HashSet<_>>().len(), 40);

        let mut first_bytes: HashMap<String, Vec<u8>> = HashMap::new();
        for (i, id) in &jobs {
            let (token, other) = if i % 4 < 2 { (PORTAL, LAB) } else { (LAB, PORTAL) };
            // Poll on the replica it was *not* submitted to.
            let reader = replicas[(i + 1) % 2].with_token(token);
            let j = reader.wait_terminal(id).await;
            assert_eq!(j["state"], "succeeded", "{j:#}");
            assert_eq!(j["attempt"], 1, "done once: {j:#}");
            assert_eq!(j["owner"], if token == PORTAL { "portal" } else { "lab-service" }, "{j:#}");
            // The result, from both replicas, byte for byte the same.
            let mut got = Vec::new();
            for r in &replicas {
                let res = r.with_token(token).get(&format!("/v1/jobs/{id}/result")).await;
                assert_eq!(res.status, 200, "{}", String::from_utf8_lossy(&res.body));
                got.push(res.body);
            }
            assert_eq!(got[0], got[1], "job {id}: the replicas serve different results");
            read_bytes(&got[0], Some(Format::Ply), &ReadLimits::default()).expect("the result reads back");
            first_bytes.insert(id.clone(), got.swap_remove(0));
            // The other tenant does not see it, on either replica.
            for r in &replicas {
                r.with_token(other)
                    .get(&format!("/v1/jobs/{id}"))
                    .await
                    .assert_problem(404, "not-found");
            }
        }
        // Both replicas worked, and the successes add up to exactly one per job.
        let series = "meshmend_job_attempts_total{outcome=\"succeeded\"}";
        let (na, nb) = (metric(&anon_a, series).await, metric(&anon_b, series).await);
        eprintln!("jobs done by replica A: {na}, by replica B: {nb}");
        assert_eq!(na + nb, 40.0, "every job succeeded exactly once across the replicas");
        assert!(na > 0.0 && nb > 0.0, "both replicas took jobs (A {na}, B {nb})");
        // Each tenant lists its own 20; the admin all 40, from either replica.
        for r in &replicas {
            for t in [PORTAL, LAB] {
                let page = r.with_token(t).get("/v1/jobs?limit=100").await.json();
                assert_eq!(page["jobs"].as_array().unwrap().len(), 20);
            }
            let page = r.with_token(ADMIN).get("/v1/jobs?limit=100").await.json();
            assert_eq!(page["jobs"].as_array().unwrap().len(), 40);
        }

        // An idempotent retry that lands on the other replica returns the first job.
        let key = [("idempotency-key", "portal-upload-7")];
        let first = anon_a
            .with_token(PORTAL)
            .submit_with(body.clone(), "k.ply", Some(SMOOTH), &key)
            .await;
        assert_eq!(first.status, 202);
        let id = first.json()["id"].as_str().unwrap().to_string();
        let again = anon_b
            .with_token(PORTAL)
            .submit_with(body.clone(), "k.ply", Some(SMOOTH), &key)
            .await;
        assert_eq!(again.status, 202);
        assert_eq!(again.json()["id"], id.as_str());
        assert_eq!(again.header("idempotent-replayed").as_deref(), Some("true"));
        let j = anon_b.with_token(PORTAL).wait_terminal(&id).await;
        assert_eq!(j["state"], "succeeded");
        // Deleting on one replica deletes the shared files: the other answers 410.
        assert_eq!(anon_a.with_token(PORTAL).delete(&format!("/v1/jobs/{id}")).await.status, 200);
        anon_b
            .with_token(PORTAL)
            .get(&format!("/v1/jobs/{id}/result"))
            .await
            .assert_problem(410, "result-gone");
        for r in &replicas {
            r.assert_no_5xx();
        }
    });
    drop((a, b));
}

/// A replica killed with SIGKILL mid-job: the other replica's reaper re-queues the job once
/// the lease expires, and its worker finishes it (attempt 2); the result is readable.
#[test]
fn killed_replica_job_is_finished_by_the_other() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let Some((db, endpoint, bucket)) = rt.block_on(shared_services("killed_replica_job_is_finished_by_the_other")) else {
        return;
    };
    let extra = [("MESHMEND_LEASE_SECONDS", "2"), ("MESHMEND_DEBUG_STAGE_DELAY_MS", "1500")];
    let (da, dbb) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let a = ChildServer::start_env(da.path(), &replica_env(&db, &endpoint, &bucket, &extra));
    let b = ChildServer::start_env(dbb.path(), &replica_env(&db, &endpoint, &bucket, &extra));
    let (api_a, api_b) = (Api::new(&a.base), Api::new(&b.base));
    let (id, a_runs_it) = rt.block_on(async {
        let r = api_a
            .with_token(LAB)
            .submit(to_ply(&grid_with_holes(24, &[(4, 4, 3)])), "x.ply", Some(SMOOTH))
            .await;
        assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
        let id = r.json()["id"].as_str().unwrap().to_string();
        api_a.with_token(LAB).poll_until(&id, "running", |j| j["state"] == "running").await;
        // Which replica holds it? The one whose worker is busy.
        for _ in 0..600 {
            let (ba, bb) = (
                metric(&api_a, "meshmend_worker_busy").await,
                metric(&api_b, "meshmend_worker_busy").await,
            );
            if ba + bb >= 1.0 {
                return (id, ba >= 1.0);
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        panic!("no replica reports the running job");
    });
    let (survivor, survivor_dir) = if a_runs_it {
        a.kill9();
        (b, dbb)
    } else {
        b.kill9();
        (a, da)
    };
    eprintln!("killed replica {} while it ran job {id}", if a_runs_it { "A" } else { "B" });
    rt.block_on(async {
        let api = Api::new(&survivor.base).with_token(LAB);
        let j = api.wait_terminal(&id).await;
        assert_eq!(j["state"], "succeeded", "{j:#}");
        assert_eq!(j["attempt"], 2, "the killed attempt counted, the survivor's finished it: {j:#}");
        let r = api.get(&format!("/v1/jobs/{id}/result")).await;
        assert_eq!(r.status, 200);
        read_bytes(&r.body, Some(Format::Ply), &ReadLimits::default()).expect("the result reads back");
        assert_eq!(api.with_token(ADMIN).get(&format!("/v1/jobs/{id}")).await.status, 200);
        api.assert_no_5xx();
    });
    let log = std::fs::read_to_string(survivor_dir.path().join("server.log")).unwrap_or_default();
    assert!(log.contains("lease expired"), "the survivor's reaper re-queued the job:\n{log}");
    drop(survivor);
}

/// A replica that *stalls* (SIGSTOP) mid-job loses its lease; the other takes the job over
/// and finishes it (attempt 2). When the stalled one resumes (SIGCONT), its writes are fenced:
/// it learns the job is no longer its own and discards its work ("lost"); the job keeps the
/// takeover's state and result.
#[test]
fn stalled_replica_cannot_overwrite_the_takeover() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let Some((db, endpoint, bucket)) = rt.block_on(shared_services("stalled_replica_cannot_overwrite_the_takeover")) else {
        return;
    };
    let extra = [("MESHMEND_LEASE_SECONDS", "2"), ("MESHMEND_DEBUG_STAGE_DELAY_MS", "1200")];
    let (da, dbb) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let a = ChildServer::start_env(da.path(), &replica_env(&db, &endpoint, &bucket, &extra));
    let b = ChildServer::start_env(dbb.path(), &replica_env(&db, &endpoint, &bucket, &extra));
    let (api_a, api_b) = (Api::new(&a.base), Api::new(&b.base));
    let signal = |pid: u32, sig: &str| {
        let ok = std::process::Command::new("kill")
            .args([sig, &pid.to_string()])
            .status()
            .map(|s| s.success());
        assert!(matches!(ok, Ok(true)), "kill {sig} {pid}");
    };
    rt.block_on(async {
        let portal = api_a.with_token(PORTAL);
        let r = portal
            .submit(to_ply(&grid_with_holes(24, &[(4, 4, 3)])), "s.ply", Some(SMOOTH))
            .await;
        assert_eq!(r.status, 202);
        let id = r.json()["id"].as_str().unwrap().to_string();
        portal.poll_until(&id, "running", |j| j["state"] == "running").await;
        let mut holder = None;
        for _ in 0..600 {
            let (ba, bb) = (
                metric(&api_a, "meshmend_worker_busy").await,
                metric(&api_b, "meshmend_worker_busy").await,
            );
            if ba + bb >= 1.0 {
                holder = Some(ba >= 1.0);
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let a_holds = holder.expect("no replica reports the running job");
        let (stalled_pid, stalled, other) = if a_holds {
            (a.child.id(), api_a.clone(), api_b.clone())
        } else {
            (b.child.id(), api_b.clone(), api_a.clone())
        };
        signal(stalled_pid, "-STOP");
        let other_portal = other.with_token(PORTAL);
        let j = other_portal.wait_terminal(&id).await;
        assert_eq!(j["state"], "succeeded", "{j:#}");
        assert_eq!(j["attempt"], 2, "{j:#}");
        let before = other_portal.get(&format!("/v1/jobs/{id}/result")).await;
        assert_eq!(before.status, 200);
        signal(stalled_pid, "-CONT");
        // The resumed replica finds its lease gone and drops its attempt.
        let lost = "meshmend_job_attempts_total{outcome=\"lost\"}";
        let mut seen = 0.0;
        for _ in 0..1200 {
            seen = metric(&stalled, lost).await;
            if seen >= 1.0 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
        assert_eq!(seen, 1.0, "the stalled replica recorded its attempt as lost");
        let j2 = stalled.with_token(PORTAL).get(&format!("/v1/jobs/{id}")).await.json();
        assert_eq!(
            (j2["state"].as_str(), j2["attempt"].as_i64()),
            (Some("succeeded"), Some(2)),
            "{j2:#}"
        );
        assert_eq!(j2["result"], j["result"]);
        for api in [&stalled, &other] {
            let after = api.with_token(PORTAL).get(&format!("/v1/jobs/{id}/result")).await;
            assert_eq!(after.status, 200);
            assert!(after.body == before.body, "the result changed after the stalled replica resumed");
        }
        assert_eq!(metric(&stalled, "meshmend_job_attempts_total{outcome=\"succeeded\"}").await, 0.0);
        api_a.assert_no_5xx();
        api_b.assert_no_5xx();
    });
    drop((a, b));
}

/// The object store directly: a 20 MiB file goes up as a multipart upload and comes back
/// streamed, byte for byte; missing keys are NotFound; delete_prefix removes a job folder.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn object_store_streams_big_files_both_ways() {
    use futures::StreamExt;
    use meshmend::service::blobs::{BlobError, BlobStore, ObjectBlobs};
    let Some(endpoint) = s3_endpoint("object_store_streams_big_files_both_ways") else {
        return;
    };
    if std::env::var_os("AWS_ACCESS_KEY_ID").is_none() {
        eprintln!(
            "object_store_streams_big_files_both_ways: skipped: AWS_ACCESS_KEY_ID is unset (scripts/ci-services.sh exports a dummy one)"
        );
        return;
    }
    let bucket = create_bucket(&endpoint).await;
    let dir = tempfile::tempdir().unwrap();
    let store = ObjectBlobs::open(&format!("s3://{bucket}/p/q"), Some(&endpoint), dir.path()).unwrap();
    store.check_writable().await.unwrap();
    let len = 20usize << 20;
    let data: Vec<u8> = (0..len).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    let src = store.scratch_path("big");
    std::fs::write(&src, &data).unwrap();
    let key = "jobs/0190b1d2-0000-7000-8000-0000000000aa/input.ply";
    assert_eq!(store.put_file(key, &src).await.unwrap(), len as u64);
    assert!(!src.exists(), "the scratch file is gone after the upload");
    assert!(store.exists(key).await.unwrap());
    let reader = store.open(key).await.unwrap();
    assert_eq!(reader.len, len as u64);
    let mut back = Vec::with_capacity(len);
    let mut chunks = 0;
    let mut s = reader.stream;
    while let Some(c) = s.next().await {
        back.extend_from_slice(&c.unwrap());
        chunks += 1;
    }
    assert!(back == data, "streamed download differs");
    assert!(chunks > 1, "the download streams in chunks");
    let local = store.local_path(key).await.unwrap();
    assert!(std::fs::read(local.path()).unwrap() == data);
    let p = local.path().to_path_buf();
    drop(local);
    assert!(!p.exists(), "the temporary download is deleted when dropped");
    assert!(matches!(store.open("jobs/nope/input.ply").await, Err(BlobError::NotFound(_))));
    assert!(matches!(store.local_path("jobs/nope/input.ply").await, Err(BlobError::NotFound(_))));
    assert!(matches!(store.open("jobs/../x").await, Err(BlobError::BadKey(_))));
    let listed = store.list_jobs().await.unwrap();
    assert_eq!(
        listed.iter().map(|(id, _)| id.as_str()).collect::<Vec<_>>(),
        vec!["0190b1d2-0000-7000-8000-0000000000aa"]
    );
    store.delete_prefix("jobs/0190b1d2-0000-7000-8000-0000000000aa/").await.unwrap();
    assert!(!store.exists(key).await.unwrap());
    store.delete_prefix("jobs/0190b1d2-0000-7000-8000-0000000000aa/").await.unwrap();
}

/// Jobs per minute of two replicas against one, same workload, same shared services. Not a
/// test (timing): `cargo test --test scale_out -- --ignored --nocapture throughput`.
#[test]
#[ignore]
fn throughput_two_replicas_vs_one() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let jobs: usize = std::env::var("MM_BENCH_JOBS").ok().and_then(|v| v.parse().ok()).unwrap_or(24);
    let workers = std::env::var("MM_BENCH_WORKERS").unwrap_or_else(|_| "1".into());
    // A grid of n × n cells with three holes (n = 120 by default: ~29k faces, a second or so
    // per job on this machine) so that the fill, not the HTTP round trips, dominates.
    let n: usize = std::env::var("MM_BENCH_GRID").ok().and_then(|v| v.parse().ok()).unwrap_or(120);
    let mesh = to_ply(&grid_with_holes(
        n,
        &[(n / 10, n / 10, n / 12), (n / 2, n / 2, n / 10), (3 * n / 4, n / 5, n / 15)],
    ));
    let mut results = Vec::new();
    for replicas in [1usize, 2] {
        let Some((db, endpoint, bucket)) = rt.block_on(shared_services("throughput_two_replicas_vs_one")) else {
            return;
        };
        let dirs: Vec<_> = (0..replicas).map(|_| tempfile::tempdir().unwrap()).collect();
        // Uploads are only sniffed at submission (the worker validates), so that the measure
        // is of the workers, not of the API's inline validation.
        let extra = [
            ("MESHMEND_WORKERS", workers.as_str()),
            ("MESHMEND_LOG", "warn"),
            ("MESHMEND_INLINE_VALIDATION_BYTES", "0"),
        ];
        let servers: Vec<_> = dirs
            .iter()
            .map(|d| ChildServer::start_env(d.path(), &replica_env(&db, &endpoint, &bucket, &extra)))
            .collect();
        let apis: Vec<Api> = servers.iter().map(|s| Api::new(&s.base).with_token(PORTAL)).collect();
        let secs = rt.block_on(async {
            let t0 = Instant::now();
            let mut tasks = Vec::new();
            for i in 0..jobs {
                let (api, mesh) = (apis[i % replicas].clone(), mesh.clone());
                tasks.push(tokio::spawn(async move {
                    let r = api.submit(mesh, "b.ply", Some(SMOOTH)).await;
                    assert_eq!(r.status, 202);
                    r.json()["id"].as_str().unwrap().to_string()
                }));
            }
            let mut ids = Vec::new();
            for t in tasks {
                ids.push(t.await.unwrap());
            }
            let mut run = 0.0;
            for id in &ids {
                let j = apis[0].wait_terminal(id).await;
                assert_eq!(j["state"], "succeeded");
                run += j["timings"]["run_seconds"].as_f64().unwrap_or(0.0);
            }
            eprintln!("  mean run time per job {:.2} s", run / jobs as f64);
            t0.elapsed().as_secs_f64()
        });
        let per_min = jobs as f64 * 60.0 / secs;
        eprintln!("{replicas} replica(s) × {workers} worker(s): {jobs} jobs in {secs:.1} s = {per_min:.1} jobs/min");
        results.push(per_min);
        drop(servers);
    }
    eprintln!("two replicas / one replica = {:.2}×", results[1] / results[0]);
}
