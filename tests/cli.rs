//! The command line as a user runs it: the real binary on files the tests write (generated
//! surfaces), its exit status, its messages and its output files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use meshmend::mesh::generate::{cut_hole, triangular_lattice};
use meshmend::mesh::holes::boundary_loops;
use meshmend::mesh::io::{Format, ReadLimits, WriteOptions, read_path, write_path};
use meshmend::mesh::topology::Topology;
use meshmend::mesh::{Mesh, Vec3};

fn meshmend(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_meshmend"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// `meshmend fill INPUT -o OUTPUT -q` with more arguments.
fn fill(input: &Path, output: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["fill", path_str(input), "-o", path_str(output), "-q"];
    args.extend_from_slice(extra);
    meshmend(&args)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A 40 × 40 lattice of unit edge with domes of period 10 and a hole of radius 7 in the middle.
fn domes_with_hole() -> Mesh {
    let mut m = triangular_lattice(40.0, 40.0, 1.0);
    for p in &mut m.positions {
        let (px, py) = ((p.x / 10.0).fract() - 0.5, (p.y / 10.0).fract() - 0.5);
        let d = (px * px + py * py).sqrt() * 10.0;
        p.z = if d < 4.0 {
            0.5 * (1.0 + (std::f64::consts::PI * d / 4.0).cos())
        } else {
            0.0
        };
    }
    cut_hole(&m, Vec3::new(20.3, 19.6, 0.0), 7.0)
}

fn write_mesh(dir: &Path, name: &str, mesh: &Mesh) -> PathBuf {
    let path = dir.join(name);
    let format = Format::from_path(&path).expect("known extension");
    write_path(mesh, &path, format, &WriteOptions::default()).expect("write");
    path
}

fn read_mesh(path: &Path) -> Mesh {
    read_path(path, &ReadLimits::default()).expect("readable output")
}

fn loops(mesh: &Mesh) -> usize {
    boundary_loops(mesh, &Topology::build(mesh.vertex_count(), &mesh.faces).expect("manifold")).len()
}

/// The JSON that `--report` prints on stdout: the whole of stdout, so that it pipes into a JSON
/// reader (the benchmark's `PEER_INFO` line is printed only without `--report`).
fn report(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).expect("with --report, stdout is the report's JSON alone")
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

#[test]
fn fill_closes_the_hole_keeps_the_originals_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let input = domes_with_hole();
    assert_eq!(loops(&input), 2, "outer rim and the hole");
    let inp = write_mesh(dir.path(), "in.ply", &input);
    let outp = dir.path().join("out.ply");
    let out = fill(&inp, &outp, &["--report"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report = report(&out);
    let holes = report["holes"].as_array().expect("holes in the report");
    assert_eq!(holes.len(), 1, "{report}");
    assert_eq!(holes[0]["relief"], true, "{report}");
    assert!(stderr(&out).contains("outer boundary and is left open"), "{}", stderr(&out));

    let filled = read_mesh(&outp);
    assert_eq!(loops(&filled), 1, "only the outer rim stays open");
    assert!(filled.vertex_count() > input.vertex_count());
    for (a, b) in input.positions.iter().zip(&filled.positions) {
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "an original vertex moved");
    }

    // `holes` sees what is left: the outer rim alone
    let listed = meshmend(&["holes", path_str(&outp), "--json"]);
    assert!(listed.status.success(), "{}", stderr(&listed));
    let listed: serde_json::Value = serde_json::from_slice(&listed.stdout).expect("holes --json prints JSON");
    assert_eq!(listed["loops"].as_array().map(Vec::len), Some(1), "{listed}");
}

#[test]
fn the_same_fill_twice_writes_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let inp = write_mesh(dir.path(), "in.ply", &domes_with_hole());
    let (a, b) = (dir.path().join("a.ply"), dir.path().join("b.ply"));
    for o in [&a, &b] {
        let out = fill(&inp, o, &[]);
        assert!(out.status.success(), "{}", stderr(&out));
        // Without --report, stdout is the one line the shared benchmark harness reads.
        let stdout = String::from_utf8_lossy(&out.stdout);
        let info = stdout.strip_prefix("PEER_INFO ").expect("a PEER_INFO line on stdout");
        let info: serde_json::Value = serde_json::from_str(info.trim_end()).expect("PEER_INFO carries JSON");
        assert!(info["fill_s"].as_f64().is_some_and(|s| s >= 0.0), "{stdout}");
    }
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(), "two runs differ");
}

