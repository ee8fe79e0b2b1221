//! The filter with a bounded history (late, out-of-order and multi-rate measurements) and its
//! fixed-lag smoother: the history equals the filter that received every measurement in time
//! order, for the Kalman filter (EKF, a range–bearing radar) in every covariance form and the
//! sigma-point filters, in f64 (to 1e-12) and f32; the fixed-lag estimate equals the
//! fixed-interval smoother's on the same window (to 1e-10); refusals name the quantity and
//! leave the history bit for bit as it was (proptest).

use estim::core::history::{History, Measured, Observation, Placement, PredictRecorded};
use estim::core::{
    ContinuousLinearSystem, ContinuousNoise, Cubature, DenseCovariance, Error, Estimate,
    ForwardPass, GaussHermite, Joseph, KalmanFilter, LinearMeasurement, Quantity, Real,
    SigmaPointFilter, SigmaPointForm, SigmaPointForwardPass, SigmaPoints, SquareRoot, Ud,
    Unscented, VanLoan, rts_smooth, sigma_point_rts_smooth,
};
use estim::models::RangeBearingRadar;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2, Vector4};
use proptest::prelude::*;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The step of the grid (exact in binary, so every time below is exact).
const DT: f64 = 0.125;
/// Grid steps of a run.
const STEPS: usize = 48;
/// Steps held: the longest delay (1 s, 8 steps) plus the steps its window's off-grid
/// measurements split off, with margin.
const K: usize = 40;
/// Measurements a step holds.
const MZ: usize = 6;

type Process<T> = (
    ContinuousLinearSystem<T, 4, 2>,
    ContinuousNoise<T, 4, 2>,
    VanLoan,
);

/// Planar constant velocity driven by a known acceleration $u$ and white acceleration noise
/// ($\dot p = v$, $\dot v = u + w$), discretized exactly (Van Loan) for any step.
fn process<T: Real>() -> Process<T> {
    let mut f = SMatrix::<T, 4, 4>::zeros();
    f[(0, 2)] = T::one();
    f[(1, 3)] = T::one();
    let mut g = SMatrix::<T, 4, 2>::zeros();
    g[(2, 0)] = T::one();
    g[(3, 1)] = T::one();
    (
        ContinuousLinearSystem::with_input(f, g).unwrap(),
        ContinuousNoise::new(g, Matrix2::identity() * T::lit(0.05)).unwrap(),
        VanLoan,
    )
}

/// The sensors: a position fix and a range–bearing radar (nonlinear: the EKF linearizes it,
/// the sigma-point filters transform it).
#[derive(Debug, Clone, PartialEq)]
enum Sensor<T: Real> {
    Position(Measured<LinearMeasurement<T, 4, 2>, T, 2>),
    Radar(Measured<RangeBearingRadar<T>, T, 2>),
}

impl<T: Real, Flt> Observation<Flt> for Sensor<T>
where
    Measured<LinearMeasurement<T, 4, 2>, T, 2>: Observation<Flt>,
    Measured<RangeBearingRadar<T>, T, 2>: Observation<Flt>,
{
    fn validate(&self) -> Result<(), Error> {
        match self {
            Sensor::Position(m) => Observation::<Flt>::validate(m),
            Sensor::Radar(m) => Observation::<Flt>::validate(m),
        }
    }
    fn apply(&self, filter: &mut Flt) -> Result<(), Error> {
        match self {
            Sensor::Position(m) => m.apply(filter),
            Sensor::Radar(m) => m.apply(filter),
        }
    }
}

impl<T: Real> From<Measured<LinearMeasurement<T, 4, 2>, T, 2>> for Sensor<T> {
    fn from(m: Measured<LinearMeasurement<T, 4, 2>, T, 2>) -> Self {
        Sensor::Position(m)
    }
}

fn position_model<T: Real>() -> LinearMeasurement<T, 4, 2> {
    let mut h = SMatrix::<T, 2, 4>::zeros();
    h[(0, 0)] = T::one();
    h[(1, 1)] = T::one();
    LinearMeasurement::new(h, Matrix2::identity() * T::lit(0.3)).unwrap()
}

fn radar<T: Real>() -> RangeBearingRadar<T> {
    RangeBearingRadar::new(
        Vector2::new(T::lit(-40.0), T::lit(-30.0)),
        T::lit(0.5),
        T::lit(0.01),
    )
    .unwrap()
}

fn lit<T: Real, const R: usize>(v: SVector<f64, R>) -> SVector<T, R> {
    v.map(T::lit)
}

/// A measurement of the run: valid at `time`, arriving at `arrival`.
#[derive(Debug, Clone)]
struct Event<T: Real> {
    time: f64,
    arrival: f64,
    sensor: Sensor<T>,
}

/// A run: the inputs of the grid steps and the measurements, positions every 3 steps on the
/// grid or a random fraction of a step off it, radar at random times; delays uniform in
/// [0, 1] s; in the order the filter receives them (by arrival, then shuffled among those
/// received at one step).
struct Run<T: Real> {
    inputs: Vec<SVector<T, 2>>,
    events: Vec<Event<T>>,
}

