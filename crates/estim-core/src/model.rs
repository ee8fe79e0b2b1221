//! The model traits and the linear models.
//!
//! the guide's [state-space model][]: the continuous model $\dot x = F x + G w$,
//! $E\\\\{w w^\mathsf{T}\\\\} = Q\\\\,\delta$, and the discrete model
//! $x_k = \Phi_{k-1} x_{k-1} + w_{k-1}$, $E\\\\{w_k w_k^\mathsf{T}\\\\} = Q_k$,
//! $z_k = H_k x_k + v_k$, $E\\\\{v_k v_k^\mathsf{T}\\\\} = R_k$.
//!
//! [state-space model]: crate::guide::models#the-state-space-model

use crate::covariance::Decorrelation;
use crate::linalg::{ensure_finite, is_finite, validate_psd};
use crate::{Error, Manifold, Quantity, Real};
use nalgebra::{SMatrix, SVector};

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::Discrete {}
    impl Sealed for super::Continuous {}
}

/// The time domain a model is written in: [`Discrete`] or [`Continuous`]. Sealed.
pub trait TimeDomain: sealed::Sealed {
    /// `true` for [`Continuous`].
    const CONTINUOUS: bool;
}

/// Marker: the model maps the state over one step, $x_{k+1} = f(x_k)$, and its noise is the
/// covariance accumulated over the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Discrete {}

/// Marker: the model gives the state derivative, $\dot x = f(x, t)$, and its noise is a
/// white-noise intensity; a discretizer turns it into a discrete step (the guide's
/// [discretization][]).
///
/// [discretization]: crate::guide::discretization#three-discretizers
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Continuous {}

impl TimeDomain for Discrete {
    const CONTINUOUS: bool = false;
}
impl TimeDomain for Continuous {
    const CONTINUOUS: bool = true;
}

/// One time step: from time `t` to `t + dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<T> {
    /// Start of the step.
    pub t: T,
    /// Length of the step, $dt \ge 0$.
    pub dt: T,
}

impl<T: Real> Step<T> {
    /// A step from `t` of length `dt`, refused unless both are finite and `dt ≥ 0`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `dt` or `t`.
    #[inline]
    pub fn new(t: T, dt: T) -> Result<Self, Error> {
        // One subtraction and one comparison per check, on the path of every predict.
        if is_finite(dt) && dt >= T::zero() && is_finite(t) {
            Ok(Step { t, dt })
        } else {
            Err(Self::refusal(t, dt))
        }
    }

    /// The step of length `dt` from a filter's time `time`, and its end `time + dt`: the one
    /// step check of every filter (a step [`new`](Self::new) accepts, with a finite end).
    ///
    /// # Errors
    /// As [`new`](Self::new); [`Error::NonFiniteResult`] for [`Quantity::Time`] if the end
    /// overflows.
    #[inline]
    pub(crate) fn advance(time: T, dt: T) -> Result<(Self, T), Error> {
        let step = Self::new(time, dt)?;
        let end = time + dt;
        if !is_finite(end) {
            return Err(Error::NonFiniteResult {
                quantity: Quantity::Time,
            });
        }
        Ok((step, end))
    }

    /// The error of [`new`](Self::new), off the hot path.
    #[cold]
    #[inline(never)]
    fn refusal(t: T, dt: T) -> Error {
        if !dt.is_finite() || dt < T::zero() {
            Error::InvalidParameter {
                name: "dt",
                value: dt.to_f64(),
                requirement: "finite and >= 0",
            }
        } else {
            Error::InvalidParameter {
                name: "t",
                value: t.to_f64(),
                requirement: "finite",
            }
        }
    }
}

/// A matrix a model hands to a filter: lent by reference when the model stores it (a
/// linear model's $\Phi$, $H$, $Q_d$, $R$), owned when it is computed for the call (the
/// Jacobian of a nonlinear model at $x$).
///
/// What a model returns decides whether a filter reads the matrix where it is stored or
/// copies it: a time-invariant model lends and costs no copy per step. It decides nothing
/// else: whether the model is linear is what it declares ([`Linearity`]). A filter reads
/// the matrix through [`Deref`](core::ops::Deref) either way. There is no `From`
/// conversion: `Lent::Owned(m)` and `Lent::Borrowed(&m)` say which, and a matrix of the
/// wrong size is reported as such ("expected 2, found 3").
///
/// ```
/// use estim_core::Lent;
/// use nalgebra::Matrix2;
/// let stored = Matrix2::new(1.0, 0.1, 0.0, 1.0);
/// let lent: Lent<'_, Matrix2<f64>> = Lent::Borrowed(&stored);
/// let owned: Lent<'_, Matrix2<f64>> = Lent::Owned(stored * 2.0);
/// assert_eq!(*lent * 2.0, *owned);
/// ```
#[derive(Debug, Clone, Copy)]
pub enum Lent<'a, A> {
    /// Stored by the model, lent for the call.
    Borrowed(&'a A),
    /// Computed for the call.
    Owned(A),
}

impl<A: Copy> Lent<'_, A> {
    /// The value itself (a copy when borrowed).
    #[inline]
    pub fn into_owned(self) -> A {
        match self {
            Lent::Borrowed(a) => *a,
            Lent::Owned(a) => a,
        }
    }
}

impl<A> core::ops::Deref for Lent<'_, A> {
    type Target = A;
    #[inline(always)]
    fn deref(&self) -> &A {
        match self {
            Lent::Borrowed(a) => a,
            Lent::Owned(a) => a,
        }
    }
}

/// Two lent matrices are equal when their values are, however each is held.
impl<A: PartialEq> PartialEq for Lent<'_, A> {
    #[inline]
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

