//! Predict, update and predict+update of one Kalman step in each covariance form, estim
//! against its textbook baselines and its peers (issue 6).
//!
//! Every implementation runs the same seeded model ([`models`]) from the same initial
//! estimate, and each update takes the next measurement of the model's pre-generated
//! stream (cycled; `black_box`ed, as are the model matrices), so nothing can be hoisted or
//! specialized on the matrices' zeros. The filter state is `black_box`ed after every
//! call, so every result is stored as a real filter stores it.
//!
//! - `estim-{joseph,ud,sqrt}`: [`KalmanFilter`] in the covariance form [`Joseph`] (the
//!   default, [`KalmanFilter::new`]), [`Ud`] or [`SquareRoot`]
//!   ([`KalmanFilter::with_form`]) with a `(DiscreteLinearSystem, DiscreteNoise)` process
//!   and a [`LinearMeasurement`], as a user writes it (dense `H`, like every peer). One
//!   generic subject, [`EstimSubject`].
//! - `estim-{joseph,ud,sqrt}-selector`: the same, with `H` declared a selector
//!   ([`LinearMeasurement::selecting`]; all three models measure states directly): the
//!   structure a model can declare, against the dense baselines.
//! - `baseline-{joseph,ud,sqrt}`: the textbook filters of [`baseline`] in the same forms
//!   ([`Baseline`], [`UdBaseline`], [`SqrtBaseline`]), and `baseline-rank2m`
//!   ([`Rank2mBaseline`]): the weak rank-2m covariance update, the cost reference of "what
//!   robustness costs". One generic subject, [`BaselineSubject`].
//! - `adskalman`: its `TransitionModelLinearNoControl::predict` and
//!   `ObservationModel::update` with `CovarianceUpdateMethod::JosephForm` (called
//!   statically, not through `KalmanFilterNoControl`'s trait objects; `default-features =
//!   false`, so no logging).
//! - `multicalc`: its const-generic `KalmanFilter` with the default Joseph update (its own
//!   matrix type; the model and stream are converted at setup).
//!
//! Benchmark ids: `kalman/{predict,update,predict+update}/{f64,f32}/{impl}/n{N}m{M}` and
//! `scaling/predict+update/f64/{estim-joseph,baseline-joseph}/{n}`.
//! `scripts/bench_ratios.py` prints the medians and ratios.

use super::baseline::{
    Baseline, ProvedBaseline, ProvedSqrtBaseline, ProvedUdBaseline, Rank2mBaseline, SqrtBaseline,
    UdBaseline,
};
use super::models::{self, Model, STREAM};
use adskalman::{CovarianceUpdateMethod, ObservationModel, TransitionModelLinearNoControl};
use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId, Criterion};
use estim::nalgebra::{Const, DimMin, SMatrix, SVector};
use estim::prelude::*;
use std::hint::black_box;

/// One filter under test, owning its model, its state and its measurement stream.
pub(crate) trait Subject<T, const M: usize> {
    /// The benchmark id's implementation name.
    const NAME: &'static str;
    /// One predict over the model's step.
    fn predict(&mut self);
    /// One update with the next measurement of the stream.
    fn update(&mut self);
}

/// The next index into a stream of [`STREAM`] entries.
#[inline(always)]
fn next(i: &mut usize) -> usize {
    *i = (*i + 1) & (STREAM - 1);
    *i
}

// --- estim ----------------------------------------------------------------------------

/// estim in the covariance form `F`, as a user writes it (dense `H`).
pub(crate) struct EstimSubject<F: CovarianceForm, T: Real, const N: usize, const M: usize> {
    kf: KalmanFilter<T, N, F>,
    process: (DiscreteLinearSystem<T, N>, DiscreteNoise<T, N>),
    sensor: LinearMeasurement<T, N, M>,
    dt: T,
    zs: Vec<SVector<T, M>>,
    i: usize,
}

