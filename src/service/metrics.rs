//! Prometheus text exposition, by hand (a few counters and histograms do not need a crate).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Upper bounds (seconds) of the duration histograms.
const BUCKETS: [f64; 12] = [0.01, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0];

#[derive(Default, Clone)]
struct Histogram {
    counts: [u64; BUCKETS.len()],
    sum: f64,
    count: u64,
}

impl Histogram {
    fn observe(&mut self, v: f64) {
        for (i, b) in BUCKETS.iter().enumerate() {
            if v <= *b {
                self.counts[i] += 1;
            }
        }
        self.sum += v;
        self.count += 1;
    }

    fn render(&self, out: &mut String, name: &str, labels: &str) {
        let sep = if labels.is_empty() { "" } else { "," };
        for (i, b) in BUCKETS.iter().enumerate() {
            let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"{b}\"}} {}", self.counts[i]);
        }
        let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {}", self.count);
        let braces = if labels.is_empty() {
            String::new()
        } else {
            format!("{{{labels}}}")
        };
        let _ = writeln!(out, "{name}_sum{braces} {}", self.sum);
        let _ = writeln!(out, "{name}_count{braces} {}", self.count);
    }
}

#[derive(Default)]
pub struct Metrics {
    pub upload_bytes: AtomicU64,
    uploads: Mutex<BTreeMap<String, u64>>,
    finished: Mutex<BTreeMap<String, u64>>,
    http: Mutex<BTreeMap<(String, String, u16), u64>>,
    stages: Mutex<BTreeMap<String, Histogram>>,
    jobs: Mutex<Histogram>,
    upload_seconds: Mutex<Histogram>,
}

fn bump<K: Ord>(m: &Mutex<BTreeMap<K, u64>>, k: K) {
    if let Ok(mut m) = m.lock() {
        *m.entry(k).or_default() += 1;
    }
}

impl Metrics {
    /// An upload ended: `outcome` is `accepted` or a problem code.
    pub fn upload(&self, outcome: &str, bytes: u64, seconds: f64) {
        bump(&self.uploads, outcome.to_string());
        self.upload_bytes.fetch_add(bytes, Ordering::Relaxed);
        if let Ok(mut h) = self.upload_seconds.lock() {
            h.observe(seconds);
        }
    }

    /// A job attempt ended with `outcome` (succeeded, failed, canceled, retried, released).
    pub fn job_finished(&self, outcome: &str, seconds: f64) {
        bump(&self.finished, outcome.to_string());
        if let Ok(mut h) = self.jobs.lock() {
            h.observe(seconds);
        }
    }

    pub fn stage(&self, stage: &str, seconds: f64) {
        if let Ok(mut m) = self.stages.lock() {
            m.entry(stage.to_string()).or_default().observe(seconds);
        }
    }

    pub fn http(&self, method: &str, route: &str, status: u16) {
        bump(&self.http, (method.to_string(), route.to_string(), status));
    }

    /// The exposition text; `states` are the job counts from the store.
    pub fn render(&self, states: &[(String, i64)], running_here: usize, workers: usize) -> String {
        let mut out = String::with_capacity(4096);
        out.push_str("# HELP meshmend_jobs Jobs in the store by state.\n# TYPE meshmend_jobs gauge\n");
        for s in super::store::STATES {
            let n = states.iter().find(|(k, _)| k == s).map(|(_, n)| *n).unwrap_or(0);
            let _ = writeln!(out, "meshmend_jobs{{state=\"{s}\"}} {n}");
        }
        let queued = states.iter().find(|(k, _)| k == "queued").map(|(_, n)| *n).unwrap_or(0);
        out.push_str("# HELP meshmend_queue_depth Jobs waiting to be claimed.\n# TYPE meshmend_queue_depth gauge\n");
        let _ = writeln!(out, "meshmend_queue_depth {queued}");
        out.push_str("# HELP meshmend_worker_busy Jobs running in this process.\n# TYPE meshmend_worker_busy gauge\n");
        let _ = writeln!(out, "meshmend_worker_busy {running_here}");
        out.push_str("# HELP meshmend_workers Worker slots in this process.\n# TYPE meshmend_workers gauge\n");
        let _ = writeln!(out, "meshmend_workers {workers}");

        out.push_str(
            "# HELP meshmend_uploads_total Uploads by outcome (accepted or problem code).\n# TYPE meshmend_uploads_total counter\n",
        );
        if let Ok(m) = self.uploads.lock() {
            for (k, v) in m.iter() {
                let _ = writeln!(out, "meshmend_uploads_total{{outcome=\"{k}\"}} {v}");
            }
        }
        out.push_str("# HELP meshmend_upload_bytes_total Bytes received in mesh uploads.\n# TYPE meshmend_upload_bytes_total counter\n");
        let _ = writeln!(out, "meshmend_upload_bytes_total {}", self.upload_bytes.load(Ordering::Relaxed));
        out.push_str("# HELP meshmend_upload_duration_seconds Time to receive and check an upload.\n# TYPE meshmend_upload_duration_seconds histogram\n");
        if let Ok(h) = self.upload_seconds.lock() {
            h.render(&mut out, "meshmend_upload_duration_seconds", "");
        }

        out.push_str("# HELP meshmend_job_attempts_total Job attempts ended in this process, by outcome.\n# TYPE meshmend_job_attempts_total counter\n");
        if let Ok(m) = self.finished.lock() {
            for (k, v) in m.iter() {
                let _ = writeln!(out, "meshmend_job_attempts_total{{outcome=\"{k}\"}} {v}");
            }
        }
        out.push_str("# HELP meshmend_job_duration_seconds Wall time of job attempts.\n# TYPE meshmend_job_duration_seconds histogram\n");
        if let Ok(h) = self.jobs.lock() {
            h.render(&mut out, "meshmend_job_duration_seconds", "");
        }
        out.push_str(
            "# HELP meshmend_stage_duration_seconds Wall time per pipeline stage.\n# TYPE meshmend_stage_duration_seconds histogram\n",
        );
        if let Ok(m) = self.stages.lock() {
            for (stage, h) in m.iter() {
                h.render(&mut out, "meshmend_stage_duration_seconds", &format!("stage=\"{stage}\""));
            }
        }
        out.push_str(
            "# HELP meshmend_http_requests_total HTTP requests by method, route and status.\n# TYPE meshmend_http_requests_total counter\n",
        );
        if let Ok(m) = self.http.lock() {
            for ((method, route, status), v) in m.iter() {
                let _ = writeln!(
                    out,
                    "meshmend_http_requests_total{{method=\"{method}\",route=\"{route}\",status=\"{status}\"}} {v}"
                );
            }
        }
        out
    }
}
