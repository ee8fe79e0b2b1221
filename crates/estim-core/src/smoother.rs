//! The Rauch–Tung–Striebel fixed-interval smoother, for the Kalman filter and the EKF.

use crate::linalg::{Ldlt, ensure_finite_result, symmetrize};
#[cfg(feature = "alloc")]
use crate::{
    CovarianceForm, DiscreteStep, Joseph, KalmanFilter, MeasurementJacobian, ProcessModel,
};
use crate::{Error, Estimate, Quantity, Real};
use nalgebra::SMatrix;
#[cfg(feature = "alloc")]
use nalgebra::SVector;

/// What a forward (filtering) pass knows at one time index $k$, as the smoother needs it.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterRecord<T: Real, const N: usize> {
    /// The time $t_k$.
    pub time: T,
    /// The prediction $(\hat x^-\_k, P^-\_k)$ (for $k = 0$: the initial estimate).
    pub predicted: Estimate<T, N>,
    /// The filtered estimate $(\hat x^+\_k, P^+\_k)$ after every update at $t_k$ (equal to
    /// the prediction when there was none).
    pub filtered: Estimate<T, N>,
    /// $\Phi_{k-1}$, the transition (Jacobian, for the EKF) from $t_{k-1}$ to $t_k$
    /// (identity for $k = 0$).
    pub transition_matrix: SMatrix<T, N, N>,
    /// $Q_{k-1}$, the process noise of that transition (zero for $k = 0$).
    pub process_noise: SMatrix<T, N, N>,
}

/// One backward step of the Rauch–Tung–Striebel smoother (Rauch, Tung & Striebel, AIAA J.
/// 3(8), 1965), from the smoothed estimate at $k+1$ to the one at $k$:
/// $$C_k = P^+\_k \Phi_k^\mathsf{T} (P^-\_{k+1})^{-1},\qquad
///   \hat x^s_k = \hat x^+\_k + C_k(\hat x^s_{k+1} - \hat x^-\_{k+1}),$$
/// $$P^s_k = (I - C_k\Phi_k) P^+\_k (I - C_k\Phi_k)^\mathsf{T} +
///   C_k (Q_k + P^s_{k+1}) C_k^\mathsf{T}.$$
/// The covariance is written in this Joseph-like form, which equals the textbook
/// $P^+\_k + C_k(P^s_{k+1} - P^-\_{k+1})C_k^\mathsf{T}$ (use $C_k P^-\_{k+1} = P^+\_k
/// \Phi_k^\mathsf{T}$ and $P^-\_{k+1} = \Phi_k P^+\_k \Phi_k^\mathsf{T} + Q_k$) but is a sum
/// of positive semi-definite terms, so it stays symmetric positive semi-definite under
/// rounding; it is stored exactly symmetric. $C_k$ comes from the $LDL^\mathsf{T}$ solve
/// $C_k^\mathsf{T} = (P^-\_{k+1})^{-1}\Phi_k P^+\_k$.
///
/// `next` is record $k+1$ (its prediction, $\Phi_k$ and $Q_k$), `current` record $k$.
///
/// # Errors
/// [`Error::NotPositiveDefinite`] if $P^-\_{k+1}$ cannot be factorized;
/// [`Error::NonFiniteResult`] if the result overflows.
pub fn rts_step<T: Real, const N: usize>(
    current: &FilterRecord<T, N>,
    next: &FilterRecord<T, N>,
    smoothed_next: &Estimate<T, N>,
) -> Result<Estimate<T, N>, Error> {
    let phi = &next.transition_matrix;
    let p = &current.filtered.covariance;
    let factor = Ldlt::new(&next.predicted.covariance, Quantity::Covariance)?;
    let ct = factor.solve(&(phi * p));
    let c = ct.transpose();
    let x = current.filtered.state + c * (smoothed_next.state - next.predicted.state);
    let a = SMatrix::<T, N, N>::identity() - c * phi;
    let ps = symmetrize(
        &(a * p * a.transpose() + c * (next.process_noise + smoothed_next.covariance) * ct),
    );
    ensure_finite_result(&x, Quantity::State)?;
    ensure_finite_result(&ps, Quantity::Covariance)?;
    Ok(Estimate {
        state: x,
        covariance: ps,
    })
}

/// Smooths a recorded forward pass into `out` (the same length): `out[k]` is
/// $(\hat x^s_k, P^s_k)$ given all measurements, by [`rts_step`] backwards from
/// $\hat x^s_K = \hat x^+\_K$. Works on slices and allocates nothing (`no_std`).
///
/// # Errors
/// [`Error::InvalidParameter`] if the lengths differ; as [`rts_step`]. On error `out` may be
/// partly written.
pub fn rts_smooth_into<T: Real, const N: usize>(
    records: &[FilterRecord<T, N>],
    out: &mut [Estimate<T, N>],
) -> Result<(), Error> {
    if records.len() != out.len() {
        return Err(Error::InvalidParameter {
            name: "out.len()",
            value: out.len() as f64,
            requirement: "equal to records.len()",
        });
    }
    let Some(last) = records.last() else {
        return Ok(());
    };
    let mut smoothed = last.filtered;
    for k in (0..records.len()).rev() {
        if let (Some(current), Some(next)) = (records.get(k), records.get(k + 1)) {
            smoothed = rts_step(current, next, &smoothed)?;
        }
        if let Some(slot) = out.get_mut(k) {
            *slot = smoothed;
        }
    }
    Ok(())
}