impl<F: CovarianceForm, T: Real, const N: usize, const M: usize> EstimSubject<F, T, N, M> {
    pub(crate) fn new(m: &Model<T, N, M>) -> Self {
        Self::with_sensor(m, LinearMeasurement::new(m.h, m.r).expect("H, R"))
    }

    fn with_sensor(m: &Model<T, N, M>, sensor: LinearMeasurement<T, N, M>) -> Self {
        let estimate = Estimate::new(m.x0, m.p0).expect("P0");
        Self {
            kf: KalmanFilter::with_form(F::default(), estimate).expect("P0 in the form"),
            process: (
                DiscreteLinearSystem::new(m.phi).expect("Φ"),
                DiscreteNoise::new(m.q).expect("Q"),
            ),
            sensor,
            dt: m.dt,
            zs: m.measurements.clone(),
            i: 0,
        }
    }
}

impl<F: CovarianceForm, T: Real, const N: usize, const M: usize> Subject<T, M>
    for EstimSubject<F, T, N, M>
{
    const NAME: &'static str = match F::KIND {
        FormKind::Joseph => "estim-joseph",
        FormKind::Ud => "estim-ud",
        FormKind::SquareRoot => "estim-sqrt",
    };
    #[inline(always)]
    fn predict(&mut self) {
        self.kf
            .predict(black_box(&self.process), black_box(self.dt))
            .expect("estim predict");
    }
    #[inline(always)]
    fn update(&mut self) {
        let z = black_box(&self.zs[next(&mut self.i)]);
        black_box(
            self.kf
                .update(black_box(&self.sensor), z)
                .expect("estim update"),
        );
    }
}

/// The states a selector `H` measures (each row a row of the identity), or `None`.
pub(crate) fn selected_states<T: Real, const N: usize, const M: usize>(
    h: &SMatrix<T, M, N>,
) -> Option<[usize; M]> {
    let mut states = [0; M];
    for (j, state) in states.iter_mut().enumerate() {
        let ones: Vec<usize> = (0..N).filter(|&k| h[(j, k)] == T::one()).collect();
        let zeros = (0..N).filter(|&k| h[(j, k)] == T::zero()).count();
        if ones.len() != 1 || zeros != N - 1 {
            return None;
        }
        *state = ones[0];
    }
    Some(states)
}

/// estim in the form `F` with the same model, its `H` declared a selector
/// ([`LinearMeasurement::selecting`]): the structure a user declares, against the dense
/// peers.
pub(crate) struct EstimSelectorSubject<F: CovarianceForm, T: Real, const N: usize, const M: usize>(
    EstimSubject<F, T, N, M>,
);

impl<F: CovarianceForm, T: Real, const N: usize, const M: usize> EstimSelectorSubject<F, T, N, M> {
    /// `None` when the model's `H` is not a selector.
    pub(crate) fn new(m: &Model<T, N, M>) -> Option<Self> {
        let states = selected_states(&m.h)?;
        let sensor = LinearMeasurement::selecting(states, m.r).expect("selector, R");
        Some(Self(EstimSubject::with_sensor(m, sensor)))
    }
}

impl<F: CovarianceForm, T: Real, const N: usize, const M: usize> Subject<T, M>
    for EstimSelectorSubject<F, T, N, M>
{
    const NAME: &'static str = match F::KIND {
        FormKind::Joseph => "estim-joseph-selector",
        FormKind::Ud => "estim-ud-selector",
        FormKind::SquareRoot => "estim-sqrt-selector",
    };
    #[inline(always)]
    fn predict(&mut self) {
        self.0.predict();
    }
    #[inline(always)]
    fn update(&mut self) {
        self.0.update();
    }
}

// --- the textbook baselines -------------------------------------------------------------

/// The common shape of the filters of [`baseline`]: `new(x, P)`, `predict(Φ, Q)`,
/// `update(H, R, z) -> Option<NIS>`.
pub(crate) trait Textbook<T, const N: usize> {
    /// The benchmark id's implementation name.
    const NAME: &'static str;
    fn start(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self;
    fn step_predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>);
    fn step_update<const M: usize>(
        &mut self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        z: &SVector<T, M>,
    ) -> Option<T>;
}

