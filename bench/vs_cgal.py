#!/usr/bin/env python3
"""Compare smooth fills (bench/cases.py --mode smooth output folder) with a CGAL bench run.

usage: bench/vs_cgal.py CGAL.json DIR [DIR ...]
Prints per case dist_rms, min-angle p5, seam_deg and fill_s of CGAL and each folder, and
marks the issue-3 gates: dist_rms within 5 % of CGAL's, p5 angle not below, seam within 2°.
"""
import json, os, sys

cg = {r["case"]: r for r in json.load(open(sys.argv[1]))["results"]["cgal"]}
dirs = sys.argv[2:]
print("case".ljust(22) + "  cgal dist  p5   seam  fill |" + " | ".join(f"{os.path.basename(d.rstrip('/'))[:18]:>18} dist   p5   seam  fill gates" for d in dirs))
for case in sorted(cg):
    c = cg[case]
    row = f"{case:22s} {c['dist_rms']:6.3f} {c['tri_min_angle_p5']:5.1f} {c['seam_deg']:5.1f} {c['fill_s']:5.3f} |"
    for d in dirs:
        p = os.path.join(d, f"{case}-smooth-fast.ply.score.json")
        if not os.path.exists(p):
            row += " " * 40 + "missing |"
            continue
        s = json.load(open(p))
        g = ""
        g += "d" if s["dist_rms"] > 1.05 * c["dist_rms"] else "."
        g += "a" if s["tri_min_angle_p5"] < c["tri_min_angle_p5"] else "."
        g += "s" if s["seam_deg"] > c["seam_deg"] + 2 else "."
        fs = s.get("fill_s", float("nan"))
        g += "t" if fs > c["fill_s"] else "."
        row += f" {'':18} {s['dist_rms']:6.3f} {s['tri_min_angle_p5']:5.1f} {s['seam_deg']:5.1f} {fs:5.3f} {g} |"
    print(row)
