//! Aiding for land vehicles and standstills: the standstill detector with its zero-velocity
//! (ZUPT) and zero-angular-rate (ZARU) updates, the non-holonomic constraint (NHC) at a
//! point of the rear axle with the IMU-to-vehicle mounting angles as states, and odometer
//! (wheel-speed) aiding with an optional scale-factor state (Groves 2013, §15.3–15.4 and
//! §16.1; Shin 2005, *Estimation Techniques for Low-Cost Inertial Navigation*, ch. 4).
//!
//! The standstill updates work on any 3-D aiding loop whose mechanization is an
//! [`Inertial`] one (the 15-state [`InsGnssFilter`](super::InsGnssFilter) and the
//! land-vehicle filter alike). The constraint and the odometer need the mounting (and the
//! scale factor) as states: [`LandVehicle`] is the mechanization of an `N`-state error
//! (`N` = [`LAND_STATES`] = 17 with the two mounting angles,
//! [`LAND_ODOMETER_STATES`] = 18 with the odometer's scale factor too), [`LandErrorModel`]
//! its error model (the 15-state one, the extra states constant), [`LandFilter`] the loop.
//! The 15-state filter is unchanged when these aids are not used.

use super::{
    ERROR_STATES, GnssAiding, GnssInnovation, GnssMeasurement, InsErrorModel, InsSolution,
};
use super::{Strapdown, index, skew};
use crate::earth::{earth_rate, normal_gravity};
use crate::inertial::{GnssFix, ImuIncrement};
use crate::{ErrorInterval, ErrorProcess, ErrorStateFilter, ImuErrorModel, Mechanization};
use estim_core::params::{finite, positive};
use estim_core::{CovarianceForm, Error, Innovation, LinearMeasurement, Real, Step};
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector3};

/// The error-state dimension of the land-vehicle filter with the two mounting angles: 17.
pub const LAND_STATES: usize = 17;
/// The error-state dimension with the odometer's scale factor as well: 18.
pub const LAND_ODOMETER_STATES: usize = 18;

/// The offsets of the land-vehicle filter's extra states (after the 15 of
/// [`index`](super::index)).
pub mod land_index {
    /// The mounting pitch error, rad.
    pub const MOUNT_PITCH: usize = 15;
    /// The mounting yaw error, rad.
    pub const MOUNT_YAW: usize = 16;
    /// The odometer scale-factor error (dimensionless), in the 18-state filter.
    pub const ODOMETER_SCALE: usize = 17;
}

/// A mechanization built on a [`Strapdown`]: the standstill updates read its nominal
/// solution and the IMU's last rate through it.
pub trait Inertial<T: Real> {
    /// The strapdown mechanization.
    fn strapdown(&self) -> &Strapdown<T>;
}

impl<T: Real> Inertial<T> for Strapdown<T> {
    #[inline]
    fn strapdown(&self) -> &Strapdown<T> {
        self
    }
}

/// A mechanization the land-vehicle constraint and the odometer aid
/// ([`VehicleConstraint`]): its mounting angles and odometer scale factor, where they are
/// states of the error (the [`LandVehicle`]); where they are not (the 15-state
/// [`Strapdown`]), the constraint's fixed mounting is used and the scale factor is 0.
pub trait VehicleMechanization<T: Real>: Inertial<T> {
    /// The mounting angles (roll, pitch, yaw, rad) when pitch and yaw are states 15, 16.
    fn mounting_states(&self) -> Option<Vector3<T>>;
    /// The odometer's scale-factor error when it is state 17.
    fn scale_state(&self) -> Option<T>;
}

impl<T: Real> VehicleMechanization<T> for Strapdown<T> {
    #[inline]
    fn mounting_states(&self) -> Option<Vector3<T>> {
        None
    }
    #[inline]
    fn scale_state(&self) -> Option<T> {
        None
    }
}

/// $H$ of the base states (`M × 15`) placed in the first 15 columns of an `M × N` matrix.
fn embed<T: Real, const M: usize, const N: usize>(
    h: &SMatrix<T, M, ERROR_STATES>,
) -> SMatrix<T, M, N> {
    let mut out = SMatrix::<T, M, N>::zeros();
    out.fixed_view_mut::<M, ERROR_STATES>(0, 0).copy_from(h);
    out
}

/// A diagonal $R = \sigma^2 I$ of `M` rows, $\sigma$ finite and $> 0$.
fn isotropic<T: Real, const M: usize>(
    name: &'static str,
    sigma: T,
) -> Result<SMatrix<T, M, M>, Error> {
    let s = positive(name, sigma)?;
    Ok(SMatrix::<T, M, M>::identity() * (s * s))
}

// ---------------------------------------------------------------------------------------
// Standstill
// ---------------------------------------------------------------------------------------

