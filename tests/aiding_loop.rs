//! The generic aiding loop (`ErrorStateFilter`, guide/aiding.md#the-per-sample-loop and
//! guide/strapdown.md#the-3-d-strapdown-ins): the error process linearized about the nominal
//! solution, error propagation every k samples (accumulated Φ and Q_d), and refusals that leave the
//! loop bit for bit as it was.
//!
//! The 1-D design example's golden files and independent reference are in `ins_1d.rs`,
//! unchanged: with k = 1 the loop is the per-sample loop it always was.

use estim::nalgebra::{Matrix1, Matrix2, Matrix3, RowVector2, SMatrix, Vector1, Vector2};
use estim::nav::design::{self, Approach, DesignParams, aided_filter, aided_filter_with};
use estim::nav::files::{self, InputRow, OutputRow};
use estim::nav::{
    Accumulated, Compensation, ErrorProcess, ErrorStateFilter, Mechanization, error_model,
    position_fix,
};
use estim::{Error, Joseph, LinearMeasurement, Quantity, Step, Ud, van_loan};
use std::path::Path;

fn golden_input() -> Vec<InputRow> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ins_1d_input.csv");
    files::read_input(&path, 100.0).unwrap()
}

/// Largest difference of two covariances relative to their scale,
/// $\max_{ij} |A_{ij} - B_{ij}| / \sqrt{B_{ii} B_{jj}}$.
fn covariance_difference<const N: usize>(a: &SMatrix<f64, N, N>, b: &SMatrix<f64, N, N>) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..N {
        for j in 0..N {
            let scale = (b[(i, i)] * b[(j, j)]).sqrt();
            worst = worst.max((a[(i, j)] - b[(i, j)]).abs() / scale);
        }
    }
    worst
}

/// The design example's loop of guide/aiding.md#the-per-sample-loop on `rows` (aid at a fix, emit,
/// propagate), with the error covariance propagated every `k` samples.
fn run_with_interval(rows: &[InputRow], approach: Approach, k: usize) -> Vec<OutputRow> {
    let params = DesignParams::default();
    let compensation = match approach {
        Approach::OpenLoop => Compensation::OpenLoop,
        _ => Compensation::ClosedLoop,
    };
    let mut filter = aided_filter(&params, compensation)
        .unwrap()
        .with_error_interval(k)
        .unwrap();
    let fix = position_fix(params.sigma_p).unwrap();
    let dt = 1.0 / params.fs;
    let mut out = Vec::with_capacity(rows.len());
    for r in rows {
        if let Some(z) = r.pos {
            let expected = Vector1::new(filter.mechanization().nominal().p);
            filter.aid(&fix, &Vector1::new(z), &expected).unwrap();
            assert_eq!(filter.pending_samples(), 0);
        }
        let nav = filter.solution();
        let s = filter.std_devs();
        out.push(OutputRow {
            t: r.t,
            p: nav.p,
            v: nav.v,
            b: nav.b,
            sigma: Some([s[0], s[1], s[2]]),
        });
        filter.propagate(&r.accel, dt).unwrap();
    }
    out
}

/// `with_error_interval(1)` is the design example's loop bit for bit; with k = 10 on the
/// golden recording (a fix every 10 samples, so every aid flushes a pending interval or
/// finds it just flushed) the solution agrees with k = 1 at every row, and σ at every fix.
#[test]
fn golden_recording_with_an_error_interval() {
    let rows = golden_input();
    for approach in [Approach::OpenLoop, Approach::ClosedLoop] {
        let params = DesignParams::default();
        let reference = design::run(&rows, &params, approach).unwrap();
        assert_eq!(run_with_interval(&rows, approach, 1), reference);
        for k in [3, 10, 37] {
            let out = run_with_interval(&rows, approach, k);
            let (mut solution, mut sigma): (f64, f64) = (0.0, 0.0);
            for ((o, r), input) in out.iter().zip(&reference).zip(&rows) {
                assert_eq!(o.t, r.t);
                let scale = r.sigma.unwrap();
                solution = solution
                    .max((o.p - r.p).abs() / scale[0])
                    .max((o.v - r.v).abs() / scale[1])
                    .max((o.b - r.b).abs() / scale[2]);
                if input.pos.is_some() {
                    for (s, r) in o.sigma.unwrap().iter().zip(&scale) {
                        sigma = sigma.max((s / r - 1.0).abs());
                    }
                }
            }
            println!(
                "{} k = {k}: solution within {solution:.1e} σ, σ at the fixes within {sigma:.1e} relative",
                approach.name()
            );
            assert!(solution <= 1e-12 && sigma <= 1e-12, "k = {k}");
        }
    }
}

