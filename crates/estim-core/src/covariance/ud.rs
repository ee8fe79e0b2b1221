//! The UD form: $P = L D L^\mathsf{T}$, Bierman's $U D U^\mathsf{T}$ in the reverse state
//! order (the guide's [covariance forms][]; Bierman 1977, ch. V–VI).
//!
//! [covariance forms]: crate::guide::kalman_filter#three-covariance-forms

use super::{
    CovarianceFactor, Decorrelation, NoiseFactor, decorrelate, ensure_factored,
    innovation_from_lower, lower_product_transposed, sealed, time_update_refusal, usable_pivot,
};
use crate::linalg::{Udu, ldl, mirror_lower, selected_states};
use crate::{Error, Innovation, Quantity, Real};
use nalgebra::{SMatrix, SVector};

/// The covariance of the [`Ud`](super::Ud) form: $P = L D L^\mathsf{T}$ with $L$ unit
/// lower triangular and $D$ diagonal, positive and finite after every step.
///
/// This is Bierman's $U D U^\mathsf{T}$ factorization with the states taken in reverse order
/// ($L = J U J$, $J$ the reversal): Bierman's algorithms are exact for a measurement of
/// the state his ordering puts *last*, and lose digits in proportion to $P/R$ for the one it
/// puts first. Navigation states are ordered position first, and positions are what a fix
/// measures, so the leading states are the ones kept exact (at $P^-/R = 10^{16}$ a position
/// fix is within $10^{-15}$ here and $10^{-9}$ in Bierman's order).
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
#[derive(Debug, Clone, Copy)]
pub struct UdFactor<T: Real, const N: usize> {
    l: SMatrix<T, N, N>,
    d: SVector<T, N>,
    noise: NoiseFactor<T, N>,
}

impl<T: Real, const N: usize> UdFactor<T, N> {
    /// $L$, unit lower triangular.
    #[inline]
    pub fn l(&self) -> &SMatrix<T, N, N> {
        &self.l
    }

    /// The diagonal of $D$.
    #[inline]
    pub fn d(&self) -> &SVector<T, N> {
        &self.d
    }
}

/// Two factors are equal when they represent the same $P$ entry for entry ($L$ and $D$);
/// the cached factor of $Q_d$ is not compared.
impl<T: Real, const N: usize> PartialEq for UdFactor<T, N> {
    fn eq(&self, other: &Self) -> bool {
        self.l == other.l && self.d == other.d
    }
}

impl<T: Real, const N: usize> sealed::Sealed for UdFactor<T, N> {}

impl<T: Real, const N: usize> CovarianceFactor<T, N> for UdFactor<T, N> {
    fn from_covariance(p: &SMatrix<T, N, N>) -> Result<Self, Error> {
        let Udu { u, d } = ldl(p, true, Quantity::Covariance)?;
        Ok(Self {
            l: u,
            d,
            noise: NoiseFactor::empty(),
        })
    }

    /// $P_{ij} = \sum_{k \le j} L_{ik} D_k L_{jk}$ for $i \ge j$, mirrored.
    fn covariance(&self) -> SMatrix<T, N, N> {
        let mut p = lower_covariance(&self.l, &self.d);
        mirror_lower(&mut p);
        p
    }

    fn variances(&self) -> SVector<T, N> {
        SVector::from_fn(|i, _| {
            let mut v = T::zero();
            for k in 0..=i {
                let lik = self.l[(i, k)];
                v += lik * lik * self.d[k];
            }
            v
        })
    }

    /// $S = W D W^\mathsf{T} + R$ with $W = H L$ over the lower triangle of $L$ (rows of $L$
    /// for a selector).
    fn innovation_covariance<const M: usize>(
        &self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
    ) -> SMatrix<T, M, M> {
        innovation_from_lower(h, &self.l, |k| self.d[k], selected_states(h).as_ref(), r)
    }

