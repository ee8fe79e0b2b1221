//! Discretization of continuous-time models, $(F, G, Q, dt) \to (\Phi, Q_d)$ (the guide's
//! [discretization][]): the [`Discretizer`] trait, its three methods and the run-time [`Method`],
//! and the process models built from them. The mean of a nonlinear model is integrated
//! (the guide's [nonlinear continuous models][], [`rk4`](crate::rk4)).
//!
//! [discretization]: crate::guide::discretization#three-discretizers
//! [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models

use crate::expm::{
    BlockUpperTriangular, expm_block_upper_triangular, exponentiate_in_place, max_theta,
};
use crate::integrate::{Integration, LinearizationPoint, rk4};
use crate::linalg::{
    ensure_finite, ensure_finite_result, ensure_noise_covariance, is_finite, symmetrize_in_place,
};
use crate::{
    Continuous, DiscreteStep, Error, Lent, Linearity, NoiseModel, ProcessJacobian, ProcessModel,
    Quantity, Real, Step, SystemJacobian,
};
use nalgebra::{SMatrix, SVector};

/// $(\Phi, Q_d)$: a transition matrix and a discrete process-noise covariance.
type Pair<T, const N: usize> = (SMatrix<T, N, N>, SMatrix<T, N, N>);

/// Turns a continuous model $(f, F, W = G Q G^\mathsf{T})$ and a step into the discrete step
/// $(\hat x^-, \Phi, Q_d)$ (the guide's [discretization][], [nonlinear continuous models][]).
///
/// A continuous model $\dot x = F x + G w$, $E\\{w(t)w(\tau)^\mathsf{T}\\} = Q\\,\delta(t-\tau)$
/// (the guide's [state-space model][] \[1\]), is a [`SystemJacobian`] and a [`NoiseModel`] in the
/// [`Continuous`] domain: the system gives $F$ ([`SystemJacobian::jacobian`]) and the noise its
/// intensity $W = G Q G^\mathsf{T}$ ([`NoiseModel::covariance`]). A [`Discretizer`] turns them into
/// the discrete step $x_{k+1} = \Phi x_k + w_k$, $E\\{w_k w_k^\mathsf{T}\\} = Q_d$ (the guide's
/// [state-space model][] \[4\], \[6\]) that [`KalmanFilter::predict`](crate::KalmanFilter::predict)
/// consumes:
///
/// | method | $\Phi$ | $Q_d$ | local error ($\Phi$; $Q_d$) |
/// |---|---|---|---|
/// | [`FirstOrder`] | $I + F\\,dt$ | $W\\,dt$ | $O(dt^2)$; $O(dt^2)$ |
/// | [`Trapezoid`] | $I + F\\,dt$ | $\tfrac12(\Phi W \Phi^\mathsf{T} + W)\\,dt$ | $O(dt^2)$; $O(dt^3)$ |
/// | [`VanLoan`] | $e^{F dt}$ | $\int_0^{dt} e^{Fs} W e^{F^\mathsf{T}s}\\,ds$ | exact (time-invariant) |
///
/// [`Method`] selects one of the three at run time; all four types implement
/// [`Discretizer`], so changing the method is changing one value.
///
/// A continuous model becomes a [`ProcessModel`] in two ways:
/// - the triple `(system, noise, discretizer)` discretizes at every predict, for the step's
///   own `t` and `dt` (variable steps, time-varying models);
/// - [`Discretized`] computes $\Phi$ and $Q_d$ once for a fixed `dt` and reuses them
///   (time-invariant models at a constant rate).
///
/// The mean ([`discretize`](Discretizer::discretize), the guide's [nonlinear continuous models][],
/// [declared linearity][]) follows the model's declared [`Linearity`](crate::Linearity), never how
/// it hands over its Jacobian:
/// - a **linear** model ($f = F x$) is propagated as $\hat x^- = \Phi\hat x$; its
///   [`dynamics`](crate::SystemModel::dynamics) is never called;
/// - an **affine** model ($f = F x + b(u, t)$: a known input $B u$, gravity) as
///   $\hat x^- = \Phi\hat x + \Gamma b$, $b = f(\hat x, u, t_m) - F\hat x$ at the midpoint,
///   $\Gamma = \int_0^{dt} e^{F\tau}d\tau$ in the method's approximation
///   ([`input_integral`](Discretizer::input_integral); the guide's [known inputs][]'s
///   $B_d = \Gamma B$ with the input held over the step);
/// - a **nonlinear** model has its mean integrated: $\hat x^-$ is the solution of
///   $\dot x = f(x, u, t)$ over $[t, t + dt]$ from $\hat x$ by the classical Runge–Kutta
///   method ([`rk4`](crate::rk4)), in the substeps of the discretizer's [`Integration`] (by
///   default as many as make $\lVert F\rVert_\infty\\, dt_{sub} \le 0.1$, $F$ at
///   $(\hat x, t)$), and $\Phi$, $Q_d$ are the discretizer's on the Jacobian at the
///   [`LinearizationPoint`](crate::LinearizationPoint) (by default
///   $\tfrac12(\hat x + \hat x^-)$).
///
/// Every $Q_d$ is returned exactly symmetric.
///
/// Each method evaluates $F(t)$ and $W(t)$ where its documentation says; a time-invariant
/// model gives the same result wherever it is evaluated.
///
/// # Implementing
/// A discretizer implements [`linearized`](Self::linearized), its $(\Phi, Q_d)$; the
/// integration of the mean and the choice between the two cases are
/// [`discretize`](Self::discretize)'s, provided, and the same for every discretizer.
///
/// # Generic parameters
/// - `T`: the scalar.
///
/// [discretization]: crate::guide::discretization#three-discretizers
/// [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
/// [state-space model]: crate::guide::models#the-state-space-model
/// [declared linearity]: crate::guide::models#declared-linearity
/// [known inputs]: crate::guide::models#known-inputs
pub trait Discretizer<T: Real> {
    /// $(\Phi, Q_d)$ over `step`, with $F$ the system's Jacobian at `x` (the linearization
    /// point) and $W$ the noise intensity, each evaluated at the times the method documents.
    /// $Q_d$ is exactly symmetric.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a `step` with a negative or non-finite `dt` (or a
    /// non-finite `t`); [`Error::NonFinite`] if the model returns a non-finite $F$
    /// ([`Quantity::TransitionMatrix`]) or $W$ ([`Quantity::ProcessNoise`]);
    /// [`Error::NonFiniteResult`] if $\Phi$ or $Q_d$ overflows.
    fn linearized<S, Q, U, const N: usize>(
        &self,
        system: &S,
        noise: &Q,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error>
    where
        S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
        Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized;

    /// How the mean of a nonlinear model is integrated: [`Integration::default`] (the guide's
    /// [nonlinear continuous models][]) unless set with
    /// [`with_integration`](Self::with_integration).
    ///
    /// [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
    #[inline]
    fn integration(&self) -> Integration<T> {
        Integration::default()
    }

    /// $(\Phi, Q_d)$ over `dt` of $F$ and $W = G Q G^\mathsf{T}$ given as matrices and held
    /// over the step (the guide's [discretization][]), written into `transition` and
    /// `noise`: what [`linearized`](Self::linearized) gives for a time-invariant model with
    /// these matrices, for a caller that has built $F$ itself (an error model linearized
    /// about a nominal solution, the guide's [3-D strapdown INS][]), needs no model types
    /// around it, and keeps the pair in its own storage (nothing is returned by value, so
    /// nothing is copied on the way). The built-in discretizers compute it in place (the
    /// same numbers as [`first_order`], [`trapezoid`], [`van_loan`]); the provided method
    /// wraps the matrices in a time-invariant model and calls
    /// [`linearized`](Self::linearized). What the storage held before is not read; after an
    /// `Err` it is unspecified.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a negative or non-finite `dt`; [`Error::NonFinite`]
    /// for a non-finite $F$ ([`Quantity::TransitionMatrix`]); for $W$
    /// ([`Quantity::ProcessNoise`]) that is not finite, not symmetric or has a negative
    /// diagonal, as [`ensure_noise_covariance`](crate::linalg::ensure_noise_covariance);
    /// [`Error::NonFiniteResult`] if $\Phi$ or $Q_d$ overflows.
    ///
    /// [discretization]: crate::guide::discretization#three-discretizers
    /// [3-D strapdown INS]: crate::guide::strapdown#the-3-d-strapdown-ins
    #[inline]
    fn frozen<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        w: &SMatrix<T, N, N>,
        dt: T,
        transition: &mut SMatrix<T, N, N>,
        noise: &mut SMatrix<T, N, N>,
    ) -> Result<(), Error> {
        checked_matrices(f, w, dt)?;
        let system = crate::ContinuousLinearSystem::new(*f)?;
        (*transition, *noise) = self.linearized(
            &system,
            &Intensity(w),
            &SVector::zeros(),
            &(),
            Step::new(T::zero(), dt)?,
        )?;
        Ok(())
    }

