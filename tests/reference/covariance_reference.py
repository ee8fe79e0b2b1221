#!/usr/bin/env python3
"""High-precision reference for the Kalman measurement update at extreme conditioning.

Used to test the numerical accuracy of the three covariance forms (Joseph, UD, square root):
each case is one measurement update, with inputs that are exact IEEE doubles and outputs
computed at 50 significant digits with mpmath, then rounded to the nearest double.

What it computes
----------------
For every case, with ν = z − H x⁻:

    S  = H P⁻ Hᵀ + R
    K  = P⁻ Hᵀ S⁻¹                      (mpmath LU solve of S Kᵀ = H P⁻)
    x⁺ = x⁻ + K ν
    P⁺ = (I − KH) P⁻ (I − KH)ᵀ + K R Kᵀ  (Joseph form)
    NIS = νᵀ S⁻¹ ν

all at mp.dps = 50. The script asserts, per case: P⁻ and R exactly symmetric as doubles and
positive definite (mpmath Cholesky); the Joseph P⁺ agrees with P⁻ − K H P⁻ (|Δ_ij| ≤ 1e-40
relative to the largest prior entry, the scale of the cancellation, and ≤ 1e-30 relative to
√(P⁺_ii P⁺_jj)); P⁺ is symmetric (to 1e-45 relative) and positive definite (mpmath Cholesky);
and the rounded doubles of x⁺, P⁺ and NIS are identical to those of a recomputation at
mp.dps = 80. P⁺ is written from its lower triangle, mirrored, so it is exactly symmetric.

Cases: 3 models × 2 H kinds × 5 ratios ρ = 1, 1e4, 1e8, 1e12, 1e16 (30 cases). P⁻ = ρ·P_base
(each entry the double product), R = R_base of unit scale, so ρ is the ratio of prior to
measurement variance. x⁻ = √ρ · (standard normal draws); z = H x⁻ + (standard normal draws),
both evaluated in doubles, so the innovation is of unit scale.

- pv2 (n = 2): P_base = [[1, 0.9], [0.9, 1]], m = 1, R = [[1]];
  selector: H = [1, 0] (state 0); dense: H = [[1, 0.5]].
- ins3 (n = 3): P_base = [[1, 1.1, -0.2], [1.1, 2, -0.5], [-0.2, -0.5, 0.5]]
  (correlations 0.78, -0.28, -0.5);
  selector: m = 1, state 0, R = [[1]];
  dense: m = 2, H = [[1, 0.2, -0.5], [0.3, 1, 0.1]], R = [[1, 0.3], [0.3, 2]].
- gnss15 (n = 15): P_base = A Aᵀ/15 + 0.003·I from a seeded standard normal 15×12 A (rank 12,
  so the floor sets the smallest eigenvalues), scaled to unit diagonal: condition number 886
  (printed by the script); m = 6;
  selector: states 0..5 (rows of the identity); dense: H 6×15 of standard normal entries;
  R (one per kind) a full random SPD 6×6: correlations from a unit lower-triangular factor
  with 0.4·N(0,1) below the diagonal (|correlations| ~0.3), variances uniform in [0.5, 2].

Random numbers come from Python's `random` module seeded with SEED, drawn in a fixed order,
so the output is reproducible bit for bit.

File format (tests/data/covariance_reference.txt)
-------------------------------------------------
`#` comment lines at the top, then one block per case, blocks separated by one blank line.
Each block is `key: values` lines, values whitespace-separated, in this order:

    case: <model>/<selector|dense>/<ratio>    e.g. pv2/selector/1e12
    n: <state dimension>
    m: <measurement dimension>
    ratio: <ρ>                                 e.g. 1e12
    selector: <m state indices> | -            (- for a dense H)
    x: <n>          the prior state x⁻
    P: <n·n>        P⁻, row-major
    H: <m·n>        row-major
    R: <m·m>        row-major
    z: <m>
    x_post: <n>     x⁺
    P_post: <n·n>   P⁺, row-major
    nis: <1>

Every number is written with Python's repr() (shortest round-trip form of the double).
Inputs are exact doubles (the 50-digit computation starts from exactly these values);
outputs are the 50-digit results rounded to nearest double.

Rerun
-----
    python3 tests/reference/covariance_reference.py

(from the repository root; needs only Python 3 and mpmath). It rewrites
tests/data/covariance_reference.txt and prints, per case, the condition number of P⁺ and
the errors of a plain double-precision textbook update (Joseph form, and P − K H P) against
the 50-digit P⁺.

Error metric of the printed table: for entries with |P⁺_ij| ≥ 1e-3·√(P⁺_ii P⁺_jj) the
entrywise relative error |ΔP_ij|/|P⁺_ij|, otherwise the correlation-scaled error
|ΔP_ij|/√(P⁺_ii P⁺_jj); the maximum over all entries. Also the whitened error
max |(L⁻¹ ΔP L⁻ᵀ)_ij| with P⁺ = L Lᵀ, which (unlike the entrywise one) sees the errors in the
small eigendirections of P⁺ when H is dense.
"""
import math
import os
import random

