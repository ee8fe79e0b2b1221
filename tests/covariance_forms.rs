//! The three covariance forms of guide/kalman_filter.md#three-covariance-forms (Joseph as written,
//! UD, square root): accuracy against a 50-digit reference at prior-to-noise ratios up to 1e16, the
//! f32 INS scenario, property tests at extreme conditioning against the literal filter of
//! `estim::reference`, and the refusals of every input a step is handed.
//!
//! The measure of a covariance error used throughout: entry $(i, j)$ of an estimate
//! $\hat P$ against the reference $P$ is $|\hat P_{ij} - P_{ij}| / |P_{ij}|$, except where the
//! entry is small by cancellation, $|P_{ij}| < 10^{-3} \sqrt{P_{ii} P_{jj}}$: there it is
//! correlation-scaled, $|\hat P_{ij} - P_{ij}| / \sqrt{P_{ii} P_{jj}}$. The *whitened* error
//! $\max |L^{-1} (\hat P - P) L^{-\mathsf{T}}|$, $P = L L^\mathsf{T}$, measures the error along
//! the small eigendirections of $P$ too, which the entrywise one cannot see when $H$ is dense.

use crate::common::{cast, exactly_symmetric, positive_definite};
use crate::covariance_reference_data::{Case, cases};
use estim::nalgebra::{DMatrix, SMatrix, SVector};
use estim::prelude::*;
use estim::{CovarianceFactor, Quantity};

/// The entrywise error of `got` against the reference `want` (module docs).
pub fn entrywise_error(got: &DMatrix<f64>, want: &DMatrix<f64>) -> f64 {
    let n = want.nrows();
    let mut worst = 0.0_f64;
    for i in 0..n {
        for j in 0..n {
            let scale = (want[(i, i)] * want[(j, j)]).sqrt();
            let d = (got[(i, j)] - want[(i, j)]).abs();
            let e = if want[(i, j)].abs() >= 1e-3 * scale {
                d / want[(i, j)].abs()
            } else {
                d / scale
            };
            worst = worst.max(e);
        }
    }
    worst
}

/// The whitened error of `got` against `want` (module docs); ∞ for a non-finite `got`, NaN
/// where the reference rounded to f64 has no Cholesky factor (cond(P⁺) > 1/ε).
pub fn whitened_error(got: &DMatrix<f64>, want: &DMatrix<f64>) -> f64 {
    if got.iter().any(|v| !v.is_finite()) {
        return f64::INFINITY;
    }
    let Some(chol) = want.clone().cholesky() else {
        return f64::NAN;
    };
    let l = chol.l();
    let d = got - want;
    let y = l.solve_lower_triangular(&d).expect("L invertible");
    let w = l
        .solve_lower_triangular(&y.transpose())
        .expect("L invertible");
    w.amax()
}

fn to_static<const R: usize, const C: usize>(a: &DMatrix<f64>) -> SMatrix<f64, R, C> {
    SMatrix::<f64, R, C>::from_fn(|i, j| a[(i, j)])
}

fn to_dynamic<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_fn(R, C, |i, j| a[(i, j)])
}

/// One form's result on a case: the posterior covariance, or the refusal.
#[derive(Debug)]
pub struct Outcome {
    pub form: FormKind,
    pub result: Result<DMatrix<f64>, estim::Error>,
}

/// A case's filter at its prior in `form`, its sensor and its measurement.
fn setup<F: CovarianceForm, const N: usize, const M: usize>(
    form: F,
    case: &Case,
) -> (
    KalmanFilter<f64, N, F>,
    LinearMeasurement<f64, N, M>,
    SVector<f64, M>,
) {
    let x = SVector::<f64, N>::from_fn(|i, _| case.x[i]);
    let p = to_static::<N, N>(&case.p);
    let z = SVector::<f64, M>::from_fn(|i, _| case.z[i]);
    let r = to_static::<M, M>(&case.r);
    let sensor = match &case.selector {
        Some(states) => {
            LinearMeasurement::selecting(core::array::from_fn(|j| states[j]), r).unwrap()
        }
        None => LinearMeasurement::new(to_static::<M, N>(&case.h), r).unwrap(),
    };
    let prior = Estimate::new(x, p).unwrap();
    (KalmanFilter::with_form(form, prior).unwrap(), sensor, z)
}

fn run_form<F: CovarianceForm, const N: usize, const M: usize>(form: F, case: &Case) -> Outcome {
    let (mut kf, sensor, z) = setup::<F, N, M>(form, case);
    let before = kf;
    let result = kf.update(&sensor, &z).map(|_| {
        let p = kf.covariance();
        assert!(
            exactly_symmetric(&p),
            "{}: P⁺ not exactly symmetric",
            case.name
        );
        to_dynamic(&p)
    });
    if result.is_err() {
        assert_eq!(
            kf, before,
            "{}: a refused update changed the filter",
            case.name
        );
    }
    Outcome {
        form: F::KIND,
        result,
    }
}

fn run_case<const N: usize, const M: usize>(case: &Case) -> (Option<DMatrix<f64>>, [Outcome; 3]) {
    let textbook = estim::reference::update(
        &SVector::<f64, N>::from_fn(|i, _| case.x[i]),
        &to_static::<N, N>(&case.p),
        &SVector::<f64, M>::from_fn(|i, _| case.z[i]),
        &to_static::<M, N>(&case.h),
        &to_static::<M, M>(&case.r),
    )
    .map(|(_, p, _)| to_dynamic(&p));
    (
        textbook,
        [
            run_form::<_, N, M>(Joseph, case),
            run_form::<_, N, M>(Ud, case),
            run_form::<_, N, M>(SquareRoot, case),
        ],
    )
}

