//! Small dense linear algebra on fixed-size matrices, shared by every filter.
//!
//! One implementation of each mechanism, used everywhere: the square-root-free Cholesky
//! factorization [`Ldlt`] (positive-definiteness checks, gain solves, NIS and NEES), the
//! finiteness and symmetry checks, and exact symmetrization. Nothing here allocates, and no
//! function panics: every index is bounded by the const dimensions.

use crate::{Error, Quantity, Real};
use nalgebra::{SMatrix, SVector};

/// Returns the first non-finite entry of `a` as `(row, col)`, or `None` if all are finite.
#[inline]
pub fn first_non_finite<T: Real, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
) -> Option<(usize, usize)> {
    for c in 0..C {
        for r in 0..R {
            if !a[(r, c)].is_finite() {
                return Some((r, c));
            }
        }
    }
    None
}

/// `Ok` if every entry of `a` is finite, else [`Error::NonFinite`] naming `quantity` and
/// the first non-finite entry.
///
/// The test is one sum of the entries and one branch; only a sum that is not finite (an
/// entry that is not, or an overflow of finite ones) has the entries looked at one by one,
/// off the hot path.
#[inline]
pub fn ensure_finite<T: Real, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
    quantity: Quantity,
) -> Result<(), Error> {
    if R * C == 1 {
        // One entry: its classification (a test of its exponent bits) measured faster
        // than the subtraction and comparison of `is_finite` (f64 (3, 1) update).
        return match first_non_finite(a) {
            None => Ok(()),
            Some((row, col)) => Err(Error::NonFinite { quantity, row, col }),
        };
    }
    if is_finite(entry_sum(a)) {
        Ok(())
    } else {
        non_finite_entry(a, quantity)
    }
}

/// The exact check behind [`ensure_finite`]'s sum.
#[cold]
#[inline(never)]
fn non_finite_entry<T: Real, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
    quantity: Quantity,
) -> Result<(), Error> {
    match first_non_finite(a) {
        None => Ok(()),
        Some((row, col)) => Err(Error::NonFinite { quantity, row, col }),
    }
}

/// `Ok` if every entry of a computed result is finite, else [`Error::NonFiniteResult`].
#[inline]
pub fn ensure_finite_result<T: Real, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
    quantity: Quantity,
) -> Result<(), Error> {
    // The guard first (one sum, no branch per entry); the entries one by one only when it
    // is not finite, which an overflowing sum of finite entries can also make it.
    if is_finite(entry_sum(a)) || first_non_finite(a).is_none() {
        Ok(())
    } else {
        Err(Error::NonFiniteResult { quantity })
    }
}

/// $\sum_{ij} a_{ij}$ in eight lanes added pairwise: the guard of
/// [`product_columns_checked`] for a vector or matrix (finite when every entry is finite
/// and the sum does not overflow, never finite otherwise: NaN and ±∞ propagate through
/// additions). One sum replaces `R·C` branches, and the guards of several results can be
/// tested with one branch; the eight independent partial sums keep the loop free of a
/// serial chain of additions, so it vectorizes.
#[inline(always)]
pub(crate) fn entry_sum<T: Real, const R: usize, const C: usize>(a: &SMatrix<T, R, C>) -> T {
    const LANES: usize = 8;
    let (chunks, rest) = a.as_slice().as_chunks::<LANES>();
    // Lanes start from −0, the identity of addition (x + (−0) = x for every x, −0 and NaN
    // included), which the compiler folds away; from +0 each lane would cost an addition.
    let mut acc = [-T::zero(); LANES];
    for chunk in chunks {
        for (sum, v) in acc.iter_mut().zip(chunk) {
            *sum += *v;
        }
    }
    for (sum, v) in acc.iter_mut().zip(rest) {
        *sum += *v;
    }
    tree_sum8(&acc)
}

/// `true` when `v` is finite: $v - v = 0$ exactly then (NaN and ±∞ give NaN). One
/// subtraction and one comparison.
#[inline(always)]
#[allow(clippy::eq_op)] // v − v is the point: it is NaN exactly for NaN and ±∞
pub(crate) fn is_finite<T: Real>(v: T) -> bool {
    v - v == T::zero()
}

