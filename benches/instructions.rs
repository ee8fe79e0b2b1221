//! Instruction counts of the predict/update step under callgrind (issue 6): the same
//! subjects, models and measurement streams as the criterion benchmark, run a fixed
//! number of steps so that `valgrind --tool=callgrind` counts instructions — repeatable
//! on a noisy machine where wall-clock times are not.
//!
//! `scripts/instructions.py` runs it twice per case (a short and a long run) and prints
//! the difference per step, which removes the setup:
//!
//! ```text
//! cargo bench --bench instructions --no-run
//! python3 scripts/instructions.py
//! ```
//!
//! Usage of the binary itself: `instructions IMPL TYPE CASE STEPS` with IMPL one of
//! `estim`, `baseline`, `adskalman`, `multicalc`, TYPE `f64` or `f32`, CASE `n3m1`,
//! `n6m3` or `n15m6`; it runs STEPS steps of predict+update (or, with a fifth argument
//! `predict` or `update`, of that call alone).

#[path = "estim/baseline.rs"]
mod baseline;
#[allow(dead_code)]
#[path = "estim/kalman.rs"]
mod kalman;
#[path = "estim/models.rs"]
mod models;

use estim::nalgebra::{Const, DimMin};
use estim::prelude::Real;
use kalman::{
    AdsSubject, BaselineSubject, EstimSelectorSubject, EstimSubject, MulticalcSubject, Subject,
};
use models::Model;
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

fn case<T, const N: usize, const M: usize>(
    implementation: &str,
    model: &Model<T, N, M>,
    steps: usize,
    op: Op,
) where
    T: Real + multicalc::Numeric,
    Const<M>: DimMin<Const<M>, Output = Const<M>>,
{
    match implementation {
        "estim" => run(&mut EstimSubject::new(model), steps, op),
        "estim-selector" => run(
            &mut EstimSelectorSubject::new(model).expect("a selector H"),
            steps,
            op,
        ),
        "baseline" => run(&mut BaselineSubject::new(model), steps, op),
        "adskalman" => run(&mut AdsSubject::new(model), steps, op),
        "multicalc" => run(&mut MulticalcSubject::new(model), steps, op),
        other => panic!("unknown implementation {other}"),
    }
}

/// Interleaved timing: rounds of `steps` steps of estim, the baseline and adskalman in
/// turn, printing the median over rounds of the time per step and of the ratios
/// estim/baseline and estim/adskalman. Interleaving cancels the slow drifts of a shared
/// machine that separate benchmark runs suffer; a development aid beside criterion.
fn ratios<T, const N: usize, const M: usize>(model: &Model<T, N, M>, op: Op, rounds: usize)
where
    T: Real + multicalc::Numeric,
    Const<M>: DimMin<Const<M>, Output = Const<M>>,
{
    use std::time::Instant;
    let steps = (2_000_000 / (N * N * N + 50)).max(200);
    let mut e = EstimSubject::new(model);
    // The random models of the scaling series have no selector H.
    let mut sel = EstimSelectorSubject::new(model);
    let mut b = BaselineSubject::new(model);
    let mut a = AdsSubject::new(model);
    let time = |f: &mut dyn FnMut()| {
        let t0 = Instant::now();
        f();
        t0.elapsed().as_secs_f64() * 1e9 / steps as f64
    };
    let (mut te, mut tb, mut ta, mut ts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds {
        te.push(time(&mut || run(&mut e, steps, op)));
        if let Some(sel) = sel.as_mut() {
            ts.push(time(&mut || run(sel, steps, op)));
        }
        tb.push(time(&mut || run(&mut b, steps, op)));
        ta.push(time(&mut || run(&mut a, steps, op)));
    }
    // NaN for a subject not timed (no selector H).
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let mut re: Vec<f64> = te.iter().zip(&tb).map(|(e, b)| e / b).collect();
    let mut ra: Vec<f64> = te.iter().zip(&ta).map(|(e, a)| e / a).collect();
    let mut rs: Vec<f64> = ts.iter().zip(&tb).map(|(s, b)| s / b).collect();
    let mut rsa: Vec<f64> = ts.iter().zip(&ta).map(|(s, a)| s / a).collect();
    println!(
        "estim {:.1} ns  estim-selector {:.1} ns  baseline {:.1} ns  adskalman {:.1} ns  \
         estim/baseline {:.3}  estim/adskalman {:.3}  selector/baseline {:.3}  selector/adskalman {:.3}",
        median(&mut te),
        median(&mut ts),
        median(&mut tb),
        median(&mut ta),
        median(&mut re),
        median(&mut ra),
        median(&mut rs),
        median(&mut rsa)
    );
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
        let rounds = 41;
        match (args[1].as_str(), args[2].as_str()) {
            ("f64", "n3m1") => ratios::<f64, 3, 1>(&models::ins(), op, rounds),
            ("f64", "n6m3") => ratios::<f64, 6, 3>(&models::constant_velocity(), op, rounds),
            ("f64", "n15m6") => ratios::<f64, 15, 6>(&models::gnss_ins(), op, rounds),
            ("f32", "n3m1") => ratios::<f32, 3, 1>(&models::ins().cast(), op, rounds),
            ("f32", "n6m3") => ratios::<f32, 6, 3>(&models::constant_velocity().cast(), op, rounds),
            ("f32", "n15m6") => ratios::<f32, 15, 6>(&models::gnss_ins().cast(), op, rounds),
            ("f64", "n9m3") => ratios::<f64, 9, 3>(&scaling_model(), op, rounds),
            ("f64", "n12m4") => ratios::<f64, 12, 4>(&scaling_model(), op, rounds),
            ("f64", "n24m8") => ratios::<f64, 24, 8>(&scaling_model(), op, rounds),
            _ => panic!("unknown case"),
        }
        return;
    }
    // `cargo bench` runs every bench binary with `--bench`: nothing to do then.
    if !(4..=5).contains(&args.len()) {
        eprintln!(
            "usage: instructions IMPL f64|f32 n3m1|n6m3|n15m6 STEPS [both|predict|update] \
             (f64 also n9m3, n12m4, n24m8: the scaling series)"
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
        ("f64", "n3m1") => case::<f64, 3, 1>(imp, &models::ins(), steps, op),
        ("f64", "n6m3") => case::<f64, 6, 3>(imp, &models::constant_velocity(), steps, op),
        ("f64", "n15m6") => case::<f64, 15, 6>(imp, &models::gnss_ins(), steps, op),
        ("f32", "n3m1") => case::<f32, 3, 1>(imp, &models::ins().cast(), steps, op),
        ("f32", "n6m3") => case::<f32, 6, 3>(imp, &models::constant_velocity().cast(), steps, op),
        ("f32", "n15m6") => case::<f32, 15, 6>(imp, &models::gnss_ins().cast(), steps, op),
        ("f64", "n9m3") => case::<f64, 9, 3>(imp, &scaling_model(), steps, op),
        ("f64", "n12m4") => case::<f64, 12, 4>(imp, &scaling_model(), steps, op),
        ("f64", "n24m8") => case::<f64, 24, 8>(imp, &scaling_model(), steps, op),
        _ => panic!("unknown case {ty} {shape}"),
    }
}
