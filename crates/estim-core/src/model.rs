//! The model traits and the linear models.
//!
//! SPEC.md §1: the continuous model $\dot x = F x + G w$, $E\\\\{w w^\mathsf{T}\\\\} = Q\\\\,\delta$,
//! and the discrete model $x_k = \Phi_{k-1} x_{k-1} + w_{k-1}$, $E\\\\{w_k w_k^\mathsf{T}\\\\} = Q_k$,
//! $z_k = H_k x_k + v_k$, $E\\\\{v_k v_k^\mathsf{T}\\\\} = R_k$.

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
/// white-noise intensity; a discretizer turns it into a discrete step (SPEC.md §2).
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
/// What a model returns decides, with no further declaration, whether a filter reads the
/// matrix where it is stored or copies it: a time-invariant model lends and costs no copy
/// per step. A filter reads it through [`Deref`](core::ops::Deref) either way.
///
/// ```
/// use estim_core::Lent;
/// use nalgebra::Matrix2;
/// let stored = Matrix2::new(1.0, 0.1, 0.0, 1.0);
/// let lent: Lent<'_, Matrix2<f64>> = Lent::Borrowed(&stored);
/// let owned: Lent<'_, Matrix2<f64>> = (stored * 2.0).into();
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

impl<A> From<A> for Lent<'_, A> {
    #[inline]
    fn from(a: A) -> Self {
        Lent::Owned(a)
    }
}

impl<'a, A> From<&'a A> for Lent<'a, A> {
    #[inline]
    fn from(a: &'a A) -> Self {
        Lent::Borrowed(a)
    }
}

/// Two lent matrices are equal when their values are, however each is held.
impl<A: PartialEq> PartialEq for Lent<'_, A> {
    #[inline]
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

/// The dynamics of an `N`-state system: $f$.
///
/// - Discrete ([`Discrete`]): [`dynamics`](Self::dynamics) is the transition
///   $x(t + dt) = f(x(t))$.
/// - Continuous ([`Continuous`]): [`dynamics`](Self::dynamics) is the derivative
///   $\dot x = f(x, t)$.
///
/// That is all a system *is*. The filters that linearize (the Kalman filter and the EKF,
/// the discretizers) also need its Jacobian, [`SystemJacobian`]; a filter that only
/// propagates points through $f$ needs nothing more.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
pub trait SystemModel<T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>> {
    /// [`Discrete`] or [`Continuous`].
    type Domain: TimeDomain;

    /// $f(x)$: the state at the end of `step` (discrete) or $\dot x$ at `step.t`
    /// (continuous).
    fn dynamics(&self, x: &X, step: Step<T>) -> X;
}

/// The Jacobian of a [`SystemModel`], for the filters that linearize: $\Phi = \partial f /
/// \partial x$ (discrete) or $F = \partial f/\partial x$ (continuous, evaluated at
/// `step.t`; a discretizer may evaluate it elsewhere in the step).
///
/// A linear model is the case whose Jacobian is its matrix: [`DiscreteLinearSystem`]
/// ($\Phi$) and [`ContinuousLinearSystem`] ($F$) lend it ([`Lent::Borrowed`]); a nonlinear
/// model returns the matrix it computes at `x` ([`Lent::Owned`], or `.into()`).
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
#[diagnostic::on_unimplemented(
    message = "`{Self}` has no Jacobian: `SystemJacobian<{T}, {N}>` is not implemented",
    label = "linearizing needs Φ = ∂f/∂x (or F for a continuous model)",
    note = "implement `SystemJacobian` for the model (return a constant matrix with `Lent::Borrowed`, one computed at x with `.into()`)"
)]
pub trait SystemJacobian<T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>>:
    SystemModel<T, N, X>
{
    /// $\partial f/\partial x$ at `x`: $\Phi$ (discrete) or $F$ (continuous); for a state on
    /// a manifold, the Jacobian of the correction, $\partial (f(x \boxplus \delta) \boxminus f(x)) / \partial \delta$ at $\delta = 0$.
    fn jacobian(&self, x: &X, step: Step<T>) -> Lent<'_, SMatrix<T, N, N>>;
}

