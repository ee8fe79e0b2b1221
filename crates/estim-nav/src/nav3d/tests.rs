//! Tests of the 3-D INS: the mechanization at rest, the error model against finite
//! differences of the mechanization and against its analytic eigenfrequencies, the GNSS
//! measurement against finite differences, feedback, initialization, refusals, `f32`.
//! Every figure is printed (`cargo test -p estim-nav --lib nav3d -- --nocapture`).

use super::*;
use crate::Mechanization;
use crate::earth::{
    Geodetic, earth_rate, ecef_to_geodetic, ecef_to_ned, geodetic_to_ecef, normal_gravity,
    radii_of_curvature, wgs84,
};
use crate::inertial::{GnssFix, ImuIncrement, NavState};
use estim_core::{Error, Estimate, FirstOrder, KalmanFilter, Quantity, Real, Trapezoid};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

const DEG: f64 = core::f64::consts::PI / 180.0;

/// A tactical-grade IMU: ARW 0.05 °/√h, VRW 0.03 m/s/√h, gyro bias 1 °/h (τ 300 s),
/// accelerometer bias 1 mg (τ 300 s). The short τ makes the bias decay visible in Φ.
fn tactical<T: Real>() -> ImuErrorModel<T> {
    ImuErrorModel::gauss_markov(
        T::lit(0.05 * DEG / 60.0),
        T::lit(0.03 / 60.0),
        T::lit(DEG / 3600.0),
        T::lit(300.0),
        T::lit(9.80665e-3),
        T::lit(300.0),
    )
    .unwrap()
}

/// The exact increments over `dt` of a body at rest on the Earth: $\omega^b_{ib} =
/// C^b_n\omega^n_{ie}$, $f^b_{ib} = -C^b_n g^n(L, h)$ (the normal gravity includes the
/// centrifugal term), both constant.
fn rest_increment<T: Real>(nav: &NavState<T>, dt: T) -> ImuIncrement<T> {
    let c_bn = nav.attitude.inverse();
    let w = c_bn * earth_rate(nav.position.latitude);
    let f = -(c_bn * normal_gravity(&nav.position));
    ImuIncrement::from_rates(&w, &f, dt)
}

/// The attitude error angle $|\psi|$ between two attitudes, rad.
fn angle_between<T: Real>(a: &NavState<T>, b: &NavState<T>) -> T {
    (a.attitude * b.attitude.inverse()).angle()
}

/// Runs the mechanization at rest for `seconds` at `rate` Hz from the given position and
/// attitude; returns (horizontal drift m, vertical drift m, speed m/s, attitude drift rad).
fn still_run<T: Real>(lat_deg: f64, height: f64, seconds: usize, rate: usize) -> [f64; 4] {
    let start = NavState::new(
        Geodetic::from_degrees(T::lit(lat_deg), T::lit(-71.3), T::lit(height)),
        Vector3::zeros(),
        NavState::attitude_from_euler(T::lit(2.0 * DEG), T::lit(-3.0 * DEG), T::lit(130.0 * DEG)),
    );
    let dt = T::lit(1.0 / rate as f64);
    let increment = rest_increment(&start, dt);
    let mut ins = Strapdown::new(InsSolution::new(start), &tactical()).unwrap();
    for _ in 0..seconds * rate {
        ins.propagate(&increment, dt).unwrap();
    }
    let end = ins.nav();
    let d = end.position.ned_from(&start.position);
    [
        d[0].hypot(d[1]).to_f64(),
        d[2].abs().to_f64(),
        end.velocity.norm().to_f64(),
        angle_between(end, &start).to_f64(),
    ]
}

/// At rest, with the exact increments of a body at rest, 10 minutes at 100 Hz: the
/// solution stays put. The attitude update's Earth-rate removal cancels the body rotation
/// exactly (Exp(−ω_ie τ)·C·Exp(C^T ω_ie τ) = C), the specific force cancels the same normal
/// gravity the mechanization adds, and the Coriolis term vanishes at zero velocity; what is
/// left is rounding and the O(τ²ω_ie²) of the mean-attitude approximation (≈ 4e-13 m/s²),
/// amplified over 600 s by the unstable vertical channel (time constant √(R/2g) ≈ 570 s).
#[test]
fn still_at_several_latitudes_stays_put() {
    println!("still, 600 s at 100 Hz (f64): horizontal m, vertical m, speed m/s, attitude rad");
    for (lat, h) in [(0.0, 0.0), (45.0, 350.0), (80.0, 2000.0), (-30.0, -40.0)] {
        let [horizontal, vertical, speed, attitude] = still_run::<f64>(lat, h, 600, 100);
        println!(
            "  L = {lat:>5}°, h = {h:>6} m: {horizontal:.3e} {vertical:.3e} {speed:.3e} {attitude:.3e}"
        );
        // Tolerances: 1 mm, 1 mm, 10 µm/s, 1 µrad (the brief's mm/µrad level); measured
        // values are orders of magnitude below.
        assert!(horizontal < 1e-3 && vertical < 1e-3, "L = {lat}: drift");
        assert!(speed < 1e-5 && attitude < 1e-6, "L = {lat}: speed/attitude");
    }
}

/// The same in `f32` for 60 s: the solution still stays put to the precision of `f32`
/// (the velocity's rounding, ε·g·τ ≈ 1e-8 m/s per step, accumulates).
#[test]
fn still_in_f32() {
    let [horizontal, vertical, speed, attitude] = still_run::<f32>(45.0, 100.0, 60, 100);
    println!(
        "still, 60 s at 100 Hz (f32): horizontal {horizontal:.3e} m, vertical {vertical:.3e} m, \
         speed {speed:.3e} m/s, attitude {attitude:.3e} rad"
    );
    assert!(horizontal < 1.0 && vertical < 1.0, "f32 drift");
    assert!(speed < 0.05 && attitude < 1e-5, "f32 speed/attitude");
}

/// A moving nominal state: 0.7 rad north, 300 m up, 25 m/s north-west and climbing,
/// banked and pitched, with biases.
fn moving_nominal() -> InsSolution<f64> {
    let nav = NavState::new(
        Geodetic::new(0.7, -1.2, 300.0),
        Vector3::new(20.0, -15.0, -1.5),
        NavState::attitude_from_euler(5.0 * DEG, -10.0 * DEG, 300.0 * DEG),
    );
    InsSolution {
        nav,
        accel_bias: Vector3::new(0.01, -0.02, 0.015),
        gyro_bias: Vector3::new(1e-5, -2e-5, 3e-5),
    }
}

/// A turning, accelerating IMU sample over `dt`.
fn moving_increment(dt: f64) -> ImuIncrement<f64> {
    ImuIncrement::from_rates(
        &Vector3::new(0.02, -0.01, 0.1),
        &Vector3::new(1.0, 0.5, -9.7),
        dt,
    )
}

/// A unit direction for block tests (not along any axis).
fn direction() -> Vector3<f64> {
    Vector3::new(0.6, -0.8, 0.45).normalize()
}

