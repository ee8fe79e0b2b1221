//! The model traits and the linear models.
//!
//! SPEC.md §1: the continuous model $\dot x = F x + G w$, $E\\\\{w w^\mathsf{T}\\\\} = Q\\\\,\delta$,
//! and the discrete model $x_k = \Phi_{k-1} x_{k-1} + w_{k-1}$, $E\\\\{w_k w_k^\mathsf{T}\\\\} = Q_k$,
//! $z_k = H_k x_k + v_k$, $E\\\\{v_k v_k^\mathsf{T}\\\\} = R_k$.

use crate::linalg::{ensure_finite, is_finite, validate_psd};
use crate::{Error, Quantity, Real};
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

/// The dynamics of an `N`-state system.
///
/// - Discrete ([`Discrete`]): [`dynamics`](Self::dynamics) is the transition
///   $x(t + dt) = f(x(t))$ and [`jacobian`](Self::jacobian) is
///   $\Phi = \partial f / \partial x$.
/// - Continuous ([`Continuous`]): [`dynamics`](Self::dynamics) is the derivative
///   $\dot x = f(x, t)$ and [`jacobian`](Self::jacobian) is $F = \partial f/\partial x$,
///   evaluated at `step.t` (a discretizer may evaluate it elsewhere in the step).
///
/// A linear model is the case whose Jacobian is its matrix: [`DiscreteLinearSystem`]
/// ($\Phi$) and [`ContinuousLinearSystem`] ($F$). A nonlinear model (for the EKF) supplies
/// its function and Jacobian.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
pub trait SystemModel<T: Real, const N: usize> {
    /// [`Discrete`] or [`Continuous`].
    type Domain: TimeDomain;

    /// $f(x)$: the state at the end of `step` (discrete) or $\dot x$ at `step.t`
    /// (continuous).
    fn dynamics(&self, x: &SVector<T, N>, step: Step<T>) -> SVector<T, N>;

    /// $\partial f/\partial x$ at `x`: $\Phi$ (discrete) or $F$ (continuous).
    fn jacobian(&self, x: &SVector<T, N>, step: Step<T>) -> SMatrix<T, N, N>;

    /// The Jacobian of a linear time-invariant model ($\Phi$ or $F$), lent by reference so
    /// that a filter reads it where it is stored instead of copying it every step; `None`
    /// (the default) for any other model. When `Some(A)`, [`jacobian`](Self::jacobian)
    /// must return `A` at every `x` and `step`.
    #[inline]
    fn constant_jacobian(&self) -> Option<&SMatrix<T, N, N>> {
        None
    }

    /// The number $d$ of last rows of $\Phi$ that are zero off the diagonal
    /// ($\Phi_{ik} = 0$ for $i \ge N - d$, $k \ne i$): the first-order Gauss–Markov states
    /// of an aided-INS error model or of a coloured-noise augmentation, each driven only by
    /// itself. A filter's predict then skips the products of those rows and columns that
    /// only add exact zeros (same result, less work; from n = 9 up). 0, the default, declares
    /// nothing. A model that declares $d$ must return such a Jacobian at every `x` and
    /// `step`; for a [`Continuous`] model it has no use. [`DiscreteLinearSystem`] finds its
    /// own tail when it is made.
    #[inline]
    fn diagonal_tail(&self) -> usize {
        0
    }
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

    /// $Q_d$ (discrete) or $G Q G^\mathsf{T}$ (continuous); symmetric positive semi-definite.
    fn covariance(&self, step: Step<T>) -> SMatrix<T, N, N>;

    /// A covariance that does not depend on the step, lent by reference (see
    /// [`SystemModel::constant_jacobian`]); `None` by default. When `Some(Q)`,
    /// [`covariance`](Self::covariance) must return `Q` for every step.
    #[inline]
    fn constant_covariance(&self) -> Option<&SMatrix<T, N, N>> {
        None
    }
}

/// A measurement $z = h(x) + v$, $v \sim \mathcal N(0, R)$, of an `N`-state system with `M`
/// components (SPEC.md §1 eq. \[5\], \[7\]).
///
/// A linear measurement is the case $h(x) = Hx$ whose Jacobian is $H$
/// ([`LinearMeasurement`]).
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `M`: the measurement dimension.
pub trait MeasurementModel<T: Real, const N: usize, const M: usize> {
    /// The noise-free measurement $h(x)$.
    fn measurement(&self, x: &SVector<T, N>) -> SVector<T, M>;

    /// The Jacobian $H = \partial h / \partial x$ at `x`.
    fn jacobian(&self, x: &SVector<T, N>) -> SMatrix<T, M, N>;