    /// $\Gamma = \int_0^{dt} e^{F\tau}\\,d\tau$ in this method's approximation: what an input
    /// or offset $b$ held over the step adds to the mean, $\hat x^- = \Phi \hat x + \Gamma b$
    /// (the guide's [known inputs][]; $B_d = \Gamma B$). [`FirstOrder`]: $I\\,dt$; [`Trapezoid`]:
    /// $\tfrac12(I + \Phi)\\,dt$ with its $\Phi = I + F dt$; [`VanLoan`]: exact, from the
    /// exponential of $\begin{bmatrix}F & I\\\\ 0 & 0\end{bmatrix} dt$ (Van Loan 1978).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a negative or non-finite `dt`; [`Error::NonFinite`]
    /// for a non-finite $F$; [`Error::NonFiniteResult`] if $\Gamma$ overflows.
    ///
    /// [known inputs]: crate::guide::models#known-inputs
    fn input_integral<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, Error>;

    /// $(\hat x^-, \Phi, Q_d)$ over `step` from the estimate `x` with the input `u`:
    /// $\hat x^- = \Phi x$ for a linear model, $\Phi x + \Gamma b$ for an affine one, the
    /// [`rk4`](crate::rk4) solution of $\dot x = f(x, u, t)$ otherwise, with $\Phi$, $Q_d$ from
    /// [`linearized`](Self::linearized) at `x` or at the
    /// [`integration`](Self::integration)'s linearization point (see the trait's
    /// documentation). $Q_d$ is exactly symmetric.
    ///
    /// # Errors
    /// As [`linearized`](Self::linearized); [`Error::NonFinite`] for a non-finite Jacobian
    /// at the start of the step ([`Quantity::TransitionMatrix`]); [`Error::InvalidParameter`]
    /// naming `dt` for a step that would need more than
    /// [`Integration::MAX_SUBSTEPS`] substeps; [`Error::NonFiniteResult`] if the mean
    /// overflows ([`Quantity::State`]: $\Phi\hat x$, or an $f$ that overflows or returns NaN
    /// along the integration).
    #[inline]
    fn discretize<S, Q, U, const N: usize>(
        &self,
        system: &S,
        noise: &Q,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<DiscreteStep<'static, T, N>, Error>
    where
        S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
        Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
    {
        propagate(self, system, noise, x, u, step)
    }

    /// This discretizer with the integration settings `integration` for nonlinear models
    /// (linear models are unaffected).
    ///
    /// ```
    /// use estim_core::{Discretizer, Integration, LinearizationPoint, VanLoan};
    ///
    /// # fn main() -> Result<(), estim_core::Error> {
    /// let at_start = Integration::<f64>::fixed(4)?.linearized_at(LinearizationPoint::Start);
    /// let method = VanLoan.with_integration(at_start);
    /// assert_eq!(method.integration(), at_start);
    /// # let _: &VanLoan = method.method();
    /// # Ok(()) }
    /// ```
    #[inline]
    fn with_integration(self, integration: Integration<T>) -> WithIntegration<Self, T>
    where
        Self: Sized,
    {
        WithIntegration {
            method: self,
            integration,
        }
    }
}

/// [`Discretizer::discretize`], one mechanism for every discretizer (the guide's
/// [nonlinear continuous models][], [declared linearity][]): the mean as the model's declared
/// [`Linearity`] says.
///
/// [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
/// [declared linearity]: crate::guide::models#declared-linearity
#[inline]
fn propagate<T, D, S, Q, U, const N: usize>(
    method: &D,
    system: &S,
    noise: &Q,
    x: &SVector<T, N>,
    u: &U,
    step: Step<T>,
) -> Result<DiscreteStep<'static, T, N>, Error>
where
    T: Real,
    D: Discretizer<T> + ?Sized,
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
    Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
{
    let step = checked(step)?;
    match system.linearity() {
        Linearity::Linear => {
            // f(x) = F x: the mean is Φ x̂, and f itself is never called.
            let (phi, q_d) = method.linearized(system, noise, x, u, step)?;
            let state = phi * x;
            ensure_finite_result(&state, Quantity::State)?;
            Ok(DiscreteStep::new(state, phi, q_d))
        }
        Linearity::Affine => {
            let (phi, q_d) = method.linearized(system, noise, x, u, step)?;
            let state = affine_mean(method, system, &phi, x, u, step)?;
            Ok(DiscreteStep::new(state, phi, q_d))
        }
        Linearity::Nonlinear => {
            let start = system_matrix(system, x, u, step, step.t)?;
            let integration = method.integration();
            let substeps = integration.substep_count(&start, step.dt)?;
            let state = rk4(system, x, u, step, substeps)?;
            let pair = match integration.linearization_point() {
                LinearizationPoint::Start => method.linearized(system, noise, x, u, step)?,
                LinearizationPoint::Midpoint => {
                    // ½x + ½x⁻ rather than ½(x + x⁻): no overflow of the sum of two finite
                    // states.
                    let half = T::lit(0.5);
                    method.linearized(system, noise, &(x * half + state * half), u, step)?
                }
            };
            Ok(DiscreteStep::new(state, pair.0, pair.1))
        }
    }
}

/// The mean of an affine model $\dot x = F x + b(u, t)$ over `step` (the guide's
/// [declared linearity][], [known inputs][]): $\Phi \hat x + \Gamma b$ with
/// $b = f(\hat x, u, t_m) - F(t_m) \hat x$ at the midpoint $t_m$ and $\Gamma$ the discretizer's
/// [`input_integral`](Discretizer::input_integral) of $F(t_m)$: the input and offset held over the
/// step.
///
/// [declared linearity]: crate::guide::models#declared-linearity
/// [known inputs]: crate::guide::models#known-inputs
#[inline]
pub(crate) fn affine_mean<T, D, S, U, const N: usize>(
    method: &D,
    system: &S,
    phi: &SMatrix<T, N, N>,
    x: &SVector<T, N>,
    u: &U,
    step: Step<T>,
) -> Result<SVector<T, N>, Error>
where
    T: Real,
    D: Discretizer<T> + ?Sized,
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
{
    let mid = step.t + step.dt * T::lit(0.5);
    let at = Step {
        t: mid,
        dt: step.dt,
    };
    let f = system_matrix(system, x, u, step, mid)?;
    let derivative = system.dynamics(x, u, at)?;
    ensure_finite_result(&derivative, Quantity::State)?;
    let offset = derivative - f * x;
    let gamma = method.input_integral(&f, step.dt)?;
    let state = phi * x + gamma * offset;
    ensure_finite_result(&state, Quantity::State)?;
    Ok(state)
}

impl<T: Real, D: Discretizer<T>> Discretizer<T> for &D {
    #[inline]
    fn linearized<S, Q, U, const N: usize>(
        &self,
        system: &S,
        noise: &Q,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error>
    where
        S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
        Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
    {
        (**self).linearized(system, noise, x, u, step)
    }

    #[inline]
    fn integration(&self) -> Integration<T> {
        (**self).integration()
    }

    #[inline]
    fn frozen<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        w: &SMatrix<T, N, N>,
        dt: T,
        transition: &mut SMatrix<T, N, N>,
        noise: &mut SMatrix<T, N, N>,
    ) -> Result<(), Error> {
        (**self).frozen(f, w, dt, transition, noise)
    }

