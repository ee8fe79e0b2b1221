//! Instruction counts of the predict/update step under callgrind (issues 6 and 16): the
//! same subjects, models and measurement streams as the criterion benchmark, run a fixed
//! number of steps so that `valgrind --tool=callgrind` counts instructions — repeatable
//! on a noisy machine where wall-clock times are not.
//!
//! `scripts/instructions.py` runs it twice per case (a short and a long run) and prints
//! the difference per step, which removes the setup:
//!
//! ```text
//! cargo bench --bench instructions --no-run
//! python3 scripts/instructions.py                  # the Kalman covariance forms
//! python3 scripts/instructions.py --family sigma   # the sigma-point filters
//! python3 scripts/instructions.py --family ins3d   # the 3-D INS/GNSS (issue 17)
//! ```
//!
//! Usage of the binary itself: `instructions IMPL TYPE CASE STEPS` with IMPL one of the
//! criterion subjects ([`IMPLS`]: the Kalman family `estim-joseph`, `estim-ud`,
//! `estim-sqrt`, each also with `-selector`, `baseline-joseph`, `baseline-ud`,
//! `baseline-sqrt`, each also with `-proof` (the library's proof of every reported
//! covariance), `baseline-rank2m`, `adskalman`, `multicalc`; the sigma-point family
//! `ukf`, `ckf`, `sr-ukf`, and `ghkf` at n = 3 only, whose EKF is `estim-joseph`), TYPE
//! `f64` or `f32`, CASE `n3m1`, `n6m3` or `n15m6`; it runs STEPS steps of predict+update
//! (or, with a fifth argument `predict` or `update`, of that call alone). The 3-D INS/GNSS
//! subjects (issue 17; `ins3d_fixture.rs`: `mechanization`, `discretize-…`,
//! `propagate-…`, `gnss-…`) take CASE `ins3d`: `instructions SUBJECT f64|f32 ins3d STEPS`
//! runs STEPS calls of the subject (STEPS a multiple of 200, the fixture's restore cycle).
//!
//! `instructions ratios TYPE CASE [both|predict|update [kalman|sigma|ins3d]]` is the
//! interleaved timer (CASE `ins3d` with the family `ins3d`) (`scripts/interleaved.py` runs it in several processes): see [`ratios`].
// Benchmark code: a failed step is a panic (the workspace's no-panic lints are for the libraries).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "estim/baseline.rs"]
mod baseline;
#[path = "estim/ins3d_fixture.rs"]
mod ins3d_fixture;
#[allow(dead_code)]
#[path = "estim/kalman.rs"]
mod kalman;
#[path = "estim/models.rs"]
mod models;
#[allow(dead_code)]
#[path = "estim/sigma.rs"]
mod sigma;

use estim::nalgebra::{Const, DimMin};
use estim::prelude::{Joseph, Real, SquareRoot, Ud};
use kalman::{
    AdsSubject, BaselineJoseph, BaselineJosephProof, BaselineRank2m, BaselineSqrt,
    BaselineSqrtProof, BaselineUd, BaselineUdProof, EstimJoseph, EstimSelectorSubject, EstimSqrt,
    EstimUd, MulticalcSubject, Subject,
};
use models::Model;
use sigma::{CkfSubject, GhkfSubject, SrUkfSubject, UkfSubject};
use std::hint::black_box;

/// Which calls one step makes (the fifth argument: `both`, the default, `predict` or
/// `update`).
#[derive(Clone, Copy)]
enum Op {
    Both,
    Predict,
    Update,
}

#[inline(never)]
fn run<T, S: Subject<T, M>, const M: usize>(subject: &mut S, steps: usize, op: Op) {
    match op {
        Op::Both => {
            for _ in 0..steps {
                subject.predict();
                subject.update();
                black_box(&mut *subject);
            }
        }
        Op::Predict => {
            for _ in 0..steps {
                subject.predict();
                black_box(&mut *subject);
            }
        }
        Op::Update => {
            for _ in 0..steps {
                subject.update();
                black_box(&mut *subject);
            }
        }
    }
}

