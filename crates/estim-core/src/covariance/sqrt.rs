//! The square-root form: $P = S S^\mathsf{T}$, $S$ lower triangular (the guide's
//! [covariance forms][]).
//!
//! [covariance forms]: crate::guide::kalman_filter#three-covariance-forms

use super::{
    CovarianceFactor, Decorrelation, NoiseFactor, decorrelate, ensure_factored, ensure_reported,
    innovation_from_lower, lower_product_transposed, sealed, time_update_refusal, usable_pivot,
};
use crate::linalg::{Ldlt, mirror_lower, selected_states};
use crate::{Error, Innovation, Quantity, Real};
use nalgebra::{ComplexField, SMatrix, SVector};

/// The covariance of the [`SquareRoot`](super::SquareRoot) form: $P = S S^\mathsf{T}$ with
/// $S$ lower triangular, its diagonal positive, finite and normal after every step.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
#[derive(Debug, Clone, Copy)]
pub struct CholeskyFactor<T: Real, const N: usize> {
    s: SMatrix<T, N, N>,
    noise: NoiseFactor<T, N>,
}

impl<T: Real, const N: usize> CholeskyFactor<T, N> {
    /// $S$, lower triangular with a positive diagonal.
    #[inline]
    pub fn lower(&self) -> &SMatrix<T, N, N> {
        &self.s
    }

    /// The cached factor of $Q_d$ (a copy, so that a step can use it and keep the result
    /// only if it succeeds).
    #[inline]
    pub(crate) fn noise_cache(&self) -> NoiseFactor<T, N> {
        self.noise
    }

    /// [`ensure_reported`] on this factor: `Ok` when the covariance it reports passes the
    /// library's own positive-definiteness test.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] for [`Quantity::Covariance`].
    #[inline]
    pub(crate) fn ensure_reported(&self) -> Result<(), Error> {
        ensure_reported(lower_covariance(&self.s))
    }

    /// A factor from a computed $S$ and a noise cache, once `s` is checked: lower
    /// triangular (its strict upper triangle is cleared), its diagonal positive, finite and
    /// normal, every entry finite, and the covariance it reports accepted by
    /// [`ensure_reported`].
    ///
    /// # Errors
    /// [`Error::NonFiniteResult`] for [`Quantity::Covariance`];
    /// [`Error::NotPositiveDefinite`] naming the pivot.
    #[inline]
    pub(crate) fn from_lower(
        mut s: SMatrix<T, N, N>,
        noise: NoiseFactor<T, N>,
    ) -> Result<Self, Error> {
        for j in 1..N {
            for i in 0..j {
                s[(i, j)] = T::zero();
            }
        }
        ensure_root(&s, &SVector::zeros(), -T::zero())?;
        Ok(Self { s, noise })
    }
}

/// Two factors are equal when their $S$ are; the cached factor of $Q_d$ is not compared.
impl<T: Real, const N: usize> PartialEq for CholeskyFactor<T, N> {
    fn eq(&self, other: &Self) -> bool {
        self.s == other.s
    }
}

impl<T: Real, const N: usize> sealed::Sealed for CholeskyFactor<T, N> {}

impl<T: Real, const N: usize> CovarianceFactor<T, N> for CholeskyFactor<T, N> {
    /// $S = L D^{1/2}$ from $P = L D L^\mathsf{T}$.
    fn from_covariance(p: &SMatrix<T, N, N>) -> Result<Self, Error> {
        let f = Ldlt::new(p, Quantity::Covariance)?;
        let root = f.d().map(|d| d.sqrt());
        let mut s = f.l();
        for j in 0..N {
            for i in j..N {
                s[(i, j)] *= root[j];
            }
        }
        Ok(Self {
            s,
            noise: NoiseFactor::empty(),
        })
    }

    /// $P_{ij} = \sum_{k \le j} S_{ik} S_{jk}$, lower triangle, mirrored.
    fn covariance(&self) -> SMatrix<T, N, N> {
        let mut p = lower_covariance(&self.s);
        mirror_lower(&mut p);
        p
    }

    fn variances(&self) -> SVector<T, N> {
        SVector::from_fn(|i, _| {
            let mut v = T::zero();
            for k in 0..=i {
                v += self.s[(i, k)] * self.s[(i, k)];
            }
            v
        })
    }

    /// $S = W W^\mathsf{T} + R$ with $W = H S$ over the lower triangle of $S$ (rows of $S$ for
    /// a selector).
    fn innovation_covariance<const M: usize>(
        &self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
    ) -> SMatrix<T, M, M> {
        innovation_from_lower(h, &self.s, |_| T::one(), selected_states(h).as_ref(), r)
    }