/// The process noise of an `N`-state system.
///
/// - Discrete: [`covariance`](Self::covariance) is $Q_d$, the covariance of the noise
///   accumulated over `step` (SPEC.md §1 eq. \[6\]).
/// - Continuous: it is the intensity $G Q G^\mathsf{T}$ at `step.t`, with $Q$ the spectral
///   density of the white noise $w$ and $G$ its shaping matrix (SPEC.md §1 eq. \[1\]).
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
pub trait NoiseModel<T: Real, const N: usize> {
    /// [`Discrete`] or [`Continuous`].
    type Domain: TimeDomain;

    /// $Q_d$ (discrete) or $G Q G^\mathsf{T}$ (continuous); symmetric positive
    /// semi-definite. Lent when stored ([`DiscreteNoise`], [`ContinuousNoise`]).
    fn covariance(&self, step: Step<T>) -> Lent<'_, SMatrix<T, N, N>>;
}

/// A measurement $z = h(x) + v$, $v \sim \mathcal N(0, R)$, of an `N`-state system with `M`
/// components (SPEC.md §1 eq. \[5\], \[7\]): $h$, $R$ and the residual.
///
/// That is all a measurement *is*; the filters that linearize need its Jacobian too
/// ([`MeasurementJacobian`]), a filter that propagates points through $h$ does not. A
/// linear measurement is the case $h(x) = Hx$ ([`LinearMeasurement`]).
///
/// A model with no Jacobian, usable wherever only $h$ and $R$ are needed (the truth
/// simulator of `estim-consistency`, the sigma-point filters):
///
/// ```
/// use estim_core::{Lent, MeasurementModel};
/// use nalgebra::{Matrix2, Vector2, Vector4};
///
/// /// Range and bearing to a target at (x, y) from the origin; state (x, y, vx, vy).
/// struct RangeBearing {
///     r: Matrix2<f64>,
/// }
///
/// impl MeasurementModel<f64, 4, 2> for RangeBearing {
///     fn measurement(&self, x: &Vector4<f64>) -> Vector2<f64> {
///         Vector2::new(x[0].hypot(x[1]), x[1].atan2(x[0]))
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
/// let z = radar.measurement(&Vector4::new(300.0, 400.0, 0.0, 0.0));
/// assert!((z[0] - 500.0).abs() < 1e-12);
/// let nu = radar.residual(&Vector2::new(500.0, -3.1), &Vector2::new(500.0, 3.1));
/// assert!((nu[1] - (2.0 * std::f64::consts::PI - 6.2)).abs() < 1e-12);
/// ```
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `M`: the measurement dimension.
pub trait MeasurementModel<
    T: Real,
    const N: usize,
    const M: usize,
    X: Manifold<T, N> = SVector<T, N>,
