//! The Joseph form: $P$ stored as it is (the guide's [Kalman filter loop][], [covariance forms][]).
//!
//! [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
//! [covariance forms]: crate::guide::kalman_filter#three-covariance-forms

use super::{CovarianceFactor, Decorrelation, NoiseCheck, sealed};
use crate::linalg::{
    Ldlt, Terms, entry_sum, first_non_finite, is_finite, mirror_lower, product_columns,
    product_columns_checked, product_terms_checked,
};
use crate::{Error, Innovation, Quantity, Real};
use nalgebra::{SMatrix, SVector};

/// The covariance of the [`Joseph`](super::Joseph) form: $P$ itself, exactly symmetric and
/// positive definite ($LDL^\mathsf{T}$ with positive pivots) after every step.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
#[derive(Debug, Clone, Copy)]
pub struct DenseFactor<T: Real, const N: usize> {
    p: SMatrix<T, N, N>,
    /// The last $Q_d$ proved positive semi-definite, so that a time-invariant model's is
    /// proved once (the factor itself is not needed, nor kept).
    noise: NoiseCheck<T, N>,
}

/// Two covariances are equal when their $P$ are; the cached factor of $Q_d$ is not compared.
impl<T: Real, const N: usize> PartialEq for DenseFactor<T, N> {
    fn eq(&self, other: &Self) -> bool {
        self.p == other.p
    }
}

impl<T: Real, const N: usize> DenseFactor<T, N> {
    /// A covariance already validated (an [`Estimate`](crate::Estimate)'s).
    #[inline]
    pub(crate) fn from_validated(p: SMatrix<T, N, N>) -> Self {
        Self {
            p,
            noise: NoiseCheck::empty(),
        }
    }

    /// $P$.
    #[inline]
    pub fn matrix(&self) -> &SMatrix<T, N, N> {
        &self.p
    }
}

impl<T: Real, const N: usize> sealed::Sealed for DenseFactor<T, N> {}

impl<T: Real, const N: usize> CovarianceFactor<T, N> for DenseFactor<T, N> {
    fn from_covariance(p: &SMatrix<T, N, N>) -> Result<Self, Error> {
        let mut p = *p;
        mirror_lower(&mut p);
        Ldlt::new(&p, Quantity::Covariance)?;
        Ok(Self::from_validated(p))
    }

    #[inline]
    fn covariance(&self) -> SMatrix<T, N, N> {
        self.p
    }

    #[inline]
    fn variances(&self) -> SVector<T, N> {
        self.p.diagonal()
    }

    #[inline]
    fn innovation_covariance<const M: usize>(
        &self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
    ) -> SMatrix<T, M, M> {
        let mut u = SMatrix::<T, N, M>::zeros();
        product_columns::<T, N, N, M>(&self.p, |l, k| h[(k, l)], false, |i, k, v| u[(i, k)] = v);
        lower_hu_plus_r(h, &u, r)
    }