/// Φ from the linearization against finite differences of the mechanization, block by
/// block: perturb the nominal by δx through `corrected`, propagate the perturbed and the
/// unperturbed solution over one step, take `error_from` of the two, and compare with Φδx.
/// The residual, relative to the first-order change |(Φ − I)δx| of each row block, is
/// printed at two scales of δ, 10× apart: it falls ~100× (quadratic) until it meets the
/// rounding floor of the differences.
///
/// Twice: from a fresh mechanization (no previous sample: no coning or sculling correction)
/// and from one whose previous sample turned and accelerated differently, so that the
/// two-sample corrections are in the step (the perturbation by `feed_back` keeps the
/// previous sample). The corrections depend on the biases, through the compensation of
/// both samples, by $-c\\,\delta b_g\times(\tau_{k-1}\upsilon_k - \tau\upsilon_{k-1})$ in
/// $\beta$, $-c\\,\delta b_g\times(\tau_{k-1}\alpha_k - \tau\alpha_{k-1})$ in $\alpha^{\prime}$ and
/// $c\\,(\tau_{k-1}\alpha_k - \tau\alpha_{k-1})\times\delta b_a$ in $\beta$: terms Φ leaves out
/// (see [`Strapdown`]), allowed for on top of the 1e-3 with their exact size (the previous
/// sample here differs by a jerk of 24 m/s³ and an angular acceleration of 2.4 rad/s², so
/// that they show: 3.7e-3 of the v ← δb_g block).
#[test]
fn phi_matches_finite_differences_of_the_mechanization() {
    let dt = 0.01;
    let imu = tactical::<f64>();
    let fresh = Strapdown::new(moving_nominal(), &imu).unwrap();
    let mut primed = fresh;
    primed
        .set_previous_increment(
            &ImuIncrement::from_rates(
                &Vector3::new(0.03, -0.02, 0.08),
                &Vector3::new(0.8, 0.6, -9.6),
                dt,
            ),
            dt,
        )
        .unwrap();
    for (label, nominal) in [("fresh", fresh), ("with a previous sample", primed)] {
        println!("{label}:");
        phi_check(&nominal, &imu, dt);
    }
}

/// The check of [`phi_matches_finite_differences_of_the_mechanization`] about `nominal`.
fn phi_check(nominal: &Strapdown<f64>, imu: &ImuErrorModel<f64>, dt: f64) {
    let model = InsErrorModel::new(*imu).unwrap();
    let input = moving_increment(dt);
    // The bias terms of the two-sample corrections Φ leaves out, per unit bias: c|τ_{k−1}υ_k −
    // τυ_{k−1}| and c|τ_{k−1}α_k − τα_{k−1}| (zero without a previous sample).
    let (omitted_v, omitted_a) = match nominal.previous_increment() {
        Some((previous, tau_p)) => {
            let c = dt * dt / (6.0 * tau_p * (tau_p + dt));
            (
                c * (input.dv * tau_p - previous.dv * dt).norm(),
                c * (input.dtheta * tau_p - previous.dtheta * dt).norm(),
            )
        }
        None => (0.0, 0.0),
    };
    let step = model.discretize(nominal, &input, dt).unwrap();
    let next = nominal.step(&input, dt).unwrap();
    let names = ["r", "v", "psi", "ba", "bg"];
    // The scale of δ per block: 1 km (a one-step position change of 1.5e-5 m, resolved
    // above the 7e-10 m quantization of the latitude), 0.1 m/s, 1 mrad, 0.01 m/s², 1e-4 rad/s.
    let scales = [1000.0, 0.1, 1e-3, 1e-2, 1e-4];
    // r(δ) = D(δ) − Φδ per row block, for δ = scale·d in block `block`.
    let residual = |block: usize, scale: f64| -> SVector<f64, 15> {
        let mut dx = SVector::<f64, 15>::zeros();
        dx.fixed_rows_mut::<3>(3 * block)
            .copy_from(&(direction() * scale));
        let mut perturbed = *nominal;
        perturbed.feed_back(&dx).unwrap();
        let moved = perturbed.step(&input, dt).unwrap();
        moved.error_from(&next) - step.transition * dx
    };
    let change = |block: usize, scale: f64| -> SVector<f64, 15> {
        let mut dx = SVector::<f64, 15>::zeros();
        dx.fixed_rows_mut::<3>(3 * block)
            .copy_from(&(direction() * scale));
        step.transition * dx - dx
    };
    let norm = |v: &SVector<f64, 15>, i: usize| v.fixed_rows::<3>(3 * i).norm();
    // The floor of each row block (absolute), below which a residual is rounding: a
    // position of 6.4e6 m (as latitude ≈ 1 rad) at 1.1e-16, a velocity of 25 m/s at 2.2e-16
    // (with the ~100 operations of the step), an attitude at 1e-16 per operation; the
    // biases are exact.
    let floor = [3e-9, 1e-13, 1e-14, 1e-17, 1e-19];
    println!(
        "Φ vs finite differences (dt = {dt} s), per row ← column block: the first-order \
         change |(Φ−I)δ|, the odd part of the residual (linear: Φ's mismatch) relative to it, \
         the even part (quadratic) at δ and δ/10 and their ratio"
    );
    for (j, name) in names.iter().enumerate() {
        let s = scales[j];
        let (rp, rm) = (residual(j, s), residual(j, -s));
        let (sp, sm) = (residual(j, s / 10.0), residual(j, -s / 10.0));
        let odd = (rp - rm) * 0.5;
        let (even, even_small) = ((rp + rm) * 0.5, (sp + sm) * 0.5);
        let first = change(j, s);
        for i in 0..5 {
            let c = norm(&first, i);
            let (o, e, es) = (norm(&odd, i), norm(&even, i), norm(&even_small, i));
            if c == 0.0 {
                // No first-order coupling: the residual is the rounding floor.
                assert!(
                    o < floor[i] && e < floor[i],
                    "{}←{name}: {o:e} {e:e}",
                    names[i]
                );
                continue;
            }
            println!(
                "  {:>3} ← δ{name:<3} δ = {s:.0e}: |(Φ−I)δ| {c:.2e}, odd/|(Φ−I)δ| {:.2e}, \
                 even {e:.2e} → {es:.2e} (×{:.0})",
                names[i],
                o / c,
                e / es
            );
            // First order: Φ's mismatch with the mechanization's Jacobian is below 1e-3 of
            // the first-order change (measured ≤ 1.4e-4: the two discretizations' O(τ²)
            // differences) or at the rounding floor. (r ← δb_g, 1.5e-10 m, is below the
            // floor: there the mechanization's trapezoid gives ¼[f×]C δb_g τ³ where Φ has ⅙.)
            // The omitted bias terms (rows v and ψ; in r half a step of the v term).
            let omitted = match (i, j) {
                (1, 4) => omitted_v * s,
                (0, 4) => 0.5 * dt * omitted_v * s,
                (2, 4) | (1, 3) => omitted_a * s,
                (0, 3) => 0.5 * dt * omitted_a * s,
                _ => 0.0,
            };
            assert!(
                o < 1e-3 * c + omitted || o < floor[i],
                "{}←{name}: odd {o:e}",
                names[i]
            );
            // The nonlinearity falls as δ²: ×100 for δ/10 (≥ ×50 asserted) unless it has
            // reached the rounding floor.
            assert!(
                e / es > 50.0 || es < floor[i],
                "{}←{name}: even {e:e} → {es:e}",
                names[i]
            );
        }
    }
}

