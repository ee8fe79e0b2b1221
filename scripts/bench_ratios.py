#!/usr/bin/env python3
"""Medians and ratios of the predict/update benchmark (issue 6), from criterion's output.

Run the benchmark, then this script:

    cargo bench --bench estim -- --warm-up-time 1 --measurement-time 3 'kalman|scaling|ins-run'
    python3 scripts/bench_ratios.py            # reads $CARGO_TARGET_DIR/criterion or target/criterion
    python3 scripts/bench_ratios.py --markdown # the same tables in Markdown

It reads every `<id>/new/benchmark.json` + `estimates.json` under the criterion directory
and prints, per case, the median time of each implementation and the ratios
estim/baseline, estim/adskalman and estim/multicalc (below 1: estim is faster), the same
for estim with its H declared a selector (`estim-selector`) against the baseline and
adskalman, the
scaling series with estim/baseline, and the whole-run throughput in samples per second.
Ratios are what a noisy machine preserves: compare within one run.

Given several criterion directories (copies of `target/criterion` after separate runs),
it prints per case the median over the runs of the medians, and the median over the
runs of each run's ratio, so that one run's noise spike does not make the table:

    python3 scripts/bench_ratios.py run1/criterion run2/criterion run3/criterion
"""

import argparse
import json
import os
import re
import statistics
import sys
from pathlib import Path

IMPLS = ["estim", "estim-selector", "baseline", "adskalman", "multicalc"]
OPS = ["predict", "update", "predict+update"]


def criterion_dir(arg):
    if arg:
        return Path(arg)
    target = os.environ.get("CARGO_TARGET_DIR")
    if target:
        return Path(target) / "criterion"
    return Path(__file__).resolve().parent.parent / "target" / "criterion"


def load(root):
    """{(group, function, value): median ns} for every benchmark with a `new` estimate."""
    out = {}
    for bench in root.rglob("new/benchmark.json"):
        est = bench.parent / "estimates.json"
        if not est.exists():
            continue
        meta = json.loads(bench.read_text())
        median = json.loads(est.read_text())["median"]["point_estimate"]
        out[(meta["group_id"], meta.get("function_id"), meta.get("value_str"))] = (median, meta)
    return out


def fmt_time(ns):
    if ns is None:
        return "—"
    if ns < 1e3:
        return f"{ns:.1f} ns"
    if ns < 1e6:
        return f"{ns / 1e3:.2f} µs"
    return f"{ns / 1e6:.2f} ms"


def size_key(value):
    m = re.match(r"n(\d+)m(\d+)", value or "")
    return (int(m.group(1)), int(m.group(2))) if m else (int(value or 0), 0)


def table(header, rows, markdown):
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
    else:
        widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
        lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths))]
        lines.append("  ".join("-" * w for w in widths))
        lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    print("\n".join(lines))
    print()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", nargs="*", help="criterion output directories (one run each)")
    ap.add_argument("--markdown", action="store_true", help="print Markdown tables")
    args = ap.parse_args()
    roots = [criterion_dir(d) for d in args.dir] or [criterion_dir(None)]
    for root in roots:
        if not root.is_dir():
            sys.exit(f"no criterion output at {root}: run `cargo bench --bench estim` first")
    runs = [load(root) for root in roots]
    data = runs[0]

    def median(group, function, value):
        hits = [r[(group, function, value)][0] for r in runs if (group, function, value) in r]
        return statistics.median(hits) if hits else None

    def fmt_ratio(f, g, group, value):
        """The median over runs of the ratio f/g of one run's medians."""
        key_f, key_g = (group, f, value), (group, g, value)
        ratios = [r[key_f][0] / r[key_g][0] for r in runs if key_f in r and key_g in r]
        return f"{statistics.median(ratios):.2f}" if ratios else "—"

    # The per-case comparison.
    cases = sorted(
        {(g, v) for (g, f, v) in data if g.startswith("kalman/")},
        key=lambda gv: (gv[0].split("/")[2], OPS.index(gv[0].split("/")[1]), size_key(gv[1])),
    )
    rows = []
    for group, value in cases:
        _, op, ty = group.split("/")
        t = {i: median(group, i, value) for i in IMPLS}
        n, m = size_key(value)
        rows.append(
            [op, ty, f"({n}, {m})"]
            + [fmt_time(t[i]) for i in IMPLS]
            + [fmt_ratio(f, g, group, value) for f, g in [("estim", "baseline"), ("estim", "adskalman"), ("estim", "multicalc"),
                                                          ("estim-selector", "baseline"), ("estim-selector", "adskalman")]]
        )
    if rows:
        table(
            ["op", "type", "(n, m)"] + IMPLS
            + ["estim/baseline", "estim/adskalman", "estim/multicalc", "selector/baseline", "selector/adskalman"],
            rows,
            args.markdown,
        )

    # The scaling series.
    scaling = sorted({(g, v) for (g, f, v) in data if g.startswith("scaling/")}, key=lambda gv: (gv[0], size_key(gv[1])))
    rows = []
    for group, value in scaling:
        e, b = median(group, "estim", value), median(group, "baseline", value)
        n = int(value)
        rows.append([group, f"({n}, {-(-n // 3)})", fmt_time(e), fmt_time(b), fmt_ratio("estim", "baseline", group, value)])
    if rows:
        table(["series", "(n, m)", "estim", "baseline", "estim/baseline"], rows, args.markdown)

    # The whole run.
    rows = []
    for (group, function, value), (_, meta) in sorted(data.items(), key=lambda kv: kv[0]):
        if not group.startswith("ins-run"):
            continue
        ns = median(group, function, value)
        tp = meta.get("throughput") or {}
        elements = tp.get("Elements")
        rate = f"{elements / (ns * 1e-9):,.0f}" if elements else "—"
        name = "/".join(x for x in (group, function, value) if x)
        rows.append([name, f"{elements:,}" if elements else "—", fmt_time(ns), rate])
    if rows:
        table(["run", "samples", "median", "samples/s"], rows, args.markdown)


if __name__ == "__main__":
    main()