macro_rules! textbook {
    ($($filter:ident => $name:literal),* $(,)?) => {$(
        impl<T: Real, const N: usize> Textbook<T, N> for $filter<T, N> {
            const NAME: &'static str = $name;
            #[inline(always)]
            fn start(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
                $filter::new(x, p)
            }
            #[inline(always)]
            fn step_predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
                self.predict(phi, q);
            }
            #[inline(always)]
            fn step_update<const M: usize>(
                &mut self,
                h: &SMatrix<T, M, N>,
                r: &SMatrix<T, M, M>,
                z: &SVector<T, M>,
            ) -> Option<T> {
                self.update(h, r, z)
            }
        }
    )*};
}

/// The baselines with their pivot proof (CJP, CUP, CSP): a refused step would make the
/// benchmark compare unlike work, so it is a panic.
macro_rules! proved {
    ($($filter:ident => $name:literal),* $(,)?) => {$(
        impl<T: Real, const N: usize> Textbook<T, N> for $filter<T, N> {
            const NAME: &'static str = $name;
            #[inline(always)]
            fn start(x: SVector<T, N>, p: SMatrix<T, N, N>) -> Self {
                $filter::new(x, p)
            }
            #[inline(always)]
            fn step_predict(&mut self, phi: &SMatrix<T, N, N>, q: &SMatrix<T, N, N>) {
                assert!(self.predict(phi, q), concat!($name, " refused P⁻"));
            }
            #[inline(always)]
            fn step_update<const M: usize>(
                &mut self,
                h: &SMatrix<T, M, N>,
                r: &SMatrix<T, M, M>,
                z: &SVector<T, M>,
            ) -> Option<T> {
                self.update(h, r, z)
            }
        }
    )*};
}

proved! {
    ProvedBaseline => "baseline-joseph-proof",
    ProvedUdBaseline => "baseline-ud-proof",
    ProvedSqrtBaseline => "baseline-sqrt-proof",
}

textbook! {
    Baseline => "baseline-joseph",
    UdBaseline => "baseline-ud",
    SqrtBaseline => "baseline-sqrt",
    Rank2mBaseline => "baseline-rank2m",
}

/// One of the textbook filters `B` on the model.
pub(crate) struct BaselineSubject<B, T, const N: usize, const M: usize> {
    filter: B,
    model: Model<T, N, M>,
    i: usize,
}

impl<B: Textbook<T, N>, T: Real, const N: usize, const M: usize> BaselineSubject<B, T, N, M> {
    pub(crate) fn new(m: &Model<T, N, M>) -> Self {
        Self {
            filter: B::start(m.x0, m.p0),
            model: m.clone(),
            i: 0,
        }
    }
}

impl<B: Textbook<T, N>, T: Real, const N: usize, const M: usize> Subject<T, M>
    for BaselineSubject<B, T, N, M>
{
    const NAME: &'static str = B::NAME;
    #[inline(always)]
    fn predict(&mut self) {
        let m = black_box(&self.model);
        self.filter.step_predict(&m.phi, &m.q);
    }
    #[inline(always)]
    fn update(&mut self) {
        let m = black_box(&self.model);
        let z = black_box(&m.measurements[next(&mut self.i)]);
        black_box(
            self.filter
                .step_update(&m.h, &m.r, z)
                .expect("baseline update"),
        );
    }
}

/// The subjects by form: estim and its textbook baseline in each covariance form.
pub(crate) type EstimJoseph<T, const N: usize, const M: usize> = EstimSubject<Joseph, T, N, M>;
pub(crate) type EstimUd<T, const N: usize, const M: usize> = EstimSubject<Ud, T, N, M>;
pub(crate) type EstimSqrt<T, const N: usize, const M: usize> = EstimSubject<SquareRoot, T, N, M>;
pub(crate) type BaselineJoseph<T, const N: usize, const M: usize> =
    BaselineSubject<Baseline<T, N>, T, N, M>;