/// The numbers in scientific notation, comma-separated.
fn list(values: &[f64]) -> String {
    let parts: Vec<String> = values.iter().map(|v| format!("{v:.6e}")).collect();
    parts.join(", ")
}

/// The analytic eigenstructure of F at rest (the classic INS error modes): the horizontal
/// velocity/attitude coupling oscillates at the Schuler frequency ω_s = √(g/R) (84.4 min),
/// split by the Earth rate into ω_s ± ω_ie sin L (Foucault), beside the 24 h (sidereal)
/// Earth-rate mode ±iω_ie and the unstable vertical channel ±√(−∂g/∂h) (real).
#[test]
fn schuler_foucault_and_earth_rate_modes() {
    let model = InsErrorModel::new(tactical::<f64>()).unwrap();
    let w = wgs84::EARTH_RATE;
    for lat_deg in [0.0f64, 45.0, -30.0] {
        let lat = lat_deg * DEG;
        let nav = NavState::new(
            Geodetic::new(lat, 0.0, 0.0),
            Vector3::zeros(),
            NavState::attitude_from_euler(0.0, 0.0, 0.0),
        );
        let g = normal_gravity(&nav.position);
        // At rest the specific force is −g^n.
        let f = model.system_matrix(&nav, &(-g));
        let f9: SMatrix<f64, 9, 9> = f.fixed_view::<9, 9>(0, 0).into_owned();
        let eig = f9.complex_eigenvalues();
        let mut imag: Vec<f64> = eig.iter().map(|c| c.im).filter(|x| *x > 1e-9).collect();
        imag.sort_by(f64::total_cmp);
        let mut real: Vec<f64> = eig
            .iter()
            .filter(|c| c.im.abs() < 1e-12)
            .map(|c| c.re)
            .collect();
        real.sort_by(f64::total_cmp);
        let (r_n, r_e) = radii_of_curvature(lat);
        // The Schuler frequency of the mean radius √(R_N R_E) (the two axes' √(g/R_N),
        // √(g/R_E) differ by ≤ 0.34 %).
        let schuler = (g[2] / (r_n * r_e).sqrt()).sqrt();
        let foucault = w * lat.sin().abs();
        println!(
            "L = {lat_deg}°: imaginary parts {}, real {}; ω_s = {schuler:.6e} \
             ({:.2} min), ω_ie sin L = {foucault:.3e}, ω_ie = {w:.6e}",
            list(&imag),
            list(&real),
            core::f64::consts::TAU / schuler / 60.0
        );
        assert_eq!(imag.len(), 3, "three oscillatory pairs");
        // The Earth-rate mode: ω_ie to 1e-3 (its coupling with Schuler shifts it by
        // O(ω_ie²/ω_s²) ≈ 3.5e-3 ... measured below 1e-3).
        assert!(
            (imag[0] / w - 1.0).abs() < 1e-3,
            "Earth-rate mode {}",
            imag[0]
        );
        // Schuler ± Foucault: the mean within 0.5 % of ω_s (the ellipsoid's two radii),
        // the split 2ω_ie sin L within 2e-6 rad/s (the R_N/R_E difference splits the pair by
        // up to ω_s·0.17 % ≈ 2.1e-6 rad/s even at the equator).
        let mean = 0.5 * (imag[1] + imag[2]);
        let split = imag[2] - imag[1];
        println!(
            "  Schuler mean {mean:.6e} (ω_s rel. {:.2e}), split {split:.4e} vs 2ω_ie sin L \
             {:.4e}",
            mean / schuler - 1.0,
            2.0 * foucault
        );
        assert!((mean / schuler - 1.0).abs() < 5e-3);
        assert!((split - 2.0 * foucault).abs() < 2.5e-6);
        // Vertical channel: ±√(−∂g_D/∂h) ≈ ±√(2g/R).
        let (_, dg_dh) = crate::earth::normal_gravity_jacobian(&nav.position);
        let vertical = (-dg_dh[2]).sqrt();
        assert!(real.len() >= 3, "real eigenvalues {real:?}");
        // The Coriolis coupling of the vertical with the east velocity (2ω_ie cos L) moves
        // it by (2ω_ie cos L)²/(2·2g/R) ≈ 0.35 % at most.
        let top = real[real.len() - 1];
        println!("  vertical channel ±{top:.6e} vs √(−∂g_D/∂h) = {vertical:.6e}");
        assert!((top / vertical - 1.0).abs() < 5e-3);
        assert!((real[0] / vertical + 1.0).abs() < 5e-3);
    }
}

/// The true antenna position and velocity of a truth solution with lever arm `l`, exactly:
/// the position through ECEF (no small-offset approximation), the velocity
/// v + C(ω × l) − ω_ie × (C l) with the true rate.
fn true_antenna(truth: &InsSolution<f64>, rate: &Vector3<f64>, l: &Vector3<f64>) -> GnssFix<f64> {
    let c = *truth.nav.attitude.to_rotation_matrix().matrix();
    let p = truth.nav.position;
    let c_en = ecef_to_ned(p.latitude, p.longitude);
    let antenna = ecef_to_geodetic(&(geodetic_to_ecef(&p) + c_en.transpose() * (c * l)));
    let v = truth.nav.velocity + c * rate.cross(l) - earth_rate(p.latitude).cross(&(c * l));
    GnssFix {
        time: 0.0,
        position: antenna,
        position_sigma: Vector3::new(1.5, 1.5, 3.0),
        velocity: Some((v, Vector3::new(0.05, 0.05, 0.1))),
    }
}

