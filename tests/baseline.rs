//! The benchmark's hand-written baselines (benches/estim/baseline.rs) against a literal
//! transcription of the Kalman equations written here with plain nalgebra expressions
//! (`phi * p * phi.transpose() + q`, `k = p * hᵀ * S⁻¹` by `try_inverse`, the Joseph form
//! as written). Nothing here uses the library's filter: the models come from
//! benches/estim/models.rs, the rest is nalgebra.
//!
//! - Agreement: from the same prior and measurement, each baseline (Joseph, Joseph with its
//!   pivot proof, rank-2m, U-D, square root) and the reference agree after every predict and every update of long
//!   runs, on the benchmark's models and on random models; in f64 to [`TOL`], in f32 (the
//!   baseline in f32 against the reference in f64 on the same f32-rounded prior and model)
//!   to [`TOL_F32`]. The same with a positive semi-definite Q that has zero pivots.
//! - Refusal: a singular S leaves each baseline unchanged.
//! - Conditioning: at $P^-/R = 10^{12}$ the Joseph, U-D and square-root steps keep the
//!   exact $P^+$, the rank-2m step does not.
//!
//! The scale of each comparison is the filter's own: $P_{ij}$ against
//! $\sqrt{P_{ii} P_{jj}}$ (which bounds $|P_{ij}|$ for a covariance), $\hat x_i$ against
//! $|\hat x_i| + \sqrt{P_{ii}}$, the NIS against $\max(1, \mathrm{NIS})$; this keeps the test
//! independent of the units of each state (the INS bias variance is ~1e-8, a position
//! variance ~10).

#[path = "../benches/estim/baseline.rs"]
mod hand;
#[path = "../benches/estim/models.rs"]
mod models;

use hand::{
    Baseline, ProvedBaseline, ProvedSqrtBaseline, ProvedUdBaseline, Rank2mBaseline, SqrtBaseline,
    UdBaseline,
};
use models::Model;
use nalgebra::{Matrix1, Matrix2, RealField, SMatrix, SVector, Vector1, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Largest scaled difference allowed in f64.
const TOL: f64 = 1e-10;
/// Largest scaled difference allowed for an f32 baseline (f32's ε is 1.2e-7).
const TOL_F32: f64 = 1e-3;
/// Predict+update cycles of each f64 run.
const STEPS: usize = 3000;
/// Predict+update cycles of each f32 run.
const STEPS_F32: usize = 3000;

// --- the scalars and the filters under test --------------------------------------------

/// A scalar of the baselines, with its exact way into f64 and its rounding from it.
trait Scalar: RealField + Copy {
    fn narrow(v: f64) -> Self;
    fn widen(self) -> f64;
}

impl Scalar for f64 {
    fn narrow(v: f64) -> Self {
        v
    }
    fn widen(self) -> f64 {
        self
    }
}

impl Scalar for f32 {
    fn narrow(v: f64) -> Self {
        v as f32
    }
    fn widen(self) -> f64 {
        f64::from(self)
    }
}

fn round<T: Scalar, const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> SMatrix<T, R, C> {
    a.map(T::narrow)
}

fn widen<T: Scalar, const R: usize, const C: usize>(a: &SMatrix<T, R, C>) -> SMatrix<f64, R, C> {
    a.map(T::widen)
}

/// The shape the four baselines share.
trait Filter<T: Scalar, const N: usize> {
    const NAME: &'static str;
    fn start(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self;
    fn predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>);
    fn update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T>;
    fn state(&self) -> SVector<T, N>;
    fn covariance(&self) -> SMatrix<T, N, N>;
}

macro_rules! filter {
    ($ty:ident, $name:literal $(, $wrapped:tt)?) => {
        impl<T: Scalar, const N: usize> Filter<T, N> for $ty<T, N> {
            const NAME: &'static str = $name;
            fn start(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
                $ty::new(x, p)
            }
            fn predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
                // ProvedBaseline's says whether P⁻ passed its proof: asserted where it runs.
                $ty::predict(self, phi, q);
            }
            fn update<const M: usize>(
                &mut self,
                h: &SMatrix<T, M, N>,
                r: &SMatrix<T, M, M>,
                z: &SVector<T, M>,
            ) -> Option<T> {
                $ty::update(self, h, r, z)
            }
            fn state(&self) -> SVector<T, N> {
                self$(.$wrapped)?.x
            }
            fn covariance(&self) -> SMatrix<T, N, N> {
                $ty::covariance(self)
            }
        }
    };
}