/// $\sum_i a_i$ of eight terms added pairwise (a balanced tree): three dependent
/// additions instead of eight, so that a check summed last adds little latency to the
/// filter step it guards.
#[inline(always)]
pub(crate) fn tree_sum8<T: Real>(a: &[T; 8]) -> T {
    ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
}

/// The exact symmetric part $\tfrac12 (A + A^\mathsf{T})$.
///
/// Floating-point addition is commutative, so the result is symmetric bit for bit.
#[inline]
pub fn symmetrize<T: Real, const N: usize>(a: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    let half = T::lit(0.5);
    let mut s = *a;
    for c in 0..N {
        for r in (c + 1)..N {
            let v = (a[(r, c)] + a[(c, r)]) * half;
            s[(r, c)] = v;
            s[(c, r)] = v;
        }
    }
    s
}

/// Copies the lower triangle of `a` onto its upper one, making `a` exactly symmetric.
#[inline]
pub(crate) fn mirror_lower<T: Real, const N: usize>(a: &mut SMatrix<T, N, N>) {
    // Column by column of the destination (contiguous in memory), so that the copies can
    // be stored in pairs and a later load of a column finds whole stores to forward from.
    for j in 1..N {
        for i in 0..j {
            a[(i, j)] = a[(j, i)];
        }
    }
}

/// Copies the upper triangle of `a` onto its lower one, making `a` exactly symmetric.
#[inline]
pub(crate) fn mirror_upper<T: Real, const N: usize>(a: &mut SMatrix<T, N, N>) {
    for c in 0..N {
        for r in (c + 1)..N {
            a[(r, c)] = a[(c, r)];
        }
    }
}

/// The most rows per register block of [`product_columns`].
const MAX_BLOCK: usize = 8;

/// Rows per register block of [`product_columns`]: 32 bytes, two SSE2 registers (one AVX
/// register) — four `f64` or eight `f32`.
#[inline(always)]
fn block_rows<T>() -> usize {
    (32 / core::mem::size_of::<T>()).clamp(1, MAX_BLOCK)
}

/// Whether [`product_columns_within`] limited to the rows below `rows` skips any row block
/// of a result of `total` rows (whether a block starts at or after `rows`).
#[inline(always)]
pub(crate) fn skips_row_blocks<T>(total: usize, rows: usize) -> bool {
    let block = block_rows::<T>();
    rows.div_ceil(block) * block < total
}

/// The product kernel of the filters: for every column `j < C` of a result, the sums
/// $s_{ij} = \sum_k a_{ik}\, b(k, j)$, handed to `out(i, j, s_ij)`, for all rows `i`, or,
/// with `lower`, for the rows of the blocks of [`block_rows`] rows that hold rows `i ≥ j`
/// (a block straddling the diagonal also yields a few `i < j`, which `out` skips).
///
/// Each block's sums stay in registers while `k` runs, and `b` is read once per `k`; with
/// `lower`, a symmetric product costs about half of a full one. Nothing allocates; every
/// index is below the const dimensions.
#[inline(always)]
pub(crate) fn product_columns<T: Real, const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<T, R, K>,
    b: impl Fn(usize, usize) -> T,
    lower: bool,
    mut out: impl FnMut(usize, usize, T),
) {
    columns::<T, R, K, C, false>(a, &b, lower, R, C, |i, j, s| {
        out(i, j, s);
        -T::zero()
    });
}

/// [`product_columns`] whose `out` returns the value it stored (or −0 for a skipped
/// entry: the identity of addition, which costs nothing), and which returns the sum of those values: a guard, finite when every value is
/// finite and the sum does not overflow, never finite when a value is not (NaN and ±∞
/// propagate through additions). A caller that finds the guard non-finite checks the
/// stored values one by one ([`first_non_finite`]) to tell the two cases apart, off the hot
/// path. The guard is summed in one register per row of the block, next to the sums: one
/// addition per entry, no chain of dependent additions and no re-reading of the result.
#[inline(always)]
pub(crate) fn product_columns_checked<T: Real, const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<T, R, K>,
    b: impl Fn(usize, usize) -> T,
    lower: bool,
    out: impl FnMut(usize, usize, T) -> T,
) -> T {
    columns::<T, R, K, C, true>(a, &b, lower, R, C, out)
}