/// The GNSS measurement's H against finite differences, lever arm included: perturb the
/// nominal by δx (the truth), form the exact antenna fix of the truth, and compare the
/// residual y with Hδx. The residual at δx = 0 (the curvature of the Earth over the lever
/// arm, |l|²/R ≈ 3e-7 m) is subtracted; what remains falls quadratically with δ.
#[test]
fn gnss_h_matches_finite_differences() {
    let imu = tactical::<f64>();
    let mut ins = Strapdown::new(moving_nominal(), &imu).unwrap();
    // One step sets the nominal angular rate of the lever-arm velocity term.
    ins.propagate(&moving_increment(0.01), 0.01).unwrap();
    let l = Vector3::new(1.2, -0.4, -0.9);
    let aiding = GnssAiding::new(l).unwrap();
    let nominal = *ins.solution();
    let rate = ins.angular_rate();
    let y_at = |dx: &SVector<f64, 15>| {
        let truth = nominal.corrected(dx);
        let true_rate = rate - Vector3::new(dx[12], dx[13], dx[14]);
        let fix = true_antenna(&truth, &true_rate, &l);
        aiding.position_velocity(&ins, &fix).unwrap()
    };
    let zero = y_at(&SVector::zeros());
    println!(
        "GNSS residual at δx = 0 (lever-arm curvature): position {:.2e} m, velocity {:.2e} m/s",
        zero.residual().fixed_rows::<3>(0).norm(),
        zero.residual().fixed_rows::<3>(3).norm()
    );
    assert!(zero.residual().norm() < 1e-6);
    let h = *zero.matrix();
    let scales = [10.0, 0.1, 1e-3, 1e-2, 1e-3];
    let names = ["r", "v", "psi", "ba", "bg"];
    for (j, name) in names.iter().enumerate() {
        let mut worst = [0.0f64; 2];
        for (k, scale) in [scales[j], scales[j] / 10.0].into_iter().enumerate() {
            let mut dx = SVector::<f64, 15>::zeros();
            dx.fixed_rows_mut::<3>(3 * j)
                .copy_from(&(direction() * scale));
            let m = y_at(&dx);
            let y = m.residual() - zero.residual();
            let predicted = h * dx;
            if predicted.norm() == 0.0 {
                // δb_a does not enter a GNSS measurement.
                assert!(y.norm() < 1e-9, "δ{name}: {y}");
                worst[k] = f64::NAN;
                continue;
            }
            worst[k] = (y - predicted).norm() / predicted.norm();
        }
        println!(
            "  H·δ{name:<3}: relative residual {:.2e} at δ = {:.0e}, {:.2e} at δ/10",
            worst[0], scales[j], worst[1]
        );
        if worst[0].is_nan() {
            continue;
        }
        // First order to 1e-3 (measured ≤ 1e-5), falling with δ (≥ 5× for 10× smaller δ;
        // the position block is linear to the cross term δr·l/R ≈ 2e-7 relative).
        assert!(worst[0] < 1e-3 && worst[1] < 1e-3, "δ{name}");
        assert!(
            worst[1] < worst[0] / 5.0 || worst[1] < 1e-6,
            "δ{name}: not first order"
        );
    }
    // The attitude block of H_r is +[(Ĉ l)×] with C = (I − [ψ×])Ĉ: a positive yaw error ψ_D
    // (truth yawed left of the estimate) moves a forward antenna left, as H says.
    let arm = nominal.nav.attitude * l;
    let block: Matrix3<f64> = h.fixed_view::<3, 3>(0, index::ATTITUDE).into_owned();
    assert!((block - skew(&arm)).norm() < 1e-15);
}

/// Closed-loop feedback followed by `corrected(0)` gives, to the bit, the open-loop
/// `corrected(δx)`; and `error_from` inverts `corrected`.
#[test]
fn feedback_equals_open_loop_correction() {
    let imu = tactical::<f64>();
    let mut ins = Strapdown::new(moving_nominal(), &imu).unwrap();
    let dx = SVector::<f64, 15>::from_fn(|i, _| {
        let s = [3.0, 0.2, 2e-3, 1e-3, 1e-5][i / 3];
        s * ((i as f64) * 0.731).sin()
    });
    let open = ins.corrected(&dx);
    ins.feed_back(&dx).unwrap();
    let closed = ins.corrected(&SVector::zeros());
    assert_eq!(open, closed, "closed loop = open loop, to the bit");
    let back = open.error_from(&moving_nominal());
    let worst = (back - dx).abs().max();
    println!("error_from(corrected(δx)) − δx: {worst:.2e}");
    assert!(worst < 1e-9, "{worst:e}");
}

/// A tiny linear-congruential generator for noise in the unit tests (no dependency).
struct Lcg(u64);
impl Lcg {
    /// A sample of N(0, 1) by the sum of 12 uniforms (Irwin–Hall).
    fn gauss(&mut self) -> f64 {
        let mut s = -6.0;
        for _ in 0..12 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            s += (self.0 >> 11) as f64 / (1u64 << 53) as f64;
        }
        s
    }
}

/// Levelling: noise-free, roll and pitch to 1e-12 rad; with white specific-force noise of σ
/// per sample over N samples, to within 4σ/(g√N) (the tilt of the mean's noise). Yaw from
/// the velocity heading above the threshold, none below.
#[test]
fn levelling_and_heading() {
    let mut worst: f64 = 0.0;
    for (roll, pitch, yaw) in [
        (0.0, 0.0, 0.0),
        (10.0, -5.0, 40.0),
        (-30.0, 20.0, 200.0),
        (170.0, 60.0, -90.0),
    ] {
        let nav = NavState::new(
            Geodetic::from_degrees(52.0, 4.0, 0.0),
            Vector3::zeros(),
            NavState::attitude_from_euler(roll * DEG, pitch * DEG, yaw * DEG),
        );
        let inc = rest_increment(&nav, 0.01);
        let mut levelling = Levelling::new();
        for _ in 0..100 {
            levelling.add(&inc, 0.01).unwrap();
        }
        let (r, p) = levelling.roll_pitch().unwrap();
        let (r0, p0, _) = nav.euler();
        worst = worst.max((r - r0).abs()).max((p - p0).abs());
    }
    println!("levelling, noise-free: worst roll/pitch error {worst:.2e} rad");
    assert!(worst < 1e-12);

    // Noisy: σ = 0.05 m/s² per sample, N = 2000 → σ/(g√N) = 1.14e-4 rad.
    let nav = NavState::new(
        Geodetic::from_degrees(-33.0, 151.0, 50.0),
        Vector3::zeros(),
        NavState::attitude_from_euler(3.0 * DEG, -2.0 * DEG, 10.0 * DEG),
    );
    let (sigma, n, dt) = (0.05, 2000, 0.005);
    let exact = rest_increment(&nav, dt);
    let mut rng = Lcg(17);
    let mut levelling = Levelling::new();
    for _ in 0..n {
        let noise = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * sigma * dt;
        let inc = ImuIncrement {
            dtheta: exact.dtheta,
            dv: exact.dv + noise,
        };
        levelling.add(&inc, dt).unwrap();
    }
    let (r, p) = levelling.roll_pitch().unwrap();
    let (r0, p0, _) = nav.euler();
    let bound = 4.0 * sigma / (9.8 * (n as f64).sqrt());
    println!(
        "levelling, σ_f = {sigma} m/s², N = {n}: roll error {:.2e}, pitch error {:.2e} rad \
         (4σ/(g√N) = {bound:.2e})",
        r - r0,
        p - p0
    );
    assert!((r - r0).abs() < bound && (p - p0).abs() < bound);

    // Heading from velocity.
    let v = Vector3::new(3.5 * (40.0 * DEG).cos(), 3.5 * (40.0 * DEG).sin(), 0.2);
    let yaw = heading_from_velocity(&v, DEFAULT_HEADING_SPEED).unwrap();
    assert!((yaw - 40.0 * DEG).abs() < 1e-15);
    assert_eq!(
        heading_from_velocity(&(v * 0.5), DEFAULT_HEADING_SPEED),
        None
    );
    assert!(level(&Vector3::<f64>::zeros()).is_err());
    assert!(level(&Vector3::new(f64::NAN, 0.0, -9.8)).is_err());
}

