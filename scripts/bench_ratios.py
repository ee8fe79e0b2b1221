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
"""

import argparse
import json
import os
import re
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


def fmt_ratio(a, b):
    if a is None or b is None:
        return "—"
    return f"{a / b:.2f}"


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
    ap.add_argument("dir", nargs="?", help="criterion output directory")
    ap.add_argument("--markdown", action="store_true", help="print Markdown tables")
    args = ap.parse_args()
    root = criterion_dir(args.dir)
    if not root.is_dir():
        sys.exit(f"no criterion output at {root}: run `cargo bench --bench estim` first")
    data = load(root)

    def median(group, function, value):
        hit = data.get((group, function, value))
        return hit[0] if hit else None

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
            + [fmt_ratio(t["estim"], t["baseline"]), fmt_ratio(t["estim"], t["adskalman"]), fmt_ratio(t["estim"], t["multicalc"]),
               fmt_ratio(t["estim-selector"], t["baseline"]), fmt_ratio(t["estim-selector"], t["adskalman"])]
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
        rows.append([group, f"({n}, {-(-n // 3)})", fmt_time(e), fmt_time(b), fmt_ratio(e, b)])
    if rows:
        table(["series", "(n, m)", "estim", "baseline", "estim/baseline"], rows, args.markdown)

    # The whole run.
    rows = []
    for (group, function, value), (ns, meta) in sorted(data.items(), key=lambda kv: kv[0]):
        if not group.startswith("ins-run"):
            continue
        tp = meta.get("throughput") or {}
        elements = tp.get("Elements")
        rate = f"{elements / (ns * 1e-9):,.0f}" if elements else "—"
        name = "/".join(x for x in (group, function, value) if x)
        rows.append([name, f"{elements:,}" if elements else "—", fmt_time(ns), rate])
    if rows:
        table(["run", "samples", "median", "samples/s"], rows, args.markdown)


if __name__ == "__main__":
    main()