/// The statistics of one window of IMU samples, from [`StandstillDetector::push`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandstillWindow<T: Real> {
    /// The window's duration, s.
    pub duration: T,
    /// The mean measured angular rate $\bar{\tilde\omega}^b = \sum\Delta\theta / \sum\tau$,
    /// rad/s (the ZARU's measurement).
    pub mean_rate: Vector3<T>,
    /// $\bigl|\\,|\bar{\tilde f}^b| - g\bigr|$, m/s².
    pub gravity_excess: T,
    /// The standard deviation of the samples' $|\tilde f|$, m/s².
    pub force_spread: T,
    /// The standard deviation of the samples' $|\tilde\omega|$, rad/s.
    pub rate_spread: T,
    /// Whether the IMU's statistics are those of a vehicle at rest (all four tests passed;
    /// the speed test of [`StandstillDetector::is_still`] is the caller's).
    pub imu_still: bool,
}

/// The thresholds of the standstill detector, from the IMU's noise and bias
/// ([`StandstillDetector::from_imu`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandstillThresholds<T: Real> {
    /// On $\bigl|\\,|\bar{\tilde f}| - g\bigr|$, m/s².
    pub gravity_excess: T,
    /// On the spread of $|\tilde f|$ per sample interval, m/s² (scaled by $1/\sqrt{\bar\tau}$
    /// at use: this is $\kappa N_a$).
    pub force_spread_density: T,
    /// On $|\bar{\tilde\omega}|$, rad/s.
    pub mean_rate: T,
    /// On the spread of $|\tilde\omega|$ per sample interval ($\kappa N_g$).
    pub rate_spread_density: T,
    /// On the navigation solution's horizontal speed, m/s (plus 3σ of its error).
    pub speed: T,
}

/// A standstill detector over consecutive windows of IMU samples (Groves 2013, §15.3.1;
/// Skog et al., *Zero-velocity detection — an algorithm evaluation*, IEEE Trans. Biomed.
/// Eng. 57(11), 2010, the "moving variance" and "magnitude" detectors).
///
/// Over a window of at least `window` seconds the detector forms the mean specific force
/// and angular rate and the spread (standard deviation) of the samples' magnitudes
/// $|\tilde f_k| = |\Delta v_k|/\tau_k$, $|\tilde\omega_k| = |\Delta\theta_k|/\tau_k$; the
/// IMU says "still" when, with $\kappa = 3$, $n$ samples of mean interval $\bar\tau$,
/// $N_a$, $N_g$ the random walks and $\sigma_{b_a}$, $\sigma_{b_g}$ the bias σ of the model:
///
/// - $\bigl|\\,|\bar{\tilde f}| - g\bigr| \le 3\sqrt3\\,\sigma_{b_a} + \kappa N_a/\sqrt{n\bar\tau}$,
/// - $\mathrm{sd}(|\tilde f_k|) \le \kappa N_a/\sqrt{\bar\tau}$,
/// - $|\bar{\tilde\omega}| \le |\omega_{ie}| + 3\sqrt3\\,\sigma_{b_g} + \kappa\sqrt3 N_g/\sqrt{n\bar\tau}$,
/// - $\mathrm{sd}(|\tilde\omega_k|) \le \kappa N_g/\sqrt{\bar\tau}$.
///
/// A cruise on a smooth road, or a steady turn at a low rate, can pass these tests: a
/// constant rate and a constant force are what a vehicle at rest shows too, and a
/// simulated IMU has no vibration. So [`is_still`](Self::is_still) also asks the
/// navigation solution's speed to be below [`StandstillThresholds::speed`] plus three of
/// its σ: a zero-velocity update at cruise speed is an error of hundreds of metres after an
/// outage, a missed standstill costs a few updates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandstillDetector<T: Real> {
    window: T,
    thresholds: StandstillThresholds<T>,
    // The open window's sums.
    n: usize,
    duration: T,
    dtheta: Vector3<T>,
    dv: Vector3<T>,
    force: T,
    force2: T,
    rate: T,
    rate2: T,
}

/// The detector's κ: thresholds at three standard deviations.
const KAPPA: f64 = 3.0;

impl<T: Real> StandstillDetector<T> {
    /// A detector over windows of `window` s (≥ 1 s is usual), its thresholds from `imu`
    /// (the type's documentation) and a speed threshold `speed` (m/s; 0.5 is usual).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `standstill_window` or `standstill_speed`
    /// unless finite and $> 0$.
    pub fn from_imu(imu: &ImuErrorModel<T>, window: T, speed: T) -> Result<Self, Error> {
        let window = positive("standstill_window", window)?;
        let speed = positive("standstill_speed", speed)?;
        let k = T::lit(KAPPA);
        let root3 = T::lit(3.0).sqrt();
        let thresholds = StandstillThresholds {
            gravity_excess: T::lit(3.0) * root3 * imu.accel_bias().sigma(),
            force_spread_density: k * imu.velocity_random_walk(),
            mean_rate: T::lit(crate::earth::wgs84::EARTH_RATE)
                + T::lit(3.0) * root3 * imu.gyro_bias().sigma(),
            rate_spread_density: k * imu.angle_random_walk(),
            speed,
        };
        Ok(Self {
            window,
            thresholds,
            n: 0,
            duration: T::zero(),
            dtheta: Vector3::zeros(),
            dv: Vector3::zeros(),
            force: T::zero(),
            force2: T::zero(),
            rate: T::zero(),
            rate2: T::zero(),
        })
    }