/// The alignment state machine: levelling, a slow fix (no heading), a fast fix (aligned),
/// the lever arm moved from the antenna to the IMU; and a given attitude.
#[test]
fn alignment_state_machine() {
    let truth = NavState::new(
        Geodetic::from_degrees(48.1, 11.6, 520.0),
        Vector3::zeros(),
        NavState::attitude_from_euler(1.0 * DEG, -2.0 * DEG, 75.0 * DEG),
    );
    let l = Vector3::new(0.5, 0.0, -1.2);
    let mut align = Alignment::levelling(3.0)
        .unwrap()
        .with_lever_arm(l)
        .unwrap();
    assert_eq!(align.status(), AlignmentStatus::Levelling);
    let inc = rest_increment(&truth, 0.01);
    for _ in 0..500 {
        align.still(&inc, 0.01).unwrap();
    }
    let (roll, pitch) = align.end_still().unwrap();
    // At 520 m the normal gravity's north component (−8.08e-9 h sin 2L) tilts it by 4e-7 rad.
    assert!((roll - 1.0 * DEG).abs() < 1e-6 && (pitch + 2.0 * DEG).abs() < 1e-6);
    assert_eq!(align.status(), AlignmentStatus::AwaitingHeading);
    let heading = 75.0 * DEG;
    let fix_at = |speed: f64| {
        let v = Vector3::new(speed * heading.cos(), speed * heading.sin(), 0.0);
        let antenna = truth.position.displaced(&(truth.attitude * l));
        GnssFix {
            time: 1.0,
            position: antenna,
            position_sigma: Vector3::new(2.0, 2.0, 4.0),
            velocity: Some((v, Vector3::new(0.1, 0.1, 0.2))),
        }
    };
    assert_eq!(align.fix(&fix_at(2.0)), None, "too slow for a heading");
    let state = align.fix(&fix_at(4.0)).unwrap();
    assert_eq!(align.status(), AlignmentStatus::Aligned);
    let (r, p, y) = state.euler();
    let position_error = state.position.ned_from(&truth.position).norm();
    println!(
        "alignment: roll {:.3e}, pitch {:.3e}, yaw {:.3e} rad off; position {position_error:.2e} m",
        r - 1.0 * DEG,
        p + 2.0 * DEG,
        y - heading
    );
    assert!((y - heading).abs() < 1e-12 && position_error < 1e-6);
    assert_eq!(align.fix(&fix_at(4.0)), None, "aligned once");

    let mut given = Alignment::from_attitude(0.1, 0.2, 0.3).unwrap();
    assert_eq!(given.status(), AlignmentStatus::AwaitingFix);
    let state = given.fix(&fix_at(0.0)).unwrap();
    let (r, p, y) = state.euler();
    assert!((r - 0.1).abs() < 1e-12 && (p - 0.2).abs() < 1e-12 && (y - 0.3).abs() < 1e-12);
    assert!(Alignment::<f64>::levelling(0.0).is_err());
}

/// Refusals: non-finite increments, dt ≤ 0 or non-finite, a pole (at construction, reached
/// by a step, reached by feedback): an error, and the mechanization bit-identical.
#[test]
fn refusals_leave_the_state_unchanged() {
    let imu = tactical::<f64>();
    let mut ins = Strapdown::new(moving_nominal(), &imu).unwrap();
    ins.propagate(&moving_increment(0.01), 0.01).unwrap();
    let before = ins;
    let good = moving_increment(0.01);
    for bad in [
        ImuIncrement {
            dtheta: Vector3::new(f64::NAN, 0.0, 0.0),
            dv: good.dv,
        },
        ImuIncrement {
            dtheta: good.dtheta,
            dv: Vector3::new(0.0, f64::INFINITY, 0.0),
        },
    ] {
        let e = ins.propagate(&bad, 0.01).unwrap_err();
        assert_eq!(
            e,
            Error::NonFiniteResult {
                quantity: Quantity::NominalSolution
            }
        );
        assert_eq!(ins, before);
    }
    for dt in [0.0, -0.01, f64::NAN, f64::INFINITY] {
        let e = ins.propagate(&good, dt).unwrap_err();
        assert!(
            matches!(e, Error::InvalidParameter { name: "dt", .. }),
            "{e:?}"
        );
        assert_eq!(ins, before);
    }
    // An enormous but finite increment overflows: refused.
    let huge = ImuIncrement {
        dtheta: good.dtheta,
        dv: Vector3::new(1e308, 1e308, 0.0),
    };
    assert!(ins.propagate(&huge, 0.01).is_err());
    assert_eq!(ins, before);

    // The pole: refused at construction, and when a step or a feedback reaches it.
    let mut at_pole = moving_nominal();
    at_pole.nav.position.latitude = core::f64::consts::FRAC_PI_2;
    assert!(Strapdown::new(at_pole, &imu).is_err());
    let mut near = moving_nominal();
    near.nav.position.latitude = core::f64::consts::FRAC_PI_2 - 1e-6;
    near.nav.velocity = Vector3::new(1000.0, 0.0, 0.0);
    let mut ins = Strapdown::new(near, &imu).unwrap();
    let before = ins;
    assert!(ins.propagate(&good, 0.01).is_err(), "a step onto the pole");
    assert_eq!(ins, before);
    let mut dx = SVector::<f64, 15>::zeros();
    dx[0] = 10.0; // 10 m north: past the pole
    assert!(ins.feed_back(&dx).is_err());
    assert_eq!(ins, before);

    // The error model and the GNSS measurement refuse their bad inputs too.
    let model = InsErrorModel::new(imu).unwrap();
    let ins = Strapdown::new(moving_nominal(), &imu).unwrap();
    assert!(model.discretize(&ins, &good, 0.0).is_err());
    assert!(model.discretize(&ins, &good, f64::NAN).is_err());
    let mut fix = true_antenna(ins.solution(), &Vector3::zeros(), &Vector3::zeros());
    fix.position_sigma[1] = 0.0;
    let e = GnssAiding::default().position(&ins, &fix).unwrap_err();
    assert!(matches!(
        e,
        Error::InvalidParameter {
            name: "position_sigma",
            ..
        }
    ));
    fix.position_sigma[1] = 1.0;
    fix.velocity = None;
    let e = GnssAiding::default()
        .position_velocity(&ins, &fix)
        .unwrap_err();
    assert!(matches!(
        e,
        Error::InvalidParameter {
            name: "velocity",
            ..
        }
    ));
    assert!(GnssAiding::new(Vector3::new(0.0, f64::NAN, 0.0)).is_err());
}