filter!(Baseline, "joseph");
filter!(ProvedBaseline, "joseph-proof");
filter!(Rank2mBaseline, "rank-2m");
filter!(UdBaseline, "ud");
filter!(SqrtBaseline, "sqrt");

// The factored baselines with their proof wrap the plain ones: the state is `.0.x`.
filter!(ProvedUdBaseline, "ud-proof", 0);
filter!(ProvedSqrtBaseline, "sqrt-proof", 0);

// --- the literal reference -------------------------------------------------------------

/// $\Phi\hat x$, $\Phi P \Phi^\mathsf{T} + Q$.
fn reference_predict<const N: usize>(
    x: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
    phi: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    (phi * x, phi * p * phi.transpose() + q)
}

/// $S = HPH^\mathsf{T} + R$, $K = PH^\mathsf{T}S^{-1}$, $\hat x + K\nu$,
/// $(I - KH)P(I - KH)^\mathsf{T} + KRK^\mathsf{T}$ and $\nu^\mathsf{T}S^{-1}\nu$.
fn reference_update<const N: usize, const M: usize>(
    x: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
    h: &SMatrix<f64, M, N>,
    r: &SMatrix<f64, M, M>,
    z: &SVector<f64, M>,
) -> (SVector<f64, N>, SMatrix<f64, N, N>, f64) {
    let s = h * p * h.transpose() + r;
    let s_inv = s.try_inverse().expect("S invertible");
    let k = p * h.transpose() * s_inv;
    let nu = z - h * x;
    let a = SMatrix::<f64, N, N>::identity() - k * h;
    let p_new = a * p * a.transpose() + k * r * k.transpose();
    (x + k * nu, p_new, (nu.transpose() * s_inv * nu)[(0, 0)])
}

/// $(A + A^\mathsf{T})/2$: the reference's trajectory is carried symmetric, as a filter
/// keeps it.
fn symmetric<const N: usize>(a: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (a + a.transpose()) * 0.5
}

/// Largest scaled difference of `(x, p)` from the reference `(xr, pr)`.
fn discrepancy<const N: usize>(
    xr: &SVector<f64, N>,
    pr: &SMatrix<f64, N, N>,
    x: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
) -> f64 {
    let mut worst = 0.0_f64;
    for i in 0..N {
        let scale = xr[i].abs() + pr[(i, i)].sqrt();
        worst = worst.max((xr[i] - x[i]).abs() / scale);
        for j in 0..N {
            let scale = (pr[(i, i)] * pr[(j, j)]).sqrt();
            worst = worst.max((pr[(i, j)] - p[(i, j)]).abs() / scale);
        }
    }
    worst
}

