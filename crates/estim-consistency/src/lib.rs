//! # estim-consistency
//!
//! A filter that runs is not a filter that is right. This crate checks that a filter's
//! covariance tells the truth about its errors (the guide's [Kalman filter loop][]):
//!
//! - [`nees`] and [`nis`]: the normalized estimation error squared
//!   $\epsilon = e^\mathsf{T} P^{-1} e$, $e = x - \hat x$, $\chi^2(n)$ for a consistent
//!   $n$-state filter, and the normalized innovation squared $\nu^\mathsf{T} S^{-1}\nu$,
//!   $\chi^2(m)$;
//! - [`chi_square_quantile`] and [`AcceptanceInterval`]: for $K$ Monte Carlo runs the
//!   averaged NEES lies in $[\chi^2_{(1-c)/2}(Kn)/K,\ \chi^2_{(1+c)/2}(Kn)/K]$ with
//!   probability $c$ (default [`DEFAULT_CONFIDENCE`] = 95 %);
//! - [`TruthSimulator`]: the truth of any model (a [`ProcessModel`] with its known inputs and
//!   a [`MeasurementModel`]), $x_0 \sim \mathcal N(\hat x_0, P_0)$, the mean
//!   $f(x_k, u_k)$, process noise from $Q_d(x_k, u_k)$, measurement noise from $R$ —
//!   singular ones included ([`GaussianSampler`]) — all from one seeded generator;
//! - [`MonteCarlo`]: $K$ seeded runs of simulator and filter ([`FilterUnderTest`], which
//!   [`KalmanUnderTest`] implements for estim's [`KalmanFilter`] and [`SigmaUnderTest`] for
//!   its sigma-point filters; all three are estim-core's, re-exported here), the same known
//!   inputs to both ([`MonteCarlo::inputs`]), in parallel with rayon and bit-identical
//!   whatever the thread count, giving a [`Report`] of the averaged NEES and NIS per step
//!   against their intervals and the innovations' [`Whiteness`];
//! - [`whiteness`](whiteness()): the normalized autocorrelation of an innovation sequence at lags
//!   $1..L$ with its band $\pm z/\sqrt N$ and a portmanteau test;
//! - [`plot_report`] (feature `plot`): the averaged NEES and NIS over time with the χ²
//!   band, as SVG.
//!
//! ## Features
//!
//! Both off by default, so the checks themselves compile no plotting or terminal stack:
//!
//! - `plot`: the [`plot`] module — [`plot_report`] and the SVG figures the
//!   examples draw, through plotters' SVG backend (no fonts needed on the machine). Its API
//!   is the crate's own: colours are `plot::Rgb`, failures [`Error::Plot`].
//! - `progress`: [`MonteCarlo::progress`], a progress bar on stderr (indicatif) for long
//!   checks.
//!
//! ```
//! use estim_consistency::{KalmanUnderTest, MonteCarlo};
//! use estim_core::{DiscreteLinearSystem, DiscreteNoise, Estimate, LinearMeasurement};
//! use nalgebra::{Matrix1, Matrix2, RowVector2, Vector2};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // A constant-velocity target (the double integrator of the guide's chapter on discretization), position measured.
//! let dt = 0.1_f64;
//! let q_d = Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt) * 0.25;
//! let process = (
//!     DiscreteLinearSystem::new(Matrix2::new(1.0, dt, 0.0, 1.0))?,
//!     DiscreteNoise::new(q_d)?,
//! );
//! let sensor = LinearMeasurement::new(RowVector2::new(1.0, 0.0), Matrix1::new(4.0))?;
//! let initial = Estimate::new(Vector2::zeros(), Matrix2::new(25.0, 0.0, 0.0, 4.0))?;
//!
//! // 50 runs of 100 steps; the filter is built on the truth's own models.
//! let report = MonteCarlo::new(process, sensor, initial, dt)?
//!     .runs(50)
//!     .steps(100)
//!     .seed(7)
//!     .run(|x0| KalmanUnderTest::new(*x0, process, sensor))?;
//! assert!(report.nees_passes() && report.nis_passes());
//! // The summary (`Display`): runs, verdicts, intervals and the share of steps inside.
//! println!("{report:.2}");
//! // Or any part of it.
//! println!(
//!     "NEES {:.2}, {:.0} % of the steps in {:.2}",
//!     report.nees.time_average(),
//!     100.0 * report.nees.fraction_inside(),
//!     report.nees.interval,
//! );
//! # Ok(()) }
//! ```
//!
//! [`ProcessModel`]: estim_core::ProcessModel
//! [`MeasurementModel`]: estim_core::MeasurementModel
//! [`KalmanFilter`]: estim_core::KalmanFilter
//!
//! [Kalman filter loop]: estim_core::guide::kalman_filter#the-filter-loop
#![cfg_attr(feature = "plot", doc = "[`plot_report`]: plot::plot_report")]
#![cfg_attr(feature = "plot", doc = "[`plot`]: mod@plot")]
#![cfg_attr(not(feature = "plot"), doc = "[`plot_report`]: #features")]
#![cfg_attr(not(feature = "plot"), doc = "[`plot`]: #features")]
#![cfg_attr(
    feature = "progress",
    doc = "[`MonteCarlo::progress`]: MonteCarlo::progress"
)]
#![cfg_attr(not(feature = "progress"), doc = "[`MonteCarlo::progress`]: #features")]

mod chi2;
mod display;
mod error;
mod metrics;
mod monte_carlo;
#[cfg(feature = "plot")]
pub mod plot;
mod sampler;
mod truth;
mod whiteness;

pub use chi2::{
    AcceptanceInterval, DEFAULT_CONFIDENCE, chi_square_cdf, chi_square_quantile,
    normal_quantile_two_sided, student_t_quantile_two_sided,
};
pub use error::Error;
pub use metrics::{nees, nis, standardized_innovation};
// The filter a `MonteCarlo` check drives and its wrappers for estim's filters: estim-core's
// own, re-exported (one definition).
pub use estim_core::{FilterUnderTest, KalmanUnderTest, SigmaUnderTest};
pub use monte_carlo::{MonteCarlo, Report, StatisticSeries, run_rng};
#[cfg(feature = "plot")]
pub use plot::plot_report;
pub use sampler::GaussianSampler;
pub use truth::TruthSimulator;
pub use whiteness::{Whiteness, autocorrelation, whiteness};
