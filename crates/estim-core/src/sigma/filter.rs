//! The sigma-point filters (the guide's [sigma-point rules][]): one filter, the rule a parameter.
//!
//! [sigma-point rules]: crate::guide::sigma_points#sigma-point-rules

use super::form::{predicted_factor, updated_factor};
use super::transform::transform_about;
use super::{Cubature, DenseCovariance, GaussHermite, SigmaPointForm, SigmaPoints, Unscented};
use crate::covariance::CovarianceFactor;
use crate::estimate::ensure_state_finite;
use crate::linalg::{
    Ldlt, blame_measurement_noise, ensure_finite, ensure_noise_covariance, is_finite, psd_factor,
    symmetrize,
};
use crate::{
    ChiSquareGate, CholeskyFactor, Error, Estimate, Innovation, Manifold, MeasurementModel,
    ProcessModel, Quantity, Real, Step,
};
use nalgebra::{SMatrix, SVector};

/// How the mean of sigma points on a manifold is found (the guide's [states on manifolds][]):
/// iterate $m \leftarrow m \boxplus \sum_i W^m_i (Y_i \boxminus m)$ from $m = f(\hat x)$ until the
/// step $\lVert \sum_i W^m_i (Y_i \boxminus m) \rVert_\infty$ is at most `tolerance`, at most
/// `max_iterations` times. Vectors need one pass (the weighted sum is the mean).
///
/// [states on manifolds]: crate::guide::sigma_points#states-on-manifolds
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanIteration<T> {
    max_iterations: usize,
    tolerance: T,
}

impl<T: Real> MeanIteration<T> {
    /// At most `max_iterations` passes, stopping once a step is at most `tolerance`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `max_iterations` 0 or a `tolerance` that is negative
    /// or not finite.
    pub fn new(max_iterations: usize, tolerance: T) -> Result<Self, Error> {
        if max_iterations == 0 {
            return Err(Error::InvalidParameter {
                name: "max_iterations",
                value: 0.0,
                requirement: "at least 1",
            });
        }
        if !is_finite(tolerance) || tolerance < T::zero() {
            return Err(Error::InvalidParameter {
                name: "tolerance",
                value: tolerance.to_f64(),
                requirement: "finite and >= 0",
            });
        }
        Ok(Self {
            max_iterations,
            tolerance,
        })
    }

    /// The most passes.
    pub fn max_iterations(&self) -> usize {
        self.max_iterations
    }

    /// The step below which the mean is taken as found.
    pub fn tolerance(&self) -> T {
        self.tolerance
    }
}

impl<T: Real> Default for MeanIteration<T> {
    /// 10 passes, tolerance $\sqrt{\varepsilon}$ of `T` (1.5e-8 in f64, 3.5e-4 in f32).
    fn default() -> Self {
        Self {
            max_iterations: 10,
            tolerance: T::default_epsilon().sqrt(),
        }
    }
}

/// What a sigma-point predict computed: the predicted estimate and the cross covariance of
/// the states before and after, what the smoother of the guide's [sigma-point rules][] needs.
///
/// [sigma-point rules]: crate::guide::sigma_points#sigma-point-rules
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictedStep<T: Real, const N: usize, X: Manifold<T, N> = SVector<T, N>> {
    /// $(m^-\_{k+1}, P^-\_{k+1})$.
    pub predicted: Estimate<T, N, X>,
    /// $C_{k+1} = \sum_i W^c_i\\, (X_i \boxminus m_k)(Y_i \boxminus m^-\_{k+1})^\mathsf{T}$.
    pub cross_covariance: SMatrix<T, N, N>,
    /// The mean iterations taken (1 for vectors).
    pub iterations: usize,
}

