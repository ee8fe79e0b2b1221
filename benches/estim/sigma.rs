//! The cost of one predict + update of the sigma-point filters (SPEC.md §7.1) against the
//! EKF (the Kalman filter in the Joseph form) on the same models (issue 16).
//!
//! The models are the seeded linear ones of [`models`] at (n, m) = (3, 1), (6, 3) and
//! (15, 6): a model evaluation is then a matrix-vector product, so the figures are the
//! filters' own cost — 2n + 1 (unscented) or 2n (cubature) evaluations of f and h, the
//! moments, the Cholesky proofs — which a nonlinear model adds its evaluations to.
//!
//! Benchmark ids: `sigma/predict+update/{f64,f32}/{ekf,ukf,ckf}/n{N}m{M}`.

use super::models::{self, Model, STREAM};
use criterion::Criterion;
use estim::nalgebra::SVector;
use estim::prelude::*;
use estim::{Cubature, SigmaPointFilter, SigmaPoints, Unscented};
use std::hint::black_box;

type Process<T, const N: usize> = (DiscreteLinearSystem<T, N>, DiscreteNoise<T, N>);

fn parts<T: Real, const N: usize, const M: usize>(
    m: &Model<T, N, M>,
) -> (Process<T, N>, LinearMeasurement<T, N, M>, Estimate<T, N>) {
    (
        (
            DiscreteLinearSystem::new(m.phi).expect("Φ"),
            DiscreteNoise::new(m.q).expect("Q"),
        ),
        LinearMeasurement::new(m.h, m.r).expect("H, R"),
        Estimate::new(m.x0, m.p0).expect("P0"),
    )
}

fn bench_sigma<T: Real, S: SigmaPoints<T, N> + Copy, const N: usize, const M: usize>(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    rule: S,
    m: &Model<T, N, M>,
) {
    let (process, sensor, initial) = parts(m);
    let mut filter = SigmaPointFilter::new(rule, initial).expect("P0");
    let zs: &[SVector<T, M>] = &m.measurements;
    let mut i = 0;
    group.bench_function(
        criterion::BenchmarkId::new(name, format!("n{N}m{M}")),
        |b| {
            b.iter(|| {
                i = (i + 1) & (STREAM - 1);
                filter.predict(black_box(&process), m.dt).expect("predict");
                filter
                    .update(black_box(&sensor), black_box(&zs[i]))
                    .expect("update");
                black_box(&mut filter);
            })
        },
    );
}

fn bench_model<T: Real, const N: usize, const M: usize>(
    c: &mut Criterion,
    ty: &str,
    m: &Model<T, N, M>,
) {
    let mut group = c.benchmark_group(format!("sigma/predict+update/{ty}"));
    let (process, sensor, initial) = parts(m);
    let mut ekf = KalmanFilter::new(initial);
    let zs: &[SVector<T, M>] = &m.measurements;
    let mut i = 0;
    group.bench_function(
        criterion::BenchmarkId::new("ekf", format!("n{N}m{M}")),
        |b| {
            b.iter(|| {
                i = (i + 1) & (STREAM - 1);
                ekf.predict(black_box(&process), m.dt).expect("predict");
                ekf.update(black_box(&sensor), black_box(&zs[i]))
                    .expect("update");
                black_box(&mut ekf);
            })
        },
    );
    bench_sigma(&mut group, "ukf", Unscented::<T, N>::classic(), m);
    bench_sigma(&mut group, "ckf", Cubature::<T, N>::new(), m);
    group.finish();
}

/// (3, 1), (6, 3), (15, 6) in f64 and f32.
pub fn bench(c: &mut Criterion) {
    let ins = models::ins();
    let cv = models::constant_velocity();
    let gnss = models::gnss_ins();
    bench_model(c, "f64", &ins);
    bench_model(c, "f64", &cv);
    bench_model(c, "f64", &gnss);
    bench_model(c, "f32", &ins.cast::<f32>());
    bench_model(c, "f32", &cv.cast::<f32>());
    bench_model(c, "f32", &gnss.cast::<f32>());
}
