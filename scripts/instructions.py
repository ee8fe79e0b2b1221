#!/usr/bin/env python3
"""Instructions per predict+update step, counted by callgrind (issues 6 and 16).

    cargo bench --bench instructions --no-run
    python3 scripts/instructions.py [--family kalman|sigma|ins3d] [--impl estim-joseph,baseline-joseph,...]
                                    [--case f64/n3m1,...] [--op both|predict|update]

Runs the `instructions` bench binary under `valgrind --tool=callgrind` for a short and a
long run of each case and prints the difference divided by the extra steps: the
instructions of one step, setup excluded, then the ratios of RATIOS and SIGMA_RATIOS among
the implementations counted. Instruction counts are repeatable on a noisy machine; they
are not times (a division or a cache miss costs more than an add), so the criterion ratios
stay the measure of speed and these say where the instructions go.

Families (--family chooses the default --impl; a ratio is printed when both its
implementations are counted):

- kalman (the default): estim-joseph, estim-ud, estim-sqrt, baseline-joseph, baseline-ud,
  baseline-sqrt, each baseline also with the library's proof (-proof), baseline-rank2m,
  adskalman; RATIOS: each estim form over its textbook baseline and over the baseline with
  the same proof, estim-joseph over adskalman, every robust form over the weak rank-2m step.
- sigma (issue 16): estim-joseph (the EKF, criterion's sigma/.../ekf), ukf, ckf, sr-ukf;
  SIGMA_RATIOS: ukf/ekf, ckf/ekf, sr-ukf/ekf and sr-ukf/ukf.
- ins3d (issue 17): the 3-D INS/GNSS subjects of benches/estim/ins3d_fixture.rs (INS3D_IMPLS:
  the mechanization step, the discretizations, the filter's propagation per IMU sample with
  each discretizer, form and error interval, a GNSS position+velocity update in each form),
  cases f64/ins3d and f32/ins3d, 200 and 600 calls (the fixture restores its filters every
  200 samples and 50 fixes, so the difference holds whole cycles); printed one row per
  subject, then INS3D_RATIOS (each over the mechanization step, each propagation over the
  first-order one).

Implementations (the criterion subjects): estim-joseph, estim-ud, estim-sqrt (each also
with -selector), baseline-joseph, baseline-ud, baseline-sqrt (each also with -proof),
baseline-rank2m, adskalman,
multicalc; ukf, ckf, sr-ukf, and ghkf (Gauss-Hermite order 3, n3m1 only: 3^n points).
"""

import argparse
import glob
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

# The Kalman family (the criterion group kalman/; bench_ratios.py reads its medians by these names).
IMPLS = ["estim-joseph", "estim-joseph-selector", "estim-ud", "estim-ud-selector", "estim-sqrt",
         "estim-sqrt-selector", "baseline-joseph", "baseline-joseph-proof", "baseline-ud", "baseline-ud-proof", "baseline-sqrt",
         "baseline-sqrt-proof", "baseline-rank2m", "adskalman", "multicalc"]
# The sigma-point filters (the criterion group sigma/, where estim-joseph is named ekf).
SIGMA_IMPLS = ["ukf", "ckf", "sr-ukf", "ghkf"]
# The default set: the subjects of the interleaved timer.
DEFAULT_IMPLS = ["estim-joseph", "estim-ud", "estim-sqrt", "baseline-joseph", "baseline-joseph-proof", "baseline-ud",
                 "baseline-ud-proof", "baseline-sqrt", "baseline-sqrt-proof",
                 "baseline-rank2m", "adskalman"]