/// Every implementation the binary runs, by its criterion name (the sigma-point group's
/// `ekf` is `estim-joseph`).
const IMPLS: [&str; 19] = [
    "estim-joseph",
    "estim-joseph-selector",
    "estim-ud",
    "estim-ud-selector",
    "estim-sqrt",
    "estim-sqrt-selector",
    "baseline-joseph",
    "baseline-joseph-proof",
    "baseline-ud",
    "baseline-ud-proof",
    "baseline-sqrt",
    "baseline-sqrt-proof",
    "baseline-rank2m",
    "adskalman",
    "multicalc",
    "ukf",
    "ckf",
    "sr-ukf",
    "ghkf",
];

fn case<T, const N: usize, const M: usize>(
    implementation: &str,
    model: &Model<T, N, M>,
    steps: usize,
    op: Op,
) where
    T: Real + multicalc::Numeric,
    Const<M>: DimMin<Const<M>, Output = Const<M>>,
{
    let selector = "a selector H";
    match implementation {
        "estim-joseph" => run(&mut EstimJoseph::new(model), steps, op),
        "estim-ud" => run(&mut EstimUd::new(model), steps, op),
        "estim-sqrt" => run(&mut EstimSqrt::new(model), steps, op),
        "estim-joseph-selector" => run(
            &mut EstimSelectorSubject::<Joseph, T, N, M>::new(model).expect(selector),
            steps,
            op,
        ),
        "estim-ud-selector" => run(
            &mut EstimSelectorSubject::<Ud, T, N, M>::new(model).expect(selector),
            steps,
            op,
        ),
        "estim-sqrt-selector" => run(
            &mut EstimSelectorSubject::<SquareRoot, T, N, M>::new(model).expect(selector),
            steps,
            op,
        ),
        "baseline-joseph" => run(&mut BaselineJoseph::new(model), steps, op),
        "baseline-joseph-proof" => run(&mut BaselineJosephProof::new(model), steps, op),
        "baseline-ud" => run(&mut BaselineUd::new(model), steps, op),
        "baseline-ud-proof" => run(&mut BaselineUdProof::new(model), steps, op),
        "baseline-sqrt" => run(&mut BaselineSqrt::new(model), steps, op),
        "baseline-sqrt-proof" => run(&mut BaselineSqrtProof::new(model), steps, op),
        "baseline-rank2m" => run(&mut BaselineRank2m::new(model), steps, op),
        "adskalman" => run(&mut AdsSubject::new(model), steps, op),
        "multicalc" => run(&mut MulticalcSubject::new(model), steps, op),
        "ukf" => run(&mut UkfSubject::new(model), steps, op),
        "ckf" => run(&mut CkfSubject::new(model), steps, op),
        "sr-ukf" => run(&mut SrUkfSubject::new(model), steps, op),
        "ghkf" if N == 3 => run(&mut GhkfSubject::new(model), steps, op),
        "ghkf" => panic!("ghkf runs at n = 3 only (3^n points)"),
        other => panic!(
            "unknown implementation {other} (one of {})",
            IMPLS.join(", ")
        ),
    }
}

/// The ratios the interleaved timer reports for the Kalman family, numerator over
/// denominator: each estim form over its textbook baseline, estim-joseph over adskalman,
/// and every robust form (the baselines', then estim's) over the weak rank-2m step — what
/// robustness costs.
const RATIOS: [(&str, &str); 16] = [
    ("estim-joseph", "baseline-joseph"),
    ("estim-joseph", "baseline-joseph-proof"),
    ("baseline-joseph-proof", "adskalman"),
    ("estim-ud", "baseline-ud"),
    ("estim-sqrt", "baseline-sqrt"),
    ("estim-ud", "baseline-ud-proof"),
    ("estim-sqrt", "baseline-sqrt-proof"),
    ("baseline-ud-proof", "baseline-ud"),
    ("baseline-sqrt-proof", "baseline-sqrt"),
    ("estim-joseph", "adskalman"),
    ("baseline-joseph", "baseline-rank2m"),
    ("baseline-ud", "baseline-rank2m"),
    ("baseline-sqrt", "baseline-rank2m"),
    ("estim-joseph", "baseline-rank2m"),
    ("estim-ud", "baseline-rank2m"),
    ("estim-sqrt", "baseline-rank2m"),
];