fn run<T: Real>(seed: u64) -> Run<T> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inputs: Vec<SVector<T, 2>> = (0..STEPS)
        .map(|_| {
            lit(Vector2::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ))
        })
        .collect();
    let end = STEPS as f64 * DT;
    let mut events = Vec::new();
    let mut k = 0;
    while (k as f64) * DT < end {
        // Off the grid by a multiple of 1/64 of a step (exact), or on it.
        let off = if rng.random_bool(0.5) {
            0.0
        } else {
            f64::from(rng.random_range(1..64u32)) / 64.0 * DT
        };
        let time = (k as f64) * DT + off;
        if time <= end {
            let z = Vector2::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
            events.push(Event {
                time,
                arrival: time + rng.random_range(0.0..1.0),
                sensor: Sensor::Position(Measured::new(position_model(), lit(z))),
            });
        }
        k += 3;
    }
    for _ in 0..24 {
        let time = f64::from(rng.random_range(0..(STEPS as u32 * 8))) / 8.0 * DT;
        let z = Vector2::new(rng.random_range(45.0..55.0), rng.random_range(0.55..0.75));
        events.push(Event {
            time,
            arrival: time + rng.random_range(0.0..1.0),
            sensor: Sensor::Radar(Measured::new(radar(), lit(z))),
        });
        // A duplicate now and then: the same time, another value.
        if rng.random_bool(0.2) {
            events.push(Event {
                time,
                arrival: time + rng.random_range(0.0..1.0),
                sensor: Sensor::Position(Measured::new(position_model(), lit(z * 0.1))),
            });
        }
    }
    events.sort_by(|a, b| a.arrival.total_cmp(&b.arrival));
    // Shuffle among the measurements received at one step.
    let mut i = 0;
    while i < events.len() {
        let step = (events[i].arrival / DT).ceil();
        let mut j = i;
        while j < events.len() && (events[j].arrival / DT).ceil() == step {
            j += 1;
        }
        events[i..j].shuffle(&mut rng);
        i = j;
    }
    Run { inputs, events }
}

fn initial<T: Real>() -> Estimate<T, 4> {
    Estimate::new(
        lit(Vector4::new(0.0, 0.0, 1.0, 0.5)),
        SMatrix::<T, 4, 4>::from_diagonal(&lit(Vector4::new(4.0, 4.0, 1.0, 1.0))),
    )
    .unwrap()
}

/// The filter as a plain loop drives it (the reference: no history, measurements in time
/// order).
trait Plain<T: Real>: Clone {
    fn step(&mut self, u: &SVector<T, 2>, dt: T);
    fn apply(&mut self, s: &Sensor<T>);
    fn now(&self) -> T;
    fn est(&self) -> Estimate<T, 4>;
}

impl<T: Real, F: estim::core::CovarianceForm> Plain<T> for KalmanFilter<T, 4, F> {
    fn step(&mut self, u: &SVector<T, 2>, dt: T) {
        self.predict_with(&process::<T>(), u, dt).unwrap();
    }
    fn apply(&mut self, s: &Sensor<T>) {
        match s {
            Sensor::Position(m) => self.update(&m.model, &m.z).map(|_| ()),
            Sensor::Radar(m) => self.update(&m.model, &m.z).map(|_| ()),
        }
        .unwrap();
    }
    fn now(&self) -> T {
        self.time()
    }
    fn est(&self) -> Estimate<T, 4> {
        self.estimate()
    }
}

impl<T: Real, S: SigmaPoints<T, 4> + Clone, F: SigmaPointForm> Plain<T>
    for SigmaPointFilter<T, 4, S, F>
{
    fn step(&mut self, u: &SVector<T, 2>, dt: T) {
        self.predict_with(&process::<T>(), u, dt).unwrap();
    }
    fn apply(&mut self, s: &Sensor<T>) {
        match s {
            Sensor::Position(m) => self.update(&m.model, &m.z).map(|_| ()),
            Sensor::Radar(m) => self.update(&m.model, &m.z).map(|_| ()),
        }
        .unwrap();
    }
    fn now(&self) -> T {
        self.time()
    }
    fn est(&self) -> Estimate<T, 4> {
        self.estimate()
    }
}

/// The reference: every measurement in order of its time of validity (arrival order among
/// equal times), the filter predicted to it when it falls between grid steps (exact
/// placement) — or applied at the nearest grid step. Returns the estimate after the
/// measurements at every time the history holds a step for.
fn reference<T: Real, Flt: Plain<T>>(
    mut filter: Flt,
    run: &Run<T>,
    placement: Placement,
) -> Vec<(f64, Estimate<T, 4>)> {
    let mut events: Vec<(f64, f64, usize, &Sensor<T>)> = run
        .events
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let time = match placement {
                Placement::Exact => e.time,
                // The nearest grid step, the earlier on a tie.
                Placement::Nearest => {
                    let k = (e.time / DT).floor();
                    let f = e.time / DT - k;
                    (if f > 0.5 { k + 1.0 } else { k }) * DT
                }
            };
            (time, e.time, i, &e.sensor)
        })
        .collect();
    // At one step: in order of the times of validity, then of arrival (the history's
    // order; the EKF's and sigma-point updates of the radar do not commute).
    events.sort_by(|a, b| {
        a.0.total_cmp(&b.0)
            .then(a.1.total_cmp(&b.1))
            .then(a.2.cmp(&b.2))
    });
    let mut out = Vec::new();
    let mut next = 0;
    let mut now = 0.0;
    let apply_at = |filter: &mut Flt, next: &mut usize, t: f64| {
        while *next < events.len() && events[*next].0 == t {
            filter.apply(events[*next].3);
            *next += 1;
        }
    };
    apply_at(&mut filter, &mut next, 0.0);
    out.push((0.0, filter.est()));
    for (k, u) in run.inputs.iter().enumerate() {
        let end = (k + 1) as f64 * DT;
        while next < events.len() && events[next].0 < end {
            let t = events[next].0;
            filter.step(u, T::lit(t - now));
            now = t;
            apply_at(&mut filter, &mut next, t);
            out.push((t, filter.est()));
        }
        filter.step(u, T::lit(end - now));
        now = end;
        apply_at(&mut filter, &mut next, end);
        out.push((end, filter.est()));
        let _ = filter.now();
    }
    out
}

