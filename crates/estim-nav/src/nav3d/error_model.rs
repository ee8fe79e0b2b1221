//! The 15-state error model of the 3-D INS (the guide's [3-D strapdown INS][]; Groves §14.2, eq.
//! 14.63–14.64), linearized about the nominal solution at every step.
//!
//! [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins

use super::{ERROR_STATES, ImuErrorModel, Strapdown, index, skew};
use crate::Mechanization;
use crate::earth::{
    Geodetic, earth_rate, normal_gravity_jacobian, radii_of_curvature, transport_rate, wgs84,
};
use crate::inertial::{ImuIncrement, NavState};
use estim_core::params::positive;
use estim_core::{
    ContinuousNoise, DiscreteStep, Discretizer, Error, Lent, Linearity, ProcessJacobian,
    ProcessModel, Real, Step, VanLoan,
};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// The number of white-noise inputs: $w = (n_a, n_g, w_{b_a}, w_{b_g})$.
const NOISE_INPUTS: usize = 12;

/// The 15-state error model of the 3-D INS (the guide's [3-D strapdown INS][]), continuous time,
/// $\dot{\delta x} = F\\,\delta x + G w$, about the nominal solution of a [`Strapdown`], and
/// its discretization over each step by the discretizer `D` ([`VanLoan`] by default; any
/// [`Discretizer`]: `FirstOrder`, `Trapezoid`, or the run-time `Method`).
///
/// The error state and its conventions are those of the [module](super) documentation:
/// $\delta r^n$ in north-east-down metres, $\delta v^n$, $\psi$ with
/// $C^n_b = (I - [\psi\times])\hat C^n_b$, $\delta b_a$, $\delta b_g$, all truth minus estimate.
/// $F$ is [`system_matrix`](Self::system_matrix); the noise is
/// $w = (n_a, n_g, w_{b_a}, w_{b_g})$ with
/// $$G = \begin{bmatrix} 0 & 0 & 0 & 0\\\\ -\hat C^n_b & 0 & 0 & 0\\\\ 0 & \hat C^n_b & 0 & 0\\\\
///   0 & 0 & I & 0\\\\ 0 & 0 & 0 & I\end{bmatrix},\qquad
///   Q = \mathrm{diag}(N_a^2 I,\ N_g^2 I,\ q_{b_a} I,\ q_{b_g} I)$$
/// ([`noise_shaping`](Self::noise_shaping), [`spectral_density`](Self::spectral_density)):
/// the accelerometer noise enters the velocity error with $-\hat C^n_b$ (the measured specific
/// force is too large by it), the gyro noise the attitude error with $+\hat C^n_b$. The noise is
/// isotropic on each triad, so $\hat C N^2 I \hat C^\mathsf{T} = N^2 I$ and the intensity
/// $W = G Q G^\mathsf{T} = \mathrm{diag}(0, N_a^2 I, N_g^2 I, q_{b_a} I, q_{b_g} I)$ does not
/// depend on the attitude ([`noise_intensity`](Self::noise_intensity)).
///
/// [`discretize_between`](Self::discretize_between) linearizes about the nominal solution in
/// the middle of a step (with the step's mean specific force and attitude, as the
/// mechanization kept them) and discretizes $(F, W)$ over it into $(\Phi, Q_d)$;
/// [`discretize`](Self::discretize) takes the step itself, into an [`ErrorStep`].
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `D`: the [`Discretizer`].
///
/// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsErrorModel<T: Real, D = VanLoan> {
    imu: ImuErrorModel<T>,
    discretizer: D,
    /// The diagonal of $W = G Q G^\mathsf{T}$, the same for every attitude (a diagonal
    /// matrix: its off-diagonal entries are exact zeros).
    intensity: SVector<T, ERROR_STATES>,
}

impl<T: Real> InsErrorModel<T, VanLoan> {
    /// The model of `imu`'s errors, discretized by [`VanLoan`] (exact for the frozen $F$).
    ///
    /// # Errors
    /// None for a valid [`ImuErrorModel`] (the `Result` comes from the noise's validation).
    pub fn new(imu: ImuErrorModel<T>) -> Result<Self, Error> {
        Self::with_discretizer(imu, VanLoan)
    }
}

