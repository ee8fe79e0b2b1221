//! Hand-written Kalman filters, written straight from the textbook on nalgebra's fixed-size
//! [`SMatrix`]/[`SVector`]. They share no code with the library (nothing under `crates/`):
//! they are the independent references the benchmark runs beside estim
//! (`benches/estim/kalman.rs`) and that the integration test `baseline`
//! (`tests/baseline.rs`) checks against a literal transcription of the equations.
//!
//! Careful, plain code: fixed sizes, no allocation, loops down the columns (nalgebra is
//! column-major) where that is natural, triangular factors exploited where a hand-written
//! filter would exploit them, and no register blocking or other tuning. Each filter has the
//! same shape: `new(x, P)` (factors P as its form needs), `predict(Φ, Q)`,
//! `update(H, R, z) -> Option<NIS>` (`None`, the filter unchanged, when
//! $S = HPH^\mathsf{T} + R$ or one of its pivots is not positive) and `covariance()` (P
//! reconstructed); the state is the public field `x`.
//!
//! - [`Baseline`]: the Joseph form evaluated as written (Bucy & Joseph 1968; Grewal &
//!   Andrews, *Kalman Filtering: Theory and Practice*, ch. 6):
//!   $A = I - KH$, $P^+ = A P A^\mathsf{T} + K R K^\mathsf{T}$, the gain from a Cholesky
//!   solve of $S$. The numerically sound covariance step at its textbook cost ($2n^3$).
//! - [`ProvedBaseline`]: [`Baseline`] with the proof the library makes, an
//!   $LDL^\mathsf{T}$ pivot test of $P^-$ and $P^+$ ($d_j > \varepsilon\,p_{jj}$) that
//!   refuses a step whose result fails it ("CJP": the like-for-like cost reference of the
//!   library's default step).
//! - [`Rank2mBaseline`]: the same step with the rank-$2m$ covariance update
//!   $P^+ = P + V K^\mathsf{T} + K V^\mathsf{T}$, $V = \tfrac12 K S - U$, $U = P H^\mathsf{T}$:
//!   equal to the Joseph form in exact arithmetic, but it subtracts terms of the size of
//!   $P$ to get $P^+$, so it cancels catastrophically when $P \gg R$ (at $P/R = 10^{12}$ it
//!   loses about 4 of 16 digits of the measured variance). The cost reference "the weak
//!   rank-$2m$ step".
//! - [`UdBaseline`]: $P = U D U^\mathsf{T}$. Bierman's scalar measurement update per
//!   decorrelated component (Bierman 1977, *Factorization Methods for Discrete Sequential
//!   Estimation*, ch. V) and Thornton's modified weighted Gram–Schmidt time update
//!   (Thornton & Bierman 1977; Bierman 1977, ch. VI).
//! - [`ProvedUdBaseline`], [`ProvedSqrtBaseline`] ([`Proved`]): the two factored filters with the proof
//!   the library's factored forms make, the reconstructed $P$ passing [`pivots_positive`]
//!   after every step ("CUP", "CSP").
//! - [`SqrtBaseline`]: $P = S S^\mathsf{T}$, $S$ lower triangular (Morf & Kailath 1975;
//!   Carlson 1973; Grewal & Andrews ch. 6). Time update by Householder triangularization of
//!   $[\Phi S \mid \sqrt Q]$, measurement update per decorrelated component by Givens
//!   rotations of the array $\begin{bmatrix}\sqrt r & hS\\\\ 0 & S\end{bmatrix}$.
//!
//! The two factored forms are backward stable in $f = U^\mathsf{T}h^\mathsf{T}$ (or
//! $hS$), not in $h$: at $P/R = 10^{12}$ they keep the variances and $P^+$ to rounding in
//! the scale $\sqrt{P_{ii}P_{jj}}$, but a small off-diagonal entry of $P^+$ only to ~1e-5
//! relative unless the measured state is the factor's first pivot (the last state for
//! U-D, the first for the square root); the Joseph form as written keeps it exactly when
//! $H$ has exact zeros (see the test `baseline`).
//!
//! Shared by the bench (`benches/estim.rs`, `benches/instructions.rs`) and the integration
//! test (`tests/baseline.rs`) through `#[path]`, so not every item is used by each.

// Index loops are the clearest way to write these factorizations; `&a * b` avoids copies.
#![allow(dead_code, clippy::needless_range_loop, clippy::op_ref)]

use nalgebra::{RealField, SMatrix, SVector};

// --- shared pieces -----------------------------------------------------------------------

/// `v > 0` and finite (refuses zero, negative, NaN and infinite pivots).
#[inline]
fn positive<T: RealField + Copy>(v: T) -> bool {
    v > T::zero() && v.is_finite()
}

/// $(A + A^\mathsf{T})/2$ entry by entry: exactly symmetric, since $a + b = b + a$ in
/// floating point.
#[inline]
fn symmetrized<T: RealField + Copy, const N: usize>(a: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    let half = nalgebra::convert::<f64, T>(0.5);
    let mut s = *a;
    for j in 0..N {
        for i in (j + 1)..N {
            let v = (a[(i, j)] + a[(j, i)]) * half;
            s[(i, j)] = v;
            s[(j, i)] = v;
        }
    }
    s
}