/// Every form on every case of the 50-digit reference
/// (guide/kalman_filter.md#three-covariance-forms).
///
/// - A selector $H$: every form returns `Ok` with $P^+$ within 1e-9 entrywise.
/// - A dense $H$: no double-precision result reaches 1e-9 at high ratios, so the bar is the
///   textbook Joseph form evaluated in plain f64 (`estim::reference::update`): each form's
///   entrywise error within 50× of the textbook's (or of ε where the textbook's is smaller).
///   The Joseph form may refuse only where the textbook's own $P^+$ is not positive definite
///   in f64 (no symmetric f64 matrix that close to the answer is a covariance); a factored
///   form only at a ratio of 1e12 or more, where its factor is valid but the covariance it
///   would report is not (`Estimate::new` refuses it; issue 25): `gnss15/dense/1e16` in UD.
///
/// The table it prints (`-- --nocapture`) is the accuracy table of the closing note.
#[test]
fn every_form_matches_the_50_digit_reference() {
    let eps = f64::EPSILON;
    println!(
        "{:<22} {:>10} {:>10} {:>10} {:>10} | whitened: {:>9} {:>9} {:>9} {:>9}",
        "case", "textbook", "joseph", "ud", "sqrt", "textbook", "joseph", "ud", "sqrt"
    );
    let all = cases();
    assert_eq!(all.len(), 30);
    let mut failures = Vec::new();
    for case in &all {
        let (textbook, outcomes) = match (case.n, case.m) {
            (2, 1) => run_case::<2, 1>(case),
            (3, 1) => run_case::<3, 1>(case),
            (3, 2) => run_case::<3, 2>(case),
            (15, 6) => run_case::<15, 6>(case),
            other => panic!("no dimension dispatch for {other:?}"),
        };
        let textbook_pd = textbook
            .as_ref()
            .is_some_and(|p| p.clone().cholesky().is_some());
        let textbook_err = textbook
            .as_ref()
            .map_or(f64::INFINITY, |p| entrywise_error(p, &case.p_post));
        let textbook_wh = textbook
            .as_ref()
            .map_or(f64::INFINITY, |p| whitened_error(p, &case.p_post));
        let mut line = format!("{:<22} {:>10.1e}", case.name, textbook_err);
        let mut wline = format!("{textbook_wh:>9.1e}");
        for o in &outcomes {
            match &o.result {
                Ok(p) => {
                    let e = entrywise_error(p, &case.p_post);
                    line += &format!(" {e:>10.1e}");
                    wline += &format!(" {:>9.1e}", whitened_error(p, &case.p_post));
                    if case.selector.is_some() {
                        if e > 1e-9 {
                            failures.push(format!(
                                "{} {}: entrywise error {e:e} > 1e-9",
                                case.name, o.form
                            ));
                        }
                    } else if e > 50.0 * textbook_err.max(eps) {
                        failures.push(format!(
                            "{} {}: entrywise error {e:e} > 50 × textbook {textbook_err:e}",
                            case.name, o.form
                        ));
                    }
                }
                Err(err) => {
                    line += &format!(" {:>10}", "refused");
                    wline += &format!(" {:>9}", "—");
                    // The Joseph form refuses only what is no covariance in f64; a factored
                    // form may also refuse a dense-H update whose factor is valid but whose
                    // reconstruction (what its user would read) fails `Estimate::new`'s test.
                    assert!(
                        case.selector.is_none()
                            && (!textbook_pd || (o.form != FormKind::Joseph && case.ratio >= 1e12)),
                        "{} {}: refused ({err}) although the textbook P⁺ is positive definite",
                        case.name,
                        o.form
                    );
                    assert!(
                        matches!(
                            err,
                            estim::Error::NotPositiveDefinite {
                                quantity: Quantity::Covariance,
                                ..
                            }
                        ),
                        "{} {}: refused for the wrong reason: {err}",
                        case.name,
                        o.form
                    );
                }
            }
        }
        println!("{line} | {wline}");
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The innovation each form reports with its update, on every case of the 50-digit
/// reference: $S$ against $H P^- H^\mathsf{T} + R$ evaluated here in plain f64 (nalgebra's
/// dynamic product; the inputs are exact doubles, so its error is a few ε of
/// $|H||P^-||H|^\mathsf{T} + |R|$), and the NIS against the 50-digit one. The factored forms
/// form $S = W D W^\mathsf{T} + R$ from the prior factor, $W = H L$ (rows of $L$ for a
/// selector), the Joseph form $H P^- H^\mathsf{T} + R$; the measure is the correlation-scaled
/// entrywise error of the module docs, bar 1e-12 (the largest seen is printed: 4.5e-14, the
/// f64 evaluation's own rounding on the dense 15-state case), and the NIS within
/// $10^{-12} + 16\\,(\mathrm{cond}(S) + \kappa_\nu)\\,\varepsilon$ relative, $\kappa_\nu =
/// \max(|z| + |H||x|)/\lVert\nu\rVert$ the cancellation in the residual (a quadratic form
/// in $S^{-1}$ of $\nu$ is known to that at best: 2.5e-8 at `ins3/dense/1e16`, in every
/// form).
#[test]
fn every_form_reports_the_innovation_covariance_of_its_prior() {
    fn run<F: CovarianceForm, const N: usize, const M: usize>(
        form: F,
        case: &Case,
    ) -> Option<(DMatrix<f64>, f64)> {
        let (mut kf, sensor, z) = setup::<F, N, M>(form, case);
        let innovation = kf.update(&sensor, &z).ok()?;
        assert!(
            exactly_symmetric(&innovation.covariance),
            "{} {}: S not exactly symmetric",
            case.name,
            F::KIND
        );
        Some((to_dynamic(&innovation.covariance), innovation.nis))
    }
    fn forms<const N: usize, const M: usize>(case: &Case) -> [Option<(DMatrix<f64>, f64)>; 3] {
        [
            run::<_, N, M>(Joseph, case),
            run::<_, N, M>(Ud, case),
            run::<_, N, M>(SquareRoot, case),
        ]
    }
    let mut worst = [0.0_f64; 3];
    let mut compared = 0;
    for case in &cases() {
        let outcomes = match (case.n, case.m) {
            (2, 1) => forms::<2, 1>(case),
            (3, 1) => forms::<3, 1>(case),
            (3, 2) => forms::<3, 2>(case),
            (15, 6) => forms::<15, 6>(case),
            other => panic!("no dimension dispatch for {other:?}"),
        };
        let s = &case.h * &case.p * case.h.transpose() + &case.r;
        for (k, outcome) in outcomes.iter().enumerate() {
            // A refusal is the business of every_form_matches_the_50_digit_reference.
            let Some((got, nis)) = outcome else { continue };
            let e = entrywise_error(got, &s);
            assert!(e <= 1e-12, "{} form {k}: S off by {e:e}", case.name);
            let nis_error = (nis - case.nis).abs() / case.nis.abs().max(f64::MIN_POSITIVE);
            // A quadratic form in S⁻¹ of the residual ν = z − Hx: its relative error is
            // bounded by ε times cond(S) and the cancellation in ν, (|z| + |H||x|)/‖ν‖ (times
            // a small constant), whichever way S⁻¹ν is formed.
            let eigen = s.clone().symmetric_eigen().eigenvalues;
            let cond = eigen.max() / eigen.min();
            let nu = &case.z - &case.h * &case.x;
            let size = case.z.abs() + case.h.abs() * case.x.abs();
            let cancellation = size.max() / nu.norm();
            let bar = 1e-12 + 16.0 * (cond + cancellation) * f64::EPSILON;
            assert!(
                nis_error <= bar,
                "{} form {k}: NIS off by {nis_error:e} > {bar:e}",
                case.name
            );
            worst[k] = worst[k].max(e);
            compared += 1;
        }
    }
    println!(
        "largest S error: Joseph {:.1e}, UD {:.1e}, sqrt {:.1e}",
        worst[0], worst[1], worst[2]
    );
    assert!(compared >= 85, "only {compared} of 90 outcomes compared");
}

/// `P⁻/R = 1e12` and `1e16`, the 2-state position/velocity prior of the report that opened
/// guide/kalman_filter.md#three-covariance-forms: every form's $P^+$ is within 1e-9 of the closed
/// form $P^+\_{00} = P_{00} r/(P_{00} + r)$, $P^+\_{01} = P_{01} r / (P_{00} + r)$,
/// $P^+\_{11} = P_{11} - P_{01}^2/(P_{00} + r)$ (no cancellation in any of the three). The
/// fast rank-2m update that the library used before returned `P⁺ = [[0, 0], [0, 1.9e15]]` at
/// 1e16.
#[test]
fn a_position_fix_at_extreme_ratios_is_exact_in_every_form() {
    for ratio in [1e12, 1e16] {
        let p = SMatrix::<f64, 2, 2>::new(1.0, 0.9, 0.9, 1.0) * ratio;
        let r = 1.0;
        let d = p[(0, 0)] + r;
        let want = SMatrix::<f64, 2, 2>::new(
            p[(0, 0)] * r / d,
            p[(0, 1)] * r / d,
            p[(0, 1)] * r / d,
            p[(1, 1)] - p[(0, 1)] * p[(0, 1)] / d,
        );
        let fix = LinearMeasurement::new(
            SMatrix::<f64, 1, 2>::new(1.0, 0.0),
            SMatrix::<f64, 1, 1>::new(r),
        )
        .unwrap();
        let prior = Estimate::new(SVector::<f64, 2>::zeros(), p).unwrap();
        let mut forms: Vec<(FormKind, SMatrix<f64, 2, 2>)> = Vec::new();
        let mut joseph = KalmanFilter::new(prior).unwrap();
        joseph.update(&fix, &SVector::<f64, 1>::new(0.5)).unwrap();
        forms.push((FormKind::Joseph, joseph.covariance()));
        let mut ud = KalmanFilter::with_form(Ud, prior).unwrap();
        ud.update(&fix, &SVector::<f64, 1>::new(0.5)).unwrap();
        forms.push((FormKind::Ud, ud.covariance()));
        let mut sqrt = KalmanFilter::with_form(SquareRoot, prior).unwrap();
        sqrt.update(&fix, &SVector::<f64, 1>::new(0.5)).unwrap();
        forms.push((FormKind::SquareRoot, sqrt.covariance()));
        for (form, got) in forms {
            let e = entrywise_error(&to_dynamic(&got), &to_dynamic(&want));
            assert!(e <= 1e-9, "ratio {ratio:e} {form}: error {e:e}, P⁺ = {got}");
            assert!(positive_definite(&got) || form != FormKind::Joseph);
        }
    }
}

/// The same filter in f32 and in f64 on the guide/aiding.md#the-error-model INS error model with
/// `P₀ = 1e12·I`, `R = 1e-6`, a fix every 100 samples, 10⁴ samples
/// (guide/kalman_filter.md#three-covariance-forms).
pub mod f32_scenario {
    use super::*;
    use estim::nav::{AccelerometerSpec, error_model};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    pub const SAMPLES: usize = 10_000;
    pub const FIX_EVERY: usize = 100;

    /// The model: Φ and Q_d by Van Loan at 100 Hz, H = [1 0 0], R = 1e-6; and a seeded
    /// measurement stream (a position random walk of 1 m per fix seen with σ = 1e-3 m).
    pub fn model() -> (SMatrix<f64, 3, 3>, SMatrix<f64, 3, 3>, Vec<Option<f64>>) {
        let spec = AccelerometerSpec::design_example();
        let (system, noise) = error_model(&spec).unwrap().into_parts();
        // No input (`U = ()`), named: `NU = 0` also admits `U = SVector<T, 0>`.
        let d: Discretized<f64, 3, _, _, _, ()> =
            Discretized::new(system, noise, Method::VanLoan, 0.01).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0x05ee_df32);
        let mut pos = 0.0_f64;
        let z = (0..SAMPLES)
            .map(|k| {
                if k % FIX_EVERY == FIX_EVERY - 1 {
                    let w: f64 = StandardNormal.sample(&mut rng);
                    let v: f64 = StandardNormal.sample(&mut rng);
                    pos += w;
                    Some(pos + 1e-3 * v)
                } else {
                    None
                }
            })
            .collect();
        (*d.transition_matrix(), *d.process_noise(), z)
    }

    /// σ_p after every sample, and the number of refused steps; asserts after every `Ok`
    /// step that the covariance is a valid one (its factor for the factored forms, an
    /// LDLᵀ of P for the Joseph form) and after every refusal that nothing changed.
    pub fn run<T: Real, F: CovarianceForm>(form: F) -> (Vec<f64>, usize) {
        let (phi, q, z) = model();
        let process = (
            DiscreteLinearSystem::new(cast::<T, 3, 3>(&phi)).unwrap(),
            DiscreteNoise::new(cast::<T, 3, 3>(&q)).unwrap(),
        );
        let fix = LinearMeasurement::selecting([0], SMatrix::<T, 1, 1>::new(T::lit(1e-6))).unwrap();
        let p0 = SMatrix::<T, 3, 3>::identity() * T::lit(1e12);
        let mut kf =
            KalmanFilter::with_form(form, Estimate::new(SVector::zeros(), p0).unwrap()).unwrap();
        let mut sigma = Vec::with_capacity(SAMPLES);
        let mut refused = 0;
        let valid = |kf: &KalmanFilter<T, 3, F>| {
            let v = kf.factor().variances();
            v.iter().all(|v| *v > T::zero() && v.is_finite())
                && positive_definite(&kf.covariance())
                && Estimate::new(*kf.state(), kf.covariance()).is_ok()
        };
        for zk in &z {
            let before = *kf.factor();
            match kf.predict(&process, T::lit(0.01)) {
                Ok(()) => assert!(valid(&kf), "{}: invalid P after an Ok predict", F::NAME),
                Err(_) => {
                    refused += 1;
                    assert_eq!(*kf.factor(), before);
                }
            }
            if let Some(zk) = zk {
                let before = *kf.factor();
                match kf.update(&fix, &SVector::<T, 1>::new(T::lit(*zk))) {
                    Ok(_) => assert!(valid(&kf), "{}: invalid P after an Ok update", F::NAME),
                    Err(_) => {
                        refused += 1;
                        assert_eq!(*kf.factor(), before);
                    }
                }
            }
            sigma.push(kf.std_devs()[0].to_f64());
        }
        (sigma, refused)
    }

    /// The largest relative difference of two σ_p series.
    pub fn worst(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| ((x - y) / y).abs())
            .fold(0.0, f64::max)
    }
}