    /// The thresholds.
    #[inline]
    pub fn thresholds(&self) -> &StandstillThresholds<T> {
        &self.thresholds
    }

    /// The window's length, s.
    #[inline]
    pub fn window(&self) -> T {
        self.window
    }

    /// Adds one IMU sample (increments over `dt`, `dt` finite and $> 0$, else the sample
    /// is ignored); when the open window has reached its length, closes it and returns its
    /// statistics (a new window starts with the next sample).
    pub fn push(
        &mut self,
        increment: &ImuIncrement<T>,
        dt: T,
        gravity: T,
        imu: &ImuErrorModel<T>,
    ) -> Option<StandstillWindow<T>> {
        if !(dt.is_finite() && dt > T::zero()) {
            return None;
        }
        let f = increment.dv.norm() / dt;
        let w = increment.dtheta.norm() / dt;
        self.n += 1;
        self.duration += dt;
        self.dtheta += increment.dtheta;
        self.dv += increment.dv;
        self.force += f;
        self.force2 += f * f;
        self.rate += w;
        self.rate2 += w * w;
        if self.duration < self.window {
            return None;
        }
        let n = T::lit(self.n as f64);
        let spread = |s: T, s2: T| {
            let mean = s / n;
            (s2 / n - mean * mean).max(T::zero()).sqrt()
        };
        let mean_rate = self.dtheta / self.duration;
        let mean_force = self.dv / self.duration;
        let tau = self.duration / n;
        let k = T::lit(KAPPA);
        let root3 = T::lit(3.0).sqrt();
        let th = &self.thresholds;
        let gravity_excess = (mean_force.norm() - gravity).abs();
        let force_spread = spread(self.force, self.force2);
        let rate_spread = spread(self.rate, self.rate2);
        let averaging = (n * tau).sqrt();
        let imu_still = gravity_excess
            <= th.gravity_excess + k * imu.velocity_random_walk() / averaging
            && force_spread <= th.force_spread_density / tau.sqrt()
            && mean_rate.norm() <= th.mean_rate + k * root3 * imu.angle_random_walk() / averaging
            && rate_spread <= th.rate_spread_density / tau.sqrt();
        let window = StandstillWindow {
            duration: self.duration,
            mean_rate,
            gravity_excess,
            force_spread,
            rate_spread,
            imu_still,
        };
        self.n = 0;
        self.duration = T::zero();
        self.dtheta = Vector3::zeros();
        self.dv = Vector3::zeros();
        self.force = T::zero();
        self.force2 = T::zero();
        self.rate = T::zero();
        self.rate2 = T::zero();
        Some(window)
    }

    /// Whether `window` is a standstill: the IMU's tests passed and the navigation
    /// solution's horizontal `speed` is below the speed threshold plus three times its σ
    /// `speed_sigma`.
    #[inline]
    pub fn is_still(&self, window: &StandstillWindow<T>, speed: T, speed_sigma: T) -> bool {
        window.imu_still && speed <= self.thresholds.speed + T::lit(3.0) * speed_sigma
    }
}

/// What [`Standstill`] has done: time declared still and updates made.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StandstillReport {
    /// The seconds in windows declared still.
    pub seconds_still: f64,
    /// The windows declared still.
    pub windows: usize,
    /// The zero-velocity updates made.
    pub zupts: usize,
    /// The zero-angular-rate updates made.
    pub zarus: usize,
}

/// Standstill detection with zero-velocity and zero-angular-rate updates (Groves 2013,
/// §15.3.2–15.3.3), for any 3-D aiding loop on an [`Inertial`] mechanization.
///
/// At the end of a window declared still ([`StandstillDetector`]):
///
/// - **ZUPT**: $z = v^n = 0$, residual $y = 0 - \hat v^n = \delta v^n + \nu$, $H = [0\ I\ 0\ 0\ 0]$,
///   $R = \sigma_{zupt}^2 I$ (σ 0.01–0.02 m/s);
/// - **ZARU**: the window's mean rate $\bar{\tilde\omega}^b = b_g + C^b_n\omega^n_{ie} + \nu$,
///   residual $y = \bar{\tilde\omega}^b - \hat b_g - \hat C^b_n\omega^n_{ie} = \delta b_g + \nu$,
///   $H = [0\ 0\ 0\ 0\ I]$, $R = (N_g^2/T)\\,I$ with $T$ the window's duration (the angle
///   random walk averaged over it). It makes the gyro biases observable within seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Standstill<T: Real> {
    detector: StandstillDetector<T>,
    imu: ImuErrorModel<T>,
    zupt_sigma: T,
    zaru: bool,
    report: StandstillReport,
}

impl<T: Real> Standstill<T> {
    /// Standstill updates with the detector `detector`, the IMU model `imu` (the ZARU's
    /// noise), the ZUPT's σ `zupt_sigma` (m/s) and ZARU on or off.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `zupt_sigma` unless finite and $> 0$.
    pub fn new(
        detector: StandstillDetector<T>,
        imu: ImuErrorModel<T>,
        zupt_sigma: T,
        zaru: bool,
    ) -> Result<Self, Error> {
        Ok(Self {
            detector,
            imu,
            zupt_sigma: positive("zupt_sigma", zupt_sigma)?,
            zaru,
            report: StandstillReport::default(),
        })
    }