/// The pivot tolerance of the semi-definite factorizations: a pivot at or below
/// $n\varepsilon\,|a_{jj}|$ (negative ones included) is rounding noise of a zero pivot.
/// (The rounding error of a computed pivot of an exactly singular PSD matrix can reach
/// tens of $\varepsilon\,a_{jj}$, of either sign; a kept pivot above the tolerance
/// contributes at most about $\varepsilon\,a_{ii}$ of noise to the reconstruction.)
#[inline]
fn pivot_tolerance<T: RealField + Copy, const N: usize>(ajj: T) -> T {
    nalgebra::convert::<f64, T>(N as f64) * T::default_epsilon() * ajj.abs()
}

/// Cholesky factor $L$ (lower triangular, $A = L L^\mathsf{T}$) of a symmetric positive
/// definite `a` (its lower triangle is read), by columns: column $j$ of the Schur complement
/// is $a_{j:,j} - \sum_{k<j} l_{j:,k}\, l_{jk}$. `None` when a pivot is not positive.
fn cholesky<T: RealField + Copy, const M: usize>(a: &SMatrix<T, M, M>) -> Option<SMatrix<T, M, M>> {
    let mut l = SMatrix::<T, M, M>::zeros();
    for j in 0..M {
        let mut c = a.column(j).into_owned();
        for k in 0..j {
            let ljk = l[(j, k)];
            for i in j..M {
                c[i] -= l[(i, k)] * ljk;
            }
        }
        if !positive(c[j]) {
            return None;
        }
        let root = c[j].sqrt();
        l[(j, j)] = root;
        for i in (j + 1)..M {
            l[(i, j)] = c[i] / root;
        }
    }
    Some(l)
}

/// Cholesky factor of a symmetric positive *semi*-definite `a` (lower triangle read): a
/// pivot at or below [`pivot_tolerance`] is taken as zero and its column of $L$ left zero
/// (for a PSD matrix the rest of that column of the Schur complement is then zero up to
/// rounding too). `None` when a pivot is not finite.
fn cholesky_psd<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
) -> Option<SMatrix<T, N, N>> {
    let mut l = SMatrix::<T, N, N>::zeros();
    for j in 0..N {
        let mut c = a.column(j).into_owned();
        for k in 0..j {
            let ljk = l[(j, k)];
            if ljk != T::zero() {
                for i in j..N {
                    c[i] -= l[(i, k)] * ljk;
                }
            }
        }
        let d = c[j];
        if !d.is_finite() {
            return None;
        }
        if d <= pivot_tolerance::<T, N>(a[(j, j)]) {
            continue;
        }
        let root = d.sqrt();
        l[(j, j)] = root;
        for i in (j + 1)..N {
            l[(i, j)] = c[i] / root;
        }
    }
    Some(l)
}

/// $A = U D U^\mathsf{T}$ of a symmetric positive semi-definite `a` (upper triangle read),
/// $U$ unit upper triangular, $D \ge 0$ diagonal (Bierman 1977, ch. III), from the last
/// column back: column $j$ of the remainder is $a_{:j,j} - \sum_{k>j} u_{:j,k}\, d_k u_{jk}$.
/// A pivot at or below [`pivot_tolerance`] is taken as zero, its column of $U$ left $e_j$.
/// `None` when a pivot is not finite.
fn udu<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
) -> Option<(SMatrix<T, N, N>, SVector<T, N>)> {
    let mut u = SMatrix::<T, N, N>::identity();
    let mut d = SVector::<T, N>::zeros();
    for j in (0..N).rev() {
        let mut c = a.column(j).into_owned();
        for k in (j + 1)..N {
            let w = d[k] * u[(j, k)];
            if w != T::zero() {
                for i in 0..=j {
                    c[i] -= u[(i, k)] * w;
                }
            }
        }
        let dj = c[j];
        if !dj.is_finite() {
            return None;
        }
        if dj <= pivot_tolerance::<T, N>(a[(j, j)]) {
            continue;
        }
        d[j] = dj;
        for i in 0..j {
            u[(i, j)] = c[i] / dj;
        }
    }
    Some((u, d))
}

/// $U \operatorname{diag}(d) U^\mathsf{T}$, exactly symmetric.
fn udu_product<T: RealField + Copy, const N: usize>(
    u: &SMatrix<T, N, N>,
    d: &SVector<T, N>,
) -> SMatrix<T, N, N> {
    let mut ud = *u;
    for j in 0..N {
        for i in 0..=j {
            ud[(i, j)] *= d[j];
        }
    }
    symmetrized(&(ud * u.transpose()))
}