>
{
    /// The noise-free measurement $h(x)$.
    fn measurement(&self, x: &X) -> SVector<T, M>;

    /// The measurement-noise covariance $R$ (symmetric positive semi-definite), lent when
    /// stored.
    fn noise_covariance(&self) -> Lent<'_, SMatrix<T, M, M>>;

    /// The residual $\nu = z - h(x)$. Override for measurements on a manifold (an angle
    /// wrapped to $(-\pi, \pi]$, for instance).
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
/// of multiplied, with the same result to the bit. [`LinearMeasurement`] lends its $H$.
///
/// ```
/// use estim_core::{Estimate, KalmanFilter, Lent, MeasurementJacobian, MeasurementModel};
/// use nalgebra::{Matrix1, Matrix2, RowVector2, Vector1, Vector2};
///
/// /// The range to a beacon at height 100 m above the track; state (position, velocity).
/// struct SlantRange {
///     r: Matrix1<f64>,
/// }
///
/// impl MeasurementModel<f64, 2, 1> for SlantRange {
///     fn measurement(&self, x: &Vector2<f64>) -> Vector1<f64> {
///         Vector1::new(x[0].hypot(100.0))
///     }
///     fn noise_covariance(&self) -> Lent<'_, Matrix1<f64>> {
///         Lent::Borrowed(&self.r)
///     }
/// }
///
/// impl MeasurementJacobian<f64, 2, 1> for SlantRange {
///     fn jacobian(&self, x: &Vector2<f64>) -> Lent<'_, RowVector2<f64>> {
///         RowVector2::new(x[0] / x[0].hypot(100.0), 0.0).into()
///     }
/// }
///
/// # fn main() -> Result<(), estim_core::Error> {
/// let mut ekf = KalmanFilter::new(Estimate::new(
///     Vector2::new(90.0, 1.0),
///     Matrix2::new(400.0, 0.0, 0.0, 1.0),
/// )?);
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
#[diagnostic::on_unimplemented(
    message = "`{Self}` has no Jacobian: `MeasurementJacobian<{T}, {N}, {M}>` is not implemented",
    label = "this filter linearizes: it needs H = ∂h/∂x",
    note = "implement `MeasurementJacobian` for the model (return a constant H with `Lent::Borrowed`, one computed at x with `.into()`)"
)]
pub trait MeasurementJacobian<
    T: Real,
    const N: usize,
    const M: usize,
    X: Manifold<T, N> = SVector<T, N>,
>: MeasurementModel<T, N, M, X>
{
    /// $H$ at `x`: lent when constant, owned when computed at `x`; for a state on a
    /// manifold, $\partial h(x \boxplus \delta)/\partial \delta$ at $\delta = 0$.
    fn jacobian(&self, x: &X) -> Lent<'_, SMatrix<T, M, N>>;
}

/// What one predict of a filter consumes: the propagated mean $f(\hat x)$, the transition
/// matrix $\Phi$ and the discrete process noise $Q_d$ of the step, each matrix lent by the
/// model that stores it or owned when computed for the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteStep<'a, T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>> {
    /// $f(\hat x)$, the propagated mean ($\Phi \hat x$ for a linear model).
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

/// A process model: dynamics plus process noise, as one discrete step
/// $(f(\hat x), \Phi, Q_d)$ — what the Kalman filter's predict consumes.
///
/// Implemented for every pair `(S, Q)` of a discrete [`SystemJacobian`] and a discrete
/// [`NoiseModel`] (by value or by reference), for a continuous model with a discretizer
/// (the triple `(S, Q, D)` and [`Discretized`](crate::Discretized), SPEC.md §2).
/// Implement it directly when $\Phi$ and $Q_d$ are cheapest computed together.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
pub trait ProcessModel<T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>> {
    /// $(f(\hat x), \Phi, Q_d)$ for `step`, linearized at `x`; a model that stores $\Phi$
    /// and $Q_d$ lends them ([`DiscreteStep::lent`]).
    ///
    /// # Errors
    /// Whatever the model refuses (a discretizer that cannot handle `step.dt`, say).
    fn discrete_step(&self, x: &X, step: Step<T>) -> Result<DiscreteStep<'_, T, N, X>, Error>;
}

