//! The local-navigation-frame strapdown mechanization of the guide's [3-D strapdown INS][] (Groves
//! §5.4–5.5) and the map between the nominal solution and the 15-state error.
//!
//! [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins

use super::{ERROR_STATES, ImuErrorModel, index, skew, usable_latitude, wrap_longitude};
use crate::Mechanization;
use crate::earth::{Geodetic, earth_rate, normal_gravity, transport_rate};
use crate::inertial::{ImuIncrement, NavState};
use estim_core::{Error, Quantity, Real};
use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};

/// A 3-D navigation solution with the IMU bias estimates (the guide's [3-D strapdown INS][]):
/// position, velocity, attitude, and the accelerometer and gyro biases in the body frame.
///
/// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsSolution<T: Real> {
    /// Position, north-east-down velocity, attitude $C^n_b$.
    pub nav: NavState<T>,
    /// The accelerometer bias estimate $\hat b_a$, body frame, m/s².
    pub accel_bias: Vector3<T>,
    /// The gyro bias estimate $\hat b_g$, body frame, rad/s.
    pub gyro_bias: Vector3<T>,
}

impl<T: Real> InsSolution<T> {
    /// A solution with zero bias estimates.
    #[inline]
    pub fn new(nav: NavState<T>) -> Self {
        Self {
            nav,
            accel_bias: Vector3::zeros(),
            gyro_bias: Vector3::zeros(),
        }
    }

    /// Whether every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.nav.is_finite()
            && self
                .accel_bias
                .iter()
                .chain(self.gyro_bias.iter())
                .all(|x| x.is_finite())
    }

    /// This solution corrected by an error estimate $\delta x$ (the guide's [3-D strapdown INS][];
    /// truth ≈ estimate + error):
    /// $$L^{\prime} = L + \frac{\delta r_N}{R_N + h},\quad
    ///   \lambda^{\prime} = \lambda + \frac{\delta r_E}{(R_E + h)\cos L},\quad h^{\prime} = h - \delta r_D,$$
    /// $$v^{\prime} = v + \delta v,\qquad C^{\prime} = \mathrm{Exp}(-\psi)\\,C^n_b,\qquad
    ///   b_a^{\prime} = b_a + \delta b_a,\quad b_g^{\prime} = b_g + \delta b_g,$$
    /// the radii at $L$ ([`Geodetic::displaced`](crate::earth::Geodetic::displaced)), the
    /// longitude wrapped to $(-\pi, \pi]$, the quaternion re-normalized.
    ///
    /// The attitude correction is the quaternion product $q(-\psi) \otimes \hat q$, the
    /// exact rotation $\mathrm{Exp}(-\psi) = I - [\psi\times] + O(\psi^2)$: the error
    /// definition $C^n_b = (I - [\psi\times])\hat C^n_b$ to first order, and a rotation
    /// however large $\psi$ is, so that [`error_from`](Self::error_from) inverts it exactly.
    ///
    /// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
    pub fn corrected(&self, error: &SVector<T, ERROR_STATES>) -> Self {
        let block = |k: usize| Vector3::new(error[k], error[k + 1], error[k + 2]);
        let dr = block(index::POSITION);
        // δr = 0 (closed loop between aids) needs no radii: L + δr_N/(R_N + h) with
        // δr_N = ±0 is L + δr_N to the bit (a zero divided by a positive R_N + h keeps its
        // sign), and so λ + δr_E/((R_E + h) cos L), for every h > −R_N (R_E ≥ R_N, and
        // cos L > 0 off the poles).
        let mut position = if dr == Vector3::zeros() {
            let p = self.nav.position;
            Geodetic::new(p.latitude + dr[0], p.longitude + dr[1], p.height - dr[2])
        } else {
            self.nav.position.displaced(&dr)
        };
        position.longitude = wrap_longitude(position.longitude);
        let psi = block(index::ATTITUDE);
        // ψ = 0 leaves the attitude as it is, to the bit (no re-normalization).
        let attitude = if psi == Vector3::zeros() {
            self.nav.attitude
        } else {
            let mut q = UnitQuaternion::from_scaled_axis(-psi) * self.nav.attitude;
            q.renormalize();
            q
        };
        Self {
            nav: NavState::new(
                position,
                self.nav.velocity + block(index::VELOCITY),
                attitude,
            ),
            accel_bias: self.accel_bias + block(index::ACCEL_BIAS),
            gyro_bias: self.gyro_bias + block(index::GYRO_BIAS),
        }
    }

    /// The error of `estimate` with respect to this solution taken as the truth, truth minus
    /// estimate: the inverse of [`corrected`](Self::corrected),
    /// `estimate.corrected(&truth.error_from(&estimate)) == truth` to rounding:
    /// $$\delta r^n = \bigl((L - \hat L)(R_N + \hat h),\ (\lambda - \hat\lambda)(R_E + \hat h)\cos\hat L,\ -(h - \hat h)\bigr),\quad
    ///   \psi = -\mathrm{Log}(C^n_b\\,\hat C^{n\mathsf{T}}\_b),$$
    /// radii at $\hat L$, the longitude difference wrapped ([`Geodetic::ned_from`](crate::earth::Geodetic::ned_from)); the velocity and bias errors are differences.
    pub fn error_from(&self, estimate: &Self) -> SVector<T, ERROR_STATES> {
        let dr = self.nav.position.ned_from(&estimate.nav.position);
        let dv = self.nav.velocity - estimate.nav.velocity;
        let psi = -(self.nav.attitude * estimate.nav.attitude.inverse()).scaled_axis();
        let dba = self.accel_bias - estimate.accel_bias;
        let dbg = self.gyro_bias - estimate.gyro_bias;
        let mut x = SVector::<T, ERROR_STATES>::zeros();
        for (k, v) in [
            (index::POSITION, dr),
            (index::VELOCITY, dv),
            (index::ATTITUDE, psi),
            (index::ACCEL_BIAS, dba),
            (index::GYRO_BIAS, dbg),
        ] {
            x.fixed_rows_mut::<3>(k).copy_from(&v);
        }
        x
    }
}