/// The measurement $z = Hx + v$, $v \sim N(0, R)$, in decorrelated form: with
/// $R = U_R D_R U_R^\mathsf{T}$ ([`udu`]), $z' = U_R^{-1} z = H' x + v'$ with
/// $H' = U_R^{-1} H$ and $v' \sim N(0, D_R)$, so its components can be processed one at a
/// time. A diagonal $R$ is returned as it is. Returns $(H', \operatorname{diag} D_R, z')$, or
/// `None` when a diagonal entry of $R$ is negative or an entry is not finite.
fn decorrelate<T: RealField + Copy, const M: usize, const N: usize>(
    h: &SMatrix<T, M, N>,
    r: &SMatrix<T, M, M>,
    z: &SVector<T, M>,
) -> Option<(SMatrix<T, M, N>, SVector<T, M>, SVector<T, M>)> {
    if !(0..M).all(|i| r[(i, i)] >= T::zero() && r[(i, i)].is_finite()) {
        return None;
    }
    let diagonal = (0..M).all(|j| (0..M).all(|i| i == j || r[(i, j)] == T::zero()));
    if diagonal {
        return Some((*h, r.diagonal(), *z));
    }
    let (ur, dr) = udu(r)?;
    // Back substitution U_R H' = H column by column of H, and U_R z' = z.
    let mut h2 = *h;
    for c in 0..N {
        for i in (0..M).rev() {
            let mut v = h2[(i, c)];
            for k in (i + 1)..M {
                v -= ur[(i, k)] * h2[(k, c)];
            }
            h2[(i, c)] = v;
        }
    }
    let mut z2 = *z;
    for i in (0..M).rev() {
        let mut v = z2[i];
        for k in (i + 1)..M {
            v -= ur[(i, k)] * z2[k];
        }
        z2[i] = v;
    }
    Some((h2, dr, z2))
}

/// The common part of the covariance-form updates: $U = P H^\mathsf{T}$,
/// $S = H U + R$ (exactly symmetric), $K = U S^{-1}$ by a Cholesky solve of $S$,
/// $\nu = z - H\hat x$ and the NIS $\nu^\mathsf{T} S^{-1} \nu = |L^{-1}\nu|^2$ from the
/// same factor.
struct Gain<T, const N: usize, const M: usize> {
    u: SMatrix<T, N, M>,
    s: SMatrix<T, M, M>,
    k: SMatrix<T, N, M>,
    nu: SVector<T, M>,
    nis: T,
}

fn gain<T: RealField + Copy, const N: usize, const M: usize>(
    x: &SVector<T, N>,
    p: &SMatrix<T, N, N>,
    h: &SMatrix<T, M, N>,
    r: &SMatrix<T, M, M>,
    z: &SVector<T, M>,
) -> Option<Gain<T, N, M>> {
    let u = p * h.transpose();
    let s = symmetrized(&(h * &u + r));
    let l = cholesky(&s)?;
    // K S = U ⇔ S Kᵀ = Uᵀ (S symmetric): L Y = Uᵀ, then Lᵀ Kᵀ = Y.
    // (The solves cannot fail: the diagonal of L is positive.)
    let mut kt = u.transpose();
    l.solve_lower_triangular_mut(&mut kt);
    l.tr_solve_lower_triangular_mut(&mut kt);
    let nu = z - h * x;
    let mut y = nu;
    l.solve_lower_triangular_mut(&mut y);
    Some(Gain {
        u,
        s,
        k: kt.transpose(),
        nu,
        nis: y.norm_squared(),
    })
}

/// The covariance-form time update: $\Phi \hat x$ and $\Phi P \Phi^\mathsf{T} + Q$, exactly
/// symmetric.
#[inline]
fn covariance_predict<T: RealField + Copy, const N: usize>(
    x: &mut SVector<T, N>,
    p: &mut SMatrix<T, N, N>,
    phi: &SMatrix<T, N, N>,
    q: &SMatrix<T, N, N>,
) {
    *x = phi * &*x;
    *p = symmetrized(&(phi * &*p * phi.transpose() + q));
}

// --- 1. Joseph form as written -------------------------------------------------------------

/// The Joseph-form Kalman filter evaluated as written (Bucy & Joseph 1968):
/// $S = HPH^\mathsf{T} + R$, $K = PH^\mathsf{T}S^{-1}$ (Cholesky solve),
/// $\hat x^+ = \hat x + K(z - H\hat x)$, $A = I - KH$,
/// $P^+ = A P A^\mathsf{T} + K R K^\mathsf{T}$ (symmetrized).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baseline<T, const N: usize> {
    /// $\hat x$.
    pub x: SVector<T, N>,
    /// $P$ (exactly symmetric).
    pub p: SMatrix<T, N, N>,
}

impl<T: RealField + Copy, const N: usize> Baseline<T, N> {
    /// A filter at $(\hat x_0, P_0)$; `p` must be symmetric.
    pub fn new(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
        Self { x, p }
    }

    /// $\hat x^- = \Phi\hat x$, $P^- = \Phi P \Phi^\mathsf{T} + Q$, symmetrized.
    #[inline]
    pub fn predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
        covariance_predict(&mut self.x, &mut self.p, phi, q);
    }

    /// The Joseph-form update with $z = Hx + v$, $v \sim N(0, R)$. Returns the NIS, or
    /// `None` (the filter unchanged) when $S$ is not positive definite.
    #[inline]
    pub fn update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T> {
        let g = gain(&self.x, &self.p, h, r, z)?;
        let a = SMatrix::<T, N, N>::identity() - &g.k * h;
        let p = &a * &self.p * a.transpose() + &g.k * r * g.k.transpose();
        self.p = symmetrized(&p);
        self.x += &g.k * g.nu;
        Some(g.nis)
    }

    /// $P$.
    pub fn covariance(&self) -> SMatrix<T, N, N> {
        self.p
    }
}