/// A sigma-point Kalman filter (the guide's [sigma-point rules][]): the unscented ([`Unscented`]),
/// cubature ([`Cubature`]) or Gauss–Hermite ([`GaussHermite`]) filter by its rule `S`, on any
/// [`ProcessModel`] and [`MeasurementModel`] — no Jacobians — in the covariance form `F`:
/// [`DenseCovariance`] (the default) or the square-root form of the guide's [covariance forms][],
/// [`SquareRoot`](crate::SquareRoot) (the square-root UKF, CKF and Gauss–Hermite filter:
/// [`SigmaPointForm`], made with [`with_form`](Self::with_form)).
///
/// With $P = L L^\mathsf{T}$ (the Cholesky factor the filter keeps, the guide's
/// [covariance forms][]'s [`CholeskyFactor`]) and the rule's unit points $\xi_i$ and weights, in
/// the dense form:
///
/// - predict: $X_i = \hat x \boxplus L\xi_i$, $Y_i = f(X_i)$,
///   $m^- = \bar Y$ (the weighted mean, iterated on a manifold: [`MeanIteration`]),
///   $P^- = \sum_i W^c_i (Y_i \boxminus m^-)(\cdot)^\mathsf{T} + Q_d$;
/// - update, with the moments in the residual's chart about the centre's prediction
///   $Z_0 = h(m^-)$ (the guide's [measurements that are not vectors][]; $\boxminus$ is the model's
///   [`residual`](MeasurementModel::residual)): $X_i = m^- \boxplus L^-\xi_i$,
///   $d_i = h(X_i) \boxminus Z_0$, $\bar d = \sum_i W^m_i d_i$,
///   $S = \sum_i W^c_i (d_i - \bar d)(\cdot)^\mathsf{T} + R$,
///   $C = \sum_i W^c_i L^-\xi_i (d_i - \bar d)^\mathsf{T}$, $K = C S^{-1}$,
///   $\nu = (z \boxminus Z_0) - \bar d$,
///   $\hat x^+ = m^- \boxplus \mu$ with $\mu = K\nu$, $P^+ = P^- - K S K^\mathsf{T}$. For a
///   vector measurement this is the textbook update ($\hat z = Z_0 + \bar d$) to rounding;
///   for an angle it averages +179° and −179° to 180°.
///
/// On a manifold (the guide's [states on manifolds][]) $P^+$ is the covariance of the error in the
/// tangent space at $m^-$ (centred on $\mu$); it is reset to the one at $\hat x^+$,
/// $P^+ \leftarrow J(\mu) P^+ J(\mu)^\mathsf{T}$ with $J$ the state's
/// [`Manifold::plus_jacobian`] ($J_r(\mu)$ for a rotation; in the square-root form
/// $(J L^+)$ re-triangularized). The predict's iterated mean is reset the same way: its
/// moments are taken about the mean before the last step $\bar d$ of the iteration, so the
/// dense $P^-$ is $J(\bar d)\\, P_Y\\, J(\bar d)^\mathsf{T} + Q_d$ and the cross covariance
/// $C\\, J(\bar d)^\mathsf{T}$ ($\bar d$ is below the [`MeanIteration`] tolerance unless the
/// iteration stopped at its maximum; the square-root $L^-$ is formed about $m^-$ itself).
/// Vectors have no reset.
///
/// The moments are [`unscented_transform`](super::unscented_transform)'s, one evaluation of
/// the model per point. A
/// vector state is the special case $\boxplus = +$, $\boxminus = -$; on a linear-Gaussian
/// model every rule gives the Kalman filter's numbers.
///
/// The square-root form computes the same means, innovations and gains, and propagates
/// $L$ instead of $P$: $L^-$ from the deviations $\sqrt{W^c_i}\\,(Y_i \boxminus m^-)$ and
/// $\sqrt{Q_d}$, $L^+$ from $\sqrt{W^c_i}\\,(L^-\xi_i - K(Z_i - \hat z))$ and $K\sqrt R$, by
/// rank-one Cholesky updates (and downdates for negative weights), each a second pass over
/// the points (see [`SigmaPointForm`]). Nothing is subtracted that the result depends on,
/// so it stays positive definite where $P^- - KSK^\mathsf{T}$ cancels.
///
/// Every step that returns `Ok` leaves a covariance proven positive definite by its
/// Cholesky factorization (the factor the next step draws its points from); every failed
/// step returns [`Error`] and leaves the filter bit-for-bit unchanged: non-finite inputs,
/// $Q_d$ or $R$ not a covariance, a model value that is not finite, $S$ that cannot be
/// factorized, $P^-$ or $P^+$ not positive definite (with a negative $W^c_0$, or when
/// $P^- - KSK^\mathsf{T}$ cancels to rounding: the factored form is the robust choice there),
/// a measurement outside a [`ChiSquareGate`]; in the square-root form, a downdate for a
/// negative weight that would leave the factor indefinite, or a final factor whose diagonal
/// is not positive and normal. Nothing allocates.
///
/// # Generic parameters
/// - `T`: the scalar, `f64` or `f32`.
/// - `N`: the state dimension (of the tangent space for a state on a manifold).
/// - `S`: the rule, a [`SigmaPoints`].
/// - `F`: the covariance form, a [`SigmaPointForm`]: [`DenseCovariance`] (the default) or
///   [`SquareRoot`](crate::SquareRoot).
/// - `X`: the state's type, a [`Manifold`] of dimension `N` (a vector by default).
///
/// ```
/// use estim_core::{
///     DiscreteLinearSystem, DiscreteNoise, Error, Estimate, LinearMeasurement,
///     SigmaPointFilter, SquareRoot, Unscented,
/// };
/// use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
///
/// # fn main() -> Result<(), Error> {
/// let process = (
///     DiscreteLinearSystem::new(Matrix2::<f64>::new(1.0, 0.1, 0.0, 1.0))?,
///     DiscreteNoise::new(Matrix2::new(1e-6, 0.0, 0.0, 1e-4))?,
/// );
/// let fix = LinearMeasurement::new(Matrix1x2::new(1.0, 0.0), Matrix1::new(1e-6))?;
/// // A prior 10¹⁸ times the measurement noise.
/// let initial = Estimate::new(Vector2::zeros(), Matrix2::identity() * 1e12)?;
/// let mut srukf = SigmaPointFilter::with_form(SquareRoot, Unscented::classic(), initial)?;
/// srukf.predict(&process, 0.1)?;
/// srukf.update(&fix, &Vector1::new(2.0))?;
/// assert!((srukf.std_devs()[0] - 1e-3).abs() < 1e-9);
/// # Ok(()) }
/// ```
///
/// [sigma-point rules]: crate::guide::sigma_points#sigma-point-rules
/// [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
/// [measurements that are not vectors]: crate::guide::sigma_points#measurements-that-are-not-vectors
/// [states on manifolds]: crate::guide::sigma_points#states-on-manifolds
#[derive(Debug, Clone, Copy)]
pub struct SigmaPointFilter<
    T: Real,
    const N: usize,
    S: SigmaPoints<T, N>,
    F: SigmaPointForm = DenseCovariance,
    X: Manifold<T, N> = SVector<T, N>,
