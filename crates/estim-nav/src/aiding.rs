//! A generic error-state aiding loop (the guide's [three approaches][], [per-sample loop][]), for
//! the 1-D INS of [1-D design example][] and the 3-D strapdown INS of [3-D strapdown INS][]: a
//! nominal [`Mechanization`], an [`ErrorProcess`] linearized about it, and an [`ErrorStateFilter`]
//! that propagates the error covariance at every sample or every `k` samples.
//!
//! [three approaches]: estim_core::guide::aiding#three-approaches
//! [per-sample loop]: estim_core::guide::aiding#the-per-sample-loop
//! [1-D design example]: estim_core::guide::aiding#the-1-d-design-example
//! [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins

use core::fmt::Debug;
use estim_core::linalg::{ensure_finite, ensure_finite_result, ensure_noise_covariance};
use estim_core::{
    CovarianceForm, Error, Estimate, Innovation, Joseph, KalmanFilter, MeasurementJacobian,
    ProcessJacobian, Quantity, Real, Step,
};
use nalgebra::{SMatrix, SVector};

/// A nominal navigation solution integrated from sensor input (the "INS"), whose errors an
/// `N`-state linear error model describes.
///
/// Errors are truth minus nominal (the guide's [1-D error model][], [3-D strapdown INS][]): the
/// best estimate of the truth is the nominal solution corrected by the error estimate,
/// [`corrected`](Self::corrected)`(δx̂)`. The statistics of the errors are not the
/// mechanization's: they are an [`ErrorProcess`]'s, which reads the nominal solution
/// through `&Self` (the 3-D error model of the guide's [3-D strapdown INS][] depends on the nominal
/// attitude, velocity and position).
///
/// The loop propagates a copy of the mechanization and keeps it only when the whole step
/// has succeeded (hence `Clone`: a mechanization is a few navigation quantities, far smaller
/// than the error filter the copy spares).
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the error-state dimension.
///
/// [1-D error model]: estim_core::guide::aiding#the-error-model
/// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
pub trait Mechanization<T: Real, const N: usize>: Clone {
    /// One sample of the sensor input (an acceleration; the increments $\Delta\theta$,
    /// $\Delta v$ of an IMU…).
    type Input;
    /// The navigation solution reported to the user.
    type Solution;

    /// Integrates the nominal solution over `dt` with `input` held over the interval.
    ///
    /// # Errors
    /// Whatever the mechanization refuses; [`Error::NonFiniteResult`] for
    /// [`Quantity::NominalSolution`] when the integration overflows (a finite but enormous
    /// input). The solution must then be unchanged: the loop relies on it to leave
    /// everything as it was.
    fn propagate(&mut self, input: &Self::Input, dt: T) -> Result<(), Error>;

    /// The nominal solution corrected by an error estimate: truth ≈ nominal + δx̂ (open-loop
    /// output, the guide's [three approaches][] approach 2). With δx̂ = 0 it is the nominal
    /// solution itself.
    ///
    /// [three approaches]: estim_core::guide::aiding#three-approaches
    fn corrected(&self, error: &SVector<T, N>) -> Self::Solution;

    /// Feeds an error estimate back into the nominal solution (closed loop, the guide's
    /// [three approaches][] approach 3): afterwards the nominal solution is the corrected one.
    ///
    /// # Errors
    /// [`Error::NonFiniteResult`] for [`Quantity::NominalSolution`] when the correction
    /// overflows; the solution must then be unchanged.
    ///
    /// [three approaches]: estim_core::guide::aiding#three-approaches
    fn feed_back(&mut self, error: &SVector<T, N>) -> Result<(), Error>;
}

