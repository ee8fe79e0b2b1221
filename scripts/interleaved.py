#!/usr/bin/env python3
"""Interleaved timing over several processes (issue 6): the `instructions ratios` mode of
the `instructions` bench binary, run RUNS times per case, reporting the median over runs
of each run's median ratios, and their range.

    cargo bench --bench instructions --no-run
    python3 scripts/interleaved.py [--runs 15] [--case f64/n3m1,...] [--op both|predict|update]

Cases: f64|f32 × n3m1, n6m3, n15m6, and f64/n9m3, f64/n12m4, f64/n24m8 (the random models
of the scaling series, which have no selector subject).

One run of `instructions ratios TYPE CASE` alternates estim, estim-selector, the
hand-written baseline and adskalman for 41 rounds and prints the medians; interleaving
cancels the machine's slow drifts. Separate processes differ more than rounds do (memory
placement changes with address-space randomization, and with it how loads meet earlier
stores), so a difference between two builds is only believable when it exceeds the
run-to-run range this prints. The times printed are the medians over runs of each run's
median time per step.
"""

import argparse
import os
import re
import statistics
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from instructions import CASES, binary  # noqa: E402

FIELDS = ["estim/baseline", "estim/adskalman", "selector/baseline", "selector/adskalman"]
TIMES = ["estim", "estim-selector", "baseline", "adskalman"]


def fmt_ns(ns):
    return f"{ns:.1f} ns" if ns < 1e3 else f"{ns / 1e3:.2f} µs"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--case", default=",".join(CASES))
    ap.add_argument("--op", default="both", choices=["both", "predict", "update"])
    args = ap.parse_args()
    exe = binary()
    print(f"{'case':<12}" + "".join(f"{f:>26}" for f in FIELDS) + "".join(f"{t:>16}" for t in TIMES))
    for case in args.case.split(","):
        ty, shape = case.split("/")
        got = {f: [] for f in FIELDS}
        ns = {t: [] for t in TIMES}
        for _ in range(args.runs):
            out = subprocess.run([exe, "ratios", ty, shape, args.op], check=True,
                                 capture_output=True, text=True).stdout
            for f in FIELDS:
                hit = re.search(re.escape(f) + r" ([0-9.]+)", out)
                if hit:  # the scaling models have no selector subject
                    got[f].append(float(hit.group(1)))
            for t in TIMES:
                hit = re.search(r"(?:^|  )" + re.escape(t) + r" ([0-9.]+) ns", out)
                if hit and hit.group(1) != "NaN":
                    ns[t].append(float(hit.group(1)))
        cells = "".join(f"{statistics.median(v):>10.3f} [{min(v):.3f}-{max(v):.3f}]" if v else f"{'—':>26}"
                        for v in got.values())
        times = "".join(f"{fmt_ns(statistics.median(v)):>16}" if v else f"{'—':>16}" for v in ns.values())
        print(f"{case:<12}{cells}{times}")


if __name__ == "__main__":
    main()