/// What a model declares about the form of its dynamics (the guide's [declared linearity][]): the
/// filters and the discretizers read it from the model, never from how the model hands over a
/// matrix.
///
/// - [`Linear`](Self::Linear): $f(x, u, t) = F(t)\\,x$ (continuous) or $\Phi_k x$ (discrete),
///   with no input and no offset. A discretizer propagates the mean as $\Phi \hat x$ and
///   never calls [`dynamics`](SystemModel::dynamics).
/// - [`Affine`](Self::Affine): $f(x, u, t) = F(t)\\,x + b(u, t)$, an offset or a known input
///   (gravity, $B u$). A discretizer propagates the mean as $\Phi \hat x + \Gamma b$ with
///   $\Gamma = \int_0^{dt} e^{F\tau} d\tau$ in the method's own approximation (the input held
///   over the step, the guide's [known inputs][]), $b = f(\hat x, u, t_m) - F \hat x$ at the step's
///   midpoint.
/// - [`Nonlinear`](Self::Nonlinear) (the default): anything else; a continuous mean is
///   integrated ([`rk4`](crate::rk4), the guide's [nonlinear continuous models][]).
///
/// Declaring less than the model is (a linear model left as `Nonlinear`) costs only speed:
/// the integration of a linear model converges to $\Phi \hat x$. Declaring more (a nonlinear
/// model declared `Linear`) is wrong, and the filters believe it.
///
/// A continuous model that declares itself linear: its mean is $\Phi \hat x$ to the bit, and
/// its Jacobian may be lent or owned, which says nothing about linearity.
///
/// ```
/// use estim_core::prelude::*;
/// use nalgebra::{Matrix1, Vector1};
///
/// /// Linear drag on a speed, v̇ = −k v.
/// struct Drag {
///     f: Matrix1<f64>,
/// }
/// impl SystemModel<f64, 1> for Drag {
///     type Domain = Continuous;
///     fn linearity(&self) -> Linearity {
///         Linearity::Linear
///     }
///     fn dynamics(&self, x: &Vector1<f64>, _: &(), _: Step<f64>) -> Result<Vector1<f64>, Error> {
///         Ok(self.f * x)
///     }
/// }
/// impl SystemJacobian<f64, 1> for Drag {
///     fn jacobian(&self, _: &Vector1<f64>, _: &(), _: Step<f64>)
///         -> Result<Lent<'_, Matrix1<f64>>, Error> {
///         Ok(Lent::Borrowed(&self.f))
///     }
/// }
///
/// # fn main() -> Result<(), Error> {
/// let drag = Drag { f: Matrix1::new(-0.5) };
/// let noise = ContinuousNoise::new(Matrix1::new(1.0), Matrix1::new(0.01))?;
/// let x = Vector1::new(10.0);
/// let step = VanLoan.discretize(&drag, &noise, &x, &(), Step::new(0.0, 0.2)?)?;
/// assert_eq!(step.state, *step.transition_matrix * x);
/// assert!((step.state[0] - 10.0 * (-0.1f64).exp()).abs() < 1e-14);
/// # Ok(()) }
/// ```
///
/// [declared linearity]: crate::guide::models#declared-linearity
/// [known inputs]: crate::guide::models#known-inputs
/// [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Linearity {
    /// $f = F x$: no input, no offset.
    Linear,
    /// $f = F x + b(u, t)$: linear in the state, with an input or offset term.
    Affine,
    /// Anything else (the default).
    #[default]
    Nonlinear,
}

impl Linearity {
    /// `true` for [`Linear`](Self::Linear) and [`Affine`](Self::Affine): the Jacobian does not
    /// depend on the state.
    #[inline]
    pub const fn is_linear_in_state(self) -> bool {
        matches!(self, Linearity::Linear | Linearity::Affine)
    }
}

/// The dynamics of an `N`-state system with a known input of type `U`: $f(x, u, t)$
/// (the guide's [state-space model][], [known inputs][]).
///
/// - Discrete ([`Discrete`]): [`dynamics`](Self::dynamics) is the transition
///   $x(t + dt) = f(x(t), u, t)$.
/// - Continuous ([`Continuous`]): [`dynamics`](Self::dynamics) is the derivative
///   $\dot x = f(x, u, t)$, the input held over the step.
///
/// A model with no input takes `U = ()` (the default). That is all a system *is*; the
/// filters that linearize also need its Jacobian ([`SystemJacobian`]), a sigma-point filter
/// needs nothing more. Paired with a [`NoiseModel`] (and for a continuous model a
/// [`Discretizer`](crate::Discretizer)) it is a [`ProcessModel`]: `(system, noise)` or
/// `(system, noise, discretizer)`.
///
/// A model declares its [`Linearity`]; the default, [`Linearity::Nonlinear`], is always
/// correct. It may refuse where it is not defined ([`Error::Undefined`]) rather than
/// return NaN.
///
/// ```
/// use estim_core::{Discrete, Error, Step, SystemModel};
/// use nalgebra::{Vector2, Vector3};
///
/// /// A differential-drive robot (x, y, θ) driven by odometry u = (v, ω).
/// struct Unicycle;
///
/// impl SystemModel<f64, 3, Vector3<f64>, Vector2<f64>> for Unicycle {
///     type Domain = Discrete;
///     fn dynamics(&self, x: &Vector3<f64>, u: &Vector2<f64>, step: Step<f64>)
///         -> Result<Vector3<f64>, Error> {
///         let (v, w, dt) = (u[0], u[1], step.dt);
///         Ok(Vector3::new(x[0] + v * dt * x[2].cos(), x[1] + v * dt * x[2].sin(), x[2] + w * dt))
///     }
/// }
/// let x = Unicycle.dynamics(&Vector3::zeros(), &Vector2::new(1.0, 0.0), Step::new(0.0, 0.1)?)?;
/// assert!((x[0] - 0.1).abs() < 1e-15);
/// # Ok::<(), Error>(())
/// ```
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `X`: the state's type, a [`Manifold`] (a vector by default).
/// - `U`: the known input of a step (`()` by default: none).
///
/// [state-space model]: crate::guide::models#the-state-space-model
/// [known inputs]: crate::guide::models#known-inputs
#[diagnostic::on_unimplemented(
    message = "`{Self}` is not a system model: `SystemModel<{T}, {N}, {X}, {U}>` is not implemented",
    label = "this needs the dynamics f(x, u, t)",
    note = "implement `SystemModel` (with `type Domain = Discrete` or `Continuous`); a model with no input takes `U = ()`, the default"
)]
pub trait SystemModel<T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>, U = ()> {
    /// [`Discrete`] or [`Continuous`].
    type Domain: TimeDomain;

    /// What the model declares about its form (the guide's [declared linearity][]):
    /// [`Linearity::Nonlinear`] unless overridden.
    ///
    /// [declared linearity]: crate::guide::models#declared-linearity
    #[inline]
    fn linearity(&self) -> Linearity {
        Linearity::Nonlinear
    }

    /// $f(x, u, t)$: the state at the end of `step` (discrete) or $\dot x$ at `step.t`
    /// (continuous).
    ///
    /// # Errors
    /// Whatever the model refuses ([`Error::Undefined`] where it is not defined).
    fn dynamics(&self, x: &X, u: &U, step: Step<T>) -> Result<X, Error>;
}