import mpmath
from mpmath import mp

SEED = 20240611
DPS = 50
CHECK_DPS = 80
RATIOS = [("1", 1.0), ("1e4", 1e4), ("1e8", 1e8), ("1e12", 1e12), ("1e16", 1e16)]
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "covariance_reference.txt")


# --------------------------------------------------------------------------------------------
# Double-precision helpers (lists of lists of Python floats).

def fmatmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))]
            for i in range(len(a))]


def ftranspose(a):
    return [list(r) for r in zip(*a)]


def fadd(a, b):
    return [[a[i][j] + b[i][j] for j in range(len(a[0]))] for i in range(len(a))]


def fsub(a, b):
    return [[a[i][j] - b[i][j] for j in range(len(a[0]))] for i in range(len(a))]


def fidentity(n):
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def fsolve(a, b):
    """Solves a X = b (Gaussian elimination with partial pivoting, doubles)."""
    n = len(a)
    m = [list(a[i]) + list(b[i]) for i in range(n)]
    w = len(m[0])
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(m[r][c]))
        m[c], m[p] = m[p], m[c]
        for r in range(c + 1, n):
            f = m[r][c] / m[c][c]
            for k in range(c, w):
                m[r][k] -= f * m[c][k]
    x = [[0.0] * (w - n) for _ in range(n)]
    for r in range(n - 1, -1, -1):
        for k in range(w - n):
            s = m[r][n + k] - sum(m[r][j] * x[j][k] for j in range(r + 1, n))
            x[r][k] = s / m[r][r]
    return x


def mirror_lower(a):
    """Exactly symmetric copy: the lower triangle, mirrored."""
    n = len(a)
    return [[a[i][j] if j <= i else a[j][i] for j in range(n)] for i in range(n)]


def f64_updates(x, p, h, r, z):
    """Plain double textbook update: returns (Joseph P⁺, simple P − KHP)."""
    n = len(p)
    ht = ftranspose(h)
    s = fadd(fmatmul(fmatmul(h, p), ht), r)
    k = ftranspose(fsolve(s, fmatmul(h, p)))  # S Kᵀ = H P (P, S symmetric)
    ikh = fsub(fidentity(n), fmatmul(k, h))
    joseph = fadd(fmatmul(fmatmul(ikh, p), ftranspose(ikh)), fmatmul(fmatmul(k, r), ftranspose(k)))
    simple = fsub(p, fmatmul(k, fmatmul(h, p)))
    return joseph, simple