/// The IMU parameters are validated, each refusal naming its parameter; τ = ∞ is a
/// random constant (no decay, no driving noise), a random walk has its density.
#[test]
fn imu_parameters_are_validated() {
    let ok = [1e-5, 1e-3, 1e-6, 100.0, 1e-2, 100.0];
    let names = [
        "angle_random_walk",
        "velocity_random_walk",
        "gyro_bias_sigma",
        "gyro_bias_tau",
        "accel_bias_sigma",
        "accel_bias_tau",
    ];
    for (k, name) in names.iter().enumerate() {
        for bad in [0.0, -1.0, f64::NAN] {
            let mut p = ok;
            p[k] = bad;
            let e = ImuErrorModel::gauss_markov(p[0], p[1], p[2], p[3], p[4], p[5]).unwrap_err();
            assert!(
                matches!(e, Error::InvalidParameter { name: n, .. } if n == *name),
                "{name} = {bad}: {e:?}"
            );
        }
    }
    let constant = BiasModel::gauss_markov(1e-3, f64::INFINITY).unwrap();
    assert_eq!(
        (
            constant.rate(),
            constant.driving_density(),
            constant.decay(1.0)
        ),
        (0.0, 0.0, 1.0)
    );
    let walk = BiasModel::random_walk(1e-3f64, 2e-5).unwrap();
    assert_eq!(walk.rate(), 0.0);
    assert!((walk.driving_density() - 4e-10).abs() < 1e-24);
    assert!(BiasModel::random_walk(1e-3, -1.0).is_err());
    let gm = BiasModel::gauss_markov(2e-3f64, 50.0).unwrap();
    assert!((gm.driving_density() - 2.0 * 4e-6 / 50.0).abs() < 1e-20);
    assert!((gm.decay(5.0) - (-0.1f64).exp()).abs() < 1e-16);
}

/// The noise model: W = G Q Gᵀ is the attitude-independent diagonal, and Q_d from each
/// discretizer is symmetric and agrees with W·dt to first order; the three discretizers
/// agree to O(dt²); two composed steps equal one Van Loan step over 2dt for a constant F.
#[test]
fn noise_and_discretizers() {
    let imu = tactical::<f64>();
    let model = InsErrorModel::new(imu).unwrap();
    let nominal = Strapdown::new(moving_nominal(), &imu).unwrap();
    let g = model.noise_shaping(nominal.nav());
    let w = g * model.spectral_density() * g.transpose();
    assert!((w - model.noise_intensity()).abs().max() < 1e-22);
    let dt = 0.01;
    let input = moving_increment(dt);
    let exact = model.discretize(&nominal, &input, dt).unwrap();
    let q_scale = model.noise_intensity().abs().max() * dt;
    for (name, step) in [
        (
            "first-order",
            InsErrorModel::with_discretizer(imu, FirstOrder)
                .unwrap()
                .discretize(&nominal, &input, dt)
                .unwrap(),
        ),
        (
            "trapezoid",
            InsErrorModel::with_discretizer(imu, Trapezoid)
                .unwrap()
                .discretize(&nominal, &input, dt)
                .unwrap(),
        ),
    ] {
        let dphi = (step.transition - exact.transition).abs().max();
        let dq = (step.process_noise - exact.process_noise).abs().max() / q_scale;
        println!("{name} vs Van Loan at dt = {dt}: |ΔΦ| {dphi:.2e}, |ΔQ_d|/|W dt| {dq:.2e}");
        // O(dt²) in Φ: ½|F²|dt² ≈ ½·9.8·1·1e-4.
        assert!(dphi < 1e-3 && dq < 1e-1);
        assert_eq!(step.process_noise, step.process_noise.transpose());
    }
    assert_eq!(exact.process_noise, exact.process_noise.transpose());
    // The step as a process model refuses another dt.
    let mut kf =
        KalmanFilter::new(Estimate::new(SVector::<f64, 15>::zeros(), SMatrix::identity()).unwrap())
            .unwrap();
    assert!(kf.predict(&exact, 0.02).is_err());
    kf.predict(&exact, dt).unwrap();
}

/// End to end with the core's filter (independent of the aiding loop): a body at rest with
/// a biased, noise-free IMU, closed loop with 1 Hz exact GNSS position and velocity fixes
/// for 10 minutes: the position error stays within 3σ and the vertical accelerometer bias
/// is estimated.
#[test]
fn closed_loop_ins_gnss_at_rest() {
    let imu = tactical::<f64>();
    let model = InsErrorModel::new(imu).unwrap();
    let truth = NavState::new(
        Geodetic::from_degrees(45.0, 7.0, 250.0),
        Vector3::zeros(),
        NavState::attitude_from_euler(1.0 * DEG, 2.0 * DEG, 30.0 * DEG),
    );
    let dt = 0.01;
    let exact = rest_increment(&truth, dt);
    let bias_a = Vector3::new(0.0, 0.0, 5e-3);
    let biased = ImuIncrement {
        dtheta: exact.dtheta,
        dv: exact.dv + bias_a * dt,
    };
    let mut ins = Strapdown::new(InsSolution::new(truth), &imu).unwrap();
    let p0 = model
        .initial_covariance(
            &Vector3::repeat(1.0),
            &Vector3::repeat(0.1),
            &Vector3::repeat(1e-3),
        )
        .unwrap();
    let mut kf =
        KalmanFilter::new(Estimate::new(SVector::<f64, 15>::zeros(), p0).unwrap()).unwrap();
    let aiding = GnssAiding::default();
    let fix = GnssFix {
        time: 0.0,
        position: truth.position,
        position_sigma: Vector3::new(0.5, 0.5, 1.0),
        velocity: Some((Vector3::zeros(), Vector3::repeat(0.05))),
    };
    for k in 1..=60_000 {
        let step = model.discretize(&ins, &biased, dt).unwrap();
        kf.predict(&step, dt).unwrap();
        ins.propagate(&biased, dt).unwrap();
        if k % 100 == 0 {
            let m = aiding.position_velocity(&ins, &fix).unwrap();
            kf.update(m.model(), m.residual()).unwrap();
            ins.feed_back(kf.state()).unwrap();
            kf.set_state(SVector::zeros()).unwrap();
        }
    }
    let error = InsSolution::new(truth).error_from(ins.solution());
    let sigma = kf.std_devs();
    let position = error.fixed_rows::<3>(0).norm();
    let bias_est = ins.solution().accel_bias[2];
    println!(
        "closed loop at rest, 600 s: position error {position:.3e} m (σ {:.2e}, {:.2e}, {:.2e}), \
         b_a,z estimate {bias_est:.4e} (true {:.1e}, σ {:.1e})",
        sigma[0], sigma[1], sigma[2], bias_a[2], sigma[11]
    );
    for i in 0..3 {
        assert!(error[i].abs() < 3.0 * sigma[i], "position {i}");
    }
    assert!((bias_est - bias_a[2]).abs() < 3.0 * sigma[11].max(1e-4));
}