    #[inline]
    fn input_integral<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, Error> {
        (**self).input_integral(f, dt)
    }

    #[inline]
    fn discretize<S, Q, U, const N: usize>(
        &self,
        system: &S,
        noise: &Q,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<DiscreteStep<'static, T, N>, Error>
    where
        S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
        Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
    {
        (**self).discretize(system, noise, x, u, step)
    }
}

/// A discretizer `D` with its own [`Integration`] settings for nonlinear models (the guide's
/// [nonlinear continuous models][]), made by [`Discretizer::with_integration`]: $\Phi$ and $Q_d$
/// are `D`'s, the mean is integrated as the settings say. For linear models it is `D` itself.
///
/// # Generic parameters
/// - `D`: the [`Discretizer`].
/// - `T`: the scalar.
///
/// [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WithIntegration<D, T> {
    method: D,
    integration: Integration<T>,
}

impl<D, T> WithIntegration<D, T> {
    /// The discretizer whose $(\Phi, Q_d)$ are used.
    pub fn method(&self) -> &D {
        &self.method
    }
}

impl<T: Real, D: Discretizer<T>> Discretizer<T> for WithIntegration<D, T> {
    #[inline]
    fn linearized<S, Q, U, const N: usize>(
        &self,
        system: &S,
        noise: &Q,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error>
    where
        S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
        Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
    {
        self.method.linearized(system, noise, x, u, step)
    }

    #[inline]
    fn frozen<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        w: &SMatrix<T, N, N>,
        dt: T,
        transition: &mut SMatrix<T, N, N>,
        noise: &mut SMatrix<T, N, N>,
    ) -> Result<(), Error> {
        self.method.frozen(f, w, dt, transition, noise)
    }

    #[inline]
    fn input_integral<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, Error> {
        self.method.input_integral(f, dt)
    }

    #[inline]
    fn integration(&self) -> Integration<T> {
        self.integration
    }
}

/// Re-validates a step (its fields are public, so it may not have come from [`Step::new`]).
#[inline]
fn checked<T: Real>(step: Step<T>) -> Result<Step<T>, Error> {
    Step::new(step.t, step.dt)
}

/// $F(t)$, the system's Jacobian at `x`, checked finite.
#[inline]
fn system_matrix<T: Real, const N: usize, U, S>(
    system: &S,
    x: &SVector<T, N>,
    u: &U,
    step: Step<T>,
    t: T,
) -> Result<SMatrix<T, N, N>, Error>
where
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
{
    let f = system.jacobian(x, u, Step { t, dt: step.dt })?.into_owned();
    ensure_finite(&f, Quantity::TransitionMatrix)?;
    Ok(f)
}

/// $W(t) = G Q G^\mathsf{T}(t)$, checked finite.
#[inline]
fn intensity<T: Real, const N: usize, U, Q>(
    noise: &Q,
    x: &SVector<T, N>,
    u: &U,
    step: Step<T>,
    t: T,
) -> Result<SMatrix<T, N, N>, Error>
where
    Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
{
    let w = noise
        .covariance(x, u, Step { t, dt: step.dt })?
        .into_owned();
    ensure_finite(&w, Quantity::ProcessNoise)?;
    Ok(w)
}

/// The first-order (Euler) discretization (the guide's [discretization][], the notes' \[3\],
/// \[27\]):
///
/// $$\Phi = I + \bar F\\,dt,\qquad Q_d = \bar W\\,dt,\qquad
///   \bar F = F(t + \tfrac{dt}2),\ \bar W = G Q G^\mathsf{T}(t + \tfrac{dt}2).$$
///
/// The cheapest method. Local errors $O(dt^2)$ in $\Phi$ (the missing
/// $\tfrac12 F^2 dt^2$) and in $Q_d$ (the missing $\tfrac12(FW + WF^\mathsf{T})\\,dt^2$):
/// first order, $O(dt)$, over a fixed horizon.
///
/// Time-varying models: $F$ and $W$ are taken at the midpoint of the step, the guide's
/// [state-space model][]'s "average of $F$ over the interval" to $O(dt^2)$ with one evaluation;
/// this is below the method's own truncation error, so the order stays one.
///
/// [discretization]: crate::guide::discretization#three-discretizers
/// [state-space model]: crate::guide::models#the-state-space-model
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct FirstOrder;

impl<T: Real> Discretizer<T> for FirstOrder {
    fn linearized<S, Q, U, const N: usize>(
        &self,
        system: &S,
        noise: &Q,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error>
    where
        S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
        Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
    {
        let step = checked(step)?;
        let dt = step.dt;
        let mid = step.t + dt * T::lit(0.5);
        let f = system_matrix(system, x, u, step, mid)?;
        let w = intensity(noise, x, u, step, mid)?;
        let (phi, q_d) = euler(&f, &w, dt);
        finished_matrices(phi, &q_d)
    }

    /// [`first_order`] of the matrices, in place.
    #[inline]
    fn frozen<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        w: &SMatrix<T, N, N>,
        dt: T,
        transition: &mut SMatrix<T, N, N>,
        noise: &mut SMatrix<T, N, N>,
    ) -> Result<(), Error> {
        if euler_checked(f, w, dt, transition, noise) {
            return Ok(());
        }
        // Something to refuse or to repair: the checks one by one, in their order.
        checked_matrices(f, w, dt)?;
        euler_into(f, w, dt, transition, noise);
        finish_in_place(transition, noise)
    }

    #[inline]
    fn input_integral<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, Error> {
        first_order_input_integral(f, dt)
    }
}

/// The trapezoid discretization, the notes' choice (the guide's [discretization][],
/// \[29\]):
///
/// $$\Phi = I + \bar F\\,dt,\qquad
///   Q_d = \tfrac12\bigl(\Phi\\, W(t)\\, \Phi^\mathsf{T} + W(t + dt)\bigr)\\,dt,\qquad
///   \bar F = \tfrac12\bigl(F(t) + F(t + dt)\bigr),$$
///
/// the trapezoid rule for $Q_d = \int_t^{t+dt} \Phi(t+dt, s)\\,W(s)\\,\Phi(t+dt, s)^\mathsf{T}ds$
/// with $\Phi(t+dt, t) \approx \Phi$. Local errors $O(dt^2)$ in $\Phi$ (as [`FirstOrder`])
/// and $O(dt^3)$ in $Q_d$ (relative error $O(dt^2)$); over a fixed horizon the method is
/// first order, limited by $\Phi$.
///
/// Time-varying models: $W$ at both ends of the step as the rule says, $F$ as the mean of its
/// end values (the interval average of the guide's [state-space model][] to $O(dt^2)$).
///
/// Not interchangeable with the exact integral: for the INS model of the guide's
/// [1-D error model][] it gives $(Q_d)\_{11} = q_a dt^3/2$ where the exact value is $q_a dt^3/3$
/// (the guide's [discretization][]).
///
/// [discretization]: crate::guide::discretization#three-discretizers
/// [state-space model]: crate::guide::models#the-state-space-model
/// [1-D error model]: crate::guide::aiding#the-error-model
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Trapezoid;

impl<T: Real> Discretizer<T> for Trapezoid {
    fn linearized<S, Q, U, const N: usize>(
        &self,
        system: &S,
        noise: &Q,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error>
    where
        S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
        Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
    {
        let step = checked(step)?;
        let (t0, dt) = (step.t, step.dt);
        let t1 = t0 + dt;
        let half = T::lit(0.5);
        let f = (system_matrix(system, x, u, step, t0)? + system_matrix(system, x, u, step, t1)?)
            * half;
        let w0 = intensity(noise, x, u, step, t0)?;
        let w1 = intensity(noise, x, u, step, t1)?;
        let (phi, q_d) = trapezoid_rule(&f, &w0, &w1, dt);
        finished_matrices(phi, &q_d)
    }

    /// [`trapezoid`] of the matrices, in place.
    #[inline]
    fn frozen<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        w: &SMatrix<T, N, N>,
        dt: T,
        transition: &mut SMatrix<T, N, N>,
        noise: &mut SMatrix<T, N, N>,
    ) -> Result<(), Error> {
        checked_matrices(f, w, dt)?;
        trapezoid_into(f, w, w, dt, transition, noise);
        finish_in_place(transition, noise)
    }

