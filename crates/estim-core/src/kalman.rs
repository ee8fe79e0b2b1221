//! The Kalman filter of the guide's [Kalman filter loop][], in any covariance form of
//! [covariance forms][].
//!
//! [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
//! [covariance forms]: crate::guide::kalman_filter#three-covariance-forms

use crate::covariance::{
    CovarianceFactor, CovarianceForm, Decorrelation, DenseFactor, FormKind, Joseph,
};
use crate::estimate::ensure_state_finite;
use crate::linalg::{Ldlt, ensure_finite, ensure_noise_covariance, is_finite, selected_states};
use crate::{
    DiscreteStep, Error, Estimate, Lent, Manifold, MeasurementJacobian, ProcessJacobian, Quantity,
    Real, Step,
};
use nalgebra::{SMatrix, SVector};

mod iterated;
pub use iterated::{IteratedUpdate, Iteration};

/// What an update tells about its measurement: the innovation, its covariance and the NIS
/// (the guide's [Kalman filter loop][]), for gating and consistency checks.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `M`: the measurement dimension.
///
/// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation<T: Real, const M: usize> {
    /// $\nu = z - h(\hat x^-)$ ($z - H\hat x^-$ for a linear model).
    pub residual: SVector<T, M>,
    /// $S = H P^- H^\mathsf{T} + R$ (exactly symmetric).
    pub covariance: SMatrix<T, M, M>,
    /// $\mathrm{NIS} = \nu^\mathsf{T} S^{-1} \nu \ge 0$, χ² with `M` degrees of freedom for
    /// a consistent filter.
    pub nis: T,
}

/// The result of [`update_gaussian`] and [`KalmanFilter::posterior`]: the posterior, the
/// gain that produced it and the innovation.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `M`: the measurement dimension.
/// - `X`: the state's type ([`Manifold`]; a vector by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Posterior<T: Real, const N: usize, const M: usize, X: Manifold<T, N> = SVector<T, N>> {
    /// $\hat x^+$.
    pub state: X,
    /// $P^+$ (exactly symmetric).
    pub covariance: SMatrix<T, N, N>,
    /// The gain $K = P^- H^\mathsf{T} S^{-1}$.
    pub gain: SMatrix<T, N, M>,
    /// $\nu$, $S$ and the NIS.
    pub innovation: Innovation<T, M>,
}

/// The measurement update of a Gaussian $(\hat x^-, P^-)$ with residual $\nu$, Jacobian
/// $H$ and noise $R$ (the guide's [Kalman filter loop][] steps 2–4), for a filter of a new kind
/// built on the library: the Joseph form evaluated as written,
/// $$K = P^- H^\mathsf{T} S^{-1},\quad S = H P^- H^\mathsf{T} + R,\quad
///   \hat x^+ = \hat x^- + K \nu,\quad
///   P^+ = (I - KH) P^- (I - KH)^\mathsf{T} + K R K^\mathsf{T},$$
/// exactly what [`KalmanFilter::update`] computes in the [`Joseph`] form.
///
/// # Errors
/// As [`KalmanFilter::update`]: non-finite inputs, $R$ not a covariance,
/// [`Error::NotPositiveDefinite`] for $S$ or $P^+$, [`Error::NonFiniteResult`].
///
/// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
pub fn update_gaussian<T: Real, const N: usize, const M: usize>(
    x: &SVector<T, N>,
    p: &SMatrix<T, N, N>,
    residual: &SVector<T, M>,
    h: &SMatrix<T, M, N>,
    r: &SMatrix<T, M, M>,
) -> Result<Posterior<T, N, M>, Error> {
    let prior = KalmanFilter::new(Estimate::new(*x, *p)?)?;
    let mut filter = prior;
    let lent = Linearized {
        residual: *residual,
        h: Lent::Borrowed(h),
        r: Lent::Borrowed(r),
        selected: selected_states(h),
        decorrelation: None,
    };
    check_linearized(&lent)?;
    let innovation = filter.commit_update(&lent)?;
    Ok(Posterior {
        state: filter.state,
        covariance: filter.factor.covariance(),
        gain: gain_of(&prior.factor.covariance(), h, &innovation.covariance)?,
        innovation,
    })
}