/// The decay $d = e^{-\tau/T_b}$ of a Gauss–Markov bias's mean over a step and its mean
/// over the step relative to its start, $m = (1 - d)\\,T_b/\tau$ (both 1 for a random
/// walk, rate $1/T_b = 0$).
#[inline]
fn bias_factors<T: Real>(rate: T, dt: T) -> (T, T) {
    if rate == T::zero() {
        (T::one(), T::one())
    } else {
        let x = dt * rate;
        let d_minus_1 = (-x).exp_m1();
        (d_minus_1 + T::one(), -d_minus_1 / x)
    }
}

/// The refusal of a nominal solution that is not finite or not usable (at a pole).
#[inline]
fn nominal_refused() -> Error {
    Error::NonFiniteResult {
        quantity: Quantity::NominalSolution,
    }
}

/// `solution` if it is finite and its latitude is usable (not at a pole), else the refusal.
#[inline]
fn checked<T: Real>(solution: InsSolution<T>) -> Result<InsSolution<T>, Error> {
    if solution.is_finite() && usable_latitude(solution.nav.position.latitude) {
        Ok(solution)
    } else {
        Err(nominal_refused())
    }
}

/// The mean over the interval of the body-frame rotation at constant rate,
/// $\frac{1}{\tau}\int_0^\tau \mathrm{Exp}(\alpha\\,s/\tau)\\,ds$ (Groves eq. 5.84, the
/// $C^{b(-)}\_{\bar b}$ of §5.5.2):
/// $$A(\alpha) = I + \frac{1 - \cos a}{a^2}[\alpha\times] + \frac{1}{a^2}\Bigl(1 - \frac{\sin a}{a}\Bigr)[\alpha\times]^2,\qquad a = |\alpha|,$$
/// the coefficients by their Taylor series for small $a$ (no cancellation).
pub(crate) fn mean_rotation<T: Real>(alpha: &Vector3<T>) -> Matrix3<T> {
    let a2 = alpha.norm_squared();
    let one = T::one();
    let (c1, c2) = if a2 < T::lit(1e-2) {
        // (1 − cos a)/a² = Σ (−1)^k a^{2k}/(2k+2)!, (a − sin a)/a³ = Σ (−1)^k a^{2k}/(2k+3)!;
        // four terms leave under 3e-15 (relative) at a² = 1e-2, less below.
        let c1 = T::lit(0.5)
            - a2 * (T::lit(1.0 / 24.0) - a2 * (T::lit(1.0 / 720.0) - a2 * T::lit(1.0 / 40320.0)));
        let c2 = T::lit(1.0 / 6.0)
            - a2 * (T::lit(1.0 / 120.0)
                - a2 * (T::lit(1.0 / 5040.0) - a2 * T::lit(1.0 / 362_880.0)));
        (c1, c2)
    } else {
        let a = a2.sqrt();
        let s = (a * T::lit(0.5)).sin();
        (T::lit(2.0) * s * s / a2, (one - a.sin() / a) / a2)
    };
    let k = skew(alpha);
    Matrix3::identity() + k * c1 + k * k * c2
}