/// guide/kalman_filter.md#what-every-form-guarantees: at `P₀/R = 10¹⁸` no form is ever `Ok`
/// with an invalid covariance (every run checks each `Ok` state with `Estimate::new` and each
/// refusal for an unchanged filter). A factored form refuses a step whose factor is valid but
/// whose reconstruction — the covariance its user reads — fails `Estimate::new`'s test, as
/// the Joseph form refuses its own: in f64 every form refuses under 2 % of the 10 000 samples
/// (102–188) and ends at σ_p ≈ √R = 1 mm (within 1 %: the fix dominates); in f32, where
/// no matrix that near P is a covariance, every form accepts the first fix and refuses every
/// predict after it (9 900). Where two runs refused nothing, their σ_p agree within 1e-9
/// (f64 UD and square root) or 1e-3 (f32 against f64).
#[test]
fn f32_ins_with_a_huge_prior_and_a_tiny_noise() {
    use f32_scenario::{run, worst};
    let (ud64, ud64_refused) = run::<f64, _>(Ud);
    let (sqrt64, sqrt64_refused) = run::<f64, _>(SquareRoot);
    let (joseph64, joseph64_refused) = run::<f64, _>(Joseph);
    let (ud32, ud32_refused) = run::<f32, _>(Ud);
    let (sqrt32, sqrt32_refused) = run::<f32, _>(SquareRoot);
    let (joseph32, joseph32_refused) = run::<f32, _>(Joseph);
    let (e_ud, e_sqrt) = (worst(&ud32, &ud64), worst(&sqrt32, &sqrt64));
    println!(
        "f32 INS, 10⁴ samples: refused steps f64/f32: UD {ud64_refused}/{ud32_refused}, sqrt \
         {sqrt64_refused}/{sqrt32_refused}, Joseph {joseph64_refused}/{joseph32_refused}; σ_p \
         f32/f64 worst relative difference: UD {e_ud:.2e}, sqrt {e_sqrt:.2e}, Joseph {:.2e}; \
         final σ_p f64 {:.4e} m",
        worst(&joseph32, &joseph64),
        ud64[ud64.len() - 1]
    );
    for (form, refused) in [
        ("UD", ud64_refused),
        ("sqrt", sqrt64_refused),
        ("Joseph", joseph64_refused),
    ] {
        assert!(
            refused < 200,
            "f64 {form}: {refused} of 10 000 samples refused"
        );
    }
    for (form, refused) in [
        ("UD", ud32_refused),
        ("sqrt", sqrt32_refused),
        ("Joseph", joseph32_refused),
    ] {
        assert_eq!(refused, 9_900, "f32 {form}: refused samples");
    }
    for (form, sigma) in [("UD", &ud64), ("sqrt", &sqrt64), ("Joseph", &joseph64)] {
        let last = sigma[sigma.len() - 1];
        assert!(
            (last / 1e-3 - 1.0).abs() < 1e-2,
            "f64 {form}: final σ_p {last:e}"
        );
    }
    if ud64_refused == 0 && sqrt64_refused == 0 {
        assert!(worst(&sqrt64, &ud64) < 1e-9, "{:e}", worst(&sqrt64, &ud64));
    }
    if ud64_refused == 0 && ud32_refused == 0 {
        assert!(e_ud <= 1e-3, "UD f32 σ_p off by {e_ud:e}");
    }
    if sqrt64_refused == 0 && sqrt32_refused == 0 {
        assert!(e_sqrt <= 1e-3, "square-root f32 σ_p off by {e_sqrt:e}");
    }
    if joseph32_refused == 0 && joseph64_refused == 0 {
        assert!(worst(&joseph32, &joseph64) <= 1e-3);
    }
}

