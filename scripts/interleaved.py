#!/usr/bin/env python3
"""Interleaved timing over several processes (issues 6 and 16): the `instructions ratios`
mode of the `instructions` bench binary, run RUNS times per case, reporting the median
over runs of each run's median ratios, and their range.

    cargo bench --bench instructions --no-run
    python3 scripts/interleaved.py [--family kalman|sigma|ins3d] [--runs 15] [--case f64/n3m1,...]
                                   [--op both|predict|update] [--markdown]

Cases: f64|f32 × n3m1, n6m3, n15m6, and f64/n9m3, f64/n12m4, f64/n24m8 (the random models
of the scaling series); for the family ins3d, f64/ins3d and f32/ins3d (the default).

One run of `instructions ratios TYPE CASE OP FAMILY` alternates the family's subjects for
41 rounds and prints the median time of each and the median over rounds of each round's
ratios; interleaving cancels the machine's slow drifts. The families (FAMILIES of
instructions.py):

- kalman (the default): estim-joseph, estim-ud, estim-sqrt, the textbook baselines
  baseline-joseph, baseline-ud, baseline-sqrt, the same three with the library's proof
  (baseline-joseph-proof, baseline-ud-proof, baseline-sqrt-proof), the weak baseline-rank2m
  and adskalman; RATIOS: each estim form over its baseline and over its baseline with the
  proof, estim-joseph over adskalman, every robust form over rank-2m.
- sigma (issue 16): the EKF (estim-joseph), ukf, ckf and sr-ukf; SIGMA_RATIOS: ukf/ekf,
  ckf/ekf, sr-ukf/ekf, sr-ukf/ukf.
- ins3d (issue 17): the 3-D INS/GNSS subjects (INS3D_IMPLS: mechanization, discretizations,
  propagation per IMU sample, GNSS updates), rounds of 200 calls; INS3D_RATIOS: over the
  mechanization step, and each propagation over the first-order one.

Separate processes differ more than rounds do (memory placement changes with
address-space randomization, and with it how loads meet earlier stores), so a difference
between two builds is only believable when it exceeds the run-to-run range this prints.
The times printed are the medians over runs of each run's median time per step.
"""

import argparse
import os
import statistics
import subprocess
import sys

sys.dont_write_bytecode = True  # no __pycache__ from importing instructions.py
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from instructions import FAMILIES, FAMILY_CASES, binary  # noqa: E402


def fmt_ns(ns):
    return f"{ns:.1f} ns" if ns < 1e3 else f"{ns / 1e3:.2f} µs"


def parse(out):
    """({name: ns}, {"num/den": ratio}) from one run's output."""
    times, ratios = {}, {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "time":
            times[parts[1]] = float(parts[2])
        elif len(parts) == 3 and parts[0] == "ratio":
            ratios[parts[1]] = float(parts[2])
    return times, ratios


def table(header, rows, markdown):
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
    else:
        widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
        lines = ["  ".join(h.rjust(w) if i else h.ljust(w) for i, (h, w) in enumerate(zip(header, widths)))]
        lines.append("  ".join("-" * w for w in widths))
        lines += ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in rows]
    print("\n".join(lines))
    print(flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--family", default="kalman", choices=list(FAMILIES),
                    help="the Kalman forms against the baselines (default), the sigma-point filters against the "
                         "EKF, or the 3-D INS/GNSS subjects")
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--case", help="comma-separated (default: the family's)")
    ap.add_argument("--op", default="both", choices=["both", "predict", "update"])
    ap.add_argument("--markdown", action="store_true", help="print Markdown tables")
    args = ap.parse_args()
    exe = binary()
    times_of, ratios_of, split = FAMILIES[args.family]
    time_rows, ratio_rows = [], []
    for case in (args.case.split(",") if args.case else FAMILY_CASES[args.family]):
        ty, shape = case.split("/")
        ns = {t: [] for t in times_of}
        got = {label: [] for label, _, _ in ratios_of}
        for _ in range(args.runs):
            out = subprocess.run([exe, "ratios", ty, shape, args.op, args.family], check=True,
                                 capture_output=True, text=True).stdout
            times, ratios = parse(out)
            for t in times_of:
                if t in times:
                    ns[t].append(times[t])
            for label, f, g in ratios_of:
                if f"{f}/{g}" in ratios:
                    got[label].append(ratios[f"{f}/{g}"])
        time_rows.append([case] + [fmt_ns(statistics.median(v)) if v else "—" for v in ns.values()])
        ratio_rows.append([case] + [f"{statistics.median(v):.3f} [{min(v):.3f}-{max(v):.3f}]" if v else "—"
                                    for v in got.values()])
        if not args.markdown:
            print(f"{case}: {args.runs} runs", file=sys.stderr, flush=True)
    print(f"Median time per step over {args.runs} processes ({args.op}):\n")
    table(["case"] + times_of, time_rows, args.markdown)
    print("Ratios, median [min-max] over processes of each process's median over rounds:\n")
    ratio_labels = [label for label, _, _ in ratios_of]
    # kalman: two tables, the forms against their baselines and adskalman, then against
    # rank-2m; sigma: one.
    table(["case"] + ratio_labels[:split], [r[: split + 1] for r in ratio_rows], args.markdown)
    if split < len(ratio_labels):
        table(["case"] + ratio_labels[split:], [[r[0]] + r[split + 1:] for r in ratio_rows], args.markdown)


if __name__ == "__main__":
    main()