    /// $P^- = \Phi P \Phi^\mathsf{T} + Q_d$: the product $A = \Phi P$ in full, then the
    /// triangle $i \ge j$ of $A \Phi^\mathsf{T} + Q_d$ (the lower triangle of $Q_d$ is read),
    /// mirrored — exactly symmetric. From 12 states on, a $\Phi$ with at most ¾ of its
    /// entries nonzero (½ in `f32`, [`sparse_fraction`]; a block-sparse error model's, as
    /// the 15-state INS's, a third nonzero) has both products skip its exact zeros
    /// ([`sparse_products`]): the same
    /// sums to the bit (measured, callgrind, with the proof's column order below: 20 300 →
    /// 14 300 instructions per predict of the 15-state INS in the `ins_gnss` run, 20 900 →
    /// 15 600 at the (15, 6) benchmark model); a denser or smaller $\Phi$ keeps the dense
    /// kernel. The guard sum of the new entries is added up as they are made; then $P^-$ is proved positive definite by the
    /// $LDL^\mathsf{T}$ pivots of $P^- - s\\,\mathrm{diag}(P^-)$, $s = (n+1)(n+2)\varepsilon$
    /// (after Rump 2006, *Verification of positive definiteness*, BIT 46), which rounding cannot fool: an overflow or a $P^-$ that is
    /// not positive definite (an indefinite $Q_d$, a $\Phi$ that collapses $P$ with no noise
    /// to hold it up, or a prediction whose correlations reach 1 to working precision, as
    /// from $P_0 = 10^{20} I$ a few steps after a fix of $10^{-6}$) is refused. The plain
    /// pivot test accepted such a $P^-$ with an exactly negative eigenvalue (its computed
    /// pivots were rounding noise).
    #[inline]
    fn predict(
        &mut self,
        state: &SVector<T, N>,
        phi: &SMatrix<T, N, N>,
        q: &SMatrix<T, N, N>,
    ) -> Result<(), Error> {
        let fresh = self.noise.prove_only(q)?;
        // Every entry of A and the lower triangle of P⁻ are written below (and the upper
        // triangle of P⁻ by the mirror), so what they start from does not matter: zeros,
        // or above 2 KiB (n ≥ 17 in f64) copies of P — glibc zeroes that much with
        // `rep stosb`, which callgrind counts byte by byte (2.3k "instructions" per matrix
        // at n = 17), while a copy costs the same in time. Below, zeros: the copies measured
        // 10 % slower at n = 6 (interleaved timer, f64, dense H).
        let p = &self.p;
        let large = core::mem::size_of::<SMatrix<T, N, N>>() > 2048;
        let start = || {
            if large {
                *p
            } else {
                SMatrix::<T, N, N>::zeros()
            }
        };
        let mut next = start();
        let mut a = start();
        // Φ's nonzero terms row by row, where Φ is large and sparse enough for the
        // products to skip its zeros ([`sparse_fraction`]).
        let check = if N >= SPARSE_FROM {
            let (num, den) = sparse_fraction::<T>();
            let mut terms = Terms::<T, N, N>::new();
            if terms.fill(|k, j| phi[(j, k)], num * N * N / den) {
                sparse_products(p, &terms, q, state, &mut a, &mut next)?
            } else {
                dense_products(p, phi, q, &mut a, &mut next)
            }
        } else {
            dense_products(p, phi, q, &mut a, &mut next)
        };
        accept(
            &mut self.p,
            &mut next,
            state,
            -T::zero(),
            check,
            Ldlt::<T, N>::rigorous_shift(),
        )?;
        // The proof of Q_d is kept only with the step that used it.
        if fresh {
            self.noise.remember(q);
        }
        Ok(())
    }

    /// $P \leftarrow J P J^\mathsf{T}$: $A = JP$ in full, the triangle $i \ge j$ of
    /// $A J^\mathsf{T}$, mirrored and factorized, as [`predict`](Self::predict) with no
    /// $Q_d$.
    #[inline]
    fn transform(&mut self, j: &SMatrix<T, N, N>) -> Result<(), Error> {
        let mut next = SMatrix::<T, N, N>::zeros();
        let mut a = SMatrix::<T, N, N>::zeros();
        let p = &self.p;
        product_columns::<T, N, N, N>(j, |k, c| p[(k, c)], false, |r, c, v| a[(r, c)] = v);
        let check = product_columns_checked::<T, N, N, N>(
            &a,
            |k, c| j[(c, k)],
            true,
            |r, c, v| {
                if r >= c {
                    next[(r, c)] = v;
                    v
                } else {
                    -T::zero()
                }
            },
        );
        accept(
            &mut self.p,
            &mut next,
            &SVector::zeros(),
            -T::zero(),
            check,
            T::zero(),
        )
    }