/// The 1-D model is time invariant: k accumulated samples predict with $\Phi^k$ and
/// $Q_{acc} = \sum_j \Phi^j Q_d \Phi^{j\mathsf T}$, which is Van Loan's exact $Q_d$ over
/// $k\\,dt$; the mean is $\Phi^k \delta\hat x$ bit for bit as k single steps.
#[test]
fn accumulated_prediction_is_phi_to_the_k_and_the_exact_q_over_k_dt() {
    let params = DesignParams::default();
    let dt = 1.0 / params.fs;
    let (system, noise) = error_model(&params.spec).unwrap().into_parts();
    let fix = position_fix(params.sigma_p).unwrap();
    for k in [2_usize, 10, 100] {
        // A non-zero error mean (δp, δv and b) and a correlated P: two fixes 10 samples
        // apart; then the same state with and without the interval.
        let mut single = aided_filter(&params, Compensation::OpenLoop).unwrap();
        single
            .aid(&fix, &Vector1::new(3.0), &Vector1::new(0.0))
            .unwrap();
        for _ in 0..10 {
            single.propagate(&0.0, dt).unwrap();
        }
        single
            .aid(&fix, &Vector1::new(1.0), &Vector1::new(0.0))
            .unwrap();
        let mut filter = single.clone().with_error_interval(k).unwrap();
        let start = filter.error_estimate();
        for j in 0..k {
            assert_eq!(filter.pending_samples(), j);
            let a = 0.1 * j as f64;
            filter.propagate(&a, dt).unwrap();
            single.propagate(&a, dt).unwrap();
        }
        assert_eq!(filter.pending_samples(), 0);
        assert_eq!(filter.filter().time(), single.filter().time());
        assert_eq!(filter.filter().time(), filter.time());
        let got = filter.error_estimate();
        // The mean: the same products in the same order as k single predicts.
        assert_eq!(got.state(), single.error_estimate().state());
        // Φᵏ and Van Loan over k dt.
        let phi = *single.process().transition_matrix();
        let phi_k = (0..k).fold(Matrix3::identity(), |acc, _| phi * acc);
        let (phi_exact, q_exact) =
            van_loan(system.system_matrix(), noise.intensity(), k as f64 * dt).unwrap();
        let expected = phi_exact * start.covariance() * phi_exact.transpose() + q_exact;
        let vs_exact = covariance_difference(got.covariance(), &expected);
        let vs_powers = covariance_difference(
            got.covariance(),
            &(phi_k * start.covariance() * phi_k.transpose() + q_exact),
        );
        let vs_single =
            covariance_difference(got.covariance(), single.error_estimate().covariance());
        let mean = (got.state() - phi_exact * start.state()).abs().max();
        println!(
            "k = {k}: P vs Van Loan over k dt {vs_exact:.1e}, vs Φᵏ {vs_powers:.1e}, vs k single \
             predicts {vs_single:.1e} (relative to σᵢσⱼ); mean vs e^(F k dt) δx̂ {mean:.1e}"
        );
        assert!(vs_exact <= 1e-12 && vs_powers <= 1e-12 && vs_single <= 1e-12);
        assert!(mean <= 1e-12);
    }
}