/// The history driven as the run delivers: at each grid step a predict, then the
/// measurements received by then, in their (shuffled) order.
fn history<T, Flt>(
    filter: Flt,
    run: &Run<T>,
    placement: Placement,
) -> History<T, 4, Flt, Process<T>, SVector<T, 2>, Sensor<T>, K, MZ>
where
    T: Real,
    Flt: PredictRecorded<T, 4, SVector<T, 4>, Process<T>, SVector<T, 2>>,
    Sensor<T>: Observation<Flt>,
{
    let mut h = History::new(filter, process::<T>()).with_placement(placement);
    let mut next = 0;
    let deliver = |h: &mut History<_, 4, Flt, _, _, _, K, MZ>, next: &mut usize, now: f64| {
        while *next < run.events.len() && run.events[*next].arrival <= now {
            let e = &run.events[*next];
            h.update_at_with(T::lit(e.time), e.sensor.clone(), placement)
                .unwrap();
            *next += 1;
        }
    };
    deliver(&mut h, &mut next, 0.0);
    for (k, u) in run.inputs.iter().enumerate() {
        h.predict(*u, T::lit(DT)).unwrap();
        deliver(&mut h, &mut next, (k + 1) as f64 * DT);
    }
    // The last ones arrive after the end: deliver them at the end.
    deliver(&mut h, &mut next, f64::INFINITY);
    h
}

/// The largest relative differences (state, covariance) between the history's steps (and its
/// current estimate) and the reference at the same times.
fn compare<T, Flt>(
    h: &History<T, 4, Flt, Process<T>, SVector<T, 2>, Sensor<T>, K, MZ>,
    reference: &[(f64, Estimate<T, 4>)],
) -> (f64, f64)
where
    T: Real,
    Flt: PredictRecorded<T, 4, SVector<T, 4>, Process<T>, SVector<T, 2>>,
    Sensor<T>: Observation<Flt>,
{
    let mut worst = (0.0f64, 0.0f64);
    let mut seen = 0;
    let mut check = |t: f64, e: &Estimate<T, 4>| {
        let r = reference
            .iter()
            .rev()
            .find(|(tr, _)| *tr == t)
            .unwrap_or_else(|| panic!("no reference at t = {t}"));
        let dx = (e.state() - r.1.state()).amax().to_f64() / (1.0 + r.1.state().amax().to_f64());
        let dp =
            (e.covariance() - r.1.covariance()).amax().to_f64() / r.1.covariance().amax().to_f64();
        worst = (worst.0.max(dx), worst.1.max(dp));
        seen += 1;
    };
    for (t, rec) in h.records() {
        check(t.to_f64(), &Flt::filtered(rec));
    }
    check(h.time().to_f64(), &h.estimate());
    assert!(seen > K / 2, "only {seen} steps compared");
    worst
}

fn equal_to_time_order<T, Flt>(name: &str, filter: Flt, tolerance: f64)
where
    T: Real,
    Flt: PredictRecorded<T, 4, SVector<T, 4>, Process<T>, SVector<T, 2>> + Plain<T>,
    Sensor<T>: Observation<Flt>,
{
    for placement in [Placement::Exact, Placement::Nearest] {
        let mut worst = (0.0f64, 0.0f64);
        for seed in 0..6 {
            let r = run::<T>(seed);
            let h = history(filter.clone(), &r, placement);
            let reference = reference(filter.clone(), &r, placement);
            let (dx, dp) = compare(&h, &reference);
            worst = (worst.0.max(dx), worst.1.max(dp));
        }
        eprintln!(
            "history = time order, {name}, {placement:?}: state {:.1e}, covariance {:.1e} (relative)",
            worst.0, worst.1
        );
        assert!(
            worst.0 <= tolerance && worst.1 <= tolerance,
            "{name} {placement:?}: {worst:?} above {tolerance:e}"
        );
    }
}

/// f64: to 1e-12 (relative), every covariance form and sigma-point rule and form.
#[test]
fn the_history_equals_the_filter_in_time_order_f64() {
    let e = initial::<f64>();
    equal_to_time_order(
        "Kalman/Joseph",
        KalmanFilter::with_form(Joseph, e).unwrap(),
        1e-12,
    );
    equal_to_time_order("Kalman/UD", KalmanFilter::with_form(Ud, e).unwrap(), 1e-12);
    equal_to_time_order(
        "Kalman/sqrt",
        KalmanFilter::with_form(SquareRoot, e).unwrap(),
        1e-12,
    );
    let ukf = |form| SigmaPointFilter::with_form(form, Unscented::default(), e).unwrap();
    equal_to_time_order("UKF/dense", ukf(DenseCovariance), 1e-12);
    equal_to_time_order(
        "UKF/sqrt",
        SigmaPointFilter::with_form(SquareRoot, Unscented::default(), e).unwrap(),
        1e-12,
    );
    equal_to_time_order(
        "CKF/sqrt",
        SigmaPointFilter::with_form(SquareRoot, Cubature::new(), e).unwrap(),
        1e-12,
    );
    equal_to_time_order(
        "GHKF/dense",
        SigmaPointFilter::new(GaussHermite::new(3).unwrap(), e).unwrap(),
        1e-12,
    );
}