    /// The Joseph form evaluated as written (the guide's [Kalman filter loop][]):
    /// $$U = P^- H^\mathsf{T},\quad S = H U + R = L D L^\mathsf{T},\quad K = U S^{-1},\quad
    ///   \hat x^+ = \hat x^- + K \nu,$$
    /// $$A = I - K H,\quad B = A P^-,\quad P^+ = B A^\mathsf{T} + (K R) K^\mathsf{T},$$
    /// a sum of two positive semi-definite products: the error in $A$ (large where
    /// $P^- \gg R$) is multiplied by $A$ again, so it never dominates. Only the triangle
    /// $i \ge j$ of $P^+$ is computed, then mirrored. The pivots of $S$ must exceed the
    /// rounding error of the products they are summed from ([`pivot_floor`]); $P^+$ is
    /// factorized to prove it positive definite. For a selector $H$ (`selected`), $U$, $S$
    /// and $KH$ are gathered instead of multiplied (the products would only add exact
    /// zeros: the same numbers); $B$ and $P^+$ are the dense products either way.
    ///
    /// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
    #[inline]
    fn update<const M: usize>(
        &mut self,
        x: &mut SVector<T, N>,
        residual: &SVector<T, M>,
        h: &SMatrix<T, M, N>,
        selected: Option<&[usize; M]>,
        r: &SMatrix<T, M, M>,
        // The Joseph form factors S, never R alone.
        _decorrelation: Option<&Decorrelation<T, M>>,
    ) -> Result<Innovation<T, M>, Error> {
        let p = &self.p;
        let mut u = SMatrix::<T, N, M>::zeros();
        let (s, floor) = match selected {
            Some(states) => {
                // H selects states: U = P Hᵀ is columns of P and S = H U + R entries of U,
                // gathered, not multiplied (the products would only add exact zeros).
                for (j, &c) in states.iter().enumerate() {
                    for i in 0..N {
                        u[(i, j)] = p[(i, c.min(N - 1))];
                    }
                }
                let mut s = SMatrix::<T, M, M>::zeros();
                for j in 0..M {
                    for i in j..M {
                        s[(i, j)] = u[(states[i].min(N - 1), j)] + r[(i, j)];
                    }
                }
                mirror_lower(&mut s);
                let weights = SVector::from_fn(|j, _| u[(states[j].min(N - 1), j)]);
                (s, rounding_floor::<T, N, M>(&weights, r))
            }
            None => {
                product_columns::<T, N, N, M>(p, |l, k| h[(k, l)], false, |i, k, v| u[(i, k)] = v);
                (lower_hu_plus_r(h, &u, r), pivot_floor(h, p, r))
            }
        };
        let factor = Ldlt::factor(&s, &floor, Quantity::InnovationCovariance)?;
        let k = factor.solve_right(&u);
        #[allow(clippy::op_ref)] // by reference: a matrix operand by value is copied
        let x_new = *x + &k * residual;
        let nis = factor.inverse_quadratic_form(residual);
        // A = I − K H.
        let mut a = SMatrix::<T, N, N>::identity();
        match selected {
            Some(states) => {
                // (KH)_ic = Σ_l K_il [s_l = c], summed over l in order before it is
                // subtracted, as the dense product does (a state measured twice included).
                for (l, &c) in states.iter().enumerate() {
                    let c = c.min(N - 1);
                    if states[..l].iter().any(|&d| d.min(N - 1) == c) {
                        continue;
                    }
                    for i in 0..N {
                        let mut v = k[(i, l)];
                        for (m, &d) in states.iter().enumerate().skip(l + 1) {
                            if d.min(N - 1) == c {
                                v += k[(i, m)];
                            }
                        }
                        a[(i, c)] -= v;
                    }
                }
            }
            None => {
                product_columns::<T, N, M, N>(
                    &k,
                    |l, j| h[(l, j)],
                    false,
                    |i, j, v| a[(i, j)] -= v,
                );
            }
        }
        // B = A P⁻ in full, then the lower triangle of B Aᵀ + (K R) Kᵀ: dense products for
        // every H (a selector's A has no structure the kernel could use to advantage).
        let mut b = SMatrix::<T, N, N>::zeros();
        let mut next = SMatrix::<T, N, N>::zeros();
        product_columns::<T, N, N, N>(&a, |l, j| p[(l, j)], false, |i, j, v| b[(i, j)] = v);
        product_columns::<T, N, N, N>(
            &b,
            |l, j| a[(j, l)],
            true,
            |i, j, v| {
                if i >= j {
                    next[(i, j)] = v;
                }
            },
        );
        let mut kr = SMatrix::<T, N, M>::zeros();
        product_columns::<T, N, M, M>(
            &k,
            |l, j| r[(l.max(j), l.min(j))],
            false,
            |i, j, v| kr[(i, j)] = v,
        );
        let check = product_columns_checked::<T, N, M, N>(
            &kr,
            |l, j| k[(j, l)],
            true,
            |i, j, v| {
                if i >= j {
                    let entry = next[(i, j)] + v;
                    next[(i, j)] = entry;
                    entry
                } else {
                    -T::zero()
                }
            },
        );
        accept(&mut self.p, &mut next, &x_new, nis, check, T::zero())?;
        *x = x_new;
        Ok(Innovation {
            residual: *residual,
            covariance: s,
            nis,
        })
    }
}