    /// The array time update: with $Q_d = G D_q G^\mathsf{T}$, the $2n \times n$ array
    /// $$\begin{bmatrix} (\Phi S)^\mathsf{T} \\\\ (G D_q^{1/2})^\mathsf{T} \end{bmatrix}
    ///   = \Theta \begin{bmatrix} R \\\\ 0 \end{bmatrix}$$
    /// is triangularized by $n$ Householder reflections ($\Theta$ orthogonal), and
    /// $S^- = R^\mathsf{T}$ with the signs of its columns made positive:
    /// $S^- S^{-\mathsf{T}} = \Phi S S^\mathsf{T} \Phi^\mathsf{T} + G D_q G^\mathsf{T}$.
    /// For a diagonal $Q_d$ the lower block starts diagonal and fills only above its
    /// diagonal, so the reflections skip its zero rows. The reflections run in `f64` whatever
    /// `T` is, as the UD form's MWGS does (in the f32 INS scenario of the guide's
    /// [covariance forms][], σ_p is off by 1e-2 with them in `f32`).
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
        let r = householder(phi, &self.s, &g.g, &g.d, g.diagonal)
            .map_err(|(i, sigma)| time_update_refusal(i, sigma))?;
        ensure_root(&r, state, -T::zero())?;
        self.s = r;
        self.noise.remember(q, fresh);
        Ok(())
    }

    /// $S \leftarrow$ the triangular factor of $(JS)(JS)^\mathsf{T}$: the Householder
    /// triangularization of [`predict`](Self::predict) with $\Phi = J$ and no $Q_d$ (in
    /// `f64`), its diagonal made positive.
    fn transform(&mut self, j: &SMatrix<T, N, N>) -> Result<(), Error> {
        let r = householder(j, &self.s, &SMatrix::identity(), &SVector::zeros(), true)
            .map_err(|(i, sigma)| time_update_refusal(i, sigma))?;
        ensure_root(&r, &SVector::zeros(), -T::zero())?;
        self.s = r;
        Ok(())
    }

    /// Per decorrelated component $(h, r, \nu)$, the array
    /// $$\begin{bmatrix} \sqrt r & f^\mathsf{T} \\\\ 0 & S \end{bmatrix}\Theta
    ///   = \begin{bmatrix} \sqrt\alpha & 0 \\\\ \bar k & S^+ \end{bmatrix},\qquad
    ///   f = S^\mathsf{T} h^\mathsf{T},\ \alpha = h P h^\mathsf{T} + r,\
    ///   \bar k = P h^\mathsf{T}/\sqrt\alpha,$$
    /// by $n$ Givens rotations of the first column with columns $n, n-1, \dots, 1$: in that
    /// order each column of $S$ keeps its zeros above the diagonal, and its diagonal is
    /// multiplied by $\cos\theta \in (0, 1]$, so it stays positive. Then
    /// $\hat x \leftarrow \hat x + \bar k\\,\nu/\sqrt\alpha$ (Morf & Kailath 1975; the
    /// lower-triangular counterpart of Carlson 1973).
    fn update<const M: usize>(
        &mut self,
        x: &mut SVector<T, N>,
        residual: &SVector<T, M>,
        h: &SMatrix<T, M, N>,
        selected: Option<&[usize; M]>,
        r: &SMatrix<T, M, M>,
        decorrelation: Option<&Decorrelation<T, M>>,
    ) -> Result<Innovation<T, M>, Error> {
        let covariance = innovation_from_lower(h, &self.s, |_| T::one(), selected, r);
        let scalars = decorrelate(residual, h, selected, r, decorrelation)?;
        let mut s = self.s;
        let mut dx = SVector::<T, N>::zeros();
        let mut nis = -T::zero();
        for c in 0..M {
            let f = scalars.projected(&s, c);
            let (nu, r0) = scalars.component(c, &dx, &f, &f)?;
            let mut a = r0.sqrt();
            let mut kbar = SVector::<T, N>::zeros();
            // A selector's f is row s of S, zero past the measured state s.
            let top = scalars
                .selected
                .map_or(N, |states| states[c].min(N - 1) + 1);
            for j in (0..top).rev() {
                let fj = f[j];
                if fj == T::zero() {
                    continue;
                }
                // a² + f_j² ≤ α, which is finite: no overflow.
                let rho = (a * a + fj * fj).sqrt();
                let inv = T::one() / rho;
                let (cos, sin) = (a * inv, fj * inv);
                for i in j..N {
                    let kb = kbar[i];
                    let sij = s[(i, j)];
                    kbar[i] = cos * kb + sin * sij;
                    s[(i, j)] = cos * sij - sin * kb;
                }
                a = rho;
            }
            let e = nu / a;
            dx += kbar * e;
            nis += e * e;
        }
        let x_new = *x + dx;
        ensure_root(&s, &x_new, nis)?;
        self.s = s;
        *x = x_new;
        Ok(Innovation {
            residual: *residual,
            covariance,
            nis,
        })
    }
}

/// The end-of-step test of a computed root $S$ ([`ensure_factored`], $S$'s diagonal the
/// pivots): the state and NIS finite, the diagonal positive and normal, and the covariance
/// $S S^\mathsf{T}$ a user reads proved positive definite.
#[inline(always)]
fn ensure_root<T: Real, const N: usize>(
    s: &SMatrix<T, N, N>,
    state: &SVector<T, N>,
    nis: T,
) -> Result<(), Error> {
    ensure_factored(s, &s.diagonal(), state, nis, lower_covariance(s))
}