/// The error dynamics of one step of a [`Mechanization`]: the linear error model
/// $\delta x_{k+1} = \Phi_k\\,\delta x_k + w_k$, $E\\{w_k w_k^\mathsf{T}\\} = Q_{d,k}$ (the guide's
/// [state-space model][], [discretization][]), linearized about the nominal solution over the
/// step (its two ends, the mechanization before and after the step) and the input of the step.
///
/// [`error_step`](Self::error_step) writes $\Phi_k$ and $Q_{d,k}$ into the caller's storage
/// and returns the propagated error mean $\Phi_k\\,\delta\hat x$: the loop keeps one pair of
/// $n \times n$ matrices for the step, and nothing is copied on the way to the error
/// filter's predict.
///
/// - A **fixed** error model is any [`ProcessJacobian`] without an input (the Kalman filter
///   needs $\Phi$): every `P: ProcessJacobian<T, N>` is an `ErrorProcess<T, N, Mech>` for
///   every `Mech`, ignoring the nominal and the input
///   ([`discrete_step`](ProcessJacobian::discrete_step)`(error, &(), step)`, its matrices
///   copied into the storage). The 1-D model of the guide's [1-D error model][],
///   [`error_model`](crate::error_model) discretized once (`estim_core::Discretized`), is one.
/// - A **time-varying** error model implements the trait: the 3-D error model of the guide's
///   [3-D strapdown INS][] builds $F(t)$ from the nominal attitude $\hat C_b^n$, specific force
///   (both the step's means, which the mechanization kept in `after`), velocity and position
///   (the mean of the two ends) (Groves eq. 14.63–14.64), and discretizes it (the guide's
///   [discretization][]: a [`Discretizer`]'s [`frozen`](estim_core::Discretizer::frozen),
///   which writes into the same storage).
///
/// The loop takes the mechanization's step first (on a copy) and hands the error process both
/// ends, so that what the step computed need not be computed again; a model linearized about
/// the start reads `before` only.
///
/// Because of the blanket implementation, a type cannot be both a [`ProcessJacobian`] (with
/// no input) and an `ErrorProcess` of its own.
///
/// ```
/// use estim_core::{Discretizer, Error, Real, Step, VanLoan};
/// use estim_nav::{ErrorProcess, Mechanization};
/// use nalgebra::{Matrix2, Vector2};
///
/// /// A point on a line with quadratic drag: v̇ = a − c v², position and velocity.
/// #[derive(Clone)]
/// struct Drag {
///     p: f64,
///     v: f64,
///     c: f64,
/// }
///
/// impl Mechanization<f64, 2> for Drag {
///     type Input = f64; // the measured acceleration
///     type Solution = Vector2<f64>;
///     fn propagate(&mut self, a: &f64, dt: f64) -> Result<(), Error> {
///         let v = self.v + (a - self.c * self.v * self.v) * dt;
///         (self.p, self.v) = (self.p + 0.5 * (self.v + v) * dt, v);
///         Ok(())
///     }
///     fn corrected(&self, e: &Vector2<f64>) -> Vector2<f64> {
///         Vector2::new(self.p + e[0], self.v + e[1])
///     }
///     fn feed_back(&mut self, e: &Vector2<f64>) -> Result<(), Error> {
///         (self.p, self.v) = (self.p + e[0], self.v + e[1]);
///         Ok(())
///     }
/// }
///
/// /// Its error model: δṗ = δv, δv̇ = −2 c v̂ δv + w_a, linearized about the nominal v̂ at the
/// /// start of the step.
/// struct DragErrors {
///     accel_psd: f64,
/// }
///
/// impl ErrorProcess<f64, 2, Drag> for DragErrors {
///     fn error_step(
///         &self,
///         before: &Drag,
///         _after: &Drag,
///         _accel: &f64,
///         error: &Vector2<f64>,
///         step: Step<f64>,
///         transition: &mut Matrix2<f64>,
///         noise: &mut Matrix2<f64>,
///     ) -> Result<Vector2<f64>, Error> {
///         let f = Matrix2::new(0.0, 1.0, 0.0, -2.0 * before.c * before.v);
///         let w = Matrix2::new(0.0, 0.0, 0.0, self.accel_psd);
///         VanLoan.frozen(&f, &w, step.dt, transition, noise)?;
///         Ok(*transition * error)
///     }
/// }
///
/// # fn main() -> Result<(), Error> {
/// use estim_nav::{Compensation, ErrorStateFilter};
/// let ins = Drag { p: 0.0, v: 10.0, c: 0.01 };
/// let mut filter = ErrorStateFilter::new(
///     ins,
///     DragErrors { accel_psd: 1e-4 },
///     Matrix2::identity(),
///     Compensation::ClosedLoop,
/// )?;
/// filter.propagate(&0.5, 0.01)?;
/// assert!(filter.std_devs()[1] < 1.0); // the drag damps the velocity error
/// # Ok(()) }
/// ```
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the error-state dimension.
/// - `Mech`: the mechanization whose errors this models.
///
/// [`Discretizer`]: estim_core::Discretizer
///
/// [state-space model]: estim_core::guide::models#the-state-space-model
/// [discretization]: estim_core::guide::discretization#three-discretizers
/// [1-D error model]: estim_core::guide::aiding#the-error-model
/// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
pub trait ErrorProcess<T: Real, const N: usize, Mech: Mechanization<T, N>> {
    /// $\Phi_k$ into `transition`, $Q_{d,k}$ into `noise`, and the propagated error mean
    /// $\Phi_k\\,\delta\hat x$ returned, for the error state over `step` — the step the
    /// mechanization has taken with `input` over `step.dt` from `step.t`, from `before` to
    /// `after` (`before` after its [`propagate`](Mechanization::propagate)`(input,
    /// step.dt)`) — linearized about the nominal solution over it and `input`; `error` is
    /// the error mean $\delta\hat x$ at `step.t`. $Q_{d,k}$ must be symmetric positive
    /// semi-definite; the loop checks it and $\Phi_k$ (finite) and refuses them otherwise.
    /// What the storage held before is not read.
    ///
    /// # Errors
    /// Whatever the model refuses (a discretizer that cannot handle `step.dt`, a nominal
    /// solution it cannot linearize about); the loop then changes nothing (the storage is
    /// its own scratch, whatever was written into it, and `after` a copy it drops).
    // The two ends, the input, the mean, the step and the storage: eight, each needed.
    #[allow(clippy::too_many_arguments)]
    fn error_step(
        &self,
        before: &Mech,
        after: &Mech,
        input: &Mech::Input,
        error: &SVector<T, N>,
        step: Step<T>,
        transition: &mut SMatrix<T, N, N>,
        noise: &mut SMatrix<T, N, N>,
    ) -> Result<SVector<T, N>, Error>;
}