/// Smooths a recorded forward pass: [`rts_smooth_into`] into a new `Vec`.
///
/// # Errors
/// As [`rts_step`].
#[cfg(feature = "alloc")]
pub fn rts_smooth<T: Real, const N: usize>(
    records: &[FilterRecord<T, N>],
) -> Result<alloc::vec::Vec<Estimate<T, N>>, Error> {
    let mut out: alloc::vec::Vec<Estimate<T, N>> = records.iter().map(|r| r.filtered).collect();
    rts_smooth_into(records, &mut out)?;
    Ok(out)
}

/// A [`KalmanFilter`] in any covariance form that records its forward pass for the
/// smoother (the records hold $P$ reconstructed from the form's factor): call
/// [`predict`](Self::predict) and [`update`](Self::update) as on the filter (variable $dt$,
/// steps without measurements, several updates per step), then
/// [`into_records`](Self::into_records) and [`rts_smooth`].
///
/// ```
/// use estim_core::prelude::*;
/// use estim_core::{ForwardPass, rts_smooth};
/// use nalgebra::{Matrix1, Vector1};
///
/// # fn main() -> Result<(), Error> {
/// let process = (
///     DiscreteLinearSystem::new(Matrix1::<f64>::new(1.0))?,
///     DiscreteNoise::new(Matrix1::new(0.1))?,
/// );
/// let sensor = LinearMeasurement::new(Matrix1::new(1.0), Matrix1::new(1.0))?;
/// let mut pass = ForwardPass::new(KalmanFilter::new(Estimate::new(Vector1::new(0.0), Matrix1::new(10.0))?));
/// for (k, z) in [1.0, 1.2, 0.9, 1.1].into_iter().enumerate() {
///     if k > 0 {
///         pass.predict(&process, 1.0)?;
///     }
///     pass.update(&sensor, &Vector1::new(z))?;
/// }
/// let records = pass.into_records();
/// let smoothed = rts_smooth(&records)?;
/// // Smoothing uses later measurements too: never less certain than filtering.
/// for (s, r) in smoothed.iter().zip(&records) {
///     assert!(s.covariance()[0] <= r.filtered.covariance()[0]);
/// }
/// # Ok(()) }
/// ```
#[cfg(feature = "alloc")]
#[derive(Debug, Clone)]
pub struct ForwardPass<T: Real, const N: usize, F: CovarianceForm = Joseph> {
    filter: KalmanFilter<T, N, F>,
    records: alloc::vec::Vec<FilterRecord<T, N>>,
    /// The record being filled: its prediction and transition (the filtered part is the
    /// filter's current estimate until the next predict).
    pending: FilterRecord<T, N>,
}

#[cfg(feature = "alloc")]
impl<T: Real, const N: usize, F: CovarianceForm> ForwardPass<T, N, F> {
    /// Starts recording at the filter's current estimate (record 0).
    pub fn new(filter: KalmanFilter<T, N, F>) -> Self {
        let e = filter.estimate();
        Self {
            pending: FilterRecord {
                time: filter.time(),
                predicted: e,
                filtered: e,
                transition_matrix: SMatrix::identity(),
                process_noise: SMatrix::zeros(),
            },
            filter,
            records: alloc::vec::Vec::new(),
        }
    }

    /// [`KalmanFilter::predict`], closing the current record and opening the next.
    ///
    /// # Errors
    /// As [`KalmanFilter::predict`]; nothing is recorded then.
    pub fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        process: &P,
        dt: T,
    ) -> Result<(), Error> {
        let mut done = self.pending;
        done.filtered = self.filter.estimate();
        let DiscreteStep {
            transition_matrix,
            process_noise,
            ..
        } = self.filter.predict_step(process, dt)?;
        self.records.push(done);
        let e = self.filter.estimate();
        self.pending = FilterRecord {
            time: self.filter.time(),
            predicted: e,
            filtered: e,
            transition_matrix: transition_matrix.into_owned(),
            process_noise: process_noise.into_owned(),
        };
        Ok(())
    }

    /// [`KalmanFilter::update`].
    ///
    /// # Errors
    /// As [`KalmanFilter::update`].
    pub fn update<H, const M: usize>(
        &mut self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<crate::Innovation<T, M>, Error>
    where
        H: MeasurementJacobian<T, N, M> + ?Sized,
    {
        self.filter.update(model, z)
    }

    /// The filter being recorded.
    pub fn filter(&self) -> &KalmanFilter<T, N, F> {
        &self.filter
    }

    /// The records so far, the current one included: `time`, prediction, filtered estimate.
    pub fn into_records(mut self) -> alloc::vec::Vec<FilterRecord<T, N>> {
        self.pending.filtered = self.filter.estimate();
        self.records.push(self.pending);
        self.records
    }
}