/// f32: the same runs to 1e-5 relative (~80 ε). The history and the reference run the same
/// operations in the same order; what differs is where the dense sigma-point form rebuilds its
/// covariance from the factor (about one ulp: 1.1e-7 was the largest seen), so the bound leaves
/// room for another platform's math library, not for a different computation.
#[test]
fn the_history_equals_the_filter_in_time_order_f32() {
    let e = initial::<f32>();
    let tol = 1e-5;
    equal_to_time_order(
        "Kalman/Joseph f32",
        KalmanFilter::with_form(Joseph, e).unwrap(),
        tol,
    );
    equal_to_time_order(
        "Kalman/UD f32",
        KalmanFilter::with_form(Ud, e).unwrap(),
        tol,
    );
    equal_to_time_order(
        "Kalman/sqrt f32",
        KalmanFilter::with_form(SquareRoot, e).unwrap(),
        tol,
    );
    equal_to_time_order(
        "UKF/sqrt f32",
        SigmaPointFilter::with_form(SquareRoot, Unscented::default(), e).unwrap(),
        tol,
    );
    equal_to_time_order(
        "CKF/dense f32",
        SigmaPointFilter::new(Cubature::new(), e).unwrap(),
        tol,
    );
}

/// In-time measurements on the grid at every step `k ≥ L`: the fixed-lag estimate
/// $\hat x_{k-L|k}$ equals the fixed-interval smoother over the whole run so far (a
/// [`ForwardPass`] / [`SigmaPointForwardPass`] recorder and [`rts_smooth`]), at $k - L$, to
/// 1e-10.
#[test]
fn the_fixed_lag_smoother_equals_the_fixed_interval_smoother_on_its_window() {
    let e = initial::<f64>();
    let r = run::<f64>(11);
    let on_grid = |k: usize| -> Option<&Sensor<f64>> { r.events.get(k).map(|e| &e.sensor) };
    const L: usize = 6;
    let mut worst = 0.0f64;
    macro_rules! kalman {
        ($form:expr) => {{
            let mut h: History<f64, 4, _, _, _, Sensor<f64>, K, MZ> =
                History::new(KalmanFilter::with_form($form, e).unwrap(), process::<f64>());
            let mut pass = ForwardPass::new(KalmanFilter::with_form($form, e).unwrap());
            for (k, u) in r.inputs.iter().enumerate() {
                h.predict(*u, DT).unwrap();
                pass.predict_with(&process::<f64>(), u, DT).unwrap();
                if let Some(s) = on_grid(k) {
                    h.update(s.clone()).unwrap();
                    match s {
                        Sensor::Position(m) => pass.update(&m.model, &m.z).map(|_| ()),
                        Sensor::Radar(m) => pass.update(&m.model, &m.z).map(|_| ()),
                    }
                    .unwrap();
                }
                if k + 1 >= L {
                    let (t, lagged) = h.fixed_lag(L).unwrap();
                    let full = rts_smooth(&pass.clone().into_records()).unwrap();
                    let i = k + 1 - L;
                    assert_eq!(t, i as f64 * DT);
                    worst = worst.max(relative(&lagged, &full[i]));
                }
            }
        }};
    }
    kalman!(Joseph);
    kalman!(Ud);
    kalman!(SquareRoot);
    macro_rules! sigma {
        ($form:expr, $rule:expr) => {{
            let mut h: History<f64, 4, _, _, _, Sensor<f64>, K, MZ> = History::new(
                SigmaPointFilter::with_form($form, $rule, e).unwrap(),
                process::<f64>(),
            );
            let mut pass =
                SigmaPointForwardPass::new(SigmaPointFilter::with_form($form, $rule, e).unwrap());
            for (k, u) in r.inputs.iter().enumerate() {
                h.predict(*u, DT).unwrap();
                pass.predict_with(&process::<f64>(), u, DT).unwrap();
                if let Some(s) = on_grid(k) {
                    h.update(s.clone()).unwrap();
                    match s {
                        Sensor::Position(m) => pass.update(&m.model, &m.z).map(|_| ()),
                        Sensor::Radar(m) => pass.update(&m.model, &m.z).map(|_| ()),
                    }
                    .unwrap();
                }
                if k + 1 >= L {
                    let (_, lagged) = h.fixed_lag(L).unwrap();
                    let full = sigma_point_rts_smooth(&pass.clone().into_records()).unwrap();
                    worst = worst.max(relative(&lagged, &full[k + 1 - L]));
                }
            }
        }};
    }
    sigma!(DenseCovariance, Unscented::default());
    sigma!(SquareRoot, Cubature::new());
    eprintln!("fixed lag {L} = fixed interval on the window: {worst:.1e} (relative)");
    assert!(worst <= 1e-10, "{worst:e}");
    // The lag is bounded by the steps held.
    let h: History<f64, 4, _, _, SVector<f64, 2>, Sensor<f64>, K, MZ> =
        History::new(KalmanFilter::new(e).unwrap(), process::<f64>());
    assert!(matches!(
        h.fixed_lag(1),
        Err(Error::InvalidParameter { name: "lag", .. })
    ));
    assert_eq!(h.fixed_lag(0).unwrap().1, e);
}