/// The local-navigation-frame strapdown mechanization of the guide's [3-D strapdown INS][] (Groves
/// §5.4, with the precision of §5.5 where it matters), on the increments $\Delta\theta^b$,
/// $\Delta v^b$ over $(t_{k-1}, t_k]$, $\tau = t_k - t_{k-1}$, with the nominal biases removed,
/// $\alpha = \Delta\theta - \bar b_g\tau$, $\upsilon = \Delta v - \bar b_a\tau$, where
/// $\bar b = \hat b^-(1 - e^{-\tau/T_b})T_b/\tau$ is the mean over the step of a
/// Gauss–Markov bias's decaying mean (its value for a random walk). From the
/// solution at $t_{k-1}$ (superscript $-$), with $\omega_{ie} = \omega_{ie}(L^-)$,
/// $\omega_{en}^- = \omega_{en}(L^-, h^-, v^-)$ ([`earth_rate`], [`transport_rate`]) and
/// $\omega_{in}^- = \omega_{ie} + \omega_{en}^-$, in Groves's order (his
/// `Nav_equations_NED`: the attitude last):
///
/// 1. **Specific force** with the mean attitude over the interval (Groves eq. 5.84–5.86):
///    $$\Delta v^n_{f} = \bar C^n_b\\,\upsilon,\qquad
///    \bar C^n_b = \bigl(I - \tfrac12[\omega_{in}^-\times]\tau\bigr)\\,C^n_b(-)\\,A(\alpha),$$
///    $A$ the mean body rotation at constant rate
///    ($I + \frac{1-\cos a}{a^2}[\alpha\times] + \frac{1}{a^2}(1 - \frac{\sin a}{a})[\alpha\times]^2$):
///    exact for a constant angular rate and specific force in the body frame; plus the
///    sculling term, $(I - \tfrac12[\omega_{in}^-\times]\tau)\\,C^n_b(-)\\,\beta$ (below).
/// 2. **Velocity** with the normal gravity ([`normal_gravity`], Somigliana: gravitation plus
///    centrifugal) at the mid-interval position predicted from $v^-$,
///    $g = g^n\bigl(L^- + \tfrac{\tau}{2}v_N^-/(R_N + h^-),\ h^- - \tfrac{\tau}{2}v_D^-\bigr)$, and
///    the Coriolis and transport terms (Groves eq. 5.54) on the mean velocity of the
///    interval, predicted once:
///    $$v^{\prime} = v^- + \Delta v^n_f + \bigl(g - (\omega_{en}^- + 2\omega_{ie})\times v^-\bigr)\tau,\qquad
///    v^+ = v^- + \Delta v^n_f + \bigl(g - (\omega_{en}^- + 2\omega_{ie})\times\tfrac12(v^- + v^{\prime})\bigr)\tau$$
///    (second order in $\tau$, where eq. 5.54, with $g$ and the Coriolis term at the start of
///    the interval, is first order in them: the gravity gradient's feedback on the vertical
///    velocity within the step, $\tfrac12\\,\partial g/\partial h\\,\delta v_D\tau^2$, is kept).
/// 3. **Position** by the trapezoid on the velocity (Groves eq. 5.56): height first, then
///    latitude with the new height, then longitude with the new latitude,
///    $$h^+ = h^- - \tfrac{\tau}2(v_D^- + v_D^+),\quad
///    L^+ = L^- + \tfrac{\tau}2\Bigl(\frac{v_N^-}{R_N(L^-) + h^-} + \frac{v_N^+}{R_N(L^-) + h^+}\Bigr),$$
///    $$\lambda^+ = \lambda^- + \tfrac{\tau}2\Bigl(\frac{v_E^-}{(R_E(L^-) + h^-)\cos L^-} + \frac{v_E^+}{(R_E(L^+) + h^+)\cos L^+}\Bigr),$$
///    the longitude wrapped to $(-\pi, \pi]$.
/// 4. **Attitude** (Groves eq. 5.73 and 5.77, with exact exponentials): the body rotation
///    $\mathrm{Exp}(\alpha)$ and the rotation of the navigation frame over the interval at
///    the mean rate $\bar\omega_{in} = \omega_{ie} + \tfrac12(\omega_{en}^- + \omega_{en}^+)$,
///    $\omega_{en}^+ = \omega_{en}(L^+, h^+, v^+)$,
///    $$C^{n}\_{b}(+) = \mathrm{Exp}(-\bar\omega_{in}\tau)\\,C^n_b(-)\\,\mathrm{Exp}(\alpha)
///    = C^n_b(-)\\,\bigl[\mathrm{Exp}(-C^n_b(-)^\mathsf{T}\bar\omega_{in}\tau)\\,\mathrm{Exp}(\alpha)\bigr],$$
///    as quaternion products, re-normalized, $\alpha$ with the coning correction (below),
///    $\alpha^{\prime}$; the two small rotations are combined first (at
///    rest they cancel, and in `f32` the large rotation would otherwise round away the
///    7e-7 rad an Earth-rate increment is at 100 Hz). For constant rates this is the exact
///    solution of $\dot C^n_b = C^n_b[\omega^b_{ib}\times] - [\omega^n_{in}\times]C^n_b$.
/// 5. **Biases**: the mean of each first-order Gauss–Markov bias decays,
///    $\hat b^+ = e^{-\tau/T_b}\\,\hat b^-$ (held for a random walk, $T_b = \infty$), so that
///    the bias error obeys the linear model of [`InsErrorModel`](super::InsErrorModel)
///    (and, with the mean $\bar b$ removed from the increments, its integral over the step).
///
/// **Coning and sculling** (Groves §5.5.4; [`IncrementCorrections`]). The increments are
/// integrals of the rates in the moving body axes, not the rotation vector and the body-frame
/// velocity change of the interval: where $\omega^b_{ib}$ changes direction within it, the
/// body's rotation differs from $\mathrm{Exp}(\alpha)$ by the coning term
/// $\tfrac12\int_0^\tau\alpha(t)\times\omega\\,dt$, and the velocity change in the axes at
/// $t_{k-1}$, $\int_0^\tau C^{b(-)}\_{b(t)} f\\,dt = \upsilon + \tfrac12\alpha\times\upsilon +$
/// (second order in $\alpha$) $+ \beta$, by the sculling term
/// $\beta = \tfrac12\int_0^\tau(\alpha(t)\times f + \upsilon(t)\times\omega)\\,dt$, with
/// $\alpha(t)$, $\upsilon(t)$ the integrals from $t_{k-1}$ to $t$. With
/// [`IncrementCorrections::TwoSample`] (the default) both are estimated from the previous
/// sample's increments $\alpha_{k-1}$, $\upsilon_{k-1}$ over $\tau_{k-1}$ (Groves eq.
/// 5.97–5.98, generalized to unequal intervals):
/// $$\alpha^{\prime} = \alpha + c\\,\alpha_{k-1}\times\alpha,\qquad
///   \beta = c\\,(\alpha_{k-1}\times\upsilon + \upsilon_{k-1}\times\alpha),\qquad
///   c = \frac{\tau^2}{6\\,\tau_{k-1}(\tau_{k-1} + \tau)},$$
/// $c = 1/12$ for equal intervals; both are exact for rates linear in time over the two
/// intervals. $\alpha^{\prime}$ replaces $\alpha$ in the attitude update (step 4), and
/// step 1 becomes $\Delta v^n_f = (I - \tfrac12[\omega_{in}^-\times]\tau)\\,C^n_b(-)
/// \bigl(A(\alpha)\\,\upsilon + \beta\bigr)$: the rotation term $\tfrac12\alpha\times\upsilon$
/// of Groves's eq. 5.98 is already $A(\alpha)\\,\upsilon$'s first order (with the raw
/// $\alpha$, which is the $\alpha(\tau)$ of the expansion), so only $\beta$ is added. The
/// error model's $\bar f^n = \Delta v^n_f/\tau$ ([`specific_force_increment`](Self::specific_force_increment)) includes $\beta$;
/// its bias blocks keep $\bar C^n_b$: the biases enter the corrections only through the
/// difference of the two samples, $-c\\,\delta b_g\times(\tau_{k-1}\upsilon - \tau\upsilon_{k-1})$
/// in $\beta$ and $-c\\,\delta b_g\times(\tau_{k-1}\alpha - \tau\alpha_{k-1})$ in $\alpha^{\prime}$
/// (and $\delta b_a$ through the latter's difference in $\beta$), which $\Phi$ leaves out: at a
/// jerk of 24 m/s³ at 100 Hz they are 4e-3 of $\Phi$'s own, second-order, velocity ←
/// gyro-bias term, less at realistic rates of change.
///
/// The previous increments are kept **raw** (as measured), with their interval, and
/// compensated at each step with the current bias estimates,
/// $\alpha_{k-1} = \Delta\theta_{k-1} - \bar b_g\tau_{k-1}$,
/// $\upsilon_{k-1} = \Delta v_{k-1} - \bar b_a\tau_{k-1}$: after a closed-loop
/// [`feed_back`](Mechanization::feed_back) both samples are compensated with the same,
/// better, estimate, and a bias enters only through the difference of the two increments
/// (kept compensated with the bias of their own step, a change $\delta b_g$ of the estimate
/// would enter through $\upsilon_{k-1}\times\delta b_g$ itself, some hundred times more). The first sample after [`new`](Self::new) or [`reset`](Self::reset) has no
/// previous one: it is taken equal to the current one (constant rates over the two
/// intervals), which makes both corrections zero for that sample; a stream that goes on
/// across a reset can hand the last sample over with
/// [`set_previous_increment`](Self::set_previous_increment).
///
/// **Position in working precision.** One step moves the latitude by $v_N\tau/(R_N + h)$,
/// about 8e-8 rad at 50 m/s and 100 Hz: in `f32` that is about one unit in the last place
/// of a latitude near 45°, so a plain sum $L + \Delta L$ would round half of every step
/// away (522 m after a 10-minute figure-of-eight). Latitude, longitude and height are
/// therefore accumulated by compensated (Kahan) summation: the rounding error of each
/// addition is carried into the next step's increment, and the reported position is the
/// sum rounded once. In `f64` the carry is below 1e-9 m and changes results only in their
/// last bits. [`reset`](Self::reset) clears the carry; a closed-loop
/// [`feed_back`](Mechanization::feed_back) keeps it (the correction is added to the
/// rounded position, the carry still describes the part of it below the last place).
///
/// A step, a feedback or a construction that would give a non-finite solution, or a
/// latitude within $\sqrt\varepsilon$ of a pole (where the NED frame has no heading), is
/// refused and changes nothing.
///
/// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Strapdown<T: Real> {
    solution: InsSolution<T>,
    accel_bias_rate: T,
    gyro_bias_rate: T,
    /// $\Delta\theta/\tau$ of the last step (the raw gyro rate), for the lever arm.
    measured_rate: Vector3<T>,
    /// Whether the two-sample corrections are made.
    corrections: IncrementCorrections,
    /// The raw increments of the last step and its interval (none before the first step).
    previous: Option<(ImuIncrement<T>, T)>,
    /// The compensated-summation carry of latitude, longitude and height: minus the part
    /// of the accumulated increments the rounded position lost.
    carry: Vector3<T>,
    /// $\bar C^n_b$ of the last step (step 1; the identity before the first), for the
    /// error model.
    mean_attitude: Matrix3<T>,
    /// $\Delta v^n_f$ of the last step (step 1, the sculling term included; zero before
    /// the first), for the error model.
    specific_force_increment: Vector3<T>,
}

