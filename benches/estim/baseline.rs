//! The hand-written limit: one Joseph-form Kalman step on fixed-size nalgebra matrices,
//! written as tightly as we know how, with no validation beyond the pivot test that any
//! careful hand-written filter makes. The benchmark runs it beside estim, and the
//! integration test `baseline` checks that it agrees with estim to 1e-12.
//!
//! The tricks (issue 6):
//! - only one triangle of each symmetric product is computed, then mirrored:
//!   $P^- = (\Phi P)\Phi^\mathsf{T} + Q$ and $S = H U + R$;
//! - $U = P H^\mathsf{T}$ is computed once and serves $S$, the gain and the Joseph form;
//! - the gain comes from a square-root-free $LDL^\mathsf{T}$ of $S$ with the reciprocal
//!   pivots kept, so `M = 1` is a single division;
//! - the Joseph form is the rank-$2m$ update $P^+ = P + V K^\mathsf{T} + K V^\mathsf{T}$,
//!   $V = \tfrac12 K S - U$, which equals $(I - KH) P (I - KH)^\mathsf{T} + K R K^\mathsf{T}$
//!   for any gain $K$;
//! - every inner loop runs down a column (nalgebra is column-major), so it is a contiguous
//!   `axpy` the compiler vectorizes; the sums of a block of rows stay in registers and
//!   start from the first product;
//! - the mirror writes the upper triangle column by column (contiguous stores).
//!
//! Shared by the bench (`benches/estim.rs`) and the integration test (`tests/baseline.rs`)
//! through `#[path]`, so there is one copy.

// Matrix operands are taken by reference (`&a * b`): by value they are copied into the call.
#![allow(dead_code, clippy::op_ref)]

use nalgebra::{RealField, SMatrix, SVector};

/// A hand-written Joseph-form Kalman filter holding $(\hat x, P)$.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baseline<T, const N: usize> {
    /// $\hat x$.
    pub x: SVector<T, N>,
    /// $P$ (exactly symmetric).
    pub p: SMatrix<T, N, N>,
}

/// The most rows per register block of [`columns`].
const MAX_BLOCK: usize = 8;

/// Rows per register block of [`columns`]: 32 bytes, two SSE2 registers — four `f64` or
/// eight `f32`.
#[inline(always)]
fn block_rows<T>() -> usize {
    (32 / core::mem::size_of::<T>()).clamp(1, MAX_BLOCK)
}

/// The sums $\sum_k a_{ik}\,b(k, j)$ of the `rows` rows from `r0` of column `j`, kept in
/// registers, started from the first product (not from zero, which would cost an addition
/// the compiler may not drop).
#[inline(always)]
fn block<T: RealField + Copy, const R: usize, const K: usize>(
    a: &SMatrix<T, R, K>,
    b: &impl Fn(usize, usize) -> T,
    j: usize,
    r0: usize,
    rows: usize,
) -> [T; MAX_BLOCK] {
    let mut s = [T::zero(); MAX_BLOCK];
    if K == 0 {
        return s;
    }
    let f = b(0, j);
    for l in 0..rows {
        s[l] = a[(r0 + l, 0)] * f;
    }
    for k in 1..K {
        let f = b(k, j);
        for l in 0..rows {
            s[l] += a[(r0 + l, k)] * f;
        }
    }
    s
}

/// The product kernel: for every column `j < C` of a result, the sums
/// $\sum_k a_{ik}\,b(k, j)$ for the rows `i` of the blocks of [`block_rows`] rows that reach
/// the diagonal (`lower`: the blocks that hold rows `i ≥ j`) or for all rows, handed to
/// `out(i, j, sum)`. Each block's sums stay in registers over `k` ([`block`]).
#[inline(always)]
fn columns<T: RealField + Copy, const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<T, R, K>,
    b: impl Fn(usize, usize) -> T,
    lower: bool,
    mut out: impl FnMut(usize, usize, T),
) {
    let rows = block_rows::<T>();
    let full = R / rows;
    let rem = R % rows;
    for j in 0..C {
        let mut b0 = if lower { j / rows } else { 0 };
        while b0 < full {
            let r0 = b0 * rows;
            let acc = block::<T, R, K>(a, &b, j, r0, rows);
            for (l, acc) in acc.iter().enumerate().take(rows) {
                out(r0 + l, j, *acc);
            }
            b0 += 1;
        }
        if rem > 0 {
            let r0 = full * rows;
            let acc = block::<T, R, K>(a, &b, j, r0, rem);
            for (l, acc) in acc.iter().enumerate().take(rem) {
                out(r0 + l, j, *acc);
            }
        }
    }
}

/// Copies the lower triangle of `a` onto its upper one, column by column of the
/// destination (contiguous, so the copies can be stored in pairs).
#[inline(always)]
fn mirror_lower<T: RealField + Copy, const N: usize>(a: &mut SMatrix<T, N, N>) {
    for j in 1..N {
        for i in 0..j {
            a[(i, j)] = a[(j, i)];
        }
    }
}

