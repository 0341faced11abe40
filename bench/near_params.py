#!/usr/bin/env python3
"""Fill parameters that select exactly the holes a case's meta.json lists.

    python3 bench/near_params.py CASE/meta.json [MODE] > params.json

Prints {"mode": MODE, "holes": {"near": [centre, ...]}} (MODE: relief or smooth; default
relief). The public scans keep scanner loops of their own that are not holes (the bunny), and
the harness' peers fill exactly the listed holes, so `holes: "auto"` is not a fair comparison.
Used as the first half of a bench.py --cmd template:

    --cmd 'python3 bench/near_params.py {meta} smooth > {output}.json &&
           target/release/meshmend fill {input} -o {output} --params {output}.json -q'
"""
import json
import sys


def main(argv):
    if len(argv) < 2 or len(argv) > 3:
        sys.exit(__doc__)
    mode = argv[2] if len(argv) == 3 else "relief"
    if mode not in ("relief", "smooth"):
        sys.exit(f"mode must be relief or smooth, got {mode!r}")
    with open(argv[1]) as fh:
        meta = json.load(fh)
    centres = [[float(c) for c in h["center"]] for h in meta["holes"]]
    if not centres:
        sys.exit(f"{argv[1]}: no holes listed")
    json.dump({"mode": mode, "holes": {"near": centres}}, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main(sys.argv)