// ---------------------------------------------------------------------------------------
// Refusals: every case of the report that opened guide/kalman_filter.md#three-covariance-forms, for
// every form.

/// A user process model handing out whatever Φ and Q_d it was given.
struct RawProcess<const N: usize> {
    phi: SMatrix<f64, N, N>,
    q: SMatrix<f64, N, N>,
}

impl<const N: usize> ProcessModel<f64, N> for RawProcess<N> {
    fn linearity(&self) -> Linearity {
        Linearity::Linear
    }
    fn propagate(
        &self,
        x: &SVector<f64, N>,
        _u: &(),
        _step: Step<f64>,
    ) -> Result<SVector<f64, N>, estim::Error> {
        Ok(self.phi * x)
    }
    fn process_noise(
        &self,
        _x: &SVector<f64, N>,
        _u: &(),
        _step: Step<f64>,
    ) -> Result<Lent<'_, SMatrix<f64, N, N>>, estim::Error> {
        Ok(Lent::Borrowed(&self.q))
    }
}

impl<const N: usize> ProcessJacobian<f64, N> for RawProcess<N> {
    fn discrete_step(
        &self,
        x: &SVector<f64, N>,
        u: &(),
        step: Step<f64>,
    ) -> Result<DiscreteStep<'_, f64, N>, estim::Error> {
        Ok(DiscreteStep::lent(
            self.propagate(x, u, step)?,
            &self.phi,
            &self.q,
        ))
    }
}

/// A user measurement model of the first state, $h(x) = x_0$, with whatever Jacobian and R it
/// was given (a model whose linearization went wrong).
struct RawSensor<const N: usize, const M: usize> {
    h: SMatrix<f64, M, N>,
    r: SMatrix<f64, M, M>,
}

impl<const N: usize, const M: usize> MeasurementModel<f64, N, M> for RawSensor<N, M> {
    fn measurement(&self, x: &SVector<f64, N>) -> Result<SVector<f64, M>, estim::Error> {
        Ok(SVector::from_element(x[0]))
    }
    fn noise_covariance(&self) -> Lent<'_, SMatrix<f64, M, M>> {
        Lent::Borrowed(&self.r)
    }
}

impl<const N: usize, const M: usize> MeasurementJacobian<f64, N, M> for RawSensor<N, M> {
    fn jacobian(&self, _x: &SVector<f64, N>) -> Result<Lent<'_, SMatrix<f64, M, N>>, estim::Error> {
        Ok(Lent::Borrowed(&self.h))
    }
}

fn prior2() -> Estimate<f64, 2> {
    Estimate::new(
        SVector::<f64, 2>::new(1.0, -2.0),
        SMatrix::<f64, 2, 2>::new(4.0, 0.5, 0.5, 1.0),
    )
    .unwrap()
}

/// The bits of a filter's state and covariance, to prove a refusal changed nothing.
fn bits<F: CovarianceForm, const N: usize>(kf: &KalmanFilter<f64, N, F>) -> Vec<u64> {
    kf.state()
        .iter()
        .chain(kf.covariance().iter())
        .map(|v| v.to_bits())
        .chain([kf.time().to_bits()])
        .collect()
}

/// Asserts that `step` is refused with `expected` in form `F` and changes nothing.
fn refused<F: CovarianceForm, const N: usize>(
    kf: &mut KalmanFilter<f64, N, F>,
    expected: &estim::Error,
    step: impl FnOnce(&mut KalmanFilter<f64, N, F>) -> Result<(), estim::Error>,
) {
    let before = bits(kf);
    let got = step(kf);
    assert_eq!(got.as_ref().err(), Some(expected), "{}: {got:?}", F::NAME);
    assert_eq!(
        bits(kf),
        before,
        "{}: a refused step changed the filter",
        F::NAME
    );
}

macro_rules! each_form {
    (|$kf:ident| $body:block) => {{
        {
            let mut $kf = KalmanFilter::with_form(Joseph, prior2()).unwrap();
            $body
        }
        {
            let mut $kf = KalmanFilter::with_form(Ud, prior2()).unwrap();
            $body
        }
        {
            let mut $kf = KalmanFilter::with_form(SquareRoot, prior2()).unwrap();
            $body
        }
    }};
}

/// A [`LinearMeasurement`] as a model that declares nothing would hand it over: its $h$,
/// its Jacobian and its $R$, without [`MeasurementJacobian::linear`], so that the filter
/// checks $H$ and $R$ and scans $H$ at every update.
struct Undeclared<'a, const N: usize, const M: usize>(&'a LinearMeasurement<f64, N, M>);

impl<const N: usize, const M: usize> MeasurementModel<f64, N, M> for Undeclared<'_, N, M> {
    fn measurement(&self, x: &SVector<f64, N>) -> Result<SVector<f64, M>, estim::Error> {
        self.0.measurement(x)
    }
    fn noise_covariance(&self) -> Lent<'_, SMatrix<f64, M, M>> {
        self.0.noise_covariance()
    }
}

impl<const N: usize, const M: usize> MeasurementJacobian<f64, N, M> for Undeclared<'_, N, M> {
    fn jacobian(&self, x: &SVector<f64, N>) -> Result<Lent<'_, SMatrix<f64, M, N>>, estim::Error> {
        self.0.jacobian(x)
    }
}