/// Which coning and sculling corrections a [`Strapdown`] makes (Groves §5.5.4; see
/// [`Strapdown`]).
///
/// The two-sample corrections model the rates' change within a sample by the difference of
/// successive *integrated* increments. That is right for an IMU that outputs
/// $\Delta\theta = \int\omega\\,dt$, $\Delta v = \int f\\,dt$ (the guide's [3-D strapdown INS][]:
/// the usual output of navigation-grade units, and of the trajectory generator); for a
/// **rate-output** IMU, whose samples $\Delta\theta = \omega(t_k)\\,\tau$ are point values, the
/// same difference is not the within-sample coning and the "correction" is an error of its own
/// size: use [`None`](Self::None) there.
///
/// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IncrementCorrections {
    /// The two-sample coning and sculling corrections (for integrating IMUs; the default).
    #[default]
    TwoSample,
    /// None: the increments are used as the rotation vector and the (rotation-compensated
    /// by $A(\alpha)$) velocity change of the sample, exact only for rates of constant
    /// direction (a rate-output IMU).
    None,
}

impl<T: Real> Strapdown<T> {
    /// A mechanization starting at `initial`, with the bias time constants of `imu` (the
    /// decay of step 5).
    ///
    /// # Errors
    /// [`Error::NonFiniteResult`] for [`Quantity::NominalSolution`] if `initial` is not
    /// finite or its latitude is within $\sqrt\varepsilon$ of a pole.
    pub fn new(initial: InsSolution<T>, imu: &ImuErrorModel<T>) -> Result<Self, Error> {
        Ok(Self {
            solution: checked(initial)?,
            accel_bias_rate: imu.accel_bias().rate(),
            gyro_bias_rate: imu.gyro_bias().rate(),
            measured_rate: Vector3::zeros(),
            corrections: IncrementCorrections::TwoSample,
            previous: None,
            carry: Vector3::zeros(),
            mean_attitude: Matrix3::identity(),
            specific_force_increment: Vector3::zeros(),
        })
    }