/// The ratios of the sigma-point family: each filter over the EKF (`estim-joseph`), and
/// the square-root UKF over the dense one — what the square-root form costs.
const SIGMA_RATIOS: [(&str, &str); 4] = [
    ("ukf", "estim-joseph"),
    ("ckf", "estim-joseph"),
    ("sr-ukf", "estim-joseph"),
    ("sr-ukf", "ukf"),
];

/// The subjects the interleaved timer alternates (the fifth argument of `ratios`).
#[derive(Clone, Copy)]
enum Family {
    /// The Kalman filter's covariance forms against the baselines and adskalman
    /// ([`RATIOS`]; the default).
    Kalman,
    /// The sigma-point filters against the EKF ([`SIGMA_RATIOS`]).
    Sigma,
    /// The 3-D INS/GNSS subjects ([`ins3d_fixture::RATIOS`]; CASE `ins3d`).
    Ins3d,
}

/// One subject of the interleaved timer: its name, its run of `steps` steps and the time
/// per step of each round, ns.
struct Timed {
    name: &'static str,
    run: Box<dyn FnMut(usize)>,
    ns: Vec<f64>,
}

fn timed<T, S, const M: usize>(mut subject: S, op: Op) -> Timed
where
    S: Subject<T, M> + 'static,
{
    Timed {
        name: S::NAME,
        run: Box::new(move |steps| run(&mut subject, steps, op)),
        ns: Vec::new(),
    }
}

/// Interleaved timing: rounds of `steps` steps of each subject of the family in turn —
/// [`Family::Kalman`]: estim in each form (`estim-joseph`, `estim-ud`, `estim-sqrt`), the
/// textbook baselines in the same forms, the rank-2m baseline and adskalman;
/// [`Family::Sigma`]: the EKF (`estim-joseph`), `ukf`, `ckf` and `sr-ukf`. Prints per
/// subject the median over rounds of the time per step (`time NAME NS`), and per ratio of
/// the family ([`RATIOS`], [`SIGMA_RATIOS`]) the median over rounds of the round's ratio
/// (`ratio NUM/DEN VALUE`). Interleaving cancels the slow drifts of a shared machine that
/// separate benchmark runs suffer; a development aid beside criterion.
fn ratios<T, const N: usize, const M: usize>(
    model: &Model<T, N, M>,
    op: Op,
    family: Family,
    rounds: usize,
) where
    T: Real + multicalc::Numeric,
    Const<M>: DimMin<Const<M>, Output = Const<M>>,
{
    let steps = (2_000_000 / (N * N * N + 50)).max(200);
    match family {
        Family::Kalman => interleave(
            vec![
                timed(EstimJoseph::new(model), op),
                timed(EstimUd::new(model), op),
                timed(EstimSqrt::new(model), op),
                timed(BaselineJoseph::new(model), op),
                timed(BaselineJosephProof::new(model), op),
                timed(BaselineUd::new(model), op),
                timed(BaselineUdProof::new(model), op),
                timed(BaselineSqrt::new(model), op),
                timed(BaselineSqrtProof::new(model), op),
                timed(BaselineRank2m::new(model), op),
                timed(AdsSubject::new(model), op),
            ],
            &RATIOS,
            steps,
            rounds,
        ),
        Family::Sigma => interleave(
            vec![
                timed(EstimJoseph::new(model), op),
                timed(UkfSubject::new(model), op),
                timed(CkfSubject::new(model), op),
                timed(SrUkfSubject::new(model), op),
            ],
            &SIGMA_RATIOS,
            steps,
            rounds,
        ),
        Family::Ins3d => panic!("the ins3d family runs with CASE ins3d"),
    }
}

