//! The error type of the consistency tools.

use std::path::PathBuf;

/// Everything that can go wrong in a consistency check.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter or a model was refused by estim's core (an invalid confidence level, a
    /// covariance that is not positive semi-definite, …).
    #[error(transparent)]
    Core(#[from] estim_core::Error),
    /// A step of one Monte Carlo run failed: the truth simulator or the filter under test
    /// returned an error.
    #[error("Monte Carlo run {run}, step {step}: {error}")]
    Run {
        /// The run index (its generator is [`run_rng`](crate::run_rng)`(seed, run)`).
        run: usize,
        /// The time step, 1-based; 0 for the set-up of the run.
        step: usize,
        /// What failed.
        #[source]
        error: estim_core::Error,
    },
    /// The χ² quantile did not converge to a finite value.
    #[error(
        "the chi-square quantile for probability {probability} with {dof} degrees of freedom is not finite"
    )]
    Quantile {
        /// The probability $p$.
        probability: f64,
        /// The degrees of freedom $k$.
        dof: f64,
    },
    /// A plot could not be drawn or written (the `plot` feature's functions only).
    #[error("plot {path}: {message}")]
    Plot {
        /// The file being written.
        path: PathBuf,
        /// What the plotting backend reported (its error's `Display`: plotters' error type
        /// is not part of this crate's API).
        message: String,
    },
}