/// A measurement that declares itself linear ([`LinearMeasurement`], whose $H$ and $R$ were
/// checked and whose selector was found when it was made) updates every form exactly as
/// the same measurement handed over by a model that declares nothing: the same innovation,
/// state and covariance to the bit over 200 predicts and updates, for a selector $H$ and a
/// dense one with a correlated $R$, through the `&H` a filter may be handed; and the same
/// refusals, naming the same quantity (a non-finite $z$, an $R$ with no decorrelating
/// factor, an $R = 0$ fix repeated until $P^+$ is singular along it), with the filter left
/// as it was.
#[test]
fn a_declared_linear_measurement_updates_as_one_that_declares_nothing() {
    fn check<F: CovarianceForm>(form: F) {
        let phi = SMatrix::<f64, 4, 4>::from_fn(|i, j| match j as i64 - i as i64 {
            0 => 1.0,
            1 => 0.1,
            _ => 0.0,
        });
        let q =
            SMatrix::<f64, 4, 4>::from_fn(|i, j| if i == j { 1e-3 * (i + 1) as f64 } else { 0.0 });
        let process = (
            DiscreteLinearSystem::new(phi).unwrap(),
            DiscreteNoise::new(q).unwrap(),
        );
        let r = SMatrix::<f64, 2, 2>::new(0.5, 0.1, 0.1, 0.8);
        let selector = LinearMeasurement::<f64, 4, 2>::selecting([2, 0], r).unwrap();
        let dense = LinearMeasurement::new(
            SMatrix::<f64, 2, 4>::new(1.0, 0.5, 0.0, -0.25, 0.0, 1.0, 2.0, 0.5),
            r,
        )
        .unwrap();
        assert!(selector.linear().is_some() && dense.linear().is_some());
        assert!(Undeclared(&dense).linear().is_none());
        let p0 = SMatrix::<f64, 4, 4>::from_fn(|i, j| if i == j { 4.0 } else { 0.5 });
        let prior = Estimate::new(SVector::<f64, 4>::zeros(), p0).unwrap();
        for sensor in [&selector, &dense] {
            let mut a = KalmanFilter::with_form(form, prior).unwrap();
            let mut b = a;
            for k in 0..200 {
                a.predict(&process, 0.1).unwrap();
                b.predict(&process, 0.1).unwrap();
                let z = SVector::<f64, 2>::new((k as f64 * 0.37).sin(), (k as f64 * 0.11).cos());
                let declared = a.update(&sensor, &z).unwrap();
                assert_eq!(
                    declared,
                    b.update(&Undeclared(sensor), &z).unwrap(),
                    "{}",
                    F::NAME
                );
                assert_eq!(bits(&a), bits(&b), "{} at {k}", F::NAME);
            }
            let nan = SVector::<f64, 2>::new(f64::NAN, 0.0);
            let declared = a.update(sensor, &nan).unwrap_err();
            refused(&mut b, &declared, |b| {
                b.update(&Undeclared(sensor), &nan).map(|_| ())
            });
            assert_eq!(bits(&a), bits(&b));
        }
        // An R that `LinearMeasurement::new` accepts (positive semi-definite to √ε) but
        // that has no U_R D_R U_Rᵀ factor (a pivot of −2e-10): the factored forms refuse it
        // naming R, by both routes alike (the declared one found that at construction).
        let r_bad = SMatrix::<f64, 2, 2>::new(1.0, 1.0 + 1e-10, 1.0 + 1e-10, 1.0);
        let indefinite = LinearMeasurement::<f64, 4, 2>::selecting([0, 1], r_bad).unwrap();
        let mut a = KalmanFilter::with_form(form, prior).unwrap();
        let mut b = a;
        let z = SVector::<f64, 2>::new(0.5, -0.5);
        let declared = a.update(&indefinite, &z);
        assert_eq!(
            declared,
            b.update(&Undeclared(&indefinite), &z),
            "{}",
            F::NAME
        );
        assert_eq!(bits(&a), bits(&b), "{}", F::NAME);
        if F::KIND != FormKind::Joseph {
            assert!(
                matches!(
                    declared,
                    Err(estim::Error::NotPositiveDefinite {
                        quantity: Quantity::MeasurementNoise,
                        ..
                    })
                ),
                "{}: {declared:?}",
                F::NAME
            );
        }
        // R = 0 on a fix of state 1: the first update makes P⁺ singular along it (or is
        // refused at once); the next is refused, by both routes alike, naming R.
        let exact = LinearMeasurement::<f64, 4, 1>::selecting([1], SMatrix::zeros()).unwrap();
        let mut a = KalmanFilter::with_form(form, prior).unwrap();
        let mut b = a;
        let z = SVector::<f64, 1>::new(0.5);
        let mut refusal = None;
        for _ in 0..2 {
            let declared = a.update(&exact, &z);
            let undeclared = b.update(&Undeclared(&exact), &z);
            assert_eq!(declared, undeclared, "{}", F::NAME);
            assert_eq!(bits(&a), bits(&b), "{}", F::NAME);
            refusal = refusal.or(declared.err());
        }
        assert!(
            matches!(
                refusal,
                Some(estim::Error::NotPositiveDefinite {
                    quantity: Quantity::MeasurementNoise,
                    ..
                })
            ),
            "{}: {refusal:?}",
            F::NAME
        );
    }
    check(Joseph);
    check(Ud);
    check(SquareRoot);
}

/// A model's Q_d of −10·I is refused (it used to be absorbed: P became −9·I), and so is an
/// asymmetric Q_d (only its lower triangle used to be read), and an indefinite one with a
/// non-negative diagonal (the step that would use it names Q_d).
#[test]
fn a_process_noise_that_is_not_a_covariance_is_refused() {
    let phi = SMatrix::<f64, 2, 2>::new(1.0, 0.1, 0.0, 1.0);
    let negative = RawProcess {
        phi,
        q: SMatrix::<f64, 2, 2>::identity() * -10.0,
    };
    let asymmetric = RawProcess {
        phi,
        q: SMatrix::<f64, 2, 2>::new(1.0, 0.5, 0.0, 1.0),
    };
    let indefinite = RawProcess {
        phi,
        q: SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0),
    };
    each_form!(|kf| {
        refused(
            &mut kf,
            &estim::Error::NegativeDiagonal {
                quantity: Quantity::ProcessNoise,
                index: 0,
                value: -10.0,
            },
            |kf| kf.predict(&negative, 0.1),
        );
        refused(
            &mut kf,
            &estim::Error::NotSymmetric {
                quantity: Quantity::ProcessNoise,
                row: 1,
                col: 0,
                difference: 0.5,
            },
            |kf| kf.predict(&asymmetric, 0.1),
        );
        let before = bits(&kf);
        let err = kf.predict(&indefinite, 0.1).unwrap_err();
        assert!(
            matches!(
                err,
                estim::Error::NotPositiveDefinite {
                    quantity: Quantity::ProcessNoise,
                    ..
                }
            ),
            "{}: {err}",
            kf.form()
        );
        assert_eq!(bits(&kf), before);
    });
}

/// `z = 1e308`: the NIS overflows (it used to blame S), in every form; a Jacobian with a NaN
/// is named as such (it used to say "S not positive definite"); an R with a negative
/// variance is named.
#[test]
fn measurement_refusals_name_the_right_quantity() {
    let fix = LinearMeasurement::new(
        SMatrix::<f64, 1, 2>::new(1.0, 0.0),
        SMatrix::<f64, 1, 1>::new(1e-4),
    )
    .unwrap();
    let nan_jacobian = RawSensor::<2, 1> {
        h: SMatrix::<f64, 1, 2>::new(f64::NAN, 0.0),
        r: SMatrix::<f64, 1, 1>::new(1.0),
    };
    let negative_r = RawSensor::<2, 1> {
        h: SMatrix::<f64, 1, 2>::new(1.0, 0.0),
        r: SMatrix::<f64, 1, 1>::new(-1.0),
    };
    each_form!(|kf| {
        refused(
            &mut kf,
            &estim::Error::NonFiniteResult {
                quantity: Quantity::NormalizedInnovation,
            },
            |kf| kf.update(&fix, &SVector::<f64, 1>::new(1e308)).map(|_| ()),
        );
        refused(
            &mut kf,
            &estim::Error::NonFinite {
                quantity: Quantity::MeasurementMatrix,
                row: 0,
                col: 0,
            },
            |kf| {
                kf.update(&nan_jacobian, &SVector::<f64, 1>::new(1.0))
                    .map(|_| ())
            },
        );
        refused(
            &mut kf,
            &estim::Error::NegativeDiagonal {
                quantity: Quantity::MeasurementNoise,
                index: 0,
                value: -1.0,
            },
            |kf| {
                kf.update(&negative_r, &SVector::<f64, 1>::new(1.0))
                    .map(|_| ())
            },
        );
        refused(
            &mut kf,
            &estim::Error::NonFinite {
                quantity: Quantity::Measurement,
                row: 0,
                col: 0,
            },
            |kf| {
                kf.update(&fix, &SVector::<f64, 1>::new(f64::NAN))
                    .map(|_| ())
            },
        );
    });
}