/// An aid in the middle of an interval flushes it first: the update is at the current time
/// and gives the per-sample loop's innovation and estimate.
#[test]
fn an_aid_mid_interval_flushes_the_pending_interval() {
    let params = DesignParams::default();
    let dt = 1.0 / params.fs;
    let fix = position_fix(params.sigma_p).unwrap();
    for compensation in [Compensation::OpenLoop, Compensation::ClosedLoop] {
        let mut filter = aided_filter(&params, compensation)
            .unwrap()
            .with_error_interval(10)
            .unwrap();
        let mut single = aided_filter(&params, compensation).unwrap();
        for j in 0..4 {
            filter.propagate(&(0.3 * j as f64), dt).unwrap();
            single.propagate(&(0.3 * j as f64), dt).unwrap();
        }
        assert_eq!(filter.pending_samples(), 4);
        assert_eq!(filter.filter().time(), 0.0);
        let z = Vector1::new(2.0);
        let expected = Vector1::new(filter.mechanization().nominal().p);
        let a = filter.aid(&fix, &z, &expected).unwrap();
        let b = single.aid(&fix, &z, &expected).unwrap();
        assert_eq!(filter.pending_samples(), 0);
        assert_eq!(filter.filter().time(), single.filter().time());
        assert_eq!(filter.time(), single.filter().time());
        let nu = (a.residual - b.residual).abs().max();
        let s = (a.covariance[0] / b.covariance[0] - 1.0).abs();
        let p = covariance_difference(
            filter.error_estimate().covariance(),
            single.error_estimate().covariance(),
        );
        println!("{compensation:?}: ν differs by {nu:.1e} m, S by {s:.1e}, P⁺ by {p:.1e}");
        assert!(nu <= 1e-12 && s <= 1e-12 && p <= 1e-12);
    }
}

/// While an interval is pending, the solution and the error mean are current (the
/// per-sample loop's, bit for bit); the error estimate and σ are the error filter's as of
/// its last propagation, until `flush`.
#[test]
fn what_a_pending_interval_reports() {
    let params = DesignParams::default();
    let dt = 1.0 / params.fs;
    let fix = position_fix(params.sigma_p).unwrap();
    let mut filter = aided_filter(&params, Compensation::OpenLoop)
        .unwrap()
        .with_error_interval(10)
        .unwrap();
    // Two aids 10 samples apart: a correlated P and an error mean that moves.
    filter
        .aid(&fix, &Vector1::new(3.0), &Vector1::new(0.5))
        .unwrap();
    for _ in 0..10 {
        filter.propagate(&0.0, dt).unwrap();
    }
    filter
        .aid(&fix, &Vector1::new(1.0), &Vector1::new(0.5))
        .unwrap();
    // The per-sample loop from the same state (nothing is pending after the aid).
    let mut single = filter.clone();
    single.set_error_interval(1).unwrap();
    let (before, sigma_before) = (filter.error_estimate(), filter.std_devs());
    let t_before = filter.filter().time();
    for j in 0..3 {
        filter.propagate(&(0.2 * j as f64), dt).unwrap();
        single.propagate(&(0.2 * j as f64), dt).unwrap();
    }
    assert_eq!(filter.pending_samples(), 3);
    // Current: the same numbers as the per-sample loop.
    assert_eq!(filter.solution(), single.solution());
    assert_eq!(filter.error_mean(), *single.filter().state());
    assert_eq!(filter.time(), single.filter().time());
    assert_ne!(filter.error_mean(), *before.state());
    // As of the last error propagation.
    assert_eq!(filter.error_estimate(), before);
    assert_eq!(filter.std_devs(), sigma_before);
    assert_eq!(filter.filter().time(), t_before);
    // Flushed: current.
    filter.flush().unwrap();
    assert_eq!(filter.pending_samples(), 0);
    assert_eq!(filter.filter().time(), filter.time());
    assert_eq!(
        filter.error_estimate().state(),
        single.error_estimate().state()
    );
    let p = covariance_difference(
        filter.error_estimate().covariance(),
        single.error_estimate().covariance(),
    );
    assert!(p <= 1e-13, "{p:e}");
    // Nothing pending: a flush changes nothing.
    let flushed = filter.clone();
    filter.flush().unwrap();
    assert_eq!(filter, flushed);
}