fn relative(a: &Estimate<f64, 4>, b: &Estimate<f64, 4>) -> f64 {
    ((a.state() - b.state()).amax() / (1.0 + b.state().amax()))
        .max((a.covariance() - b.covariance()).amax() / b.covariance().amax())
}

/// A measurement whose update the filter refuses when the position estimate has passed a
/// limit: a late measurement moves the later estimates, so a stored one can fail in the
/// re-run — the refusal must then undo everything.
#[derive(Debug, Clone, PartialEq)]
enum Picky {
    Plain(Sensor<f64>),
    Limited(Sensor<f64>, f64),
}

type Kf = KalmanFilter<f64, 4, Ud>;

impl Observation<Kf> for Picky {
    fn validate(&self) -> Result<(), Error> {
        match self {
            Picky::Plain(s) | Picky::Limited(s, _) => Observation::<Kf>::validate(s),
        }
    }
    fn apply(&self, filter: &mut Kf) -> Result<(), Error> {
        match self {
            Picky::Plain(s) => s.apply(filter),
            Picky::Limited(s, limit) => {
                if filter.state()[0] > *limit {
                    Err(Error::Undefined {
                        quantity: Quantity::State,
                        reason: "past the limit",
                    })
                } else {
                    s.apply(filter)
                }
            }
        }
    }
}

fn sensor_strategy() -> impl Strategy<Value = Sensor<f64>> {
    (any::<bool>(), -5.0..5.0f64, -5.0..5.0f64).prop_map(|(pos, a, b)| {
        if pos {
            Sensor::Position(Measured::new(position_model(), Vector2::new(a, b)))
        } else {
            Sensor::Radar(Measured::new(
                radar(),
                Vector2::new(50.0 + a, 0.65 + b * 0.01),
            ))
        }
    })
}

/// What a user may do to a small history (4 steps, 2 measurements a step). (A strategy's
/// values: the size of the largest variant does not matter.)
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
enum Action {
    Predict(f64),
    /// A measurement valid `age` before now (negative: in the future), possibly limited.
    Late(f64, Sensor<f64>, Option<f64>, bool),
    NonFinite(f64),
}

