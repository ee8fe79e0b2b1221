//! The 3-D INS/GNSS subjects of the benchmark (issue 17, guide/strapdown.md#the-3-d-strapdown-ins),
//! shared by the criterion group `ins3d` (`ins3d.rs`), the instruction-count harness
//! (`benches/instructions.rs`, family `ins3d`) and `tests/zero_alloc.rs` through `#[path]`.
//!
//! The vehicle: an industrial-MEMS IMU ([`ImuProfile::IndustrialMems`]) at 200 Hz, at
//! 45° N, 7° E, 250 m, flying north-north-east at about 16 m/s, level with a small roll and
//! pitch, turning at 0.02 rad/s; a seeded stream of [`STREAM`] increments (specific force
//! and rate with white noise of 0.05 m/s² and 1e-3 rad/s) and of [`FIXES`] GNSS position
//! and velocity fixes scattered by a few metres around the start.
//!
//! Every subject is one call per step:
//!
//! - `mechanization`: [`Strapdown::step`] (pure: the nominal stays at the start);
//! - `discretize-{van-loan,first-order,trapezoid}`: [`InsErrorModel::discretize_between`]
//!   alone (pure): between the start and its step with each increment, the steps taken
//!   beforehand;
//! - `propagate-{van-loan,first-order,trapezoid}`: the filter's
//!   [`propagate`](estim::nav::ErrorStateFilter::propagate) in the Joseph form — the whole
//!   per-IMU-sample cost: the mechanization step, the discretization between its two ends
//!   and the predict;
//! - `propagate-first-order-{ud,sqrt}`: the same in the UD and square-root forms;
//! - `propagate-first-order-k10[-ud|-sqrt]`: with
//!   [`with_error_interval(10)`](estim::nav::ErrorStateFilter::with_error_interval), the
//!   cost per IMU sample (one predict every 10 samples, the accumulation at each);
//! - `gnss-{joseph,ud,sqrt}`: one [`GnssAiding::aid`] with a position and velocity fix
//!   (closed loop: the update and the feedback).
//!
//! The propagating subjects restore their filter from its initial copy every [`CYCLE`]
//! samples (1 s; without aiding the vertical channel diverges over a long benchmark), the
//! GNSS subjects every [`FIXES`] updates; the copy (a few kB) is amortized over the cycle.

#![allow(dead_code)]

use estim::nalgebra::{SMatrix, Vector3};
use estim::nav::earth::Geodetic;
use estim::nav::{
    Accumulated, Compensation, ErrorInterval, ErrorProcess, ErrorStateFilter, GnssAiding, GnssFix,
    ImuErrorModel, ImuIncrement, ImuProfile, InsErrorModel, InsGnssFilter, InsSolution,
    Mechanization, NavState, Strapdown,
};
use estim::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::hint::black_box;

/// The IMU rate, Hz.
pub const RATE: f64 = 200.0;
/// Increments in the input stream (a power of two: the index wraps with a mask).
pub const STREAM: usize = 1024;
/// Samples between the propagating subjects' restores (1 s at 200 Hz; a multiple of 10).
pub const CYCLE: usize = 200;
/// GNSS fixes in the stream, and updates between the GNSS subjects' restores.
pub const FIXES: usize = 50;

/// Every subject, by its criterion name.
pub const SUBJECTS: [&str; 15] = [
    "mechanization",
    "discretize-van-loan",
    "discretize-first-order",
    "discretize-trapezoid",
    "propagate-van-loan",
    "propagate-first-order",
    "propagate-trapezoid",
    "propagate-first-order-ud",
    "propagate-first-order-sqrt",
    "propagate-first-order-k10",
    "propagate-first-order-k10-ud",
    "propagate-first-order-k10-sqrt",
    "gnss-joseph",
    "gnss-ud",
    "gnss-sqrt",
];

/// The ratios reported (numerator, denominator): each subject over the mechanization step,
/// and each propagation over the first-order one (Joseph, per sample).
pub const RATIOS: [(&str, &str); 12] = [
    ("discretize-van-loan", "mechanization"),
    ("discretize-first-order", "mechanization"),
    ("propagate-van-loan", "mechanization"),
    ("propagate-first-order", "mechanization"),
    ("gnss-joseph", "mechanization"),
    ("propagate-van-loan", "propagate-first-order"),
    ("propagate-trapezoid", "propagate-first-order"),
    ("propagate-first-order-ud", "propagate-first-order"),
    ("propagate-first-order-sqrt", "propagate-first-order"),
    ("propagate-first-order-k10", "propagate-first-order"),
    ("propagate-first-order-k10-ud", "propagate-first-order-ud"),
    (
        "propagate-first-order-k10-sqrt",
        "propagate-first-order-sqrt",
    ),
];

/// The sample interval, s.
pub fn dt<T: Real>() -> T {
    T::lit(1.0 / RATE)
}

/// The IMU's error model.
pub fn imu<T: Real>() -> ImuErrorModel<T> {
    ImuProfile::IndustrialMems.error_model().expect("profile")
}