    /// What has been done so far.
    #[inline]
    pub fn report(&self) -> StandstillReport {
        self.report
    }

    /// The detector.
    #[inline]
    pub fn detector(&self) -> &StandstillDetector<T> {
        &self.detector
    }

    /// Adds the IMU sample just propagated by `filter` (`increment` over `dt`) to the
    /// detector; at the end of a window declared still, makes a ZUPT and (if on) a ZARU on
    /// `filter`. Returns whether the window just closed was still (`None` while a window is
    /// open).
    ///
    /// # Errors
    /// As [`ErrorStateFilter::aid`]; the filter is then as the failed update left it
    /// (unchanged if the ZUPT failed, with the ZUPT made if the ZARU failed).
    pub fn step<const N: usize, M, P, F, I>(
        &mut self,
        filter: &mut ErrorStateFilter<T, N, M, P, F, I>,
        increment: &ImuIncrement<T>,
        dt: T,
    ) -> Result<Option<bool>, Error>
    where
        M: Mechanization<T, N, Input = ImuIncrement<T>> + Inertial<T>,
        P: ErrorProcess<T, N, M>,
        F: CovarianceForm,
        I: ErrorInterval<T, N>,
    {
        let nav = *filter.mechanization().strapdown().nav();
        let gravity = normal_gravity(&nav.position).norm();
        let Some(window) = self.detector.push(increment, dt, gravity, &self.imu) else {
            return Ok(None);
        };
        let sigma = filter.std_devs();
        let speed = nav.velocity.xy().norm();
        let speed_sigma = sigma[index::VELOCITY].hypot(sigma[index::VELOCITY + 1]);
        if !self.detector.is_still(&window, speed, speed_sigma) {
            return Ok(Some(false));
        }
        // ZUPT.
        let mut h = SMatrix::<T, 3, ERROR_STATES>::zeros();
        h.fixed_view_mut::<3, 3>(0, index::VELOCITY)
            .copy_from(&Matrix3::identity());
        let zupt = LinearMeasurement::new(
            embed::<T, 3, N>(&h),
            isotropic("zupt_sigma", self.zupt_sigma)?,
        )?;
        filter.aid(&zupt, &(-nav.velocity), &Vector3::zeros())?;
        self.report.zupts += 1;
        self.report.windows += 1;
        self.report.seconds_still += window.duration.to_f64();
        if self.zaru {
            let ins = filter.mechanization().strapdown();
            let c_bn = *ins.nav().attitude.to_rotation_matrix().matrix();
            let expected = ins.solution().gyro_bias
                + c_bn.transpose() * earth_rate(ins.nav().position.latitude);
            let sigma = self.imu.angle_random_walk() / window.duration.sqrt();
            let mut h = SMatrix::<T, 3, ERROR_STATES>::zeros();
            h.fixed_view_mut::<3, 3>(0, index::GYRO_BIAS)
                .copy_from(&Matrix3::identity());
            let zaru =
                LinearMeasurement::new(embed::<T, 3, N>(&h), isotropic("zaru_sigma", sigma)?)?;
            filter.aid(&zaru, &window.mean_rate, &expected)?;
            self.report.zarus += 1;
        }
        Ok(Some(true))
    }
}

// ---------------------------------------------------------------------------------------
// The land-vehicle mechanization and error model
// ---------------------------------------------------------------------------------------

/// The land-vehicle filter's solution: the INS's, the IMU-to-vehicle mounting angles and
/// the odometer's scale-factor error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandSolution<T: Real> {
    /// The INS solution.
    pub ins: InsSolution<T>,
    /// The mounting angles (roll, pitch, yaw) of the IMU in the vehicle, rad:
    /// $C^v_b = R_z(\psi_m) R_y(\theta_m) R_x(\phi_m)$.
    pub mounting: Vector3<T>,
    /// The odometer's scale-factor error $k$: it reads $(1 + k)\\,v^v_x$ (0 without the
    /// state).
    pub odometer_scale: T,
}

/// The mechanization of the land-vehicle filter: a [`Strapdown`] with the mounting angles
/// and, with `N` = 18, the odometer's scale factor, constants whose errors are states 15,
/// 16 (mounting pitch, yaw) and 17 (scale factor) of the `N`-state error ([`land_index`]).
/// The mounting roll is fixed at its initial value (the constraint hardly observes it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandVehicle<T: Real, const N: usize> {
    ins: Strapdown<T>,
    mounting: Vector3<T>,
    scale: T,
}

impl<T: Real, const N: usize> LandVehicle<T, N> {
    /// The mechanization `ins` with the mounting angles `mounting` (roll, pitch, yaw, rad).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `land_states` unless `N` is 17 or 18,
    /// `mounting` unless every angle is finite.
    pub fn new(ins: Strapdown<T>, mounting: Vector3<T>) -> Result<Self, Error> {
        if N != LAND_STATES && N != LAND_ODOMETER_STATES {
            return Err(Error::InvalidParameter {
                name: "land_states",
                value: N as f64,
                requirement: "17 (mounting) or 18 (mounting and odometer scale factor)",
            });
        }
        for x in mounting.iter() {
            finite("mounting", *x)?;
        }
        Ok(Self {
            ins,
            mounting,
            scale: T::zero(),
        })
    }