impl<T: Real, const N: usize, X: Manifold<T, N>, S, Q> ProcessModel<T, N, X> for (S, Q)
where
    S: SystemJacobian<T, N, X, Domain = Discrete>,
    Q: NoiseModel<T, N, Domain = Discrete>,
{
    #[inline]
    fn discrete_step(&self, x: &X, step: Step<T>) -> Result<DiscreteStep<'_, T, N, X>, Error> {
        Ok(DiscreteStep {
            state: self.0.dynamics(x, step),
            transition_matrix: self.0.jacobian(x, step),
            process_noise: self.1.covariance(step),
        })
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, P: ProcessModel<T, N, X> + ?Sized>
    ProcessModel<T, N, X> for &P
{
    #[inline]
    fn discrete_step(&self, x: &X, step: Step<T>) -> Result<DiscreteStep<'_, T, N, X>, Error> {
        (**self).discrete_step(x, step)
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, S: SystemModel<T, N, X> + ?Sized>
    SystemModel<T, N, X> for &S
{
    type Domain = S::Domain;
    #[inline]
    fn dynamics(&self, x: &X, step: Step<T>) -> X {
        (**self).dynamics(x, step)
    }
}

impl<T: Real, const N: usize, X: Manifold<T, N>, S: SystemJacobian<T, N, X> + ?Sized>
    SystemJacobian<T, N, X> for &S
{
    #[inline]
    fn jacobian(&self, x: &X, step: Step<T>) -> Lent<'_, SMatrix<T, N, N>> {
        (**self).jacobian(x, step)
    }
}

impl<T: Real, const N: usize, Q: NoiseModel<T, N> + ?Sized> NoiseModel<T, N> for &Q {
    type Domain = Q::Domain;
    #[inline]
    fn covariance(&self, step: Step<T>) -> Lent<'_, SMatrix<T, N, N>> {
        (**self).covariance(step)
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
    fn measurement(&self, x: &X) -> SVector<T, M> {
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
    fn jacobian(&self, x: &X) -> Lent<'_, SMatrix<T, M, N>> {
        (**self).jacobian(x)
    }
}

/// A linear time-invariant discrete system $x_{k+1} = \Phi x_k$ (SPEC.md §1 eq. \[4\]). It
/// lends its $\Phi$ as its Jacobian.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteLinearSystem<T: Real, const N: usize> {
    phi: SMatrix<T, N, N>,
}

impl<T: Real, const N: usize> DiscreteLinearSystem<T, N> {
    /// A system with transition matrix $\Phi$.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if $\Phi$ has a non-finite entry.
    pub fn new(transition_matrix: SMatrix<T, N, N>) -> Result<Self, Error> {
        ensure_finite(&transition_matrix, Quantity::TransitionMatrix)?;
        Ok(Self {
            phi: transition_matrix,
        })
    }

    /// $\Phi$.
    pub fn transition_matrix(&self) -> &SMatrix<T, N, N> {
        &self.phi
    }
}

impl<T: Real, const N: usize> SystemModel<T, N> for DiscreteLinearSystem<T, N> {
    type Domain = Discrete;
    #[inline]
    fn dynamics(&self, x: &SVector<T, N>, _step: Step<T>) -> SVector<T, N> {
        self.phi * x
    }
}

impl<T: Real, const N: usize> SystemJacobian<T, N> for DiscreteLinearSystem<T, N> {
    #[inline]
    fn jacobian(&self, _x: &SVector<T, N>, _step: Step<T>) -> Lent<'_, SMatrix<T, N, N>> {
        Lent::Borrowed(&self.phi)
    }
}

/// A linear time-invariant continuous system $\dot x = F x$ (SPEC.md §1 eq. \[1\]); the noise
/// input $G w$ belongs to its [`ContinuousNoise`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousLinearSystem<T: Real, const N: usize> {
    f: SMatrix<T, N, N>,
}

impl<T: Real, const N: usize> ContinuousLinearSystem<T, N> {
    /// A system with system matrix $F$.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if $F$ has a non-finite entry.
    pub fn new(system_matrix: SMatrix<T, N, N>) -> Result<Self, Error> {
        ensure_finite(&system_matrix, Quantity::TransitionMatrix)?;
        Ok(Self { f: system_matrix })
    }

    /// $F$.
    pub fn system_matrix(&self) -> &SMatrix<T, N, N> {
        &self.f
    }
}