fn action() -> impl Strategy<Value = Action> {
    prop_oneof![
        (0.0..0.3f64).prop_map(Action::Predict),
        (
            prop_oneof![-0.5..2.0f64, Just(0.0), Just(0.25)],
            sensor_strategy(),
            proptest::option::of(-1.0..3.0f64),
            any::<bool>()
        )
            .prop_map(|(a, s, l, n)| Action::Late(a, s, l, n)),
        (-0.5..1.0f64).prop_map(Action::NonFinite),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// Arbitrary predicts and measurements at arbitrary times (old, late, duplicate, future,
    /// non-finite, refused in the re-run) never panic; every refusal leaves the history equal
    /// to the bit to its copy before, and names its cause.
    #[test]
    fn refusals_leave_the_history_bit_identical(actions in proptest::collection::vec(action(), 1..40)) {
        let mut h: History<f64, 4, Kf, _, SVector<f64, 2>, Picky, 4, 2> =
            History::new(KalmanFilter::with_form(Ud, initial()).unwrap(), process::<f64>());
        for a in actions {
            let before = h.clone();
            let result = match a {
                Action::Predict(dt) => h.predict(Vector2::new(0.3, -0.2), dt).map(|_| None),
                Action::Late(age, s, limit, nearest) => {
                    let z = match limit {
                        Some(l) => Picky::Limited(s, l),
                        None => Picky::Plain(s),
                    };
                    let placement = if nearest { Placement::Nearest } else { Placement::Exact };
                    h.update_at_with(h.time() - age, z, placement).map(Some)
                }
                Action::NonFinite(age) => {
                    let z = Picky::Plain(Sensor::Position(Measured::new(
                        position_model(),
                        Vector2::new(f64::NAN, 1.0),
                    )));
                    let r = h.update_at_with(h.time() - age, z, Placement::Exact);
                    prop_assert!(matches!(
                        r,
                        Err(Error::NonFinite { quantity: Quantity::Measurement, .. })
                    ), "{r:?}");
                    r.map(Some)
                }
            };
            match result {
                Ok(_) => {
                    prop_assert!(h.len() <= 4);
                    let e = h.estimate();
                    prop_assert!(e.state().iter().all(|v| v.is_finite()));
                }
                Err(err) => {
                    prop_assert!(h == before, "{err} changed the history");
                    prop_assert!(matches!(
                        err,
                        Error::OlderThanHistory { .. }
                            | Error::LaterThanNow { .. }
                            | Error::StepFull { .. }
                            | Error::NonFinite { .. }
                            | Error::Undefined { .. }
                            | Error::InvalidParameter { .. }
                    ), "{err}");
                }
            }
        }
    }
}

/// The refusals by name: how old, how late, not finite, a full step; the history unchanged.
#[test]
fn refusals_name_how_old_and_how_late() {
    let mut h: History<f64, 4, _, _, _, Sensor<f64>, 4, 1> =
        History::new(KalmanFilter::new(initial()).unwrap(), process::<f64>());
    for _ in 0..6 {
        h.predict(Vector2::zeros(), 0.5).unwrap();
    }
    let before = h.clone();
    let fix = |x: f64| Measured::new(position_model(), Vector2::new(x, 0.0));
    let old = h.update_at(1.0, position_model(), Vector2::new(1.0, 0.0));
    match old {
        Err(Error::OlderThanHistory {
            time,
            age,
            held,
            steps,
        }) => {
            assert_eq!((time, age, held, steps), (1.0, 2.0, 1.5, 4));
            let text = old.unwrap_err().to_string();
            assert!(
                text.contains("2 s old") && text.contains("4 steps"),
                "{text}"
            );
        }
        other => panic!("{other:?}"),
    }
    let ahead = h.update_at_with(3.25, Sensor::Position(fix(1.0)), Placement::Exact);
    assert!(
        matches!(ahead, Err(Error::LaterThanNow { ahead, .. }) if ahead == 0.25),
        "{ahead:?}"
    );
    assert!(matches!(
        h.update_at(f64::NAN, position_model(), Vector2::new(1.0, 0.0)),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        h.update_at(2.0, position_model(), Vector2::new(f64::INFINITY, 0.0)),
        Err(Error::NonFinite {
            quantity: Quantity::Measurement,
            row: 0,
            ..
        })
    ));
    assert!(h == before);
    h.update_at(2.0, position_model(), Vector2::new(1.0, 0.0))
        .unwrap();
    let full = h.clone();
    assert!(matches!(
        h.update_at(2.0, position_model(), Vector2::new(1.0, 0.0)),
        Err(Error::StepFull { capacity: 1, .. })
    ));
    assert!(h == full);
    // Exact placement between steps when the history is full: the new step takes the
    // oldest's slot.
    let late = h
        .update_at_with(2.75, Sensor::Position(fix(2.0)), Placement::Exact)
        .unwrap();
    assert_eq!((late.applied_at, late.steps_rerun, h.len()), (2.75, 1, 4));
    assert_eq!(h.oldest_time(), 2.0);
}

/// The history never allocates is checked in `tests/zero_alloc.rs`; this checks that the
/// doc's measurement enum pattern holds sensors of several sizes.
#[test]
fn measurements_of_several_sizes_in_one_history() {
    #[derive(Debug, Clone)]
    enum Mixed {
        One(Measured<LinearMeasurement<f64, 4, 1>, f64, 1>),
        Two(Measured<LinearMeasurement<f64, 4, 2>, f64, 2>),
    }
    impl<Flt> Observation<Flt> for Mixed
    where
        Measured<LinearMeasurement<f64, 4, 1>, f64, 1>: Observation<Flt>,
        Measured<LinearMeasurement<f64, 4, 2>, f64, 2>: Observation<Flt>,
    {
        fn validate(&self) -> Result<(), Error> {
            match self {
                Mixed::One(m) => Observation::<Flt>::validate(m),
                Mixed::Two(m) => Observation::<Flt>::validate(m),
            }
        }
        fn apply(&self, filter: &mut Flt) -> Result<(), Error> {
            match self {
                Mixed::One(m) => m.apply(filter),
                Mixed::Two(m) => m.apply(filter),
            }
        }
    }
    impl From<Measured<LinearMeasurement<f64, 4, 1>, f64, 1>> for Mixed {
        fn from(m: Measured<LinearMeasurement<f64, 4, 1>, f64, 1>) -> Self {
            Mixed::One(m)
        }
    }
    let speed = LinearMeasurement::new(
        SMatrix::<f64, 1, 4>::new(0.0, 0.0, 1.0, 0.0),
        nalgebra::Matrix1::new(0.01),
    )
    .unwrap();
    let mut h: History<f64, 4, _, _, _, Mixed, 8, 2> =
        History::new(KalmanFilter::new(initial()).unwrap(), process::<f64>());
    let mut plain = KalmanFilter::new(initial()).unwrap();
    for _ in 0..4 {
        h.predict(Vector2::zeros(), 0.25).unwrap();
        plain
            .predict_with(&process::<f64>(), &Vector2::zeros(), 0.25)
            .unwrap();
    }
    plain.update(&speed, &nalgebra::Vector1::new(2.0)).unwrap();
    plain
        .update(&position_model(), &Vector2::new(0.5, 0.5))
        .unwrap();
    h.update(Mixed::Two(Measured::new(
        position_model(),
        Vector2::new(0.5, 0.5),
    )))
    .unwrap();
    h.update_at(1.0, speed, nalgebra::Vector1::new(2.0))
        .unwrap();
    // Applied in arrival order at one time: the same as the plain filter's order to rounding.
    assert!((h.estimate().state() - plain.state()).amax() < 1e-12);
}

/// A clock that sums its steps drifts from one that multiplies them: 10 steps of 0.01 s end
/// at 0.09999999999999999, and a measurement stamped 0.1 is the current step's, not one in
/// the future; one stamped 0.03 is at the third step (not a split 1e-17 s from it).
#[test]
fn times_within_the_tolerance_are_the_step_s() {
    let mut h: History<f64, 4, _, _, _, Sensor<f64>, 16, 2> =
        History::new(KalmanFilter::new(initial()).unwrap(), process::<f64>());
    for _ in 0..10 {
        h.predict(Vector2::zeros(), 0.01).unwrap();
    }
    assert_ne!(h.time(), 0.1);
    let now = h
        .update_at(0.1, position_model(), Vector2::new(0.1, 0.0))
        .unwrap();
    assert_eq!(now.steps_rerun, 0);
    let late = h
        .update_at(0.03, position_model(), Vector2::new(0.0, 0.0))
        .unwrap();
    assert_eq!((late.steps_rerun, h.len()), (7, 11));
    // Beyond the tolerance, the future is refused and a time between steps splits one.
    assert!(matches!(
        h.update_at(0.1 + 1e-6, position_model(), Vector2::zeros()),
        Err(Error::LaterThanNow { .. })
    ));
    let split = h
        .update_at(0.035, position_model(), Vector2::zeros())
        .unwrap();
    assert_eq!(
        (split.applied_at, split.steps_rerun, h.len()),
        (0.035, 7, 12)
    );
    // A tolerance of zero takes the times as they are.
    let exact = h.clone().with_time_tolerance(0.0);
    let mut exact = exact;
    assert!(matches!(
        exact.update_at(0.1, position_model(), Vector2::zeros()),
        Err(Error::LaterThanNow { .. })
    ));
}

/// The `multirate` example (built by `cargo test` beside this binary) runs, and its table
/// says what it is for: the history and the fixed-lag smoother consistent (mean NEES within
/// [3, 5.5] for 4 states over 3 runs) and far better than ignoring the latency.
#[test]
fn the_multirate_example_runs_and_the_history_beats_ignoring_latency() {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(std::path::Path::parent).unwrap();
    let bin = dir
        .join("examples")
        .join(format!("multirate{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "the multirate example is not built at {}",
        bin.display()
    );
    let out_dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(bin)
        .args(["--runs", "3", "--out-dir"])
        .arg(out_dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let row = |name: &str| -> (f64, f64) {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("no row {name} in {stdout}"));
        let v: Vec<f64> = line
            .split_whitespace()
            .rev()
            .take(3)
            .map(|w| w.parse().unwrap())
            .collect();
        (v[2], v[1]) // (RMS, NEES)
    };
    let naive = row("ignoring latency");
    let history = row("history");
    let lagged = row("fixed lag");
    for (rms, nees) in [history, lagged] {
        assert!((3.0..5.5).contains(&nees), "{stdout}");
        assert!(rms < naive.0 / 3.0, "{stdout}");
    }
    assert!(naive.1 > 20.0, "{stdout}");
    assert!(out_dir.path().join("errors.svg").exists());
}

/// The 3-D aiding loop in a history (estim-nav's `GnssObservation`): the first 40 s of the
/// example drive (100 Hz IMU, 1 Hz GNSS) with every fix arriving 150 ms (15 samples) late and
/// applied at its time of validity equals, bit for bit, the loop that applies each fix at its
/// sample; applying them when they arrive instead is worse (position RMS); a fix placed exactly
/// between two samples is refused by name (an IMU sample cannot be split), the loop left as
/// it was; the loop has no fixed-lag smoother and says so.
#[test]
fn the_aiding_loop_applies_late_fixes_at_their_time() {
    use estim::FirstOrder;
    use estim::nav::nav3d::{GnssAiding, InsErrorModel, InsGnssFilter, InsSolution, Strapdown};
    use estim::nav::sim3d::{Scenario, Simulation};
    use estim::nav::{Compensation, ErrorStateFilter, GnssObservation, ImuIncrement, ImuProfile};
    use nalgebra::Vector3;

    let scenario = Scenario::example_drive(7).unwrap();
    let imu = ImuProfile::Tactical.error_model::<f64>().unwrap();
    let model = InsErrorModel::with_discretizer(imu, FirstOrder).unwrap();
    let mut simulation = Simulation::new(&scenario).unwrap();
    let dt = simulation.dt();
    let start = simulation.next().unwrap();
    let p0 = model
        .initial_covariance(
            &Vector3::repeat(3.0),
            &Vector3::repeat(0.1),
            &Vector3::repeat(1f64.to_radians()),
        )
        .unwrap();
    let filter: InsGnssFilter<f64, FirstOrder> = ErrorStateFilter::new(
        Strapdown::new(InsSolution::new(start.truth), &imu).unwrap(),
        model,
        p0,
        Compensation::ClosedLoop,
    )
    .unwrap();
    let gnss = GnssAiding::default();
    const LATENCY: usize = 15;
    let mut in_time = filter.clone();
    let mut naive = filter.clone();
    let mut history: History<f64, 15, _, (), ImuIncrement<f64>, GnssObservation<f64>, 32, 2> =
        History::new(filter, ()).with_placement(Placement::Nearest);
    let mut waiting: Vec<(usize, GnssObservation<f64>)> = Vec::new();
    let mut last_fix = None;
    let mut naive_error = 0.0f64;
    let mut late_error = 0.0f64;
    let mut samples = 0.0f64;
    for (k, sample) in simulation.take(4000).enumerate() {
        in_time.propagate(&sample.imu, dt).unwrap();
        naive.propagate(&sample.imu, dt).unwrap();
        history.predict(sample.imu, dt).unwrap();
        if let Some(fix) = &sample.fix {
            gnss.aid(&mut in_time, fix).unwrap();
            waiting.push((
                k + LATENCY,
                GnssObservation {
                    aiding: gnss,
                    fix: *fix,
                },
            ));
            last_fix = Some(*fix);
        }
        while let Some((due, obs)) = waiting.first().copied() {
            if due > k {
                break;
            }
            waiting.remove(0);
            // Applied on arrival: the nominal has moved on by 15 samples.
            gnss.aid(&mut naive, &obs.fix).unwrap();
            let late = history
                .update_at_with(obs.fix.time, obs, Placement::Nearest)
                .map(|l| l.steps_rerun);
            assert_eq!(late, Ok(LATENCY));
        }
        if k > 1000 {
            let truth = InsSolution::new(sample.truth);
            naive_error += truth
                .error_from(&naive.solution())
                .fixed_rows::<3>(0)
                .norm_squared();
            late_error += truth
                .error_from(&history.filter().solution())
                .fixed_rows::<3>(0)
                .norm_squared();
            samples += 1.0;
        }
    }
    // The fixes still in transit arrive now.
    for (_, obs) in waiting.drain(..) {
        history
            .update_at_with(obs.fix.time, obs, Placement::Nearest)
            .unwrap();
    }
    // The history after the last fix's re-run is the in-time loop at the same sample.
    let h = history.filter();
    assert_eq!(h.solution(), in_time.solution());
    assert_eq!(h.error_estimate(), in_time.error_estimate());
    let (naive_error, late_error) = (
        (naive_error / samples).sqrt(),
        (late_error / samples).sqrt(),
    );
    eprintln!(
        "aiding loop, fixes 150 ms late: position RMS after 10 s {late_error:.3} m applied at \
         their time, {naive_error:.3} m on arrival"
    );
    assert!(naive_error > late_error, "{naive_error} vs {late_error}");
    // Between samples, exactly: refused, nothing changed.
    let before = history.clone();
    let t = history.records().nth(20).unwrap().0 + 0.5 * dt;
    let fix = GnssObservation {
        aiding: gnss,
        fix: estim::nav::GnssFix {
            time: t,
            ..last_fix.unwrap()
        },
    };
    let refused = history.update_at_with(t, fix, Placement::Exact);
    assert!(
        matches!(
            refused,
            Err(Error::InvalidParameter {
                name: "placement",
                ..
            })
        ),
        "{refused:?}"
    );
    assert!(history == before);
    assert!(matches!(
        history.fixed_lag(3),
        Err(Error::Undefined {
            quantity: Quantity::State,
            ..
        })
    ));
}

/// `ins_gnss --gnss-latency 0.15` on a 60 s simulated recording: each fix reaches the loop
/// 150 ms after its time of validity and is applied there; every output row outside the
/// 150 ms after a fix (when the fix is in transit) is then bit for bit the row of the run
/// whose fixes arrive on time, and the rows in transit differ (the estimate before the fix).
#[test]
fn ins_gnss_with_gnss_latency_applies_fixes_at_their_time() {
    use std::process::Command;
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(std::path::Path::parent).unwrap();
    let bin = dir
        .join("examples")
        .join(format!("ins_gnss{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "the ins_gnss example is not built at {}",
        bin.display()
    );
    let tmp = tempfile::tempdir().unwrap();
    let p = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();
    let status = Command::new(&bin)
        .args(["--simulate", "--seed", "4", "--duration", "60"])
        .args(["--imu", &p("imu.csv"), "--gnss", &p("gnss.csv")])
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let run = |out: &str, extra: &[&str]| {
        let o = Command::new(&bin)
            .args([
                "--imu",
                &p("imu.csv"),
                "--gnss",
                &p("gnss.csv"),
                "--output",
                &p(out),
            ])
            .args(["--still", "4", "--no-standstill"])
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(p(out)).unwrap()
    };
    let on_time = run("on_time.csv", &[]);
    let late = run("late.csv", &["--gnss-latency", "0.15"]);
    let fixes: Vec<f64> = std::fs::read_to_string(p("gnss.csv"))
        .unwrap()
        .lines()
        .filter_map(|l| l.split(',').next()?.trim().parse().ok())
        .collect();
    let (a, b): (Vec<&str>, Vec<&str>) = (on_time.lines().collect(), late.lines().collect());
    assert_eq!(a.len(), b.len());
    let (mut same, mut in_transit, mut differing) = (0, 0, 0);
    for (x, y) in a.iter().zip(&b) {
        let Ok(t) = x.split(',').next().unwrap().trim().parse::<f64>() else {
            assert_eq!(x, y); // the header
            continue;
        };
        // After the first fix used (the alignment takes fixes at their time).
        if fixes.iter().any(|f| t >= f - 0.005 && t < f + 0.15 + 0.005) && t > 5.0 {
            in_transit += 1;
            differing += usize::from(x != y);
        } else {
            assert_eq!(x, y, "a row outside the transit windows differs at t = {t}");
            same += 1;
        }
    }
    eprintln!(
        "ins_gnss --gnss-latency 0.15: {same} rows identical to the on-time run, {differing} of \
         {in_transit} in transit differ"
    );
    assert!(
        same > 2000 && differing > in_transit / 2,
        "{same} {differing} {in_transit}"
    );
}