/// The interval is validated (k ≥ 1), and changing it flushes the pending interval.
#[test]
fn the_error_interval_is_validated_and_a_change_flushes() {
    let params = DesignParams::default();
    let filter = aided_filter(&params, Compensation::ClosedLoop).unwrap();
    assert_eq!(
        filter
            .clone()
            .with_error_interval(1)
            .unwrap()
            .error_interval(),
        1
    );
    assert!(matches!(
        filter.clone().with_error_interval(0),
        Err(Error::InvalidParameter {
            name: "error_interval",
            ..
        })
    ));
    let mut filter = filter.with_error_interval(4).unwrap();
    for _ in 0..2 {
        filter.propagate(&0.1, 0.01).unwrap();
    }
    assert_eq!(filter.pending_samples(), 2);
    let unchanged = filter.clone();
    assert!(filter.set_error_interval(0).is_err());
    assert_eq!(filter, unchanged);
    filter.set_error_interval(1).unwrap();
    assert_eq!((filter.error_interval(), filter.pending_samples()), (1, 0));
    assert_eq!(filter.filter().time(), filter.time());
}

// ---------------------------------------------------------------------------------------
// A time-varying error process, written here (and, being a downstream crate's type, the
// proof that the blanket implementation for `ProcessJacobian` leaves room for one).

/// A point on a line with quadratic drag, $\dot v = a - c v^2$; state (p, v). Refuses an
/// input marked to fail, and a feedback when `locked`.
#[derive(Debug, Clone, PartialEq)]
struct Drag {
    p: f64,
    v: f64,
    c: f64,
    locked: bool,
}

/// What an input sample makes the drag model's error process (or mechanization) do.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    None,
    /// The error process refuses the step.
    StepFails,
    /// Φ with a NaN.
    NanPhi,
    /// Q_d with a NaN.
    NanQ,
    /// Q_d with a negative diagonal.
    NegativeQ,
    /// Φ = 0, Q_d = 0: accepted as a step, but the predicted P is 0, not positive definite.
    Collapse,
    /// The mechanization refuses the step.
    MechanizationFails,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    a: f64,
    fault: Fault,
}

fn sample(a: f64) -> Sample {
    Sample {
        a,
        fault: Fault::None,
    }
}

impl Mechanization<f64, 2> for Drag {
    type Input = Sample;
    type Solution = Vector2<f64>;
    fn propagate(&mut self, input: &Sample, dt: f64) -> Result<(), Error> {
        if input.fault == Fault::MechanizationFails {
            return Err(Error::NonFiniteResult {
                quantity: Quantity::NominalSolution,
            });
        }
        let v = self.v + (input.a - self.c * self.v * self.v) * dt;
        (self.p, self.v) = (self.p + 0.5 * (self.v + v) * dt, v);
        Ok(())
    }
    fn corrected(&self, e: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.p + e[0], self.v + e[1])
    }
    fn feed_back(&mut self, e: &Vector2<f64>) -> Result<(), Error> {
        if self.locked {
            return Err(Error::NonFiniteResult {
                quantity: Quantity::NominalSolution,
            });
        }
        (self.p, self.v) = (self.p + e[0], self.v + e[1]);
        Ok(())
    }
}

/// The drag model's errors, linearized about the nominal velocity and the input:
/// $\delta\dot p = \delta v$, $\delta\dot v = -2 c \hat v\\,\delta v + w$, with a white
/// acceleration noise whose density grows with the input, $q (1 + a^2)$; Van Loan.
#[derive(Debug, Clone, PartialEq)]
struct DragErrors {
    q: f64,
}

impl ErrorProcess<f64, 2, Drag> for DragErrors {
    fn error_step(
        &self,
        before: &Drag,
        _after: &Drag,
        input: &Sample,
        error: &Vector2<f64>,
        step: Step<f64>,
        transition: &mut Matrix2<f64>,
        noise: &mut Matrix2<f64>,
    ) -> Result<Vector2<f64>, Error> {
        let f = Matrix2::new(0.0, 1.0, 0.0, -2.0 * before.c * before.v);
        let w = Matrix2::new(0.0, 0.0, 0.0, self.q * (1.0 + input.a * input.a));
        let (mut phi, mut q_d) = van_loan(&f, &w, step.dt)?;
        match input.fault {
            Fault::StepFails => {
                return Err(Error::InvalidParameter {
                    name: "input",
                    value: input.a,
                    requirement: "no fault",
                });
            }
            Fault::NanPhi => phi[(0, 1)] = f64::NAN,
            Fault::NanQ => q_d[(1, 1)] = f64::NAN,
            Fault::NegativeQ => q_d[(1, 1)] = -1.0,
            Fault::Collapse => (phi, q_d) = (Matrix2::zeros(), Matrix2::zeros()),
            Fault::None | Fault::MechanizationFails => {}
        }
        (*transition, *noise) = (phi, q_d);
        Ok(phi * error)
    }
}