pub(crate) type BaselineJosephProof<T, const N: usize, const M: usize> =
    BaselineSubject<ProvedBaseline<T, N>, T, N, M>;
pub(crate) type BaselineUd<T, const N: usize, const M: usize> =
    BaselineSubject<UdBaseline<T, N>, T, N, M>;
pub(crate) type BaselineUdProof<T, const N: usize, const M: usize> =
    BaselineSubject<ProvedUdBaseline<T, N>, T, N, M>;
pub(crate) type BaselineSqrtProof<T, const N: usize, const M: usize> =
    BaselineSubject<ProvedSqrtBaseline<T, N>, T, N, M>;
pub(crate) type BaselineSqrt<T, const N: usize, const M: usize> =
    BaselineSubject<SqrtBaseline<T, N>, T, N, M>;
pub(crate) type BaselineRank2m<T, const N: usize, const M: usize> =
    BaselineSubject<Rank2mBaseline<T, N>, T, N, M>;

// --- adskalman --------------------------------------------------------------------------

struct AdsProcess<T: Real, const N: usize> {
    f: SMatrix<T, N, N>,
    ft: SMatrix<T, N, N>,
    q: SMatrix<T, N, N>,
}

impl<T: Real, const N: usize> TransitionModelLinearNoControl<T, Const<N>> for AdsProcess<T, N> {
    fn F(&self) -> &SMatrix<T, N, N> {
        &self.f
    }
    fn FT(&self) -> &SMatrix<T, N, N> {
        &self.ft
    }
    fn Q(&self) -> &SMatrix<T, N, N> {
        &self.q
    }
}

struct AdsSensor<T: Real, const N: usize, const M: usize> {
    h: SMatrix<T, M, N>,
    ht: SMatrix<T, N, M>,
    r: SMatrix<T, M, M>,
}

impl<T: Real, const N: usize, const M: usize> ObservationModel<T, Const<N>, Const<M>>
    for AdsSensor<T, N, M>
where
    Const<M>: DimMin<Const<M>, Output = Const<M>>,
{
    fn H(&self) -> &SMatrix<T, M, N> {
        &self.h
    }
    fn HT(&self) -> &SMatrix<T, N, M> {
        &self.ht
    }
    fn R(&self) -> &SMatrix<T, M, M> {
        &self.r
    }
}

pub(crate) struct AdsSubject<T: Real, const N: usize, const M: usize> {
    process: AdsProcess<T, N>,
    sensor: AdsSensor<T, N, M>,
    estimate: adskalman::StateAndCovariance<T, Const<N>>,
    zs: Vec<SVector<T, M>>,
    i: usize,
}

impl<T: Real, const N: usize, const M: usize> AdsSubject<T, N, M> {
    pub(crate) fn new(m: &Model<T, N, M>) -> Self {
        Self {
            process: AdsProcess {
                f: m.phi,
                ft: m.phi.transpose(),
                q: m.q,
            },
            sensor: AdsSensor {
                h: m.h,
                ht: m.h.transpose(),
                r: m.r,
            },
            estimate: adskalman::StateAndCovariance::new(m.x0, m.p0),
            zs: m.measurements.clone(),
            i: 0,
        }
    }
}

impl<T: Real, const N: usize, const M: usize> Subject<T, M> for AdsSubject<T, N, M>
where
    Const<M>: DimMin<Const<M>, Output = Const<M>>,
{
    const NAME: &'static str = "adskalman";
    #[inline(always)]
    fn predict(&mut self) {
        self.estimate = black_box(&self.process).predict(&self.estimate);
    }
    #[inline(always)]
    fn update(&mut self) {
        let z = black_box(&self.zs[next(&mut self.i)]);
        self.estimate = black_box(&self.sensor)
            .update(&self.estimate, z, CovarianceUpdateMethod::JosephForm)
            .expect("adskalman update");
    }
}