SIGMA_DEFAULT_IMPLS = ["estim-joseph", "ukf", "ckf", "sr-ukf"]
CASES = [f"{t}/{c}" for t in ("f64", "f32") for c in ("n3m1", "n6m3", "n15m6", "n6m2")]
SHORT, LONG = 1000, 3000
# The 3-D INS/GNSS subjects (issue 17; SUBJECTS of benches/estim/ins3d_fixture.rs, the
# criterion group ins3d/SUBJECT/SCALAR).
INS3D_IMPLS = ["mechanization", "discretize-van-loan", "discretize-first-order", "discretize-trapezoid",
               "propagate-van-loan", "propagate-first-order", "propagate-trapezoid", "propagate-first-order-ud",
               "propagate-first-order-sqrt", "propagate-first-order-k10", "propagate-first-order-k10-ud",
               "propagate-first-order-k10-sqrt", "gnss-joseph", "gnss-ud", "gnss-sqrt"]
INS3D_CASES = ["f64/ins3d", "f32/ins3d"]
INS3D_SHORT, INS3D_LONG = 200, 600

# (column label, numerator, denominator), shared by bench_ratios.py and interleaved.py (the
# `instructions ratios` mode prints the same ratios, named NUM/DEN).
RATIOS = [
    ("joseph/b-joseph", "estim-joseph", "baseline-joseph"),
    ("joseph/b-joseph-proof", "estim-joseph", "baseline-joseph-proof"),
    ("ud/b-ud", "estim-ud", "baseline-ud"),
    ("sqrt/b-sqrt", "estim-sqrt", "baseline-sqrt"),
    ("ud/b-ud-proof", "estim-ud", "baseline-ud-proof"),
    ("sqrt/b-sqrt-proof", "estim-sqrt", "baseline-sqrt-proof"),
    ("joseph/adskalman", "estim-joseph", "adskalman"),
    ("b-joseph-proof/adskalman", "baseline-joseph-proof", "adskalman"),
    ("b-joseph/rank2m", "baseline-joseph", "baseline-rank2m"),
    ("b-ud/rank2m", "baseline-ud", "baseline-rank2m"),
    ("b-sqrt/rank2m", "baseline-sqrt", "baseline-rank2m"),
    ("joseph/rank2m", "estim-joseph", "baseline-rank2m"),
    ("ud/rank2m", "estim-ud", "baseline-rank2m"),
    ("sqrt/rank2m", "estim-sqrt", "baseline-rank2m"),
]
# The sigma-point family's (the `instructions ratios ... sigma` mode prints them): each filter
# over the EKF, and what the square-root form costs over the dense UKF.
SIGMA_RATIOS = [
    ("ukf/ekf", "ukf", "estim-joseph"),
    ("ckf/ekf", "ckf", "estim-joseph"),
    ("sr-ukf/ekf", "sr-ukf", "estim-joseph"),
    ("sr-ukf/ukf", "sr-ukf", "ukf"),
]

# The 3-D INS/GNSS ratios (RATIOS of ins3d_fixture.rs): over the mechanization step, and each
# propagation over the first-order one in its form.
INS3D_RATIOS = [
    ("vl-disc/mech", "discretize-van-loan", "mechanization"),
    ("fo-disc/mech", "discretize-first-order", "mechanization"),
    ("vl-prop/mech", "propagate-van-loan", "mechanization"),
    ("fo-prop/mech", "propagate-first-order", "mechanization"),
    ("gnss/mech", "gnss-joseph", "mechanization"),
    ("vl/fo", "propagate-van-loan", "propagate-first-order"),
    ("trap/fo", "propagate-trapezoid", "propagate-first-order"),
    ("fo-ud/fo", "propagate-first-order-ud", "propagate-first-order"),
    ("fo-sqrt/fo", "propagate-first-order-sqrt", "propagate-first-order"),
    ("k10/fo", "propagate-first-order-k10", "propagate-first-order"),
    ("k10-ud/fo-ud", "propagate-first-order-k10-ud", "propagate-first-order-ud"),
    ("k10-sqrt/fo-sqrt", "propagate-first-order-k10-sqrt", "propagate-first-order-sqrt"),
]