impl<T: Real, const N: usize> SystemModel<T, N> for ContinuousLinearSystem<T, N> {
    type Domain = Continuous;
    #[inline]
    fn dynamics(&self, x: &SVector<T, N>, _step: Step<T>) -> SVector<T, N> {
        self.f * x
    }
}

impl<T: Real, const N: usize> SystemJacobian<T, N> for ContinuousLinearSystem<T, N> {
    #[inline]
    fn jacobian(&self, _x: &SVector<T, N>, _step: Step<T>) -> Lent<'_, SMatrix<T, N, N>> {
        Lent::Borrowed(&self.f)
    }
}

/// Discrete process noise with a constant covariance $Q_d$ per step (SPEC.md §1 eq. \[6\]).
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

impl<T: Real, const N: usize> NoiseModel<T, N> for DiscreteNoise<T, N> {
    type Domain = Discrete;
    #[inline]
    fn covariance(&self, _step: Step<T>) -> Lent<'_, SMatrix<T, N, N>> {
        Lent::Borrowed(&self.q_d)
    }
}

/// Continuous white process noise $G w$, $E\\\\{w(t) w(\tau)^\mathsf{T}\\\\} = Q\\\\,\delta(t-\tau)$,
/// with `P` noise inputs (SPEC.md §1 eq. \[1\]); its intensity $G Q G^\mathsf{T}$ is what the
/// discretizers use (SPEC.md §2).
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `P`: the number of white-noise inputs.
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

impl<T: Real, const N: usize, const P: usize> NoiseModel<T, N> for ContinuousNoise<T, N, P> {
    type Domain = Continuous;
    #[inline]
    fn covariance(&self, _step: Step<T>) -> Lent<'_, SMatrix<T, N, N>> {
        Lent::Borrowed(&self.gqgt)
    }
}

/// A linear measurement $z = H x + v$, $v \sim \mathcal N(0, R)$ (SPEC.md §1 eq. \[5\], \[7\]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearMeasurement<T: Real, const N: usize, const M: usize> {
    h: SMatrix<T, M, N>,
    r: SMatrix<T, M, M>,
    /// The measured states when $H$ is a selector ([`LinearMeasurement::selecting`], or an
    /// $H$ found to be one).
    selected: Option<[usize; M]>,
}

impl<T: Real, const N: usize, const M: usize> LinearMeasurement<T, N, M> {
    /// A measurement with matrix $H$ and noise covariance $R$ (finite, symmetric, positive
    /// semi-definite; a singular $R$ is allowed, and an update whose
    /// $S = H P H^\mathsf{T} + R$ is then singular is refused at run time).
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
            h: matrix,
            r,
        })
    }

    /// A measurement of the states `states` themselves (SPEC.md §1 eq. \[5\]),
    /// $z_j = x_{s_j} + v_j$ with $s$ = `states`: $H$ is the rows `states` of the identity (a position fix of a navigation filter, the
    /// measured coordinates of a tracker). $h(\hat x)$ is then a gather; the filters
    /// recognize such an $H$ whichever way it was made (an update gathers $P H^\mathsf{T}$
    /// and $H P H^\mathsf{T}$ from $P$ instead of multiplying), so the results, refusals
    /// included, equal those of [`new`](Self::new) with the same $H$.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an index `≥ N`; as [`new`](Self::new) for $R$.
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
}

impl<T: Real, const N: usize, const M: usize> MeasurementModel<T, N, M>
    for LinearMeasurement<T, N, M>
{
    #[inline]
    fn measurement(&self, x: &SVector<T, N>) -> SVector<T, M> {
        match &self.selected {
            // Indices validated below N at construction; `get` keeps the path panic-free.
            Some(states) => SVector::from_fn(|j, _| x.get(states[j]).copied().unwrap_or(T::zero())),
            None => self.h * x,
        }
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
    fn jacobian(&self, _x: &SVector<T, N>) -> Lent<'_, SMatrix<T, M, N>> {
        Lent::Borrowed(&self.h)
    }
}