/// [`product_columns_checked`] for the rows below `rows` and the columns below `cols`
/// only: the row blocks that start at or after `rows`, and the columns from `cols`, are
/// not computed (a block straddling `rows` is, whole).
#[inline(always)]
pub(crate) fn product_columns_within<T: Real, const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<T, R, K>,
    b: impl Fn(usize, usize) -> T,
    lower: bool,
    rows: usize,
    cols: usize,
    out: impl FnMut(usize, usize, T) -> T,
) -> T {
    columns::<T, R, K, C, true>(a, &b, lower, rows, cols, out)
}

/// The kernel behind [`product_columns`] and [`product_columns_checked`] (`CHECK`: sum the
/// guard).
#[inline(always)]
fn columns<T: Real, const R: usize, const K: usize, const C: usize, const CHECK: bool>(
    a: &SMatrix<T, R, K>,
    b: &impl Fn(usize, usize) -> T,
    lower: bool,
    rows: usize,
    cols: usize,
    mut out: impl FnMut(usize, usize, T) -> T,
) -> T {
    let block = block_rows::<T>();
    let full = R / block;
    let rem = R % block;
    // From −0, the identity of addition, so that the first addition folds away (as in
    // `entry_sum`).
    let mut check = [-T::zero(); MAX_BLOCK];
    let mut emit = |r0: usize, rows: usize, j: usize, s: &[T; MAX_BLOCK]| {
        for l in 0..rows {
            let v = out(r0 + l, j, s[l]);
            if CHECK {
                check[l] += v;
            }
        }
    };
    for j in 0..C.min(cols) {
        let mut b0 = if lower { j / block } else { 0 };
        while b0 < full && b0 * block < rows {
            let r0 = b0 * block;
            emit(r0, block, j, &block_sums::<T, R, K>(a, b, j, r0, block));
            b0 += 1;
        }
        if rem > 0 && full * block < rows {
            let r0 = full * block;
            emit(r0, rem, j, &block_sums::<T, R, K>(a, b, j, r0, rem));
        }
    }
    // Only the lanes of a block hold checks (`block` is a constant where this is inlined).
    if block >= MAX_BLOCK {
        tree_sum8(&check)
    } else if block >= 4 {
        (check[0] + check[1]) + (check[2] + check[3])
    } else if block >= 2 {
        check[0] + check[1]
    } else {
        check[0]
    }
}

/// The sums of one block of `rows` rows from `r0` of column `j` (`rows` is a constant
/// where this is inlined, so the sums stay in registers).
#[inline(always)]
fn block_sums<T: Real, const R: usize, const K: usize>(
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
    // The sums start from the first products rather than from zero: `0 + x` is not `x`
    // to the compiler (it differs for x = −0), so an addition per sum is saved.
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

/// Checks symmetry to a relative tolerance:
/// $|A_{ij} - A_{ji}| \le \mathrm{tol}\\\\,\sqrt{|A_{ii}|\\\\,|A_{jj}|}$ for all $i \ne j$.
///
/// The scale $\sqrt{|A_{ii} A_{jj}|}$ bounds $|A_{ij}|$ for a positive semi-definite matrix
/// (Cauchy–Schwarz), so the test is independent of the units of each state.
pub fn ensure_symmetric<T: Real, const N: usize>(
    a: &SMatrix<T, N, N>,
    tol: T,
    quantity: Quantity,
) -> Result<(), Error> {
    for c in 0..N {
        for r in (c + 1)..N {
            let d = (a[(r, c)] - a[(c, r)]).abs();
            let scale = (a[(r, r)].abs() * a[(c, c)].abs()).sqrt();
            // Anything but `d <= tol·scale` fails, NaN included.
            let within = matches!(
                d.partial_cmp(&(tol * scale)),
                Some(core::cmp::Ordering::Less | core::cmp::Ordering::Equal)
            );
            if !within {
                return Err(Error::NotSymmetric {
                    quantity,
                    row: r,
                    col: c,
                    difference: d.to_f64(),
                });
            }
        }
    }
    Ok(())
}

/// The square-root-free Cholesky factorization $A = L D L^\mathsf{T}$ of a symmetric
/// positive definite matrix, $L$ unit lower triangular, $D$ diagonal and positive.
///
/// Used for every positive-definiteness check and every solve with a covariance: the
/// Kalman gain $K = U S^{-1}$, the NIS $\nu^\mathsf{T} S^{-1}\nu$ and the NEES
/// (SPEC.md §3). For `M = 1` it reduces to one division.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `M`: the matrix dimension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ldlt<T: Real, const M: usize> {
    /// Strictly lower part holds $L$ (unit diagonal implied); the diagonal holds $D$.
    packed: SMatrix<T, M, M>,
    /// $1/d_j$, so that the solves multiply instead of dividing.
    inv_d: SVector<T, M>,
}