// --- 1b. Joseph form as written, with its proof -------------------------------------------

/// `true` when the symmetric `a` (lower triangle read) has an $LDL^\mathsf{T}$
/// factorization with every pivot $d_j > \varepsilon\,a_{jj}$ and finite: the proof that a
/// computed covariance is positive definite to working precision, pivots only (Golub & Van
/// Loan, *Matrix Computations*, alg. 4.1.2), with $L$ kept in a local work array.
#[inline]
pub fn pivots_positive<T: RealField + Copy, const N: usize>(a: &SMatrix<T, N, N>) -> bool {
    let eps = T::default_epsilon();
    let mut l = SMatrix::<T, N, N>::zeros();
    let mut d = SVector::<T, N>::zeros();
    for j in 0..N {
        let mut dj = a[(j, j)];
        for k in 0..j {
            dj -= l[(k, j)] * l[(k, j)] * d[k];
        }
        if !(dj > eps * a[(j, j)] && positive(dj) && positive(T::one() / dj)) {
            return false;
        }
        d[j] = dj;
        let inv = T::one() / dj;
        for i in (j + 1)..N {
            let mut v = a[(i, j)];
            for k in 0..j {
                v -= l[(k, i)] * l[(k, j)] * d[k];
            }
            l[(j, i)] = v * inv;
        }
    }
    true
}

/// [`Baseline`] with the proof the library's steps make: $P^-$ after every predict and
/// $P^+$ after every update must pass [`pivots_positive`], or the step is refused and the
/// filter left as it was (the hand-written step with the same guarantee as the library's
/// default, "CJP").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProvedBaseline<T, const N: usize> {
    /// $\hat x$.
    pub x: SVector<T, N>,
    /// $P$ (exactly symmetric, positive definite).
    pub p: SMatrix<T, N, N>,
}

impl<T: RealField + Copy, const N: usize> ProvedBaseline<T, N> {
    /// A filter at $(\hat x_0, P_0)$; `p` must be symmetric.
    pub fn new(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
        Self { x, p }
    }

    /// [`Baseline::predict`], kept only when $P^-$ passes the proof. Returns whether it did.
    #[inline]
    pub fn predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) -> bool {
        let (mut x, mut p) = (self.x, self.p);
        covariance_predict(&mut x, &mut p, phi, q);
        if !pivots_positive(&p) {
            return false;
        }
        (self.x, self.p) = (x, p);
        true
    }

    /// [`Baseline::update`], kept only when $P^+$ passes the proof. Returns the NIS, or
    /// `None` (the filter unchanged).
    #[inline]
    pub fn update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T> {
        let g = gain(&self.x, &self.p, h, r, z)?;
        let a = SMatrix::<T, N, N>::identity() - &g.k * h;
        let p = symmetrized(&(&a * &self.p * a.transpose() + &g.k * r * g.k.transpose()));
        if !pivots_positive(&p) {
            return None;
        }
        self.p = p;
        self.x += &g.k * g.nu;
        Some(g.nis)
    }

    /// $P$.
    pub fn covariance(&self) -> SMatrix<T, N, N> {
        self.p
    }
}

// --- 2. the rank-2m covariance update ------------------------------------------------------

/// The same step as [`Baseline`] with the rank-$2m$ covariance update
/// $P^+ = P + V K^\mathsf{T} + K V^\mathsf{T}$, $V = \tfrac12 K S - U$, $U = PH^\mathsf{T}$.
///
/// Expanding, $P + VK^\mathsf{T} + KV^\mathsf{T} = P - UK^\mathsf{T} - KU^\mathsf{T} +
/// KSK^\mathsf{T}$, which is the Joseph form $(I - KH)P(I - KH)^\mathsf{T} +
/// KRK^\mathsf{T}$ for any $K$ — in exact arithmetic. In floating point it adds terms of
/// the size of $P$ to get $P^+$: when $P \gg R$ the measured block of $P^+$ (of the size of
/// $R$) is the difference of numbers $P/R$ times larger, and loses that many digits
/// (catastrophic cancellation; at $P/R = 10^{12}$ about $10^{-4}$ relative — unless $R$ has
/// few significant bits, e.g. $R = 1$, when those roundings happen to cancel in the
/// variance, though not in the covariances). It is kept as the cost reference of the weak
/// step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rank2mBaseline<T, const N: usize> {
    /// $\hat x$.
    pub x: SVector<T, N>,
    /// $P$ (exactly symmetric).
    pub p: SMatrix<T, N, N>,
}

impl<T: RealField + Copy, const N: usize> Rank2mBaseline<T, N> {
    /// A filter at $(\hat x_0, P_0)$; `p` must be symmetric.
    pub fn new(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
        Self { x, p }
    }