/// Runs the reference over `steps` predict+update cycles of `model` (cycling its stream)
/// and, at every predict and every update, the baseline `F` in `T` from the same prior;
/// returns the largest scaled difference seen. The model and each prior are rounded to
/// `T` once, and the reference runs in f64 on exactly those rounded values.
///
/// Each step starts both from the reference's state: the check is that the two compute
/// the same step. (Run apart for thousands of steps, two correct filters drift apart in a
/// nearly unobservable state such as the GNSS/INS heading, which integrates every rounding
/// difference; that is the dynamics, not the step.)
fn agree<T: Scalar, F: Filter<T, N>, const N: usize, const M: usize>(
    model: &Model<f64, N, M>,
    steps: usize,
) -> f64 {
    let (phi, q, h, r) = (
        round::<T, N, N>(&model.phi),
        round::<T, N, N>(&model.q),
        round::<T, M, N>(&model.h),
        round::<T, M, M>(&model.r),
    );
    let (phi_r, q_r, h_r, r_r) = (widen(&phi), widen(&q), widen(&h), widen(&r));
    let (mut x, mut p) = (model.x0, model.p0);
    let mut worst = 0.0_f64;
    for k in 0..steps {
        let (xt, pt) = (round::<T, N, 1>(&x), round::<T, N, N>(&p));
        let mut f = F::start(xt, pt);
        f.predict(&phi, &q);
        let (xn, pn) = reference_predict(&widen(&xt), &widen(&pt), &phi_r, &q_r);
        let cov = f.covariance();
        assert_eq!(
            cov,
            cov.transpose(),
            "{} P⁻ not symmetric at step {k}",
            F::NAME
        );
        worst = worst.max(discrepancy(&xn, &pn, &widen(&f.state()), &widen(&cov)));
        (x, p) = (xn, symmetric(&pn));

        let zr = &model.measurements[k % model.measurements.len()];
        let z = round::<T, M, 1>(zr);
        let (xt, pt) = (round::<T, N, 1>(&x), round::<T, N, N>(&p));
        let mut f = F::start(xt, pt);
        let nis = f
            .update(&h, &r, &z)
            .unwrap_or_else(|| panic!("{} refused the update at step {k}", F::NAME));
        let (xn, pn, nis_r) = reference_update(&widen(&xt), &widen(&pt), &h_r, &r_r, &widen(&z));
        let cov = f.covariance();
        assert_eq!(
            cov,
            cov.transpose(),
            "{} P⁺ not symmetric at step {k}",
            F::NAME
        );
        worst = worst.max(discrepancy(&xn, &pn, &widen(&f.state()), &widen(&cov)));
        worst = worst.max((nis.widen() - nis_r).abs() / nis_r.max(1.0));
        (x, p) = (xn, symmetric(&pn));
    }
    worst
}

/// `agree` of the four baselines on one model, printed, each asserted within `tol`.
fn agree_all<T: Scalar, const N: usize, const M: usize>(
    name: &str,
    model: &Model<f64, N, M>,
    steps: usize,
    tol: f64,
) {
    for (filter, worst) in [
        ("joseph", agree::<T, Baseline<T, N>, N, M>(model, steps)),
        (
            "joseph-proof",
            agree::<T, ProvedBaseline<T, N>, N, M>(model, steps),
        ),
        (
            "rank-2m",
            agree::<T, Rank2mBaseline<T, N>, N, M>(model, steps),
        ),
        ("ud", agree::<T, UdBaseline<T, N>, N, M>(model, steps)),
        ("sqrt", agree::<T, SqrtBaseline<T, N>, N, M>(model, steps)),
        (
            "ud-proof",
            agree::<T, ProvedUdBaseline<T, N>, N, M>(model, steps),
        ),
        (
            "sqrt-proof",
            agree::<T, ProvedSqrtBaseline<T, N>, N, M>(model, steps),
        ),
    ] {
        println!("{name} {filter}: worst scaled difference {worst:.2e}");
        assert!(
            worst <= tol,
            "{name} {filter}: baseline and reference differ by {worst:e} (> {tol:e})"
        );
    }
}

// --- agreement ---------------------------------------------------------------------------

#[test]
fn baselines_agree_with_the_reference_on_the_benchmark_models() {
    agree_all::<f64, 3, 1>("ins (3, 1)", &models::ins(), STEPS, TOL);
    agree_all::<f64, 6, 3>("cv (6, 3)", &models::constant_velocity(), STEPS, TOL);
    agree_all::<f64, 15, 6>("gnss/ins (15, 6)", &models::gnss_ins(), STEPS, TOL);
}

#[test]
fn baselines_agree_with_the_reference_on_random_models() {
    fn run<const N: usize, const M: usize>(seed: u64) {
        let name = format!("random ({N}, {M}) seed {seed}");
        agree_all::<f64, N, M>(&name, &models::random::<N, M>(seed), STEPS, TOL);
    }
    for seed in 0..4_u64 {
        run::<3, 1>(seed);
        run::<6, 3>(seed);
        run::<9, 3>(seed);
        run::<15, 6>(seed);
        run::<24, 8>(seed);
    }
}