> {
    rule: S,
    state: X,
    factor: CholeskyFactor<T, N>,
    time: T,
    mean_iteration: MeanIteration<T>,
    form: F,
}

/// The unscented Kalman filter: [`SigmaPointFilter`] with the scaled [`Unscented`] rule
/// (the square-root UKF with `F` = [`SquareRoot`](crate::SquareRoot)).
pub type UnscentedKalmanFilter<T, const N: usize, F = DenseCovariance, X = SVector<T, N>> =
    SigmaPointFilter<T, N, Unscented<T, N>, F, X>;

/// The cubature Kalman filter (Arasaratnam & Haykin 2009): [`SigmaPointFilter`] with the
/// [`Cubature`] rule (the square-root CKF with `F` = [`SquareRoot`](crate::SquareRoot)).
pub type CubatureKalmanFilter<T, const N: usize, F = DenseCovariance, X = SVector<T, N>> =
    SigmaPointFilter<T, N, Cubature<T, N>, F, X>;

/// The Gauss–Hermite Kalman filter (Ito & Xiong 2000): [`SigmaPointFilter`] with the
/// [`GaussHermite`] product rule of a chosen order.
pub type GaussHermiteKalmanFilter<T, const N: usize, F = DenseCovariance, X = SVector<T, N>> =
    SigmaPointFilter<T, N, GaussHermite<T, N>, F, X>;

impl<T: Real, const N: usize, S: SigmaPoints<T, N>, X: Manifold<T, N>, F: SigmaPointForm> PartialEq
    for SigmaPointFilter<T, N, S, F, X>
{
    /// Two filters are equal when their states, covariance factors, times and mean
    /// iterations are (the rules are not compared).
    fn eq(&self, other: &Self) -> bool {
        self.state == other.state
            && self.factor == other.factor
            && self.time == other.time
            && self.mean_iteration == other.mean_iteration
    }
}

impl<T: Real, const N: usize, S: SigmaPoints<T, N>, X: Manifold<T, N>>
    SigmaPointFilter<T, N, S, DenseCovariance, X>
{
    /// A filter with rule `rule` in the [`DenseCovariance`] form starting from the
    /// validated estimate $(\hat x_0, P_0)$ at time 0.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] if $P_0$ cannot be Cholesky-factored (singular to
    /// working precision).
    pub fn new(rule: S, initial: Estimate<T, N, X>) -> Result<Self, Error> {
        Self::with_form(DenseCovariance, rule, initial)
    }
}