/// The Kalman filter of the guide's [Kalman filter loop][], its covariance kept in the form `F` of
/// the guide's [covariance forms][].
///
/// - [`predict`](Self::predict): $\hat x^-\_{k+1} = f(\hat x^+\_k)$ ($= \Phi_k \hat x^+\_k$),
///   $P^-\_{k+1} = \Phi_k P^+\_k \Phi_k^\mathsf{T} + Q_k$ (step 1).
/// - [`update`](Self::update): gain, estimate and covariance (steps 2–4).
///
/// A step without a measurement is a predict alone. The time step may change from one
/// predict to the next: a continuous-time model discretized per step
/// ([`Discretized`](crate::Discretized))
/// follows it, while a discrete model ([`DiscreteLinearSystem`](crate::DiscreteLinearSystem),
/// [`DiscreteNoise`](crate::DiscreteNoise)) is one
/// fixed step whatever `dt` — the filter's time advances by `dt`, its $\Phi$ and $Q_d$ do
/// not. With a nonlinear [`ProcessJacobian`] or [`MeasurementJacobian`] the same
/// two calls are the extended Kalman filter: the models supply $f$, $h$ and their Jacobians.
///
/// The covariance form is a type: [`KalmanFilter::new`] makes the default [`Joseph`] form,
/// [`KalmanFilter::with_form`] any of them —
///
/// ```
/// use estim_core::prelude::*;
/// use estim_core::{SquareRoot, Ud};
/// use nalgebra::{Matrix2, Vector2};
///
/// # fn main() -> Result<(), Error> {
/// let prior = Estimate::new(Vector2::zeros(), Matrix2::identity() * 1e12)?;
/// let joseph = KalmanFilter::new(prior)?;
/// let ud = KalmanFilter::with_form(Ud, prior)?;
/// let sqrt: KalmanFilter<f64, 2, SquareRoot> = KalmanFilter::with_form(SquareRoot, prior)?;
/// assert_eq!(joseph.covariance(), ud.covariance());
/// assert!((sqrt.covariance() - joseph.covariance()).abs().max() < 1e-3);
/// # Ok(()) }
/// ```
///
/// Every input a step is handed is checked first: the measurement and $h(\hat x)$ finite,
/// $\Phi$ and $H$ finite, $Q_d$ and $R$ finite, symmetric and with a non-negative diagonal,
/// the time $t + dt$ finite. Every step that returns `Ok` leaves a covariance that is
/// positive definite (proved by a factorization or by the form's pivots); every failed call
/// returns [`Error`] and leaves the filter bit-for-bit unchanged. Nothing allocates.
///
/// # Generic parameters
/// - `T`: the scalar, `f64` or `f32`.
/// - `N`: the state dimension.
/// - `F`: the [`CovarianceForm`]: [`Joseph`] (the default), [`Ud`](crate::Ud) or
///   [`SquareRoot`](crate::SquareRoot).
/// - `X`: the state's type, a [`Manifold`] of dimension `N` (the guide's [states on manifolds][]):
///   [`SVector`] (the default), or a state that is not a vector — a unit quaternion, a pose — whose
///   updates are applied as $\hat x^+ = \hat x^- \boxplus \mu$, $\mu = K\nu$, and whose
///   covariance is that of the error in the tangent space at the estimate: after the update
///   it is reset from the tangent space at $\hat x^-$ to the one at $\hat x^+$,
///   $P^+ \leftarrow J(\mu) P^+ J(\mu)^\mathsf{T}$ with $J$ the state's
///   [`Manifold::plus_jacobian`] ($J_r(\mu)$ for a rotation), applied to the form's factor
///   in the form's way (every form keeps its guarantee). Vectors take the plain path, with
///   the same bits as $\hat x + K\nu$ and no reset.
///
/// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
/// [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
/// [states on manifolds]: crate::guide::sigma_points#states-on-manifolds
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanFilter<
    T: Real,
    const N: usize,
    F: CovarianceForm = Joseph,
    X: Manifold<T, N> = SVector<T, N>,
> {
    state: X,
    factor: F::Factor<T, N>,
    time: T,
}

impl<T: Real, const N: usize, X: Manifold<T, N>> KalmanFilter<T, N, Joseph, X> {
    /// A filter in the [`Joseph`] form starting from the validated estimate
    /// $(\hat x_0, P_0)$ at time 0.
    pub fn new(initial: Estimate<T, N, X>) -> Result<Self, Error> {
        Ok(Self {
            state: initial.state,
            factor: DenseFactor::from_validated(initial.covariance),
            time: T::zero(),
        })
    }