/// Two predicts of `dt = 1e308` would make the filter's time infinite (after which every
/// predict was refused, with no way to set the time): the second is refused naming the
/// time, and `set_time` restarts the clock.
#[test]
fn the_time_cannot_overflow_and_can_be_set() {
    let process = RawProcess {
        phi: SMatrix::<f64, 2, 2>::identity(),
        q: SMatrix::<f64, 2, 2>::identity() * 1e-3,
    };
    each_form!(|kf| {
        kf.predict(&process, 1e308).unwrap();
        refused(
            &mut kf,
            &estim::Error::NonFiniteResult {
                quantity: Quantity::Time,
            },
            |kf| kf.predict(&process, 1e308),
        );
        assert!(kf.set_time(f64::INFINITY).is_err());
        kf.set_time(10.0).unwrap();
        kf.predict(&process, 0.5).unwrap();
        assert_eq!(kf.time(), 10.5);
    });
}

/// `P₀ = 1e300·I`, predict (Φ = [[1, 1], [0, 1]]) then a position fix with R = 1: `Ok` with
/// the right posterior in every form. The rank-2m update returned `P₀₀ = 0` and `P₀₁ = 0`
/// here; the true values are $P_{00} = P^-\_{00} r / (P^-\_{00} + r) ≈ 1$ and
/// $P_{01} = P^-\_{01} r / (P^-\_{00} + r) ≈ 0.5$ ($P^- = 10^{300}[[2, 1], [1, 1]]$).
#[test]
fn a_prior_of_1e300_predicts_and_updates() {
    let process = RawProcess {
        phi: SMatrix::<f64, 2, 2>::new(1.0, 1.0, 0.0, 1.0),
        q: SMatrix::<f64, 2, 2>::zeros(),
    };
    let fix = LinearMeasurement::selecting([0], SMatrix::<f64, 1, 1>::new(1.0)).unwrap();
    let prior = Estimate::new(
        SVector::<f64, 2>::zeros(),
        SMatrix::<f64, 2, 2>::identity() * 1e300,
    )
    .unwrap();
    fn check<F: CovarianceForm>(
        mut kf: KalmanFilter<f64, 2, F>,
        process: &RawProcess<2>,
        fix: &LinearMeasurement<f64, 2, 1>,
    ) {
        kf.predict(process, 1.0).unwrap();
        kf.update(fix, &SVector::<f64, 1>::new(3.0)).unwrap();
        let p = kf.covariance();
        assert!(
            (p[(0, 0)] - 1.0).abs() < 1e-12,
            "{}: P00 = {:e}",
            F::NAME,
            p[(0, 0)]
        );
        assert!(
            (p[(0, 1)] - 0.5).abs() < 1e-12,
            "{}: P01 = {:e}",
            F::NAME,
            p[(0, 1)]
        );
        assert!(
            (p[(1, 1)] / 0.5e300 - 1.0).abs() < 1e-12,
            "{}: P11 = {:e}",
            F::NAME,
            p[(1, 1)]
        );
        assert!((kf.state()[0] - 3.0).abs() < 1e-12);
    }
    check(
        KalmanFilter::with_form(Joseph, prior).unwrap(),
        &process,
        &fix,
    );
    check(KalmanFilter::with_form(Ud, prior).unwrap(), &process, &fix);
    check(
        KalmanFilter::with_form(SquareRoot, prior).unwrap(),
        &process,
        &fix,
    );
}

