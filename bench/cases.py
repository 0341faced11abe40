#!/usr/bin/env python3
"""Fill every public case with the release CLI and score it with ../shared/eval/score.py.

usage: bench/cases.py [--mode relief|smooth] [--search fast|exact] [--cases a,b] [--selfint] [--extra JSON]
                     [--set CASES_DIR] [--out DIR] [--exe BINARY]

Each case's holes are selected with {"near": [centres from meta.json]} (what a portal user
clicks): the scans keep loops of their own that are not holes to fill. Prints one row per case.
"""
import argparse, json, os, subprocess, sys, tempfile, time

ap = argparse.ArgumentParser()
ap.add_argument("--mode", default="relief")
ap.add_argument("--search", default="fast")
ap.add_argument("--cases", default="")
ap.add_argument("--selfint", action="store_true")
ap.add_argument("--extra", default="{}", help="extra params JSON merged in")
ap.add_argument("--out", default="bench-out/cases")
ap.add_argument("--python", default=sys.executable)
ap.add_argument("--set", default="", help="folder of cases (default ../shared/data/cases)")
ap.add_argument("--exe", default="", help="meshmend binary (default target/release/meshmend)")
a = ap.parse_args()

root = os.path.join(os.path.dirname(__file__), "..")
cases_dir = a.set or os.path.join(root, "..", "shared", "data", "cases")
exe = a.exe or os.path.join(root, "target", "release", "meshmend")
names = sorted(d for d in os.listdir(cases_dir) if os.path.isdir(os.path.join(cases_dir, d)))
if a.cases:
    names = [n for n in names if n in a.cases.split(",")]
os.makedirs(a.out, exist_ok=True)
keys = ["pattern_score", "pattern_score_truth", "detail_ratio_hp", "drift_rms", "drift_ratio", "seam_deg",
        "seam_deg_truth", "dist_rms", "tri_min_angle_p5", "self_intersections"]
print("case".ljust(22) + " ".join(k[:12].rjust(12) for k in ["fill_s", "gates"] + keys) + "  spacing")
for n in names:
    meta = json.load(open(os.path.join(cases_dir, n, "meta.json")))
    params = {"mode": a.mode, "search": a.search, "holes": {"near": [h["center"] for h in meta["holes"]]}}
    params.update(json.loads(a.extra))
    pf = os.path.join(a.out, f"{n}-{a.mode}-params.json")
    json.dump(params, open(pf, "w"))
    out = os.path.join(a.out, f"{n}-{a.mode}-{a.search}.ply")
    r = subprocess.run([exe, "fill", os.path.join(cases_dir, n, "input.ply"), "-o", out, "--params", pf, "-q", "--report"],
                       capture_output=True, text=True)
    if r.returncode != 0:
        print(n.ljust(22), "FAILED", r.stderr.strip()[-300:])
        continue
    report = json.loads(r.stdout)
    fill_s = report["seconds"]
    spacing = [h.get("sample_spacing") for h in report["holes"]]
    cmd = [a.python, os.path.join(root, "..", "shared", "eval", "score.py"), os.path.join(cases_dir, n), out]
    if not a.selfint:
        cmd.append("--no-selfint")
    s = subprocess.run(cmd, capture_output=True, text=True)
    try:
        d = json.loads(s.stdout)
    except Exception:
        print(n.ljust(22), "SCORE FAILED", s.stderr[-300:])
        continue
    gates = (d.get("preserved") == 1 and d.get("holes_left") == 0 and d.get("outer_kept") in (True, None) and d.get("manifold")
             and d.get("faces_lost", 0) == 0)
    def f(v):
        return f"{v:12.3f}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v).rjust(12)
    print(n.ljust(22) + f(fill_s) + ("ok" if gates else "FAIL").rjust(13) + "".join(f(d.get(k)) for k in keys)
          + "  " + ",".join("-" if x is None else f"{x:.2f}" for x in spacing), flush=True)
    d["fill_s"] = fill_s
    d["sample_spacing"] = spacing
    json.dump(d, open(out + ".score.json", "w"), indent=1)