// --- multicalc --------------------------------------------------------------------------

pub(crate) struct MulticalcSubject<T, const N: usize, const M: usize> {
    kf: multicalc::estimation::KalmanFilter<N, M, T>,
    zs: Vec<multicalc::Vector<M, T>>,
    i: usize,
}

fn to_multicalc<T: Real + multicalc::Numeric, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
) -> multicalc::Matrix<R, C, T> {
    multicalc::Matrix::from_fn(|i, j| a[(i, j)])
}

impl<T: Real + multicalc::Numeric, const N: usize, const M: usize> MulticalcSubject<T, N, M> {
    pub(crate) fn new(m: &Model<T, N, M>) -> Self {
        let model = multicalc::estimation::KalmanModel {
            state_transition: to_multicalc(&m.phi),
            measurement_model: to_multicalc(&m.h),
            process_noise: to_multicalc(&m.q),
            measurement_noise: to_multicalc(&m.r),
        };
        let x0 = multicalc::Vector::new(core::array::from_fn(|i| m.x0[i]));
        Self {
            kf: multicalc::estimation::KalmanFilter::new(x0, to_multicalc(&m.p0), model),
            zs: m
                .measurements
                .iter()
                .map(|z| multicalc::Vector::new(core::array::from_fn(|i| z[i])))
                .collect(),
            i: 0,
        }
    }
}

impl<T: Real + multicalc::Numeric, const N: usize, const M: usize> Subject<T, M>
    for MulticalcSubject<T, N, M>
{
    const NAME: &'static str = "multicalc";
    #[inline(always)]
    fn predict(&mut self) {
        black_box(&mut self.kf).predict();
    }
    #[inline(always)]
    fn update(&mut self) {
        let z = *black_box(&self.zs[next(&mut self.i)]);
        black_box(&mut self.kf).update(z).expect("multicalc update");
    }
}

// --- the benchmarks ---------------------------------------------------------------------

/// Which calls one iteration makes.
#[derive(Clone, Copy)]
enum Op {
    Predict,
    Update,
    PredictUpdate,
}

impl Op {
    const ALL: [Op; 3] = [Op::Predict, Op::Update, Op::PredictUpdate];
    fn name(self) -> &'static str {
        match self {
            Op::Predict => "predict",
            Op::Update => "update",
            Op::PredictUpdate => "predict+update",
        }
    }
}

/// Benchmarks `subject` for `op` in `group` as `S::NAME`/`param`.
fn bench_subject<T, S: Subject<T, M>, const M: usize>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    param: &str,
    op: Op,
    subject: S,
) {
    bench_op(group, S::NAME, param, op, subject);
}

/// Benchmarks predict+update of `subject` in `group` as `name`/`param` (the sigma-point
/// group, whose ids name the Kalman filter `ekf`).
pub(crate) fn bench_subject_as<T, S: Subject<T, M>, const M: usize>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    param: &str,
    subject: S,
) {
    bench_op(group, name, param, Op::PredictUpdate, subject);
}

/// Benchmarks `subject` for `op` in `group` as `name`/`param`.
fn bench_op<T, S: Subject<T, M>, const M: usize>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    param: &str,
    op: Op,
    mut subject: S,
) {
    let id = BenchmarkId::new(name, param);
    match op {
        Op::Predict => group.bench_function(id, |b| {
            b.iter(|| {
                subject.predict();
                black_box(&mut subject);
            })
        }),
        Op::Update => group.bench_function(id, |b| {
            b.iter(|| {
                subject.update();
                black_box(&mut subject);
            })
        }),
        Op::PredictUpdate => group.bench_function(id, |b| {
            b.iter(|| {
                subject.predict();
                subject.update();
                black_box(&mut subject);
            })
        }),
    };
}