    /// The mounting angles (roll, pitch, yaw), rad.
    #[inline]
    pub fn mounting(&self) -> Vector3<T> {
        self.mounting
    }

    /// The odometer's scale-factor error.
    #[inline]
    pub fn odometer_scale(&self) -> T {
        self.scale
    }

    fn extras(&self, error: &SVector<T, N>) -> (Vector3<T>, T) {
        let mut m = self.mounting;
        m[1] += error[land_index::MOUNT_PITCH];
        m[2] += error[land_index::MOUNT_YAW];
        let scale = if N > land_index::ODOMETER_SCALE {
            self.scale + error[land_index::ODOMETER_SCALE]
        } else {
            self.scale
        };
        (m, scale)
    }
}

impl<T: Real, const N: usize> Inertial<T> for LandVehicle<T, N> {
    #[inline]
    fn strapdown(&self) -> &Strapdown<T> {
        &self.ins
    }
}

impl<T: Real, const N: usize> VehicleMechanization<T> for LandVehicle<T, N> {
    #[inline]
    fn mounting_states(&self) -> Option<Vector3<T>> {
        Some(self.mounting)
    }
    #[inline]
    fn scale_state(&self) -> Option<T> {
        (N > land_index::ODOMETER_SCALE).then_some(self.scale)
    }
}

fn base<T: Real, const N: usize>(error: &SVector<T, N>) -> SVector<T, ERROR_STATES> {
    error.fixed_rows::<ERROR_STATES>(0).into_owned()
}

impl<T: Real, const N: usize> Mechanization<T, N> for LandVehicle<T, N> {
    type Input = ImuIncrement<T>;
    type Solution = LandSolution<T>;

    fn propagate(&mut self, input: &ImuIncrement<T>, dt: T) -> Result<(), Error> {
        self.ins.propagate(input, dt)
    }

    fn corrected(&self, error: &SVector<T, N>) -> LandSolution<T> {
        let (mounting, odometer_scale) = self.extras(error);
        LandSolution {
            ins: self.ins.corrected(&base(error)),
            mounting,
            odometer_scale,
        }
    }

    fn feed_back(&mut self, error: &SVector<T, N>) -> Result<(), Error> {
        let (mounting, scale) = self.extras(error);
        if !(mounting.iter().all(|x| x.is_finite()) && scale.is_finite()) {
            return Err(Error::NonFiniteResult {
                quantity: estim_core::Quantity::NominalSolution,
            });
        }
        self.ins.feed_back(&base(error))?;
        self.mounting = mounting;
        self.scale = scale;
        Ok(())
    }
}

/// The error model of the land-vehicle filter: the 15-state [`InsErrorModel`] with the
/// mounting angles (and the scale factor) as random constants,
/// $\Phi = \mathrm{diag}(\Phi_{15}, I)$, $Q_d = \mathrm{diag}(Q_{d,15}, 0)$.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandErrorModel<T: Real, D> {
    ins: InsErrorModel<T, D>,
}

impl<T: Real, D> LandErrorModel<T, D> {
    /// The model on `ins`.
    pub fn new(ins: InsErrorModel<T, D>) -> Self {
        Self { ins }
    }

    /// The 15-state model.
    pub fn ins(&self) -> &InsErrorModel<T, D> {
        &self.ins
    }

    /// The initial covariance: `base` (the 15-state one,
    /// [`InsErrorModel::initial_covariance`]) with the mounting angles' σ `mounting_sigma`
    /// (rad) and, with `N` = 18, the scale factor's σ `scale_sigma`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `mounting_sigma` or `odometer_scale_sigma`
    /// unless finite and $> 0$.
    pub fn initial_covariance<const N: usize>(
        &self,
        base: &SMatrix<T, ERROR_STATES, ERROR_STATES>,
        mounting_sigma: T,
        scale_sigma: T,
    ) -> Result<SMatrix<T, N, N>, Error> {
        let m = positive("mounting_sigma", mounting_sigma)?;
        let s = positive("odometer_scale_sigma", scale_sigma)?;
        let mut p = SMatrix::<T, N, N>::zeros();
        p.fixed_view_mut::<ERROR_STATES, ERROR_STATES>(0, 0)
            .copy_from(base);
        for k in ERROR_STATES..N {
            p[(k, k)] = if k == land_index::ODOMETER_SCALE {
                s * s
            } else {
                m * m
            };
        }
        Ok(p)
    }
}

