#!/usr/bin/env python3
"""Side-by-side summary of bench/cases.py output folders (one column per folder).

    python3 bench/compare.py [--smooth SMOOTH_DIR ...] OUT_A OUT_B [...]

Per patterned case: pattern ratio (pattern_score / pattern_score_truth) / detail_ratio_hp /
drift_ratio / seam excess (°). Then the means, how many cases miss the relief issue's targets
(ratio < 0.85, detail_hp < 0.8, drift_ratio > 0.5), and drift_rms of the scans and the smooth
control (the relief issue compares it with the smooth mode's + 0.1). Folders may hold the
public cases and holes cut by bench/cut_holes.py together. With --smooth (folders of
smooth-mode scores, e.g. the public scans and the holes of `cut_holes.py --scans`), the scan
holes' mean drift_rms is compared and the holes whose relief drift exceeds the smooth fill's
+ 0.1 are counted.
"""
import collections
import glob
import json
import os
import sys


def main(args):
    smooth_dirs = [args[i + 1] for i, a in enumerate(args) if a == "--smooth" and i + 1 < len(args)]
    dirs = [a for i, a in enumerate(args) if a != "--smooth" and (i == 0 or args[i - 1] != "--smooth")]
    if not dirs:
        sys.exit(__doc__)
    rows = collections.defaultdict(dict)
    shape = collections.defaultdict(dict)
    for d in dirs:
        for f in glob.glob(os.path.join(d, "*.score.json")):
            j = json.load(open(f))
            name = os.path.basename(f).split("-relief-")[0].split("-smooth-")[0]
            if name.startswith("scan") or name.startswith("sphere-smooth"):
                shape[name][d] = j.get("drift_rms")
                continue
            ps, pt = j.get("pattern_score"), j.get("pattern_score_truth")
            ratio = ps / pt if isinstance(ps, (int, float)) and pt else float("nan")
            seam = j["seam_deg"] - j["seam_deg_truth"]
            rows[name][d] = (ratio, j.get("detail_ratio_hp") or float("nan"), j.get("drift_ratio") or float("nan"), seam)
    w = 24
    print("case".ljust(28) + "".join(os.path.basename(d.rstrip("/")).rjust(w) for d in dirs))
    for n in sorted(rows):
        cells = [("%.2f/%.2f/%.2f/%+.1f" % rows[n][d]) if d in rows[n] else "" for d in dirs]
        print(n.ljust(28) + "".join(c.rjust(w) for c in cells))

    def over(d, pick):
        vals = [pick(rows[n][d]) for n in rows if d in rows[n]]
        return vals

    for label, i in [("mean pattern ratio", 0), ("mean detail_hp", 1), ("mean drift_ratio", 2)]:
        print(label.ljust(28) + "".join(("%.3f" % (sum(v) / len(v)) if (v := over(d, lambda r: r[i])) else "").rjust(w) for d in dirs))
    for label, test in [("fails ratio < 0.85", lambda r: r[0] < 0.85), ("fails detail_hp < 0.8", lambda r: r[1] < 0.8),
                        ("fails drift_ratio > 0.5", lambda r: r[2] > 0.5)]:
        print(label.ljust(28) + "".join(str(sum(1 for n in rows if d in rows[n] and test(rows[n][d]))).rjust(w) for d in dirs))
    for n in sorted(shape):
        print(("drift_rms " + n).ljust(28) + "".join((("%.3f" % shape[n][d]) if shape[n].get(d) is not None else "").rjust(w) for d in dirs))
    if smooth_dirs:
        smooth = {}
        for sd in smooth_dirs:
            for f in glob.glob(os.path.join(sd, "scan*-smooth-*.score.json")):
                smooth[os.path.basename(f).split("-smooth-")[0]] = json.load(open(f)).get("drift_rms")
        scans = [n for n in sorted(shape) if n in smooth and smooth[n] is not None]
        def scan_cells(f):
            return "".join(f(d, [n for n in scans if shape[n].get(d) is not None]).rjust(w) for d in dirs)
        print(("scan holes (smooth %.3f)" % (sum(smooth[n] for n in scans) / max(len(scans), 1))).ljust(28)
              + scan_cells(lambda d, ns: "%d holes, mean %.3f" % (len(ns), sum(shape[n][d] for n in ns) / max(len(ns), 1))))
        print("scans over smooth + 0.1".ljust(28) + scan_cells(lambda d, ns: str(sum(1 for n in ns if shape[n][d] > smooth[n] + 0.1))))


if __name__ == "__main__":
    main(sys.argv[1:])