/// `f32`: the error step, a GNSS update and levelling run in single precision and agree
/// with `f64` to its precision.
#[test]
fn f32_runs() {
    let imu32 = tactical::<f32>();
    let n64 = moving_nominal();
    let nav32 = NavState::new(
        Geodetic::new(0.7f32, -1.2, 300.0),
        Vector3::new(20.0, -15.0, -1.5),
        NavState::attitude_from_euler(
            (5.0 * DEG) as f32,
            (-10.0 * DEG) as f32,
            (300.0 * DEG) as f32,
        ),
    );
    let s32 = InsSolution {
        nav: nav32,
        accel_bias: n64.accel_bias.cast::<f32>(),
        gyro_bias: n64.gyro_bias.cast::<f32>(),
    };
    let mut ins32 = Strapdown::new(s32, &imu32).unwrap();
    let inc32 = ImuIncrement::from_rates(
        &Vector3::new(0.02f32, -0.01, 0.1),
        &Vector3::new(1.0f32, 0.5, -9.7),
        0.01,
    );
    let step32 = InsErrorModel::new(imu32)
        .unwrap()
        .discretize(&ins32, &inc32, 0.01)
        .unwrap();
    let imu = tactical::<f64>();
    let ins64 = Strapdown::new(n64, &imu).unwrap();
    let step64 = InsErrorModel::new(imu)
        .unwrap()
        .discretize(&ins64, &moving_increment(0.01), 0.01)
        .unwrap();
    let dphi = (step32.transition.cast::<f64>() - step64.transition)
        .abs()
        .max();
    println!("f32 vs f64: |ΔΦ| {dphi:.2e}");
    assert!(dphi < 1e-5);
    ins32.propagate(&inc32, 0.01).unwrap();
    let fix = GnssFix {
        time: 0.0f32,
        position: ins32.nav().position,
        position_sigma: Vector3::new(1.0, 1.0, 2.0),
        velocity: Some((ins32.nav().velocity, Vector3::repeat(0.1))),
    };
    let m = GnssAiding::new(Vector3::new(1.0f32, 0.0, -0.5))
        .unwrap()
        .position_velocity(&ins32, &fix)
        .unwrap();
    let mut kf = KalmanFilter::new(
        Estimate::new(
            SVector::<f32, 15>::zeros(),
            SMatrix::<f32, 15, 15>::identity() * 0.01,
        )
        .unwrap(),
    )
    .unwrap();
    kf.update(m.model(), m.residual()).unwrap();
    assert!(kf.state().iter().all(|x| x.is_finite()));
    let (r, p) = level(&Vector3::new(0.0f32, 0.0, -9.8)).unwrap();
    assert!(r.abs() < 1e-7 && p.abs() < 1e-7);
}

/// `corrected` with δx = 0 is the identity, to the bit.
#[test]
fn zero_correction_is_the_identity() {
    let s = moving_nominal();
    assert_eq!(s.corrected(&SVector::zeros()), s);
}

/// Open and closed loop agree to first order: the same biased IMU and the same fixes, one
/// filter correcting the nominal solution after every fix (closed loop), the other leaving
/// it to drift and reporting nominal + δx̂ (open loop). Their solutions differ by the
/// second-order terms the open loop's linearization about a drifting nominal neglects:
/// small against the open loop's δx̂ (the size of the first-order correction).
#[test]
fn open_and_closed_loop_agree_to_first_order() {
    let imu = tactical::<f64>();
    let model = InsErrorModel::new(imu).unwrap();
    let truth = NavState::new(
        Geodetic::from_degrees(45.0, 7.0, 250.0),
        Vector3::zeros(),
        NavState::attitude_from_euler(1.0 * DEG, 2.0 * DEG, 30.0 * DEG),
    );
    let dt = 0.01;
    let exact = rest_increment(&truth, dt);
    let biased = ImuIncrement {
        dtheta: exact.dtheta + Vector3::new(1e-5, -5e-6, 8e-6) * dt,
        dv: exact.dv + Vector3::new(2e-3, -1e-3, 3e-3) * dt,
    };
    let mut d0 = SVector::<f64, 15>::zeros();
    d0.fixed_rows_mut::<3>(0)
        .copy_from(&Vector3::new(3.0, -2.0, 1.0));
    d0.fixed_rows_mut::<3>(3)
        .copy_from(&Vector3::new(0.1, 0.05, -0.05));
    d0.fixed_rows_mut::<3>(6)
        .copy_from(&Vector3::new(1e-3, -1e-3, 5e-3));
    let start = InsSolution::new(truth).corrected(&(-d0));
    let p0 = model
        .initial_covariance(
            &Vector3::repeat(5.0),
            &Vector3::repeat(0.2),
            &Vector3::new(3e-3, 3e-3, 1e-2),
        )
        .unwrap();
    let aiding = GnssAiding::default();
    let fix = GnssFix {
        time: 0.0,
        position: truth.position,
        position_sigma: Vector3::new(0.5, 0.5, 1.0),
        velocity: Some((Vector3::zeros(), Vector3::repeat(0.05))),
    };
    let mut runs = Vec::new();
    for closed in [false, true] {
        let mut ins = Strapdown::new(start, &imu).unwrap();
        let mut kf =
            KalmanFilter::new(Estimate::new(SVector::<f64, 15>::zeros(), p0).unwrap()).unwrap();
        for k in 1..=6000 {
            let step = model.discretize(&ins, &biased, dt).unwrap();
            kf.predict(&step, dt).unwrap();
            ins.propagate(&biased, dt).unwrap();
            if k % 100 == 0 {
                let m = aiding.position_velocity(&ins, &fix).unwrap();
                kf.update(m.model(), m.residual()).unwrap();
                if closed {
                    ins.feed_back(kf.state()).unwrap();
                    kf.set_state(SVector::zeros()).unwrap();
                }
            }
        }
        runs.push((ins.corrected(kf.state()), *kf.state(), kf.std_devs()));
    }
    let (open, open_dx, _) = runs[0];
    let (closed, _, sigma) = runs[1];
    let difference = closed.error_from(&open);
    let truth_solution = InsSolution::new(truth);
    let (e_open, e_closed) = (
        truth_solution.error_from(&open),
        truth_solution.error_from(&closed),
    );
    let names = ["r", "v", "psi", "ba", "bg"];
    println!(
        "open vs closed loop after 60 s (5 blocks: |open δx̂|, |closed − open|, σ, |error open|, |error closed|)"
    );
    for (i, name) in names.iter().enumerate() {
        let n = |v: &SVector<f64, 15>| v.fixed_rows::<3>(3 * i).norm();
        let s = sigma.fixed_rows::<3>(3 * i).norm();
        println!(
            "  {name:>3}: {:.3e}  {:.3e}  σ {s:.3e}  {:.3e}  {:.3e}",
            n(&open_dx),
            n(&difference),
            n(&e_open),
            n(&e_closed)
        );
        // First order: the two loops differ by a small fraction of the open loop's
        // correction (measured ≤ 1.8 %, the attitude; 5 % asserted) and of the filter's σ.
        assert!(n(&difference) < 0.05 * n(&open_dx) + 1e-12, "{name}");
        assert!(n(&difference) < 0.1 * s, "{name}");
    }
}