impl<T: Real, const M: usize> Ldlt<T, M> {
    /// Factorizes the symmetric matrix `a`, reading only its lower triangle.
    ///
    /// A pivot $d_j$ is accepted only if $d_j > \varepsilon\\,a_{jj}$ (machine epsilon of
    /// `T`): a matrix that is singular to working precision is refused with
    /// [`Error::NotPositiveDefinite`] rather than producing an enormous, meaningless inverse.
    pub fn new(a: &SMatrix<T, M, M>, quantity: Quantity) -> Result<Self, Error> {
        Self::with_pivot_floor(a, &SVector::zeros(), quantity)
    }

    /// As [`new`](Self::new), but a pivot must also exceed `floor[j]`: the rounding error
    /// with which $a_{jj}$ was computed, when $a$ is a sum of products whose terms are much
    /// larger than the result (an innovation covariance $S = HPH^\mathsf{T} + R$ after
    /// cancellation). A pivot below its floor has no correct digits.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] naming the first failing pivot.
    #[inline]
    pub fn with_pivot_floor(
        a: &SMatrix<T, M, M>,
        floor: &SVector<T, M>,
        quantity: Quantity,
    ) -> Result<Self, Error> {
        Self::factor(a, floor, quantity)
    }

    /// The body of [`with_pivot_floor`](Self::with_pivot_floor), always inlined into the
    /// filters' update (`M` is small there and the call would cost more than the work).
    #[inline(always)]
    pub(crate) fn factor(
        a: &SMatrix<T, M, M>,
        floor: &SVector<T, M>,
        quantity: Quantity,
    ) -> Result<Self, Error> {
        let eps = T::default_epsilon();
        let mut p = *a;
        let mut inv_d = SVector::<T, M>::zeros();
        for j in 0..M {
            // d_j = a_jj − Σ_{k<j} l_jk² d_k
            let mut dj = a[(j, j)];
            for k in 0..j {
                let ljk = p[(j, k)];
                dj -= ljk * ljk * p[(k, k)];
            }
            // Refuses NaN (every comparison false), +∞ (not below itself),
            // and pivots at or below ε·a_jj or the floor (−∞ among them).
            if !(dj > eps * a[(j, j)] && dj > floor[j] && dj < T::lit(f64::INFINITY)) {
                return Err(Self::refusal(quantity, j, dj));
            }
            p[(j, j)] = dj;
            let inv = T::one() / dj;
            inv_d[j] = inv;
            for i in (j + 1)..M {
                let mut v = a[(i, j)];
                for k in 0..j {
                    v -= p[(i, k)] * p[(j, k)] * p[(k, k)];
                }
                p[(i, j)] = v * inv;
            }
        }
        Ok(Ldlt { packed: p, inv_d })
    }

    /// The error of a refused pivot, off the hot path.
    #[cold]
    #[inline(never)]
    fn refusal(quantity: Quantity, pivot: usize, value: T) -> Error {
        Error::NotPositiveDefinite {
            quantity,
            pivot,
            value: value.to_f64(),
        }
    }

    /// The diagonal $D$.
    pub fn d(&self) -> SVector<T, M> {
        self.packed.diagonal()
    }

    /// The unit lower-triangular factor $L$.
    pub fn l(&self) -> SMatrix<T, M, M> {
        let mut l = SMatrix::<T, M, M>::identity();
        for c in 0..M {
            for r in (c + 1)..M {
                l[(r, c)] = self.packed[(r, c)];
            }
        }
        l
    }

    /// Solves $L y = b$ in place (forward substitution) for each column of `b`.
    #[inline]
    fn forward<const C: usize>(&self, b: &mut SMatrix<T, M, C>) {
        for c in 0..C {
            for i in 0..M {
                let mut v = b[(i, c)];
                for k in 0..i {
                    v -= self.packed[(i, k)] * b[(k, c)];
                }
                b[(i, c)] = v;
            }
        }
    }