    /// $\hat x^- = \Phi\hat x$, $P^- = \Phi P \Phi^\mathsf{T} + Q$, symmetrized.
    #[inline]
    pub fn predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
        covariance_predict(&mut self.x, &mut self.p, phi, q);
    }

    /// The update with the rank-$2m$ covariance step. Returns the NIS, or `None` (the
    /// filter unchanged) when $S$ is not positive definite.
    #[inline]
    pub fn update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T> {
        let g = gain(&self.x, &self.p, h, r, z)?;
        let half = nalgebra::convert::<f64, T>(0.5);
        let v = &g.k * &g.s * half - &g.u;
        let p = self.p + &v * g.k.transpose() + &g.k * v.transpose();
        self.p = symmetrized(&p);
        self.x += &g.k * g.nu;
        Some(g.nis)
    }

    /// $P$.
    pub fn covariance(&self) -> SMatrix<T, N, N> {
        self.p
    }
}

// --- 3. U-D factorization: Bierman and Thornton ------------------------------------------

/// The U-D filter: $P = U D U^\mathsf{T}$ with $U$ unit upper triangular and $D$ diagonal
/// ($\ge 0$). Bierman's scalar measurement update, Thornton's MWGS time update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UdBaseline<T, const N: usize> {
    /// $\hat x$.
    pub x: SVector<T, N>,
    /// $U$ (unit upper triangular; the strict lower triangle is zero).
    pub u: SMatrix<T, N, N>,
    /// $\operatorname{diag} D$.
    pub d: SVector<T, N>,
}

impl<T: RealField + Copy, const N: usize> UdBaseline<T, N> {
    /// A filter at $(\hat x_0, P_0)$, $P_0$ factored as $UDU^\mathsf{T}$ ([`udu`]).
    ///
    /// # Panics
    /// If `p` is not finite. (It must be symmetric positive semi-definite: pivots at or
    /// below rounding level, negative ones included, are taken as zero.)
    pub fn new(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
        let (u, d) = udu(&p).expect("P must be finite (and symmetric positive semi-definite)");
        Self { x, u, d }
    }

    /// Thornton's time update (Bierman 1977, ch. VI): with $Q = U_q D_q U_q^\mathsf{T}$
    /// (factored here, zero pivots allowed), $W = [\Phi U \mid U_q]$ and weights
    /// $\tilde D = \operatorname{diag}(D, D_q)$, $P^- = W \tilde D W^\mathsf{T}$; the modified
    /// weighted Gram–Schmidt orthogonalization of the rows $w_i$ of $W$, last row first,
    /// gives $D^-_i = w_i \tilde D w_i^\mathsf{T}$ and
    /// $U^-_{ji} = w_j \tilde D w_i^\mathsf{T} / D^-_i$, $w_j \leftarrow w_j - U^-_{ji} w_i$
    /// ($j < i$). The rows are kept as the columns of $(\Phi U)^\mathsf{T}$ and
    /// $U_q^\mathsf{T}$, so every inner loop runs down a column.
    ///
    /// # Panics
    /// If `q` is not finite. (It must be symmetric positive semi-definite: pivots at or
    /// below rounding level, negative ones included, are taken as zero.)
    pub fn predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
        let (uq, dq) = udu(q).expect("Q must be finite (and symmetric positive semi-definite)");
        self.x = phi * self.x;
        // Column i of a and b: row i of ΦU and of U_q. b is lower triangular, and stays so:
        // column j > i of b only ever has multiples of column i (zero above row i) added.
        let mut a = (phi * self.u).transpose();
        let mut b = uq.transpose();
        let mut u = SMatrix::<T, N, N>::identity();
        let mut d = SVector::<T, N>::zeros();
        let mut ca = SVector::<T, N>::zeros();
        let mut cb = SVector::<T, N>::zeros();
        for i in (0..N).rev() {
            // c = D̃ wᵢ and Dᵢ⁻ = wᵢ D̃ wᵢᵀ.
            let mut di = T::zero();
            for k in 0..N {
                ca[k] = self.d[k] * a[(k, i)];
                di += ca[k] * a[(k, i)];
            }
            for k in i..N {
                cb[k] = dq[k] * b[(k, i)];
                di += cb[k] * b[(k, i)];
            }
            d[i] = di;
            // Dᵢ⁻ = 0 only when every weighted entry of wᵢ is zero: nothing to remove.
            if !positive(di) {
                continue;
            }
            for j in 0..i {
                let mut s = T::zero();
                for k in 0..N {
                    s += a[(k, j)] * ca[k];
                }
                for k in i..N {
                    s += b[(k, j)] * cb[k];
                }
                let uji = s / di;
                u[(j, i)] = uji;
                for k in 0..N {
                    let aki = a[(k, i)];
                    a[(k, j)] -= uji * aki;
                }
                for k in i..N {
                    let bki = b[(k, i)];
                    b[(k, j)] -= uji * bki;
                }
            }
        }
        self.u = u;
        self.d = d;
    }

    /// Bierman's measurement update (Bierman 1977, ch. V), one decorrelated scalar
    /// component $z_i = h x + v$, $v \sim N(0, r)$ at a time ([`decorrelate`]):
    /// $f = U^\mathsf{T} h^\mathsf{T}$, $v = D f$, $\alpha_{-1} = r$, and for $j = 0..n$:
    /// $\alpha_j = \alpha_{j-1} + v_j f_j$, $D^+_j = D_j\,\alpha_{j-1}/\alpha_j$,
    /// $\lambda_j = -f_j/\alpha_{j-1}$,
    /// $U^+_{kj} = U_{kj} + \lambda_j b_k$ and $b_k \leftarrow b_k + U_{kj} v_j$ ($k < j$),
    /// $b_j = v_j$; then $K = b/\alpha$, $\alpha = h P h^\mathsf{T} + r$.
    /// Returns the NIS ($\sum_i \nu_i^2/\alpha_i$, which is $\nu^\mathsf{T}S^{-1}\nu$), or
    /// `None` (the filter unchanged) when a final $\alpha_i$ is not positive, that is when
    /// $S$ is not positive definite, or when $R$ has a negative or non-finite diagonal entry.
    pub fn update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T> {
        let (h, r, z) = decorrelate(h, r, z)?;
        let (mut x, mut u, mut d) = (self.x, self.u, self.d);
        let mut nis = T::zero();
        let mut f = SVector::<T, N>::zeros();
        let mut v = SVector::<T, N>::zeros();
        let mut b = SVector::<T, N>::zeros();
        for i in 0..M {
            let mut hx = T::zero();
            for k in 0..N {
                hx += h[(i, k)] * x[k];
            }
            let nu = z[i] - hx;
            // f = Uᵀhᵀ (U unit upper triangular), v = D f.
            for j in 0..N {
                let mut s = h[(i, j)];
                for k in 0..j {
                    s += u[(k, j)] * h[(i, k)];
                }
                f[j] = s;
                v[j] = d[j] * s;
            }
            let mut alpha = r[i];
            for j in 0..N {
                let prev = alpha;
                alpha = prev + v[j] * f[j];
                // With r = 0 the first α may be zero (d_j f_j² = 0 so far): then D_j stays
                // (d_j f_j² = 0 too) or becomes 0, and the earlier b are zero (no λ).
                if alpha > T::zero() {
                    d[j] = d[j] * prev / alpha;
                }
                let lambda = if prev > T::zero() {
                    -f[j] / prev
                } else {
                    T::zero()
                };
                for k in 0..j {
                    let ukj = u[(k, j)];
                    u[(k, j)] = ukj + lambda * b[k];
                    b[k] += ukj * v[j];
                }
                b[j] = v[j];
            }
            if !positive(alpha) {
                return None;
            }
            let w = nu / alpha;
            x += b * w;
            nis += nu * w;
        }
        self.x = x;
        self.u = u;
        self.d = d;
        Some(nis)
    }

    /// $P = U D U^\mathsf{T}$ (symmetrized).
    pub fn covariance(&self) -> SMatrix<T, N, N> {
        udu_product(&self.u, &self.d)
    }
}