    /// Thornton's modified weighted Gram–Schmidt time update (Thornton & Bierman 1977;
    /// Bierman 1977, ch. VI), in this ordering: with $Q_d = G D_q G^\mathsf{T}$ (factored with
    /// diagonal pivoting, cached), the rows $w_i$ of $W = [\Phi L\ \ G]$ are orthogonalized from the
    /// first to the last in the weights $\bar D = \mathrm{diag}(D, D_q)$:
    /// $$D^-\_j = w_j \bar D w_j^\mathsf{T},\qquad
    ///   L^-\_{ij} = w_i \bar D w_j^\mathsf{T} / D^-\_j,\qquad
    ///   w_i \leftarrow w_i - L^-\_{ij} w_j \quad (i > j),$$
    /// so that $W \bar D W^\mathsf{T} = \Phi P \Phi^\mathsf{T} + Q_d = L^- D^- L^{-\mathsf{T}}$.
    /// Every $D^-\_j$ is a sum of non-negative terms; one that is not positive, finite and
    /// normal refuses the step. The orthogonalization runs in `f64` whatever `T` is (the
    /// inputs widened as they are read, the factor rounded to `T` as it is stored): in
    /// `f32` the rounding of $w_i - L^-\_{ij} w_j$ is weighted by the largest variances,
    /// which at $P/R = 10^{18}$ swamps the smallest $D^-\_j$ (σ_p then off by a factor 16
    /// in the f32 INS scenario of the guide's [covariance forms][]; with the f64
    /// accumulation, 3e-6). Bierman's own single-precision filters accumulated their inner
    /// products in double precision for the same reason.
    ///
    /// [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
    fn predict(
        &mut self,
        state: &SVector<T, N>,
        phi: &SMatrix<T, N, N>,
        q: &SMatrix<T, N, N>,
    ) -> Result<(), Error> {
        let fresh = self.noise.fresh(q)?;
        let g = fresh.as_ref().unwrap_or(self.noise.factor());
        let (l, d) = mwgs(phi, &self.l, &self.d, &g.g, &g.d)
            .map_err(|(j, dj)| time_update_refusal(j, dj))?;
        ensure_ud(&l, &d, state, -T::zero())?;
        self.l = l;
        self.d = d;
        self.noise.remember(q, fresh);
        Ok(())
    }

    /// $(L, D) \leftarrow$ the factor of $J L D L^\mathsf{T} J^\mathsf{T}$: Thornton's MWGS of
    /// [`predict`](Self::predict) with $\Phi = J$ and no $Q_d$ (in `f64`).
    fn transform(&mut self, j: &SMatrix<T, N, N>) -> Result<(), Error> {
        let (l, d) = mwgs(j, &self.l, &self.d, &SMatrix::identity(), &SVector::zeros())
            .map_err(|(k, dk)| time_update_refusal(k, dk))?;
        ensure_ud(&l, &d, &SVector::zeros(), -T::zero())?;
        self.l = l;
        self.d = d;
        Ok(())
    }

    /// Bierman's scalar update per decorrelated component $(h, r, \nu)$ (Bierman 1977,
    /// ch. V), in this ordering: $f = L^\mathsf{T} h^\mathsf{T}$, $v = D f$,
    /// $\alpha = r$, then for $j = n-1$ down to $0$
    /// $$\beta = \alpha,\quad \alpha \leftarrow \alpha + f_j v_j,\quad
    ///   D^+\_j = D_j \beta/\alpha,\quad \lambda = -f_j/\beta,$$
    /// $$L^+\_{ij} = L_{ij} + \lambda k_i,\quad k_i \leftarrow k_i + L_{ij} v_j\ (i > j),\quad
    ///   k_j = v_j;$$
    /// the gain is $k/\alpha$ with $\alpha = h P h^\mathsf{T} + r$. Every $\alpha$ is a sum of
    /// non-negative terms and $D^+$ a product of positive ones. The components $j$ with
    /// $f_j = 0$ change nothing and are skipped (all $j$ beyond the measured state of a
    /// selector).
    fn update<const M: usize>(
        &mut self,
        x: &mut SVector<T, N>,
        residual: &SVector<T, M>,
        h: &SMatrix<T, M, N>,
        selected: Option<&[usize; M]>,
        r: &SMatrix<T, M, M>,
        decorrelation: Option<&Decorrelation<T, M>>,
    ) -> Result<Innovation<T, M>, Error> {
        let covariance = innovation_from_lower(h, &self.l, |k| self.d[k], selected, r);
        let scalars = decorrelate(residual, h, selected, r, decorrelation)?;
        let mut l = self.l;
        let mut d = self.d;
        let mut dx = SVector::<T, N>::zeros();
        let mut nis = -T::zero();
        for c in 0..M {
            let f = scalars.projected(&l, c);
            let v = SVector::<T, N>::from_fn(|k, _| d[k] * f[k]);
            let (nu, r0) = scalars.component(c, &dx, &f, &v)?;
            // A selector's f is zero past the measured state: its sweep starts there and
            // skips other zeros by a branch (measured, f64 update: 22 937 -> 22 097
            // instructions at n = 15, m = 6, where the branch alone skipped them; a
            // branch-free sweep from the measured state, 23 527). A dense f seldom has a
            // zero, and its sweep runs without the branch, so that it unrolls (measured
            // 2 741 -> 2 355 instructions per update at n = 6, m = 2, f64).
            let (k, inv_alpha) = match &scalars.selected {
                Some(states) => bierman::<T, N, true>(&mut l, &mut d, &f, &v, r0, states[c]),
                None => bierman::<T, N, false>(&mut l, &mut d, &f, &v, r0, N - 1),
            };
            let e = nu * inv_alpha;
            dx += k * e;
            nis += nu * e;
        }
        let x_new = *x + dx;
        ensure_ud(&l, &d, &x_new, nis)?;
        self.l = l;
        self.d = d;
        *x = x_new;
        Ok(Innovation {
            residual: *residual,
            covariance,
            nis,
        })
    }
}