/// The Jacobian of a [`SystemModel`], for the filters that linearize: $\Phi = \partial f /
/// \partial x$ (discrete) or $F = \partial f/\partial x$ (continuous, evaluated at
/// `step.t`; a discretizer may evaluate it elsewhere in the step).
///
/// A model returns the matrix it stores ([`Lent::Borrowed`]: no copy per step) or the one
/// it computes at `x` ([`Lent::Owned`], written `Lent::Owned(m)`: a wrong size is then
/// reported as "expected 2, found 3", where `.into()` gives a harder `From` error). How it is
/// returned says nothing about linearity: that is [`SystemModel::linearity`].
/// [`check_system_jacobian`](crate::check_system_jacobian) compares a Jacobian with finite differences.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `X`: the state's type, a [`Manifold`] (a vector by default).
/// - `U`: the known input of a step (`()` by default: none).
#[diagnostic::on_unimplemented(
    message = "`{Self}` has no Jacobian: `SystemJacobian<{T}, {N}, {X}, {U}>` is not implemented",
    label = "linearizing needs Φ = ∂f/∂x (or F for a continuous model)",
    note = "implement `SystemJacobian` for the model (return a stored matrix with `Lent::Borrowed(&m)`, one computed at x with `Lent::Owned(m)`), or use a sigma-point filter, which needs none"
)]
pub trait SystemJacobian<T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>, U = ()>:
    SystemModel<T, N, X, U>
{
    /// $\partial f/\partial x$ at `(x, u)`: $\Phi$ (discrete) or $F$ (continuous); for a
    /// state on a manifold, the Jacobian of the correction,
    /// $\partial (f(x \boxplus \delta) \boxminus f(x)) / \partial \delta$ at $\delta = 0$.
    ///
    /// # Errors
    /// Whatever the model refuses.
    fn jacobian(&self, x: &X, u: &U, step: Step<T>) -> Result<Lent<'_, SMatrix<T, N, N>>, Error>;
}

/// The process noise of an `N`-state system, which may depend on the state and the input
/// (the guide's [known inputs][]: noise entering through the input,
/// $Q_d = G_u(x) \Sigma_u G_u(x)^\mathsf{T}$).
///
/// - Discrete: [`covariance`](Self::covariance) is $Q_d$, the covariance of the noise
///   accumulated over `step` (the guide's [state-space model][]).
/// - Continuous: it is the intensity $G Q G^\mathsf{T}$ at `step.t`, with $Q$ the spectral
///   density of the white noise $w$ and $G$ its shaping matrix (the guide's [state-space model][]).
///
/// The stored noises ([`DiscreteNoise`], [`ContinuousNoise`]) implement it for every state
/// and input type, and lend their matrix.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `X`: the state's type, a [`Manifold`] (a vector by default).
/// - `U`: the known input of a step (`()` by default: none).
///
/// [known inputs]: crate::guide::models#known-inputs
/// [state-space model]: crate::guide::models#the-state-space-model
#[diagnostic::on_unimplemented(
    message = "`{Self}` is not a noise model: `NoiseModel<{T}, {N}, {X}, {U}>` is not implemented",
    label = "this needs the process noise Q(x, u, t)",
    note = "use `DiscreteNoise` or `ContinuousNoise` for a constant Q, or implement `NoiseModel` (with the same `Domain` as the system)"
)]
pub trait NoiseModel<T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>, U = ()> {
    /// [`Discrete`] or [`Continuous`].
    type Domain: TimeDomain;

    /// $Q_d$ (discrete) or $G Q G^\mathsf{T}$ (continuous) at `(x, u)` over `step`;
    /// symmetric positive semi-definite. Lent when stored.
    ///
    /// # Errors
    /// Whatever the model refuses.
    fn covariance(&self, x: &X, u: &U, step: Step<T>) -> Result<Lent<'_, SMatrix<T, N, N>>, Error>;
}

/// A measurement $z = h(x) + v$, $v \sim \mathcal N(0, R)$, of an `N`-state system with `M`
/// components (the guide's [state-space model][]): $h$, $R$ and the residual.
///
/// That is all a measurement *is*; the filters that linearize need its Jacobian too
/// ([`MeasurementJacobian`]), a filter that propagates points through $h$ does not. A
/// linear measurement is the case $h(x) = Hx$ ([`LinearMeasurement`]).
///
/// A measurement that holds angles overrides [`residual`](Self::residual), $z \boxminus
/// \hat z$, and that is all: every filter takes every difference of measurements through it
/// (the guide's [measurements that are not vectors][]). The sigma-point filters take their moments
/// in the residual's chart about the centre point's prediction $Z_0$ ($d_i = Z_i \boxminus Z_0$),
/// so bearings of +179° and −179° average to 180°, not 0°.
///
/// A model with no Jacobian, usable wherever only $h$ and $R$ are needed (the truth
/// simulator, the sigma-point filters):
///
/// ```
/// use estim_core::{Error, Lent, MeasurementModel};
/// use nalgebra::{Matrix2, Vector2, Vector4};
///
/// /// Range and bearing to a target at (x, y) from the origin; state (x, y, vx, vy).
/// struct RangeBearing {
///     r: Matrix2<f64>,
/// }
///
/// impl MeasurementModel<f64, 4, 2> for RangeBearing {
///     fn measurement(&self, x: &Vector4<f64>) -> Result<Vector2<f64>, Error> {
///         if x[0] == 0.0 && x[1] == 0.0 {
///             return Err(Error::Undefined {
///                 quantity: estim_core::Quantity::PredictedMeasurement,
///                 reason: "the bearing of a target at the sensor",
///             });
///         }
///         Ok(Vector2::new(x[0].hypot(x[1]), x[1].atan2(x[0])))
///     }
///     fn noise_covariance(&self) -> Lent<'_, Matrix2<f64>> {
///         Lent::Borrowed(&self.r)
///     }
///     fn residual(&self, z: &Vector2<f64>, predicted: &Vector2<f64>) -> Vector2<f64> {
///         // The bearing wraps to (−π, π].
///         let mut nu = z - predicted;
///         nu[1] = (nu[1] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
///             - std::f64::consts::PI;
///         nu
///     }
/// }
///
/// let radar = RangeBearing { r: Matrix2::new(25.0, 0.0, 0.0, 1e-4) };
/// let z = radar.measurement(&Vector4::new(300.0, 400.0, 0.0, 0.0))?;
/// assert!((z[0] - 500.0).abs() < 1e-12);
/// let nu = radar.residual(&Vector2::new(500.0, -3.1), &Vector2::new(500.0, 3.1));
/// assert!((nu[1] - (2.0 * std::f64::consts::PI - 6.2)).abs() < 1e-12);
/// # Ok::<(), Error>(())
/// ```
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `M`: the measurement dimension.
/// - `X`: the state's type, a [`Manifold`] (a vector by default).
///
/// [state-space model]: crate::guide::models#the-state-space-model
/// [measurements that are not vectors]: crate::guide::sigma_points#measurements-that-are-not-vectors
#[diagnostic::on_unimplemented(
    message = "`{Self}` is not a measurement model: `MeasurementModel<{T}, {N}, {M}, {X}>` is not implemented",
    label = "this needs h(x), R and the residual",
    note = "implement `MeasurementModel` (or use `LinearMeasurement` for z = H x + v); check that N and M match the filter's state and the measurement"
)]
pub trait MeasurementModel<
    T: Real,
    const N: usize,
    const M: usize,
    X: Manifold<T, N> = SVector<T, N>,