    /// This mechanization with the given coning and sculling corrections (default
    /// [`IncrementCorrections::TwoSample`]).
    #[inline]
    #[must_use]
    pub fn with_corrections(mut self, corrections: IncrementCorrections) -> Self {
        self.corrections = corrections;
        self
    }

    /// The coning and sculling corrections made.
    #[inline]
    pub fn corrections(&self) -> IncrementCorrections {
        self.corrections
    }

    /// The raw increments of the last step and its interval, the $\Delta\theta_{k-1}$,
    /// $\Delta v_{k-1}$, $\tau_{k-1}$ of the two-sample corrections (none before the first
    /// step and after a [`reset`](Self::reset)).
    #[inline]
    pub fn previous_increment(&self) -> Option<(ImuIncrement<T>, T)> {
        self.previous
    }

    /// Sets the previous sample's raw increments over `dt`, for the first step's coning and
    /// sculling corrections (the sample before the start of a recording, or the last one
    /// before a [`reset`](Self::reset) of a stream that goes on).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `dt` unless `dt` is finite and $> 0$;
    /// [`Error::NonFiniteResult`] for [`Quantity::NominalSolution`] for a non-finite
    /// increment. Then nothing has changed.
    pub fn set_previous_increment(
        &mut self,
        increment: &ImuIncrement<T>,
        dt: T,
    ) -> Result<(), Error> {
        check_sample(increment, dt)?;
        self.previous = Some((*increment, dt));
        Ok(())
    }