    /// Solves $A X = B$ for `X`: $X = L^{-\mathsf{T}} D^{-1} L^{-1} B$.
    #[inline]
    pub fn solve<const C: usize>(&self, b: &SMatrix<T, M, C>) -> SMatrix<T, M, C> {
        let mut x = *b;
        self.forward(&mut x);
        for i in 0..M {
            for c in 0..C {
                x[(i, c)] *= self.inv_d[i];
            }
        }
        for c in 0..C {
            for i in (0..M).rev() {
                let mut v = x[(i, c)];
                for k in (i + 1)..M {
                    v -= self.packed[(k, i)] * x[(k, c)];
                }
                x[(i, c)] = v;
            }
        }
        x
    }

    /// Solves $X A = B$ for `X` ($X = B A^{-1}$, the Kalman gain $K = U S^{-1}$) by
    /// columns of length `R`: $Z L^\mathsf{T} = B$ forward, $Y = Z D^{-1}$, then $X L = Y$
    /// backward. Every inner loop is a contiguous column update of the result.
    #[inline]
    pub(crate) fn solve_right<const R: usize>(&self, b: &SMatrix<T, R, M>) -> SMatrix<T, R, M> {
        let mut x = *b;
        for j in 0..M {
            for k in 0..j {
                let l = self.packed[(j, k)];
                for i in 0..R {
                    let v = x[(i, k)];
                    x[(i, j)] -= v * l;
                }
            }
        }
        for j in 0..M {
            let inv = self.inv_d[j];
            for i in 0..R {
                x[(i, j)] *= inv;
            }
        }
        for j in (0..M).rev() {
            for k in (j + 1)..M {
                let l = self.packed[(k, j)];
                for i in 0..R {
                    let v = x[(i, k)];
                    x[(i, j)] -= v * l;
                }
            }
        }
        x
    }

    /// The quadratic form $b^\mathsf{T} A^{-1} b = \sum_i y_i^2 / d_i$ with $L y = b$:
    /// always $\ge 0$.
    #[inline]
    pub fn inverse_quadratic_form(&self, b: &SVector<T, M>) -> T {
        let mut y = *b;
        self.forward(&mut y);
        // From −0, the identity of addition (folded away; +0 would cost an addition).
        let mut q = -T::zero();
        for i in 0..M {
            q += y[i] * y[i] * self.inv_d[i];
        }
        q
    }

    /// $\ln\det A = \sum_i \ln d_i$.
    pub fn ln_determinant(&self) -> T {
        let mut s = T::zero();
        for i in 0..M {
            s += self.packed[(i, i)].ln();
        }
        s
    }
}

/// Validates a covariance matrix: finite, symmetric within `tol` (see [`ensure_symmetric`])
/// and positive definite ([`Ldlt`]); returns its exact symmetric part.
pub fn validate_covariance<T: Real, const N: usize>(
    a: &SMatrix<T, N, N>,
    tol: T,
    quantity: Quantity,
) -> Result<SMatrix<T, N, N>, Error> {
    ensure_finite(a, quantity)?;
    ensure_symmetric(a, tol, quantity)?;
    let s = symmetrize(a);
    Ldlt::new(&s, quantity)?;
    Ok(s)
}