/// $S = H U + R$ (lower triangle computed, then mirrored), $U = P H^\mathsf{T}$.
#[inline(always)]
fn lower_hu_plus_r<T: Real, const N: usize, const M: usize>(
    h: &SMatrix<T, M, N>,
    u: &SMatrix<T, N, M>,
    r: &SMatrix<T, M, M>,
) -> SMatrix<T, M, M> {
    let mut s = SMatrix::<T, M, M>::zeros();
    product_columns::<T, M, N, M>(
        h,
        |l, j| u[(l, j)],
        true,
        |i, j, v| {
            if i >= j {
                s[(i, j)] = v + r[(i, j)];
            }
        },
    );
    mirror_lower(&mut s);
    s
}

/// The one end of every Joseph step: `next` holds the new covariance's lower triangle and
/// `check` the sum of its entries. The guard (one sum with the new state and the NIS: −0
/// for a predict, which adds nothing), then the elimination that proves it positive
/// definite ([`Ldlt::prove_symmetric`]: the pivots of [`Ldlt::new`] with `shift` 0, no
/// factor kept; the predict's with [`Ldlt::rigorous_shift`], a proof that rounding cannot
/// fool), which leaves `next` exactly symmetric; on success `next` becomes `p`, otherwise
/// `p` is untouched and the error names what failed.
#[inline(always)]
fn accept<T: Real, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    next: &mut SMatrix<T, N, N>,
    state: &SVector<T, N>,
    nis: T,
    check: T,
    shift: T,
) -> Result<(), Error> {
    if !is_finite(check + entry_sum(state) + nis)
        && let Some(quantity) = non_finite(state, nis, next)
    {
        return Err(Error::NonFiniteResult { quantity });
    }
    // The same test as every other covariance's (`Estimate::new`, `Ldlt::new`), pivots
    // only, in place: the strict upper triangle is its work space, then the mirror. (A
    // right-looking variant measured 20 % fewer instructions but rounds differently, and
    // would accept matrices at the margin that `Ldlt::new` refuses.)
    Ldlt::prove_symmetric(next, shift, Quantity::Covariance)?;
    *p = *next;
    Ok(())
}

/// The products of the predict by the dense kernel: $A = \Phi P$ into `a` (nalgebra's
/// generic product measured 6k instructions for the 3 375 multiply-adds at n = 15; the
/// same sums in the same order), then the lower triangle of $A \Phi^\mathsf{T} + Q_d$
/// into `next`, returning its guard.
#[inline(always)]
fn dense_products<T: Real, const N: usize>(
    p: &SMatrix<T, N, N>,
    phi: &SMatrix<T, N, N>,
    q: &SMatrix<T, N, N>,
    a: &mut SMatrix<T, N, N>,
    next: &mut SMatrix<T, N, N>,
) -> T {
    product_columns::<T, N, N, N>(phi, |k, j| p[(k, j)], false, |i, j, v| a[(i, j)] = v);
    product_columns_checked::<T, N, N, N>(
        a,
        |k, j| phi[(j, k)],
        true,
        |i, j, v| write_lower(next, q, i, j, v),
    )
}

/// From this state dimension on, the predict's products skip the exact zeros of a sparse
/// $\Phi$ ([`sparse_products`]): below it, the dense kernel's fully unrolled sums cost
/// less than the lists of terms.
const SPARSE_FROM: usize = 12;

/// The largest fraction of nonzero entries of $\Phi$ for which the predict's products
/// skip its zeros, (numerator, denominator): ¾ in `f64`; ½ in `f32`, whose dense kernel
/// sums eight rows per block in four-lane registers (measured, callgrind, at the 15-state
/// INS: the lists of terms cost more than they save with Van Loan's $\Phi$, between ½ and ¾
/// nonzero, 30.3k → 35.1k instructions per predict, and save with first-order's, a third
/// nonzero).
#[inline(always)]
fn sparse_fraction<T>() -> (usize, usize) {
    if core::mem::size_of::<T>() >= 8 {
        (3, 4)
    } else {
        (1, 2)
    }
}