/// One component of Bierman's sweep ([`UdFactor::update`]) from $\alpha = r$: $(L, D)$
/// updated in place, and the unnormalized gain $k = P h^\mathsf{T}$ and $1/\alpha$
/// returned. A $j$ with $f_j = 0$ changes nothing. For a `SELECTOR` of state `last` the
/// sweep starts at $j$ = `last` ($f$ is row `last` of $L$, zero past it) and passes over
/// the other zeros by a branch; otherwise every $j$ is computed, a zero $f_j$ with $D_j$
/// kept by a select ($\lambda = 0$ and $v_j = 0$ leave $L$ and $k$ as they are, to the
/// sign of a zero), so that the loop has no branch and unrolls.
#[inline(always)]
fn bierman<T: Real, const N: usize, const SELECTOR: bool>(
    l: &mut SMatrix<T, N, N>,
    d: &mut SVector<T, N>,
    f: &SVector<T, N>,
    v: &SVector<T, N>,
    r: T,
    last: usize,
) -> (SVector<T, N>, T) {
    // One reciprocal per j: 1/α_j serves D⁺_j now and λ (as 1/β) at the next j.
    let mut alpha_inv = (r, T::one() / r);
    let mut k = SVector::<T, N>::zeros();
    let top = if SELECTOR { last.min(N - 1) + 1 } else { N };
    if SELECTOR && N <= 6 {
        // A selector's sweep written out (unrolled!), every inner bound a constant:
        // measured, f64 update (3, 1) 540 -> 504 instructions, (6, 3) 2 465 -> 2 140. (The
        // dense sweep, without a branch, the compiler unrolls itself; written out it
        // measured 92 more at (6, 2).)
        unrolled!(N, step => {
            let j = N - 1 - step;
            if j < top && f[j] != T::zero() {
                sweep_column(j, &mut alpha_inv, l, d, f, v, &mut k);
            }
        });
    } else {
        for j in (0..top).rev() {
            if SELECTOR && f[j] == T::zero() {
                continue;
            }
            sweep_column(j, &mut alpha_inv, l, d, f, v, &mut k);
        }
    }
    (k, alpha_inv.1)
}

/// Column `j` of [`bierman`]'s sweep, with $(\alpha, 1/\alpha)$ so far.
#[inline(always)]
fn sweep_column<T: Real, const N: usize>(
    j: usize,
    alpha_inv: &mut (T, T),
    l: &mut SMatrix<T, N, N>,
    d: &mut SVector<T, N>,
    f: &SVector<T, N>,
    v: &SVector<T, N>,
    k: &mut SVector<T, N>,
) {
    let zero = f[j] == T::zero();
    let (beta, inv_beta) = *alpha_inv;
    let alpha = beta + f[j] * v[j];
    let inv_alpha = T::one() / alpha;
    *alpha_inv = (alpha, inv_alpha);
    let lambda = -f[j] * inv_beta;
    d[j] *= if zero { T::one() } else { beta * inv_alpha };
    for i in (j + 1)..N {
        let lij = l[(i, j)];
        l[(i, j)] = lij + lambda * k[i];
        k[i] += lij * v[j];
    }
    k[j] = v[j];
}

/// The end-of-step test of a computed $(L, D)$ ([`ensure_factored`], $D$ the pivots): the
/// state and NIS finite, $D$ positive and normal, and the covariance $L D L^\mathsf{T}$ a
/// user reads proved positive definite.
#[inline(always)]
fn ensure_ud<T: Real, const N: usize>(
    l: &SMatrix<T, N, N>,
    d: &SVector<T, N>,
    state: &SVector<T, N>,
    nis: T,
) -> Result<(), Error> {
    ensure_factored(l, d, state, nis, lower_covariance(l, d))
}

/// The lower triangle of $P = L D L^\mathsf{T}$, $P_{ij} = \sum_{k \le j} L_{ik} D_k L_{jk}$
/// for $i \ge j$ (the strict upper triangle zero): what
/// [`covariance`](CovarianceFactor::covariance) reports, before its mirror.
#[inline(always)]
fn lower_covariance<T: Real, const N: usize>(
    l: &SMatrix<T, N, N>,
    d: &SVector<T, N>,
) -> SMatrix<T, N, N> {
    let mut p = SMatrix::<T, N, N>::zeros();
    for j in 0..N {
        for i in j..N {
            let mut v = T::zero();
            for k in 0..=j {
                v += l[(i, k)] * d[k] * l[(j, k)];
            }
            p[(i, j)] = v;
        }
    }
    p
}