impl<T: Real, const N: usize, S: SigmaPoints<T, N>, X: Manifold<T, N>, F: SigmaPointForm>
    SigmaPointFilter<T, N, S, F, X>
{
    /// A filter in the covariance form `form` ([`DenseCovariance`] or
    /// [`SquareRoot`](crate::SquareRoot)) with rule `rule`, starting from the validated
    /// estimate $(\hat x_0, P_0)$ at time 0.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] if $P_0$ cannot be Cholesky-factored (singular to
    /// working precision).
    pub fn with_form(form: F, rule: S, initial: Estimate<T, N, X>) -> Result<Self, Error> {
        Ok(Self {
            rule,
            state: initial.state,
            factor: CholeskyFactor::from_covariance(&initial.covariance)?,
            time: T::zero(),
            mean_iteration: MeanIteration::default(),
            form,
        })
    }

    /// The covariance form.
    pub fn form(&self) -> F {
        self.form
    }

    /// The same filter with another [`MeanIteration`] (for states on a manifold).
    pub fn with_mean_iteration(mut self, mean_iteration: MeanIteration<T>) -> Self {
        self.mean_iteration = mean_iteration;
        self
    }

    /// The rule.
    pub fn rule(&self) -> &S {
        &self.rule
    }

    /// The current estimate $(\hat x, P)$.
    pub fn estimate(&self) -> Estimate<T, N, X> {
        Estimate {
            state: self.state,
            covariance: self.factor.covariance(),
        }
    }

    /// The current state estimate $\hat x$.
    pub fn state(&self) -> &X {
        &self.state
    }

    /// The current covariance $P = L L^\mathsf{T}$ (exactly symmetric).
    pub fn covariance(&self) -> SMatrix<T, N, N> {
        self.factor.covariance()
    }

    /// The Cholesky factor $L$ the sigma points are drawn with.
    pub fn factor(&self) -> &CholeskyFactor<T, N> {
        &self.factor
    }

    /// The standard deviations $\sigma_i = \sqrt{P_{ii}}$.
    pub fn std_devs(&self) -> SVector<T, N> {
        self.factor.variances().map(|v| v.sqrt())
    }

    /// The time of the current estimate.
    pub fn time(&self) -> T {
        self.time
    }

    /// Sets the time of the current estimate.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `t` is not finite; the filter is unchanged.
    pub fn set_time(&mut self, t: T) -> Result<(), Error> {
        Step::new(t, T::zero())?;
        self.time = t;
        Ok(())
    }

    /// Replaces the estimate.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] if the covariance cannot be factored; the filter is
    /// then unchanged.
    pub fn set_estimate(&mut self, estimate: Estimate<T, N, X>) -> Result<(), Error> {
        self.factor = CholeskyFactor::from_covariance(&estimate.covariance)?;
        self.state = estimate.state;
        Ok(())
    }

    /// Projects ahead over `dt` (the guide's [sigma-point rules][] predict).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a negative or non-finite `dt`; any error of the
    /// process; [`Error::NonFiniteResult`] for [`Quantity::State`] if $f$ is not finite at a
    /// point or the moments overflow; [`Error::NonFinite`], [`Error::NegativeDiagonal`] or
    /// [`Error::NotSymmetric`] for $Q_d$; [`Error::NotPositiveDefinite`] if $P^-$ is not
    /// positive definite (in the square-root form: $Q_d$ indefinite, a downdate for a
    /// negative weight refused, or a pivot of $S^-$ not positive and normal);
    /// [`Error::NonFiniteResult`] for the covariance if it overflows. The filter is then
    /// unchanged.
    ///
    /// [sigma-point rules]: crate::guide::sigma_points#sigma-point-rules
    pub fn predict<P: ProcessModel<T, N, X> + ?Sized>(
        &mut self,
        process: &P,
        dt: T,
    ) -> Result<PredictedStep<T, N, X>, Error> {
        self.predict_with(process, &(), dt)
    }

    /// Projects ahead over `dt` with the known input `u` of the step (the guide's
    /// [sigma-point rules][], [known inputs][]): every sigma point through $f(X_i, u)$,
    /// $Q_d(\hat x, u)$ at the mean.
    ///
    /// # Errors
    /// As [`predict`](Self::predict).
    ///
    /// [sigma-point rules]: crate::guide::sigma_points#sigma-point-rules
    /// [known inputs]: crate::guide::models#known-inputs
    pub fn predict_with<P: ProcessModel<T, N, X, U> + ?Sized, U>(
        &mut self,
        process: &P,
        u: &U,
        dt: T,
    ) -> Result<PredictedStep<T, N, X>, Error> {
        let (step, end) = Step::advance(self.time, dt)?;
        let x = self.state;
        let q = process.process_noise(&x, u, step)?;
        ensure_noise_covariance(&*q, Quantity::ProcessNoise)?;
        // f(x̂), the first centre: point 0 of a centred rule, evaluated once.
        let propagated = process.propagate(&x, u, step)?;
        ensure_result_finite(&propagated)?;
        let mut centre = propagated;
        let l = *self.factor.lower();
        let vector = x.as_vector().is_some();
        let mut iterations = 0;
        let (moments, previous) = loop {
            iterations += 1;
            // Y_i ⊟ m for the points X_i = x̂ ⊞ Lξ_i, as a function of Lξ_i; a model error
            // at a point is kept and reported as it is.
            let mut failure = None;
            let moments = transform_about(
                &self.rule,
                &SVector::zeros(),
                &l,
                Quantity::State,
                propagated.minus(&centre),
                |delta: &SVector<T, N>| match process.propagate(&x.plus(delta), u, step) {
                    Ok(y) => y.minus(&centre),
                    Err(e) => {
                        failure.get_or_insert(e);
                        SVector::repeat(T::lit(f64::NAN))
                    }
                },
            );
            if let Some(e) = failure {
                return Err(e);
            }
            let moments = moments?;
            let next = centre.plus(&moments.mean);
            ensure_result_finite(&next)?;
            let step_size = moments.mean.amax();
            let previous = centre;
            centre = next;
            if vector
                || step_size <= self.mean_iteration.tolerance
                || iterations >= self.mean_iteration.max_iterations
            {
                break (moments, previous);
            }
        };
        // The moments are those of Y_i ⊟ m about the last mean m but one, centred on the
        // last step d̄ = moments.mean, m⁻ = m ⊞ d̄: Y_i ⊟ m⁻ ≈ J(d̄)(Y_i ⊟ m − d̄) (the
        // reset, Manifold::plus_jacobian). d̄ is below the tolerance unless the iteration
        // stopped at its maximum.
        let reset = if vector {
            None
        } else {
            previous.plus_jacobian(&moments.mean)
        };
        let cross_covariance = match &reset {
            Some(j) => moments.cross_covariance * j.transpose(),
            None => moments.cross_covariance,
        };
        let (factor, p) = if F::SQUARE_ROOT {
            // The cache is a copy: kept only if the step succeeds.
            let mut noise = self.factor.noise_cache();
            let fresh = noise.fresh(&q)?;
            noise.remember(&q, fresh);
            // The deviations are taken about m⁻ itself: no reset.
            let s = predicted_factor(
                &self.rule,
                &x,
                &l,
                process,
                u,
                step,
                &centre,
                noise.factor(),
            )?;
            let factor = CholeskyFactor::from_lower(s, noise)?;
            (factor, factor.covariance())
        } else {
            let spread = match &reset {
                Some(j) => j * moments.covariance * j.transpose(),
                None => moments.covariance,
            };
            let p = symmetrize(&(spread + *q));
            ensure_finite(&p, Quantity::Covariance).map_err(|_| Error::NonFiniteResult {
                quantity: Quantity::Covariance,
            })?;
            (committed_factor(&p)?, p)
        };
        self.state = centre;
        self.factor = factor;
        self.time = end;
        Ok(PredictedStep {
            predicted: Estimate {
                state: centre,
                covariance: p,
            },
            cross_covariance,
            iterations,
        })
    }

    /// The innovation of `z` against the current estimate, without updating: $\nu$, $S$
    /// and the NIS, for gating before [`update`](Self::update).
    ///
    /// # Errors
    /// As [`update`](Self::update), but for $P^+$.
    pub fn innovation<H, const M: usize>(
        &self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementModel<T, N, M, X> + ?Sized,
    {
        Ok(self.prepare(model, z)?.innovation)
    }

    /// Incorporates measurement `z` (the guide's [sigma-point rules][] update) and returns its
    /// [`Innovation`].
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite `z` or $R$ ([`Error::NegativeDiagonal`],
    /// [`Error::NotSymmetric`] for $R$); [`Error::NonFiniteResult`] for
    /// [`Quantity::PredictedMeasurement`] if $h$ is not finite at a point, for the NIS or
    /// the state if they overflow; [`Error::NotPositiveDefinite`] when $S$ cannot be
    /// factorized or $P^+$ is not positive definite (in the square-root form: $R$
    /// indefinite, a downdate for a negative weight refused, or a pivot of $S^+$ not
    /// positive and normal). The filter is then unchanged.
    ///
    /// [sigma-point rules]: crate::guide::sigma_points#sigma-point-rules
    pub fn update<H, const M: usize>(
        &mut self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementModel<T, N, M, X> + ?Sized,
    {
        let prepared = self.prepare(model, z)?;
        self.commit(model, &prepared)
    }

    /// [`update`](Self::update) behind a χ² gate: `z` is incorporated only if its NIS is at
    /// most the gate's threshold (the one gate of every filter, [`ChiSquareGate`]).
    ///
    /// # Errors
    /// As [`update`](Self::update); then [`Error::Rejected`] if the NIS exceeds the
    /// threshold. The filter is then unchanged.
    pub fn update_gated<H, const M: usize>(
        &mut self,
        model: &H,
        z: &SVector<T, M>,
        gate: &ChiSquareGate<M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementModel<T, N, M, X> + ?Sized,
    {
        let prepared = self.prepare(model, z)?;
        gate.check(&prepared.innovation)?;
        self.commit(model, &prepared)
    }

    /// The moments of a measurement, its innovation and the factorized $S$: every check of
    /// an update but the last.
    fn prepare<H, const M: usize>(
        &self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<Prepared<T, N, M>, Error>
    where
        H: MeasurementModel<T, N, M, X> + ?Sized,
    {
        ensure_finite(z, Quantity::Measurement)?;
        let r = model.noise_covariance();
        ensure_noise_covariance(&*r, Quantity::MeasurementNoise)?;
        let x = self.state;
        // The moments in the residual's chart about the centre's prediction Z_0 = h(m⁻)
        // (guide/sigma_points.md#measurements-that-are-not-vectors): d_i = Z_i ⊟ Z_0, never Z_i −
        // ẑ, so that angles average correctly.
        let centre = model.measurement(&x)?;
        ensure_finite(&centre, Quantity::PredictedMeasurement).map_err(|_| {
            Error::NonFiniteResult {
                quantity: Quantity::PredictedMeasurement,
            }
        })?;
        let mut failure = None;
        let moments = transform_about(
            &self.rule,
            &SVector::zeros(),
            self.factor.lower(),
            Quantity::PredictedMeasurement,
            model.residual(&centre, &centre),
            |delta: &SVector<T, N>| match model.measurement(&x.plus(delta)) {
                Ok(zi) => model.residual(&zi, &centre),
                Err(e) => {
                    failure.get_or_insert(e);
                    SVector::repeat(T::lit(f64::NAN))
                }
            },
        );
        if let Some(e) = failure {
            return Err(e);
        }
        let moments = moments?;
        let s = symmetrize(&(moments.covariance + *r));
        // ν = (z ⊟ Z_0) − d̄.
        let residual = model.residual(z, &centre) - moments.mean;
        ensure_finite(&residual, Quantity::Measurement).map_err(|_| Error::NonFiniteResult {
            quantity: Quantity::Measurement,
        })?;
        let factor = Ldlt::new(&s, Quantity::InnovationCovariance)
            .map_err(|e| blame_measurement_noise(e, &*r))?;
        let nis = factor.inverse_quadratic_form(&residual);
        if !is_finite(nis) {
            return Err(Error::NonFiniteResult {
                quantity: Quantity::NormalizedInnovation,
            });
        }
        let gain = factor.solve_right(&moments.cross_covariance);
        Ok(Prepared {
            innovation: Innovation {
                residual,
                covariance: s,
                nis,
            },
            gain,
            centre,
            mean_deviation: moments.mean,
        })
    }

    /// $\hat x^+ = m^- \boxplus K\nu$ and $P^+$ ($P^- - K S K^\mathsf{T}$ factored, or the
    /// square-root form's $S^+$), committed only if both are valid.
    fn commit<H, const M: usize>(
        &mut self,
        model: &H,
        prepared: &Prepared<T, N, M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementModel<T, N, M, X> + ?Sized,
    {
        let k = &prepared.gain;
        let innovation = prepared.innovation;
        let correction = k * innovation.residual;
        let state = self.state.plus(&correction);
        ensure_result_finite(&state)?;
        // P⁺ is the covariance of the error about m⁻ (centred on Kν): reset to the
        // tangent space at m⁺, J(Kν) P⁺ J(Kν)ᵀ (Manifold::plus_jacobian; none for vectors).
        let reset = self.state.plus_jacobian(&correction);
        let r = model.noise_covariance();
        let factor = self
            .posterior_factor(model, prepared, &reset)
            .map_err(|e| blame_measurement_noise(e, &*r))?;
        self.state = state;
        self.factor = factor;
        Ok(innovation)
    }

    /// $P^+$'s factor for [`commit`](Self::commit), reset by `reset`: the square-root form's
    /// $S^+$, or $P^- - KSK^\mathsf{T}$ factored and checked.
    fn posterior_factor<H, const M: usize>(
        &self,
        model: &H,
        prepared: &Prepared<T, N, M>,
        reset: &Option<SMatrix<T, N, N>>,
    ) -> Result<CholeskyFactor<T, N>, Error>
    where
        H: MeasurementModel<T, N, M, X> + ?Sized,
    {
        let k = &prepared.gain;
        let innovation = prepared.innovation;
        Ok(if F::SQUARE_ROOT {
            let r = model.noise_covariance();
            let root = psd_factor(&*r, Quantity::MeasurementNoise)?;
            let s = updated_factor(
                &self.rule,
                &self.state,
                self.factor.lower(),
                model,
                &prepared.centre,
                &prepared.mean_deviation,
                k,
                &root,
            )?;
            let mut factor = CholeskyFactor::from_lower(s, self.factor.noise_cache())?;
            if let Some(j) = reset {
                factor.transform(j)?;
            }
            factor
        } else {
            let mut p =
                symmetrize(&(self.factor.covariance() - k * innovation.covariance * k.transpose()));
            if let Some(j) = reset {
                p = symmetrize(&(j * p * j.transpose()));
            }
            ensure_finite(&p, Quantity::Covariance).map_err(|_| Error::NonFiniteResult {
                quantity: Quantity::Covariance,
            })?;
            committed_factor(&p)?
        })
    }
}

/// A measurement ready to be committed.
struct Prepared<T: Real, const N: usize, const M: usize> {
    innovation: Innovation<T, M>,
    gain: SMatrix<T, N, M>,
    /// $Z_0 = h(m^-)$, the centre of the residual's chart.
    centre: SVector<T, M>,
    /// $\bar d = \sum_i W^m_i (Z_i \boxminus Z_0)$.
    mean_deviation: SVector<T, M>,
}

/// [`Error::NonFiniteResult`] for the state unless `x` is finite.
#[inline]
fn ensure_result_finite<T: Real, const N: usize, X: Manifold<T, N>>(x: &X) -> Result<(), Error> {
    ensure_state_finite(x, Quantity::State).map_err(|_| Error::NonFiniteResult {
        quantity: Quantity::State,
    })
}

/// The factor $S$ of a dense-form $P$ (the guide's [covariance forms][], [sigma-point rules][]),
/// checked so that what the filter reports, [`covariance`](SigmaPointFilter::covariance)
/// $= S S^\mathsf{T}$ rounded, is a covariance too: at a conditioning near $1/\varepsilon$, $P$ can
/// pass the $LDL^\mathsf{T}$ pivot test ($d_j > \varepsilon\\,a_{jj}$) while $S S^\mathsf{T}$,
/// which differs from it by rounding, does not, and such an estimate would be refused by
/// `Estimate::new` (and so by deserialization). One more $O(n^3)$ per step; the step is refused
/// instead.
///
/// # Errors
/// [`Error::NotPositiveDefinite`] for [`Quantity::Covariance`].
///
/// [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
/// [sigma-point rules]: crate::guide::sigma_points#sigma-point-rules
fn committed_factor<T: Real, const N: usize>(
    p: &SMatrix<T, N, N>,
) -> Result<CholeskyFactor<T, N>, Error> {
    let factor = CholeskyFactor::from_covariance(p)?;
    factor.ensure_reported()?;
    Ok(factor)
}