#[test]
fn params_come_from_a_file_or_inline_json_and_the_mode_flag_wins() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let inp = write_mesh(d, "in.ply", &domes_with_hole());
    let params = r#"{"mode": "smooth", "output": {"binary": false}}"#;
    let file = d.join("params.json");
    std::fs::write(&file, params).unwrap();
    let (from_file, inline) = (d.join("file.ply"), d.join("inline.ply"));
    let out = fill(&inp, &from_file, &["--params", path_str(&file)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = fill(&inp, &inline, &["--params", &format!(" {params}")]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read(&inline).unwrap();
    assert!(text.starts_with(b"ply\nformat ascii"), "output.binary: false writes ASCII");
    assert!(
        text == std::fs::read(&from_file).unwrap(),
        "inline params and the same params in a file differ"
    );

    // the params' mode holds unless --mode overrides it
    let out = fill(&inp, &d.join("a.ply"), &["--params", path_str(&file), "--report"]);
    assert_eq!(report(&out)["holes"][0]["relief"], false, "the params' smooth mode was ignored");
    let out = fill(
        &inp,
        &d.join("b.ply"),
        &["--params", path_str(&file), "--mode", "relief", "--report"],
    );
    assert_eq!(report(&out)["holes"][0]["relief"], true, "--mode relief was ignored");
}

/// Every kind of bad input: exit status 1, a message that names the problem, no panic, no
/// output file.
#[test]
fn bad_input_exits_non_zero_with_a_message_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = write_mesh(d, "good.ply", &domes_with_hole());
    let file = |name: &str, bytes: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let header = "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\n\
                  element face 3\nproperty list uchar int vertex_indices\nend_header\n";
    let empty = file("empty.ply", b"");
    let nan = file(
        "nan.ply",
        format!("{header}0 0 0\n1 0 NaN\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 2\n3 0 2 3\n").as_bytes(),
    );
    // three faces on edge (0, 1): not a surface
    let fin = file(
        "fin.ply",
        b"ply\nformat ascii 1.0\nelement vertex 5\nproperty double x\nproperty double y\nproperty double z\n\
          element face 3\nproperty list uchar int vertex_indices\nend_header\n\
          0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n3 0 1 2\n3 1 0 3\n3 0 1 4\n",
    );
    let garbage = file("garbage.ply", b"ply\nformat ascii 1.0\nelement vertex banana\nend_header\n");
    let missing = d.join("missing.ply");
    let (xyz, nope, empty_obj) = (d.join("out.xyz"), d.join("nope.json"), d.join("empty.obj"));
    let no_folder = d.join("no").join("such").join("out.ply");
    let out_path = d.join("out.ply");
    let o = path_str(&out_path);
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["fill", path_str(&empty), "-o", o], "empty"),
        (vec!["fill", path_str(&nan), "-o", o], "vertex 1 has a non-finite coordinate"),
        (vec!["fill", path_str(&fin), "-o", o], "non-manifold edge"),
        (vec!["fill", path_str(&garbage), "-o", o], "garbage.ply"),
        (vec!["fill", path_str(&missing), "-o", o], "missing.ply"),
        (vec!["fill", path_str(&good), "-o", path_str(&xyz)], "unknown output extension"),
        (vec!["fill", path_str(&good), "-o", o, "--mode", "bumpy"], "--mode"),
        (vec!["fill", path_str(&good), "-o", path_str(&no_folder)], "does not exist"),
        (
            vec!["fill", path_str(&good), "-o", o, "--params", r#"{"signature": {"size": 4}}"#],
            "signature.size",
        ),
        (
            vec!["fill", path_str(&good), "-o", o, "--params", r#"{"signature": {"sizes": 13}}"#],
            "signature.sizes",
        ),
        (
            vec!["fill", path_str(&good), "-o", o, "--params", r#"{"mode": "relief""#],
            "--params",
        ),
        (vec!["fill", path_str(&good), "-o", o, "--params", path_str(&nope)], "nope.json"),
        (vec!["holes", path_str(&nan)], "non-finite"),
        (vec!["convert", path_str(&empty), path_str(&empty_obj)], "empty"),
    ];
    for (args, expected) in cases {
        let out = meshmend(&args);
        let msg = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {msg}");
        assert!(msg.contains(expected), "{args:?}: expected {expected:?} in {msg:?}");
        assert!(!msg.contains("panicked"), "{args:?}: {msg}");
        assert!(!out_path.exists(), "{args:?} left an output file");
    }
}

#[test]
fn convert_keeps_positions_and_faces_across_formats() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = domes_with_hole();
    let ply = write_mesh(dir.path(), "m.ply", &mesh);
    let (obj, back) = (dir.path().join("m.obj"), dir.path().join("back.ply"));
    for (from, to) in [(&ply, &obj), (&obj, &back)] {
        let out = meshmend(&["convert", path_str(from), path_str(to)]);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let back = read_mesh(&back);
    assert_eq!(back.faces, mesh.faces);
    assert_eq!(
        back.positions.iter().map(|p| p.map(f64::to_bits)).collect::<Vec<_>>(),
        mesh.positions.iter().map(|p| p.map(f64::to_bits)).collect::<Vec<_>>(),
        "PLY → OBJ → PLY moved a vertex"
    );
}

#[test]
fn intermediates_show_the_coarse_surface_and_the_relief_of_each_hole() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let inp = write_mesh(d, "in.ply", &domes_with_hole());
    let stages = d.join("stages");
    let out = fill(&inp, &d.join("out.ply"), &["--intermediates", path_str(&stages)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let coarse = read_mesh(&stages.join("hole1-coarse.ply"));
    let relief = read_mesh(&stages.join("hole1-relief.ply"));
    assert_eq!(coarse.vertex_count(), relief.vertex_count(), "one domain, two views");
    let red = relief.vertex_props.iter().find(|p| p.name == "red").expect("relief as colour");
    let (lo, hi) = red
        .values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(hi - lo > 100.0, "the domes' relief shows in the colour: red spans {lo}..{hi}");

    // a folder that cannot be made (under a file) fails the run before it writes anything
    let out_path = d.join("never.ply");
    let out = fill(&inp, &out_path, &["--intermediates", path_str(&inp.join("stages"))]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(stderr(&out).contains("--intermediates"), "{}", stderr(&out));
    assert!(!out_path.exists(), "the output was written although the run failed");
}
