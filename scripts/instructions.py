#!/usr/bin/env python3
"""Instructions per predict+update step, counted by callgrind (issue 6).

    cargo bench --bench instructions --no-run
    python3 scripts/instructions.py [--impl estim-joseph,baseline-joseph,...] [--case f64/n3m1,...]
                                    [--op both|predict|update]

Runs the `instructions` bench binary under `valgrind --tool=callgrind` for a short and a
long run of each case and prints the difference divided by the extra steps: the
instructions of one step, setup excluded, then the ratios of RATIOS among the
implementations counted (each estim form over its textbook baseline, estim-joseph over
adskalman, every robust form over the weak rank-2m step). Instruction counts are
repeatable on a noisy machine; they are not times (a division or a cache miss costs more
than an add), so the criterion ratios stay the measure of speed and these say where the
instructions go.

Implementations (the criterion subjects): estim-joseph, estim-ud, estim-sqrt (each also
with -selector), baseline-joseph, baseline-ud, baseline-sqrt, baseline-rank2m, adskalman,
multicalc.
"""

import argparse
import glob
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

IMPLS = ["estim-joseph", "estim-joseph-selector", "estim-ud", "estim-ud-selector", "estim-sqrt",
         "estim-sqrt-selector", "baseline-joseph", "baseline-ud", "baseline-sqrt", "baseline-rank2m",
         "adskalman", "multicalc"]
# The default set: the subjects of the interleaved timer.
DEFAULT_IMPLS = ["estim-joseph", "estim-ud", "estim-sqrt", "baseline-joseph", "baseline-ud", "baseline-sqrt",
                 "baseline-rank2m", "adskalman"]
CASES = [f"{t}/{c}" for t in ("f64", "f32") for c in ("n3m1", "n6m3", "n15m6")]
SHORT, LONG = 1000, 3000

# (column label, numerator, denominator), shared by bench_ratios.py and interleaved.py (the
# `instructions ratios` mode prints the same ratios, named NUM/DEN).
RATIOS = [
    ("joseph/b-joseph", "estim-joseph", "baseline-joseph"),
    ("ud/b-ud", "estim-ud", "baseline-ud"),
    ("sqrt/b-sqrt", "estim-sqrt", "baseline-sqrt"),
    ("joseph/adskalman", "estim-joseph", "adskalman"),
    ("b-joseph/rank2m", "baseline-joseph", "baseline-rank2m"),
    ("b-ud/rank2m", "baseline-ud", "baseline-rank2m"),
    ("b-sqrt/rank2m", "baseline-sqrt", "baseline-rank2m"),
    ("joseph/rank2m", "estim-joseph", "baseline-rank2m"),
    ("ud/rank2m", "estim-ud", "baseline-rank2m"),
    ("sqrt/rank2m", "estim-sqrt", "baseline-rank2m"),
]


def binary():
    target = os.environ.get("CARGO_TARGET_DIR") or str(Path(__file__).resolve().parent.parent / "target")
    found = sorted(glob.glob(f"{target}/release/deps/instructions-*"), key=os.path.getmtime)
    found = [f for f in found if os.access(f, os.X_OK) and not f.endswith(".d")]
    if not found:
        sys.exit("no instructions binary: run `cargo bench --bench instructions --no-run` first")
    return found[-1]


def count(exe, imp, ty, shape, steps, op):
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "cg.out")
        subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", exe, imp, ty, shape, str(steps), op],
            check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        text = Path(out).read_text()
        m = re.search(r"^summary:\s+(\d+)", text, re.M) or re.search(r"^totals:\s+(\d+)", text, re.M)
        return int(m.group(1))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--impl", default=",".join(DEFAULT_IMPLS), help="comma-separated, of: " + ", ".join(IMPLS))
    ap.add_argument("--case", default=",".join(CASES))
    ap.add_argument("--op", default="both", choices=["both", "predict", "update"],
                    help="predict+update (default), or one call alone")
    args = ap.parse_args()
    exe = binary()
    imps = args.impl.split(",")
    for imp in imps:
        if imp not in IMPLS:
            sys.exit(f"unknown implementation {imp}: one of {', '.join(IMPLS)}")
    ratios = [(label, f, g) for label, f, g in RATIOS if f in imps and g in imps]
    widths = [max(16, len(i) + 2) for i in imps] + [max(10, len(label) + 2) for label, _, _ in ratios]
    names = imps + [label for label, _, _ in ratios]
    print(f"{'case':<12}" + "".join(f"{n:>{w}}" for n, w in zip(names, widths)))
    for case in args.case.split(","):
        ty, shape = case.split("/")
        per = {}
        for imp in imps:
            per[imp] = (count(exe, imp, ty, shape, LONG, args.op) - count(exe, imp, ty, shape, SHORT, args.op)) / (LONG - SHORT)
        cells = [f"{per[i]:.1f}" for i in imps] + [f"{per[f] / per[g]:.3f}" for _, f, g in ratios]
        print(f"{case:<12}" + "".join(f"{c:>{w}}" for c, w in zip(cells, widths)), flush=True)


if __name__ == "__main__":
    main()