/// Thornton's MWGS in `f64` (see [`UdFactor::predict`]): the factor $(L^-, D^-)$ of
/// $W \bar D W^\mathsf{T}$ with $W = [\Phi L\ \ G]$, $\bar D = \mathrm{diag}(D, D_q)$, rounded
/// to `T`, or the first pivot that is not positive and finite. The rows of $W$ are kept as
/// columns of $W^\mathsf{T}$ (contiguous), in `f64`; the inputs are read in `T` and widened
/// as they are read (no copies for `f64`).
#[inline(always)]
fn mwgs<T: Real, const N: usize>(
    phi: &SMatrix<T, N, N>,
    l_prior: &SMatrix<T, N, N>,
    d_prior: &SVector<T, N>,
    g: &SMatrix<T, N, N>,
    d_noise: &SVector<T, N>,
) -> Result<(SMatrix<T, N, N>, SVector<T, N>), (usize, f64)> {
    // Columns i of `wa` and `wb` are the two halves of row i of W.
    let mut wa = lower_product_transposed::<T, N, true>(phi, l_prior);
    let mut wb = SMatrix::<f64, N, N>::from_fn(|k, i| g[(i, k)].to_f64());
    let d_prior = d_prior.map(|v| v.to_f64());
    let d_noise = d_noise.map(|v| v.to_f64());
    let mut l = SMatrix::<T, N, N>::identity();
    let mut d = SVector::<T, N>::zeros();
    // The rows written out one by one up to six (unrolled!): measured, f64 (6, 3) UD
    // predict 3 632 -> 3 277 instructions.
    unrolled!(N, j => {
        orthogonalize(j, &mut wa, &mut wb, &d_prior, &d_noise, &mut l, &mut d)?;
    });
    Ok((l, d))
}

/// Row `j` of [`mwgs`]: $D^-\_j = w_j \bar D w_j^\mathsf{T}$, then row `j` removed from the
/// rows after it ($L^-\_{ij}$, $w_i \leftarrow w_i - L^-\_{ij} w_j$).
#[inline(always)]
fn orthogonalize<T: Real, const N: usize>(
    j: usize,
    wa: &mut SMatrix<f64, N, N>,
    wb: &mut SMatrix<f64, N, N>,
    d_prior: &SVector<f64, N>,
    d_noise: &SVector<f64, N>,
    l: &mut SMatrix<T, N, N>,
    d: &mut SVector<T, N>,
) -> Result<(), (usize, f64)> {
    // c = D̄ w_j, D⁻_j = w_j · c.
    let ca = SVector::<f64, N>::from_fn(|k, _| d_prior[k] * wa[(k, j)]);
    let cb = SVector::<f64, N>::from_fn(|k, _| d_noise[k] * wb[(k, j)]);
    let mut dj = 0.0;
    for k in 0..N {
        dj += wa[(k, j)] * ca[k];
    }
    for k in 0..N {
        dj += wb[(k, j)] * cb[k];
    }
    if !usable_pivot(dj) {
        return Err((j, dj));
    }
    d[j] = T::lit(dj);
    let inv = 1.0 / dj;
    for i in (j + 1)..N {
        let v = dot::<N>(wa.column(i).as_slice(), ca.as_slice())
            + dot::<N>(wb.column(i).as_slice(), cb.as_slice());
        let lij = v * inv;
        l[(i, j)] = T::lit(lij);
        for k in 0..N {
            let w = wa[(k, j)];
            wa[(k, i)] -= lij * w;
        }
        for k in 0..N {
            let w = wb[(k, j)];
            wb[(k, i)] -= lij * w;
        }
    }
    Ok(())
}

/// $\sum_k x_k y_k$ over `N` terms: serially for `N < 8`, from eight on in four interleaved
/// partial sums ($k \bmod 4$) added pairwise at the end. The same terms, with the error
/// bound of any summation order ($|\hat s - s| \le \gamma_N \sum_k |x_k y_k|$; Higham,
/// *Accuracy and Stability of Numerical Algorithms*, 2nd ed., §3.1), in independent chains
/// the compiler vectorizes (measured 5 % fewer instructions for the UD predict at n = 15,
/// 9 % more at n = 3).
#[inline(always)]
fn dot<const N: usize>(x: &[f64], y: &[f64]) -> f64 {
    let (x, y) = (&x[..N], &y[..N]);
    if N < 8 {
        let mut s = 0.0;
        for k in 0..N {
            s += x[k] * y[k];
        }
        return s;
    }
    let mut acc = [0.0; 4];
    for k in 0..N {
        acc[k % 4] += x[k] * y[k];
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}