#[test]
fn f32_baselines_agree_with_the_reference_on_the_benchmark_models() {
    agree_all::<f32, 3, 1>("f32 ins (3, 1)", &models::ins(), STEPS_F32, TOL_F32);
    agree_all::<f32, 6, 3>(
        "f32 cv (6, 3)",
        &models::constant_velocity(),
        STEPS_F32,
        TOL_F32,
    );
    agree_all::<f32, 15, 6>(
        "f32 gnss/ins (15, 6)",
        &models::gnss_ins(),
        STEPS_F32,
        TOL_F32,
    );
}

/// A seeded positive semi-definite Q of rank `rank` with exact zero rows and columns for
/// the first `quiet` states (states without process noise): $0.01\,GG^\mathsf{T}/k$,
/// symmetrized, $G$ ($n \times k$) uniform in $[-1, 1]$ with its first `quiet` rows zero.
fn semidefinite_q<const N: usize>(seed: u64, rank: usize, quiet: usize) -> SMatrix<f64, N, N> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut g = SMatrix::<f64, N, N>::zeros();
    for j in 0..rank {
        for i in quiet..N {
            g[(i, j)] = rng.random_range(-1.0..1.0);
        }
    }
    symmetric(&(g * g.transpose() * (0.01 / rank as f64)))
}

#[test]
fn baselines_agree_with_the_reference_with_a_semidefinite_q() {
    fn run<const N: usize, const M: usize>(seed: u64, rank: usize, quiet: usize) {
        let mut model = models::random::<N, M>(seed);
        model.q = semidefinite_q::<N>(seed, rank, quiet);
        let name = format!("({N}, {M}) seed {seed}, Q of rank {rank}, {quiet} quiet states");
        agree_all::<f64, N, M>(&name, &model, STEPS, TOL);
    }
    for seed in 0..2_u64 {
        run::<3, 1>(seed, 1, 0);
        run::<6, 3>(seed, 2, 1);
        run::<9, 3>(seed, 3, 2);
        run::<15, 6>(seed, 5, 3);
        run::<24, 8>(seed, 8, 4);
    }
}

#[test]
fn the_factored_baselines_factor_a_semidefinite_matrix() {
    fn run<const N: usize>(seed: u64, rank: usize, quiet: usize) {
        let q = semidefinite_q::<N>(seed, rank, quiet);
        let x = SVector::<f64, N>::zeros();
        for (filter, p) in [
            ("ud", UdBaseline::new(x, q).covariance()),
            ("sqrt", SqrtBaseline::new(x, q).covariance()),
        ] {
            let worst = (0..N)
                .flat_map(|i| (0..N).map(move |j| (i, j)))
                .filter(|&(i, j)| q[(i, i)] > 0.0 && q[(j, j)] > 0.0)
                .map(|(i, j)| (p[(i, j)] - q[(i, j)]).abs() / (q[(i, i)] * q[(j, j)]).sqrt())
                .fold(0.0_f64, f64::max);
            println!("{filter} n {N} rank {rank} quiet {quiet}: worst scaled {worst:.2e}");
            assert!(worst <= 1e-12, "{filter}: UDUᵀ or SSᵀ off Q by {worst:e}");
            for i in 0..quiet {
                for j in 0..N {
                    assert_eq!(p[(i, j)], 0.0, "{filter}: a quiet state got variance");
                }
            }
        }
    }
    for seed in 0..8_u64 {
        run::<3>(seed, 1, 0);
        run::<6>(seed, 2, 1);
        run::<9>(seed, 3, 2);
        run::<15>(seed, 5, 3);
        run::<24>(seed, 8, 4);
    }
}

// --- refusal -----------------------------------------------------------------------------