/// The error steps of [`LandErrorModel`] on each scalar (one implementation per scalar, as
/// [`InsErrorModel`]'s, which the blanket implementation for fixed models requires).
macro_rules! land_error_process {
    ($($scalar:ty),*) => {$(
        impl<D, const N: usize> ErrorProcess<$scalar, N, LandVehicle<$scalar, N>>
            for LandErrorModel<$scalar, D>
        where
            InsErrorModel<$scalar, D>: ErrorProcess<$scalar, ERROR_STATES, Strapdown<$scalar>>,
        {
            fn error_step(
                &self,
                before: &LandVehicle<$scalar, N>,
                after: &LandVehicle<$scalar, N>,
                input: &ImuIncrement<$scalar>,
                error: &SVector<$scalar, N>,
                step: Step<$scalar>,
                transition: &mut SMatrix<$scalar, N, N>,
                noise: &mut SMatrix<$scalar, N, N>,
            ) -> Result<SVector<$scalar, N>, Error> {
                extended_step(
                    &self.ins,
                    (before, after),
                    input,
                    error,
                    step,
                    transition,
                    noise,
                )
            }
        }
    )*};
}

land_error_process!(f32, f64);

/// $\Phi = \mathrm{diag}(\Phi_{15}, I)$, $Q_d = \mathrm{diag}(Q_{d,15}, 0)$ of the step from
/// `before` to `after`, into `phi` and `q`; the propagated error mean returned.
fn extended_step<T: Real, D, const N: usize>(
    ins: &InsErrorModel<T, D>,
    (before, after): (&LandVehicle<T, N>, &LandVehicle<T, N>),
    input: &ImuIncrement<T>,
    error: &SVector<T, N>,
    step: Step<T>,
    phi: &mut SMatrix<T, N, N>,
    q: &mut SMatrix<T, N, N>,
) -> Result<SVector<T, N>, Error>
where
    InsErrorModel<T, D>: ErrorProcess<T, ERROR_STATES, Strapdown<T>>,
{
    let mut phi15 = SMatrix::<T, ERROR_STATES, ERROR_STATES>::zeros();
    let mut q15 = SMatrix::<T, ERROR_STATES, ERROR_STATES>::zeros();
    let mean = ins.error_step(
        &before.ins,
        &after.ins,
        input,
        &base(error),
        step,
        &mut phi15,
        &mut q15,
    )?;
    // Entry by entry (an identity or zeros first, then the block, wrote every byte twice).
    for j in 0..N {
        for i in 0..N {
            let block = i < ERROR_STATES && j < ERROR_STATES;
            phi[(i, j)] = if block {
                phi15[(i, j)]
            } else if i == j {
                T::one()
            } else {
                T::zero()
            };
            q[(i, j)] = if block { q15[(i, j)] } else { T::zero() };
        }
    }
    let mut state = *error;
    state.fixed_rows_mut::<ERROR_STATES>(0).copy_from(&mean);
    Ok(state)
}

/// The land-vehicle aiding loop: the [`LandVehicle`] mechanization with the
/// [`LandErrorModel`] discretized by `D`, its covariance in the form `F` propagated as `I`
/// chooses ([`EverySample`](crate::EverySample) by default), `N` = 17 or 18.
pub type LandFilter<
    T,
    const N: usize,
    D = estim_core::VanLoan,
    F = estim_core::Joseph,
    I = crate::EverySample,
> = ErrorStateFilter<T, N, LandVehicle<T, N>, LandErrorModel<T, D>, F, I>;

impl<T: Real> GnssAiding<T> {
    /// [`aid`](GnssAiding::aid) for the land-vehicle filter: the same position (and
    /// velocity) measurement, its $H$ extended by zero columns for the mounting and scale
    /// states.
    ///
    /// # Errors
    /// As [`aid`](GnssAiding::aid).
    pub fn aid_vehicle<const N: usize, P, F, I>(
        &self,
        filter: &mut ErrorStateFilter<T, N, LandVehicle<T, N>, P, F, I>,
        fix: &GnssFix<T>,
    ) -> Result<GnssInnovation<T>, Error>
    where
        P: ErrorProcess<T, N, LandVehicle<T, N>>,
        F: CovarianceForm,
        I: ErrorInterval<T, N>,
    {
        fn extended<T: Real, const M: usize, const N: usize>(
            m: &GnssMeasurement<T, M>,
        ) -> Result<LinearMeasurement<T, N, M>, Error> {
            LinearMeasurement::new(embed(m.matrix()), *m.model().noise_covariance_matrix())
        }
        let ins = filter.mechanization().strapdown();
        if fix.velocity.is_some() {
            let m = self.position_velocity(ins, fix)?;
            filter
                .aid(&extended::<T, 6, N>(&m)?, m.residual(), &SVector::zeros())
                .map(GnssInnovation::PositionVelocity)
        } else {
            let m = self.position(ins, fix)?;
            filter
                .aid(&extended::<T, 3, N>(&m)?, m.residual(), &SVector::zeros())
                .map(GnssInnovation::Position)
        }
    }
}

// ---------------------------------------------------------------------------------------
// The non-holonomic constraint and the odometer
// ---------------------------------------------------------------------------------------