/// A fixed error model: the [`ProcessJacobian`]'s step at `error`, whatever the nominal
/// solution and the input (the model takes none, `U = ()`), its matrices copied into the
/// loop's storage.
impl<T, const N: usize, Mech, P> ErrorProcess<T, N, Mech> for P
where
    T: Real,
    Mech: Mechanization<T, N>,
    P: ProcessJacobian<T, N> + ?Sized,
{
    #[inline]
    fn error_step(
        &self,
        _before: &Mech,
        _after: &Mech,
        _input: &Mech::Input,
        error: &SVector<T, N>,
        step: Step<T>,
        transition: &mut SMatrix<T, N, N>,
        noise: &mut SMatrix<T, N, N>,
    ) -> Result<SVector<T, N>, Error> {
        let d = self.discrete_step(error, &(), step)?;
        transition.copy_from(&*d.transition_matrix);
        noise.copy_from(&*d.process_noise);
        Ok(d.state)
    }
}

/// How the error estimate corrects the nominal solution (the guide's [three approaches][]).
///
/// [three approaches]: estim_core::guide::aiding#three-approaches
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Compensation {
    /// The nominal solution runs uncorrected; the output is nominal + δx̂.
    OpenLoop,
    /// After each update, δx̂ is fed back into the mechanization and reset to zero, keeping
    /// $P$.
    ClosedLoop,
}