def whitened_error(approx, exact):
    """max |(L⁻¹ (approx − exact) L⁻ᵀ)_ij| with exact = L Lᵀ: the error in the metric of P⁺
    itself, which sees the small eigendirections that entrywise errors hide when H is dense
    (above 1, approx need not be positive definite)."""
    li = mpmath.inverse(mpmath.cholesky(exact))
    d = li * (to_mp(approx) - exact) * li.T
    return max(abs(d[i, j]) for i in range(d.rows) for j in range(d.cols))


def max_rel_error(approx, exact):
    """The error metric of the module docstring: `approx` (doubles) against the 50-digit
    mpmath matrix `exact` itself (not its rounded doubles)."""
    n = exact.rows
    worst = mpmath.mpf(0)
    for i in range(n):
        for j in range(n):
            e = exact[i, j]
            d = abs(mpmath.mpf(approx[i][j]) - e)
            scale = mpmath.sqrt(exact[i, i] * exact[j, j])
            if abs(e) >= mpmath.mpf("1e-3") * scale:
                err = d / abs(e)
            else:
                err = d / scale
            worst = max(worst, err)
    return worst


# --------------------------------------------------------------------------------------------
# Exact update (mpmath).

def to_mp(a):
    """Exact conversion of a list (vector) or list of lists (matrix) of doubles."""
    if isinstance(a[0], list):
        return mpmath.matrix([[mpmath.mpf(v) for v in row] for row in a])
    return mpmath.matrix([mpmath.mpf(v) for v in a])


def exact_update(x, p, h, r, z):
    """The update at the current mp.dps. Returns (x⁺, Joseph P⁺, simple P⁺, NIS)."""
    x, p, h, r, z = to_mp(x), to_mp(p), to_mp(h), to_mp(r), to_mp(z)
    n = p.rows
    s = h * p * h.T + r
    hp = h * p
    kt = mpmath.matrix(h.rows, n)   # S Kᵀ = H P (P, S symmetric), column by column
    for j in range(n):
        col = mpmath.lu_solve(s, hp.column(j))
        for i in range(h.rows):
            kt[i, j] = col[i]
    k = kt.T
    nu = z - h * x
    x_post = x + k * nu
    ikh = mpmath.eye(n) - k * h
    joseph = ikh * p * ikh.T + k * r * k.T
    simple = p - k * h * p
    nis = (nu.T * mpmath.lu_solve(s, nu))[0, 0]
    return x_post, joseph, simple, nis


def assert_spd(a, what):
    try:
        mpmath.cholesky(a)
    except ValueError as e:
        raise AssertionError(f"{what} is not positive definite: {e}")


def assert_exactly_symmetric(a, what):
    n = len(a)
    assert all(a[i][j] == a[j][i] for i in range(n) for j in range(n)), f"{what} not symmetric"


def round_vector(v):
    return [float(v[i]) for i in range(v.rows)]


def round_symmetric(a):
    n = a.rows
    return mirror_lower([[float(a[i, j]) for j in range(n)] for i in range(n)])


def eigen_condition(a):
    ev = mpmath.eigsy(a, eigvals_only=True)
    ev = [ev[i] for i in range(len(ev))]
    assert min(ev) > 0
    return max(ev) / min(ev)


# --------------------------------------------------------------------------------------------
# Case construction (doubles).

def gauss_matrix(rng, rows, cols):
    return [[rng.gauss(0.0, 1.0) for _ in range(cols)] for _ in range(rows)]


def random_correlated_spd(rng, m):
    """Full SPD m×m: correlations ~0.3 in magnitude, variances uniform in [0.5, 2]."""
    b = [[1.0 if i == j else (0.4 * rng.gauss(0.0, 1.0) if j < i else 0.0) for j in range(m)]
         for i in range(m)]
    c = fmatmul(b, ftranspose(b))
    var = [rng.uniform(0.5, 2.0) for _ in range(m)]
    out = [[0.0] * m for _ in range(m)]
    for i in range(m):
        for j in range(i + 1):
            corr = 1.0 if i == j else c[i][j] / math.sqrt(c[i][i] * c[j][j])
            out[i][j] = var[i] if i == j else corr * math.sqrt(var[i] * var[j])
    return mirror_lower(out)