/// The lower triangle of $P = S S^\mathsf{T}$, $P_{ij} = \sum_{k \le j} S_{ik} S_{jk}$ for
/// $i \ge j$ (the strict upper triangle zero): what
/// [`covariance`](CovarianceFactor::covariance) reports, before its mirror.
#[inline(always)]
fn lower_covariance<T: Real, const N: usize>(s: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    let mut p = SMatrix::<T, N, N>::zeros();
    for j in 0..N {
        for i in j..N {
            let mut v = T::zero();
            for k in 0..=j {
                v += s[(i, k)] * s[(j, k)];
            }
            p[(i, j)] = v;
        }
    }
    p
}

/// The Householder triangularization of the time update in `f64` (see
/// [`CholeskyFactor::predict`]): $S^-$ with a positive diagonal, rounded to `T`, or the
/// first column whose norm is not positive and finite. The inputs are read in `T` and
/// widened as they are read (no copies for `f64`).
fn householder<T: Real, const N: usize>(
    phi: &SMatrix<T, N, N>,
    s_prior: &SMatrix<T, N, N>,
    g: &SMatrix<T, N, N>,
    d_noise: &SVector<T, N>,
    diagonal_noise: bool,
) -> Result<SMatrix<T, N, N>, (usize, f64)> {
    // One instance per case, so that every loop bound is known once the loop over the
    // columns is unrolled (with the extent a run-time value the inner loops stayed loops:
    // 2.3× the instructions of the same sweep at n = 3).
    if diagonal_noise {
        triangularize::<T, N, true>(phi, s_prior, g, d_noise)
    } else {
        triangularize::<T, N, false>(phi, s_prior, g, d_noise)
    }
}

/// [`householder`] for a $G$ that is diagonal (`DIAGONAL`: column $i$ of $G^\mathsf{T}$
/// below the diagonal stays zero until column $i$ is reached, so its first $i + 1$ rows are
/// all it has) or dense.
#[inline(never)]
fn triangularize<T: Real, const N: usize, const DIAGONAL: bool>(
    phi: &SMatrix<T, N, N>,
    s_prior: &SMatrix<T, N, N>,
    g: &SMatrix<T, N, N>,
    d_noise: &SVector<T, N>,
) -> Result<SMatrix<T, N, N>, (usize, f64)> {
    let mut top = lower_product_transposed::<T, N, false>(phi, s_prior);
    let mut bottom = SMatrix::<f64, N, N>::zeros();
    for k in 0..N {
        let root = ComplexField::sqrt(d_noise[k].to_f64());
        for i in 0..N {
            bottom[(k, i)] = g[(i, k)].to_f64() * root;
        }
    }
    let mut r = SMatrix::<T, N, N>::zeros();
    // Measured, f64 (3, 1) predict: 885 -> 694 instructions with the columns written out
    // (unrolled!), (6, 3) 4 331 -> 3 569.
    unrolled!(N, i => {
        reflect::<T, N, DIAGONAL>(i, &mut top, &mut bottom, &mut r)?;
    });
    Ok(r)
}

/// Column `i` of [`triangularize`]: the Householder reflection that takes the column below
/// the diagonal (top rows `i..`, bottom rows `..rows`) to $\alpha e_0$, applied to the
/// columns after it, and row `i` of $R$, sign-normalized, stored as column `i` of $S^-$.
#[inline(always)]
fn reflect<T: Real, const N: usize, const DIAGONAL: bool>(
    i: usize,
    top: &mut SMatrix<f64, N, N>,
    bottom: &mut SMatrix<f64, N, N>,
    r: &mut SMatrix<T, N, N>,
) -> Result<(), (usize, f64)> {
    let rows = if DIAGONAL { i + 1 } else { N };
    let mut sigma2 = 0.0;
    for k in i..N {
        sigma2 += top[(k, i)] * top[(k, i)];
    }
    for k in 0..rows {
        sigma2 += bottom[(k, i)] * bottom[(k, i)];
    }
    let sigma = ComplexField::sqrt(sigma2);
    if !usable_pivot(sigma) {
        return Err((i, sigma));
    }
    let x0 = top[(i, i)];
    let alpha = if x0 > 0.0 { -sigma } else { sigma };
    // v = x − α e₀, β = 1 / (σ (σ + |x₀|)).
    top[(i, i)] = x0 - alpha;
    let beta = 1.0 / (sigma * (sigma + x0.abs()));
    for c in (i + 1)..N {
        let mut t = 0.0;
        for k in i..N {
            t += top[(k, i)] * top[(k, c)];
        }
        for k in 0..rows {
            t += bottom[(k, i)] * bottom[(k, c)];
        }
        let t = t * beta;
        for k in i..N {
            let v = top[(k, i)];
            top[(k, c)] -= t * v;
        }
        for k in 0..rows {
            let v = bottom[(k, i)];
            bottom[(k, c)] -= t * v;
        }
    }
    let sign = if alpha < 0.0 { -1.0 } else { 1.0 };
    r[(i, i)] = T::lit(alpha * sign);
    for c in (i + 1)..N {
        r[(c, i)] = T::lit(top[(i, c)] * sign);
    }
    Ok(())
}