    /// The measurement-noise covariance $R$ (symmetric positive semi-definite).
    fn noise_covariance(&self) -> SMatrix<T, M, M>;

    /// The $H$ of a linear measurement, lent by reference so that an update reads it where
    /// it is stored (see [`SystemModel::constant_jacobian`]); `None` by default. When
    /// `Some(H)`, [`jacobian`](Self::jacobian) must return `H` at every `x`.
    #[inline]
    fn constant_jacobian(&self) -> Option<&SMatrix<T, M, N>> {
        None
    }

    /// [`noise_covariance`](Self::noise_covariance) lent by reference when it is stored;
    /// `None` by default. When `Some(R)`, `noise_covariance` must return `R`.
    #[inline]
    fn constant_noise_covariance(&self) -> Option<&SMatrix<T, M, M>> {
        None
    }

    /// The states a *selector* measurement measures directly: `Some(states)` declares
    /// that $H$ is the rows `states` of the identity ($z_j = x_{s_j} + v_j$ with $s$ = `states`),
    /// so that an update gathers $U = P H^\mathsf{T}$ (columns of $P$) and
    /// $S = H U + R$ instead of multiplying by $H$ — the same numbers for fewer operations.
    /// `None` (the default) for any other $H$. When `Some`, [`jacobian`](Self::jacobian)
    /// must return that $H$ at every `x`.
    #[inline]
    fn selected_states(&self) -> Option<&[usize; M]> {
        None
    }

    /// The residual $\nu = z - h(x)$. Override for measurements on a manifold (an angle
    /// wrapped to $(-\pi, \pi]$, for instance).
    #[inline]
    fn residual(&self, z: &SVector<T, M>, predicted: &SVector<T, M>) -> SVector<T, M> {
        z - predicted
    }
}

/// What one predict of a filter consumes: the propagated mean $f(\hat x)$, the transition
/// matrix $\Phi$ and the discrete process noise $Q_d$ of the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteStep<T: Real, const N: usize> {
    /// $f(\hat x)$, the propagated mean ($\Phi \hat x$ for a linear model).
    pub state: SVector<T, N>,
    /// $\Phi$.
    pub transition_matrix: SMatrix<T, N, N>,
    /// $Q_d$.
    pub process_noise: SMatrix<T, N, N>,
}

/// A process model: dynamics plus process noise, as one discrete step.
///
/// Implemented for every pair `(S, Q)` of a discrete [`SystemModel`] and a discrete
/// [`NoiseModel`] (by value or by reference). A continuous model becomes one through a
/// discretizer (SPEC.md §2). Implement it directly when $\Phi$ and $Q_d$ are cheapest
/// computed together.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
pub trait ProcessModel<T: Real, const N: usize> {
    /// $(f(\hat x), \Phi, Q_d)$ for `step`, linearized at `x`.
    ///
    /// # Errors
    /// Whatever the model refuses (a discretizer that cannot handle `step.dt`, say).
    fn discrete_step(&self, x: &SVector<T, N>, step: Step<T>) -> Result<DiscreteStep<T, N>, Error>;

    /// Hands the step's $f(\hat x)$, $\Phi$ and $Q_d$ to `apply` by reference and returns
    /// its result: what [`KalmanFilter::predict`](crate::KalmanFilter::predict) calls.
    ///
    /// The default is [`discrete_step`](Self::discrete_step) followed by `apply`. Models
    /// that hold $\Phi$ and $Q_d$ (a discrete pair, [`Discretized`](crate::Discretized))
    /// override it to lend their own matrices, so that a predict copies no $N \times N$
    /// matrix. An override must hand over exactly what `discrete_step` returns, and call
    /// `apply` once, after anything that can fail: `apply` commits the predict, so an error
    /// after it would leave the filter changed.
    ///
    /// # Errors
    /// As [`discrete_step`](Self::discrete_step).
    #[inline]
    fn with_discrete_step<R>(
        &self,
        x: &SVector<T, N>,
        step: Step<T>,
        apply: impl FnOnce(&SVector<T, N>, &SMatrix<T, N, N>, &SMatrix<T, N, N>) -> R,
    ) -> Result<R, Error> {
        let d = self.discrete_step(x, step)?;
        Ok(apply(&d.state, &d.transition_matrix, &d.process_noise))
    }

    /// The number of last rows of every $\Phi$ this model hands to
    /// [`with_discrete_step`](Self::with_discrete_step)'s `apply` and returns from
    /// [`discrete_step`](Self::discrete_step) that are zero off the diagonal (see
    /// [`SystemModel::diagonal_tail`]); 0, the default, declares nothing. A discrete pair
    /// `(S, Q)` declares its system's.
    #[inline]
    fn diagonal_tail(&self) -> usize {
        0
    }
}