/// An error-state ("indirect") Kalman filter aiding a nominal [`Mechanization`]: the loop of
/// the guide's [per-sample loop][] for any mechanization and linear [`ErrorProcess`] (the 1-D INS
/// of [1-D design example][], the 3-D INS/GNSS of [3-D strapdown INS][]).
///
/// - [`propagate`](Self::propagate): the mechanization integrates the input (on a copy); the
///   error process gives $(\Phi_k, Q_{d,k})$ of the step, linearized about the nominal
///   solution over it (its two ends) and the input; and the error filter predicts,
///   $\delta\hat x \leftarrow \Phi_k\\,\delta\hat x$,
///   $P \leftarrow \Phi_k P \Phi_k^\mathsf{T} + Q_{d,k}$ — at every sample ([`EverySample`],
///   the default), or once per interval of `k` samples ([`Accumulated`], below).
/// - [`aid`](Self::aid): an aiding measurement $z$ of which the nominal solution predicts
///   $\hat z$ becomes the error measurement $y = z - \hat z = H\\,\delta x + v$ (the guide's
///   [1-D error model][] \[28\]) and updates the error filter; in closed loop the estimate is then
///   fed back and reset, $\delta\hat x = 0$, $P$ unchanged.
/// - [`solution`](Self::solution): nominal + $\delta\hat x$ (open loop) or the corrected
///   nominal (closed loop, where $\delta\hat x = 0$ after every aid).
///
/// # Error propagation every `k` samples
/// The mechanization runs at the sensor rate; the error covariance may be propagated every
/// `k` samples, as navigation filters commonly do: a type-level choice, the parameter `I`.
/// [`with_error_interval`](ErrorStateFilter::with_error_interval)`(k)` turns the default
/// per-sample filter (`I = `[`EverySample`], which carries nothing for it) into one with
/// `I = `[`Accumulated`], which holds the pending interval. Over an interval the per-sample
/// steps are accumulated,
/// $$\Phi_{acc} \leftarrow \Phi_k \Phi_{acc},\qquad
///   Q_{acc} \leftarrow \Phi_k Q_{acc} \Phi_k^\mathsf{T} + Q_{d,k}$$
/// (from $\Phi_{acc} = \Phi_1$, $Q_{acc} = Q_{d,1}$; $Q_{acc}$ exactly symmetric: its lower
/// triangle is computed and mirrored), the error mean is propagated sample by sample,
/// $\delta\hat x_{acc} \leftarrow \Phi_k\\,\delta\hat x_{acc}$ ($= \Phi_{acc}\\,\delta\hat x$),
/// and at the end of the interval the error filter predicts once,
/// $P \leftarrow \Phi_{acc} P \Phi_{acc}^\mathsf{T} + Q_{acc}$. In exact arithmetic this is
/// the per-sample loop; each $\Phi_k$, $Q_{d,k}$ is still linearized about its own sample's
/// nominal solution. What is saved is the form's time update (and its factorization of
/// $Q_d$) at the samples in between; what is paid is three $n \times n$ products per
/// sample ($\Phi_k \Phi_{acc}$, and the two of $\Phi_k Q_{acc} \Phi_k^\mathsf{T}$), about
/// the cost of the [`Joseph`] form's own time update, and the pending interval's
/// $\Phi_{acc}$, $Q_{acc}$ and $\delta\hat x_{acc}$ in the object. So the interval pays off
/// with the factored forms:
/// counted on a 15-state time-varying model ($\Phi_k = I + F_k\\,dt$, a fix every 100
/// samples), `k = 10` takes 26 % fewer instructions per sample than `k = 1` in the UD form
/// and 28 % fewer in the square-root form, 8 % more in the Joseph form (`k = 50`: −32 %,
/// −36 %, +2 %). An [`aid`](Self::aid) first [`flush`](ErrorStateFilter::flush)es the
/// pending interval, so that the update is at the current time.
///
/// While an interval is pending ([`pending_samples`](ErrorStateFilter::pending_samples)
/// `> 0`):
/// - [`solution`](Self::solution) and [`error_mean`](Self::error_mean) are current (at
///   [`time`](Self::time)): the nominal corrected by $\delta\hat x_{acc}$ — the same
///   numbers, bit for bit, as the per-sample loop's from the same state (the error process
///   is called with the same mean, the same two ends of the step and the same input);
/// - [`error_estimate`](Self::error_estimate), [`std_devs`](Self::std_devs) and
///   [`filter`](Self::filter) are the error filter's as of its last propagation (at
///   `filter().time()`, up to `k − 1` samples earlier); call
///   [`flush`](ErrorStateFilter::flush) first for the covariance at the current time.
///
/// With `k = 1` nothing is ever pending and the loop is the per-sample loop of the guide's
/// [per-sample loop][], bit for bit.
///
/// # Failures
/// A call that fails ([`propagate`](Self::propagate) at either half — the error step or the
/// mechanization — or at the end of an interval; [`aid`](Self::aid) at its flush, its
/// update or its feedback; [`flush`](ErrorStateFilter::flush)) leaves the mechanization, the
/// error filter and the pending interval bit for bit as they were.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the error-state dimension.
/// - `Mech`: the nominal mechanization.
/// - `Proc`: the [`ErrorProcess`]: a time-varying model linearized about the nominal, or a
///   fixed [`ProcessJacobian`] (typically an `estim_core::Discretized`).
/// - `F`: the covariance form of the error filter ([`Joseph`], the default,
///   `estim_core::Ud` or `estim_core::SquareRoot`; the guide's [covariance forms][]).
/// - `I`: how often the error covariance is propagated ([`ErrorInterval`]): [`EverySample`]
///   (the default) or [`Accumulated`].
///
/// [per-sample loop]: estim_core::guide::aiding#the-per-sample-loop
/// [1-D design example]: estim_core::guide::aiding#the-1-d-design-example
/// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
/// [1-D error model]: estim_core::guide::aiding#the-error-model
/// [covariance forms]: estim_core::guide::kalman_filter#three-covariance-forms
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorStateFilter<
    T: Real,
    const N: usize,
    Mech,
    Proc,
    F: CovarianceForm = Joseph,
    I = EverySample,
> {
    mechanization: Mech,
    process: Proc,
    filter: KalmanFilter<T, N, F>,
    compensation: Compensation,
    /// The pending interval, when `I` keeps one.
    interval: I,
}

mod sealed {
    pub trait Sealed {}
}

/// How often an [`ErrorStateFilter`] propagates its error covariance, chosen by a type (see
/// the filter's "Error propagation every `k` samples"): [`EverySample`] or
/// [`Accumulated`]. Sealed.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the error-state dimension.
pub trait ErrorInterval<T: Real, const N: usize>:
    sealed::Sealed + Copy + Debug + PartialEq
{
    /// The pending interval, `None` when the type keeps none.
    #[doc(hidden)]
    fn accumulated(&self) -> Option<&Accumulated<T, N>>;
    /// The pending interval, mutably.
    #[doc(hidden)]
    fn accumulated_mut(&mut self) -> Option<&mut Accumulated<T, N>>;
}