    #[inline]
    fn input_integral<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, Error> {
        trapezoid_input_integral(f, dt)
    }
}

/// Van Loan's exact discretization (the guide's [discretization][]; C. F. Van Loan, "Computing
/// integrals involving the matrix exponential", IEEE TAC 23(3), 1978):
///
/// $$M = dt\begin{bmatrix}-F & W\\\\ 0 & F^\mathsf{T}\end{bmatrix},\qquad
///   e^M = \begin{bmatrix}\Phi^{-1} & \Phi^{-1}Q_d\\\\ 0 & \Phi^\mathsf{T}\end{bmatrix},$$
///
/// so $\Phi = e^{F dt}$ is the transpose of the lower-right block and
/// $Q_d = \int_0^{dt} e^{Fs}\\,W\\,e^{F^\mathsf{T}s}\\,ds$ is $\Phi$ times the upper-right
/// block, then symmetrized, $Q_d \leftarrow \tfrac12(Q_d + Q_d^\mathsf{T})$. The $2n\times2n$
/// exponential is [`expm_block_upper_triangular`] (Padé
/// with scaling and squaring, Higham 2005) on $n\times n$ blocks: no $2n$ anywhere.
///
/// When $\lVert F\\,dt\rVert$ is large the exponential is taken over $h = dt/2^k$, the
/// smallest $k$ for which the Padé approximant needs no squaring, and the pair is doubled
/// $k$ times with the exact semigroup identities
/// $$\Phi(2h) = \Phi(h)^2,\qquad Q_d(2h) = \Phi(h)\\,Q_d(h)\\,\Phi(h)^\mathsf{T} + Q_d(h):$$
/// scaling and squaring (Higham 2005) applied to $(\Phi, Q_d)$ rather than to $e^M$. The
/// squarings of $e^M$ would square its block $\Phi^{-1} = e^{-F dt}$, which overflows for a
/// stiff stable model ($\lVert F\\,dt\rVert \gtrsim 700$ in `f64`, 88 in `f32`) and makes
/// $\Phi\cdot(\Phi^{-1}Q_d)$ lose digits to cancellation; each doubling instead adds
/// positive semi-definite terms, and costs three $n\times n$ products instead of four.
///
/// Exact for time-invariant models. Time-varying models: $F$ and $W$ are frozen at the
/// midpoint $t + dt/2$ (the exponential midpoint rule, local error $O(dt^3)$, second order
/// over a fixed horizon).
///
/// [discretization]: crate::guide::discretization#three-discretizers
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct VanLoan;

impl<T: Real> Discretizer<T> for VanLoan {
    fn linearized<S, Q, U, const N: usize>(
        &self,
        system: &S,
        noise: &Q,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error>
    where
        S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
        Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
    {
        let step = checked(step)?;
        let dt = step.dt;
        let mid = step.t + dt * T::lit(0.5);
        let f = system_matrix(system, x, u, step, mid)?;
        let w = intensity(noise, x, u, step, mid)?;
        let (phi, q_d) = van_loan_unchecked(&f, &w, dt)?;
        finished_matrices(phi, &q_d)
    }

    /// [`van_loan`] of the matrices, in place.
    #[inline]
    fn frozen<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        w: &SMatrix<T, N, N>,
        dt: T,
        transition: &mut SMatrix<T, N, N>,
        noise: &mut SMatrix<T, N, N>,
    ) -> Result<(), Error> {
        checked_matrices(f, w, dt)?;
        van_loan_into(f, w, dt, transition, noise)?;
        finish_in_place(transition, noise)
    }

    #[inline]
    fn input_integral<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, Error> {
        van_loan_input_integral(f, dt)
    }
}

/// [`FirstOrder`]'s $(\Phi, Q_d) = (I + F\\,dt,\ W\\,dt)$.
#[inline]
fn euler<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w: &SMatrix<T, N, N>,
    dt: T,
) -> (SMatrix<T, N, N>, SMatrix<T, N, N>) {
    let mut phi = SMatrix::zeros();
    let mut q_d = SMatrix::zeros();
    euler_into(f, w, dt, &mut phi, &mut q_d);
    (phi, q_d)
}

/// [`euler`] into the caller's storage, returning the guard sum of the entries of $F dt$
/// and $Q_d$ (finite when every one is; NaN and ±∞ propagate through the sums; unused, it
/// costs nothing).
#[inline]
fn euler_into<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w: &SMatrix<T, N, N>,
    dt: T,
    phi: &mut SMatrix<T, N, N>,
    q_d: &mut SMatrix<T, N, N>,
) -> T {
    // One pass, in place: the same numbers as `I + F dt` (1 + x on the diagonal, 0 + x = x
    // elsewhere) and `W dt`, without the temporaries; the guard in lanes.
    const LANES: usize = 4;
    let mut guard = [-T::zero(); LANES];
    for ((p, q), (fv, wv)) in phi
        .as_mut_slice()
        .chunks_exact_mut(N)
        .zip(q_d.as_mut_slice().chunks_exact_mut(N))
        .zip(
            f.as_slice()
                .chunks_exact(N)
                .zip(w.as_slice().chunks_exact(N)),
        )
    {
        for (i, ((p, q), (fv, wv))) in p.iter_mut().zip(q).zip(fv.iter().zip(wv)).enumerate() {
            *p = *fv * dt;
            *q = *wv * dt;
            guard[i % LANES] += *p + *q;
        }
    }
    for i in 0..N {
        phi[(i, i)] += T::one();
    }
    (guard[0] + guard[1]) + (guard[2] + guard[3])
}

/// [`euler_into`] with the checks of [`checked_matrices`] and
/// [`finish_in_place`], `true` when every one holds: `dt` finite and $\ge 0$, $W$ exactly
/// symmetric with a non-negative diagonal, and the guard sums of $\Phi$ and $Q_d$ finite
/// (so every entry is: NaN and ±∞ propagate through the sums). A finite $\Phi = I + F dt$
/// has a finite $F$ and a finite $Q_d = W dt$ a finite $W$ ($\pm\infty \cdot dt$ is not
/// finite for any $dt \ge 0$), and $Q_d$ is then exactly symmetric. `false` leaves the
/// storage unspecified, for the checks one by one to say what fails (or to accept a $W$
/// symmetric within the tolerance, or sums that overflowed).
#[inline]
fn euler_checked<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w: &SMatrix<T, N, N>,
    dt: T,
    phi: &mut SMatrix<T, N, N>,
    q_d: &mut SMatrix<T, N, N>,
) -> bool {
    if !(is_finite(dt) && dt >= T::zero()) {
        return false;
    }
    let mut noise_ok = true;
    for j in 0..N {
        noise_ok &= w[(j, j)] >= T::zero();
        for i in (j + 1)..N {
            noise_ok &= w[(i, j)] == w[(j, i)];
        }
    }
    // A finite Φ + 1 on the diagonal: x + 1 of a finite x is finite (it rounds to at most
    // the largest finite number).
    let guard = euler_into(f, w, dt, phi, q_d);
    noise_ok && is_finite(guard)
}