    /// The nominal solution.
    #[inline]
    pub fn solution(&self) -> &InsSolution<T> {
        &self.solution
    }

    /// The nominal navigation state.
    #[inline]
    pub fn nav(&self) -> &NavState<T> {
        &self.solution.nav
    }

    /// Replaces the nominal solution (a re-initialization, an alignment's heading).
    ///
    /// # Errors
    /// As [`new`](Self::new); then nothing has changed.
    ///
    /// The previous increment of the coning and sculling corrections is forgotten (a
    /// re-initialization may follow a gap in the IMU stream, which the mechanization cannot
    /// see; a missing previous sample costs one sample's correction, a wrong one corrupts the
    /// step): the next step is a first one, or see
    /// [`set_previous_increment`](Self::set_previous_increment).
    pub fn reset(&mut self, solution: InsSolution<T>) -> Result<(), Error> {
        self.solution = checked(solution)?;
        self.previous = None;
        self.carry = Vector3::zeros();
        Ok(())
    }

    /// The nominal angular rate $\hat\omega^b_{ib} = \Delta\theta/\tau - \hat b_g$ of the
    /// last step (zero before the first), rad/s: the rate of the lever-arm term of a GNSS
    /// velocity.
    #[inline]
    pub fn angular_rate(&self) -> Vector3<T> {
        self.measured_rate - self.solution.gyro_bias
    }

    /// The mean attitude over the last step, $\bar C^n_b$ (step 1 of the mechanization; the
    /// identity before the first): the attitude of the error model's bias blocks
    /// $\mp\hat C^n_b$ over that step.
    #[inline]
    pub fn mean_attitude(&self) -> &Matrix3<T> {
        &self.mean_attitude
    }

    /// The specific-force increment of the last step in navigation-frame components,
    /// $\Delta v^n_f = \bar C^n_b\\,\upsilon + (I - \tfrac12[\omega_{in}^-\times]\tau)\\,C^n_b(-)\\,\beta$
    /// (step 1 of the mechanization, with the sculling term $\beta$; zero before the first),
    /// m/s: $\bar f^n = \Delta v^n_f/\tau$ is the $f^n$ of the error model's $[f^n\times]$
    /// block over that step.
    #[inline]
    pub fn specific_force_increment(&self) -> &Vector3<T> {
        &self.specific_force_increment
    }

    /// The two-sample corrections of the step (see the type's documentation): the corrected
    /// rotation vector $\alpha^{\prime} = \alpha + c\\,\alpha_{k-1}\times\alpha$ and the sculling
    /// term $\beta = c\\,(\alpha_{k-1}\times\upsilon + \upsilon_{k-1}\times\alpha)$,
    /// $c = \tau^2/(6\tau_{k-1}(\tau_{k-1} + \tau))$, the previous increments compensated with
    /// the current bias means `means` ([`compensated`](Self::compensated)); $(\alpha, 0)$
    /// without a previous sample or with [`IncrementCorrections::None`].
    fn coning_sculling(
        &self,
        alpha: &Vector3<T>,
        upsilon: &Vector3<T>,
        dt: T,
        means: (T, T),
    ) -> (Vector3<T>, Vector3<T>) {
        match (self.corrections, self.previous) {
            (IncrementCorrections::TwoSample, Some((previous, dt_prev))) => {
                let (alpha_prev, upsilon_prev) = self.compensated(&previous, dt_prev, means);
                let c = dt * dt / (T::lit(6.0) * dt_prev * (dt_prev + dt));
                (
                    alpha + alpha_prev.cross(alpha) * c,
                    (alpha_prev.cross(upsilon) + upsilon_prev.cross(alpha)) * c,
                )
            }
            _ => (*alpha, Vector3::zeros()),
        }
    }

    /// `input` over `span` with the biases removed at their means over the current step,
    /// $\Delta\theta - \bar b_g\\,\mathrm{span}$, $\Delta v - \bar b_a\\,\mathrm{span}$, each
    /// bias's mean over the step $\bar b = \hat b^-\\,(1 - e^{-\tau/T_b})\\,T_b/\tau$ (its start
    /// value for a random walk), `means` $= (\bar b_g/\hat b_g^-, \bar b_a/\hat b_a^-)$ from
    /// [`bias_factors`]: for the step's own sample (`span` $= \tau$) $\alpha$ and $\upsilon$;
    /// for the previous sample, `span` $= \tau_{k-1}$ (the bias's decay between the two
    /// intervals, a relative $\tau/T_b$ of a term that is itself second order, is neglected).
    #[inline]
    fn compensated(
        &self,
        input: &ImuIncrement<T>,
        span: T,
        (mean_g, mean_a): (T, T),
    ) -> (Vector3<T>, Vector3<T>) {
        let s = &self.solution;
        (
            input.dtheta - s.gyro_bias * (mean_g * span),
            input.dv - s.accel_bias * (mean_a * span),
        )
    }