impl<T: Real, const N: usize, S, Q> ProcessModel<T, N> for (S, Q)
where
    S: SystemModel<T, N, Domain = Discrete>,
    Q: NoiseModel<T, N, Domain = Discrete>,
{
    #[inline]
    fn discrete_step(&self, x: &SVector<T, N>, step: Step<T>) -> Result<DiscreteStep<T, N>, Error> {
        Ok(DiscreteStep {
            state: self.0.dynamics(x, step),
            transition_matrix: self.0.jacobian(x, step),
            process_noise: self.1.covariance(step),
        })
    }

    #[inline]
    fn with_discrete_step<R>(
        &self,
        x: &SVector<T, N>,
        step: Step<T>,
        apply: impl FnOnce(&SVector<T, N>, &SMatrix<T, N, N>, &SMatrix<T, N, N>) -> R,
    ) -> Result<R, Error> {
        let state = self.0.dynamics(x, step);
        Ok(
            match (self.0.constant_jacobian(), self.1.constant_covariance()) {
                (Some(phi), Some(q)) => apply(&state, phi, q),
                (Some(phi), None) => apply(&state, phi, &self.1.covariance(step)),
                (None, Some(q)) => apply(&state, &self.0.jacobian(x, step), q),
                (None, None) => apply(&state, &self.0.jacobian(x, step), &self.1.covariance(step)),
            },
        )
    }

    #[inline]
    fn diagonal_tail(&self) -> usize {
        self.0.diagonal_tail()
    }
}

impl<T: Real, const N: usize, P: ProcessModel<T, N> + ?Sized> ProcessModel<T, N> for &P {
    #[inline]
    fn discrete_step(&self, x: &SVector<T, N>, step: Step<T>) -> Result<DiscreteStep<T, N>, Error> {
        (**self).discrete_step(x, step)
    }

    #[inline]
    fn with_discrete_step<R>(
        &self,
        x: &SVector<T, N>,
        step: Step<T>,
        apply: impl FnOnce(&SVector<T, N>, &SMatrix<T, N, N>, &SMatrix<T, N, N>) -> R,
    ) -> Result<R, Error> {
        (**self).with_discrete_step(x, step, apply)
    }

    #[inline]
    fn diagonal_tail(&self) -> usize {
        (**self).diagonal_tail()
    }
}

impl<T: Real, const N: usize, S: SystemModel<T, N> + ?Sized> SystemModel<T, N> for &S {
    type Domain = S::Domain;
    #[inline]
    fn dynamics(&self, x: &SVector<T, N>, step: Step<T>) -> SVector<T, N> {
        (**self).dynamics(x, step)
    }
    #[inline]
    fn jacobian(&self, x: &SVector<T, N>, step: Step<T>) -> SMatrix<T, N, N> {
        (**self).jacobian(x, step)
    }
    #[inline]
    fn constant_jacobian(&self) -> Option<&SMatrix<T, N, N>> {
        (**self).constant_jacobian()
    }
    #[inline]
    fn diagonal_tail(&self) -> usize {
        (**self).diagonal_tail()
    }
}

impl<T: Real, const N: usize, Q: NoiseModel<T, N> + ?Sized> NoiseModel<T, N> for &Q {
    type Domain = Q::Domain;
    #[inline]
    fn covariance(&self, step: Step<T>) -> SMatrix<T, N, N> {
        (**self).covariance(step)
    }
    #[inline]
    fn constant_covariance(&self) -> Option<&SMatrix<T, N, N>> {
        (**self).constant_covariance()
    }
}

impl<T: Real, const N: usize, const M: usize, H: MeasurementModel<T, N, M> + ?Sized>
    MeasurementModel<T, N, M> for &H
{
    #[inline]
    fn measurement(&self, x: &SVector<T, N>) -> SVector<T, M> {
        (**self).measurement(x)
    }
    #[inline]
    fn jacobian(&self, x: &SVector<T, N>) -> SMatrix<T, M, N> {
        (**self).jacobian(x)
    }
    #[inline]
    fn noise_covariance(&self) -> SMatrix<T, M, M> {
        (**self).noise_covariance()
    }
    #[inline]
    fn constant_jacobian(&self) -> Option<&SMatrix<T, M, N>> {
        (**self).constant_jacobian()
    }
    #[inline]
    fn constant_noise_covariance(&self) -> Option<&SMatrix<T, M, M>> {
        (**self).constant_noise_covariance()
    }
    #[inline]
    fn selected_states(&self) -> Option<&[usize; M]> {
        (**self).selected_states()
    }
    #[inline]
    fn residual(&self, z: &SVector<T, M>, predicted: &SVector<T, M>) -> SVector<T, M> {
        (**self).residual(z, predicted)
    }
}