/// The error covariance propagated at every sample (the default): the guide's
/// [per-sample loop][]. Zero-sized: the filter carries nothing for an interval.
///
/// [per-sample loop]: estim_core::guide::aiding#the-per-sample-loop
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct EverySample;

/// The error covariance propagated every `k` samples, the steps in between accumulated
/// (the [`ErrorStateFilter`]'s "Error propagation every `k` samples"): `k` and the pending
/// interval $(\delta\hat x_{acc}, \Phi_{acc}, Q_{acc})$, two $n \times n$ matrices. Made by
/// [`ErrorStateFilter::with_error_interval`].
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the error-state dimension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accumulated<T: Real, const N: usize> {
    /// `k`: the error filter predicts every `k` samples.
    samples: usize,
    /// The accumulated steps since the last error propagation; `None` when there are none
    /// (always with `k = 1`).
    pending: Option<Pending<T, N>>,
}

impl sealed::Sealed for EverySample {}
impl<T: Real, const N: usize> sealed::Sealed for Accumulated<T, N> {}

impl<T: Real, const N: usize> ErrorInterval<T, N> for EverySample {
    #[inline(always)]
    fn accumulated(&self) -> Option<&Accumulated<T, N>> {
        None
    }
    #[inline(always)]
    fn accumulated_mut(&mut self) -> Option<&mut Accumulated<T, N>> {
        None
    }
}

impl<T: Real, const N: usize> ErrorInterval<T, N> for Accumulated<T, N> {
    #[inline(always)]
    fn accumulated(&self) -> Option<&Accumulated<T, N>> {
        Some(self)
    }
    #[inline(always)]
    fn accumulated_mut(&mut self) -> Option<&mut Accumulated<T, N>> {
        Some(self)
    }
}

/// The steps accumulated over a pending interval: the one prediction
/// $(\delta\hat x_{acc}, \Phi_{acc}, Q_{acc})$ that flushes it, from the error filter's mean
/// at the start of the interval.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending<T: Real, const N: usize> {
    /// Samples accumulated (≥ 1).
    samples: usize,
    /// The time at the end of the last one.
    end: T,
    /// $\Phi_{acc}\\,\delta\hat x$, propagated sample by sample.
    mean: SVector<T, N>,
    /// $\Phi_{acc}$.
    transition_matrix: SMatrix<T, N, N>,
    /// $Q_{acc}$, exactly symmetric.
    process_noise: SMatrix<T, N, N>,
}

impl<T, const N: usize, Mech, Proc> ErrorStateFilter<T, N, Mech, Proc, Joseph>
where
    T: Real,
    Mech: Mechanization<T, N>,
    Proc: ErrorProcess<T, N, Mech>,
{
    /// A filter in the [`Joseph`] form around `mechanization`, with error model `process`
    /// and the initial error covariance $P_0$ (the error mean starts at zero), propagating
    /// the error covariance at every sample.
    ///
    /// # Errors
    /// As [`Estimate::new`] for $P_0$.
    pub fn new(
        mechanization: Mech,
        process: Proc,
        initial_error_covariance: SMatrix<T, N, N>,
        compensation: Compensation,
    ) -> Result<Self, Error> {
        Self::with_form(
            Joseph,
            mechanization,
            process,
            initial_error_covariance,
            compensation,
        )
    }
}

impl<T, const N: usize, Mech, Proc, F> ErrorStateFilter<T, N, Mech, Proc, F>
where
    T: Real,
    Mech: Mechanization<T, N>,
    Proc: ErrorProcess<T, N, Mech>,
    F: CovarianceForm,
{
    /// As [`new`](ErrorStateFilter::new), with the error filter in the covariance form
    /// `form`.
    ///
    /// # Errors
    /// As [`Estimate::new`] for $P_0$, and [`KalmanFilter::with_form`].
    pub fn with_form(
        form: F,
        mechanization: Mech,
        process: Proc,
        initial_error_covariance: SMatrix<T, N, N>,
        compensation: Compensation,
    ) -> Result<Self, Error> {
        let initial = Estimate::new(SVector::zeros(), initial_error_covariance)?;
        Ok(Self {
            mechanization,
            process,
            filter: KalmanFilter::with_form(form, initial)?,
            compensation,
            interval: EverySample,
        })
    }

    /// This filter propagating its error covariance every `samples` samples (see the
    /// type's documentation, "Error propagation every `k` samples"): the same loop with
    /// `I = `[`Accumulated`], which holds the pending interval. `1` is every sample, bit
    /// for bit as this filter.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `error_interval` unless `samples ≥ 1`.
    pub fn with_error_interval(
        self,
        samples: usize,
    ) -> Result<ErrorStateFilter<T, N, Mech, Proc, F, Accumulated<T, N>>, Error> {
        Ok(ErrorStateFilter {
            mechanization: self.mechanization,
            process: self.process,
            filter: self.filter,
            compensation: self.compensation,
            interval: Accumulated {
                samples: valid_interval(samples)?,
                pending: None,
            },
        })
    }
}