impl<T: Real, D: Discretizer<T>> InsErrorModel<T, D> {
    /// The model of `imu`'s errors, discretized by `discretizer`.
    ///
    /// # Errors
    /// None for a valid [`ImuErrorModel`] (the `Result` comes from the noise's validation).
    pub fn with_discretizer(imu: ImuErrorModel<T>, discretizer: D) -> Result<Self, Error> {
        // G with Ĉ = I: the intensity is the same for every attitude (isotropic noise).
        let mut g = SMatrix::<T, ERROR_STATES, NOISE_INPUTS>::zeros();
        for (row, col) in [
            (index::VELOCITY, 0),
            (index::ATTITUDE, 3),
            (index::ACCEL_BIAS, 6),
            (index::GYRO_BIAS, 9),
        ] {
            g.fixed_view_mut::<3, 3>(row, col)
                .copy_from(&Matrix3::identity());
        }
        // Validated as the continuous noise model of the core (Q symmetric PSD).
        let noise = ContinuousNoise::new(g, spectral_density(&imu))?;
        // G has one unit entry per column and Q is diagonal: W is diagonal, exactly.
        Ok(Self {
            imu,
            discretizer,
            intensity: noise.intensity().diagonal(),
        })
    }

    /// The IMU's noise model.
    #[inline]
    pub fn imu(&self) -> &ImuErrorModel<T> {
        &self.imu
    }

    /// The discretizer.
    #[inline]
    pub fn discretizer(&self) -> &D {
        &self.discretizer
    }

