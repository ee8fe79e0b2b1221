//! The lecture's figures, as SVG (plotters' SVG backend needs no fonts on the machine).

use crate::plot::{Panel, Rgb, Series, draw, series};
use estim::nav::design::Approach;
use estim::nav::files::{InputRow, OutputRow, TruthRow};
use std::path::{Path, PathBuf};

type BoxError = Box<dyn std::error::Error>;

const TRUTH: Rgb = Rgb(0, 0, 0);
const MEASURED: Rgb = Rgb(170, 170, 170);
const FILTERED: Rgb = Rgb(230, 120, 0);
const OPEN: Rgb = Rgb(0, 110, 200);
const CLOSED: Rgb = Rgb(200, 30, 60);
const SIGMA: Rgb = Rgb(60, 160, 60);
const SIGMA3: Rgb = Rgb(150, 90, 180);

fn color(a: Approach) -> Rgb {
    match a {
        Approach::FilteredInput => FILTERED,
        Approach::OpenLoop => OPEN,
        Approach::ClosedLoop => CLOSED,
    }
}

/// Error bands ±σ and ±3σ of a filter output around zero.
fn bands(out: &[OutputRow], i: usize) -> [Series; 4] {
    let s = |k: f64| {
        out.iter()
            .map(move |r| (r.t, k * r.sigma.map_or(f64::NAN, |s| s[i])))
    };
    [
        series("±σ", SIGMA, s(1.0)),
        series("", SIGMA, s(-1.0)),
        series("±3σ", SIGMA3, s(3.0)),
        series("", SIGMA3, s(-3.0)),
    ]
}

/// All figures of the design example; returns the files written.
pub fn design_example(
    dir: &Path,
    inputs: &[InputRow],
    truth: &[TruthRow],
    filtered: &[f64],
    results: &[(Approach, Vec<OutputRow>, f64)],
) -> Result<Vec<PathBuf>, BoxError> {
    let mut written = Vec::new();
    let mut save = |name: &str, panels: Vec<Panel<'_>>| -> Result<(), BoxError> {
        let path = dir.join(name);
        draw(&path, &panels)?;
        written.push(path);
        Ok(())
    };
    let truth_line =
        |f: fn(&TruthRow) -> f64| series("truth", TRUTH, truth.iter().map(move |r| (r.t, f(r))));

    save(
        "acceleration.svg",
        vec![
            Panel {
                title: "True and measured acceleration".into(),
                y_label: "acceleration [m/s²]",
                lines: vec![
                    series(
                        "measured ã",
                        MEASURED,
                        inputs.iter().map(|r| (r.t, r.accel)),
                    ),
                    truth_line(|r| r.a),
                ],
            },
            Panel {
                title: "Approach 1: filtered acceleration (2nd-order Butterworth)".into(),
                y_label: "acceleration [m/s²]",
                lines: vec![
                    series(
                        "filtered",
                        FILTERED,
                        inputs.iter().zip(filtered).map(|(r, f)| (r.t, *f)),
                    ),
                    truth_line(|r| r.a),
                ],
            },
        ],
    )?;

    let estimate_lines = |f: fn(&OutputRow) -> f64| -> Vec<Series> {
        results
            .iter()
            .map(|(a, out, _)| series(a.name(), color(*a), out.iter().map(move |r| (r.t, f(r)))))
            .collect()
    };
    let mut position = estimate_lines(|r| r.p);
    position.push(truth_line(|r| r.p));
    let mut velocity = estimate_lines(|r| r.v);
    velocity.push(truth_line(|r| r.v));
    save(
        "position_velocity.svg",
        vec![
            Panel {
                title: "Position: the three approaches against the truth (open and closed loop overlap)".into(),
                y_label: "position [m]",
                lines: position,
            },
            Panel {
                title: "Velocity: the three approaches against the truth".into(),
                y_label: "velocity [m/s]",
                lines: velocity,
            },
        ],
    )?;

    for (approach, out, _) in results {
        let error = |f: fn(&OutputRow) -> f64, g: fn(&TruthRow) -> f64| {
            out.iter().zip(truth).map(move |(o, t)| (o.t, g(t) - f(o)))
        };
        let mut p_lines = vec![series(
            "position error",
            color(*approach),
            error(|r| r.p, |r| r.p),
        )];
        let mut v_lines = vec![series(
            "velocity error",
            color(*approach),
            error(|r| r.v, |r| r.v),
        )];
        if out.first().is_some_and(|r| r.sigma.is_some()) {
            p_lines.extend(bands(out, 0));
            v_lines.extend(bands(out, 1));
        }
        save(
            &format!("errors_{}.svg", approach.name()),
            vec![
                Panel {
                    title: format!("{}: position error (truth − estimate)", approach.name()),
                    y_label: "position error [m]",
                    lines: p_lines,
                },
                Panel {
                    title: format!("{}: velocity error (truth − estimate)", approach.name()),
                    y_label: "velocity error [m/s]",
                    lines: v_lines,
                },
            ],
        )?;
    }

    let mut bias = vec![truth_line(|r| r.b)];
    for (approach, out, _) in results {
        if *approach != Approach::FilteredInput {
            bias.push(series(
                approach.name(),
                color(*approach),
                out.iter().map(|r| (r.t, r.b)),
            ));
        }
    }
    if let Some((_, closed, _)) = results.iter().find(|(a, _, _)| *a == Approach::ClosedLoop) {
        let band = |k: f64| {
            closed
                .iter()
                .map(move |r| (r.t, r.b + k * r.sigma.map_or(f64::NAN, |s| s[2])))
        };
        bias.push(series("closed-loop ±σ", SIGMA, band(1.0)));
        bias.push(series("", SIGMA, band(-1.0)));
    }
    save(
        "bias.svg",
        vec![Panel {
            title: "Accelerometer bias: estimates against the true bias".into(),
            y_label: "bias [m/s²]",
            lines: bias,
        }],
    )?;
    Ok(written)
}

/// Position, velocity and bias estimates of one run with their ±σ and ±3σ bands.
pub fn estimate(path: &Path, name: &str, out: &[OutputRow]) -> Result<(), BoxError> {
    let mut panels = Vec::new();
    type Column = fn(&OutputRow) -> f64;
    let quantities: [(&str, &str, Column); 3] = [
        ("position", "position [m]", |r| r.p),
        ("velocity", "velocity [m/s]", |r| r.v),
        ("bias", "bias [m/s²]", |r| r.b),
    ];
    for (i, (what, unit, f)) in quantities.into_iter().enumerate() {
        let mut lines = vec![series(what, CLOSED, out.iter().map(move |r| (r.t, f(r))))];
        if out.first().is_some_and(|r| r.sigma.is_some()) {
            let band = move |k: f64| {
                out.iter()
                    .map(move |r| (r.t, f(r) + k * r.sigma.map_or(f64::NAN, |s| s[i])))
            };
            lines.push(series("±σ", SIGMA, band(1.0)));
            lines.push(series("", SIGMA, band(-1.0)));
            lines.push(series("±3σ", SIGMA3, band(3.0)));
            lines.push(series("", SIGMA3, band(-3.0)));
        }
        panels.push(Panel {
            title: format!("{name}: {what} estimate"),
            y_label: unit,
            lines,
        });
    }
    draw(path, &panels)
}
