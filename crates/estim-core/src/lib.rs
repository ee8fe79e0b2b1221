//! # estim-core
//!
//! The `no_std` core of [estim](https://docs.rs/estim): compile-time dimensioned model
//! traits, the validated Gaussian [`Estimate`], the [`Error`] type, the small dense linear
//! algebra the filters need, and the [`KalmanFilter`] of the guide's [Kalman filter loop][] in the
//! three covariance forms of [covariance forms][] ([`Joseph`], the default; [`Ud`];
//! [`SquareRoot`]).
//!
//! Dimensions are const generics over nalgebra's [`SMatrix`](nalgebra::SMatrix) and
//! [`SVector`](nalgebra::SVector): a measurement of the wrong size, or a transition matrix
//! that does not match the state, is a compile error. Everything lives on the stack;
//! [`KalmanFilter::predict`] and [`KalmanFilter::update`] never allocate.
//!
//! ## The models
//!
//! The filter consumes a discrete-time step
//! $$x_{k+1} = f(x_k) + w_k,\qquad w_k \sim \mathcal N(0, Q_k),\qquad
//!   z_k = h(x_k) + v_k,\qquad v_k \sim \mathcal N(0, R_k)$$
//! (the guide's [state-space model][]). A linear model is the special case $f(x) = \Phi x$,
//! $h(x) = H x$, whose Jacobians are its matrices. The traits say what a model is; a model
//! implements only what its mathematics has:
//!
//! - [`SystemModel`]: the dynamics $f$, continuous ($\dot x = f(x, u, t)$) or discrete
//!   ($x_{k+1} = f(x_k, u_k)$) with a known input $u$ (`()` when there is none), selected by
//!   its [`TimeDomain`];
//! - [`NoiseModel`]: the process noise, a continuous intensity $G Q G^\mathsf{T}$ or a
//!   discrete covariance $Q_d$;
//! - [`MeasurementModel`]: $h(x)$, the measurement noise $R$ and the residual;
//! - [`SystemJacobian`] and [`MeasurementJacobian`]: $\partial f/\partial x$ and
//!   $\partial h/\partial x$, for the filters that linearize (the Kalman filter, the EKF,
//!   the discretizers) and no others;
//! - [`ProcessModel`]: the mean $f(\hat x, u)$ and the noise $Q_d$ of a step with its known
//!   input $u$, what the sigma-point filters, the truth simulator and the Monte Carlo
//!   harness propagate with; [`ProcessJacobian`]: the linearized step
//!   $(f(\hat x, u), \Phi, Q_d)$ the Kalman filter's predict consumes. Both are implemented
//!   for every discrete `(system, noise)` pair (the second when the system is a
//!   [`SystemJacobian`]) and for continuous models with a discretizer (the mean of a
//!   nonlinear one integrated by [`rk4`] in substeps, $\Phi$ and $Q_d$ linearized at the
//!   step's midpoint: the guide's [nonlinear continuous models][], [`Integration`]).
//!
//! A model declares its [`Linearity`] (the guide's [declared linearity][]): a continuous model
//! declared [`Linearity::Linear`] is propagated as $\Phi \hat x$, one declared
//! [`Linearity::Affine`] as $\Phi \hat x + \Gamma b$, any other is integrated. A matrix a
//! model stores is lent to the filter ([`Lent::Borrowed`]), one computed for the call is
//! handed over ([`Lent::Owned`]); that decides only whether it is copied. Structure is found in
//! the matrices themselves: an $H$ made of rows of the identity is gathered instead of
//! multiplied, last rows of $\Phi$ that are zero off the diagonal (Gauss–Markov states) are
//! skipped — each with the same result to the bit as the dense products.
//!
//! ## Failure is a value
//!
//! Every fallible operation returns [`Result`] with [`Error`]. A failed predict or update
//! leaves the filter bit-for-bit as it was; one that succeeds leaves a positive-definite
//! covariance, at any conditioning, in f32 too ([`covariance`](crate::CovarianceForm)
//! forms, the guide's [covariance forms][]).
//!
//! ## Reading the update path
//!
//! [`KalmanFilter::update`] (kalman.rs) prepares the measurement once (`linearize`:
//! residual, $H$ and $R$ lent or computed, every input checked; the same preparation serves
//! `innovation`, `gain` and `posterior`) and hands it to the form's
//! [`CovarianceFactor`] (covariance/joseph.rs, ud.rs, sqrt.rs), which computes the new state
//! and factor and ends in one place: accept (commit) or refuse (nothing written).
//! [`reference`](mod@reference) is the same filter written as the textbook writes it; the property tests
//! hold every form to it. The product kernel and the factorizations live in [`linalg`].
//!
//! ## Features
//!
//! - `std` (default): the platform's math library through nalgebra and num-traits.
//! - `alloc`: the `Vec`-based [`ForwardPass`] and [`SigmaPointForwardPass`] recorders and
//!   `rts_smooth`, `sigma_point_rts_smooth`, `iterated_extended_smoother` without `std`.
//! - `serde` (`no_std` too): [`Estimate`], the linear models, [`LinearMeasurement`],
//!   [`Step`] and [`FormKind`] serialize as their defining fields and deserialize through
//!   their validating constructors (an indefinite covariance is an error naming it, never a
//!   value). With serde_json, enable its `float_roundtrip` feature for bit-exact restores.
//!
//! [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
//! [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
//! [state-space model]: crate::guide::models#the-state-space-model
//! [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
//! [declared linearity]: crate::guide::models#declared-linearity
#![no_std]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