/// The products of the predict with $\Phi$ given by its nonzero `terms` (row $j$ of
/// $\Phi$ as column $j$ of `terms`): $A = \Phi P$ into `a`, computed as its transpose
/// $P \Phi^\mathsf{T}$ — $P$ is exactly symmetric, so $(P\Phi^\mathsf{T})\_{ji} =
/// \sum_k p_{jk}\phi_{ik}$ is the dense $a_{ij} = \sum_k \phi_{ik} p_{kj}$ term for term
/// — then the lower triangle of $A \Phi^\mathsf{T} + Q_d$ into `next`, returning its guard
/// as the dense products do. Every skipped term is a product by an exact zero: with $P$
/// and $A$ finite the sums are the dense kernel's, to the bit (but for the sign of a zero
/// sum). An $A$ that is not finite, which the dense $A\Phi^\mathsf{T}$ would carry into
/// $P^-$ even through a zero of $\Phi$, is refused as the dense predict refuses it.
#[inline(always)]
fn sparse_products<T: Real, const N: usize>(
    p: &SMatrix<T, N, N>,
    terms: &Terms<T, N, N>,
    q: &SMatrix<T, N, N>,
    state: &SVector<T, N>,
    a: &mut SMatrix<T, N, N>,
    next: &mut SMatrix<T, N, N>,
) -> Result<T, Error> {
    let check_a = product_terms_checked::<T, N, N, N>(p, terms, false, |i, j, v| {
        a[(j, i)] = v;
        v
    });
    if !is_finite(check_a) && first_non_finite(a).is_some() {
        let quantity = if first_non_finite(state).is_some() {
            Quantity::State
        } else {
            Quantity::Covariance
        };
        return Err(Error::NonFiniteResult { quantity });
    }
    Ok(product_terms_checked::<T, N, N, N>(
        a,
        terms,
        true,
        |i, j, v| write_lower(next, q, i, j, v),
    ))
}

/// What is not finite after a step, if anything: the state, the NIS (−0 for a predict), or
/// an entry of the lower triangle of the new covariance.
#[cold]
#[inline(never)]
fn non_finite<T: Real, const N: usize>(
    state: &SVector<T, N>,
    nis: T,
    p: &SMatrix<T, N, N>,
) -> Option<Quantity> {
    if !nis.is_finite() {
        return Some(Quantity::NormalizedInnovation);
    }
    if first_non_finite(state).is_some() {
        return Some(Quantity::State);
    }
    let lower_finite = (0..N).all(|j| (j..N).all(|i| p[(i, j)].is_finite()));
    (!lower_finite).then_some(Quantity::Covariance)
}

/// Stores $P^-\_{ij} = v + Q_{ij}$ for $i \ge j$ and returns it for the guard; −0 (nothing
/// to the guard) above the diagonal, which is left as it was.
#[inline(always)]
fn write_lower<T: Real, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    q: &SMatrix<T, N, N>,
    i: usize,
    j: usize,
    v: T,
) -> T {
    if i >= j {
        let entry = v + q[(i, j)];
        p[(i, j)] = entry;
        entry
    } else {
        -T::zero()
    }
}

/// The rounding floor of the pivots of $S = H P H^\mathsf{T} + R$: pivot $j$ has no correct
/// digits unless it exceeds $n\\,\varepsilon\\,s_j$ with
/// $s_j = n \sum_k H_{jk}^2 P_{kk} + |R_{jj}|$, a bound on the terms $S_{jj}$ is summed
/// from (Cauchy–Schwarz: $|(HPH^\mathsf{T})\_{jj}| \le (\sum_k |H_{jk}| \sqrt{P_{kk}})^2 \le
/// n \sum_k H_{jk}^2 P_{kk}$). Costs $mn$ multiplications and no square roots.
#[inline]
fn pivot_floor<T: Real, const N: usize, const M: usize>(
    h: &SMatrix<T, M, N>,
    p: &SMatrix<T, N, N>,
    r: &SMatrix<T, M, M>,
) -> SVector<T, M> {
    let h2 = h.component_mul(h);
    let mut weights = SVector::<T, M>::zeros();
    product_columns::<T, M, N, 1>(&h2, |k, _| p[(k, k)], false, |j, _, v| weights[j] = v);
    rounding_floor::<T, N, M>(&weights, r)
}