/// f32 `P = 1e38`: an update is either `Ok` with the right posterior or refused as an
/// overflow — never "S not positive definite" with a positive pivot (the pivot floor used
/// to overflow to ∞). A subnormal P is refused when it is made, naming P (it used to reach
/// the update and be reported as a NaN pivot).
#[test]
fn f32_extremes_are_refused_for_what_they_are() {
    let fix = LinearMeasurement::selecting([0], SMatrix::<f32, 1, 1>::new(1.0)).unwrap();
    let prior = Estimate::new(
        SVector::<f32, 2>::zeros(),
        SMatrix::<f32, 2, 2>::new(1e38, 0.0, 0.0, 1e38),
    )
    .unwrap();
    fn check<F: CovarianceForm>(
        mut kf: KalmanFilter<f32, 2, F>,
        fix: &LinearMeasurement<f32, 2, 1>,
    ) {
        match kf.update(fix, &SVector::<f32, 1>::new(2.0)) {
            Ok(_) => {
                let p = kf.covariance();
                assert!(
                    (p[(0, 0)] - 1.0).abs() < 1e-6,
                    "{}: P00 = {:e}",
                    F::NAME,
                    p[(0, 0)]
                );
                assert_eq!(p[(1, 1)], 1e38);
                assert!((kf.state()[0] - 2.0).abs() < 1e-6);
            }
            Err(e) => assert!(
                matches!(e, estim::Error::NonFiniteResult { .. }),
                "{}: refused as {e}",
                F::NAME
            ),
        }
    }
    check(KalmanFilter::with_form(Joseph, prior).unwrap(), &fix);
    check(KalmanFilter::with_form(Ud, prior).unwrap(), &fix);
    check(KalmanFilter::with_form(SquareRoot, prior).unwrap(), &fix);

    let err = Estimate::new(
        SVector::<f64, 2>::zeros(),
        SMatrix::<f64, 2, 2>::identity() * 1e-310,
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            estim::Error::NotPositiveDefinite {
                quantity: Quantity::Covariance,
                pivot: 0,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("too small"), "{err}");
}

// ---------------------------------------------------------------------------------------
// Properties.

mod properties {
    use super::*;
    use crate::common::{matrix, spd};
    use proptest::prelude::*;

    /// $10^u$ with $u$ uniform in `[lo, hi]`.
    fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
        (lo..hi).prop_map(|u| 10f64.powf(u))
    }

    /// A 4-state, 2-measurement model at extreme conditioning: `P₀` of scale 1e-6…1e12, `R`
    /// 1e-8…1e4, a Φ with one column shrunk by up to 1e-8 (near-singular), a rank-2 (singular)
    /// `Q_d` of scale 1e-8…1e2, a dense `H`, and measurements of any scale.
    #[derive(Debug, Clone)]
    struct Extreme {
        p0: SMatrix<f64, 4, 4>,
        phi: SMatrix<f64, 4, 4>,
        q: SMatrix<f64, 4, 4>,
        h: SMatrix<f64, 2, 4>,
        r: SMatrix<f64, 2, 2>,
        z: Vec<SVector<f64, 2>>,
    }

    fn extreme() -> impl Strategy<Value = Extreme> {
        (
            spd::<4>(1.0, 0.01),
            log_uniform(-6.0, 12.0),
            matrix::<4, 4>(0.3),
            (0usize..4, log_uniform(-8.0, 0.0)),
            matrix::<4, 2>(1.0),
            log_uniform(-8.0, 2.0),
            matrix::<2, 4>(1.0),
            spd::<2>(1.0, 0.01),
            log_uniform(-8.0, 4.0),
            proptest::collection::vec(matrix::<2, 1>(1.0), 12),
            log_uniform(-3.0, 6.0),
        )
            .prop_map(|(p0, ps, a, (col, shrink), g, qs, h, r, rs, z, zs)| {
                let mut phi = SMatrix::<f64, 4, 4>::identity() + a;
                for i in 0..4 {
                    phi[(i, col)] *= shrink;
                }
                Extreme {
                    p0: p0 * ps,
                    phi,
                    q: g * g.transpose() * qs,
                    h,
                    r: r * rs,
                    z: z.into_iter().map(|v| v * zs).collect(),
                }
            })
    }

    /// After every `Ok` step the covariance is a covariance — the factor's pivots positive and
    /// finite, the reconstructed P exactly symmetric with a positive diagonal, and for the
    /// Joseph form P itself positive definite (LDLᵀ) — and after every refused step the
    /// filter is bit for bit as it was. Returns the number of refused steps.
    fn run<T: Real, F: CovarianceForm>(
        form: F,
        s: &Extreme,
    ) -> Result<(usize, Option<estim::Error>), TestCaseError> {
        let process = (
            DiscreteLinearSystem::new(cast::<T, 4, 4>(&s.phi)).unwrap(),
            DiscreteNoise::new(cast::<T, 4, 4>(&s.q)).unwrap(),
        );
        let sensor = LinearMeasurement::new(cast::<T, 2, 4>(&s.h), cast::<T, 2, 2>(&s.r)).unwrap();
        let Ok(prior) = Estimate::new(SVector::zeros(), cast::<T, 4, 4>(&s.p0)) else {
            return Ok((0, None));
        };
        let Ok(mut kf) = KalmanFilter::with_form(form, prior) else {
            return Ok((0, None));
        };
        let mut refused = 0;
        let mut first = None;
        let valid = |kf: &KalmanFilter<T, 4, F>| {
            let p = kf.covariance();
            let v = kf.factor().variances();
            exactly_symmetric(&p)
                && v.iter().all(|v| *v > T::zero() && v.is_finite())
                && (F::KIND != FormKind::Joseph || positive_definite(&p))
        };
        for (k, z) in s.z.iter().enumerate() {
            let before = kf;
            match kf.predict(&process, T::lit(0.1)) {
                Ok(()) => prop_assert!(valid(&kf), "{} step {k}: invalid P⁻", F::NAME),
                Err(e) => {
                    refused += 1;
                    first = first.or(Some(e));
                    prop_assert_eq!(
                        kf,
                        before,
                        "{} step {}: refused predict changed P",
                        F::NAME,
                        k
                    );
                }
            }
            let before = kf;
            let nan = SVector::<T, 2>::new(T::lit(f64::NAN), T::zero());
            prop_assert!(kf.update(&sensor, &nan).is_err());
            prop_assert_eq!(kf, before);
            match kf.update(&sensor, &cast::<T, 2, 1>(z)) {
                Ok(innovation) => {
                    prop_assert!(valid(&kf), "{} step {k}: invalid P⁺", F::NAME);
                    prop_assert!(innovation.nis >= T::zero());
                }
                Err(e) => {
                    refused += 1;
                    first = first.or(Some(e));
                    prop_assert_eq!(
                        kf,
                        before,
                        "{} step {}: refused update changed P",
                        F::NAME,
                        k
                    );
                }
            }
        }
        Ok((refused, first))
    }

    /// The same steps taken with `s`'s measurement declared ([`LinearMeasurement`]) and
    /// undeclared ([`Undeclared`]): the same result and the same filter, to the bit, after
    /// every predict and update (a refusal's error compared as printed, its value may be
    /// NaN).
    fn declared_agrees<F: CovarianceForm>(form: F, s: &Extreme) -> Result<(), TestCaseError> {
        let process = (
            DiscreteLinearSystem::new(s.phi).unwrap(),
            DiscreteNoise::new(s.q).unwrap(),
        );
        let sensor = LinearMeasurement::new(s.h, s.r).unwrap();
        let Ok(prior) = Estimate::new(SVector::zeros(), s.p0) else {
            return Ok(());
        };
        let Ok(mut a) = KalmanFilter::with_form(form, prior) else {
            return Ok(());
        };
        let mut b = a;
        for (k, z) in s.z.iter().enumerate() {
            let pa = a.predict(&process, 0.1);
            let pb = b.predict(&process, 0.1);
            prop_assert_eq!(std::format!("{pa:?}"), std::format!("{pb:?}"));
            let ua = a.update(&sensor, z);
            let ub = b.update(&Undeclared(&sensor), z);
            prop_assert_eq!(
                std::format!("{ua:?}"),
                std::format!("{ub:?}"),
                "{} step {}",
                F::NAME,
                k
            );
            prop_assert_eq!(bits(&a), bits(&b), "{} step {}", F::NAME, k);
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// A declared linear measurement updates every form at extreme conditioning, with a
        /// correlated $R$ (the decorrelation found once), exactly as the same measurement
        /// handed over undeclared (checked, scanned and factored at every update).
        #[test]
        fn a_declared_measurement_agrees_to_the_bit(s in extreme()) {
            declared_agrees(Joseph, &s)?;
            declared_agrees(Ud, &s)?;
            declared_agrees(SquareRoot, &s)?;
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        /// guide/kalman_filter.md#three-covariance-forms at extreme conditioning, every form, f64
        /// and f32. The factored forms' pivots are sums of non-negative terms; in f64 they refuse
        /// only a step whose valid factor reconstructs to a covariance `Estimate::new` refuses
        /// (issue 25); the Joseph form may refuse, and f32 may overflow.
        #[test]
        fn every_ok_step_leaves_a_covariance(s in extreme()) {
            let reconstruction = |e: &Option<estim::Error>| {
                e.as_ref().is_none_or(|e| {
                    matches!(
                        e,
                        estim::Error::NotPositiveDefinite {
                            quantity: Quantity::Covariance,
                            ..
                        }
                    )
                })
            };
            let (_, e) = run::<f64, _>(Ud, &s)?;
            prop_assert!(reconstruction(&e), "UD refused in f64: {:?}", e);
            let (_, e) = run::<f64, _>(SquareRoot, &s)?;
            prop_assert!(reconstruction(&e), "sqrt refused in f64: {:?}", e);
            run::<f64, _>(Joseph, &s)?;
            run::<f32, _>(Joseph, &s)?;
            run::<f32, _>(Ud, &s)?;
            run::<f32, _>(SquareRoot, &s)?;
        }
    }

    /// A well-conditioned, stable 4-state model with a full R: `P₀`, `Q_d`, `R` with
    /// eigenvalues at least 0.1, Φ = 0.9 I + a small perturbation.
    #[derive(Debug, Clone)]
    struct Tame {
        p0: SMatrix<f64, 4, 4>,
        phi: SMatrix<f64, 4, 4>,
        q: SMatrix<f64, 4, 4>,
        h: SMatrix<f64, 2, 4>,
        r: SMatrix<f64, 2, 2>,
        seed: u64,
    }

    fn tame() -> impl Strategy<Value = Tame> {
        (
            spd::<4>(1.0, 0.1),
            matrix::<4, 4>(0.05),
            spd::<4>(0.3, 0.1),
            matrix::<2, 4>(1.0),
            spd::<2>(0.5, 0.1),
            any::<u64>(),
        )
            .prop_map(|(p0, a, q, h, r, seed)| Tame {
                p0,
                phi: SMatrix::<f64, 4, 4>::identity() * 0.9 + a,
                q,
                h,
                r,
                seed,
            })
    }

    /// The largest difference of a form's estimate from the literal filter's, scaled as in
    /// the module docs ($x_i$ by $|x_i| + \sqrt{P_{ii}}$, $P_{ij}$ by
    /// $\sqrt{P_{ii}P_{jj}}$).
    fn difference(
        x: &SVector<f64, 4>,
        p: &SMatrix<f64, 4, 4>,
        rx: &SVector<f64, 4>,
        rp: &SMatrix<f64, 4, 4>,
    ) -> f64 {
        let mut worst = 0.0_f64;
        for i in 0..4 {
            worst = worst.max((x[i] - rx[i]).abs() / (rx[i].abs() + rp[(i, i)].sqrt()));
            for j in 0..4 {
                worst =
                    worst.max((p[(i, j)] - rp[(i, j)]).abs() / (rp[(i, i)] * rp[(j, j)]).sqrt());
            }
        }
        worst
    }

    fn agree<F: CovarianceForm>(form: F, s: &Tame) -> f64 {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s.seed);
        let process = (
            DiscreteLinearSystem::new(s.phi).unwrap(),
            DiscreteNoise::new(s.q).unwrap(),
        );
        let sensor = LinearMeasurement::new(s.h, s.r).unwrap();
        let mut kf =
            KalmanFilter::with_form(form, Estimate::new(SVector::zeros(), s.p0).unwrap()).unwrap();
        let (mut rx, mut rp) = (SVector::<f64, 4>::zeros(), s.p0);
        let mut worst = 0.0_f64;
        for _ in 0..10_000 {
            kf.predict(&process, 1.0).unwrap();
            (rx, rp) = estim::reference::predict(&rx, &rp, &s.phi, &s.q);
            worst = worst.max(difference(kf.state(), &kf.covariance(), &rx, &rp));
            let z = SVector::<f64, 2>::from_fn(|_, _| {
                let n: f64 = StandardNormal.sample(&mut rng);
                3.0 * n
            });
            kf.update(&sensor, &z).unwrap();
            let (x, p, _) = estim::reference::update(&rx, &rp, &z, &s.h, &s.r).unwrap();
            (rx, rp) = (x, p);
            worst = worst.max(difference(kf.state(), &kf.covariance(), &rx, &rp));
        }
        worst
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(8))]

        /// Every form agrees with the literal filter of `estim::reference` to 1e-10 over
        /// 10⁴ predict + update steps of a well-conditioned model
        /// (guide/kalman_filter.md#three-covariance-forms), each run on its own from the same
        /// start.
        #[test]
        fn every_form_agrees_with_the_literal_filter(s in tame()) {
            for (name, worst) in [
                ("joseph", agree(Joseph, &s)),
                ("ud", agree(Ud, &s)),
                ("sqrt", agree(SquareRoot, &s)),
            ] {
                prop_assert!(worst <= 1e-10, "{}: differs from the literal filter by {:e}", name, worst);
            }
        }
    }
}