/// The start: 45° N, 7° E, 250 m, (15, 5, 0) m/s NED, roll 0.01, pitch −0.02, yaw 0.3 rad.
pub fn start<T: Real>() -> NavState<T> {
    NavState::new(
        Geodetic::from_degrees(T::lit(45.0), T::lit(7.0), T::lit(250.0)),
        Vector3::new(T::lit(15.0), T::lit(5.0), T::zero()),
        NavState::attitude_from_euler(T::lit(0.01), T::lit(-0.02), T::lit(0.3)),
    )
}

/// The seeded increments: specific force (0.1, 0, −9.806) m/s² and rate (0, 0, 0.02) rad/s
/// in the body frame, each with white noise, over 1/[`RATE`] s; built in f64, rounded once.
pub fn increments<T: Real>() -> Vec<ImuIncrement<T>> {
    let mut rng = ChaCha8Rng::seed_from_u64(0x1a53d);
    let dt = 1.0 / RATE;
    let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
    (0..STREAM)
        .map(|_| {
            let f = [0.1 + 0.05 * n(), 0.05 * n(), -9.806 + 0.05 * n()];
            let w = [1e-3 * n(), 1e-3 * n(), 0.02 + 1e-3 * n()];
            ImuIncrement {
                dtheta: Vector3::new(T::lit(w[0] * dt), T::lit(w[1] * dt), T::lit(w[2] * dt)),
                dv: Vector3::new(T::lit(f[0] * dt), T::lit(f[1] * dt), T::lit(f[2] * dt)),
            }
        })
        .collect()
}

/// The seeded GNSS fixes: position and velocity around the start (σ 1.5, 1.5, 3 m and
/// 0.1, 0.1, 0.2 m/s, scattered by them).
pub fn fixes<T: Real>() -> Vec<GnssFix<T>> {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6a55);
    let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
    let s = start::<f64>();
    let (r_n, r_e) = estim::nav::earth::radii_of_curvature(s.position.latitude);
    (0..FIXES)
        .map(|k| {
            let lat = s.position.latitude + 1.5 * n() / (r_n + s.position.height);
            let lon = s.position.longitude
                + 1.5 * n() / ((r_e + s.position.height) * s.position.latitude.cos());
            let h = s.position.height + 3.0 * n();
            let v = s.velocity + Vector3::new(0.1 * n(), 0.1 * n(), 0.2 * n());
            GnssFix {
                time: T::lit(k as f64),
                position: Geodetic::new(T::lit(lat), T::lit(lon), T::lit(h)),
                position_sigma: Vector3::new(T::lit(1.5), T::lit(1.5), T::lit(3.0)),
                velocity: Some((
                    v.map(T::lit),
                    Vector3::new(T::lit(0.1), T::lit(0.1), T::lit(0.2)),
                )),
            }
        })
        .collect()
}

/// The nominal mechanization at the start.
pub fn strapdown<T: Real>() -> Strapdown<T> {
    Strapdown::new(InsSolution::new(start()), &imu()).expect("strapdown")
}

/// The error model discretized by `discretizer`.
pub fn error_model<T: Real, D: Discretizer<T>>(discretizer: D) -> InsErrorModel<T, D> {
    InsErrorModel::with_discretizer(imu(), discretizer).expect("error model")
}

/// The closed-loop filter at the start, discretized by `discretizer`, in the form `form`,
/// its error covariance propagated every sample (`.with_error_interval(k)` for every `k`);
/// $P_0$: 3 m, 0.3 m/s, 0.01 rad and the biases' σ.
pub fn filter<T, D, F>(discretizer: D, form: F) -> InsGnssFilter<T, D, F>
where
    T: Real,
    D: Discretizer<T>,
    F: CovarianceForm,
    InsErrorModel<T, D>: ErrorProcess<T, 15, Strapdown<T>>,
{
    let model = error_model(discretizer);
    let p0 = model
        .initial_covariance(
            &Vector3::repeat(T::lit(3.0)),
            &Vector3::repeat(T::lit(0.3)),
            &Vector3::repeat(T::lit(0.01)),
        )
        .expect("P0");
    ErrorStateFilter::with_form(form, strapdown(), model, p0, Compensation::ClosedLoop)
        .expect("filter")
}

/// [`filter`] with its error covariance propagated every `k` samples.
pub fn filter_every<T, D, F>(
    discretizer: D,
    form: F,
    k: usize,
) -> InsGnssFilter<T, D, F, Accumulated<T, 15>>
where
    T: Real,
    D: Discretizer<T>,
    F: CovarianceForm,
    InsErrorModel<T, D>: ErrorProcess<T, 15, Strapdown<T>>,
{
    filter(discretizer, form)
        .with_error_interval(k)
        .expect("interval")
}

/// One step of a subject.
pub type Subject = Box<dyn FnMut()>;