/// [`Trapezoid`]'s $\Phi = I + \bar F dt$, $Q_d = \tfrac12(\Phi W_0 \Phi^\mathsf{T} + W_1)\\,dt$.
#[inline]
fn trapezoid_rule<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w0: &SMatrix<T, N, N>,
    w1: &SMatrix<T, N, N>,
    dt: T,
) -> (SMatrix<T, N, N>, SMatrix<T, N, N>) {
    let mut phi = SMatrix::zeros();
    let mut q_d = SMatrix::zeros();
    trapezoid_into(f, w0, w1, dt, &mut phi, &mut q_d);
    (phi, q_d)
}

/// [`trapezoid_rule`] into the caller's storage.
#[inline]
fn trapezoid_into<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w0: &SMatrix<T, N, N>,
    w1: &SMatrix<T, N, N>,
    dt: T,
    phi: &mut SMatrix<T, N, N>,
    q_d: &mut SMatrix<T, N, N>,
) {
    *phi = SMatrix::<T, N, N>::identity() + f * dt;
    *q_d = (*phi * w0 * phi.transpose() + w1) * (T::lit(0.5) * dt);
}

/// The inputs of the matrix-level discretizers, checked: `dt` finite and $\ge 0$, $F$
/// finite, $W$ finite, symmetric, with a non-negative diagonal.
fn checked_matrices<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w: &SMatrix<T, N, N>,
    dt: T,
) -> Result<(), Error> {
    Step::new(T::zero(), dt)?;
    ensure_finite(f, Quantity::TransitionMatrix)?;
    ensure_noise_covariance(w, Quantity::ProcessNoise)
}

/// The checked end of every discretizer: $Q_d$ symmetrized, both finite.
#[inline]
fn finished_matrices<T: Real, const N: usize>(
    phi: SMatrix<T, N, N>,
    q_d: &SMatrix<T, N, N>,
) -> Result<Pair<T, N>, Error> {
    let mut q_d = *q_d;
    finish_in_place(&phi, &mut q_d)?;
    Ok((phi, q_d))
}

/// [`finished_matrices`] in the caller's storage.
#[inline]
fn finish_in_place<T: Real, const N: usize>(
    phi: &SMatrix<T, N, N>,
    q_d: &mut SMatrix<T, N, N>,
) -> Result<(), Error> {
    ensure_finite_result(phi, Quantity::TransitionMatrix)?;
    // Symmetrizing an exactly symmetric matrix changes nothing ((a + a)/2 = a): skip it then.
    if !is_exactly_symmetric(q_d) {
        symmetrize_in_place(q_d);
    }
    ensure_finite_result(q_d, Quantity::ProcessNoise)
}

/// First-order discretization of a time-invariant $(F, W = G Q G^\mathsf{T})$ over `dt`,
/// on the matrices themselves (the guide's [discretization][]; see [`FirstOrder`]):
/// $$\Phi = I + F\\,dt,\qquad Q_d = W\\,dt.$$
///
/// ```
/// use nalgebra::Matrix2;
/// let f = Matrix2::new(0.0, 1.0, 0.0, 0.0);
/// let w = Matrix2::new(0.0, 0.0, 0.0, 0.5);
/// let (phi, q_d) = estim_core::first_order(&f, &w, 0.1)?;
/// assert_eq!(phi, Matrix2::new(1.0, 0.1, 0.0, 1.0));
/// assert_eq!(q_d, Matrix2::new(0.0, 0.0, 0.0, 0.05));
/// # Ok::<(), estim_core::Error>(())
/// ```
///
/// # Errors
/// [`Error::InvalidParameter`] for a negative or non-finite `dt`; [`Error::NonFinite`] for
/// $F$ ([`Quantity::TransitionMatrix`]) or $W$ ([`Quantity::ProcessNoise`]);
/// [`Error::NotSymmetric`] or [`Error::NegativeDiagonal`] for $W$;
/// [`Error::NonFiniteResult`] if $\Phi$ or $Q_d$ overflows.
///
/// [discretization]: crate::guide::discretization#three-discretizers
pub fn first_order<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w: &SMatrix<T, N, N>,
    dt: T,
) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error> {
    let (mut phi, mut q_d) = (SMatrix::zeros(), SMatrix::zeros());
    FirstOrder.frozen(f, w, dt, &mut phi, &mut q_d)?;
    Ok((phi, q_d))
}

/// The trapezoid rule of the notes for a time-invariant $(F, W = G Q G^\mathsf{T})$ over
/// `dt` (the guide's [discretization][]; see [`Trapezoid`]):
/// $$\Phi = I + F\\,dt,\qquad Q_d = \tfrac12\left(\Phi W \Phi^\mathsf{T} + W\right) dt.$$
///
/// # Errors
/// As [`first_order`].
///
/// [discretization]: crate::guide::discretization#three-discretizers
pub fn trapezoid<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w: &SMatrix<T, N, N>,
    dt: T,
) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error> {
    let (mut phi, mut q_d) = (SMatrix::zeros(), SMatrix::zeros());
    Trapezoid.frozen(f, w, dt, &mut phi, &mut q_d)?;
    Ok((phi, q_d))
}

/// Van Loan's exact discretization of a time-invariant $(F, W = G Q G^\mathsf{T})$ over
/// `dt`, on the matrices themselves (the guide's [discretization][]; see [`VanLoan`] for the
/// method):
/// $$\Phi = e^{F dt},\qquad Q_d = \int_0^{dt} e^{F s}\\, W\\, e^{F^\mathsf{T} s}\\, ds,$$
/// from the exponential of $\begin{bmatrix} -F & W \\\\ 0 & F^\mathsf{T}\end{bmatrix} dt$.
/// $Q_d$ is returned exactly symmetric.
///
/// ```
/// use nalgebra::Matrix2;
/// // The double integrator driven by white acceleration of density q.
/// let (dt, q) = (0.1_f64, 0.5);
/// let f = Matrix2::new(0.0, 1.0, 0.0, 0.0);
/// let w = Matrix2::new(0.0, 0.0, 0.0, q);
/// let (phi, q_d) = estim_core::van_loan(&f, &w, dt)?;
/// let exact = Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt) * q;
/// assert!((phi - Matrix2::new(1.0, dt, 0.0, 1.0)).abs().max() < 1e-15);
/// assert!((q_d - exact).abs().max() < 1e-15);
/// # Ok::<(), estim_core::Error>(())
/// ```
///
/// # Errors
/// As [`first_order`].
///
/// [discretization]: crate::guide::discretization#three-discretizers
pub fn van_loan<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w: &SMatrix<T, N, N>,
    dt: T,
) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error> {
    let (mut phi, mut q_d) = (SMatrix::zeros(), SMatrix::zeros());
    VanLoan.frozen(f, w, dt, &mut phi, &mut q_d)?;
    Ok((phi, q_d))
}