/// Validates a positive *semi*-definite noise covariance (a $Q$ may be singular): finite,
/// symmetric within `tol`, non-negative diagonal, and $A + \delta I$ positive definite for
/// $\delta = \sqrt{\varepsilon}\\\\,\max_i A_{ii}$ (the zero matrix is accepted). Returns the exact
/// symmetric part.
pub fn validate_psd<T: Real, const N: usize>(
    a: &SMatrix<T, N, N>,
    tol: T,
    quantity: Quantity,
) -> Result<SMatrix<T, N, N>, Error> {
    ensure_finite(a, quantity)?;
    ensure_symmetric(a, tol, quantity)?;
    let s = symmetrize(a);
    let mut max_diag = T::zero();
    for i in 0..N {
        let d = s[(i, i)];
        if d < T::zero() {
            return Err(Error::NegativeDiagonal {
                quantity,
                index: i,
                value: d.to_f64(),
            });
        }
        if d > max_diag {
            max_diag = d;
        }
    }
    if max_diag == T::zero() {
        // A PSD matrix with a zero diagonal is zero.
        return match s.iter().position(|v| *v != T::zero()) {
            None => Ok(s),
            Some(k) => Err(Error::NotPositiveDefinite {
                quantity,
                pivot: k % N,
                value: 0.0,
            }),
        };
    }
    let delta = T::default_epsilon().sqrt() * max_diag;
    let mut shifted = s;
    for i in 0..N {
        shifted[(i, i)] += delta;
    }
    Ldlt::new(&shifted, quantity)?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn ldlt_reconstructs_and_solves() {
        let a = Matrix3::<f64>::new(4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0);
        let f = Ldlt::new(&a, Quantity::Covariance).unwrap();
        let l = f.l();
        let d = Matrix3::from_diagonal(&f.d());
        let back = l * d * l.transpose();
        assert!((back - a).abs().max() < 1e-14);
        let b = Vector3::new(1.0, -2.0, 0.5);
        let x = f.solve(&b);
        assert!((a * x - b).abs().max() < 1e-14);
        let q = f.inverse_quadratic_form(&b);
        assert!((q - b.dot(&x)).abs() < 1e-14);
        let det = a.determinant();
        assert!((f.ln_determinant() - det.ln()).abs() < 1e-13);
    }

    #[test]
    fn ldlt_refuses_indefinite_and_singular() {
        let a = Matrix3::<f64>::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(matches!(
            Ldlt::new(&a, Quantity::InnovationCovariance),
            Err(Error::NotPositiveDefinite { pivot: 1, .. })
        ));
        let singular = Matrix3::<f64>::new(1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(Ldlt::new(&singular, Quantity::Covariance).is_err());
        let nan = Matrix3::new(f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(Ldlt::new(&nan, Quantity::Covariance).is_err());
        // An infinite pivot, first or later, in f64 and f32.
        let inf = Matrix3::new(1.0, 0.0, 0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0, 1.0);
        assert!(matches!(
            Ldlt::new(&inf, Quantity::Covariance),
            Err(Error::NotPositiveDefinite { pivot: 1, .. })
        ));
        let inf32 = nalgebra::Matrix1::new(f32::INFINITY);
        assert!(Ldlt::new(&inf32, Quantity::Covariance).is_err());
        assert!(Ldlt::new(&nalgebra::Matrix1::new(f32::MAX), Quantity::Covariance).is_ok());
    }

    #[test]
    fn symmetrize_is_exact() {
        let a = Matrix3::<f64>::new(1.0, 0.1, 0.3, 0.2, 2.0, 0.7, 0.30000000000000004, 0.5, 3.0);
        let s = symmetrize(&a);
        assert_eq!(s, s.transpose());
    }

    #[test]
    fn finiteness_checks_find_the_entry() {
        let mut a = Matrix3::<f64>::identity();
        assert!(ensure_finite_result(&a, Quantity::State).is_ok());
        a[(2, 1)] = f64::INFINITY;
        assert_eq!(first_non_finite(&a), Some((2, 1)));
        assert!(ensure_finite_result(&a, Quantity::State).is_err());
        a[(2, 1)] = f64::NAN;
        assert!(ensure_finite_result(&a, Quantity::State).is_err());
        // ensure_finite names the first non-finite entry; its guard sum overflowing on
        // finite entries is not a refusal; −∞ and +∞ that would cancel are both found.
        assert_eq!(
            ensure_finite(&a, Quantity::Measurement),
            Err(Error::NonFinite {
                quantity: Quantity::Measurement,
                row: 2,
                col: 1
            })
        );
        let huge = Matrix3::<f64>::from_element(f64::MAX);
        assert!(!is_finite(entry_sum(&huge)));
        assert!(ensure_finite(&huge, Quantity::Measurement).is_ok());
        let mut opposite = Matrix3::<f32>::zeros();
        opposite[(0, 1)] = f32::INFINITY;
        opposite[(1, 2)] = f32::NEG_INFINITY;
        assert!(ensure_finite(&opposite, Quantity::Measurement).is_err());
        let one = nalgebra::Vector1::new(f64::NAN);
        assert!(ensure_finite(&one, Quantity::Measurement).is_err());
        assert!(ensure_finite(&nalgebra::Vector1::new(f64::MAX), Quantity::State).is_ok());
    }

    #[test]
    fn psd_accepts_singular_refuses_negative() {
        let q = Matrix3::<f64>::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0);
        assert!(validate_psd(&q, 1e-8, Quantity::ProcessNoise).is_ok());
        let neg = Matrix3::<f64>::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0);
        assert!(matches!(
            validate_psd(&neg, 1e-8, Quantity::ProcessNoise),
            Err(Error::NegativeDiagonal { index: 0, .. })
        ));
        let indefinite = Matrix3::<f64>::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 2.0);
        assert!(validate_psd(&indefinite, 1e-8, Quantity::ProcessNoise).is_err());
    }

    #[test]
    fn product_kernels_match_nalgebra() {
        use nalgebra::SMatrix;
        let a = SMatrix::<f64, 7, 5>::from_fn(|i, j| (i as f64 + 1.0) * 0.3 - j as f64 * 0.7);
        let b = SMatrix::<f64, 5, 6>::from_fn(|i, j| (i * j) as f64 * 0.1 - 0.4);
        let full = a * b;
        let mut got = SMatrix::<f64, 7, 6>::from_element(f64::NAN);
        product_columns::<f64, 7, 5, 6>(&a, |k, j| b[(k, j)], false, |i, j, v| got[(i, j)] = v);
        assert!((got - full).abs().max() < 1e-14);
        // Lower: every entry i ≥ j is handed out (some above the diagonal may be too).
        let mut lower = SMatrix::<f64, 7, 6>::from_element(f64::NAN);
        product_columns::<f64, 7, 5, 6>(&a, |k, j| b[(k, j)], true, |i, j, v| lower[(i, j)] = v);
        for j in 0..6 {
            for i in j..7 {
                assert!((lower[(i, j)] - full[(i, j)]).abs() < 1e-14);
            }
        }
        let mut sink = SMatrix::<f64, 7, 6>::zeros();
        let finite = product_columns_checked::<f64, 7, 5, 6>(
            &a,
            |k, j| b[(k, j)],
            true,
            |i, j, v| {
                sink[(i, j)] = v;
                v
            },
        );
        assert!(finite.is_finite());
        let blown = product_columns_checked::<f64, 7, 5, 6>(
            &a,
            |k, j| b[(k, j)],
            true,
            |i, j, v| {
                if (i, j) == (6, 5) { f64::INFINITY } else { v }
            },
        );
        assert!(!blown.is_finite());
        // f32 blocks are eight rows.
        let a32 = a.map(|v| v as f32);
        let b32 = b.map(|v| v as f32);
        let mut got32 = SMatrix::<f32, 7, 6>::zeros();
        product_columns::<f32, 7, 5, 6>(
            &a32,
            |k, j| b32[(k, j)],
            false,
            |i, j, v| got32[(i, j)] = v,
        );
        assert!((got32 - a32 * b32).abs().max() < 1e-5);
    }

    #[test]
    fn ldlt_solves_from_the_right() {
        use nalgebra::SMatrix;
        let a = Matrix3::<f64>::new(4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0);
        let f = Ldlt::new(&a, Quantity::Covariance).unwrap();
        let b = SMatrix::<f64, 5, 3>::from_fn(|i, j| (i as f64 - 2.0) * (j as f64 + 0.5));
        let x = f.solve_right(&b);
        assert!((x * a - b).abs().max() < 1e-14);
        assert!((x.transpose() - f.solve(&b.transpose())).abs().max() < 1e-14);
    }

    #[test]
    fn mirrors_make_exactly_symmetric_matrices() {
        let a = Matrix3::<f64>::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0);
        let mut lower = a;
        mirror_lower(&mut lower);
        assert_eq!(
            lower,
            Matrix3::new(1.0, 4.0, 7.0, 4.0, 5.0, 8.0, 7.0, 8.0, 9.0)
        );
        let mut upper = a;
        mirror_upper(&mut upper);
        assert_eq!(
            upper,
            Matrix3::new(1.0, 2.0, 3.0, 2.0, 5.0, 6.0, 3.0, 6.0, 9.0)
        );
    }
}