/// The velocity of a point of the vehicle in the vehicle's axes and its Jacobian with
/// respect to the land-vehicle error state (Shin 2005, §4.2; Groves 2013, §15.4.1):
/// $$v^v = C^v_b\\,\bigl(\hat C^b_n \hat v^n + \hat\omega^b_{nb}\times l^b\bigr),$$
/// $\hat\omega^b_{nb} = \hat\omega^b_{ib} - \hat C^b_n\omega^n_{ie}$ (the transport rate,
/// below $10^{-5}$ rad/s for a car, neglected), $l^b$ the lever arm from the IMU to the
/// point. With $C^b_n = \hat C^b_n(I + [\psi\times])$ and the truth-minus-estimate errors,
/// $$\delta v^v = C^v_b\bigl(\hat C^b_n\\,\delta v^n - (\hat C^b_n[\hat v^n\times] + [l^b\times]\hat C^b_n[\omega^n_{ie}\times])\\,\psi + [l^b\times]\\,\delta b_g\bigr) +
///   \frac{\partial v^v}{\partial\theta_m}\delta\theta_m + \frac{\partial v^v}{\partial\psi_m}\delta\psi_m,$$
/// $\partial v^v/\partial\psi_m = e_z\times v^v$,
/// $\partial v^v/\partial\theta_m = R_z(\psi_m)\\,\bigl(e_y\times R_y(\theta_m)R_x(\phi_m)v^b\bigr)$.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleConstraint<T: Real> {
    axle: Vector3<T>,
    sigma: T,
    mounting: Vector3<T>,
}

impl<T: Real> VehicleConstraint<T> {
    /// The constraint at the point `axle` (the lever arm from the IMU to the middle of the
    /// rear axle, body axes, m) with σ `sigma` (m/s) on the lateral and the vertical
    /// velocity.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `nhc_lever_arm` unless finite, `nhc_sigma`
    /// unless finite and $> 0$.
    pub fn new(axle: Vector3<T>, sigma: T) -> Result<Self, Error> {
        for x in axle.iter() {
            finite("nhc_lever_arm", *x)?;
        }
        Ok(Self {
            axle,
            sigma: positive("nhc_sigma", sigma)?,
            mounting: Vector3::zeros(),
        })
    }

    /// The same constraint with the fixed mounting angles `mounting` (roll, pitch, yaw,
    /// rad), used on a mechanization without mounting states (the 15-state filter: the
    /// mounting held, not estimated; default 0).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `mounting` unless every angle is finite.
    pub fn with_mounting(mut self, mounting: Vector3<T>) -> Result<Self, Error> {
        for x in mounting.iter() {
            finite("mounting", *x)?;
        }
        self.mounting = mounting;
        Ok(self)
    }

    /// The lever arm to the axle point, m.
    #[inline]
    pub fn axle(&self) -> &Vector3<T> {
        &self.axle
    }

    /// $v^v$ at the axle point and its Jacobian $\partial v^v/\partial\delta x$ (the type's
    /// documentation).
    pub fn vehicle_velocity<const N: usize, M: VehicleMechanization<T>>(
        &self,
        mech: &M,
    ) -> (Vector3<T>, SMatrix<T, 3, N>) {
        let ins = mech.strapdown();
        let nav = ins.nav();
        let c_nb = ins.nav().attitude.to_rotation_matrix().matrix().transpose();
        let w_ie = earth_rate(nav.position.latitude);
        let w_nb = ins.angular_rate() - c_nb * w_ie;
        let v_b = c_nb * nav.velocity + w_nb.cross(&self.axle);
        let states = mech.mounting_states().filter(|_| N > land_index::MOUNT_YAW);
        let m = states.unwrap_or(self.mounting);
        let c_bv = *Rotation3::from_euler_angles(m[0], m[1], m[2]).matrix();
        let v_v = c_bv * v_b;
        let mut h = SMatrix::<T, 3, N>::zeros();
        let a = c_bv * c_nb;
        h.fixed_view_mut::<3, 3>(0, index::VELOCITY).copy_from(&a);
        let arm_x = skew(&self.axle);
        h.fixed_view_mut::<3, 3>(0, index::ATTITUDE)
            .copy_from(&(-a * skew(&nav.velocity) - c_bv * arm_x * c_nb * skew(&w_ie)));
        h.fixed_view_mut::<3, 3>(0, index::GYRO_BIAS)
            .copy_from(&(c_bv * arm_x));
        if states.is_some() {
            let ry_rx = Rotation3::from_euler_angles(m[0], m[1], T::zero());
            let rz = Rotation3::from_euler_angles(T::zero(), T::zero(), m[2]);
            let d_pitch = rz * Vector3::y().cross(&(ry_rx * v_b));
            let d_yaw = Vector3::z().cross(&v_v);
            h.fixed_view_mut::<3, 1>(0, land_index::MOUNT_PITCH)
                .copy_from(&d_pitch);
            h.fixed_view_mut::<3, 1>(0, land_index::MOUNT_YAW)
                .copy_from(&d_yaw);
        }
        (v_v, h)
    }