/// $(n^2\varepsilon)\\,w_j + (n\varepsilon)\\,|R_{jj}|$ with $w_j = \sum_k H_{jk}^2 P_{kk}$:
/// the floor of [`pivot_floor`], from the weights (for a selector $H$, $w_j$ is $P$ at the
/// selected state). The small factors multiply first, so the floor does not overflow where
/// $S$ itself does not (an `f32` $P$ near `f32::MAX`).
#[inline(always)]
fn rounding_floor<T: Real, const N: usize, const M: usize>(
    weights: &SVector<T, M>,
    r: &SMatrix<T, M, M>,
) -> SVector<T, M> {
    let n = T::lit(N as f64);
    let scale = n * T::default_epsilon();
    let scale2 = scale * n;
    SVector::from_fn(|j, _| scale2 * weights[j] + scale * r[(j, j)].abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// A selector H, found by the filter in the matrix, takes a path that gathers instead of
    /// multiplying; it equals the dense products to the bit (`==`, which ignores the sign of
    /// a zero), over 100 steps, in f64 and f32, for selectors of one, several and repeated
    /// states.
    #[test]
    fn found_structure_equals_the_dense_products() {
        fn case<T: Real, const N: usize, const M: usize>(states: [usize; M], seed: u64) {
            let mut rng = seed;
            let phi = SMatrix::<f64, N, N>::from_fn(|i, k| {
                let v = lcg(&mut rng);
                if i == k {
                    0.95 + 0.04 * v
                } else {
                    0.3 * v / (N as f64).sqrt()
                }
            });
            let b = SMatrix::<f64, N, N>::from_fn(|_, _| lcg(&mut rng));
            let q = b * b.transpose() * 1e-3 + SMatrix::identity() * 1e-4;
            let h = SMatrix::<f64, M, N>::from_fn(|j, k| if states[j] == k { 1.0 } else { 0.0 });
            assert_eq!(crate::linalg::selected_states(&h), Some(states));
            let r = SMatrix::<f64, M, M>::from_fn(|i, j| if i == j { 0.5 + i as f64 } else { 0.1 });
            let cast = |m: f64| T::lit(m);
            let (phi, q, h, r) = (phi.map(cast), q.map(cast), h.map(cast), r.map(cast));
            let mut fast = DenseFactor::from_validated(SMatrix::<T, N, N>::identity());
            let mut dense = fast;
            let (mut xf, mut xd) = (SVector::<T, N>::zeros(), SVector::<T, N>::zeros());
            for _ in 0..100 {
                let (sf, sd) = (phi * xf, phi * xd);
                fast.predict(&sf, &phi, &q).unwrap();
                dense.predict(&sd, &phi, &q).unwrap();
                xf = sf;
                xd = sd;
                let nu = SVector::<T, M>::from_fn(|_, _| cast(lcg(&mut rng)));
                let a = fast
                    .update(&mut xf, &nu, &h, Some(&states), &r, None)
                    .unwrap();
                let b = dense.update(&mut xd, &nu, &h, None, &r, None).unwrap();
                assert_eq!(fast.p, dense.p, "update, states {states:?}");
                assert_eq!(xf, xd);
                assert_eq!(a, b);
            }
        }
        case::<f64, 15, 6>([0, 1, 2, 3, 4, 5], 1);
        case::<f32, 15, 6>([0, 1, 2, 3, 4, 5], 2);
        case::<f64, 9, 3>([4, 1, 7], 5);
        case::<f64, 24, 8>([0, 1, 2, 3, 4, 5, 6, 7], 6);
        case::<f64, 6, 2>([2, 2], 7);
        case::<f64, 3, 1>([0], 8);
    }

    /// A sparse Φ (the INS error model's block pattern: a third nonzero) takes the path that
    /// skips its zeros; over 100 predicts and dense updates its P equals, to the bit, the
    /// dense kernel's products of the same P, in f64 and f32, at 15 states, at 27 (past
    /// the largest row block the lower product dispatches to) and at 12 (the first size
    /// that takes the path).
    #[test]
    fn sparse_transition_equals_the_dense_products() {
        fn dense_predict<T: Real, const N: usize>(
            p: &SMatrix<T, N, N>,
            phi: &SMatrix<T, N, N>,
            q: &SMatrix<T, N, N>,
        ) -> SMatrix<T, N, N> {
            let (mut a, mut next) = (SMatrix::zeros(), SMatrix::zeros());
            dense_products(p, phi, q, &mut a, &mut next);
            mirror_lower(&mut next);
            next
        }
        fn case<T: Real, const N: usize>(seed: u64) {
            let mut rng = seed;
            // 3 × 3 blocks: the diagonal ones and a few off the diagonal, each entry of a
            // nonzero block itself nonzero with probability 3/4.
            let phi = SMatrix::<f64, N, N>::from_fn(|i, k| {
                let v = lcg(&mut rng);
                let block = (i / 3 + 2 * (k / 3)) % 5 == 0 || i / 3 == k / 3;
                if i == k {
                    1.0 + 0.01 * v
                } else if block && lcg(&mut rng) > -0.5 {
                    0.05 * v
                } else {
                    0.0
                }
            });
            let b = SMatrix::<f64, N, N>::from_fn(|_, _| lcg(&mut rng));
            let q =
                SMatrix::<f64, N, N>::from_diagonal(&b.row(0).transpose().map(|v| 1e-4 + v * v));
            let h = SMatrix::<f64, 4, N>::from_fn(|_, _| lcg(&mut rng));
            let r = SMatrix::<f64, 4, 4>::from_fn(|i, j| if i == j { 0.5 + i as f64 } else { 0.1 });
            let cast = |m: f64| T::lit(m);
            let (phi, q, h, r) = (phi.map(cast), q.map(cast), h.map(cast), r.map(cast));
            let (num, den) = sparse_fraction::<T>();
            let mut terms = Terms::<T, N, N>::new();
            assert!(
                terms.fill(|k, j| phi[(j, k)], num * N * N / den),
                "sparse enough for the path"
            );
            let p0 = b * b.transpose() * 0.1 + SMatrix::identity();
            let mut sparse = DenseFactor::<T, N>::from_covariance(&p0.map(cast)).unwrap();
            let mut dense = sparse;
            let (mut xs, mut xd) = (SVector::<T, N>::zeros(), SVector::<T, N>::zeros());
            for step in 0..100 {
                let (ss, sd) = (phi * xs, phi * xd);
                sparse.predict(&ss, &phi, &q).unwrap();
                dense.p = dense_predict(&dense.p, &phi, &q);
                assert_eq!(sparse.p, dense.p, "predict {step}, n = {N}");
                (xs, xd) = (ss, sd);
                let nu = SVector::<T, 4>::from_fn(|_, _| cast(lcg(&mut rng)));
                let a = sparse.update(&mut xs, &nu, &h, None, &r, None).unwrap();
                let b = dense.update(&mut xd, &nu, &h, None, &r, None).unwrap();
                assert_eq!(sparse.p, dense.p);
                assert_eq!(a, b);
            }
        }
        case::<f64, 15>(11);
        case::<f32, 15>(12);
        case::<f64, 27>(13);
        case::<f64, 12>(14);
    }

    /// An overflow of $A = \Phi P$ on the sparse path is refused by its guard on $A$, as
    /// the dense products refuse it (through $P^-$), and the factor is unchanged. (By
    /// Cauchy–Schwarz, $a_{ik}^2 \le p^-\_{ii}\\,p_{kk}$, so an overflow that only products by
    /// zeros of $\Phi$ would carry into $P^-$ is possible only within rounding of the
    /// overflow threshold; the guard refuses it all the same.)
    #[test]
    fn sparse_transition_refuses_an_overflowing_product() {
        let mut phi = SMatrix::<f64, 15, 15>::identity();
        // Column 3 of Φ is zero but for the diagonal: A's column 3 overflows, P⁻'s entries
        // through Φ's zeros alone would not.
        phi[(3, 3)] = 1e300;
        phi[(0, 1)] = 0.5;
        let mut f =
            DenseFactor::from_covariance(&(SMatrix::<f64, 15, 15>::identity() * 1e10)).unwrap();
        let before = f;
        let q = SMatrix::<f64, 15, 15>::identity();
        let got = f.predict(&SVector::zeros(), &phi, &q);
        assert!(matches!(
            got,
            Err(Error::NonFiniteResult {
                quantity: Quantity::Covariance
            })
        ));
        assert_eq!(f.p, before.p);
    }
}