/// `samples` if it is a valid error interval (≥ 1).
fn valid_interval(samples: usize) -> Result<usize, Error> {
    if samples == 0 {
        return Err(Error::InvalidParameter {
            name: "error_interval",
            value: 0.0,
            requirement: ">= 1 sample",
        });
    }
    Ok(samples)
}

impl<T, const N: usize, Mech, Proc, F> ErrorStateFilter<T, N, Mech, Proc, F, Accumulated<T, N>>
where
    T: Real,
    Mech: Mechanization<T, N>,
    Proc: ErrorProcess<T, N, Mech>,
    F: CovarianceForm,
{
    /// Sets the error-propagation interval to `samples` samples, after flushing the
    /// pending interval ([`flush`](Self::flush)).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `error_interval` unless `samples ≥ 1`; as
    /// [`flush`](Self::flush). The filter is then unchanged.
    pub fn set_error_interval(&mut self, samples: usize) -> Result<(), Error> {
        let samples = valid_interval(samples)?;
        self.flush()?;
        self.interval.samples = samples;
        Ok(())
    }

    /// The error-propagation interval `k`, in samples (1: every sample).
    pub fn error_interval(&self) -> usize {
        self.interval.samples
    }

    /// The samples propagated since the error filter's last propagation (0 to `k − 1`;
    /// always 0 with `k = 1`).
    pub fn pending_samples(&self) -> usize {
        self.interval.pending.as_ref().map_or(0, |p| p.samples)
    }

    /// Propagates the error filter over the pending interval now, with the accumulated step
    /// $(\Phi_{acc}, Q_{acc})$: afterwards [`error_estimate`](Self::error_estimate) and
    /// [`std_devs`](Self::std_devs) are at [`time`](Self::time), and a new interval starts.
    /// Nothing to do (`Ok`) when nothing is pending.
    ///
    /// # Errors
    /// As [`KalmanFilter::predict`] (a predicted covariance that is not positive definite,
    /// an indefinite $Q_{acc}$); nothing has then changed.
    pub fn flush(&mut self) -> Result<(), Error> {
        if let Some(pending) = &self.interval.pending {
            predict_pending(&mut self.filter, pending)?;
            self.interval.pending = None;
        }
        Ok(())
    }
}

/// The error filter predicted with the accumulated step of `pending`, to its end time; on
/// `Err` the filter is unchanged.
fn predict_pending<T: Real, const N: usize, F: CovarianceForm>(
    filter: &mut KalmanFilter<T, N, F>,
    pending: &Pending<T, N>,
) -> Result<(), Error> {
    filter.predict_linearized(
        &pending.mean,
        &pending.transition_matrix,
        &pending.process_noise,
        pending.end - filter.time(),
    )?;
    // `end` is the sum of the steps, added one by one; the filter's time is set to it
    // exactly (as the per-sample loop would have added them). Finite (checked as the
    // steps were accumulated): this cannot fail.
    filter.set_time(pending.end)
}