/// `F` refuses `(h, r, z)` at `(x, p)` and keeps its state and covariance.
fn refuses<F: Filter<f64, N>, const N: usize, const M: usize>(
    x: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
    h: &SMatrix<f64, M, N>,
    r: &SMatrix<f64, M, M>,
    z: &SVector<f64, M>,
) {
    let mut f = F::start(x, p);
    let (x0, p0) = (f.state(), f.covariance());
    assert!(
        f.update(h, r, z).is_none(),
        "{} accepted a singular S",
        F::NAME
    );
    assert_eq!(
        f.state(),
        x0,
        "{}: state changed by a refused update",
        F::NAME
    );
    assert_eq!(
        f.covariance(),
        p0,
        "{}: covariance changed by a refused update",
        F::NAME
    );
}

fn all_refuse<const N: usize, const M: usize>(
    x: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
    h: SMatrix<f64, M, N>,
    r: SMatrix<f64, M, M>,
    z: SVector<f64, M>,
) {
    refuses::<Baseline<f64, N>, N, M>(x, p, &h, &r, &z);
    refuses::<ProvedBaseline<f64, N>, N, M>(x, p, &h, &r, &z);
    refuses::<Rank2mBaseline<f64, N>, N, M>(x, p, &h, &r, &z);
    refuses::<UdBaseline<f64, N>, N, M>(x, p, &h, &r, &z);
    refuses::<SqrtBaseline<f64, N>, N, M>(x, p, &h, &r, &z);
    refuses::<ProvedUdBaseline<f64, N>, N, M>(x, p, &h, &r, &z);
    refuses::<ProvedSqrtBaseline<f64, N>, N, M>(x, p, &h, &r, &z);
}

#[test]
fn baselines_refuse_a_singular_innovation_covariance() {
    let x = Vector2::new(1.0, 2.0);
    // S = H P Hᵀ + R = 0: P = 0 on the measured state and R = 0.
    all_refuse(
        x,
        Matrix2::new(0.0, 0.0, 0.0, 1.0),
        SMatrix::<f64, 1, 2>::new(1.0, 0.0),
        Matrix1::new(0.0),
        Vector1::new(3.0),
    );
    // The same state measured twice without noise: S = [[1, 1], [1, 1]], its second pivot
    // zero. The sequential forms process the first component and must roll it back.
    all_refuse(
        x,
        Matrix2::identity(),
        SMatrix::<f64, 2, 2>::new(1.0, 0.0, 1.0, 0.0),
        Matrix2::zeros(),
        Vector2::new(3.0, 4.0),
    );
}

// --- conditioning --------------------------------------------------------------------------

/// The exact $P^+$ of a fix of state `i` of a 2-state `p` ($h = e_i$) with variance `r`:
/// $P^+ = P - P h^\mathsf{T} h P/(h P h^\mathsf{T} + r)$, in closed form, without
/// cancellation in the measured entries: $P^+_{ii} = P_{ii}\, r/(P_{ii} + r)$,
/// $P^+_{io} = P_{io}\, r/(P_{ii} + r)$, $P^+_{oo} = P_{oo} - P_{io}^2/(P_{ii} + r)$ ($o$ the
/// other state; a mild cancellation, 1e12 − 8.1e11 below). Each entry is within a few ulp.
fn exact_fix(p: &Matrix2<f64>, i: usize, r: f64) -> Matrix2<f64> {
    let o = 1 - i;
    let s = p[(i, i)] + r;
    let mut e = Matrix2::zeros();
    e[(i, i)] = p[(i, i)] * r / s;
    e[(i, o)] = p[(i, o)] * r / s;
    e[(o, i)] = e[(i, o)];
    e[(o, o)] = p[(o, o)] - p[(i, o)] * p[(i, o)] / s;
    e
}

/// Largest relative difference of the entries of `p` from `exact`, over the diagonal and
/// over the off-diagonal entry.
fn relative_errors(p: &Matrix2<f64>, exact: &Matrix2<f64>) -> (f64, f64) {
    let rel = |i: usize, j: usize| (p[(i, j)] - exact[(i, j)]).abs() / exact[(i, j)].abs();
    (rel(0, 0).max(rel(1, 1)), rel(0, 1).max(rel(1, 0)))
}