type DragFilter = ErrorStateFilter<f64, 2, Drag, DragErrors, Joseph, Accumulated<f64, 2>>;

fn drag_filter(compensation: Compensation, k: usize, locked: bool) -> DragFilter {
    let ins = Drag {
        p: 0.0,
        v: 20.0,
        c: 0.02,
        locked,
    };
    ErrorStateFilter::new(
        ins,
        DragErrors { q: 1e-2 },
        Matrix2::new(25.0, 1.0, 1.0, 4.0),
        compensation,
    )
    .unwrap()
    .with_error_interval(k)
    .unwrap()
}

fn drag_fix() -> LinearMeasurement<f64, 2, 1> {
    LinearMeasurement::new(RowVector2::new(1.0, 0.0), Matrix1::new(4.0)).unwrap()
}

/// A time-varying error process ($\Phi_k$ depends on the nominal velocity, $Q_{d,k}$ on
/// the input): accumulating over k samples gives the per-sample loop's solution and σ to
/// about 1e-13 relative, in open and closed loop, with fixes that do not fall on the
/// interval's ends.
#[test]
fn a_time_varying_error_process_accumulates_like_the_per_sample_loop() {
    let (dt, samples) = (0.01, 3_000);
    let fix = drag_fix();
    for compensation in [Compensation::OpenLoop, Compensation::ClosedLoop] {
        for k in [2, 7, 50, 400] {
            let mut filter = drag_filter(compensation, k, false);
            let mut single = drag_filter(compensation, 1, false);
            let (mut solution, mut sigma): (f64, f64) = (0.0, 0.0);
            for j in 0..samples {
                let t = j as f64 * dt;
                if j % 23 == 11 {
                    // A fix of a truth that drifts from the nominal.
                    let z = Vector1::new(single.solution()[0] + 3.0 * (0.3 * t).sin());
                    let expected = Vector1::new(single.mechanization().p);
                    filter.aid(&fix, &z, &expected).unwrap();
                    single.aid(&fix, &z, &expected).unwrap();
                    let (s, r) = (filter.std_devs(), single.std_devs());
                    for i in 0..2 {
                        sigma = sigma.max((s[i] / r[i] - 1.0).abs());
                    }
                }
                let (x, y, r) = (filter.solution(), single.solution(), single.std_devs());
                for i in 0..2 {
                    solution = solution.max((x[i] - y[i]).abs() / r[i]);
                }
                let input = sample((1.7 * t).sin() + 0.5);
                filter.propagate(&input, dt).unwrap();
                single.propagate(&input, dt).unwrap();
            }
            filter.flush().unwrap();
            let p = covariance_difference(
                filter.error_estimate().covariance(),
                single.error_estimate().covariance(),
            );
            println!(
                "{compensation:?} k = {k}: solution within {solution:.1e} σ, σ at the fixes \
                 {sigma:.1e}, final P {p:.1e} relative"
            );
            assert!(solution <= 1e-12 && sigma <= 1e-12 && p <= 1e-12);
        }
    }
}

