//! The square-root-free Cholesky factorization $A = L D L^\mathsf{T}$.

use crate::{Error, Quantity, Real};
use nalgebra::{SMatrix, SVector};

/// The square-root-free Cholesky factorization $A = L D L^\mathsf{T}$ of a symmetric
/// positive definite matrix, $L$ unit lower triangular, $D$ diagonal and positive.
///
/// Used for every positive-definiteness check and every solve with a covariance: the
/// Kalman gain $K = U S^{-1}$, the NIS $\nu^\mathsf{T} S^{-1}\nu$ and the NEES
/// (the guide's [Kalman filter loop][]). For `M = 1` it reduces to one division.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `M`: the matrix dimension.
///
/// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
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
    /// `T`) and $1/d_j$ is finite (a subnormal pivot is refused): a matrix that is singular
    /// to working precision is refused with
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
            // d_j = a_jj − Σ_{k<j} (l_jk l_jk) d_k
            let mut dj = a[(j, j)];
            for k in 0..j {
                let ljk = p[(j, k)];
                dj -= ljk * ljk * p[(k, k)];
            }
            let inv = T::one() / dj;
            // Refuses NaN (every comparison false), +∞ (not below itself), pivots at or
            // below ε·a_jj or the floor (−∞ among them), and pivots so small that their
            // reciprocal overflows (subnormal ones: the solves would turn them into ∞·0).
            if !(dj > eps * a[(j, j)]
                && dj > floor[j]
                && dj < T::lit(f64::INFINITY)
                && super::is_finite(inv))
            {
                return Err(Self::refusal(quantity, j, dj));
            }
            p[(j, j)] = dj;
            inv_d[j] = inv;
            // l_ij = (a_ij − Σ_{k<j} (l_ik l_jk) d_k) / d_j for i > j, entry by entry: plain
            // scalar sums, measured faster at n = 6…15 than column-slice updates (1.2–2×:
            // the short variable-length vector loops cost more than they save).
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

    /// The positive-definiteness test of [`new`](Self::new) without the factor: `Ok`
    /// exactly when `Ldlt::new(a)` is `Ok`, and the same error otherwise (the same pivots,
    /// from the same operations in the same order, so the same bits). The lower triangle
    /// and the diagonal of `a` are read and kept; its strict upper triangle is the work
    /// space ($\ell_{ik}$ stored at $(k, i)$, so that every inner sum runs down two
    /// contiguous columns) and is left holding $L^\mathsf{T}$. No copy of `a` and no factor
    /// returned: the proof of the filters' steps, which then mirror their lower triangle
    /// over the work space (Golub & Van Loan, *Matrix Computations*, 4th ed., alg. 4.1.2).
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] for `quantity`, naming the first failing pivot.
    #[inline(always)]
    pub(crate) fn prove_in_place(
        a: &mut SMatrix<T, M, M>,
        quantity: Quantity,
    ) -> Result<(), Error> {
        Self::prove_shifted(a, T::zero(), quantity)
    }

    /// [`prove_in_place`](Self::prove_in_place) of $A - s\\,\mathrm{diag}(A)$: with
    /// [`rigorous_shift`](Self::rigorous_shift) as `shift`, a pass proves $A$ itself
    /// positive definite, rounding errors included. The computed $LDL^\mathsf{T}$ of the
    /// shifted matrix $\tilde A$ is the exact one of $\tilde A + E$ with
    /// $|E| \le \gamma_{n+1} |L||D||L^\mathsf{T}|$ (Higham, *Accuracy and Stability of
    /// Numerical Algorithms*, 2nd ed., Thm. 10.3), whose diagonal is that of $\tilde A$ to
    /// rounding; so $\\|\Delta E \Delta\\|\_2 \le n\gamma_{n+1}(1 + \gamma_{n+1})$ with
    /// $\Delta = \mathrm{diag}(A)^{-1/2}$, and $\Delta A \Delta \succeq (s - n\gamma_{n+1}
    /// (1+\gamma_{n+1}) - \varepsilon) I \succ 0$ (the diagonal scaling of Rump 2006,
    /// *Verification of positive definiteness*, BIT 46). The plain test ($s = 0$) only proves
    /// that a matrix within rounding of $A$ is positive definite; near a condition number of
    /// $1/\varepsilon$ the computed pivots are rounding noise and can be positive for an
    /// indefinite $A$.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] for `quantity`, naming the first failing pivot.
    #[inline(always)]
    pub(crate) fn prove_shifted(
        a: &mut SMatrix<T, M, M>,
        shift: T,
        quantity: Quantity,
    ) -> Result<(), Error> {
        if M >= COLUMNS_FROM {
            return Self::prove_by_columns(a, shift, quantity);
        }
        let eps = T::default_epsilon();
        let keep = T::one() - shift;
        let mut d = SVector::<T, M>::zeros();
        // The pivots written out one by one up to six (unrolled!): measured, the Joseph
        // step (predict + update) at f64 (6, 3) 4 705 -> 4 354 instructions, f32 (6, 2)
        // 4 273 -> 3 889.
        unrolled!(M, j => {
            let ajj = a[(j, j)];
            // `keep` is 1 for the plain test: the same bits as `Ldlt::new`'s.
            let mut dj = ajj * keep;
            for k in 0..j {
                let ljk = a[(k, j)];
                dj -= ljk * ljk * d[k];
            }
            let inv = T::one() / dj;
            if !(dj > eps * ajj
                && dj > T::zero()
                && dj < T::lit(f64::INFINITY)
                && super::is_finite(inv))
            {
                return Err(Self::refusal(quantity, j, dj));
            }
            d[j] = dj;
            for i in (j + 1)..M {
                let mut v = a[(i, j)];
                for k in 0..j {
                    v -= a[(k, i)] * a[(k, j)] * d[k];
                }
                a[(j, i)] = v * inv;
            }
        });
        Ok(())
    }

    /// [`prove_shifted`](Self::prove_shifted), and `a` left exactly symmetric (its lower
    /// triangle mirrored over the work space; from [`COLUMNS_FROM`] rows on it already is):
    /// the end of the Joseph form's steps.
    ///
    /// # Errors
    /// As [`prove_shifted`](Self::prove_shifted).
    #[inline(always)]
    pub(crate) fn prove_symmetric(
        a: &mut SMatrix<T, M, M>,
        shift: T,
        quantity: Quantity,
    ) -> Result<(), Error> {
        Self::prove_shifted(a, shift, quantity)?;
        if M < COLUMNS_FROM {
            super::mirror_lower(a);
        }
        Ok(())
    }

    /// [`prove_shifted`] from [`COLUMNS_FROM`] rows on: the same pivots from the same
    /// operations in the same order (each $\ell_{ik}$ is $v \cdot d_k^{-1}$, each term
    /// $(\ell_{ik}\ell_{jk})\\,d_k$ subtracted in increasing $k$), another loop order: the
    /// lower triangle is copied onto the upper one, $L$ is formed in the strict lower
    /// triangle, a column of it at a time held in registers from the block of four rows
    /// that holds its first entry (rows $i > j$ run down contiguous columns; the few rows
    /// above are computed and dropped), and the lower triangle is copied back from the
    /// upper one, on `Err` too — so `a` is left as [`prove_shifted`] documents it (its
    /// strict upper triangle holding a copy of the lower one).
    ///
    /// [`prove_shifted`]: Self::prove_shifted
    #[inline(always)]
    fn prove_by_columns(
        a: &mut SMatrix<T, M, M>,
        shift: T,
        quantity: Quantity,
    ) -> Result<(), Error> {
        super::mirror_lower(a);
        let eps = T::default_epsilon();
        let keep = T::one() - shift;
        let mut d = [T::zero(); M];
        for j in 0..M {
            let ajj = a[(j, j)];
            let mut dj = ajj * keep;
            for (k, dk) in d.iter().enumerate().take(j) {
                let ljk = a[(j, k)];
                dj -= ljk * ljk * *dk;
            }
            let inv = T::one() / dj;
            if !(dj > eps * ajj
                && dj > T::zero()
                && dj < T::lit(f64::INFINITY)
                && super::is_finite(inv))
            {
                super::mirror_upper(a);
                return Err(Self::refusal(quantity, j, dj));
            }
            d[j] = dj;
            let v = match (j + 1) / 4 {
                0 => lower_column::<T, M, 0>(a, &d, j),
                1 => lower_column::<T, M, 4>(a, &d, j),
                2 => lower_column::<T, M, 8>(a, &d, j),
                3 => lower_column::<T, M, 12>(a, &d, j),
                4 => lower_column::<T, M, 16>(a, &d, j),
                5 => lower_column::<T, M, 20>(a, &d, j),
                _ => lower_column::<T, M, 24>(a, &d, j),
            };
            // Every row by a constant index, so that the column stays in registers.
            let column = &mut a.data.0[j];
            for (i, (l, v)) in column.iter_mut().zip(v).enumerate() {
                if i > j {
                    *l = v * inv;
                }
            }
        }
        super::mirror_upper(a);
        Ok(())
    }

    /// The shift $s = (n+1)(n+2)\\,\varepsilon$ of [`prove_shifted`](Self::prove_shifted)
    /// that makes its pass a proof: it exceeds $n\gamma_{n+1}(1+\gamma_{n+1}) + \varepsilon$
    /// for every $n$ with $(n+1)(n+2)\varepsilon < 1/2$. It refuses a covariance whose
    /// correlation matrix has an eigenvalue below $s$ (4.4e-15 at $n = 3$, 6.0e-14 at
    /// $n = 15$ in `f64`).
    #[inline(always)]
    pub(crate) fn rigorous_shift() -> T {
        T::lit(((M + 1) * (M + 2)) as f64) * T::default_epsilon()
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

/// From this many rows on, [`Ldlt::prove_shifted`] forms $L$ a column at a time in registers
/// ([`Ldlt::prove_by_columns`]): measured (callgrind) 5 160 → 4 540 instructions for the
/// proof of the 15-state INS's $P^-$ (the two copies of the triangles included); below,
/// the scalar sums of [`Ldlt::new`] cost less than those copies.
const COLUMNS_FROM: usize = 12;

/// Column `j` of $L$ before its scaling by $d_j^{-1}$, from row `FROM` ($\le j + 1$) on:
/// $v_i = a_{ij} - \sum_{k<j} (\ell_{ik}\ell_{jk})\\,d_k$ with $\ell$ in the strict lower
/// triangle of `a` (the rows $i \le j$ are not entries of $L$: computed, then dropped).
#[inline(always)]
fn lower_column<T: Real, const M: usize, const FROM: usize>(
    a: &SMatrix<T, M, M>,
    d: &[T; M],
    j: usize,
) -> [T; M] {
    let columns = &a.data.0;
    let from = FROM.min(M);
    let mut v = [T::zero(); M];
    v[from..].copy_from_slice(&columns[j][from..]);
    for (column, &dk) in columns.iter().zip(d).take(j) {
        let ljk = column[j];
        for i in from..M {
            v[i] -= column[i] * ljk * dk;
        }
    }
    v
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

    /// From [`COLUMNS_FROM`] rows on the proof forms $L$ a column at a time: the same
    /// verdict and the same failing pivot, to the bit, as [`Ldlt::new`]'s scalar sums, for
    /// positive definite, nearly singular and indefinite matrices at 12, 15 and 30 rows,
    /// in f64 and f32; the lower triangle and the diagonal are kept.
    #[test]
    fn proof_by_columns_equals_the_scalar_factorization() {
        fn case<T: Real, const M: usize>(seed: u64) {
            let mut state = seed;
            let mut uniform = || {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            };
            for shape in 0..6 {
                let b = SMatrix::<f64, M, M>::from_fn(|_, _| uniform());
                let mut a = b * b.transpose();
                match shape {
                    0 => a += SMatrix::identity(),
                    // Nearly singular: a tiny ridge over a rank-deficient product.
                    1 => {
                        let c = SMatrix::<f64, M, 3>::from_fn(|_, _| uniform());
                        a = c * c.transpose() + SMatrix::identity() * 1e-12;
                    }
                    // Indefinite, failing early or late.
                    2 => a[(1, 1)] = -1.0,
                    3 => a -= SMatrix::identity() * (a.trace() / M as f64 * 0.5),
                    4 => a[(M - 1, M - 1)] = 0.0,
                    _ => a = SMatrix::identity() * 1e20 + b * b.transpose(),
                }
                let a = a.map(T::lit);
                let mut work = a;
                let proved = Ldlt::prove_in_place(&mut work, Quantity::Covariance);
                let factored = Ldlt::new(&a, Quantity::Covariance).map(|_| ());
                assert_eq!(proved, factored, "shape {shape}, n = {M}");
                for j in 0..M {
                    for i in j..M {
                        assert_eq!(
                            work[(i, j)].to_f64().to_bits(),
                            a[(i, j)].to_f64().to_bits()
                        );
                    }
                }
            }
        }
        case::<f64, 12>(1);
        case::<f64, 15>(2);
        case::<f32, 15>(3);
        case::<f64, 30>(4);
        case::<f32, 30>(5);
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
    fn ldlt_solves_from_the_right() {
        use nalgebra::SMatrix;
        let a = Matrix3::<f64>::new(4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0);
        let f = Ldlt::new(&a, Quantity::Covariance).unwrap();
        let b = SMatrix::<f64, 5, 3>::from_fn(|i, j| (i as f64 - 2.0) * (j as f64 + 0.5));
        let x = f.solve_right(&b);
        assert!((x * a - b).abs().max() < 1e-14);
        assert!((x.transpose() - f.solve(&b.transpose())).abs().max() < 1e-14);
    }
}