// --- 4. square root: Householder and Givens ----------------------------------------------

/// The square-root filter: $P = S S^\mathsf{T}$ with $S$ lower triangular (diagonal
/// $\ge 0$).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqrtBaseline<T, const N: usize> {
    /// $\hat x$.
    pub x: SVector<T, N>,
    /// $S$ (lower triangular; the strict upper triangle is zero).
    pub s: SMatrix<T, N, N>,
}

impl<T: RealField + Copy, const N: usize> SqrtBaseline<T, N> {
    /// A filter at $(\hat x_0, P_0)$, $S$ the Cholesky factor of $P_0$ ([`cholesky_psd`]).
    ///
    /// # Panics
    /// If `p` is not finite. (It must be symmetric positive semi-definite: pivots at or
    /// below rounding level, negative ones included, are taken as zero.)
    pub fn new(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
        let s = cholesky_psd(&p).expect("P must be finite (and symmetric positive semi-definite)");
        Self { x, s }
    }

    /// The time update: $P^- = \Phi S S^\mathsf{T}\Phi^\mathsf{T} + G G^\mathsf{T}$ with
    /// $G$ the (semi-definite) Cholesky factor of $Q$, so $S^-$ is the triangular factor of
    /// the $n \times 2n$ array $[\Phi S \mid G]$: $[\Phi S \mid G]\,\Theta = [S^- \mid 0]$.
    /// Computed as the Householder QR of its transpose $B = [(\Phi S)^\mathsf{T}; G^\mathsf{T}]$
    /// ($2n \times n$, kept as two $n \times n$ blocks), $S^- = R^\mathsf{T}$ with the signs
    /// of its columns set so that its diagonal is $\ge 0$.
    ///
    /// # Panics
    /// If `q` is not finite. (It must be symmetric positive semi-definite: pivots at or
    /// below rounding level, negative ones included, are taken as zero.)
    pub fn predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
        let g = cholesky_psd(q).expect("Q must be finite (and symmetric positive semi-definite)");
        self.x = phi * self.x;
        // B = [b1; b2]. b2 = Gᵀ is upper triangular and its unprocessed columns stay so
        // (column j > i only has multiples of column i, zero below row i, added), so the
        // part of column i in b2 is rows 0..=i.
        let mut b1 = (phi * self.s).transpose();
        let mut b2 = g.transpose();
        for i in 0..N {
            // The Householder reflection I − β v vᵀ taking x = B[i.., i] to α e₀.
            let mut sigma2 = T::zero();
            for k in i..N {
                sigma2 += b1[(k, i)] * b1[(k, i)];
            }
            for k in 0..=i {
                sigma2 += b2[(k, i)] * b2[(k, i)];
            }
            if sigma2 == T::zero() {
                continue; // the column is already zero: Rᵢᵢ = 0
            }
            let sigma = sigma2.sqrt();
            let x0 = b1[(i, i)];
            let alpha = if x0 >= T::zero() { -sigma } else { sigma };
            // vᵀv = 2σ(σ + |x₀|).
            let beta = T::one() / (sigma * (sigma + x0.abs()));
            b1[(i, i)] = x0 - alpha; // v, stored over x
            for j in (i + 1)..N {
                let mut w = T::zero();
                for k in i..N {
                    w += b1[(k, i)] * b1[(k, j)];
                }
                for k in 0..=i {
                    w += b2[(k, i)] * b2[(k, j)];
                }
                w *= beta;
                for k in i..N {
                    let v = b1[(k, i)];
                    b1[(k, j)] -= w * v;
                }
                for k in 0..=i {
                    let v = b2[(k, i)];
                    b2[(k, j)] -= w * v;
                }
            }
            b1[(i, i)] = alpha;
        }
        // S⁻ = Rᵀ (R the upper triangle of b1), column i negated when Rᵢᵢ < 0.
        let mut s = SMatrix::<T, N, N>::zeros();
        for i in 0..N {
            let sign = if b1[(i, i)] < T::zero() {
                -T::one()
            } else {
                T::one()
            };
            for j in i..N {
                s[(j, i)] = b1[(i, j)] * sign;
            }
        }
        self.s = s;
    }

    /// The measurement update, one decorrelated scalar component $z_i = hx + v$,
    /// $v \sim N(0, r)$ at a time ([`decorrelate`]), in array form (Morf & Kailath 1975):
    /// Givens rotations $\Theta$ with
    /// $\begin{bmatrix}\sqrt r & hS\\\\ 0 & S\end{bmatrix}\Theta =
    /// \begin{bmatrix}\sqrt\alpha & 0\\\\ \bar k & S^+\end{bmatrix}$,
    /// $\alpha = hPh^\mathsf{T} + r$, $K = \bar k/\sqrt\alpha$. Each rotation zeroes one
    /// entry of $f = hS$ against the pivot column $(\sqrt\alpha; \bar k)$, from the last
    /// column of $S$ to the first: the pivot column then has entries only below row $j$ when
    /// it meets column $j$, so $S^+$ stays lower triangular (and its diagonal $\ge 0$).
    /// Returns the NIS, or `None` (the filter unchanged) when an $\alpha_i$ is not positive
    /// ($S$ not positive definite) or $R$ has a negative or non-finite diagonal entry.
    pub fn update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T> {
        let (h, r, z) = decorrelate(h, r, z)?;
        let (mut x, mut s) = (self.x, self.s);
        let mut nis = T::zero();
        for i in 0..M {
            let mut hx = T::zero();
            for k in 0..N {
                hx += h[(i, k)] * x[k];
            }
            let nu = z[i] - hx;
            let mut a = r[i].sqrt();
            let mut kbar = SVector::<T, N>::zeros();
            for j in (0..N).rev() {
                // f_j = (hS)_j = Σ_{k ≥ j} h_k S_kj.
                let mut fj = T::zero();
                for k in j..N {
                    fj += h[(i, k)] * s[(k, j)];
                }
                if fj == T::zero() {
                    continue;
                }
                let rho = (a * a + fj * fj).sqrt();
                let (c, sn) = (a / rho, fj / rho);
                for k in j..N {
                    let (pk, sk) = (kbar[k], s[(k, j)]);
                    kbar[k] = c * pk + sn * sk;
                    s[(k, j)] = c * sk - sn * pk;
                }
                a = rho;
            }
            if !positive(a) {
                return None;
            }
            // K ν = (k̄/√α) ν.
            let w = nu / a;
            x += kbar * w;
            nis += w * w;
        }
        self.x = x;
        self.s = s;
        Some(nis)
    }

    /// $P = S S^\mathsf{T}$ (symmetrized).
    pub fn covariance(&self) -> SMatrix<T, N, N> {
        symmetrized(&(self.s * self.s.transpose()))
    }
}