/// Every refusal — of the error step (an error, a NaN in Φ or Q_d, a negative variance), of
/// the mechanization, of the flush of an interval whose prediction is not positive
/// definite (at `flush`, at the interval's last sample, or at an aid), of an update, of a
/// feedback — leaves the loop bit for bit as it was, with or without a pending interval,
/// and the loop then runs on exactly as a twin that never saw the refusals.
#[test]
fn refusals_leave_the_loop_bit_identical() {
    let dt = 0.01;
    let fix = drag_fix();
    // H = 0, R = 0: S = 0, an update refused after the flush it starts with.
    let blind = LinearMeasurement::new(RowVector2::new(0.0, 0.0), Matrix1::new(0.0)).unwrap();
    let mut refusals = 0;
    for compensation in [Compensation::OpenLoop, Compensation::ClosedLoop] {
        for (k, pending) in [(1, 0), (4, 0), (4, 2), (4, 3)] {
            let mut filter = drag_filter(compensation, k, false);
            filter
                .aid(&fix, &Vector1::new(4.0), &Vector1::new(0.0))
                .unwrap();
            for j in 0..(4 + pending) {
                filter.propagate(&sample(0.1 * j as f64), dt).unwrap();
            }
            assert_eq!(filter.pending_samples(), pending);
            let twin = filter.clone();
            let snapshot = format!("{filter:?}");
            let mut unchanged = |filter: &DragFilter, result: Result<(), Error>, what: &str| {
                assert!(result.is_err(), "{what}: accepted");
                assert_eq!(*filter, twin, "{what}");
                assert_eq!(format!("{filter:?}"), snapshot, "{what}: not bit-identical");
                refusals += 1;
            };
            for (fault, error) in [
                (Fault::StepFails, "InvalidParameter"),
                (Fault::NanPhi, "NonFinite { quantity: TransitionMatrix"),
                (Fault::NanQ, "NonFinite { quantity: ProcessNoise"),
                (
                    Fault::NegativeQ,
                    "NegativeDiagonal { quantity: ProcessNoise",
                ),
                (
                    Fault::MechanizationFails,
                    "NonFiniteResult { quantity: NominalSolution",
                ),
            ] {
                let result = filter.propagate(&Sample { a: 0.3, fault }, dt);
                assert!(
                    format!("{result:?}").contains(error),
                    "{fault:?}: {result:?}"
                );
                unchanged(&filter, result, &format!("{fault:?}"));
            }
            let result = filter.propagate(&sample(0.3), -dt);
            unchanged(&filter, result, "negative dt");
            let result = filter.propagate(&sample(0.3), f64::NAN);
            unchanged(&filter, result, "NaN dt");
            let result = filter
                .aid(&fix, &Vector1::new(f64::NAN), &Vector1::new(0.0))
                .map(|_| ());
            unchanged(&filter, result, "NaN fix");
            let result = filter
                .aid(&blind, &Vector1::new(1.0), &Vector1::new(0.0))
                .map(|_| ());
            unchanged(&filter, result, "singular S");
            // Φ = 0, Q_d = 0: the predicted P is 0, not positive definite.
            let mut collapsed = filter.clone();
            let collapse = Sample {
                a: 0.3,
                fault: Fault::Collapse,
            };
            if k == 1 || filter.pending_samples() == k - 1 {
                // The interval's last sample: its flush is refused, and so is the sample.
                let result = collapsed.propagate(&collapse, dt);
                unchanged(&collapsed, result, "collapse at the interval's end");
            } else {
                // Accumulated; every flush of the interval is then refused.
                collapsed.propagate(&collapse, dt).unwrap();
                let held = collapsed.clone();
                let text = format!("{held:?}");
                let check = |f: &DragFilter, r: Result<(), Error>, what: &str| {
                    assert!(
                        matches!(r, Err(Error::NotPositiveDefinite { .. })),
                        "{what}: {r:?}"
                    );
                    assert_eq!(*f, held, "{what}");
                    assert_eq!(format!("{f:?}"), text, "{what}");
                };
                let result = collapsed.flush();
                check(&collapsed, result, "flush");
                let result = collapsed
                    .aid(&fix, &Vector1::new(1.0), &Vector1::new(0.0))
                    .map(|_| ());
                check(&collapsed, result, "aid flushing");
                // (Φ = 0, Q_d = 0 again, so that the accumulated Q stays 0.)
                while collapsed.pending_samples() < k - 1 {
                    collapsed.propagate(&collapse, dt).unwrap();
                }
                let held = collapsed.clone();
                let result = collapsed.propagate(&collapse, dt);
                assert!(matches!(result, Err(Error::NotPositiveDefinite { .. })));
                assert_eq!(collapsed, held);
                refusals += 3;
            }
            // After the refusals, the loop runs on as its twin that never saw them.
            let mut twin = twin.clone();
            for j in 0..(3 * k + 5) {
                if j % 5 == 2 {
                    let z = Vector1::new(1.0 + j as f64);
                    let expected = Vector1::new(filter.mechanization().p);
                    let a = filter.aid(&fix, &z, &expected).unwrap();
                    let b = twin.aid(&fix, &z, &expected).unwrap();
                    assert_eq!(a, b);
                }
                filter.propagate(&sample(0.2), dt).unwrap();
                twin.propagate(&sample(0.2), dt).unwrap();
                assert_eq!(filter, twin);
            }
        }
    }
    // A closed loop whose mechanization refuses every feedback: the aid is refused after
    // its flush and update succeeded, and neither is committed.
    for k in [1, 4] {
        let mut filter = drag_filter(Compensation::ClosedLoop, k, true);
        for _ in 0..2 {
            filter.propagate(&sample(0.1), dt).unwrap();
        }
        let before = filter.clone();
        let result = filter.aid(&fix, &Vector1::new(4.0), &Vector1::new(0.0));
        assert!(matches!(
            result,
            Err(Error::NonFiniteResult {
                quantity: Quantity::NominalSolution
            })
        ));
        assert_eq!(filter, before);
        assert_eq!(format!("{filter:?}"), format!("{before:?}"));
        refusals += 1;
    }
    println!("{refusals} refusals, each leaving the loop bit-identical");
}