/// The coning and sculling state: the first step (no previous sample) is, to the bit, a
/// step whose previous sample equals the current one (constant rates: both corrections are
/// exactly zero) and one without corrections; `reset` forgets the previous sample,
/// `set_previous_increment` refuses bad input and changes nothing; for rates linear in time
/// over two unequal intervals the coning correction is the exact $\tfrac1{12}(a\times b)\tau^3$.
#[test]
fn coning_state_first_sample_reset_and_unequal_intervals() {
    let imu = tactical::<f64>();
    let dt = 0.01;
    let input = moving_increment(dt);
    let fresh = Strapdown::new(moving_nominal(), &imu).unwrap();
    assert_eq!(fresh.corrections(), IncrementCorrections::TwoSample);
    assert_eq!(fresh.previous_increment(), None);
    let mut same = fresh;
    same.set_previous_increment(&input, dt).unwrap();
    let off = fresh.with_corrections(IncrementCorrections::None);
    let first = fresh.step(&input, dt).unwrap();
    assert_eq!(first, same.step(&input, dt).unwrap());
    assert_eq!(first, off.step(&input, dt).unwrap());

    // propagate keeps the raw sample; reset forgets it; refusals change nothing.
    let mut ins = fresh;
    ins.propagate(&input, dt).unwrap();
    assert_eq!(ins.previous_increment(), Some((input, dt)));
    let before = ins;
    let bad = ImuIncrement {
        dtheta: Vector3::new(f64::NAN, 0.0, 0.0),
        dv: input.dv,
    };
    assert!(ins.set_previous_increment(&bad, dt).is_err());
    assert!(ins.set_previous_increment(&input, 0.0).is_err());
    assert_eq!(ins, before);
    ins.reset(moving_nominal()).unwrap();
    assert_eq!(ins.previous_increment(), None);

    // ω(t) = a + b t over (−τ_p, 0] and (0, τ], τ_p = 2τ: the corrected rotation differs from
    // Exp(α) by c α_{k−1} × α = (a × b) τ³/12 (to O(α) relative, the composition's BCH terms).
    let (a, b) = (Vector3::new(0.3, -0.1, 0.5), Vector3::new(2.0, 1.5, -1.0));
    let (tau, tau_p) = (0.01, 0.02);
    let current = ImuIncrement {
        dtheta: a * tau + b * (tau * tau / 2.0),
        dv: input.dv,
    };
    let previous = ImuIncrement {
        dtheta: a * tau_p - b * (tau_p * tau_p / 2.0),
        dv: input.dv,
    };
    let mut still = Strapdown::new(InsSolution::new(*fresh.nav()), &imu).unwrap();
    still.set_previous_increment(&previous, tau_p).unwrap();
    let with = still.step(&current, tau).unwrap().nav.attitude;
    let without = still
        .with_corrections(IncrementCorrections::None)
        .step(&current, tau)
        .unwrap()
        .nav
        .attitude;
    // C(−)·F·Exp(α′) against C(−)·F·Exp(α): the body-frame difference.
    let difference = (without.inverse() * with).scaled_axis();
    let exact = a.cross(&b) * (tau * tau * tau / 12.0);
    let relative = (difference - exact).norm() / exact.norm();
    println!(
        "coning over unequal intervals: correction {:.4e} rad, exact {:.4e} rad, relative \
         difference {relative:.2e}",
        difference.norm(),
        exact.norm()
    );
    assert!(relative < 1e-2, "{relative:e}");
}

/// What a `Strapdown` keeps of its last step for the error model: the mean attitude
/// $\bar C^n_b$ and the specific-force increment $\Delta v^n_f$ of step 1 (the identity and
/// zero before the first step), against the exact means for a constant body rate about the
/// body's z axis, $\omega = 1$ rad/s over $\tau = 0.1$ s, level and still at 45° N:
/// $\frac1\tau\int_0^\tau R_z(\omega t)\\,dt$ has $\sin\theta/\theta$ and $(1 - \cos\theta)/\theta$,
/// $\theta = \omega\tau$, in its top block. The only difference is the navigation frame's own
/// turn over the step, $\tfrac12\omega_{in}\tau \approx 4\cdot10^{-6}$ (relative). And the error
/// model reads exactly these: the first-order $\Phi$ has $[\bar f^n\times]\tau$ with
/// $\bar f^n = \Delta v^n_f/\tau$ and $-\bar C^n_b\tau$ in its velocity rows.
#[test]
fn the_step_means_kept_for_the_error_model() {
    let imu = tactical::<f64>();
    let start = NavState::new(
        Geodetic::from_degrees(45.0, 7.0, 100.0),
        Vector3::zeros(),
        NavState::attitude_from_euler(0.0, 0.0, 0.0),
    );
    let ins = Strapdown::new(InsSolution::new(start), &imu).unwrap();
    assert_eq!(ins.mean_attitude(), &Matrix3::identity());
    assert_eq!(ins.specific_force_increment(), &Vector3::zeros());

    let (w, tau) = (1.0, 0.1);
    let f_b = Vector3::new(1.0, 0.0, -9.8);
    let input = ImuIncrement::from_rates(&Vector3::new(0.0, 0.0, w), &f_b, tau);
    let mut after = ins;
    after.propagate(&input, tau).unwrap();
    let theta: f64 = w * tau;
    let (s, c) = (theta.sin() / theta, (1.0 - theta.cos()) / theta);
    let mean_rotation = Matrix3::new(s, -c, 0.0, c, s, 0.0, 0.0, 0.0, 1.0);
    let attitude_error = (after.mean_attitude() - mean_rotation).abs().max();
    let force_error = (after.specific_force_increment() / tau - mean_rotation * f_b)
        .abs()
        .max();
    println!(
        "kept step means: mean attitude {attitude_error:.2e}, mean specific force \
         {force_error:.2e} m/s² from the exact means of a constant body rate"
    );
    assert!(attitude_error < 1e-5, "{attitude_error:e}");
    assert!(force_error < 1e-4, "{force_error:e}");
    // Without the mean rotation, the east component would be off by (1 − cos θ)/θ · 1 m/s².
    assert!(c > 0.04);

    let model = InsErrorModel::with_discretizer(imu, FirstOrder).unwrap();
    let step = model.discretize(&ins, &input, tau).unwrap();
    let block = |row: usize, col: usize| step.transition.fixed_view::<3, 3>(row, col).into_owned();
    let f_n = after.specific_force_increment() / tau;
    assert_eq!(block(index::VELOCITY, index::ATTITUDE), skew(&f_n) * tau);
    assert_eq!(
        block(index::VELOCITY, index::ACCEL_BIAS),
        -after.mean_attitude() * tau
    );

    // The next step replaces them: a rotation about the body's x axis now.
    let second = ImuIncrement::from_rates(&Vector3::new(w, 0.0, 0.0), &f_b, tau);
    let mut next = after;
    next.propagate(&second, tau).unwrap();
    assert!((next.mean_attitude() - after.mean_attitude()).abs().max() > 1e-2);
    assert_ne!(
        next.specific_force_increment(),
        after.specific_force_increment()
    );
}