    /// $F$ at the navigation state `nav` with the navigation-frame specific force $f^n$
    /// (Groves eq. 14.63–14.64 in our state and sign conventions, every Earth-rate and
    /// transport-rate term kept, the position error in NED metres). With
    /// $r_N = R_N + h$, $r_E = R_E + h$, $R_N^{\prime} = dR_N/dL = 3R_N e^2\sin L\cos L/(1 - e^2\sin^2 L)$,
    /// $R_E^{\prime} = R_E e^2\sin L\cos L/(1 - e^2\sin^2 L)$,
    /// $\kappa = R_E^{\prime}/r_E - \tan L$ and $\omega_{in} = \omega_{ie} + \omega_{en}$:
    /// $$F = \begin{bmatrix}
    ///   F_{rr} & I & 0 & 0 & 0\\\\
    ///   F_{vr} & F_{vv} & [f^n\times] & -\hat C^n_b & 0\\\\
    ///   F_{\psi r} & F_{\psi v} & -[\omega_{in}\times] & 0 & \hat C^n_b\\\\
    ///   0 & 0 & 0 & -I/\tau_a & 0\\\\
    ///   0 & 0 & 0 & 0 & -I/\tau_g \end{bmatrix}.$$
    ///
    /// **Position.** $\delta r_N = r_N\\,\delta L$, $\delta r_E = r_E\cos L\\,\delta\lambda$,
    /// $\delta r_D = -\delta h$, with the radii at the nominal latitude, so
    /// $\delta r = T\\,(\delta L, \delta\lambda, \delta h)$, $T = \mathrm{diag}(r_N, r_E\cos L, -1)$,
    /// and $\dot{\delta r} = T\\,\dot{(\delta L, \delta\lambda, \delta h)} + \dot T\\,(\delta L, \delta\lambda, \delta h)$
    /// (the conversion of Groves's $F_{32}$, $F_{33}$: $F_{rv} = T F_{32} = I$,
    /// $F_{rr} = (T F_{33} + \dot T)T^{-1}$, with the $dR/dL$ terms he drops kept). The
    /// $dR_N/dL$ terms cancel:
    /// $$F_{rr} = \begin{bmatrix} -v_D/r_N & 0 & v_N/r_N\\\\
    ///   -\kappa v_E/r_N & \kappa v_N/r_N - v_D/r_E & v_E/r_E\\\\ 0 & 0 & 0\end{bmatrix}.$$
    /// Every other block depends on the position only through $L$ and $h$: its column for
    /// $\delta r_N$ is $\partial/\partial L$ divided by $r_N$, for $\delta r_E$ zero, for
    /// $\delta r_D$ is $-\partial/\partial h$.
    ///
    /// **Velocity** ($\dot v = C f + g - (\omega_{en} + 2\omega_{ie})\times v$):
    /// $F_{v\psi} = [f^n\times]$ (Groves $F_{21} = -[(\hat C f)\times]$ with his opposite
    /// velocity sign),
    /// $$F_{vv} = -[(\omega_{en} + 2\omega_{ie})\times] + [v\times]\frac{\partial\omega_{en}}{\partial v},\qquad
    ///   \frac{\partial\omega_{en}}{\partial v} = \begin{bmatrix} 0 & 1/r_E & 0\\\\ -1/r_N & 0 & 0\\\\ 0 & -\tan L/r_E & 0\end{bmatrix}$$
    /// (Groves $F_{22}$ entry for entry), and $F_{vr}$ from
    /// $\partial g/\partial(L, h)$ ([`normal_gravity_jacobian`]) plus
    /// $[v\times]\\,\partial(\omega_{en} + 2\omega_{ie})/\partial(L, h)$ (Groves $F_{23}$, the
    /// height column there $-2g_0/r^e_{eS}$ only).
    ///
    /// **Attitude** ($\dot\psi = -\omega_{in}\times\psi + \delta\omega_{in} + \hat C^n_b\\,\delta b_g$):
    /// $F_{\psi v} = \partial\omega_{en}/\partial v$ (Groves $F_{12}$ with the sign of our
    /// $\delta v$), $F_{\psi r}$ from $\partial(\omega_{ie} + \omega_{en})/\partial(L, h)$ (Groves
    /// $F_{13}$),
    /// $\partial\omega_{ie}/\partial L = \omega_{ie}(-\sin L, 0, -\cos L)$,
    /// $\partial\omega_{en}/\partial L = \bigl(-v_E R_E^{\prime}/r_E^2,\ v_N R_N^{\prime}/r_N^2,\ -v_E(\sec^2 L/r_E - \tan L\\,R_E^{\prime}/r_E^2)\bigr)$,
    /// $\partial\omega_{en}/\partial h = (-v_E/r_E^2,\ v_N/r_N^2,\ v_E\tan L/r_E^2)$.
    ///
    /// **Biases**: first-order Gauss–Markov, $-1/\tau$ ([`BiasModel::rate`](super::BiasModel::rate); 0 for a random walk).
    pub fn system_matrix(
        &self,
        nav: &NavState<T>,
        specific_force: &Vector3<T>,
    ) -> SMatrix<T, ERROR_STATES, ERROR_STATES> {
        let c = *nav.attitude.to_rotation_matrix().matrix();
        self.system_matrix_with(nav, specific_force, &c)
    }