/// The 1-D INS in the UD form with an interval, against the Joseph form per sample: the
/// accumulated step goes through any covariance form.
#[test]
fn an_error_interval_in_a_factored_form() {
    let params = DesignParams::default();
    let dt = 1.0 / params.fs;
    let fix = position_fix(params.sigma_p).unwrap();
    let mut ud = aided_filter_with(&params, Compensation::ClosedLoop, Ud)
        .unwrap()
        .with_error_interval(25)
        .unwrap();
    let mut joseph = aided_filter(&params, Compensation::ClosedLoop).unwrap();
    for j in 0..2_000 {
        if j % 100 == 0 {
            let z = Vector1::new((j as f64 * 0.01).sin());
            let expected = Vector1::new(joseph.mechanization().nominal().p);
            ud.aid(&fix, &z, &expected).unwrap();
            joseph.aid(&fix, &z, &expected).unwrap();
        }
        let a = (j as f64 * 0.02).cos();
        ud.propagate(&a, dt).unwrap();
        joseph.propagate(&a, dt).unwrap();
    }
    ud.flush().unwrap();
    let p = covariance_difference(
        ud.error_estimate().covariance(),
        joseph.error_estimate().covariance(),
    );
    let (x, y) = (ud.solution(), joseph.solution());
    let s = joseph.std_devs();
    let d = ((x.p - y.p).abs() / s[0]).max((x.v - y.v).abs() / s[1]);
    println!("UD every 25 samples vs Joseph every sample: P {p:.1e}, solution {d:.1e} σ");
    assert!(p <= 1e-10 && d <= 1e-10);
}