/// The step $h = dt / 2^d$ and the number $d$ of doublings that bring `norm` (a bound on
/// $\\|M\\|\_1$ for the step `dt`) within $\theta_{\max}$, so that the Padé approximant of the
/// block exponential needs no squaring (Higham 2005); $e^{M dt}$ is then $e^{M h}$ squared
/// $d$ times. Shared by Van Loan's $(\Phi, Q_d)$ and its input integral.
///
/// # Errors
/// [`Error::NonFiniteResult`] for a non-finite `norm` (an overflow of $F\\,dt$).
fn halved_step<T: Real>(norm: T, dt: T) -> Result<(T, u32), Error> {
    if !norm.is_finite() {
        return Err(Error::NonFiniteResult {
            quantity: Quantity::TransitionMatrix,
        });
    }
    let theta = max_theta::<T>();
    let half = T::lit(0.5);
    let (mut h, mut scaled, mut doublings) = (dt, norm, 0u32);
    while scaled > theta {
        h *= half;
        scaled *= half;
        doublings += 1;
    }
    Ok((h, doublings))
}

/// Van Loan's $(\Phi, Q_d)$ for constant $F$, $W$ over `dt`, with the doubling of
/// [`VanLoan`]'s documentation. $Q_d$ is returned exactly symmetric.
fn van_loan_unchecked<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w: &SMatrix<T, N, N>,
    dt: T,
) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error> {
    let (mut phi, mut q_d) = (SMatrix::zeros(), SMatrix::zeros());
    van_loan_into(f, w, dt, &mut phi, &mut q_d)?;
    Ok((phi, q_d))
}

/// [`van_loan_unchecked`] into the caller's storage.
fn van_loan_into<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    w: &SMatrix<T, N, N>,
    dt: T,
    phi: &mut SMatrix<T, N, N>,
    q_d: &mut SMatrix<T, N, N>,
) -> Result<(), Error> {
    // After the balancing of the coupling block, ‖M‖₁ ≤ 2 max(‖F‖₁, ‖Fᵀ‖₁) h; halve h until
    // that is within θ_max, so that the Padé approximant needs no squaring. Bounded: the
    // norm is finite (checked) and halves each pass.
    let norm = (f.abs().row_sum().max().max(f.abs().column_sum().max())) * dt * T::lit(2.0);
    let (h, doublings) = halved_step(norm, dt)?;
    // M = [−F h, W h; 0, Fᵀ h], built in its blocks (the numbers of −(F h), W h, Fᵀ h).
    let mut m = BlockUpperTriangular {
        top_left: *f,
        top_right: *w,
        bottom_right: SMatrix::zeros(),
    };
    m.top_left *= h;
    m.top_left.neg_mut();
    m.top_right *= h;
    f.transpose_to(&mut m.bottom_right);
    m.bottom_right *= h;
    // The inputs are finite; a non-finite block of M is an overflow of F·h or W·h.
    exponentiate_in_place(&mut m).map_err(|e| match e {
        Error::NonFinite { quantity, .. } => Error::NonFiniteResult { quantity },
        other => other,
    })?;
    m.bottom_right.transpose_to(phi);
    phi.mul_to(&m.top_right, q_d);
    symmetrize_in_place(q_d);
    // The doublings work in the blocks of M, no longer needed.
    let BlockUpperTriangular {
        top_left: product,
        top_right: next,
        bottom_right: phi_t,
    } = &mut m;
    for _ in 0..doublings {
        // Φ(2h) = Φ(h)², Q_d(2h) = Φ(h) Q_d(h) Φ(h)ᵀ + Q_d(h).
        phi.mul_to(q_d, product);
        phi.transpose_to(phi_t);
        product.mul_to(phi_t, next);
        *next += &*q_d;
        symmetrize_in_place(next);
        q_d.copy_from(next);
        phi.mul_to(&*phi, product);
        phi.copy_from(product);
    }
    Ok(())
}

/// [`FirstOrder`]'s $\Gamma = I\\,dt$.
fn first_order_input_integral<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    dt: T,
) -> Result<SMatrix<T, N, N>, Error> {
    Step::new(T::zero(), dt)?;
    ensure_finite(f, Quantity::TransitionMatrix)?;
    Ok(SMatrix::identity() * dt)
}

/// [`Trapezoid`]'s $\Gamma = \tfrac12(I + \Phi)\\,dt = (I + \tfrac12 F dt)\\,dt$.
fn trapezoid_input_integral<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    dt: T,
) -> Result<SMatrix<T, N, N>, Error> {
    Step::new(T::zero(), dt)?;
    ensure_finite(f, Quantity::TransitionMatrix)?;
    let gamma = (SMatrix::identity() + f * (T::lit(0.5) * dt)) * dt;
    ensure_finite_result(&gamma, Quantity::TransitionMatrix)?;
    Ok(gamma)
}

/// [`VanLoan`]'s exact $\Gamma = \int_0^{dt} e^{F\tau} d\tau$: the upper-right block of
/// $\exp\left(\begin{bmatrix}F & I\\\\ 0 & 0\end{bmatrix} h\right) =
/// \begin{bmatrix}\Phi(h) & \Gamma(h)\\\\ 0 & I\end{bmatrix}$ (Van Loan 1978, Theorem 1),
/// over $h = dt/2^k$ small enough for the Padé approximant to need no squaring, doubled $k$
/// times with the exact $\Gamma(2h) = \Gamma(h) + \Phi(h)\Gamma(h)$,
/// $\Phi(2h) = \Phi(h)^2$.
fn van_loan_input_integral<T: Real, const N: usize>(
    f: &SMatrix<T, N, N>,
    dt: T,
) -> Result<SMatrix<T, N, N>, Error> {
    Step::new(T::zero(), dt)?;
    ensure_finite(f, Quantity::TransitionMatrix)?;
    let one = T::one();
    let norm = f
        .abs()
        .row_sum()
        .max()
        .max(f.abs().column_sum().max())
        .max(one)
        * dt
        * T::lit(2.0);
    let (h, doublings) = halved_step(norm, dt)?;
    let m = BlockUpperTriangular {
        top_left: f * h,
        top_right: SMatrix::identity() * h,
        bottom_right: SMatrix::zeros(),
    };
    let e = expm_block_upper_triangular(&m).map_err(|e| match e {
        Error::NonFinite { quantity, .. } => Error::NonFiniteResult { quantity },
        other => other,
    })?;
    let mut phi = e.top_left;
    let mut gamma = e.top_right;
    for _ in 0..doublings {
        gamma += phi * gamma;
        phi *= phi;
    }
    ensure_finite_result(&gamma, Quantity::TransitionMatrix)?;
    Ok(gamma)
}

/// The discretization method as a run-time value (the guide's [discretization][]): one of
/// [`FirstOrder`], [`Trapezoid`] or [`VanLoan`], whose documentation gives the formulas. The
/// default is Van Loan, the exact method (the guide's [per-sample loop][]).
///
/// ```
/// use estim_core::prelude::*;
///
/// # fn main() -> Result<(), Error> {
/// // Gauss–Markov ḃ = −b/τ + w, Q = 2σ²/τ (the guide's chapter on discretization), started at its steady state σ².
/// let (tau, sigma, dt) = (6.0_f64, 0.07, 0.01);
/// let system = ContinuousLinearSystem::new(SMatrix::<f64, 1, 1>::new(-1.0 / tau))?;
/// let noise = ContinuousNoise::new(
///     SMatrix::<f64, 1, 1>::new(1.0),
///     SMatrix::<f64, 1, 1>::new(2.0 * sigma * sigma / tau),
/// )?;
/// let p0 = SMatrix::<f64, 1, 1>::new(sigma * sigma);
/// for method in Method::ALL {
///     let mut kf = KalmanFilter::new(Estimate::new(SVector::<f64, 1>::zeros(), p0)?)?;
///     kf.predict(&(&system, &noise, method), dt)?;
///     // Exact for Van Loan; first order and trapezoid are off by (dt/τ)² relative.
///     assert!((kf.covariance()[0] / p0[0] - 1.0).abs() < 1e-5);
/// }
/// # Ok(()) }
/// ```
///
/// [discretization]: crate::guide::discretization#three-discretizers
/// [per-sample loop]: crate::guide::aiding#the-per-sample-loop
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum Method {
    /// [`FirstOrder`]: $\Phi = I + F dt$, $Q_d = G Q G^\mathsf{T} dt$.
    FirstOrder,
    /// [`Trapezoid`]: $\Phi = I + F dt$, $Q_d = \tfrac12(\Phi G Q G^\mathsf{T}\Phi^\mathsf{T} +
    /// G Q G^\mathsf{T})\\,dt$.
    Trapezoid,
    /// [`VanLoan`]: $\Phi = e^{F dt}$, $Q_d = \int_0^{dt} e^{Fs} G Q G^\mathsf{T}
    /// e^{F^\mathsf{T}s} ds$.
    #[default]
    VanLoan,
}