    /// A filter in the [`Joseph`] form starting from $(\hat x_0, P_0)$ at time `t0`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `t0` is not finite.
    pub fn with_time(initial: Estimate<T, N, X>, t0: T) -> Result<Self, Error> {
        let mut filter = Self::new(initial)?;
        filter.set_time(t0)?;
        Ok(filter)
    }
}

impl<T: Real, const N: usize, F: CovarianceForm, X: Manifold<T, N>> KalmanFilter<T, N, F, X> {
    /// A filter in the covariance form `form` ([`Joseph`], [`Ud`](crate::Ud) or
    /// [`SquareRoot`](crate::SquareRoot)) starting from $(\hat x_0, P_0)$ at time 0.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] if $P_0$ cannot be factored in that form (singular
    /// to working precision).
    pub fn with_form(form: F, initial: Estimate<T, N, X>) -> Result<Self, Error> {
        let _ = form;
        Ok(Self {
            state: initial.state,
            factor: F::Factor::from_covariance(&initial.covariance)?,
            time: T::zero(),
        })
    }

    /// The current estimate $(\hat x, P)$, $P$ reconstructed from the form's factor
    /// (exactly symmetric).
    #[inline]
    pub fn estimate(&self) -> Estimate<T, N, X> {
        Estimate {
            state: self.state,
            covariance: self.factor.covariance(),
        }
    }

    /// The current state estimate $\hat x$.
    #[inline]
    pub fn state(&self) -> &X {
        &self.state
    }

    /// The current covariance $P$ (exactly symmetric), reconstructed from the form's factor
    /// ($O(n^3)$ for the factored forms; the [`Joseph`] form stores it).
    #[inline]
    pub fn covariance(&self) -> SMatrix<T, N, N> {
        self.factor.covariance()
    }

    /// The standard deviations $\sigma_i = \sqrt{P_{ii}}$, from the factor ($O(n^2)$).
    #[inline]
    pub fn std_devs(&self) -> SVector<T, N> {
        self.factor.variances().map(|v| v.sqrt())
    }

    /// The covariance as the form stores it: [`DenseFactor`], [`UdFactor`](crate::UdFactor) or
    /// [`CholeskyFactor`](crate::CholeskyFactor).
    #[inline]
    pub fn factor(&self) -> &F::Factor<T, N> {
        &self.factor
    }

    /// The covariance form, as a value.
    #[inline]
    pub fn form(&self) -> FormKind {
        F::KIND
    }

    /// The time of the current estimate: `t0` plus the sum of the predicted steps.
    #[inline]
    pub fn time(&self) -> T {
        self.time
    }

    /// Sets the time of the current estimate (a filter restarted at a recording's first
    /// sample, say).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `t` is not finite; the filter is unchanged.
    pub fn set_time(&mut self, t: T) -> Result<(), Error> {
        Step::new(t, T::zero())?;
        self.time = t;
        Ok(())
    }

