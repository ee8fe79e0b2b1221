//! A generic error-state aiding loop (SPEC.md §5.5, §5.6).

use estim_core::linalg::ensure_finite;
use estim_core::{
    CovarianceForm, Error, Estimate, Innovation, Joseph, KalmanFilter, MeasurementJacobian,
    ProcessModel, Quantity, Real,
};
use nalgebra::SVector;

/// A nominal navigation solution integrated from sensor input (the "INS"), whose errors an
/// `N`-state linear error model describes.
///
/// Errors are truth minus nominal (SPEC.md §5.3): the best estimate of the truth is the
/// nominal solution corrected by the error estimate,
/// [`corrected`](Self::corrected)`(δx̂)`.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the error-state dimension.
pub trait Mechanization<T: Real, const N: usize> {
    /// One sample of the sensor input (an acceleration, a specific force and angular rate…).
    type Input;
    /// The navigation solution reported to the user.
    type Solution;

    /// Integrates the nominal solution over `dt` with `input` held over the interval.
    ///
    /// # Errors
    /// [`Error::NonFiniteResult`] for [`Quantity::NominalSolution`] when the integration
    /// overflows (a finite but enormous input); the solution is then unchanged.
    fn propagate(&mut self, input: &Self::Input, dt: T) -> Result<(), Error>;

    /// The nominal solution corrected by an error estimate: truth ≈ nominal + δx̂ (open-loop
    /// output, SPEC.md §5.5 approach 2). With δx̂ = 0 it is the nominal solution itself.
    fn corrected(&self, error: &SVector<T, N>) -> Self::Solution;

    /// Feeds an error estimate back into the nominal solution (closed loop, SPEC.md §5.5
    /// approach 3): afterwards the nominal solution is the corrected one.
    ///
    /// # Errors
    /// [`Error::NonFiniteResult`] for [`Quantity::NominalSolution`] when the correction
    /// overflows; the solution is then unchanged.
    fn feed_back(&mut self, error: &SVector<T, N>) -> Result<(), Error>;
}

/// How the error estimate corrects the nominal solution (SPEC.md §5.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Compensation {
    /// The nominal solution runs uncorrected; the output is nominal + δx̂.
    OpenLoop,
    /// After each update, δx̂ is fed back into the mechanization and reset to zero, keeping
    /// $P$.
    ClosedLoop,
}

/// An error-state ("indirect") Kalman filter aiding a nominal [`Mechanization`]: the loop of
/// SPEC.md §5.6 for any mechanization and linear error model.
///
/// - [`propagate`](Self::propagate): the mechanization integrates its input, and the error
///   filter predicts, $\delta\hat x \leftarrow \Phi\\\\,\delta\hat x$,
///   $P \leftarrow \Phi P \Phi^\mathsf{T} + Q_d$.
/// - [`aid`](Self::aid): an aiding measurement $z$ of which the nominal solution predicts
///   $\hat z$ becomes the error measurement $y = z - \hat z = H\\\\,\delta x + v$ (SPEC.md §5.3
///   \[28\]) and updates the error filter; in closed loop the estimate is then fed back and
///   reset, $\delta\hat x = 0$, $P$ unchanged.
/// - [`solution`](Self::solution): nominal + $\delta\hat x$ (open loop) or the corrected
///   nominal (closed loop, where $\delta\hat x = 0$ after every aid).
///
/// Failed calls leave the mechanization and the filter as they were.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the error-state dimension.
/// - `Mech`: the nominal mechanization.
/// - `Proc`: the error model's [`ProcessModel`] (typically an `estim_core::Discretized`).
/// - `F`: the covariance form of the error filter ([`Joseph`], the default,
///   `estim_core::Ud` or `estim_core::SquareRoot`; SPEC.md §6).
#[derive(Debug, Clone)]
pub struct ErrorStateFilter<T: Real, const N: usize, Mech, Proc, F: CovarianceForm = Joseph> {
    mechanization: Mech,
    process: Proc,
    filter: KalmanFilter<T, N, F>,
    compensation: Compensation,
}

impl<T, const N: usize, Mech, Proc> ErrorStateFilter<T, N, Mech, Proc, Joseph>
where
    T: Real,
    Mech: Mechanization<T, N>,
    Proc: ProcessModel<T, N>,
{
    /// A filter in the [`Joseph`] form around `mechanization`, with error model `process`
    /// and the initial error covariance $P_0$ (the error mean starts at zero).
    ///
    /// # Errors
    /// As [`Estimate::new`] for $P_0$.
    pub fn new(
        mechanization: Mech,
        process: Proc,
        initial_error_covariance: nalgebra::SMatrix<T, N, N>,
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
    Proc: ProcessModel<T, N>,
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
        initial_error_covariance: nalgebra::SMatrix<T, N, N>,
        compensation: Compensation,
    ) -> Result<Self, Error> {
        let initial = Estimate::new(SVector::zeros(), initial_error_covariance)?;
        Ok(Self {
            mechanization,
            process,
            filter: KalmanFilter::with_form(form, initial)?,
            compensation,
        })
    }

    /// Propagates over `dt`: the mechanization with `input`, the error filter with the
    /// process model.
    ///
    /// # Errors
    /// As [`KalmanFilter::predict`]; then nothing has changed.
    pub fn propagate(&mut self, input: &Mech::Input, dt: T) -> Result<(), Error> {
        // Both halves can fail: the filter's predict runs on a copy, committed only when
        // the mechanization (which changes nothing when it fails) has succeeded too.
        let mut next = self.filter;
        next.predict(&self.process, dt)?;
        self.mechanization.propagate(input, dt)?;
        self.filter = next;
        Ok(())
    }

    /// Aids with measurement `z` of `sensor` (a measurement of the *error* state, $H$ and
    /// $R$), whose value predicted by the nominal solution is `expected`.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite `z` or `expected`; as
    /// [`KalmanFilter::update`]; then nothing has changed.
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
        let mut next = self.filter;
        let innovation = next.update(sensor, &(z - expected))?;
        if self.compensation == Compensation::ClosedLoop {
            self.mechanization.feed_back(next.state())?;
            // Zero is finite: this cannot fail.
            next.set_state(SVector::zeros())?;
        }
        self.filter = next;
        Ok(innovation)
    }

    /// The best estimate: the nominal solution corrected by $\delta\hat x$.
    pub fn solution(&self) -> Mech::Solution {
        self.mechanization.corrected(self.filter.state())
    }

    /// The error filter's estimate $(\delta\hat x, P)$ ($P$ reconstructed from the form's
    /// factor).
    pub fn error_estimate(&self) -> Estimate<T, N> {
        self.filter.estimate()
    }

    /// The standard deviations of the error state, $\sqrt{\mathrm{diag}\\\\,P}$.
    pub fn std_devs(&self) -> SVector<T, N> {
        self.filter.std_devs()
    }

    /// The nominal mechanization (for the expected value of an aiding measurement).
    pub fn mechanization(&self) -> &Mech {
        &self.mechanization
    }

    /// The error filter.
    pub fn filter(&self) -> &KalmanFilter<T, N, F> {
        &self.filter
    }

    /// The compensation mode.
    pub fn compensation(&self) -> Compensation {
        self.compensation
    }
}