/// Benchmarks the selector subject in the form `F` when the model's `H` is a selector.
fn bench_selector<F: CovarianceForm, T: Real, const N: usize, const M: usize>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    param: &str,
    op: Op,
    model: &Model<T, N, M>,
) {
    if let Some(subject) = EstimSelectorSubject::<F, T, N, M>::new(model) {
        bench_subject(group, param, op, subject);
    }
}

/// Every implementation, all three operations, for one model in scalar `T`.
fn bench_case<T, const N: usize, const M: usize>(
    c: &mut Criterion,
    ty: &str,
    model: &Model<T, N, M>,
) where
    T: Real + multicalc::Numeric,
    Const<M>: DimMin<Const<M>, Output = Const<M>>,
{
    let param = format!("n{N}m{M}");
    for op in Op::ALL {
        let mut group = c.benchmark_group(format!("kalman/{}/{ty}", op.name()));
        let g = &mut group;
        bench_subject(g, &param, op, EstimJoseph::new(model));
        bench_selector::<Joseph, _, N, M>(g, &param, op, model);
        bench_subject(g, &param, op, EstimUd::new(model));
        bench_selector::<Ud, _, N, M>(g, &param, op, model);
        bench_subject(g, &param, op, EstimSqrt::new(model));
        bench_selector::<SquareRoot, _, N, M>(g, &param, op, model);
        bench_subject(g, &param, op, BaselineJoseph::new(model));
        bench_subject(g, &param, op, BaselineJosephProof::new(model));
        bench_subject(g, &param, op, BaselineUd::new(model));
        bench_subject(g, &param, op, BaselineUdProof::new(model));
        bench_subject(g, &param, op, BaselineSqrt::new(model));
        bench_subject(g, &param, op, BaselineSqrtProof::new(model));
        bench_subject(g, &param, op, BaselineRank2m::new(model));
        bench_subject(g, &param, op, AdsSubject::new(model));
        bench_subject(g, &param, op, MulticalcSubject::new(model));
        group.finish();
    }
}

/// The scaling series: predict+update of estim and the baseline in the Joseph form on the
/// random (n, m) model, f64.
fn bench_scaling<const N: usize, const M: usize>(group: &mut BenchmarkGroup<'_, WallTime>) {
    let model = models::random::<N, M>(0x5ca1_0000 + N as u64);
    let param = N.to_string();
    bench_subject(group, &param, Op::PredictUpdate, EstimJoseph::new(&model));
    bench_subject(
        group,
        &param,
        Op::PredictUpdate,
        BaselineJoseph::new(&model),
    );
}

/// The (3, 1), (6, 3), (15, 6) and dense-H (6, 2) cases in f64 and f32, then the scaling series
/// n = 3, 6, 9, 12, 15, 24 with m = ⌈n/3⌉.
pub fn bench(c: &mut Criterion) {
    let ins = models::ins();
    let cv = models::constant_velocity();
    let gnss = models::gnss_ins();
    bench_case::<f64, 3, 1>(c, "f64", &ins);
    bench_case::<f64, 6, 3>(c, "f64", &cv);
    bench_case::<f64, 15, 6>(c, "f64", &gnss);
    let dense = models::dense_h();
    bench_case::<f64, 6, 2>(c, "f64", &dense);
    bench_case::<f32, 3, 1>(c, "f32", &ins.cast());
    bench_case::<f32, 6, 3>(c, "f32", &cv.cast());
    bench_case::<f32, 15, 6>(c, "f32", &gnss.cast());
    bench_case::<f32, 6, 2>(c, "f32", &dense.cast());
    let mut group = c.benchmark_group("scaling/predict+update/f64");
    bench_scaling::<3, 1>(&mut group);
    bench_scaling::<6, 2>(&mut group);
    bench_scaling::<9, 3>(&mut group);
    bench_scaling::<12, 4>(&mut group);
    bench_scaling::<15, 5>(&mut group);
    bench_scaling::<24, 8>(&mut group);
    group.finish();
}