/// A linear time-invariant discrete system $x_{k+1} = \Phi x_k$ (SPEC.md §1 eq. \[4\]).
///
/// It declares the rows of $\Phi$ that are zero off the diagonal at its end
/// ([`SystemModel::diagonal_tail`]), found when it is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteLinearSystem<T: Real, const N: usize> {
    phi: SMatrix<T, N, N>,
    tail: usize,
}

impl<T: Real, const N: usize> DiscreteLinearSystem<T, N> {
    /// A system with transition matrix $\Phi$. Its diagonal tail is the number of last rows
    /// of $\Phi$ whose off-diagonal entries are all exactly zero.
    ///
    /// # Errors
    /// [`Error::NonFinite`] if $\Phi$ has a non-finite entry.
    pub fn new(transition_matrix: SMatrix<T, N, N>) -> Result<Self, Error> {
        ensure_finite(&transition_matrix, Quantity::TransitionMatrix)?;
        let tail = (0..N)
            .rev()
            .take_while(|&i| (0..N).all(|k| k == i || transition_matrix[(i, k)] == T::zero()))
            .count();
        Ok(Self {
            phi: transition_matrix,
            tail,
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
    #[inline]
    fn jacobian(&self, _x: &SVector<T, N>, _step: Step<T>) -> SMatrix<T, N, N> {
        self.phi
    }
    #[inline]
    fn constant_jacobian(&self) -> Option<&SMatrix<T, N, N>> {
        Some(&self.phi)
    }
    #[inline]
    fn diagonal_tail(&self) -> usize {
        self.tail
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
    #[inline]
    fn jacobian(&self, _x: &SVector<T, N>, _step: Step<T>) -> SMatrix<T, N, N> {
        self.f
    }
    #[inline]
    fn constant_jacobian(&self) -> Option<&SMatrix<T, N, N>> {
        Some(&self.f)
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
    fn covariance(&self, _step: Step<T>) -> SMatrix<T, N, N> {
        self.q_d
    }
    #[inline]
    fn constant_covariance(&self) -> Option<&SMatrix<T, N, N>> {
        Some(&self.q_d)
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
    fn covariance(&self, _step: Step<T>) -> SMatrix<T, N, N> {
        self.gqgt
    }
    #[inline]
    fn constant_covariance(&self) -> Option<&SMatrix<T, N, N>> {
        Some(&self.gqgt)
    }
}

/// A linear measurement $z = H x + v$, $v \sim \mathcal N(0, R)$ (SPEC.md §1 eq. \[5\], \[7\]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearMeasurement<T: Real, const N: usize, const M: usize> {
    h: SMatrix<T, M, N>,
    r: SMatrix<T, M, M>,
    /// The measured states when $H$ was declared a selector ([`LinearMeasurement::selecting`]).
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
            h: matrix,
            r,
            selected: None,
        })
    }

    /// A measurement of the states `states` themselves (SPEC.md §1 eq. \[5\]),
    /// $z_j = x_{s_j} + v_j$ with $s$ = `states`: $H$ is the rows `states` of the identity (a position fix of a navigation filter, the
    /// measured coordinates of a tracker). The filters use the structure
    /// ([`MeasurementModel::selected_states`]): an update gathers $P H^\mathsf{T}$ and
    /// $H P H^\mathsf{T}$ from $P$ instead of multiplying, and $h(\hat x)$ is a gather too;
    /// the results, refusals included, equal those of [`new`](Self::new) with the same $H$
    /// (the products only add exact zeros).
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
        let mut measurement = Self::new(matrix, noise_covariance)?;
        measurement.selected = Some(states);
        Ok(measurement)
    }

    /// The measured states when $H$ was declared a selector ([`selecting`](Self::selecting)).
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
    fn jacobian(&self, _x: &SVector<T, N>) -> SMatrix<T, M, N> {
        self.h
    }
    #[inline]
    fn noise_covariance(&self) -> SMatrix<T, M, M> {
        self.r
    }
    #[inline]
    fn constant_jacobian(&self) -> Option<&SMatrix<T, M, N>> {
        Some(&self.h)
    }
    #[inline]
    fn constant_noise_covariance(&self) -> Option<&SMatrix<T, M, M>> {
        Some(&self.r)
    }
    #[inline]
    fn selected_states(&self) -> Option<&[usize; M]> {
        self.selected.as_ref()
    }
}