    /// The solution one step ahead, without changing this one (the mechanization's
    /// [`propagate`](Mechanization::propagate) commits it).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `dt` unless `dt` is finite and $> 0$;
    /// [`Error::NonFiniteResult`] for [`Quantity::NominalSolution`] for a non-finite
    /// increment, or a result that is not finite or has reached a pole.
    pub fn step(&self, input: &ImuIncrement<T>, dt: T) -> Result<InsSolution<T>, Error> {
        self.advance(input, dt).map(|advanced| advanced.solution)
    }

    /// [`step`](Self::step), with what [`propagate`](Mechanization::propagate) keeps of it:
    /// the position's new compensated-summation carry, and step 1's $\bar C^n_b$ and
    /// $\Delta v^n_f$, about which the error model linearizes the step.
    fn advance(&self, input: &ImuIncrement<T>, dt: T) -> Result<Advanced<T>, Error> {
        check_sample(input, dt)?;
        let s = &self.solution;
        let (pos, v) = (s.nav.position, s.nav.velocity);
        let half = T::lit(0.5);
        // The biases' decay over the step and their means over it, once for the step.
        let (decay_a, mean_a) = bias_factors(self.accel_bias_rate, dt);
        let (decay_g, mean_g) = bias_factors(self.gyro_bias_rate, dt);
        let means = (mean_g, mean_a);
        let (alpha, upsilon) = self.compensated(input, dt, means);
        let (alpha_coned, beta) = self.coning_sculling(&alpha, &upsilon, dt, means);
        let w_ie = earth_rate(pos.latitude);
        let w_en = transport_rate(&pos, &v);
        let w_in = w_ie + w_en;

        // 1. Specific force with the mean attitude, plus the sculling term.
        let (mean_attitude, dv_f) =
            specific_force_increment(&s.nav.attitude, &w_in, &alpha, &upsilon, &beta, dt);

        // 2. Velocity: gravity at the mid-step position, Coriolis and transport on the
        // predicted mean velocity.
        let (r_n, r_e) = pos.radii();
        let h = pos.height;
        let mid = Geodetic::new(
            pos.latitude + half * dt * v[0] / (r_n + h),
            pos.longitude,
            h - half * dt * v[2],
        );
        let g = normal_gravity(&mid);
        let coriolis = w_en + w_ie * T::lit(2.0);
        let v_pred = v + dv_f + (g - coriolis.cross(&v)) * dt;
        let v_mean = (v + v_pred) * half;
        let v_new = v + dv_f + (g - coriolis.cross(&v_mean)) * dt;

        // 3. Position: height, latitude (old R_N, new height), longitude (new latitude).
        // Each sum compensated (Kahan): the carry of the last step's rounding is added to
        // the increment, and this sum's rounding becomes the next carry.
        let carry = self.carry;
        let (h_new, carry_h) = compensated_sum(h, -half * dt * (v[2] + v_new[2]), carry[2]);
        let (lat_new, carry_lat) = compensated_sum(
            pos.latitude,
            half * dt * (v[0] / (r_n + h) + v_new[0] / (r_n + h_new)),
            carry[0],
        );
        let (_, r_e_new) = crate::earth::radii_of_curvature(lat_new);
        let (lon_new, carry_lon) = compensated_sum(
            pos.longitude,
            half * dt
                * (v[1] / ((r_e + h) * pos.latitude.cos())
                    + v_new[1] / ((r_e_new + h_new) * lat_new.cos())),
            carry[1],
        );
        let mut position = pos;
        position.latitude = lat_new;
        position.longitude = wrap_longitude(lon_new);
        position.height = h_new;

        // 4. Attitude: C(+) = Exp(−ω̄_in τ) C(−) Exp(α) = C(−) Exp(−C(−)ᵀω̄_in τ) Exp(α), the
        // transport rate the mean of the two ends': the two small rotations are combined
        // first, so that where they cancel (at rest) no precision is lost to the large one.
        let w_frame = w_ie + (w_en + transport_rate(&position, &v_new)) * half;
        let frame = UnitQuaternion::from_scaled_axis(
            s.nav.attitude.inverse_transform_vector(&(-w_frame * dt)),
        );
        let mut attitude = s.nav.attitude * (frame * UnitQuaternion::from_scaled_axis(alpha_coned));
        attitude.renormalize();

        // 5. Biases: the Gauss–Markov means decay.
        let solution = checked(InsSolution {
            nav: NavState::new(position, v_new, attitude),
            accel_bias: s.accel_bias * decay_a,
            gyro_bias: s.gyro_bias * decay_g,
        })?;
        Ok(Advanced {
            solution,
            carry: Vector3::new(carry_lat, carry_lon, carry_h),
            mean_attitude,
            specific_force_increment: dv_f,
        })
    }
}