    /// [`system_matrix`](Self::system_matrix) with the attitude of the bias blocks
    /// $\mp\hat C^n_b$ given (the step's mean attitude in [`discretize`](Self::discretize)).
    pub(super) fn system_matrix_with(
        &self,
        nav: &NavState<T>,
        specific_force: &Vector3<T>,
        c: &Matrix3<T>,
    ) -> SMatrix<T, ERROR_STATES, ERROR_STATES> {
        let c = *c;
        let p = nav.position;
        let v = nav.velocity;
        let (sl, cl) = p.latitude.sin_cos();
        let tl = sl / cl;
        let e2 = T::lit(wgs84::ECCENTRICITY_SQUARED);
        let w = T::one() - e2 * sl * sl;
        let (r_n, r_e) = radii_of_curvature(p.latitude);
        let (rn, re) = (r_n + p.height, r_e + p.height);
        let dr_n = T::lit(3.0) * r_n * e2 * sl * cl / w;
        let dr_e = r_e * e2 * sl * cl / w;
        let kappa = dr_e / re - tl;
        let z = T::zero();
        let two = T::lit(2.0);

        let w_ie = earth_rate(p.latitude);
        let w_en = transport_rate(&p, &v);
        let omega = T::lit(wgs84::EARTH_RATE);
        let dwie_dl = Vector3::new(-omega * sl, z, -omega * cl);
        let dwen_dl = Vector3::new(
            -v[1] * dr_e / (re * re),
            v[0] * dr_n / (rn * rn),
            -v[1] * (T::one() / (cl * cl * re) - tl * dr_e / (re * re)),
        );
        let dwen_dh = Vector3::new(-v[1] / (re * re), v[0] / (rn * rn), v[1] * tl / (re * re));
        let dwen_dv = Matrix3::new(z, T::one() / re, z, -T::one() / rn, z, z, z, -tl / re, z);
        let (dg_dl, dg_dh) = normal_gravity_jacobian(&p);
        let vx = skew(&v);
        // Columns for (δr_N, δr_E, δr_D) from ∂/∂L and ∂/∂h.
        let position_columns = |d_lat: Vector3<T>, d_height: Vector3<T>| {
            Matrix3::from_columns(&[d_lat / rn, Vector3::zeros(), -d_height])
        };

        let f_rr = Matrix3::new(
            -v[2] / rn,
            z,
            v[0] / rn,
            -kappa * v[1] / rn,
            kappa * v[0] / rn - v[2] / re,
            v[1] / re,
            z,
            z,
            z,
        );
        let f_vr = position_columns(dg_dl + vx * (dwen_dl + dwie_dl * two), dg_dh + vx * dwen_dh);
        let f_vv = -skew(&(w_en + w_ie * two)) + vx * dwen_dv;
        let f_pr = position_columns(dwie_dl + dwen_dl, dwen_dh);

        let mut f = SMatrix::<T, ERROR_STATES, ERROR_STATES>::zeros();
        let (r, vel, a, ba, bg) = (
            index::POSITION,
            index::VELOCITY,
            index::ATTITUDE,
            index::ACCEL_BIAS,
            index::GYRO_BIAS,
        );
        let mut set = |row: usize, col: usize, block: &Matrix3<T>| {
            f.fixed_view_mut::<3, 3>(row, col).copy_from(block);
        };
        set(r, r, &f_rr);
        set(r, vel, &Matrix3::identity());
        set(vel, r, &f_vr);
        set(vel, vel, &f_vv);
        set(vel, a, &skew(specific_force));
        set(vel, ba, &(-c));
        set(a, r, &f_pr);
        set(a, vel, &dwen_dv);
        set(a, a, &(-skew(&(w_ie + w_en))));
        set(a, bg, &c);
        set(
            ba,
            ba,
            &(Matrix3::identity() * -self.imu.accel_bias().rate()),
        );
        set(
            bg,
            bg,
            &(Matrix3::identity() * -self.imu.gyro_bias().rate()),
        );
        f
    }

    /// $G$ at the navigation state `nav` (see the type's documentation), noise order
    /// $(n_a, n_g, w_{b_a}, w_{b_g})$.
    pub fn noise_shaping(&self, nav: &NavState<T>) -> SMatrix<T, ERROR_STATES, NOISE_INPUTS> {
        let c = *nav.attitude.to_rotation_matrix().matrix();
        let mut g = SMatrix::<T, ERROR_STATES, NOISE_INPUTS>::zeros();
        g.fixed_view_mut::<3, 3>(index::VELOCITY, 0)
            .copy_from(&(-c));
        g.fixed_view_mut::<3, 3>(index::ATTITUDE, 3).copy_from(&c);
        g.fixed_view_mut::<3, 3>(index::ACCEL_BIAS, 6)
            .copy_from(&Matrix3::identity());
        g.fixed_view_mut::<3, 3>(index::GYRO_BIAS, 9)
            .copy_from(&Matrix3::identity());
        g
    }

    /// $Q = \mathrm{diag}(N_a^2 I,\ N_g^2 I,\ q_{b_a} I,\ q_{b_g} I)$, the spectral density of
    /// $w = (n_a, n_g, w_{b_a}, w_{b_g})$.
    pub fn spectral_density(&self) -> SMatrix<T, NOISE_INPUTS, NOISE_INPUTS> {
        spectral_density(&self.imu)
    }