def gnss15_base(rng):
    n, k = 15, 12
    a = gauss_matrix(rng, n, k)
    q = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            q[i][j] = sum(a[i][l] * a[j][l] for l in range(k)) / n + (0.003 if i == j else 0.0)
    d = [math.sqrt(q[i][i]) for i in range(n)]
    out = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            out[i][j] = 1.0 if i == j else q[i][j] / (d[i] * d[j])
    return mirror_lower(out)


def selector_h(n, idx):
    return [[1.0 if j == i else 0.0 for j in range(n)] for i in idx]


def models(rng):
    """[(model, kind, P_base, H, R, selector or None)] in file order."""
    out = []
    pv2 = [[1.0, 0.9], [0.9, 1.0]]
    out.append(("pv2", "selector", pv2, selector_h(2, [0]), [[1.0]], [0]))
    out.append(("pv2", "dense", pv2, [[1.0, 0.5]], [[1.0]], None))
    ins3 = [[1.0, 1.1, -0.2], [1.1, 2.0, -0.5], [-0.2, -0.5, 0.5]]
    out.append(("ins3", "selector", ins3, selector_h(3, [0]), [[1.0]], [0]))
    out.append(("ins3", "dense", ins3, [[1.0, 0.2, -0.5], [0.3, 1.0, 0.1]],
                [[1.0, 0.3], [0.3, 2.0]], None))
    g = gnss15_base(rng)
    sel = list(range(6))
    out.append(("gnss15", "selector", g, selector_h(15, sel), random_correlated_spd(rng, 6), sel))
    out.append(("gnss15", "dense", g, gauss_matrix(rng, 6, 15), random_correlated_spd(rng, 6), None))
    return out


# --------------------------------------------------------------------------------------------
# Output.

def fmt(values):
    return " ".join(repr(float(v)) for v in values)


def flat(a):
    return [v for row in a for v in row]