/// The RTS smoother works from each form's output: a `ForwardPass` in every form over the
/// same 2-D constant-velocity run (position fixes, every third step missing) smooths to the
/// same estimates as the Joseph form's, to 1e-10 scaled, and the smoothed covariance is never
/// larger than the filtered one.
#[test]
fn the_rts_smoother_runs_on_every_form() {
    use estim::{ForwardPass, rts_smooth};
    let (system, noise) = estim::models::constant_velocity_2d(0.5).unwrap();
    let process = Discretized::new(system, noise, Method::VanLoan, 0.1).unwrap();
    let h = SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let sensor =
        LinearMeasurement::new(h, SMatrix::<f64, 2, 2>::new(2.25, 0.5, 0.5, 2.25)).unwrap();
    let model = (process, sensor);
    fn smoothed<F: CovarianceForm>(
        form: F,
        model: &(
            impl ProcessJacobian<f64, 4>,
            impl MeasurementJacobian<f64, 4, 2>,
        ),
    ) -> (Vec<Estimate<f64, 4>>, Vec<Estimate<f64, 4>>) {
        let prior =
            Estimate::new(SVector::zeros(), SMatrix::<f64, 4, 4>::identity() * 100.0).unwrap();
        let mut pass = ForwardPass::new(KalmanFilter::with_form(form, prior).unwrap());
        for k in 0..200 {
            if k > 0 {
                pass.predict(&model.0, 0.1).unwrap();
            }
            if k % 3 != 2 {
                let t = k as f64 * 0.1;
                let z = SVector::<f64, 2>::new(t.sin() * 5.0, t.cos() * 3.0);
                pass.update(&model.1, &z).unwrap();
            }
        }
        let records = pass.into_records();
        let filtered = records.iter().map(|r| r.filtered).collect();
        (rts_smooth(&records).unwrap(), filtered)
    }
    let (joseph, _) = smoothed(Joseph, &model);
    for (name, (got, filtered)) in [
        ("ud", smoothed(Ud, &model)),
        ("sqrt", smoothed(SquareRoot, &model)),
    ] {
        for (k, ((a, b), f)) in got.iter().zip(&joseph).zip(&filtered).enumerate() {
            let d = properties_difference(a, b);
            assert!(
                d <= 1e-10,
                "{name} at {k}: smoothed differs from the Joseph form's by {d:e}"
            );
            for i in 0..4 {
                assert!(a.covariance()[(i, i)] <= f.covariance()[(i, i)] * (1.0 + 1e-12));
            }
        }
    }
}

/// The scaled difference of two estimates: $x_i$ by $|x_i| + \sqrt{P_{ii}}$, $P_{ij}$ by
/// $\sqrt{P_{ii}P_{jj}}$ (of `b`).
pub fn properties_difference<const N: usize>(a: &Estimate<f64, N>, b: &Estimate<f64, N>) -> f64 {
    let (x, p) = (a.state(), a.covariance());
    let (rx, rp) = (b.state(), b.covariance());
    let mut worst = 0.0_f64;
    for i in 0..N {
        worst = worst.max((x[i] - rx[i]).abs() / (rx[i].abs() + rp[(i, i)].sqrt()));
        for j in 0..N {
            worst = worst.max((p[(i, j)] - rp[(i, j)]).abs() / (rp[(i, i)] * rp[(j, j)]).sqrt());
        }
    }
    worst
}

/// A fix of the *trailing* state at `P⁻/R = 1e12` (the 2-state prior of
/// [`a_position_fix_at_extreme_ratios_is_exact_in_every_form`] with H = [0 1]): the Joseph
/// form is exact; the factored forms keep the variances exact and the result positive
/// definite, but their off-diagonal entry loses digits — Bierman's and Carlson's updates are
/// backward stable in $f = L^\mathsf{T} h^\mathsf{T}$, not in $h$, and this entry is that
/// sensitive. The bound asserted, 1e-4, is the size of the loss measured (1.6e-5 UD, 2.8e-5 square root),
/// rounded up to a power of ten, stated in the README as a limitation.
#[test]
fn a_fix_of_the_trailing_state_loses_digits_off_the_diagonal_in_the_factored_forms() {
    let ratio = 1e12;
    let p = SMatrix::<f64, 2, 2>::new(1.0, 0.9, 0.9, 1.0) * ratio;
    let r = 1.0;
    let d = p[(1, 1)] + r;
    let want = SMatrix::<f64, 2, 2>::new(
        p[(0, 0)] - p[(0, 1)] * p[(0, 1)] / d,
        p[(0, 1)] * r / d,
        p[(0, 1)] * r / d,
        p[(1, 1)] * r / d,
    );
    let fix = LinearMeasurement::selecting([1], SMatrix::<f64, 1, 1>::new(r)).unwrap();
    let prior = Estimate::new(SVector::<f64, 2>::zeros(), p).unwrap();
    fn posterior<F: CovarianceForm>(
        form: F,
        prior: Estimate<f64, 2>,
        fix: &LinearMeasurement<f64, 2, 1>,
    ) -> SMatrix<f64, 2, 2> {
        let mut kf = KalmanFilter::with_form(form, prior).unwrap();
        kf.update(fix, &SVector::<f64, 1>::new(0.5)).unwrap();
        kf.covariance()
    }
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    let joseph = posterior(Joseph, prior, &fix);
    assert!(entrywise_error(&to_dynamic(&joseph), &to_dynamic(&want)) <= 1e-9);
    for (name, got) in [
        ("ud", posterior(Ud, prior, &fix)),
        ("sqrt", posterior(SquareRoot, prior, &fix)),
    ] {
        let off = rel(got[(0, 1)], want[(0, 1)]);
        println!("{name}: trailing-state fix at 1e12, P⁺₀₁ off by {off:.1e}");
        assert!(rel(got[(0, 0)], want[(0, 0)]) <= 1e-9, "{name}: P00");
        assert!(rel(got[(1, 1)], want[(1, 1)]) <= 1e-9, "{name}: P11");
        assert!(off <= 1e-4, "{name}: P01 off by {off:e}");
    }
}