/// One call of a 3-D INS/GNSS subject per step.
#[inline(never)]
fn run3d(subject: &mut ins3d_fixture::Subject, steps: usize) {
    for _ in 0..steps {
        subject();
    }
}

/// The interleaved timer of the 3-D INS/GNSS subjects: every subject of
/// [`ins3d_fixture::SUBJECTS`] in the scalar `T`, rounds of 200 calls (one restore cycle),
/// and the ratios of [`ins3d_fixture::RATIOS`].
fn ratios3d<T>(rounds: usize)
where
    T: Real,
    estim::nav::InsErrorModel<T, estim::prelude::VanLoan>:
        estim::nav::ErrorProcess<T, 15, estim::nav::Strapdown<T>>,
    estim::nav::InsErrorModel<T, estim::prelude::FirstOrder>:
        estim::nav::ErrorProcess<T, 15, estim::nav::Strapdown<T>>,
    estim::nav::InsErrorModel<T, estim::prelude::Trapezoid>:
        estim::nav::ErrorProcess<T, 15, estim::nav::Strapdown<T>>,
{
    let subjects = ins3d_fixture::SUBJECTS
        .iter()
        .map(|&name| {
            let mut s = ins3d_fixture::subject::<T>(name);
            Timed {
                name,
                run: Box::new(move |steps| run3d(&mut s, steps)),
                ns: Vec::new(),
            }
        })
        .collect();
    interleave(
        subjects,
        &ins3d_fixture::RATIOS,
        ins3d_fixture::CYCLE,
        rounds,
    );
}