    /// $W = G Q G^\mathsf{T} = \mathrm{diag}(0,\ N_a^2 I,\ N_g^2 I,\ q_{b_a} I,\ q_{b_g} I)$, the
    /// same at every attitude (the model stores its diagonal).
    pub fn noise_intensity(&self) -> SMatrix<T, ERROR_STATES, ERROR_STATES> {
        SMatrix::from_diagonal(&self.intensity)
    }

    /// The error dynamics of one step of `nominal` (the mechanization at the start of the
    /// step) with `input` over `dt`: the step taken on a copy of `nominal`
    /// ([`propagate`](Mechanization::propagate)), then
    /// [`discretize_between`](Self::discretize_between) its two ends.
    ///
    /// # Errors
    /// As [`Strapdown::step`] (`dt` not finite and $> 0$, a non-finite input, a step that
    /// ends on a pole or overflows); as [`discretize_between`](Self::discretize_between).
    pub fn discretize(
        &self,
        nominal: &Strapdown<T>,
        input: &ImuIncrement<T>,
        dt: T,
    ) -> Result<ErrorStep<T>, Error> {
        let mut after = *nominal;
        after.propagate(input, dt)?;
        let mut step = ErrorStep {
            transition: SMatrix::zeros(),
            process_noise: SMatrix::zeros(),
            dt,
        };
        self.discretize_between(
            nominal,
            &after,
            dt,
            &mut step.transition,
            &mut step.process_noise,
        )?;
        Ok(step)
    }

    /// The error dynamics of the step over `dt` from `before` to `after` (`before` after
    /// its [`propagate`](Mechanization::propagate) over `dt`): $F$
    /// ([`system_matrix`](Self::system_matrix)) at the middle of the step, held over it, and
    /// $W$, discretized by the model's [`Discretizer`] into $(\Phi, Q_d)$, $\Phi$ into
    /// `transition`, $Q_d$ into `process_noise` (the aiding loop's own storage, so that
    /// nothing is copied; unspecified after an `Err`) — the exponential midpoint rule, local
    /// error $O(\tau^3)$, as [`VanLoan`] documents for time-varying models. The middle of
    /// the step is the mean of the latitude, height and velocity of the two ends, the step's
    /// mean specific force $\bar f^n = \Delta v^n_f/\tau$
    /// ([`Strapdown::specific_force_increment`] of `after`) and, in the bias blocks
    /// $\mp\hat C^n_b$, the step's mean attitude $\bar C^n_b$
    /// ([`Strapdown::mean_attitude`] of `after`), both as the mechanization used them (so
    /// that $\int_0^\tau C^n_b\\,dt = \bar C^n_b\tau$ while the body turns). $\Phi$ then
    /// agrees with the Jacobian of the mechanization's step to second order in $\tau$.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `dt` unless it is finite and $> 0$; as the
    /// discretizer (a non-finite $F$).
    pub fn discretize_between(
        &self,
        before: &Strapdown<T>,
        after: &Strapdown<T>,
        dt: T,
        transition: &mut SMatrix<T, ERROR_STATES, ERROR_STATES>,
        process_noise: &mut SMatrix<T, ERROR_STATES, ERROR_STATES>,
    ) -> Result<(), Error> {
        if !(dt.is_finite() && dt > T::zero()) {
            return Err(Error::InvalidParameter {
                name: "dt",
                value: dt.to_f64(),
                requirement: "finite and > 0",
            });
        }
        let end = after.nav();
        let f_n = after.specific_force_increment() / dt;
        let mid = midpoint(before.nav(), &end.position, &end.velocity);
        self.discretizer.frozen(
            &self.system_matrix_with(&mid, &f_n, after.mean_attitude()),
            &self.noise_intensity(),
            dt,
            transition,
            process_noise,
        )
    }