impl Method {
    /// The three methods, cheapest first.
    pub const ALL: [Method; 3] = [Method::FirstOrder, Method::Trapezoid, Method::VanLoan];

    /// A short name: `"first-order"`, `"trapezoid"` or `"van-loan"`.
    pub const fn name(self) -> &'static str {
        match self {
            Method::FirstOrder => "first-order",
            Method::Trapezoid => "trapezoid",
            Method::VanLoan => "van-loan",
        }
    }
}

impl From<FirstOrder> for Method {
    fn from(_: FirstOrder) -> Self {
        Method::FirstOrder
    }
}

impl From<Trapezoid> for Method {
    fn from(_: Trapezoid) -> Self {
        Method::Trapezoid
    }
}

impl From<VanLoan> for Method {
    fn from(_: VanLoan) -> Self {
        Method::VanLoan
    }
}

impl<T: Real> Discretizer<T> for Method {
    #[inline]
    fn linearized<S, Q, U, const N: usize>(
        &self,
        system: &S,
        noise: &Q,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<(SMatrix<T, N, N>, SMatrix<T, N, N>), Error>
    where
        S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
        Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous> + ?Sized,
    {
        match self {
            Method::FirstOrder => FirstOrder.linearized(system, noise, x, u, step),
            Method::Trapezoid => Trapezoid.linearized(system, noise, x, u, step),
            Method::VanLoan => VanLoan.linearized(system, noise, x, u, step),
        }
    }

    #[inline]
    fn frozen<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        w: &SMatrix<T, N, N>,
        dt: T,
        transition: &mut SMatrix<T, N, N>,
        noise: &mut SMatrix<T, N, N>,
    ) -> Result<(), Error> {
        match self {
            Method::FirstOrder => FirstOrder.frozen(f, w, dt, transition, noise),
            Method::Trapezoid => Trapezoid.frozen(f, w, dt, transition, noise),
            Method::VanLoan => VanLoan.frozen(f, w, dt, transition, noise),
        }
    }

    #[inline]
    fn input_integral<const N: usize>(
        &self,
        f: &SMatrix<T, N, N>,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, Error> {
        match self {
            Method::FirstOrder => first_order_input_integral(f, dt),
            Method::Trapezoid => trapezoid_input_integral(f, dt),
            Method::VanLoan => van_loan_input_integral(f, dt),
        }
    }
}

/// The mean of a continuous model at the end of `step` from `x` (the guide's
/// [nonlinear continuous models][], [declared linearity][]), for a point that needs no $\Phi$ and
/// $Q_d$ of its own (a sigma point, the truth): $\Phi x$ for a [`Linearity::Linear`] model,
/// $\Phi x + \Gamma b$ for an affine one, the [`rk4`](crate::rk4) solution otherwise, with the
/// discretizer's substeps for the Jacobian at `x`.
///
/// [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
/// [declared linearity]: crate::guide::models#declared-linearity
fn continuous_mean<T, const N: usize, S, Q, D, U>(
    system: &S,
    noise: &Q,
    method: &D,
    x: &SVector<T, N>,
    u: &U,
    step: Step<T>,
) -> Result<SVector<T, N>, Error>
where
    T: Real,
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous>,
    Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous>,
    D: Discretizer<T>,
{
    match system.linearity() {
        Linearity::Linear | Linearity::Affine => {
            Ok(method.discretize(system, noise, x, u, step)?.state)
        }
        Linearity::Nonlinear => {
            let step = checked(step)?;
            let f = system_matrix(system, x, u, step, step.t)?;
            let substeps = method.integration().substep_count(&f, step.dt)?;
            rk4(system, x, u, step, substeps)
        }
    }
}

/// A continuous model and a discretizer, as one [`ProcessModel`] that discretizes at every
/// predict (the guide's [discretization][], [nonlinear continuous models][]):
/// [`Discretizer::discretize`] for the step's own `t`, `dt` and input, so the time step may vary
/// and the model may be time-varying or nonlinear (its mean is then integrated). A sigma point's
/// mean is integrated on its own ([`rk4`](crate::rk4); $\Phi X_i$ for a linear model), $Q_d$ is the
/// discretizer's at the mean. For a constant `dt` and a linear model, use [`Discretized`] to
/// compute $\Phi$ and $Q_d$ once.
///
/// [discretization]: crate::guide::discretization#three-discretizers
/// [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
impl<T: Real, const N: usize, U, S, Q, D> ProcessModel<T, N, SVector<T, N>, U> for (S, Q, D)
where
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous>,
    Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous>,
    D: Discretizer<T>,
{
    #[inline]
    fn linearity(&self) -> Linearity {
        self.0.linearity()
    }

    fn propagate(&self, x: &SVector<T, N>, u: &U, step: Step<T>) -> Result<SVector<T, N>, Error> {
        continuous_mean(&self.0, &self.1, &self.2, x, u, step)
    }

    fn process_noise(
        &self,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        Ok(self
            .2
            .discretize(&self.0, &self.1, x, u, step)?
            .process_noise)
    }
}

impl<T: Real, const N: usize, U, S, Q, D> ProcessJacobian<T, N, SVector<T, N>, U> for (S, Q, D)
where
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous>,
    Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous>,
    D: Discretizer<T>,
{
    #[inline]
    fn discrete_step(
        &self,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<DiscreteStep<'_, T, N>, Error> {
        self.2.discretize(&self.0, &self.1, x, u, step)
    }
}

/// A continuous model discretized once for a fixed step `dt` (the guide's [discretization][],
/// [per-sample loop][] "computed once"): a [`ProcessModel`] whose predict with that `dt` costs one
/// product $\hat x^- = \Phi \hat x^+$ (plus $\Gamma b$ for an affine model) and no exponential.
///
/// $\Phi$, $Q_d$ (and for an affine model $\Gamma$) are computed by the discretizer in
/// [`new`](Self::new), with the models evaluated once, at $t = 0$, $x = 0$ and the input
/// `U::default()`: this is meant for **time-invariant** models declared
/// [`Linearity::Linear`] or [`Linearity::Affine`] whose noise does not depend on the input,
/// for which that is exact. A predict whose `dt` equals the stored one (bit for bit) reuses
/// them; any other `dt` is discretized afresh for that step (at the step's `t`,
/// [`Discretizer::discretize`]), without error and without replacing the stored pair.
///
/// A nonlinear system has no pair to reuse: every predict is discretized afresh, its mean
/// integrated (the guide's [nonlinear continuous models][]), as the triple
/// `(system, noise, method)` does ([`reuses_stored`](Self::reuses_stored) is then `false`).
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `S`: the continuous system, a [`SystemJacobian`].
/// - `Q`: the continuous [`NoiseModel`].
/// - `D`: the [`Discretizer`], by default the run-time [`Method`].
/// - `U`: the known input of a step (`()` by default: none).
///
/// [discretization]: crate::guide::discretization#three-discretizers
/// [per-sample loop]: crate::guide::aiding#the-per-sample-loop
/// [nonlinear continuous models]: crate::guide::discretization#nonlinear-continuous-models
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretized<T: Real, const N: usize, S, Q, D = Method, U = ()> {
    system: S,
    noise: Q,
    method: D,
    dt: T,
    transition_matrix: SMatrix<T, N, N>,
    process_noise: SMatrix<T, N, N>,
    /// $\Gamma$ for an affine model (zero otherwise).
    input_integral: SMatrix<T, N, N>,
    /// The declared linearity at construction.
    linearity: Linearity,
    input: core::marker::PhantomData<fn(&U)>,
}

impl<T: Real, const N: usize, S, Q, D, U> Discretized<T, N, S, Q, D, U>
where
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous>,
    Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous>,
    D: Discretizer<T>,
    U: Default,
{
    /// Discretizes `(system, noise)` with `method` for the step `dt` and stores
    /// $(\Phi, Q_d)$ (and $\Gamma$ for an affine system).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `dt` unless $0 < dt < \infty$; any error of the
    /// discretizer ([`Discretizer::linearized`] at $x = 0$, $t = 0$, $u$ = `U::default()`).
    pub fn new(system: S, noise: Q, method: D, dt: T) -> Result<Self, Error> {
        if !dt.is_finite() || dt <= T::zero() {
            return Err(Error::InvalidParameter {
                name: "dt",
                value: dt.to_f64(),
                requirement: "finite and > 0",
            });
        }
        let step = Step::new(T::zero(), dt)?;
        let zero = SVector::zeros();
        let input = U::default();
        let linearity = system.linearity();
        let (transition_matrix, process_noise) =
            method.linearized(&system, &noise, &zero, &input, step)?;
        let input_integral = if linearity == Linearity::Affine {
            let f = system_matrix(&system, &zero, &input, step, dt * T::lit(0.5))?;
            method.input_integral(&f, dt)?
        } else {
            SMatrix::zeros()
        };
        Ok(Self {
            system,
            noise,
            method,
            dt,
            transition_matrix,
            process_noise,
            input_integral,
            linearity,
            input: core::marker::PhantomData,
        })
    }
}

impl<T: Real, const N: usize, S, Q, D, U> Discretized<T, N, S, Q, D, U> {
    /// `true` if a predict of step [`dt`](Self::dt) reuses the stored pair: the system
    /// declares itself linear or affine. `false` for a nonlinear system, which is
    /// discretized afresh at every predict.
    pub fn reuses_stored(&self) -> bool {
        self.linearity.is_linear_in_state()
    }

