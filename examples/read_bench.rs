//! Read benchmark: a 1M-triangle mesh written as PLY (binary little endian, binary big
//! endian, ascii) to a temp file and read back N times, printing MB/s and peak RSS.
//!
//! `cargo run --release --example read_bench [-- N [--generic]]`
//!
//! Peak RSS is VmHWM from /proc/self/status. Each read is measured in a child process (this
//! binary re-executed with `--child`), so the generator's own memory does not count and the
//! figure is the reader's peak: mesh + buffers + the process baseline (also printed).
//! `--generic` also times ply-rs-bw's `PropertyAccess` payload reader, the alternative
//! documented in `src/mesh/io/ply.rs`.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use meshmend::mesh::io::{self, Format, PlyEncoding, ReadLimits};
use meshmend::mesh::{Mesh, Vec3};

fn status_kib(field: &str) -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// A grid of `n × n` squares with a wavy height: (n+1)² vertices, 2n² triangles.
fn generate(n: u32) -> Mesh {
    let w = n + 1;
    let mut positions = Vec::with_capacity((w * w) as usize);
    for j in 0..w {
        for i in 0..w {
            let (x, y) = (i as f64 / n as f64, j as f64 / n as f64);
            positions.push(Vec3::new(x, y, 0.05 * (9.0 * x).sin() * (7.0 * y).cos()));
        }
    }
    let mut faces = Vec::with_capacity((2 * n * n) as usize);
    for j in 0..n {
        for i in 0..n {
            let a = j * w + i;
            faces.push([a, a + 1, a + w + 1]);
            faces.push([a, a + w + 1, a + w]);
        }
    }
    Mesh::new(positions, faces)
}

fn child(path: &Path, generic: bool) {
    let base = status_kib("VmRSS:");
    let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let t = Instant::now();
    let mesh = if generic {
        io::ply::read_with_ply_rs_payload(std::fs::File::open(path).expect("open")).expect("read")
    } else {
        io::read_path(path, &ReadLimits::default()).expect("read")
    };
    let secs = t.elapsed().as_secs_f64();
    let mesh_bytes = mesh.positions.capacity() * 24
        + mesh.faces.capacity() * 12
        + mesh.vertex_props.iter().map(|p| p.values.capacity() * 8).sum::<usize>();
    println!(
        "{} {} {} {} {} {}",
        secs,
        len,
        status_kib("VmHWM:"),
        base,
        mesh_bytes / 1024,
        mesh.faces.len()
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--child") {
        child(Path::new(&args[2]), args.get(3).map(String::as_str) == Some("generic"));
        return;
    }
    let runs: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(5);
    let generic = args.iter().any(|a| a == "--generic");
    let dir = std::env::temp_dir().join(format!("meshmend-read-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mesh = generate(707); // 2·707² = 999,698 triangles, 501,264 vertices
    println!(
        "mesh: {} vertices, {} triangles, {:.1} MiB in memory",
        mesh.positions.len(),
        mesh.faces.len(),
        (mesh.positions.len() * 24 + mesh.faces.len() * 12) as f64 / (1 << 20) as f64
    );
    let exe = std::env::current_exe().expect("exe");
    for (name, enc) in [
        ("binary_little_endian", PlyEncoding::BinaryLittleEndian),
        ("binary_big_endian", PlyEncoding::BinaryBigEndian),
        ("ascii", PlyEncoding::Ascii),
    ] {
        let path = dir.join(format!("{name}.ply"));
        let mut out = std::io::BufWriter::new(std::fs::File::create(&path).expect("create"));
        io::ply::write(&mesh, &mut out, enc).expect("write");
        drop(out);
        let modes: &[bool] = if generic { &[false, true] } else { &[false] };
        for &g in modes {
            let mut best = f64::MAX;
            let mut line = String::new();
            for _ in 0..runs {
                let o = Command::new(&exe)
                    .args(["--child", path.to_str().expect("utf-8 path"), if g { "generic" } else { "fast" }])
                    .output()
                    .expect("child");
                let s = String::from_utf8_lossy(&o.stdout).trim().to_string();
                let secs: f64 = s.split_whitespace().next().and_then(|v| v.parse().ok()).unwrap_or(f64::MAX);
                if secs < best {
                    best = secs;
                    line = s;
                }
            }
            let f: Vec<f64> = line.split_whitespace().filter_map(|v| v.parse().ok()).collect();
            if f.len() < 6 {
                println!("{name}: child failed");
                continue;
            }
            let (secs, len, hwm, base, mesh_kib) = (f[0], f[1], f[2], f[3], f[4]);
            println!(
                "{name:<21} {:<8} {:>7.1} MB file  best of {runs}: {:>7.3} s  {:>7.1} MB/s  peak RSS {:>6.1} MiB (baseline {:.1} MiB, mesh {:.1} MiB; peak-baseline = {:.2}× mesh)",
                if g { "generic" } else { "meshmend" },
                len / 1e6,
                secs,
                len / 1e6 / secs,
                hwm / 1024.0,
                base / 1024.0,
                mesh_kib / 1024.0,
                (hwm - base) / mesh_kib,
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let _ = Format::Ply;
}