>
{
    /// The noise-free measurement $h(x)$.
    ///
    /// # Errors
    /// Whatever the model refuses ([`Error::Undefined`] where it is not defined).
    fn measurement(&self, x: &X) -> Result<SVector<T, M>, Error>;

    /// The measurement-noise covariance $R$ (symmetric positive semi-definite), lent when
    /// stored.
    fn noise_covariance(&self) -> Lent<'_, SMatrix<T, M, M>>;

    /// The residual $\nu = z \boxminus \hat z$, by default $z - \hat z$. Override for
    /// measurements that are not vectors (an angle wrapped to $(-\pi, \pi]$); it must be
    /// $0$ for $z = \hat z$ and smooth near it.
    #[inline]
    fn residual(&self, z: &SVector<T, M>, predicted: &SVector<T, M>) -> SVector<T, M> {
        z - predicted
    }
}

/// The Jacobian $H = \partial h / \partial x$ of a [`MeasurementModel`], for the filters
/// that linearize ([`KalmanFilter`](crate::KalmanFilter), which is the EKF with a
/// nonlinear $h$).
///
/// A filter recognizes the structure of the $H$ it is handed, with nothing declared: an
/// $H$ whose rows are rows of the identity (a position fix) is gathered from $P$ instead
/// of multiplied, with the same result to the bit. [`LinearMeasurement`] lends its $H$, and
/// declares itself [`linear`](Self::linear), so that its $H$ and $R$ are checked, its
/// structure found and its $R$ factored once, when it is made.
///
/// ```
/// use estim_core::{Error, Estimate, KalmanFilter, Lent, MeasurementJacobian, MeasurementModel};
/// use nalgebra::{Matrix1, Matrix2, RowVector2, Vector1, Vector2};
///
/// /// The range to a beacon at height 100 m above the track; state (position, velocity).
/// struct SlantRange {
///     r: Matrix1<f64>,
/// }
///
/// impl MeasurementModel<f64, 2, 1> for SlantRange {
///     fn measurement(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
///         Ok(Vector1::new(x[0].hypot(100.0)))
///     }
///     fn noise_covariance(&self) -> Lent<'_, Matrix1<f64>> {
///         Lent::Borrowed(&self.r)
///     }
/// }
///
/// impl MeasurementJacobian<f64, 2, 1> for SlantRange {
///     fn jacobian(&self, x: &Vector2<f64>) -> Result<Lent<'_, RowVector2<f64>>, Error> {
///         Ok(Lent::Owned(RowVector2::new(x[0] / x[0].hypot(100.0), 0.0)))
///     }
/// }
///
/// # fn main() -> Result<(), Error> {
/// let mut ekf = KalmanFilter::new(Estimate::new(
///     Vector2::new(90.0, 1.0),
///     Matrix2::new(400.0, 0.0, 0.0, 1.0),
/// )?)?;
/// let sensor = SlantRange { r: Matrix1::new(1.0) };
/// let innovation = ekf.update(&sensor, &Vector1::new(141.4))?;
/// assert!(innovation.nis >= 0.0);
/// assert!(ekf.covariance()[(0, 0)] < 400.0);
/// # Ok(())
/// # }
/// ```
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `M`: the measurement dimension.
/// - `X`: the state's type, a [`Manifold`] (a vector by default).
#[diagnostic::on_unimplemented(
    message = "`{Self}` has no Jacobian: `MeasurementJacobian<{T}, {N}, {M}, {X}>` is not implemented",
    label = "this filter linearizes: it needs H = ∂h/∂x",
    note = "implement `MeasurementJacobian` for the model (return a stored H with `Lent::Borrowed(&h)`, one computed at x with `Lent::Owned(h)`), or use a sigma-point filter, which needs none"
)]
pub trait MeasurementJacobian<
    T: Real,
    const N: usize,
    const M: usize,
    X: Manifold<T, N> = SVector<T, N>,
>: MeasurementModel<T, N, M, X>
{
    /// $H$ at `x`: lent when stored, owned when computed at `x`; for a state on a
    /// manifold, $\partial h(x \boxplus \delta)/\partial \delta$ at $\delta = 0$.
    ///
    /// # Errors
    /// Whatever the model refuses.
    fn jacobian(&self, x: &X) -> Result<Lent<'_, SMatrix<T, M, N>>, Error>;

    /// What the model declares about its form (the guide's [declared linearity][]):
    /// `Some(m)` when its Jacobian and its noise are those of the [`LinearMeasurement`] `m`
    /// at every state — $h$ linear (or affine) in the state, $H$ and $R$ constant. A filter
    /// then takes $H$, $R$, the structure of $H$ and the factor of a correlated $R$ as `m`
    /// checked and found them when it was made, instead of checking $H$ and $R$, scanning
    /// $H$ and factoring $R$ at every update (the model's own
    /// [`measurement`](MeasurementModel::measurement) and
    /// [`residual`](MeasurementModel::residual) are still used). `None`, the default, is
    /// always correct; the results are the same either way, to the bit.
    ///
    /// [declared linearity]: crate::guide::models#declared-linearity
    #[inline]
    fn linear(&self) -> Option<&LinearMeasurement<T, N, M>> {
        None
    }
}

/// What one linearized predict consumes: the propagated mean $f(\hat x, u)$, the
/// transition matrix $\Phi$ and the discrete process noise $Q_d$ of the step, each matrix
/// lent by the model that stores it or owned when computed for the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteStep<'a, T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>> {
    /// $f(\hat x, u)$, the propagated mean ($\Phi \hat x + \Gamma b$ for an affine model).
    pub state: X,
    /// $\Phi$.
    pub transition_matrix: Lent<'a, SMatrix<T, N, N>>,
    /// $Q_d$.
    pub process_noise: Lent<'a, SMatrix<T, N, N>>,
}

impl<'a, T: Real, const N: usize, X: Manifold<T, N>> DiscreteStep<'a, T, N, X> {
    /// A step whose $\Phi$ and $Q_d$ were computed for it.
    #[inline]
    pub fn new(
        state: X,
        transition_matrix: SMatrix<T, N, N>,
        process_noise: SMatrix<T, N, N>,
    ) -> Self {
        Self {
            state,
            transition_matrix: Lent::Owned(transition_matrix),
            process_noise: Lent::Owned(process_noise),
        }
    }

    /// A step whose $\Phi$ and $Q_d$ are stored by the model and lent.
    #[inline]
    pub fn lent(
        state: X,
        transition_matrix: &'a SMatrix<T, N, N>,
        process_noise: &'a SMatrix<T, N, N>,
    ) -> Self {
        Self {
            state,
            transition_matrix: Lent::Borrowed(transition_matrix),
            process_noise: Lent::Borrowed(process_noise),
        }
    }