/// The mechanization step from the start, cycling through the increments.
fn mechanization<T: Real>() -> Subject {
    let (ins, inputs, dt) = (strapdown::<T>(), increments::<T>(), dt::<T>());
    let mut k = 0;
    Box::new(move || {
        let next = black_box(&ins)
            .step(black_box(&inputs[k & (STREAM - 1)]), dt)
            .expect("step");
        black_box(next);
        k += 1;
    })
}

/// The error model's discretization between the start and its step with each increment,
/// cycling through the increments (the steps taken beforehand).
fn discretize<T: Real, D: Discretizer<T> + 'static>(discretizer: D) -> Subject {
    let (ins, dt) = (strapdown::<T>(), dt::<T>());
    let ends: Vec<Strapdown<T>> = increments::<T>()
        .iter()
        .map(|input| {
            let mut after = ins;
            after.propagate(input, dt).expect("step");
            after
        })
        .collect();
    let model = error_model::<T, D>(discretizer);
    let (mut phi, mut q) = (SMatrix::zeros(), SMatrix::zeros());
    let mut k = 0;
    Box::new(move || {
        black_box(&model)
            .discretize_between(
                black_box(&ins),
                black_box(&ends[k & (STREAM - 1)]),
                dt,
                &mut phi,
                &mut q,
            )
            .expect("discretize");
        black_box((&phi, &q));
        k += 1;
    })
}

/// The propagation of `initial` over the increments, restored every [`CYCLE`] samples.
fn propagate<T, D, F, I>(initial: InsGnssFilter<T, D, F, I>) -> Subject
where
    T: Real,
    D: Discretizer<T> + Clone + 'static,
    F: CovarianceForm + 'static,
    I: ErrorInterval<T, 15> + 'static,
    InsErrorModel<T, D>: ErrorProcess<T, 15, Strapdown<T>>,
{
    let (inputs, dt) = (increments::<T>(), dt::<T>());
    let mut f = initial.clone();
    let mut k = 0;
    Box::new(move || {
        if k % CYCLE == 0 {
            f.clone_from(&initial);
        }
        f.propagate(black_box(&inputs[k & (STREAM - 1)]), dt)
            .expect("propagate");
        black_box(&mut f);
        k += 1;
    })
}

/// One GNSS position and velocity update, cycling through the fixes, the filter restored
/// every [`FIXES`] updates.
fn gnss<T, F>(form: F) -> Subject
where
    T: Real,
    F: CovarianceForm + 'static,
    InsErrorModel<T, FirstOrder>: ErrorProcess<T, 15, Strapdown<T>>,
{
    let initial = filter::<T, FirstOrder, F>(FirstOrder, form);
    let (fixes, aiding) = (fixes::<T>(), GnssAiding::<T>::default());
    let mut f = initial.clone();
    let mut k = 0;
    Box::new(move || {
        if k % FIXES == 0 {
            f.clone_from(&initial);
        }
        let innovation = aiding
            .aid(&mut f, black_box(&fixes[k % FIXES]))
            .expect("aid");
        black_box(innovation);
        k += 1;
    })
}

/// The subject `name` (one of [`SUBJECTS`]) in the scalar `T`.
pub fn subject<T>(name: &str) -> Subject
where
    T: Real,
    InsErrorModel<T, VanLoan>: ErrorProcess<T, 15, Strapdown<T>>,
    InsErrorModel<T, FirstOrder>: ErrorProcess<T, 15, Strapdown<T>>,
    InsErrorModel<T, Trapezoid>: ErrorProcess<T, 15, Strapdown<T>>,
{
    match name {
        "mechanization" => mechanization::<T>(),
        "discretize-van-loan" => discretize::<T, _>(VanLoan),
        "discretize-first-order" => discretize::<T, _>(FirstOrder),
        "discretize-trapezoid" => discretize::<T, _>(Trapezoid),
        "propagate-van-loan" => propagate(filter::<T, _, _>(VanLoan, Joseph)),
        "propagate-first-order" => propagate(filter::<T, _, _>(FirstOrder, Joseph)),
        "propagate-trapezoid" => propagate(filter::<T, _, _>(Trapezoid, Joseph)),
        "propagate-first-order-ud" => propagate(filter::<T, _, _>(FirstOrder, Ud)),
        "propagate-first-order-sqrt" => propagate(filter::<T, _, _>(FirstOrder, SquareRoot)),
        "propagate-first-order-k10" => propagate(filter_every::<T, _, _>(FirstOrder, Joseph, 10)),
        "propagate-first-order-k10-ud" => propagate(filter_every::<T, _, _>(FirstOrder, Ud, 10)),
        "propagate-first-order-k10-sqrt" => {
            propagate(filter_every::<T, _, _>(FirstOrder, SquareRoot, 10))
        }
        "gnss-joseph" => gnss::<T, _>(Joseph),
        "gnss-ud" => gnss::<T, _>(Ud),
        "gnss-sqrt" => gnss::<T, _>(SquareRoot),
        other => panic!(
            "unknown ins3d subject {other} (one of {})",
            SUBJECTS.join(", ")
        ),
    }
}