    /// Replaces the estimate (after a reset, or for closed-loop error-state filters).
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] if the covariance cannot be factored in this form;
    /// the filter is then unchanged.
    pub fn set_estimate(&mut self, estimate: Estimate<T, N, X>) -> Result<(), Error> {
        self.factor = F::Factor::from_covariance(&estimate.covariance)?;
        self.state = estimate.state;
        Ok(())
    }

    /// Replaces the state estimate, keeping $P$ (the reset of a closed-loop error-state
    /// filter, the guide's [three approaches][]).
    ///
    /// # Errors
    /// [`Error::NonFinite`] if `state` is not finite; the filter is unchanged.
    ///
    /// [three approaches]: crate::guide::aiding#three-approaches
    pub fn set_state(&mut self, state: X) -> Result<(), Error> {
        ensure_state_finite(&state, Quantity::State)?;
        self.state = state;
        Ok(())
    }

    /// Projects ahead over `dt` (the guide's [Kalman filter loop][] step 1):
    /// $\hat x^- = f(\hat x^+)$, $P^- = \Phi P^+ \Phi^\mathsf{T} + Q_d$, in the form's way.
    /// A model that stores $\Phi$ and $Q_d$ lends them ([`DiscreteStep::lent`]), so they are
    /// not copied. It is [`predict_step`](Self::predict_step) with the step dropped: one path.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a negative or non-finite `dt`;
    /// [`Error::NonFiniteResult`] for [`Quantity::Time`] if $t + dt$ overflows; any error of
    /// the process model; [`Error::NonFinite`] for a non-finite $\Phi$ or $Q_d$,
    /// [`Error::NegativeDiagonal`] or [`Error::NotSymmetric`] for $Q_d$;
    /// [`Error::NonFiniteResult`] if the prediction overflows; [`Error::NotPositiveDefinite`]
    /// if $P^-$ is not positive definite (for [`Quantity::ProcessNoise`] when an indefinite
    /// $Q_d$ is the cause). The filter is then unchanged.
    ///
    /// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
    #[inline]
    pub fn predict<P: ProcessJacobian<T, N, X> + ?Sized>(
        &mut self,
        process: &P,
        dt: T,
    ) -> Result<(), Error> {
        self.predict_step_with(process, &(), dt).map(|_| ())
    }

    /// [`predict`](Self::predict) with the known input `u` of the step (the guide's
    /// [known inputs][]): $\hat x^- = f(\hat x, u)$,
    /// $P^- = \Phi P \Phi^\mathsf{T} + Q_d(\hat x, u)$. `predict(process, dt)` is
    /// `predict_with(process, &(), dt)`.
    ///
    /// # Errors
    /// As [`predict`](Self::predict); the filter is then unchanged.
    ///
    /// [known inputs]: crate::guide::models#known-inputs
    #[inline]
    pub fn predict_with<P: ProcessJacobian<T, N, X, U> + ?Sized, U>(
        &mut self,
        process: &P,
        u: &U,
        dt: T,
    ) -> Result<(), Error> {
        self.predict_step_with(process, u, dt).map(|_| ())
    }

    /// As [`predict`](Self::predict), returning the [`DiscreteStep`] it applied
    /// ($f(\hat x)$, $\Phi$, $Q_d$): what a smoother or a user's own bookkeeping records.
    ///
    /// # Errors
    /// As [`predict`](Self::predict); the filter is then unchanged.
    #[inline]
    pub fn predict_step<'p, P: ProcessJacobian<T, N, X> + ?Sized>(
        &mut self,
        process: &'p P,
        dt: T,
    ) -> Result<DiscreteStep<'p, T, N, X>, Error> {
        self.predict_step_with(process, &(), dt)
    }

    /// [`predict_step`](Self::predict_step) with the known input `u` of the step.
    ///
    /// # Errors
    /// As [`predict`](Self::predict); the filter is then unchanged.
    // Always inlined: where the step is dropped ([`predict`](Self::predict)), the copy of
    // it into the caller's frame goes with it (measured 64 instructions per f32 predict
    // at n = 6, where the compiler had not inlined it).
    #[inline(always)]
    pub fn predict_step_with<'p, P: ProcessJacobian<T, N, X, U> + ?Sized, U>(
        &mut self,
        process: &'p P,
        u: &U,
        dt: T,
    ) -> Result<DiscreteStep<'p, T, N, X>, Error> {
        let (step, end) = Step::advance(self.time, dt)?;
        let d = process.discrete_step(&self.state, u, step)?;
        self.commit_predict(&d.state, &d.transition_matrix, &d.process_noise, end)?;
        Ok(d)
    }

    /// [`predict`](Self::predict) with the step's linearization already computed by the
    /// caller: $\hat x^-$ = `state`, $P^- = \Phi P \Phi^\mathsf{T} + Q_d$ with
    /// $\Phi$ = `transition_matrix` and $Q_d$ = `process_noise`, over `dt` (the guide's
    /// [Kalman filter loop][] step 1). For a caller that computes $(\hat x^-, \Phi, Q_d)$ into
    /// its own storage (the aiding loop of `estim_nav`, which linearizes about a nominal
    /// solution): nothing is copied, and the checks and the form's time update are
    /// [`predict`](Self::predict)'s.
    ///
    /// # Errors
    /// As [`predict`](Self::predict) (the process model's own errors aside); the filter is
    /// then unchanged.
    ///
    /// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
    #[inline]
    pub fn predict_linearized(
        &mut self,
        state: &X,
        transition_matrix: &SMatrix<T, N, N>,
        process_noise: &SMatrix<T, N, N>,
        dt: T,
    ) -> Result<(), Error> {
        let (_, end) = Step::advance(self.time, dt)?;
        self.commit_predict(state, transition_matrix, process_noise, end)
    }

    /// The one route of every predict: the model's step checked, handed to the form, and
    /// committed with the time only if the form accepts its result.
    #[inline(always)]
    fn commit_predict(
        &mut self,
        state: &X,
        phi: &SMatrix<T, N, N>,
        q: &SMatrix<T, N, N>,
        end: T,
    ) -> Result<(), Error> {
        // Q_d is checked by the form, once per distinct Q_d (with its factorization).
        ensure_finite(phi, Quantity::TransitionMatrix)?;
        match state.as_vector() {
            // A vector: the form checks the mean with its own result.
            Some(v) => self.factor.predict(v, phi, q)?,
            None => {
                if !state.is_finite() {
                    return Err(Error::NonFiniteResult {
                        quantity: Quantity::State,
                    });
                }
                self.factor.predict(&SVector::zeros(), phi, q)?;
            }
        }
        self.state = *state;
        self.time = end;
        Ok(())
    }

    /// The innovation of measurement `z` against the current estimate, without updating:
    /// $\nu$, $S = H P H^\mathsf{T} + R$ and the NIS, for gating before
    /// [`update`](Self::update). Stops after the factorization of $S$.
    ///
    /// # Errors
    /// As [`update`](Self::update), but for $P^+$.
    pub fn innovation<H, const M: usize>(
        &self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementJacobian<T, N, M, X> + ?Sized,
    {
        let lin = self.linearize(model, Some(z))?;
        let covariance = self.factor.innovation_covariance(&lin.h, &lin.r);
        let factor = Ldlt::new(&covariance, Quantity::InnovationCovariance)?;
        let nis = factor.inverse_quadratic_form(&lin.residual);
        if !is_finite(nis) {
            return Err(Error::NonFiniteResult {
                quantity: Quantity::NormalizedInnovation,
            });
        }
        Ok(Innovation {
            residual: lin.residual,
            covariance,
            nis,
        })
    }

    /// The gain $K = P^- H^\mathsf{T} S^{-1}$ of a measurement of `model` now (with $P^-$
    /// reconstructed from the factor).
    ///
    /// # Errors
    /// As [`update`](Self::update) for $H$ and $R$; [`Error::NotPositiveDefinite`] when $S$
    /// cannot be factorized.
    pub fn gain<H, const M: usize>(&self, model: &H) -> Result<SMatrix<T, N, M>, Error>
    where
        H: MeasurementJacobian<T, N, M, X> + ?Sized,
    {
        let lin = self.linearize(model, None)?;
        let s = self.factor.innovation_covariance(&lin.h, &lin.r);
        gain_of(&self.factor.covariance(), &lin.h, &s)
    }

    /// Incorporates measurement `z` (the guide's [Kalman filter loop][] steps 2–4) and returns its
    /// [`Innovation`]. On a manifold (the guide's [states on manifolds][]):
    /// $\hat x^+ = \hat x^- \boxplus \mu$, $\mu = K\nu$, then the covariance reset
    /// $P^+ \leftarrow J(\mu) P^+ J(\mu)^\mathsf{T}$ ([`Manifold::plus_jacobian`]; see the type's
    /// generic parameter `X`).
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite `z`, $h(\hat x)$, $H$ or $R$;
    /// [`Error::NegativeDiagonal`] or [`Error::NotSymmetric`] for $R$;
    /// [`Error::InvalidParameter`] for a selector naming a state `≥ N`;
    /// [`Error::NotPositiveDefinite`] when $S$ cannot be factorized (singular to working
    /// precision) or $P^+$ (after the reset, on a manifold) is not positive definite;
    /// [`Error::NonFiniteResult`] when $\hat x^+$, $P^+$ or the NIS overflows. The filter is
    /// then unchanged.
    ///
    /// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
    /// [states on manifolds]: crate::guide::sigma_points#states-on-manifolds
    #[inline]
    pub fn update<H, const M: usize>(
        &mut self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementJacobian<T, N, M, X> + ?Sized,
    {
        let lin = self.linearize(model, Some(z))?;
        self.commit_update(&lin)
    }

    /// [`update`](Self::update) behind a χ² gate (the guide's [Kalman filter loop][]): `z` is
    /// incorporated only if its $\mathrm{NIS} = \nu^\mathsf{T} S^{-1} \nu$ is at most the gate's
    /// threshold $\chi^2_M(p)$, and returns its [`Innovation`] as `update` does.
    ///
    /// The update is computed once, as `update` computes it (one $S$, one factorization),
    /// and the gate judges the NIS it reports; a rejected update is undone from a copy of the
    /// filter taken before it. An accepted measurement costs that copy (measured at
    /// $n = 15$, $m = 6$: 0.3 % more instructions per predict and update, where computing
    /// [`innovation`](Self::innovation) first would cost about 10 %), a rejected one a full update,
    /// for a rarity.
    ///
    /// # Errors
    /// As [`update`](Self::update) (checked first); then [`Error::Rejected`], with the NIS,
    /// the threshold, $p$ and $M$, if the NIS exceeds the threshold. The filter is then
    /// unchanged, to the bit.
    ///
    /// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
    pub fn update_gated<H, const M: usize>(
        &mut self,
        model: &H,
        z: &SVector<T, M>,
        gate: &crate::ChiSquareGate<M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementJacobian<T, N, M, X> + ?Sized,
    {
        let lin = self.linearize(model, Some(z))?;
        let prior = *self;
        let innovation = self.commit_update(&lin)?;
        if let Err(rejected) = gate.check(&innovation) {
            *self = prior;
            return Err(rejected);
        }
        Ok(innovation)
    }

    /// The full result of updating with `z` — posterior, gain and innovation — without
    /// changing the filter: [`update`](Self::update) on a copy, with the gain of
    /// [`gain`](Self::gain).
    ///
    /// # Errors
    /// As [`update`](Self::update).
    pub fn posterior<H, const M: usize>(
        &self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<Posterior<T, N, M, X>, Error>
    where
        H: MeasurementJacobian<T, N, M, X> + ?Sized,
    {
        let lin = self.linearize(model, Some(z))?;
        let mut next = *self;
        let innovation = next.commit_update(&lin)?;
        Ok(Posterior {
            state: next.state,
            covariance: next.factor.covariance(),
            gain: gain_of(&self.factor.covariance(), &lin.h, &innovation.covariance)?,
            innovation,
        })
    }

    /// The one preparation of every measurement operation: $\nu = z - h(\hat x)$ (or the
    /// model's residual), $H$ and $R$ lent where the model stores them, every input checked.
    #[inline(always)]
    fn linearize<'m, H, const M: usize>(
        &self,
        model: &'m H,
        z: Option<&SVector<T, M>>,
    ) -> Result<Linearized<'m, T, N, M>, Error>
    where
        H: MeasurementJacobian<T, N, M, X> + ?Sized,
    {
        self.linearize_at(model, z, &self.state)
    }

    /// [`linearize`](Self::linearize) at a point `x` of the caller's choice: the iterated
    /// update and smoother (kalman/iterated.rs) relinearize there.
    #[inline(always)]
    fn linearize_at<'m, H, const M: usize>(
        &self,
        model: &'m H,
        z: Option<&SVector<T, M>>,
        x: &X,
    ) -> Result<Linearized<'m, T, N, M>, Error>
    where
        H: MeasurementJacobian<T, N, M, X> + ?Sized,
    {
        let residual = match z {
            Some(z) => {
                ensure_finite(z, Quantity::Measurement)?;
                let predicted = model.measurement(x)?;
                ensure_finite(&predicted, Quantity::PredictedMeasurement)?;
                model.residual(z, &predicted)
            }
            None => SVector::zeros(),
        };
        match model.linear() {
            // H and R checked, H's selector found and R's decorrelation computed when the
            // LinearMeasurement was made (measured, f64 UD update: 494 -> 428 instructions
            // at n = 3, m = 1, 22 084 -> 20 950 at n = 15, m = 6; the factor of a full R
            // another 85 at n = 6, m = 2).
            Some(m) => {
                check_residual(&residual)?;
                Ok(Linearized {
                    residual,
                    h: Lent::Borrowed(m.matrix()),
                    r: Lent::Borrowed(m.noise_covariance_matrix()),
                    selected: m.selected().copied(),
                    decorrelation: Some(m.decorrelation()),
                })
            }
            None => {
                let h = model.jacobian(x)?;
                let lin = Linearized {
                    residual,
                    selected: selected_states(&h),
                    h,
                    r: model.noise_covariance(),
                    decorrelation: None,
                };
                check_linearized(&lin)?;
                Ok(lin)
            }
        }
    }

    /// The one route of every update: the form updates the state and its factor, or
    /// refuses and leaves both as they were.
    #[inline(always)]
    fn commit_update<const M: usize>(
        &mut self,
        lin: &Linearized<'_, T, N, M>,
    ) -> Result<Innovation<T, M>, Error> {
        let result = match self.state.as_vector_mut() {
            // A vector: x̂ + Kν in the form, as written.
            Some(x) => self.factor.update(
                x,
                &lin.residual,
                &lin.h,
                lin.selected.as_ref(),
                &lin.r,
                lin.decorrelation,
            ),
            None => self
                .commit_update_on_manifold(lin)
                .map(|(innovation, _)| innovation),
        };
        result.map_err(|e| crate::linalg::blame_measurement_noise(e, &*lin.r))
    }

    /// The update of a state that is not a vector (the guide's [states on manifolds][]): the form
    /// computes the correction $\mu = K\nu$ from zero and $P^+$ for the error about $\hat x^-$;
    /// then $\hat x^+ = \hat x^- \boxplus \mu$ and the covariance reset
    /// $P^+ \leftarrow J(\mu) P^+ J(\mu)^\mathsf{T}$
    /// ([`Manifold::plus_jacobian`]; nothing when it is the identity), in the form's way
    /// ([`CovarianceFactor::transform`]). Nothing is committed until the new state is known
    /// to be finite and the reset factor valid. Returns the innovation and $\mu$.
    ///
    /// [states on manifolds]: crate::guide::sigma_points#states-on-manifolds
    #[inline]
    fn commit_update_on_manifold<const M: usize>(
        &mut self,
        lin: &Linearized<'_, T, N, M>,
    ) -> Result<(Innovation<T, M>, SVector<T, N>), Error> {
        let mut factor = self.factor;
        let mut correction = SVector::<T, N>::zeros();
        let innovation = factor.update(
            &mut correction,
            &lin.residual,
            &lin.h,
            lin.selected.as_ref(),
            &lin.r,
            lin.decorrelation,
        )?;
        let next = self.state.plus(&correction);
        if !next.is_finite() {
            return Err(Error::NonFiniteResult {
                quantity: Quantity::State,
            });
        }
        if let Some(j) = self.state.plus_jacobian(&correction) {
            factor.transform(&j)?;
        }
        self.factor = factor;
        self.state = next;
        Ok((innovation, correction))
    }
}

/// A measurement prepared for an update: the residual, $H$ and $R$ (lent by the model or
/// computed), the selected states of a selector $H$, and the decorrelation of $R$ when the
/// model holds it (a [`LinearMeasurement`](crate::LinearMeasurement)).
struct Linearized<'m, T: Real, const N: usize, const M: usize> {
    residual: SVector<T, M>,
    h: Lent<'m, SMatrix<T, M, N>>,
    r: Lent<'m, SMatrix<T, M, M>>,
    selected: Option<[usize; M]>,
    decorrelation: Option<&'m Decorrelation<T, M>>,
}