/// The 3-D INS/GNSS (guide/strapdown.md#the-3-d-strapdown-ins) in the same loop: `InsGnssFilter` (a
/// `Strapdown` with the 15-state `InsErrorModel` as its `ErrorProcess`) is, step for step and bit
/// for bit, the loop written out by hand on the core's `KalmanFilter` (discretize, predict,
/// propagate; at a fix update, feed back, reset). With the error covariance propagated every 10
/// samples instead, Φ and Q_d of each interval are composed from the same per-sample steps,
/// equal in exact arithmetic, so the result differs by rounding alone: measured 1.8e-13
/// relative in P after 30 s, asserted below 1e-10 (3000 steps of a few ε each, with room
/// for the conditioning of P).
#[test]
fn the_3d_error_model_runs_in_the_loop() {
    use estim::nav::earth::Geodetic;
    use estim::nav::{
        GnssAiding, GnssFix, ImuIncrement, ImuProfile, InsErrorModel, InsGnssFilter, InsSolution,
        NavState, Strapdown,
    };
    use estim::{Estimate, KalmanFilter, VanLoan};
    let imu = ImuProfile::Tactical.error_model::<f64>().unwrap();
    let model = InsErrorModel::new(imu).unwrap();
    let start = NavState::new(
        Geodetic::from_degrees(45.0, 7.0, 250.0),
        Matrix3::identity().column(0).into_owned() * 15.0,
        NavState::attitude_from_euler(0.01, 0.02, 0.0),
    );
    let dt = 0.01;
    // A biased specific force and a slow yaw: the nominal moves, so F changes every step.
    let input = ImuIncrement {
        dtheta: estim::nalgebra::Vector3::new(0.0, 0.0, 0.02 * dt),
        dv: estim::nalgebra::Vector3::new(0.05, 0.0, -9.81) * dt,
    };
    let p0 = model
        .initial_covariance(
            &estim::nalgebra::Vector3::repeat(2.0),
            &estim::nalgebra::Vector3::repeat(0.2),
            &estim::nalgebra::Vector3::repeat(2e-3),
        )
        .unwrap();
    let aiding = GnssAiding::default();
    let fix_at = |ins: &Strapdown<f64>, t: f64| GnssFix {
        time: t,
        position: ins
            .nav()
            .position
            .displaced(&estim::nalgebra::Vector3::new(0.7, -0.4, 0.3)),
        position_sigma: estim::nalgebra::Vector3::new(1.0, 1.0, 2.0),
        velocity: Some((ins.nav().velocity, estim::nalgebra::Vector3::repeat(0.1))),
    };

    // By hand.
    let mut ins = Strapdown::new(InsSolution::new(start), &imu).unwrap();
    let mut kf =
        KalmanFilter::new(Estimate::new(SMatrix::<f64, 15, 1>::zeros(), p0).unwrap()).unwrap();
    // In the loop.
    let mut looped: InsGnssFilter<f64> = ErrorStateFilter::new(
        Strapdown::new(InsSolution::new(start), &imu).unwrap(),
        model,
        p0,
        Compensation::ClosedLoop,
    )
    .unwrap();
    let mut every_10: InsGnssFilter<f64, VanLoan, Joseph, Accumulated<f64, 15>> =
        ErrorStateFilter::new(
            Strapdown::new(InsSolution::new(start), &imu).unwrap(),
            model,
            p0,
            Compensation::ClosedLoop,
        )
        .unwrap()
        .with_error_interval(10)
        .unwrap();
    for k in 1..=3000 {
        let step = model.discretize(&ins, &input, dt).unwrap();
        kf.predict(&step, dt).unwrap();
        ins.propagate(&input, dt).unwrap();
        looped.propagate(&input, dt).unwrap();
        every_10.propagate(&input, dt).unwrap();
        if k % 100 == 0 {
            let fix = fix_at(&ins, k as f64 * dt);
            let m = aiding.position_velocity(&ins, &fix).unwrap();
            let by_hand = kf.update(m.model(), m.residual()).unwrap();
            ins.feed_back(kf.state()).unwrap();
            kf.set_state(SMatrix::zeros()).unwrap();
            let innovation = aiding.aid(&mut looped, &fix).unwrap();
            assert_eq!(innovation.nis(), by_hand.nis);
            assert_eq!(innovation.dof(), 6);
            assert_eq!(looped.mechanization(), &ins);
            assert_eq!(looped.filter().covariance(), kf.covariance());
            let fix10 = fix_at(every_10.mechanization(), k as f64 * dt);
            aiding.aid(&mut every_10, &fix10).unwrap();
        }
    }
    let p = kf.covariance();
    let d = covariance_difference(&every_10.filter().covariance(), &p);
    let e = InsSolution::new(*ins.nav()).error_from(every_10.mechanization().solution());
    println!(
        "3-D loop, every 10 samples against every sample after 30 s: ΔP {d:.2e} (relative), Δr {:.2e} m",
        e.fixed_rows::<3>(0).norm()
    );
    assert!(d < 1e-10, "{d}");
    assert!(e.fixed_rows::<3>(0).norm() < 1e-9);
}