// --- 5. the factored forms with their proof -----------------------------------------------

/// The lower triangle of $P = U D U^\mathsf{T}$ ($U$ unit upper triangular):
/// $P_{ij} = D_i U_{ji} + \sum_{k > i} U_{ik} D_k U_{jk}$ for $i \ge j$, the terms the
/// triangle leaves.
fn udu_lower<T: RealField + Copy, const N: usize>(
    u: &SMatrix<T, N, N>,
    d: &SVector<T, N>,
) -> SMatrix<T, N, N> {
    let mut p = SMatrix::<T, N, N>::zeros();
    for j in 0..N {
        for i in j..N {
            let mut v = d[i] * u[(j, i)];
            for k in (i + 1)..N {
                v += u[(i, k)] * d[k] * u[(j, k)];
            }
            p[(i, j)] = v;
        }
    }
    p
}

/// `a` with its lower triangle mirrored over the upper.
fn mirrored<T: RealField + Copy, const N: usize>(mut a: SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    for j in 0..N {
        for i in (j + 1)..N {
            a[(j, i)] = a[(i, j)];
        }
    }
    a
}

/// The lower triangle of $P = S S^\mathsf{T}$ ($S$ lower triangular):
/// $P_{ij} = \sum_{k \le j} S_{ik} S_{jk}$ for $i \ge j$.
fn sst_lower<T: RealField + Copy, const N: usize>(s: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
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

/// A factored baseline as [`Proved`] wraps it: its step, and the lower triangle of the
/// covariance it represents, reconstructed from the factor.
pub trait Factored<T, const N: usize>: Copy {
    /// The filter at $(\hat x_0, P_0)$.
    fn start(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self;
    /// The time update.
    fn time_update(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>);
    /// The measurement update: the NIS, or `None` (the filter unchanged).
    fn measurement_update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T>;
    /// The lower triangle of $P$ (the strict upper triangle zero).
    fn lower_covariance(&self) -> SMatrix<T, N, N>;
    /// $\hat x$.
    fn state(&self) -> SVector<T, N>;
}

impl<T: RealField + Copy, const N: usize> Factored<T, N> for UdBaseline<T, N> {
    fn start(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
        Self::new(x, p)
    }
    #[inline]
    fn time_update(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
        self.predict(phi, q);
    }
    #[inline]
    fn measurement_update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T> {
        self.update(h, r, z)
    }
    #[inline]
    fn lower_covariance(&self) -> SMatrix<T, N, N> {
        udu_lower(&self.u, &self.d)
    }
    fn state(&self) -> SVector<T, N> {
        self.x
    }
}

impl<T: RealField + Copy, const N: usize> Factored<T, N> for SqrtBaseline<T, N> {
    fn start(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
        Self::new(x, p)
    }
    #[inline]
    fn time_update(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
        self.predict(phi, q);
    }
    #[inline]
    fn measurement_update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T> {
        self.update(h, r, z)
    }
    #[inline]
    fn lower_covariance(&self) -> SMatrix<T, N, N> {
        sst_lower(&self.s)
    }
    fn state(&self) -> SVector<T, N> {
        self.x
    }
}

/// A factored baseline with the proof the library's factored forms make: after every step
/// the covariance a user reads ([`covariance`](Self::covariance): $P$ reconstructed once
/// from the factor, lower triangle, mirrored) must pass [`pivots_positive`], or the step is
/// refused and the filter left as it was — the like-for-like cost reference of the
/// library's UD and square-root forms, whose `Ok` promises the same.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proved<F>(pub F);

/// [`UdBaseline`] with its proof ("CUP").
pub type ProvedUdBaseline<T, const N: usize> = Proved<UdBaseline<T, N>>;
/// [`SqrtBaseline`] with its proof ("CSP").
pub type ProvedSqrtBaseline<T, const N: usize> = Proved<SqrtBaseline<T, N>>;

impl<F> Proved<F> {
    /// As the wrapped filter's `new`.
    pub fn new<T, const N: usize>(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self
    where
        F: Factored<T, N>,
    {
        Self(F::start(x, p))
    }

    /// The wrapped time update, kept only when the reconstructed $P^-$ passes the proof.
    /// Returns whether it did.
    #[inline]
    pub fn predict<T: RealField + Copy, const N: usize>(
        &mut self,
        phi: &SMatrix<T, N, N>,
        q: &SMatrix<T, N, N>,
    ) -> bool
    where
        F: Factored<T, N>,
    {
        let mut next = self.0;
        next.time_update(phi, q);
        if !pivots_positive(&next.lower_covariance()) {
            return false;
        }
        self.0 = next;
        true
    }

    /// The wrapped measurement update, kept only when the reconstructed $P^+$ passes the
    /// proof.
    #[inline]
    pub fn update<T: RealField + Copy, const N: usize, const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T>
    where
        F: Factored<T, N>,
    {
        let mut next = self.0;
        let nis = next.measurement_update(h, r, z)?;
        if !pivots_positive(&next.lower_covariance()) {
            return None;
        }
        self.0 = next;
        Some(nis)
    }

    /// $\hat x$.
    pub fn state<T, const N: usize>(&self) -> SVector<T, N>
    where
        F: Factored<T, N>,
    {
        self.0.state()
    }

    /// $P$, its lower triangle reconstructed as the proof reconstructed it, mirrored: the
    /// matrix the proof passed.
    pub fn covariance<T: RealField + Copy, const N: usize>(&self) -> SMatrix<T, N, N>
    where
        F: Factored<T, N>,
    {
        mirrored(self.0.lower_covariance())
    }
}