/// Every input of an update checked: $\nu$ ([`check_residual`]), $H$ finite, $R$ a
/// noise covariance.
#[inline(always)]
fn check_linearized<T: Real, const N: usize, const M: usize>(
    lin: &Linearized<'_, T, N, M>,
) -> Result<(), Error> {
    check_residual(&lin.residual)?;
    ensure_finite(&*lin.h, Quantity::MeasurementMatrix)?;
    ensure_noise_covariance(&*lin.r, Quantity::MeasurementNoise)?;
    Ok(())
}

/// $\nu$ finite (a model's residual may overflow where $z$ and $h(\hat x)$ did not).
#[inline(always)]
fn check_residual<T: Real, const M: usize>(residual: &SVector<T, M>) -> Result<(), Error> {
    if !is_finite(crate::linalg::entry_sum(residual))
        && crate::linalg::first_non_finite(residual).is_some()
    {
        return Err(Error::NonFiniteResult {
            quantity: Quantity::Measurement,
        });
    }
    Ok(())
}

/// $K = P H^\mathsf{T} S^{-1}$ from a dense $P$ and the factorized $S$.
fn gain_of<T: Real, const N: usize, const M: usize>(
    p: &SMatrix<T, N, N>,
    h: &SMatrix<T, M, N>,
    s: &SMatrix<T, M, M>,
) -> Result<SMatrix<T, N, M>, Error> {
    let factor = Ldlt::new(s, Quantity::InnovationCovariance)?;
    Ok(factor.solve_right(&(p * h.transpose())))
}