/// Runs `$body` with `$i` = 0, 1, …, `$n` − 1 in order: up to six, written out one by
/// one with `$i` a constant, so that every loop bound in the body that depends on it is a
/// constant too; beyond, as a loop. For the sweeps of the factored forms and the proof of a
/// covariance, whose loop over the columns the compiler does not unroll (its body is
/// large), leaving their inner loops of a few iterations each with a run-time bound. `$n`
/// is a const generic: the match is decided at compile time, and `?` in the body returns
/// from the enclosing function.
macro_rules! unrolled {
    ($n:expr, $i:ident => $body:block) => {
        match $n {
            0 => {}
            1 => {{ let $i: usize = 0; $body }}
            2 => {{ let $i: usize = 0; $body } { let $i: usize = 1; $body }}
            3 => {{ let $i: usize = 0; $body } { let $i: usize = 1; $body } { let $i: usize = 2; $body }}
            4 => {
                { let $i: usize = 0; $body } { let $i: usize = 1; $body }
                { let $i: usize = 2; $body } { let $i: usize = 3; $body }
            }
            5 => {
                { let $i: usize = 0; $body } { let $i: usize = 1; $body }
                { let $i: usize = 2; $body } { let $i: usize = 3; $body }
                { let $i: usize = 4; $body }
            }
            6 => {
                { let $i: usize = 0; $body } { let $i: usize = 1; $body }
                { let $i: usize = 2; $body } { let $i: usize = 3; $body }
                { let $i: usize = 4; $body } { let $i: usize = 5; $body }
            }
            _ => {
                for $i in 0..$n $body
            }
        }
    };
}

pub mod chi2;
mod covariance;
mod discretize;
mod ekf;
mod error;
mod estimate;
mod expm;
mod gate;
pub mod guide;
pub mod history;
mod integrate;
mod jacobian;
mod kalman;
pub mod linalg;
mod manifold;
mod model;
pub mod params;
pub mod reference;
mod scalar;
#[cfg(feature = "serde")]
mod serde_impls;
pub mod sigma;
mod smoother;
mod under_test;

pub use covariance::{
    CholeskyFactor, CovarianceFactor, CovarianceForm, DenseFactor, FormKind, Joseph, SquareRoot,
    Ud, UdFactor, UnknownForm,
};
pub use discretize::{
    Discretized, Discretizer, FirstOrder, Method, Trapezoid, VanLoan, WithIntegration, first_order,
    trapezoid, van_loan,
};
pub use ekf::ExtendedKalmanFilter;
pub use error::{Error, Quantity};
pub use estimate::Estimate;
pub use expm::{BlockUpperTriangular, expm, expm_block_upper_triangular};
pub use gate::ChiSquareGate;
pub use integrate::{Integration, LinearizationPoint, Substeps, rk4};
pub use jacobian::{
    JacobianCheck, central_difference, check_continuous_jacobian, check_measurement_jacobian,
    check_system_jacobian, compare_jacobians,
};
pub use kalman::{Innovation, IteratedUpdate, Iteration, KalmanFilter, Posterior, update_gaussian};
pub use manifold::Manifold;
pub use model::{
    Continuous, ContinuousLinearSystem, ContinuousNoise, Discrete, DiscreteLinearSystem,
    DiscreteNoise, DiscreteStep, Lent, LinearMeasurement, Linearity, MeasurementJacobian,
    MeasurementModel, NoiseModel, ProcessJacobian, ProcessModel, Step, SystemJacobian, SystemModel,
    TimeDomain,
};
pub use scalar::Real;
pub use sigma::{
    Cubature, CubatureKalmanFilter, DenseCovariance, GaussHermite, GaussHermiteKalmanFilter,
    MeanIteration, PredictedStep, SigmaPointFilter, SigmaPointForm, SigmaPoints, Transformed,
    Unscented, UnscentedKalmanFilter, unscented_transform,
};
pub use smoother::sigma_point::{
    SigmaPointRecord, sigma_point_rts_smooth_into, sigma_point_rts_step,
};
pub use smoother::{FilterRecord, rts_smooth_into, rts_step};
#[cfg(feature = "alloc")]
pub use smoother::{
    ForwardPass, SmoothedTrajectory, iterated_extended_smoother, rts_smooth,
    sigma_point::{SigmaPointForwardPass, sigma_point_rts_smooth},
};
pub use under_test::{FilterUnderTest, KalmanUnderTest, SigmaUnderTest};

/// The items most users need, for a glob import: `use estim_core::prelude::*;`.
pub mod prelude {
    pub use crate::ChiSquareGate;
    pub use crate::{
        Continuous, ContinuousLinearSystem, ContinuousNoise, Discrete, DiscreteLinearSystem,
        DiscreteNoise, DiscreteStep, Error, Estimate, Innovation, Iteration, KalmanFilter, Lent,
        LinearMeasurement, Linearity, Manifold, MeasurementJacobian, MeasurementModel, NoiseModel,
        Posterior, ProcessJacobian, ProcessModel, Real, Step, SystemJacobian, SystemModel,
    };
    pub use crate::{CovarianceForm, FormKind, Joseph, SquareRoot, Ud};
    pub use crate::{
        Cubature, CubatureKalmanFilter, SigmaPointFilter, Unscented, UnscentedKalmanFilter,
    };
    pub use crate::{Discretized, Discretizer, FirstOrder, Method, Trapezoid, VanLoan};
    pub use crate::{ExtendedKalmanFilter, FilterRecord, rts_smooth_into};
    #[cfg(feature = "alloc")]
    pub use crate::{ForwardPass, iterated_extended_smoother, rts_smooth};
    pub use crate::{Integration, LinearizationPoint};
    #[cfg(feature = "alloc")]
    pub use crate::{SigmaPointForwardPass, sigma_point_rts_smooth};
    pub use crate::{SigmaPointRecord, sigma_point_rts_smooth_into};
    pub use nalgebra::{SMatrix, SVector};
}
