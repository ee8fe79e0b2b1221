#!/usr/bin/env python3
"""Instructions per predict+update step, counted by callgrind (issue 6).

    cargo bench --bench instructions --no-run
    python3 scripts/instructions.py [--impl estim,baseline,adskalman] [--case f64/n3m1,...]
                                    [--op both|predict|update]

Runs the `instructions` bench binary under `valgrind --tool=callgrind` for a short and a
long run of each case and prints the difference divided by the extra steps: the
instructions of one step, setup excluded. Instruction counts are repeatable on a noisy
machine; they are not times (a division or a cache miss costs more than an add), so the
criterion ratios stay the measure of speed and these say where the instructions go.
"""

import argparse
import glob
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

IMPLS = ["estim", "baseline", "adskalman", "multicalc"]
CASES = [f"{t}/{c}" for t in ("f64", "f32") for c in ("n3m1", "n6m3", "n15m6")]
SHORT, LONG = 1000, 3000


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
    ap.add_argument("--impl", default="estim,baseline,adskalman")
    ap.add_argument("--case", default=",".join(CASES))
    ap.add_argument("--op", default="both", choices=["both", "predict", "update"],
                    help="predict+update (default), or one call alone")
    args = ap.parse_args()
    exe = binary()
    imps = args.impl.split(",")
    print(f"{'case':<12}" + "".join(f"{i:>16}" for i in imps) + "   estim/baseline  estim/adskalman")
    for case in args.case.split(","):
        ty, shape = case.split("/")
        per = {}
        for imp in imps:
            per[imp] = (count(exe, imp, ty, shape, LONG, args.op) - count(exe, imp, ty, shape, SHORT, args.op)) / (LONG - SHORT)
        line = f"{case:<12}" + "".join(f"{per[i]:>16.1f}" for i in imps)
        if "estim" in per and "baseline" in per:
            line += f"   {per['estim'] / per['baseline']:>14.3f}"
        if "estim" in per and "adskalman" in per:
            line += f"  {per['estim'] / per['adskalman']:>15.3f}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