    /// The initial error covariance $P_0$: diagonal, with the given 1σ of the position
    /// (NED, m), velocity (NED, m/s) and attitude (rad) errors and the biases' σ of the
    /// [`ImuErrorModel`].
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `position_sigma`, `velocity_sigma` or
    /// `attitude_sigma` unless every component is finite and $> 0$.
    pub fn initial_covariance(
        &self,
        position_sigma: &Vector3<T>,
        velocity_sigma: &Vector3<T>,
        attitude_sigma: &Vector3<T>,
    ) -> Result<SMatrix<T, ERROR_STATES, ERROR_STATES>, Error> {
        let mut d = SVector::<T, ERROR_STATES>::zeros();
        for (k, sigma, name) in [
            (index::POSITION, position_sigma, "position_sigma"),
            (index::VELOCITY, velocity_sigma, "velocity_sigma"),
            (index::ATTITUDE, attitude_sigma, "attitude_sigma"),
        ] {
            for i in 0..3 {
                let s = positive(name, sigma[i])?;
                d[k + i] = s * s;
            }
        }
        let (sa, sg) = (self.imu.accel_bias().sigma(), self.imu.gyro_bias().sigma());
        for i in 0..3 {
            d[index::ACCEL_BIAS + i] = sa * sa;
            d[index::GYRO_BIAS + i] = sg * sg;
        }
        Ok(SMatrix::from_diagonal(&d))
    }
}

/// The nominal state halfway through a step, for the linearization: the mean latitude,
/// height and velocity of the two ends (the longitude, which $F$ does not depend on, and
/// the attitude, for which the step's mean $\bar C^n_b$ is used, are the start's).
fn midpoint<T: Real>(
    start: &NavState<T>,
    end_position: &Geodetic<T>,
    end_velocity: &Vector3<T>,
) -> NavState<T> {
    let half = T::lit(0.5);
    let mut mid = *start;
    mid.position.latitude = half * (start.position.latitude + end_position.latitude);
    mid.position.height = half * (start.position.height + end_position.height);
    mid.velocity = (start.velocity + end_velocity) * half;
    mid
}

/// $Q = \mathrm{diag}(N_a^2 I, N_g^2 I, q_{b_a} I, q_{b_g} I)$.
fn spectral_density<T: Real>(imu: &ImuErrorModel<T>) -> SMatrix<T, NOISE_INPUTS, NOISE_INPUTS> {
    let (na, ng) = (imu.velocity_random_walk(), imu.angle_random_walk());
    let values = [
        na * na,
        ng * ng,
        imu.accel_bias().driving_density(),
        imu.gyro_bias().driving_density(),
    ];
    SMatrix::from_fn(|i, j| if i == j { values[i / 3] } else { T::zero() })
}

/// One discretized step of the error model, $\delta x_{k+1} = \Phi\\,\delta x_k + w_k$,
/// $E\\{w_k w_k^\mathsf{T}\\} = Q_d$ (the guide's [state-space model][] \[4\], [discretization][]),
/// from [`InsErrorModel::discretize`].
///
/// It is a [`ProcessModel`] and a [`ProcessJacobian`] for the step it was made for,
/// [`Linearity::Linear`] ($\delta x \mapsto \Phi\\,\delta x$):
/// `KalmanFilter::predict(&step, dt)` with that `dt` lends $\Phi$ and $Q_d$; another `dt` is
/// refused. To propagate the error
/// covariance every $k$ IMU samples, put the model in the aiding loop
/// ([`ErrorStateFilter::with_error_interval`](crate::ErrorStateFilter::with_error_interval)),
/// which accumulates the steps; the loop itself calls
/// [`discretize_between`](InsErrorModel::discretize_between), into its own storage.
///
/// [state-space model]: estim_core::guide::models#the-state-space-model
/// [discretization]: estim_core::guide::discretization#three-discretizers
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStep<T: Real> {
    /// $\Phi$.
    pub transition: SMatrix<T, ERROR_STATES, ERROR_STATES>,
    /// $Q_d$, symmetric positive semi-definite.
    pub process_noise: SMatrix<T, ERROR_STATES, ERROR_STATES>,
    /// The length of the step, s.
    pub dt: T,
}

impl<T: Real> ErrorStep<T> {
    /// `Ok` if `step` is the step this was discretized for.
    #[inline]
    fn check_step(&self, step: Step<T>) -> Result<(), Error> {
        if step.dt != self.dt {
            return Err(Error::InvalidParameter {
                name: "dt",
                value: step.dt.to_f64(),
                requirement: "the dt the error step was discretized for",
            });
        }
        Ok(())
    }
}