/// The timer of [`ratios`]: `rounds` rounds of `steps` steps of every subject in turn,
/// then the medians and the ratios `pairs`.
fn interleave(mut subjects: Vec<Timed>, pairs: &[(&str, &str)], steps: usize, rounds: usize) {
    use std::time::Instant;
    for _ in 0..rounds {
        for s in subjects.iter_mut() {
            let t0 = Instant::now();
            (s.run)(steps);
            s.ns.push(t0.elapsed().as_secs_f64() * 1e9 / steps as f64);
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let times = |name: &str| &subjects.iter().find(|s| s.name == name).expect(name).ns;
    for s in &subjects {
        println!("time {} {:.2}", s.name, median(s.ns.clone()));
    }
    for &(num, den) in pairs {
        let per_round = times(num).iter().zip(times(den)).map(|(a, b)| a / b);
        println!("ratio {num}/{den} {:.4}", median(per_round.collect()));
    }
}

/// The random model of the scaling series at (N, M), with the criterion bench's seed.
fn scaling_model<const N: usize, const M: usize>() -> Model<f64, N, M> {
    models::random::<N, M>(0x5ca1_0000 + N as u64)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("ratios") && args.len() >= 3 {
        let op = match args.get(3).map(String::as_str) {
            None | Some("both") => Op::Both,
            Some("predict") => Op::Predict,
            Some("update") => Op::Update,
            Some(other) => panic!("unknown operation {other}"),
        };
        let family = match args.get(4).map(String::as_str) {
            None | Some("kalman") => Family::Kalman,
            Some("sigma") => Family::Sigma,
            Some("ins3d") => Family::Ins3d,
            Some(other) => panic!("unknown family {other} (kalman, sigma or ins3d)"),
        };
        let (f, r) = (family, 41);
        match (args[1].as_str(), args[2].as_str()) {
            ("f64", "n3m1") => ratios::<f64, 3, 1>(&models::ins(), op, f, r),
            ("f64", "n6m3") => ratios::<f64, 6, 3>(&models::constant_velocity(), op, f, r),
            ("f64", "n15m6") => ratios::<f64, 15, 6>(&models::gnss_ins(), op, f, r),
            ("f64", "n6m2") => ratios::<f64, 6, 2>(&models::dense_h(), op, f, r),
            ("f32", "n6m2") => ratios::<f32, 6, 2>(&models::dense_h().cast(), op, f, r),
            ("f32", "n3m1") => ratios::<f32, 3, 1>(&models::ins().cast(), op, f, r),
            ("f32", "n6m3") => ratios::<f32, 6, 3>(&models::constant_velocity().cast(), op, f, r),
            ("f32", "n15m6") => ratios::<f32, 15, 6>(&models::gnss_ins().cast(), op, f, r),
            ("f64", "n9m3") => ratios::<f64, 9, 3>(&scaling_model(), op, f, r),
            ("f64", "n12m4") => ratios::<f64, 12, 4>(&scaling_model(), op, f, r),
            ("f64", "n24m8") => ratios::<f64, 24, 8>(&scaling_model(), op, f, r),
            ("f64", "ins3d") => ratios3d::<f64>(r),
            ("f32", "ins3d") => ratios3d::<f32>(r),
            _ => panic!("unknown case"),
        }
        return;
    }
    // `cargo bench` runs every bench binary with `--bench`: nothing to do then.
    if !(4..=5).contains(&args.len()) {
        eprintln!(
            "usage: instructions IMPL f64|f32 n3m1|n6m3|n15m6|n6m2 STEPS [both|predict|update] \
             (f64 also n9m3, n12m4, n24m8: the scaling series; IMPL one of {}), or \
             instructions SUBJECT f64|f32 ins3d STEPS (SUBJECT one of {}), or \
             instructions ratios f64|f32 CASE [both|predict|update [kalman|sigma|ins3d]]",
            IMPLS.join(", "),
            ins3d_fixture::SUBJECTS.join(", ")
        );
        return;
    }
    let op = match args.get(4).map(String::as_str) {
        None | Some("both") => Op::Both,
        Some("predict") => Op::Predict,
        Some("update") => Op::Update,
        Some(other) => panic!("unknown operation {other}"),
    };
    let steps: usize = args[3].parse().expect("STEPS");
    let (imp, ty, shape) = (args[0].as_str(), args[1].as_str(), args[2].as_str());
    match (ty, shape) {
        ("f64", "ins3d") => run3d(&mut ins3d_fixture::subject::<f64>(imp), steps),
        ("f32", "ins3d") => run3d(&mut ins3d_fixture::subject::<f32>(imp), steps),
        ("f64", "n3m1") => case::<f64, 3, 1>(imp, &models::ins(), steps, op),
        ("f64", "n6m3") => case::<f64, 6, 3>(imp, &models::constant_velocity(), steps, op),
        ("f64", "n15m6") => case::<f64, 15, 6>(imp, &models::gnss_ins(), steps, op),
        ("f64", "n6m2") => case::<f64, 6, 2>(imp, &models::dense_h(), steps, op),
        ("f32", "n6m2") => case::<f32, 6, 2>(imp, &models::dense_h().cast(), steps, op),
        ("f32", "n3m1") => case::<f32, 3, 1>(imp, &models::ins().cast(), steps, op),
        ("f32", "n6m3") => case::<f32, 6, 3>(imp, &models::constant_velocity().cast(), steps, op),
        ("f32", "n15m6") => case::<f32, 15, 6>(imp, &models::gnss_ins().cast(), steps, op),
        ("f64", "n9m3") => case::<f64, 9, 3>(imp, &scaling_model(), steps, op),
        ("f64", "n12m4") => case::<f64, 12, 4>(imp, &scaling_model(), steps, op),
        ("f64", "n24m8") => case::<f64, 24, 8>(imp, &scaling_model(), steps, op),
        _ => panic!("unknown case {ty} {shape}"),
    }
}