    /// The same step owning its matrices (copies of lent ones), free of the model's borrow.
    #[inline]
    pub fn into_owned(self) -> DiscreteStep<'static, T, N, X> {
        DiscreteStep::new(
            self.state,
            self.transition_matrix.into_owned(),
            self.process_noise.into_owned(),
        )
    }
}

/// A process model: the one trait every filter, smoother, the truth simulator and the Monte
/// Carlo harness propagate with (the guide's [state-space model][], [declared linearity][],
/// [known inputs][]): the mean $f(x, u, t)$ over a step and its noise $Q_d(x, u, t)$, for a known
/// input `u` of type `U` (`()` when there is none).
///
/// - The sigma-point filters and the truth simulator need only this.
/// - The filters that linearize (the Kalman filter, EKF, IEKF in every covariance form) need
///   the Jacobian too: [`ProcessJacobian`], a capability of its own.
///
/// Implemented, once each, for
/// - `(system, noise)`: a discrete [`SystemModel`] and a discrete [`NoiseModel`] (by value
///   or by reference): $f$ is the system's dynamics, $Q_d$ the noise's covariance;
/// - `(system, noise, discretizer)` and [`Discretized`](crate::Discretized): a continuous
///   model through a [`Discretizer`](crate::Discretizer) (the guide's [discretization][],
///   [nonlinear continuous models][]);
///
/// and directly by a model whose mean and noise are cheapest computed together (a process
/// driven by noisy odometry, whose $Q_d$ depends on the heading). Write the model once: the
/// same value runs in the Kalman filter in each form, the EKF and IEKF, every sigma-point
/// rule and form, the smoothers and the Monte Carlo harness.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `X`: the state's type, a [`Manifold`] (a vector by default).
/// - `U`: the known input of a step (`()` by default: none).
///
/// [state-space model]: crate::guide::models#the-state-space-model
/// [declared linearity]: crate::guide::models#declared-linearity
/// [known inputs]: crate::guide::models#known-inputs
/// [discretization]: crate::guide::discretization#three-discretizers
/// [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
#[diagnostic::on_unimplemented(
    message = "`{Self}` is not a process model: `ProcessModel<{T}, {N}, {X}, {U}>` is not implemented",
    label = "a predict needs the mean f(x, u) and the noise Q(x, u) of a step",
    note = "pass `(system, noise)` for a discrete model, `(system, noise, discretizer)` or `Discretized` for a continuous one (system and noise of the same `Domain`, with the same input type `U`), or implement `ProcessModel` directly"
)]
pub trait ProcessModel<T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>, U = ()> {
    /// What the model declares about its form (the guide's [declared linearity][]).
    ///
    /// [declared linearity]: crate::guide::models#declared-linearity
    #[inline]
    fn linearity(&self) -> Linearity {
        Linearity::Nonlinear
    }

    /// The mean at the end of `step` from `x` with input `u`: $f(x, u, t)$ (the integrated
    /// mean for a continuous model).
    ///
    /// # Errors
    /// Whatever the model refuses.
    fn propagate(&self, x: &X, u: &U, step: Step<T>) -> Result<X, Error>;

    /// $Q_d$ of `step` at `(x, u)` (a continuous model's noise discretized on its
    /// linearization at `x`), lent when stored.
    ///
    /// # Errors
    /// Whatever the model refuses.
    fn process_noise(
        &self,
        x: &X,
        u: &U,
        step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error>;
}

/// The linearization of a [`ProcessModel`] over a step, $(f(\hat x, u), \Phi, Q_d)$: what
/// the Kalman filter's predict consumes (the Jacobian as a capability of its own).
///
/// Implemented for `(system, noise)` when the system is a [`SystemJacobian`], and for the
/// continuous adapters. A model implementing [`ProcessModel`] directly adds this for the
/// linearizing filters; $f$, $\Phi$ and $Q_d$ must be those of its [`ProcessModel`].
///
/// # Generic parameters
/// As [`ProcessModel`].
#[diagnostic::on_unimplemented(
    message = "`{Self}` has no Jacobian: `ProcessJacobian<{T}, {N}, {X}, {U}>` is not implemented",
    label = "this filter linearizes: its predict needs Φ = ∂f/∂x",
    note = "implement `SystemJacobian` for the system of `(system, noise)`, or `ProcessJacobian` beside `ProcessModel`; a sigma-point filter needs no Jacobian"
)]
pub trait ProcessJacobian<T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>, U = ()>:
    ProcessModel<T, N, X, U>
{
    /// $(f(\hat x, u), \Phi, Q_d)$ for `step`, linearized at `x`; a model that stores
    /// $\Phi$ and $Q_d$ lends them ([`DiscreteStep::lent`]).
    ///
    /// # Errors
    /// Whatever the model refuses (a discretizer that cannot handle `step.dt`, say).
    fn discrete_step(
        &self,
        x: &X,
        u: &U,
        step: Step<T>,
    ) -> Result<DiscreteStep<'_, T, N, X>, Error>;
}