    /// The step `dt` the stored pair is for.
    pub fn dt(&self) -> T {
        self.dt
    }

    /// The stored $\Phi$.
    pub fn transition_matrix(&self) -> &SMatrix<T, N, N> {
        &self.transition_matrix
    }

    /// The stored $Q_d$ (exactly symmetric).
    pub fn process_noise(&self) -> &SMatrix<T, N, N> {
        &self.process_noise
    }

    /// The stored $\Gamma = \int_0^{dt} e^{F\tau} d\tau$ of an affine system (zero for
    /// any other), [`Discretizer::input_integral`].
    pub fn input_integral(&self) -> &SMatrix<T, N, N> {
        &self.input_integral
    }

    /// The continuous system.
    pub fn system(&self) -> &S {
        &self.system
    }

    /// The continuous noise.
    pub fn noise(&self) -> &Q {
        &self.noise
    }

    /// The discretizer.
    pub fn method(&self) -> &D {
        &self.method
    }
}

impl<T: Real, const N: usize, S, Q, D, U> Discretized<T, N, S, Q, D, U>
where
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous>,
    Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous>,
    D: Discretizer<T>,
{
    /// The stored mean at the stored `dt`: $\Phi x$, or $\Phi x + \Gamma b$ for an affine
    /// system; `None` when the stored pair does not apply.
    #[inline]
    fn stored_mean(
        &self,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Option<Result<SVector<T, N>, Error>> {
        if step.dt != self.dt {
            return None;
        }
        let mean = match self.linearity {
            Linearity::Linear => {
                let state = self.transition_matrix * x;
                ensure_finite_result(&state, Quantity::State).map(|()| state)
            }
            Linearity::Affine => (|| {
                let mid = step.t + step.dt * T::lit(0.5);
                let at = Step {
                    t: mid,
                    dt: step.dt,
                };
                let f = system_matrix(&self.system, x, u, step, mid)?;
                let derivative = self.system.dynamics(x, u, at)?;
                ensure_finite_result(&derivative, Quantity::State)?;
                let state = self.transition_matrix * x + self.input_integral * (derivative - f * x);
                ensure_finite_result(&state, Quantity::State)?;
                Ok(state)
            })(),
            Linearity::Nonlinear => return None,
        };
        Some(mean)
    }
}

impl<T: Real, const N: usize, S, Q, D, U> ProcessModel<T, N, SVector<T, N>, U>
    for Discretized<T, N, S, Q, D, U>
where
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous>,
    Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous>,
    D: Discretizer<T>,
{
    #[inline]
    fn linearity(&self) -> Linearity {
        self.linearity
    }

    fn propagate(&self, x: &SVector<T, N>, u: &U, step: Step<T>) -> Result<SVector<T, N>, Error> {
        match self.stored_mean(x, u, step) {
            Some(mean) => mean,
            None => continuous_mean(&self.system, &self.noise, &self.method, x, u, step),
        }
    }

    fn process_noise(
        &self,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        if self.reuses_stored() && step.dt == self.dt {
            return Ok(Lent::Borrowed(&self.process_noise));
        }
        Ok(self
            .method
            .discretize(&self.system, &self.noise, x, u, step)?
            .process_noise)
    }
}

impl<T: Real, const N: usize, S, Q, D, U> ProcessJacobian<T, N, SVector<T, N>, U>
    for Discretized<T, N, S, Q, D, U>
where
    S: SystemJacobian<T, N, SVector<T, N>, U, Domain = Continuous>,
    Q: NoiseModel<T, N, SVector<T, N>, U, Domain = Continuous>,
    D: Discretizer<T>,
{
    /// The stored $(\Phi \hat x, \Phi, Q_d)$ when `step.dt` equals
    /// [`dt`](Discretized::dt) and the system is linear (or affine: $\Phi\hat x + \Gamma b$),
    /// lent (no copy); otherwise the discretizer's result for `step`
    /// ([`Discretizer::discretize`]).
    #[inline]
    fn discrete_step(
        &self,
        x: &SVector<T, N>,
        u: &U,
        step: Step<T>,
    ) -> Result<DiscreteStep<'_, T, N>, Error> {
        match self.stored_mean(x, u, step) {
            Some(mean) => Ok(DiscreteStep::lent(
                mean?,
                &self.transition_matrix,
                &self.process_noise,
            )),
            None => self
                .method
                .discretize(&self.system, &self.noise, x, u, step),
        }
    }
}

/// A noise intensity $W$ given as a matrix, time-invariant, lent to
/// [`Discretizer::linearized`] by [`Discretizer::frozen`]'s provided method.
struct Intensity<'a, T: Real, const N: usize>(&'a SMatrix<T, N, N>);

impl<T: Real, const N: usize> NoiseModel<T, N> for Intensity<'_, T, N> {
    type Domain = Continuous;
    #[inline]
    fn covariance(
        &self,
        _x: &SVector<T, N>,
        _u: &(),
        _step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, N, N>>, Error> {
        Ok(Lent::Borrowed(self.0))
    }
}

/// Whether `a` equals its transpose entry for entry.
#[inline]
fn is_exactly_symmetric<T: Real, const N: usize>(a: &SMatrix<T, N, N>) -> bool {
    let mut symmetric = true;
    for j in 0..N {
        for i in (j + 1)..N {
            symmetric &= a[(i, j)] == a[(j, i)];
        }
    }
    symmetric
}