/// Largest scaled difference $|P_{ij} - E_{ij}|/\sqrt{E_{ii} E_{jj}}$.
fn scaled_error(p: &Matrix2<f64>, exact: &Matrix2<f64>) -> f64 {
    let mut worst = 0.0_f64;
    for i in 0..2 {
        for j in 0..2 {
            let scale = (exact[(i, i)] * exact[(j, j)]).sqrt();
            worst = worst.max((p[(i, j)] - exact[(i, j)]).abs() / scale);
        }
    }
    worst
}

/// `F`'s $P^+$ after the fix of state `i` from `p` with variance `r`.
fn fixed<F: Filter<f64, 2>>(p: &Matrix2<f64>, i: usize, r: f64) -> Matrix2<f64> {
    let mut h = SMatrix::<f64, 1, 2>::zeros();
    h[i] = 1.0;
    let mut f = F::start(Vector2::zeros(), *p);
    f.update(&h, &Matrix1::new(r), &Vector1::new(0.5))
        .unwrap_or_else(|| panic!("{} refused the fix", F::NAME));
    f.covariance()
}

/// At $P^-/R \approx 10^{12}$ (P⁻ = 1e12·[[1, 0.9], [0.9, 1]], R = 1 and R = 0.7), a fix
/// of one state.
///
/// - The Joseph step keeps every entry of the exact P⁺ to 1e-9 relative (it is at
///   rounding level).
/// - The U-D and square-root steps keep the variances to 1e-9 relative and the whole P⁺ to
///   1e-9 scaled ($\sqrt{P^+_{ii} P^+_{jj}}$). The off-diagonal $P^+_{01} \approx 0.9$ (a
///   correlation of 2e-6) they keep entry-wise only when the fix is of the factor's first
///   pivot — state 0 for the square root ($hS$ has one nonzero), state 1 for U-D
///   ($U^\mathsf{T}h^\mathsf{T}$ has one nonzero). Otherwise the update of the factor's
///   off-diagonal (Bierman's $U^+_{01} = U_{01} + \lambda_1 b_0$, the rotation of the second
///   column of $S$) is a difference of numbers $10^{12}$ times larger than its result, and
///   $P^+_{01}$ comes out ~1e-5 relative off, ~1e-11 scaled: the textbook algorithms are
///   backward stable in $f = U^\mathsf{T}h^\mathsf{T}$ (or $hS$), and $P^+_{01}$ is that
///   sensitive to $h$ at this ratio; the Joseph form sees the exact zero in $h$.
/// - The rank-2m step is off by more than 1e-6 relative in some entry in every case. With
///   R = 0.7 it loses the measured variance itself ($P^+_{ii} \approx 0.7$, the sum of
///   terms of 1e12): ~1e-4 relative and scaled. (With R = 1, or any R of a few significant
///   bits, the roundings of that sum happen to cancel and $P^+_{ii}$ is off by only
///   ~1e-12; its $P^+_{01}$ is still off by ~3e-5.)
#[test]
fn at_a_1e12_variance_ratio_only_the_rank_2m_step_loses_p() {
    let p = Matrix2::new(1e12, 0.9e12, 0.9e12, 1e12);
    // The closed form against P⁺₁₁ computed another way for the fix of state 0 with
    // R = 1: (P₁₁ s − P₀₁²)/s = 1e12 (1.9e11 + 1)/(1e12 + 1).
    let e = exact_fix(&p, 0, 1.0);
    let other: f64 = 1e12 * (1.9e11 + 1.0) / (1e12 + 1.0);
    assert!((e[(1, 1)] - other).abs() <= 4.0 * f64::EPSILON * other);

    for r in [1.0, 0.7] {
        for i in 0..2 {
            let exact = exact_fix(&p, i, r);
            println!("R = {r}, fix of state {i}: exact P⁺ = {exact:?}");
            let report = |name: &str, pf: &Matrix2<f64>| {
                let (diag, off) = relative_errors(pf, &exact);
                let scaled = scaled_error(pf, &exact);
                println!(
                    "  {name}: relative error diagonal {diag:.2e} off-diagonal {off:.2e}, \
                     scaled {scaled:.2e}"
                );
                (diag, off, scaled)
            };
            let case = format!("R = {r}, fix of {i}");

            let (diag, off, _) = report("joseph", &fixed::<Baseline<f64, 2>>(&p, i, r));
            assert!(diag.max(off) <= 1e-9, "joseph, {case}: P⁺ off");

            for (name, first_pivot, pf) in [
                ("ud", 1, fixed::<UdBaseline<f64, 2>>(&p, i, r)),
                ("sqrt", 0, fixed::<SqrtBaseline<f64, 2>>(&p, i, r)),
            ] {
                let (diag, off, scaled) = report(name, &pf);
                assert!(diag <= 1e-9, "{name}, {case}: a variance off by {diag:e}");
                assert!(
                    scaled <= 1e-9,
                    "{name}, {case}: P⁺ off by {scaled:e} scaled"
                );
                if i == first_pivot {
                    assert!(off <= 1e-9, "{name}, {case}: P⁺₀₁ off by {off:e}");
                }
            }

            let (diag, off, scaled) = report("rank-2m", &fixed::<Rank2mBaseline<f64, 2>>(&p, i, r));
            assert!(
                diag.max(off) > 1e-6,
                "rank-2m, {case}: P⁺ kept to {:e}: it was expected to cancel",
                diag.max(off)
            );
            if r == 0.7 {
                assert!(
                    diag > 1e-6 && scaled > 1e-6,
                    "rank-2m, {case}: the measured variance kept to {diag:e}"
                );
            }
        }
    }
}