impl<T: Real> ProcessModel<T, ERROR_STATES> for ErrorStep<T> {
    #[inline]
    fn linearity(&self) -> Linearity {
        Linearity::Linear
    }

    #[inline]
    fn propagate(
        &self,
        x: &SVector<T, ERROR_STATES>,
        _u: &(),
        step: Step<T>,
    ) -> Result<SVector<T, ERROR_STATES>, Error> {
        self.check_step(step)?;
        Ok(self.transition * x)
    }

    #[inline]
    fn process_noise(
        &self,
        _x: &SVector<T, ERROR_STATES>,
        _u: &(),
        step: Step<T>,
    ) -> Result<Lent<'_, SMatrix<T, ERROR_STATES, ERROR_STATES>>, Error> {
        self.check_step(step)?;
        Ok(Lent::Borrowed(&self.process_noise))
    }
}

impl<T: Real> ProcessJacobian<T, ERROR_STATES> for ErrorStep<T> {
    #[inline]
    fn discrete_step(
        &self,
        x: &SVector<T, ERROR_STATES>,
        u: &(),
        step: Step<T>,
    ) -> Result<DiscreteStep<'_, T, ERROR_STATES>, Error> {
        Ok(DiscreteStep::lent(
            self.propagate(x, u, step)?,
            &self.transition,
            &self.process_noise,
        ))
    }
}

/// The 3-D error model in the aiding loop ([`ErrorStateFilter`](crate::ErrorStateFilter)):
/// each step is [`InsErrorModel::discretize_between`] its two ends (the mechanization has
/// taken it; nothing of it is computed again), and the error mean propagates as
/// $\Phi\\,\delta\hat x$ (the guide's [per-sample loop][],
/// [3-D strapdown INS][]).
///
/// It is implemented for `f32` and `f64` rather than for every [`Real`]: the loop's
/// blanket implementation for fixed [`ProcessJacobian`]s (`P: ProcessJacobian<T, 15>`,
/// no input) would otherwise overlap with it. Rust's coherence rules let another crate
/// implement `ProcessModel<TheirScalar, 15>` and `ProcessJacobian<TheirScalar, 15>` for
/// `InsErrorModel<TheirScalar, D>` (its own scalar type is a local type among the traits'
/// parameters), so this crate cannot rule out that a generic `InsErrorModel<T, D>` is a
/// `ProcessJacobian<T, 15>`. For `f32` and `f64` no other crate can write that impl (no
/// type of the impl is local to it: its own discretizer as `D` sits inside `InsErrorModel`,
/// which is not), and this crate writes none.
///
/// [per-sample loop]: estim_core::guide::aiding#the-per-sample-loop
/// [3-D strapdown INS]: estim_core::guide::strapdown#the-3-d-strapdown-ins
macro_rules! ins_error_process {
    ($($scalar:ty),*) => {$(
        impl<D: Discretizer<$scalar>>
            crate::ErrorProcess<$scalar, ERROR_STATES, Strapdown<$scalar>>
            for InsErrorModel<$scalar, D>
        {
            #[inline]
            fn error_step(
                &self,
                before: &Strapdown<$scalar>,
                after: &Strapdown<$scalar>,
                _input: &ImuIncrement<$scalar>,
                error: &SVector<$scalar, ERROR_STATES>,
                step: Step<$scalar>,
                transition: &mut SMatrix<$scalar, ERROR_STATES, ERROR_STATES>,
                noise: &mut SMatrix<$scalar, ERROR_STATES, ERROR_STATES>,
            ) -> Result<SVector<$scalar, ERROR_STATES>, Error> {
                self.discretize_between(before, after, step.dt, transition, noise)?;
                // Closed loop, the error mean is zero between aids, and Φ · 0 is zero (a
                // non-finite Φ is refused by the predict before the mean is used): not
                // worth its 225 products.
                Ok(if error.iter().all(|e| *e == 0.0) {
                    SVector::zeros()
                } else {
                    &*transition * error
                })
            }
        }
    )*};
}

ins_error_process!(f32, f64);