/// One step of a [`Strapdown`] ([`Strapdown::advance`]): the new solution and what
/// [`propagate`](Mechanization::propagate) keeps of the step besides.
struct Advanced<T: Real> {
    /// The solution at the end of the step.
    solution: InsSolution<T>,
    /// The compensated-summation carry of the new position.
    carry: Vector3<T>,
    /// $\bar C^n_b$, the mean attitude over the step.
    mean_attitude: Matrix3<T>,
    /// $\Delta v^n_f$, the specific-force increment (the sculling term included).
    specific_force_increment: Vector3<T>,
}

/// $x + \Delta$ by compensated (Kahan) summation with the carry $c$ of the sums before:
/// $y = \Delta - c$, $s = x + y$, and the new carry $(s - x) - y$, minus what the rounding of
/// $s$ lost of $y$ (exact when $|x| \ge |y|$, as for a position and its one-step increment).
#[inline]
fn compensated_sum<T: Real>(x: T, delta: T, carry: T) -> (T, T) {
    let y = delta - carry;
    let sum = x + y;
    (sum, (sum - x) - y)
}

/// The mean attitude over the interval, $\bar C^n_b = (I - \tfrac12[\omega_{in}\times]\tau)\\,C^n_b\\,A(\alpha)$,
/// and the specific-force increment
/// $\Delta v^n_f = \bar C^n_b\\,\upsilon + (I - \tfrac12[\omega_{in}\times]\tau)\\,C^n_b\\,\beta$
/// (step 1 of [`Strapdown`]; $\beta = 0$ adds nothing, to the bit).
#[inline]
fn specific_force_increment<T: Real>(
    attitude: &UnitQuaternion<T>,
    w_in: &Vector3<T>,
    alpha: &Vector3<T>,
    upsilon: &Vector3<T>,
    beta: &Vector3<T>,
    dt: T,
) -> (Matrix3<T>, Vector3<T>) {
    let frame = Matrix3::identity() - skew(w_in) * (T::lit(0.5) * dt);
    let c = attitude.to_rotation_matrix();
    let mean = frame * c.matrix() * mean_rotation(alpha);
    let dv_f = if *beta == Vector3::zeros() {
        mean * upsilon
    } else {
        mean * upsilon + frame * (c * beta)
    };
    (mean, dv_f)
}

/// The refusal of a sample: `dt` not finite and $> 0$, or a non-finite increment.
#[inline]
fn check_sample<T: Real>(input: &ImuIncrement<T>, dt: T) -> Result<(), Error> {
    if !(dt.is_finite() && dt > T::zero()) {
        return Err(Error::InvalidParameter {
            name: "dt",
            value: dt.to_f64(),
            requirement: "finite and > 0",
        });
    }
    if input.is_finite() {
        Ok(())
    } else {
        Err(nominal_refused())
    }
}

impl<T: Real> Mechanization<T, ERROR_STATES> for Strapdown<T> {
    /// One IMU sample, the increments over the step.
    type Input = ImuIncrement<T>;
    /// The solution with its bias estimates.
    type Solution = InsSolution<T>;

    /// [`step`](Strapdown::step), committed, the raw `input` and `dt` kept as the previous
    /// sample of the next step's coning and sculling corrections.
    fn propagate(&mut self, input: &ImuIncrement<T>, dt: T) -> Result<(), Error> {
        let advanced = self.advance(input, dt)?;
        self.solution = advanced.solution;
        self.carry = advanced.carry;
        self.mean_attitude = advanced.mean_attitude;
        self.specific_force_increment = advanced.specific_force_increment;
        self.measured_rate = input.dtheta / dt;
        self.previous = Some((*input, dt));
        Ok(())
    }

    /// [`InsSolution::corrected`] of the nominal solution.
    fn corrected(&self, error: &SVector<T, ERROR_STATES>) -> InsSolution<T> {
        self.solution.corrected(error)
    }

    /// The nominal solution becomes [`corrected`](Mechanization::corrected)`(δx)`:
    /// $r \mathrel{+}= \delta r$ through $R_N$, $R_E$, $v \mathrel{+}= \delta v$,
    /// $C^n_b \leftarrow \mathrm{Exp}(-\psi)\\,C^n_b$, biases $\mathrel{+}= \delta b$
    /// (the guide's [3-D strapdown INS][] closed loop). Afterwards `corrected(0)` is, to the bit,
    /// what `corrected(δx)` was.
    ///
    /// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
    fn feed_back(&mut self, error: &SVector<T, ERROR_STATES>) -> Result<(), Error> {
        self.solution = checked(self.solution.corrected(error))?;
        Ok(())
    }
}