/// The defect the factored forms' proof guards, in the hand-written steps: the constant
/// velocity model (dt = 0.01 s, white acceleration 10⁻⁶ m²/s³) from $P_0 = 10^{12} I$ with a
/// position fix ($R = 10^{-6}$) every 100 steps. The plain UD and square-root baselines
/// accept steps whose reconstructed covariance fails the pivot test ([`hand::pivots_positive`],
/// whose operations are in the order of the library's test: at this boundary the rounding
/// decides; their factors stay valid, their $P$ does not); the baselines with the proof
/// refuse steps instead, and every covariance they report passes.
#[test]
fn the_proved_factored_baselines_refuse_what_their_reconstruction_fails() {
    fn run<F: Filter<f64, 2>>() -> (usize, usize, usize) {
        let dt: f64 = 0.01;
        let phi = Matrix2::new(1.0, dt, 0.0, 1.0);
        let q = Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt) * 1e-6;
        let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
        let r = SMatrix::<f64, 1, 1>::new(1e-6);
        let mut f = F::start(SVector::zeros(), Matrix2::identity() * 1e12);
        let (mut accepted, mut failing, mut refused) = (0, 0, 0);
        for k in 0..=2000usize {
            if k > 0 {
                let before = (f.state(), f.covariance());
                f.predict(&phi, &q);
                if (f.state(), f.covariance()) == before {
                    refused += 1;
                } else {
                    accepted += 1;
                    failing += usize::from(!hand::pivots_positive(&f.covariance()));
                }
            }
            if k % 100 == 0 {
                let z = SVector::<f64, 1>::new(0.3 * k as f64 * dt + 2.0);
                if f.update(&h, &r, &z).is_some() {
                    accepted += 1;
                    failing += usize::from(!hand::pivots_positive(&f.covariance()));
                } else {
                    refused += 1;
                }
            }
        }
        (accepted, failing, refused)
    }
    for (name, plain, proved) in [
        (
            "ud",
            run::<UdBaseline<f64, 2>>(),
            run::<ProvedUdBaseline<f64, 2>>(),
        ),
        (
            "sqrt",
            run::<SqrtBaseline<f64, 2>>(),
            run::<ProvedSqrtBaseline<f64, 2>>(),
        ),
    ] {
        println!("{name}: plain (accepted, failing, refused) {plain:?}, with the proof {proved:?}");
        assert!(
            plain.1 > 0,
            "{name}: the plain baseline reported no failing P (the scenario lost its point)"
        );
        assert_eq!(
            proved.1, 0,
            "{name}: the proved baseline reported a P that fails the test"
        );
        assert!(proved.2 > 0, "{name}: the proved baseline refused nothing");
    }
}