def main():
    rng = random.Random(SEED)
    mp.dps = DPS
    blocks = []
    table = []
    for model, kind, p_base, h, r, sel in models(rng):
        n, m = len(p_base), len(h)
        assert_exactly_symmetric(p_base, f"{model} P_base")
        assert_exactly_symmetric(r, f"{model}/{kind} R")
        assert_spd(to_mp(p_base), f"{model} P_base")
        assert_spd(to_mp(r), f"{model}/{kind} R")
        if model == "gnss15" and kind == "selector":
            print(f"gnss15 P_base condition number: {mpmath.nstr(eigen_condition(to_mp(p_base)), 4)}")
        for label, rho in RATIOS:
            assert float(label) == rho
            name = f"{model}/{kind}/{label}"
            p = [[rho * v for v in row] for row in p_base]
            assert_exactly_symmetric(p, f"{name} P")
            assert_spd(to_mp(p), f"{name} P")
            sq = math.sqrt(rho)
            x = [sq * rng.gauss(0.0, 1.0) for _ in range(n)]
            hx = [sum(h[i][j] * x[j] for j in range(n)) for i in range(m)]
            z = [hx[i] + rng.gauss(0.0, 1.0) for i in range(m)]

            mp.dps = DPS
            x_post, joseph, simple, nis = exact_update(x, p, h, r, z)
            pmax = max(abs(v) for v in flat(p))
            for i in range(n):
                for j in range(n):
                    scale = mpmath.sqrt(joseph[i, i] * joseph[j, j])
                    d = abs(joseph[i, j] - simple[i, j])
                    assert d <= mpmath.mpf("1e-40") * pmax, f"{name}: Joseph vs P-KHP ({i},{j})"
                    assert d <= mpmath.mpf("1e-30") * scale, f"{name}: Joseph vs P-KHP ({i},{j})"
                    assert abs(joseph[i, j] - joseph[j, i]) <= mpmath.mpf("1e-45") * scale, \
                        f"{name}: P+ not symmetric ({i},{j})"
            assert_spd(joseph, f"{name} P+")
            out_x, out_p, out_nis = round_vector(x_post), round_symmetric(joseph), float(nis)
            assert all(out_p[i][i] > 0 for i in range(n))

            # Cross-check: the same rounded doubles at 80 digits.
            mp.dps = CHECK_DPS
            cx, cp, _, cn = exact_update(x, p, h, r, z)
            assert round_vector(cx) == out_x, f"{name}: x+ differs at {CHECK_DPS} digits"
            assert round_symmetric(cp) == out_p, f"{name}: P+ differs at {CHECK_DPS} digits"
            assert float(cn) == out_nis, f"{name}: NIS differs at {CHECK_DPS} digits"
            mp.dps = DPS

            cond = eigen_condition(joseph)
            fj, fs = f64_updates(x, p, h, r, z)
            table.append((name, cond, max_rel_error(fj, joseph), max_rel_error(fs, joseph),
                          whitened_error(fj, joseph), whitened_error(fs, joseph)))

            blocks.append("\n".join([
                f"case: {name}",
                f"n: {n}",
                f"m: {m}",
                f"ratio: {label}",
                "selector: " + (" ".join(str(i) for i in sel) if sel is not None else "-"),
                "x: " + fmt(x),
                "P: " + fmt(flat(p)),
                "H: " + fmt(flat(h)),
                "R: " + fmt(flat(r)),
                "z: " + fmt(z),
                "x_post: " + fmt(out_x),
                "P_post: " + fmt(flat(out_p)),
                "nis: " + repr(out_nis),
            ]))

    header = [
        "# High-precision reference for the Kalman measurement update (Joseph, UD, square-root tests).",
        "# Generated by tests/reference/covariance_reference.py (mpmath, 50 digits; deterministic:",
        "# rerun with `python3 tests/reference/covariance_reference.py`). Do not edit by hand.",
        "#",
        "# S = H P Hᵀ + R, K = P Hᵀ S⁻¹, ν = z − H x, x_post = x + K ν,",
        "# P_post = (I − KH) P (I − KH)ᵀ + K R Kᵀ, nis = νᵀ S⁻¹ ν.",
        "# Inputs (x, P, H, R, z) are exact doubles; outputs (x_post, P_post, nis) are the 50-digit",
        "# results rounded to nearest double. All numbers are Python repr() (round-trip).",
        "#",
        "# One block per case, blocks separated by a blank line; lines `key: values`",
        "# (whitespace-separated), in this order:",
        "#   case: <model>/<selector|dense>/<ratio>",
        "#   n: <state dimension>    m: <measurement dimension>    ratio: <P/R variance ratio>",
        "#   selector: <m measured state indices, H = those rows of the identity> | - (dense H)",
        "#   x: n    P: n*n    H: m*n    R: m*m    z: m    x_post: n    P_post: n*n    nis: 1",
        "# Matrices are ROW-MAJOR. P, R and P_post are exactly symmetric.",
        f"# {len(blocks)} cases.",
    ]
    with open(OUT, "w") as f:
        f.write("\n".join(header) + "\n\n" + "\n\n".join(blocks) + "\n")

    print(f"wrote {len(blocks)} cases to {os.path.normpath(OUT)}")
    print("f64 textbook update errors against the 50-digit P+: entrywise metric (module docstring)")
    print("and whitened metric max|L^-1 dP L^-T| (P+ = L L^T)")
    print(f"{'case':<24} {'cond(P+)':>10} {'Joseph':>10} {'P-KHP':>10} {'Joseph/wh':>10} {'P-KHP/wh':>10}")
    for name, cond, ej, es, wj, ws in table:
        print(f"{name:<24} " + " ".join(f"{mpmath.nstr(v, 3):>10}" for v in (cond, ej, es, wj, ws)))


if __name__ == "__main__":
    main()