impl<T: RealField + Copy, const N: usize> Baseline<T, N> {
    /// A filter at $(\hat x_0, P_0)$; `p` must be symmetric.
    pub fn new(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
        Self { x, p }
    }

    /// $\hat x^- = \Phi \hat x$, $P^- = \Phi P \Phi^\mathsf{T} + Q$ (`q` symmetric): the
    /// product $A = \Phi P$ in full (nalgebra's), then the lower triangle of
    /// $A \Phi^\mathsf{T} + Q$ by [`columns`], mirrored.
    #[inline]
    pub fn predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
        self.x = phi * &self.x;
        let a = phi * &self.p;
        let mut p = *q;
        columns::<T, N, N, N>(
            &a,
            |k, j| phi[(j, k)],
            true,
            |i, j, v| {
                if i >= j {
                    p[(i, j)] += v;
                }
            },
        );
        mirror_lower(&mut p);
        self.p = p;
    }

    /// The Joseph-form update with measurement `z` of $z = Hx + v$, $v \sim N(0, R)$.
    /// Returns the NIS, or `None` (and leaves the filter unchanged) when a pivot of
    /// $S = HPH^\mathsf{T} + R$ is not positive.
    #[inline]
    pub fn update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T> {
        let p = &self.p;
        let half = nalgebra::convert::<f64, T>(0.5);

        // U = P Hᵀ.
        let mut u = SMatrix::<T, N, M>::zeros();
        columns::<T, N, N, M>(p, |l, k| h[(k, l)], false, |i, k, v| u[(i, k)] = v);

        // S = H U + R, lower triangle, mirrored; then LDLᵀ in place (L strictly below the
        // diagonal, the reciprocal pivots kept apart).
        let mut s = *r;
        columns::<T, M, N, M>(
            h,
            |l, j| u[(l, j)],
            true,
            |i, j, v| {
                if i >= j {
                    s[(i, j)] += v;
                }
            },
        );
        mirror_lower(&mut s);
        let mut f = s;
        let mut dinv = SVector::<T, M>::zeros();
        for j in 0..M {
            let mut d = f[(j, j)];
            for k in 0..j {
                d -= f[(j, k)] * f[(j, k)] * f[(k, k)];
            }
            // Refuses zero, negative, NaN and infinite pivots.
            if d.partial_cmp(&T::zero()) != Some(core::cmp::Ordering::Greater) || !d.is_finite() {
                return None;
            }
            f[(j, j)] = d;
            dinv[j] = T::one() / d;
            for i in (j + 1)..M {
                let mut v = f[(i, j)];
                for k in 0..j {
                    v -= f[(i, k)] * f[(j, k)] * f[(k, k)];
                }
                f[(i, j)] = v * dinv[j];
            }
        }

        // K = U S⁻¹ = U L⁻ᵀ D⁻¹ L⁻¹, by columns: Z Lᵀ = U (forward), Y = Z D⁻¹,
        // K L = Y (backward).
        let mut k = u;
        for j in 0..M {
            for c in 0..j {
                let l = f[(j, c)];
                for i in 0..N {
                    let kic = k[(i, c)];
                    k[(i, j)] -= kic * l;
                }
            }
        }
        for j in 0..M {
            for i in 0..N {
                k[(i, j)] *= dinv[j];
            }
        }
        for j in (0..M).rev() {
            for c in (j + 1)..M {
                let l = f[(c, j)];
                for i in 0..N {
                    let kic = k[(i, c)];
                    k[(i, j)] -= kic * l;
                }
            }
        }

        // ν = z − H x̂;  x̂⁺ = x̂ + K ν;  NIS = Σ y² / d with L y = ν.
        let nu = z - h * &self.x;
        let x = self.x + &k * nu;
        let mut y = nu;
        let mut nis = T::zero();
        for i in 0..M {
            for c in 0..i {
                let yc = y[c];
                y[i] -= f[(i, c)] * yc;
            }
            nis += y[i] * y[i] * dinv[i];
        }

        // V = ½ K S − U;  P⁺ = P + V Kᵀ + K Vᵀ, lower triangle, mirrored.
        let mut v = -u;
        columns::<T, N, M, M>(&k, |c, j| s[(c, j)] * half, false, |i, j, w| v[(i, j)] += w);
        let mut pn = *p;
        columns::<T, N, M, N>(
            &v,
            |c, j| k[(j, c)],
            true,
            |i, j, w| {
                if i >= j {
                    pn[(i, j)] += w;
                }
            },
        );
        columns::<T, N, M, N>(
            &k,
            |c, j| v[(j, c)],
            true,
            |i, j, w| {
                if i >= j {
                    pn[(i, j)] += w;
                }
            },
        );
        mirror_lower(&mut pn);
        self.x = x;
        self.p = pn;
        Some(nis)
    }
}