impl<T, const N: usize, Mech, Proc, F, I> ErrorStateFilter<T, N, Mech, Proc, F, I>
where
    T: Real,
    Mech: Mechanization<T, N>,
    Proc: ErrorProcess<T, N, Mech>,
    F: CovarianceForm,
    I: ErrorInterval<T, N>,
{
    /// Propagates over `dt` with `input`: the mechanization's step (on a copy), then the
    /// error process's step about the nominal solution over it (its two ends); the error
    /// filter predicts with that step ($\delta\hat x \leftarrow \Phi_k\\,\delta\hat x$,
    /// $P \leftarrow \Phi_k P \Phi_k^\mathsf{T} + Q_{d,k}$), or, with an interval
    /// $k > 1$ ([`Accumulated`]), accumulates it and predicts with the accumulated step at
    /// the interval's `k`-th sample.
    ///
    /// # Errors
    /// As [`KalmanFilter::predict`] (the step's time, the error process's refusal, a
    /// non-finite $\Phi_k$ or $Q_{d,k}$, a $Q_{d,k}$ asymmetric or with a negative diagonal,
    /// an overflow of the mean or of the accumulated $\Phi_{acc}$, $Q_{acc}$; at the end of
    /// an interval, the prediction refused); as [`Mechanization::propagate`] (checked
    /// first). Nothing has then changed (the pending interval included).
    pub fn propagate(&mut self, input: &Mech::Input, dt: T) -> Result<(), Error> {
        match self.interval.accumulated() {
            Some(a) if a.samples > 1 || a.pending.is_some() => self.propagate_interval(input, dt),
            _ => self.propagate_sample(input, dt),
        }
    }

    /// The per-sample loop: the mechanization's step on a copy; the error step between the
    /// two ends, into storage of this frame; the error filter's predict (which changes
    /// nothing when it fails); then the copy committed. Only the mechanization (a few
    /// navigation quantities) is copied, not the error filter.
    #[inline]
    fn propagate_sample(&mut self, input: &Mech::Input, dt: T) -> Result<(), Error> {
        let (step, _) = checked_step(self.filter.time(), dt)?;
        let mut next = self.mechanization.clone();
        next.propagate(input, dt)?;
        let mut phi = SMatrix::<T, N, N>::zeros();
        let mut q = SMatrix::<T, N, N>::zeros();
        let mean = self.process.error_step(
            &self.mechanization,
            &next,
            input,
            self.filter.state(),
            step,
            &mut phi,
            &mut q,
        )?;
        self.filter.predict_linearized(&mean, &phi, &q, dt)?;
        self.mechanization = next;
        Ok(())
    }

    /// The step over `dt` with `input` added to the pending interval, predicted at its
    /// `k`-th sample.
    fn propagate_interval(&mut self, input: &Mech::Input, dt: T) -> Result<(), Error> {
        let Some(interval) = self.interval.accumulated() else {
            return self.propagate_sample(input, dt);
        };
        let k = interval.samples;
        let mut next = self.mechanization.clone();
        next.propagate(input, dt)?;
        let pending = accumulate(
            &self.process,
            (&self.mechanization, &next),
            &self.filter,
            interval.pending.as_ref(),
            input,
            dt,
        )?;
        if pending.samples >= k {
            predict_pending(&mut self.filter, &pending)?;
            self.store(None);
        } else {
            self.store(Some(pending));
        }
        self.mechanization = next;
        Ok(())
    }

    /// Aids with measurement `z` of `sensor` (a measurement of the *error* state, $H$ and
    /// $R$), whose value predicted by the nominal solution is `expected`; a pending interval
    /// is flushed first ([`flush`](ErrorStateFilter::flush)), so that the update is at the
    /// current time.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite `z` or `expected`; as
    /// [`flush`](ErrorStateFilter::flush); as [`KalmanFilter::update`]; as
    /// [`Mechanization::feed_back`] in closed loop. Nothing has then changed (the pending
    /// interval included).
    pub fn aid<H, const M: usize>(
        &mut self,
        sensor: &H,
        z: &SVector<T, M>,
        expected: &SVector<T, M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementJacobian<T, N, M> + ?Sized,
    {
        ensure_finite(z, Quantity::Measurement)?;
        ensure_finite(expected, Quantity::PredictedMeasurement)?;
        // The update and the feedback on copies, committed together: the feedback may
        // fail after the update has succeeded.
        let mut next = self.filter;
        if let Some(pending) = self.interval.accumulated().and_then(|a| a.pending.as_ref()) {
            predict_pending(&mut next, pending)?;
        }
        let innovation = next.update(sensor, &(z - expected))?;
        if self.compensation == Compensation::ClosedLoop {
            // A feedback that fails leaves the mechanization unchanged (its contract).
            self.mechanization.feed_back(next.state())?;
            // Zero is finite: this cannot fail.
            next.set_state(SVector::zeros())?;
        }
        self.filter = next;
        self.store(None);
        Ok(innovation)
    }

    /// The best estimate at [`time`](Self::time): the nominal solution corrected by the
    /// current error mean [`error_mean`](Self::error_mean) (in closed loop, zero since the
    /// last aid).
    pub fn solution(&self) -> Mech::Solution {
        self.mechanization.corrected(&self.error_mean())
    }

    /// The error mean $\delta\hat x$ at [`time`](Self::time): the error filter's, or, while
    /// an interval is pending, the filter's propagated over it,
    /// $\Phi_{acc}\\,\delta\hat x$.
    pub fn error_mean(&self) -> SVector<T, N> {
        match self.pending() {
            Some(p) => p.mean,
            None => *self.filter.state(),
        }
    }

    /// The time of the nominal solution and of [`solution`](Self::solution): the error
    /// filter's time plus the pending samples' steps.
    pub fn time(&self) -> T {
        match self.pending() {
            Some(p) => p.end,
            None => self.filter.time(),
        }
    }

    /// The pending interval, if any.
    #[inline(always)]
    fn pending(&self) -> Option<&Pending<T, N>> {
        self.interval.accumulated().and_then(|a| a.pending.as_ref())
    }

    /// Replaces the pending interval (nothing to do when `I` keeps none).
    #[inline(always)]
    fn store(&mut self, pending: Option<Pending<T, N>>) {
        if let Some(a) = self.interval.accumulated_mut() {
            a.pending = pending;
        }
    }

    /// The error filter's estimate $(\delta\hat x, P)$ ($P$ reconstructed from the form's
    /// factor), as of its last propagation: at `filter().time()`, which is
    /// [`time`](Self::time) unless an interval is pending
    /// ([`flush`](ErrorStateFilter::flush) first for the current one).
    pub fn error_estimate(&self) -> Estimate<T, N> {
        self.filter.estimate()
    }

    /// The standard deviations of the error state, $\sqrt{\mathrm{diag}\\,P}$, as of the
    /// error filter's last propagation (as [`error_estimate`](Self::error_estimate)).
    pub fn std_devs(&self) -> SVector<T, N> {
        self.filter.std_devs()
    }

    /// The nominal mechanization (for the expected value of an aiding measurement).
    pub fn mechanization(&self) -> &Mech {
        &self.mechanization
    }

    /// The error process.
    pub fn process(&self) -> &Proc {
        &self.process
    }

    /// The error filter, as of its last propagation (see
    /// [`error_estimate`](Self::error_estimate)).
    pub fn filter(&self) -> &KalmanFilter<T, N, F> {
        &self.filter
    }

    /// The compensation mode.
    pub fn compensation(&self) -> Compensation {
        self.compensation
    }
}

/// The step from `t` over `dt` and its end, with the checks of the filter's own predict.
#[inline]
fn checked_step<T: Real>(t: T, dt: T) -> Result<(Step<T>, T), Error> {
    let step = Step::new(t, dt)?;
    let end = t + dt;
    if !end.is_finite() {
        return Err(Error::NonFiniteResult {
            quantity: Quantity::Time,
        });
    }
    Ok((step, end))
}

/// The pending interval `pending` with the step over `dt` with `input`, from `before` to
/// `after`, added (nothing is committed).
fn accumulate<T, const N: usize, Mech, Proc, F>(
    process: &Proc,
    (before, after): (&Mech, &Mech),
    filter: &KalmanFilter<T, N, F>,
    pending: Option<&Pending<T, N>>,
    input: &Mech::Input,
    dt: T,
) -> Result<Pending<T, N>, Error>
where
    T: Real,
    Mech: Mechanization<T, N>,
    Proc: ErrorProcess<T, N, Mech>,
    F: CovarianceForm,
{
    let (t, mean) = match pending {
        Some(p) => (p.end, p.mean),
        None => (filter.time(), *filter.state()),
    };
    let (step, end) = checked_step(t, dt)?;
    let mut phi = SMatrix::<T, N, N>::zeros();
    let mut q = SMatrix::<T, N, N>::zeros();
    let mean = process.error_step(before, after, input, &mean, step, &mut phi, &mut q)?;
    ensure_finite(&phi, Quantity::TransitionMatrix)?;
    ensure_noise_covariance(&q, Quantity::ProcessNoise)?;
    ensure_finite_result(&mean, Quantity::State)?;
    let (samples, transition_matrix, process_noise) = match pending {
        None => (1, phi, lower_symmetric(&q)),
        Some(p) => (
            p.samples + 1,
            phi * p.transition_matrix,
            congruence_plus(&phi, &p.process_noise, &q),
        ),
    };
    ensure_finite_result(&transition_matrix, Quantity::TransitionMatrix)?;
    ensure_finite_result(&process_noise, Quantity::ProcessNoise)?;
    Ok(Pending {
        samples,
        end,
        mean,
        transition_matrix,
        process_noise,
    })
}

/// $Q$ exactly symmetric: its lower triangle (the triangle the covariance forms read),
/// mirrored.
#[inline]
fn lower_symmetric<T: Real, const N: usize>(q: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    let mut s = *q;
    for j in 1..N {
        for i in 0..j {
            s[(i, j)] = s[(j, i)];
        }
    }
    s
}

/// $\Phi Q_{acc} \Phi^\mathsf{T} + Q$, exactly symmetric: the products in full (nalgebra's
/// fixed-size products; a lower-triangle-only product in plain loops measured slower at
/// $n = 15$), then $Q$ added on the lower triangle and mirrored.
#[inline]
fn congruence_plus<T: Real, const N: usize>(
    phi: &SMatrix<T, N, N>,
    q_acc: &SMatrix<T, N, N>,
    q: &SMatrix<T, N, N>,
) -> SMatrix<T, N, N> {
    let mut s = phi * q_acc * phi.transpose();
    for j in 0..N {
        for i in j..N {
            s[(i, j)] += q[(i, j)];
        }
    }
    lower_symmetric(&s)
}