impl<T: Real, const N: usize, X: Manifold<T, N>, U, S, Q> ProcessModel<T, N, X, U> for (S, Q)
where
    S: SystemModel<T, N, X, U, Domain = Discrete>,
    Q: NoiseModel<T, N, X, U, Domain = Discrete>,
{
    #[inline]
    fn linearity(&self) -> Linearity {
        self.0.linearity()
    }

    #[inline]
    fn propagate(&self, x: &X, u: &U, step: Step<T>) -> Result<X, Error> {
        self.0.dynamics(x, u, step)
    }

    #[inline]
    fn process_noise(
        &self,
        x: &X,
        u: &U,
        step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        self.1.covariance(x, u, step)
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, U, S, Q> ProcessJacobian<T, N, X, U> for (S, Q)
where
    S: SystemJacobian<T, N, X, U, Domain = Discrete>,
    Q: NoiseModel<T, N, X, U, Domain = Discrete>,
{
    #[inline]
    fn discrete_step(
        &self,
        x: &X,
        u: &U,
        step: Step<T>,
    ) -> Result<DiscreteStep<'_, T, N, X>, Error> {
        Ok(DiscreteStep {
            state: self.0.dynamics(x, u, step)?,
            transition_matrix: self.0.jacobian(x, u, step)?,
            process_noise: self.1.covariance(x, u, step)?,
        })
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, U, P: ProcessModel<T, N, X, U> + ?Sized>
    ProcessModel<T, N, X, U> for &P
{
    #[inline]
    fn linearity(&self) -> Linearity {
        (**self).linearity()
    }
    #[inline]
    fn propagate(&self, x: &X, u: &U, step: Step<T>) -> Result<X, Error> {
        (**self).propagate(x, u, step)
    }
    #[inline]
    fn process_noise(
        &self,
        x: &X,
        u: &U,
        step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        (**self).process_noise(x, u, step)
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, U, P: ProcessJacobian<T, N, X, U> + ?Sized>
    ProcessJacobian<T, N, X, U> for &P
{
    #[inline]
    fn discrete_step(
        &self,
        x: &X,
        u: &U,
        step: Step<T>,
    ) -> Result<DiscreteStep<'_, T, N, X>, Error> {
        (**self).discrete_step(x, u, step)
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, U, S: SystemModel<T, N, X, U> + ?Sized>
    SystemModel<T, N, X, U> for &S
{
    type Domain = S::Domain;
    #[inline]
    fn linearity(&self) -> Linearity {
        (**self).linearity()
    }
    #[inline]
    fn dynamics(&self, x: &X, u: &U, step: Step<T>) -> Result<X, Error> {
        (**self).dynamics(x, u, step)
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, U, S: SystemJacobian<T, N, X, U> + ?Sized>
    SystemJacobian<T, N, X, U> for &S
{
    #[inline]
    fn jacobian(&self, x: &X, u: &U, step: Step<T>) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        (**self).jacobian(x, u, step)
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, U, Q: NoiseModel<T, N, X, U> + ?Sized>
    NoiseModel<T, N, X, U> for &Q
{
    type Domain = Q::Domain;
    #[inline]
    fn covariance(&self, x: &X, u: &U, step: Step<T>) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        (**self).covariance(x, u, step)
    }
}

impl<
    T: Real,
    const N: usize,
    const M: usize,
    X: Manifold<T, N>,
    H: MeasurementModel<T, N, M, X> + ?Sized,
> MeasurementModel<T, N, M, X> for &H
{
    #[inline]
    fn measurement(&self, x: &X) -> Result<SVector<T, M>, Error> {
        (**self).measurement(x)
    }
    #[inline]
    fn noise_covariance(&self) -> Lent<'_, SMatrix<T, M, M>> {
        (**self).noise_covariance()
    }
    #[inline]
    fn residual(&self, z: &SVector<T, M>, predicted: &SVector<T, M>) -> SVector<T, M> {
        (**self).residual(z, predicted)
    }
}

impl<
    T: Real,
    const N: usize,
    const M: usize,
    X: Manifold<T, N>,
    H: MeasurementJacobian<T, N, M, X> + ?Sized,
> MeasurementJacobian<T, N, M, X> for &H
{
    #[inline]
    fn jacobian(&self, x: &X) -> Result<Lent<'_, SMatrix<T, M, N>>, Error> {
        (**self).jacobian(x)
    }
    #[inline]
    fn linear(&self) -> Option<&LinearMeasurement<T, N, M>> {
        (**self).linear()
    }
}

/// A linear discrete system $x_{k+1} = \Phi x_k + B u_k$ with `NU` inputs (the guide's
/// [state-space model][], [known inputs][]). With no inputs (`NU = 0`,
/// [`new`](DiscreteLinearSystem::new)) it takes `U = ()` and is [`Linearity::Linear`]; with inputs
/// ([`with_input`](DiscreteLinearSystem::with_input)) it takes `U = SVector<T, NU>` and is
/// [`Linearity::Affine`]. It lends its $\Phi$ as its Jacobian.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `NU`: the input dimension (0 by default).
///
/// [state-space model]: crate::guide::models#the-state-space-model
/// [known inputs]: crate::guide::models#known-inputs
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteLinearSystem<T: Real, const N: usize, const NU: usize = 0> {
    phi: SMatrix<T, N, N>,
    b: SMatrix<T, N, NU>,
}

impl<T: Real, const N: usize> DiscreteLinearSystem<T, N> {
    /// A system with transition matrix $\Phi$ and no input.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if $\Phi$ has a non-finite entry.
    pub fn new(transition_matrix: SMatrix<T, N, N>) -> Result<Self, Error> {
        Self::with_input(transition_matrix, SMatrix::zeros())
    }
}

impl<T: Real, const N: usize, const NU: usize> DiscreteLinearSystem<T, N, NU> {
    /// A system $x_{k+1} = \Phi x_k + B u_k$.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if $\Phi$ ([`Quantity::TransitionMatrix`]) or $B$
    /// ([`Quantity::Input`]) has a non-finite entry.
    pub fn with_input(
        transition_matrix: SMatrix<T, N, N>,
        input_matrix: SMatrix<T, N, NU>,
    ) -> Result<Self, Error> {
        ensure_finite(&transition_matrix, Quantity::TransitionMatrix)?;
        ensure_finite(&input_matrix, Quantity::Input)?;
        Ok(Self {
            phi: transition_matrix,
            b: input_matrix,
        })
    }

    /// $\Phi$.
    pub fn transition_matrix(&self) -> &SMatrix<T, N, N> {
        &self.phi
    }

    /// $B$.
    pub fn input_matrix(&self) -> &SMatrix<T, N, NU> {
        &self.b
    }
}

impl<T: Real, const N: usize> SystemModel<T, N> for DiscreteLinearSystem<T, N> {
    type Domain = Discrete;
    #[inline]
    fn linearity(&self) -> Linearity {
        Linearity::Linear
    }
    #[inline]
    fn dynamics(&self, x: &SVector<T, N>, _u: &(), _step: Step<T>) -> Result<SVector<T, N>, Error> {
        Ok(self.phi * x)
    }
}

impl<T: Real, const N: usize> SystemJacobian<T, N> for DiscreteLinearSystem<T, N> {
    #[inline]
    fn jacobian(
        &self,
        _x: &SVector<T, N>,
        _u: &(),
        _step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        Ok(Lent::Borrowed(&self.phi))
    }
}

impl<T: Real, const N: usize, const NU: usize> SystemModel<T, N, SVector<T, N>, SVector<T, NU>>
    for DiscreteLinearSystem<T, N, NU>
{
    type Domain = Discrete;
    #[inline]
    fn linearity(&self) -> Linearity {
        Linearity::Affine
    }
    #[inline]
    fn dynamics(
        &self,
        x: &SVector<T, N>,
        u: &SVector<T, NU>,
        _step: Step<T>,
    ) -> Result<SVector<T, N>, Error> {
        ensure_finite(u, Quantity::Input)?;
        Ok(self.phi * x + self.b * u)
    }
}

impl<T: Real, const N: usize, const NU: usize> SystemJacobian<T, N, SVector<T, N>, SVector<T, NU>>
    for DiscreteLinearSystem<T, N, NU>
{
    #[inline]
    fn jacobian(
        &self,
        _x: &SVector<T, N>,
        _u: &SVector<T, NU>,
        _step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        Ok(Lent::Borrowed(&self.phi))
    }
}

/// A linear continuous system $\dot x = F x + B u$ with `NU` inputs held over each step
/// (the guide's [state-space model][], [known inputs][]); the noise input $G w$ belongs
/// to its [`ContinuousNoise`]. With no inputs ([`new`](ContinuousLinearSystem::new)) it takes
/// `U = ()` and is [`Linearity::Linear`]; with inputs
/// ([`with_input`](ContinuousLinearSystem::with_input)) it takes `U = SVector<T, NU>` and is
/// [`Linearity::Affine`]: a discretizer gives the mean $\Phi \hat x + B_d u$,
/// $B_d = \int_0^{dt} e^{F\tau} d\tau\\, B$ in its own approximation.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `NU`: the input dimension (0 by default).
///
/// [state-space model]: crate::guide::models#the-state-space-model
/// [known inputs]: crate::guide::models#known-inputs
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousLinearSystem<T: Real, const N: usize, const NU: usize = 0> {
    f: SMatrix<T, N, N>,
    b: SMatrix<T, N, NU>,
}

impl<T: Real, const N: usize> ContinuousLinearSystem<T, N> {
    /// A system with system matrix $F$ and no input.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if $F$ has a non-finite entry.
    pub fn new(system_matrix: SMatrix<T, N, N>) -> Result<Self, Error> {
        Self::with_input(system_matrix, SMatrix::zeros())
    }
}

impl<T: Real, const N: usize, const NU: usize> ContinuousLinearSystem<T, N, NU> {
    /// A system $\dot x = F x + B u$.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if $F$ ([`Quantity::TransitionMatrix`]) or $B$
    /// ([`Quantity::Input`]) has a non-finite entry.
    pub fn with_input(
        system_matrix: SMatrix<T, N, N>,
        input_matrix: SMatrix<T, N, NU>,
    ) -> Result<Self, Error> {
        ensure_finite(&system_matrix, Quantity::TransitionMatrix)?;
        ensure_finite(&input_matrix, Quantity::Input)?;
        Ok(Self {
            f: system_matrix,
            b: input_matrix,
        })
    }

    /// $F$.
    pub fn system_matrix(&self) -> &SMatrix<T, N, N> {
        &self.f
    }

    /// $B$.
    pub fn input_matrix(&self) -> &SMatrix<T, N, NU> {
        &self.b
    }
}

impl<T: Real, const N: usize> SystemModel<T, N> for ContinuousLinearSystem<T, N> {
    type Domain = Continuous;
    #[inline]
    fn linearity(&self) -> Linearity {
        Linearity::Linear
    }
    #[inline]
    fn dynamics(&self, x: &SVector<T, N>, _u: &(), _step: Step<T>) -> Result<SVector<T, N>, Error> {
        Ok(self.f * x)
    }
}

impl<T: Real, const N: usize> SystemJacobian<T, N> for ContinuousLinearSystem<T, N> {
    #[inline]
    fn jacobian(
        &self,
        _x: &SVector<T, N>,
        _u: &(),
        _step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        Ok(Lent::Borrowed(&self.f))
    }
}

impl<T: Real, const N: usize, const NU: usize> SystemModel<T, N, SVector<T, N>, SVector<T, NU>>
    for ContinuousLinearSystem<T, N, NU>
{
    type Domain = Continuous;
    #[inline]
    fn linearity(&self) -> Linearity {
        Linearity::Affine
    }
    #[inline]
    fn dynamics(
        &self,
        x: &SVector<T, N>,
        u: &SVector<T, NU>,
        _step: Step<T>,
    ) -> Result<SVector<T, N>, Error> {
        ensure_finite(u, Quantity::Input)?;
        Ok(self.f * x + self.b * u)
    }
}

impl<T: Real, const N: usize, const NU: usize> SystemJacobian<T, N, SVector<T, N>, SVector<T, NU>>
    for ContinuousLinearSystem<T, N, NU>
{
    #[inline]
    fn jacobian(
        &self,
        _x: &SVector<T, N>,
        _u: &SVector<T, NU>,
        _step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        Ok(Lent::Borrowed(&self.f))
    }
}

/// Discrete process noise with a constant covariance $Q_d$ per step (the guide's
/// [state-space model][]).
///
/// [state-space model]: crate::guide::models#the-state-space-model
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteNoise<T: Real, const N: usize> {
    q_d: SMatrix<T, N, N>,
}

impl<T: Real, const N: usize> DiscreteNoise<T, N> {
    /// Noise with covariance $Q_d$: finite, symmetric (relative tolerance
    /// $\sqrt\varepsilon$) and positive semi-definite; stored exactly symmetric.
    ///
    /// # Errors
    /// [`Error::NonFinite`], [`Error::NotSymmetric`], [`Error::NegativeDiagonal`] or
    /// [`Error::NotPositiveDefinite`] (indefinite).
    pub fn new(covariance: SMatrix<T, N, N>) -> Result<Self, Error> {
        let q_d = validate_psd(
            &covariance,
            T::default_epsilon().sqrt(),
            Quantity::ProcessNoise,
        )?;
        Ok(Self { q_d })
    }

    /// $Q_d$.
    pub fn covariance_matrix(&self) -> &SMatrix<T, N, N> {
        &self.q_d
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, U> NoiseModel<T, N, X, U> for DiscreteNoise<T, N> {
    type Domain = Discrete;
    #[inline]
    fn covariance(
        &self,
        _x: &X,
        _u: &U,
        _step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        Ok(Lent::Borrowed(&self.q_d))
    }
}

/// Continuous white process noise $G w$, $E\\\\{w(t) w(\tau)^\mathsf{T}\\\\} = Q\\\\,\delta(t-\tau)$,
/// with `P` noise inputs (the guide's [state-space model][]); its intensity
/// $G Q G^\mathsf{T}$ is what the discretizers use (the guide's [discretization][]).
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `P`: the number of white-noise inputs.
///
/// [state-space model]: crate::guide::models#the-state-space-model
/// [discretization]: crate::guide::discretization#three-discretizers
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousNoise<T: Real, const N: usize, const P: usize> {
    g: SMatrix<T, N, P>,
    q: SMatrix<T, P, P>,
    gqgt: SMatrix<T, N, N>,
}

impl<T: Real, const N: usize, const P: usize> ContinuousNoise<T, N, P> {
    /// Noise entering through the shaping matrix $G$ with spectral density $Q$ (finite,
    /// symmetric, positive semi-definite).
    ///
    /// # Errors
    /// [`Error::NonFinite`] for $G$ or $Q$; [`Error::NotSymmetric`],
    /// [`Error::NegativeDiagonal`] or [`Error::NotPositiveDefinite`] for $Q$.
    pub fn new(
        shaping: SMatrix<T, N, P>,
        spectral_density: SMatrix<T, P, P>,
    ) -> Result<Self, Error> {
        ensure_finite(&shaping, Quantity::NoiseShaping)?;
        let q = validate_psd(
            &spectral_density,
            T::default_epsilon().sqrt(),
            Quantity::ProcessNoise,
        )?;
        let gqgt = crate::linalg::symmetrize(&(shaping * q * shaping.transpose()));
        Ok(Self {
            g: shaping,
            q,
            gqgt,
        })
    }

    /// $G$.
    pub fn shaping(&self) -> &SMatrix<T, N, P> {
        &self.g
    }

    /// $Q$, the spectral density of $w$.
    pub fn spectral_density(&self) -> &SMatrix<T, P, P> {
        &self.q
    }

    /// $G Q G^\mathsf{T}$ (exactly symmetric).
    pub fn intensity(&self) -> &SMatrix<T, N, N> {
        &self.gqgt
    }
}

impl<T: Real, const N: usize, const P: usize, X: Manifold<T, N>, U> NoiseModel<T, N, X, U>
    for ContinuousNoise<T, N, P>
{
    type Domain = Continuous;
    #[inline]
    fn covariance(
        &self,
        _x: &X,
        _u: &U,
        _step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        Ok(Lent::Borrowed(&self.gqgt))
    }
}

/// A linear measurement $z = H x + v$, $v \sim \mathcal N(0, R)$ (the guide's [state-space model][]).
///
/// [state-space model]: crate::guide::models#the-state-space-model
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearMeasurement<T: Real, const N: usize, const M: usize> {
    h: SMatrix<T, M, N>,
    r: SMatrix<T, M, M>,
    /// The measured states when $H$ is a selector ([`LinearMeasurement::selecting`], or an
    /// $H$ found to be one).
    selected: Option<[usize; M]>,
    /// How $R$ decorrelates (diagonal, or its factor $U_R D_R U_R^\mathsf{T}$), for the
    /// factored forms' scalar updates: found once, here, not at every update.
    decorrelation: Decorrelation<T, M>,
}

impl<T: Real, const N: usize, const M: usize> LinearMeasurement<T, N, M> {
    /// A measurement with matrix $H$ and noise covariance $R$ (finite, symmetric, positive
    /// semi-definite). A singular $R$ is accepted here, but a noiseless component leaves
    /// $P^+$ singular along the direction it measures, so an update with it is refused at
    /// run time even where $S = H P H^\mathsf{T} + R$ is positive definite, with
    /// [`Error::NotPositiveDefinite`] naming [`Quantity::MeasurementNoise`]: by the UD and
    /// square-root forms always (at the component's zero variance), by the Joseph form when
    /// $P^+$ fails its positive-definiteness test — which rounding can let pass, to a
    /// $P^+$ of eigenvalue $O(\varepsilon)$, for a dense $H$. Give every component a
    /// variance.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for $H$ or $R$; [`Error::NotSymmetric`],
    /// [`Error::NegativeDiagonal`] or [`Error::NotPositiveDefinite`] for $R$.
    pub fn new(
        matrix: SMatrix<T, M, N>,
        noise_covariance: SMatrix<T, M, M>,
    ) -> Result<Self, Error> {
        ensure_finite(&matrix, Quantity::MeasurementMatrix)?;
        let r = validate_psd(
            &noise_covariance,
            T::default_epsilon().sqrt(),
            Quantity::MeasurementNoise,
        )?;
        Ok(Self {
            selected: crate::linalg::selected_states(&matrix),
            decorrelation: Decorrelation::of(&r),
            h: matrix,
            r,
        })
    }

    /// A measurement of the states `states` themselves (the guide's [state-space model][] eq.
    /// \[5\]), $z_j = x_{s_j} + v_j$ with $s$ = `states`: $H$ is the rows `states` of the identity
    /// (a position fix of a navigation filter, the measured coordinates of a tracker). $h(\hat x)$
    /// is then a gather; the filters recognize such an $H$ whichever way it was made (an update
    /// gathers $P H^\mathsf{T}$ and $H P H^\mathsf{T}$ from $P$ instead of multiplying), so the
    /// results, refusals included, equal those of [`new`](Self::new) with the same $H$.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an index `≥ N`; as [`new`](Self::new) for $R$.
    ///
    /// [state-space model]: crate::guide::models#the-state-space-model
    pub fn selecting(
        states: [usize; M],
        noise_covariance: SMatrix<T, M, M>,
    ) -> Result<Self, Error> {
        if let Some(&bad) = states.iter().find(|&&k| k >= N) {
            return Err(Error::InvalidParameter {
                name: "selected state",
                value: bad as f64,
                requirement: "an index below the state dimension N",
            });
        }
        let matrix = SMatrix::from_fn(|j, k| if states[j] == k { T::one() } else { T::zero() });
        Self::new(matrix, noise_covariance)
    }

    /// The measured states when $H$ is a selector (rows of the identity, however it was
    /// made): then $h(x)$ is a gather.
    pub fn selected(&self) -> Option<&[usize; M]> {
        self.selected.as_ref()
    }

    /// $H$.
    pub fn matrix(&self) -> &SMatrix<T, M, N> {
        &self.h
    }

    /// $R$.
    pub fn noise_covariance_matrix(&self) -> &SMatrix<T, M, M> {
        &self.r
    }

    /// How $R$ decorrelates, found in [`new`](Self::new).
    #[inline]
    pub(crate) fn decorrelation(&self) -> &Decorrelation<T, M> {
        &self.decorrelation
    }
}

impl<T: Real, const N: usize, const M: usize> MeasurementModel<T, N, M>
    for LinearMeasurement<T, N, M>
{
    #[inline]
    fn measurement(&self, x: &SVector<T, N>) -> Result<SVector<T, M>, Error> {
        Ok(match &self.selected {
            // Indices validated below N at construction; `get` keeps the path panic-free.
            Some(states) => SVector::from_fn(|j, _| x.get(states[j]).copied().unwrap_or(T::zero())),
            None => self.h * x,
        })
    }
    #[inline]
    fn noise_covariance(&self) -> Lent<'_, SMatrix<T, M, M>> {
        Lent::Borrowed(&self.r)
    }
}

impl<T: Real, const N: usize, const M: usize> MeasurementJacobian<T, N, M>
    for LinearMeasurement<T, N, M>
{
    #[inline]
    fn jacobian(&self, _x: &SVector<T, N>) -> Result<Lent<'_, SMatrix<T, M, N>>, Error> {
        Ok(Lent::Borrowed(&self.h))
    }

    /// Itself: $H$ and $R$ checked, $H$'s selector found and $R$'s decorrelation computed,
    /// in [`new`](Self::new).
    #[inline]
    fn linear(&self) -> Option<&LinearMeasurement<T, N, M>> {
        Some(self)
    }
}