# family: (the subjects of the interleaved timer and the default --impl, its ratios, the
# number of ratios in the first of interleaved.py's ratio tables).
FAMILIES = {
    "kalman": (DEFAULT_IMPLS, RATIOS, 8),
    "sigma": (SIGMA_DEFAULT_IMPLS, SIGMA_RATIOS, len(SIGMA_RATIOS)),
    "ins3d": (INS3D_IMPLS, INS3D_RATIOS, 5),
}
# The default --case of each family.
FAMILY_CASES = {"kalman": CASES, "sigma": CASES, "ins3d": INS3D_CASES}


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
    ap.add_argument("--family", default="kalman", choices=list(FAMILIES),
                    help="the default --impl: the Kalman forms (default), the sigma-point filters or the 3-D INS/GNSS")
    ap.add_argument("--impl", help="comma-separated, of: " + ", ".join(IMPLS + SIGMA_IMPLS)
                    + " (default: the family's; with --family ins3d, of its subjects)")
    ap.add_argument("--case", help="comma-separated (default: the family's: " + ",".join(CASES)
                    + "; ins3d: " + ",".join(INS3D_CASES) + ")")
    ap.add_argument("--op", default="both", choices=["both", "predict", "update"],
                    help="predict+update (default), or one call alone")
    args = ap.parse_args()
    exe = binary()
    cases = args.case.split(",") if args.case else FAMILY_CASES[args.family]
    imps = args.impl.split(",") if args.impl else FAMILIES[args.family][0]
    if args.family == "ins3d":
        return ins3d(exe, imps, cases)
    for imp in imps:
        if imp not in IMPLS + SIGMA_IMPLS:
            sys.exit(f"unknown implementation {imp}: one of {', '.join(IMPLS + SIGMA_IMPLS)}")
    ratios = [(label, f, g) for label, f, g in RATIOS + SIGMA_RATIOS if f in imps and g in imps]
    widths = [max(16, len(i) + 2) for i in imps] + [max(10, len(label) + 2) for label, _, _ in ratios]
    names = imps + [label for label, _, _ in ratios]
    print(f"{'case':<12}" + "".join(f"{n:>{w}}" for n, w in zip(names, widths)))
    for case in cases:
        ty, shape = case.split("/")
        per = {}
        for imp in imps:
            per[imp] = (count(exe, imp, ty, shape, LONG, args.op) - count(exe, imp, ty, shape, SHORT, args.op)) / (LONG - SHORT)
        cells = [f"{per[i]:.1f}" for i in imps] + [f"{per[f] / per[g]:.3f}" for _, f, g in ratios]
        print(f"{case:<12}" + "".join(f"{c:>{w}}" for c, w in zip(cells, widths)), flush=True)


def ins3d(exe, imps, cases):
    """The 3-D INS/GNSS family: a row per subject, a column per case, then INS3D_RATIOS."""
    for imp in imps:
        if imp not in INS3D_IMPLS:
            sys.exit(f"unknown ins3d subject {imp}: one of {', '.join(INS3D_IMPLS)}")
    per = {}
    for case in cases:
        ty, shape = case.split("/")
        for imp in imps:
            long = count(exe, imp, ty, shape, INS3D_LONG, "both")
            short = count(exe, imp, ty, shape, INS3D_SHORT, "both")
            per[(imp, case)] = (long - short) / (INS3D_LONG - INS3D_SHORT)
            print(f"{case} {imp}: {per[(imp, case)]:.0f}", file=sys.stderr, flush=True)
    w = max(len(i) for i in INS3D_IMPLS + [label for label, _, _ in INS3D_RATIOS]) + 2
    print("Instructions per call:\n")
    print(f"{'subject':<{w}}" + "".join(f"{c:>14}" for c in cases))
    for imp in imps:
        print(f"{imp:<{w}}" + "".join(f"{per[(imp, c)]:>14,.0f}" for c in cases))
    print("\nRatios:\n")
    print(f"{'ratio':<{w}}" + "".join(f"{c:>14}" for c in cases))
    for label, f, g in INS3D_RATIOS:
        if f in imps and g in imps:
            print(f"{label:<{w}}" + "".join(f"{per[(f, c)] / per[(g, c)]:>14.3f}" for c in cases))


if __name__ == "__main__":
    main()