    /// The non-holonomic constraint $z = [v^v_y, v^v_z] = 0$ on `filter`: residual
    /// $y = -[\hat v^v_y, \hat v^v_z]$, $H$ the lateral and vertical rows of
    /// [`vehicle_velocity`](Self::vehicle_velocity), $R = \sigma^2 I$.
    ///
    /// # Errors
    /// As [`ErrorStateFilter::aid`]; the filter is then unchanged.
    pub fn aid<const N: usize, M, P, F, I>(
        &self,
        filter: &mut ErrorStateFilter<T, N, M, P, F, I>,
    ) -> Result<Innovation<T, 2>, Error>
    where
        M: Mechanization<T, N> + VehicleMechanization<T>,
        P: ErrorProcess<T, N, M>,
        F: CovarianceForm,
        I: ErrorInterval<T, N>,
    {
        let (v, h3) = self.vehicle_velocity::<N, M>(filter.mechanization());
        let h = h3.fixed_rows::<2>(1).into_owned();
        let model = LinearMeasurement::new(h, isotropic("nhc_sigma", self.sigma)?)?;
        let z = SVector::<T, 2>::zeros();
        filter.aid(&model, &z, &SVector::<T, 2>::new(v[1], v[2]))
    }

    /// An odometer reading `speed` (m/s, σ `sigma`) at the axle point:
    /// $z = (1 + k)\\,v^v_x + \nu$, predicted $(1 + \hat k)\\,\hat v^v_x$, $H$ the forward
    /// row of [`vehicle_velocity`](Self::vehicle_velocity) times $1 + \hat k$ and, with the
    /// scale-factor state (`N` = 18), $\hat v^v_x$ in its column (Groves 2013, §16.1.1).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `odometer_sigma` unless finite and $> 0$; as
    /// [`ErrorStateFilter::aid`] (a non-finite speed among them); the filter is then
    /// unchanged.
    pub fn odometer<const N: usize, M, P, F, I>(
        &self,
        filter: &mut ErrorStateFilter<T, N, M, P, F, I>,
        speed: T,
        sigma: T,
    ) -> Result<Innovation<T, 1>, Error>
    where
        M: Mechanization<T, N> + VehicleMechanization<T>,
        P: ErrorProcess<T, N, M>,
        F: CovarianceForm,
        I: ErrorInterval<T, N>,
    {
        let mech = filter.mechanization();
        let (v, h3) = self.vehicle_velocity::<N, M>(mech);
        let k = mech
            .scale_state()
            .filter(|_| N > land_index::ODOMETER_SCALE);
        let scale = T::one() + k.unwrap_or_else(T::zero);
        let mut h = h3.fixed_rows::<1>(0).into_owned() * scale;
        if k.is_some() {
            h[(0, land_index::ODOMETER_SCALE)] = v[0];
        }
        let model = LinearMeasurement::new(h, isotropic("odometer_sigma", sigma)?)?;
        filter.aid(
            &model,
            &SVector::<T, 1>::new(speed),
            &SVector::<T, 1>::new(scale * v[0]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::earth::Geodetic;
    use crate::imu::ImuProfile;
    use crate::inertial::NavState;
    use nalgebra::UnitQuaternion;

    /// The Jacobian of [`VehicleConstraint::vehicle_velocity`] against central differences
    /// of $v^v$ after feeding back $\pm h\\,e_j$ (the error's own definition, through the
    /// mechanization's feedback), every column of the 18-state error.
    #[test]
    fn vehicle_velocity_jacobian_matches_finite_differences() {
        let imu = ImuProfile::IndustrialMems.error_model::<f64>().unwrap();
        let nav = NavState::new(
            Geodetic::from_degrees(45.0, 7.0, 200.0),
            Vector3::new(8.0, 5.0, -0.3),
            UnitQuaternion::from_euler_angles(0.05, -0.02, 0.6),
        );
        let mut sol = InsSolution::new(nav);
        sol.gyro_bias = Vector3::new(1e-4, -2e-4, 3e-4);
        let ins = Strapdown::new(sol, &imu).unwrap();
        let mut mech: LandVehicle<f64, 18> =
            LandVehicle::new(ins, Vector3::new(0.01, 0.02, 0.035)).unwrap();
        let increment = ImuIncrement {
            dtheta: Vector3::new(0.001, -0.0005, 0.002),
            dv: Vector3::new(0.01, 0.002, -0.098),
        };
        mech.propagate(&increment, 0.01).unwrap();
        mech.scale = 0.01;
        let c = VehicleConstraint::new(Vector3::new(-1.9, 0.1, 0.4), 0.1).unwrap();
        let (_, h) = c.vehicle_velocity::<18, _>(&mech);
        let step = 1e-6;
        for j in 0..18 {
            let at = |s: f64| {
                let mut m = mech;
                let mut e = SVector::<f64, 18>::zeros();
                e[j] = s;
                m.feed_back(&e).unwrap();
                c.vehicle_velocity::<18, _>(&m).0
            };
            let numeric = (at(step) - at(-step)) / (2.0 * step);
            for i in 0..3 {
                let tolerance = 1e-5 * (1.0 + numeric[i].abs());
                assert!(
                    (h[(i, j)] - numeric[i]).abs() < tolerance,
                    "H[{i}, {j}] = {} against {}",
                    h[(i, j)],
                    numeric[i]
                );
            }
        }
    }
}
