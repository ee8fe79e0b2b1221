//! The χ² functions against mpmath ([`reference`]) and statrs, and their invariants.

mod reference;

use super::*;
use reference::{CDF, LN_GAMMA, PROBABILITIES, QUANTILES};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// The tolerance of every comparison with mpmath: relative, in f64.
const TOLERANCE: f64 = 1e-12;

fn relative_error(value: f64, reference: f64) -> f64 {
    if value == reference {
        0.0
    } else {
        (value - reference).abs() / reference.abs()
    }
}

/// The largest error seen and where, printed by `cargo test -- --nocapture`.
struct Worst {
    what: &'static str,
    error: f64,
    at: (usize, f64),
}

impl Worst {
    fn new(what: &'static str) -> Self {
        Self {
            what,
            error: 0.0,
            at: (0, 0.0),
        }
    }
    fn see(&mut self, error: f64, dof: usize, arg: f64) {
        assert!(!error.is_nan());
        if error > self.error {
            self.error = error;
            self.at = (dof, arg);
        }
    }
    fn report(&self) {
        #[cfg(feature = "std")]
        std::eprintln!(
            "{}: worst error {:.3e} at dof {}, argument {:e}",
            self.what,
            self.error,
            self.at.0,
            self.at.1
        );
    }
}

/// Every quantile of the table (dof 1..=30, 100, 1000, 10⁵, 10⁷ at p = 10⁻⁶, 0.01, 0.5,
/// 0.95, 0.99, 0.9973, 1 − 10⁻⁹) within 1e-12 of mpmath's, relative.
#[test]
fn quantile_matches_mpmath() {
    let mut worst = Worst::new("quantile vs mpmath (relative)");
    for &(dof, row) in QUANTILES {
        for (&p, &reference) in PROBABILITIES.iter().zip(row.iter()) {
            let x = quantile(p, dof).unwrap();
            let error = relative_error(x, reference);
            assert!(
                error <= TOLERANCE,
                "dof {dof}, p {p}: {x} against {reference} ({error:e})"
            );
            worst.see(error, dof, p);
        }
    }
    worst.report();
}

/// The Newton iteration from the Wilson–Hilferty start converges in a few steps over the
/// whole table (an evaluation of P or Q each).
#[test]
fn quantile_converges_in_few_steps() {
    let mut most = 0;
    for &(dof, _) in QUANTILES {
        for &p in &PROBABILITIES {
            let lower = p < 0.5;
            let target = if lower { p } else { 1.0 - p };
            let (_, steps) = gamma_quantile(dof as f64 / 2.0, target, lower);
            most = most.max(steps);
        }
    }
    #[cfg(feature = "std")]
    std::eprintln!("quantile: at most {most} evaluations");
    assert!(most <= 8, "{most} evaluations");
}

/// $P$ and $Q$ within 1e-12 of mpmath's, relative, each computed directly in its tail; a
/// reference that underflows to 0 is matched by a value below $10^{-300}$.
#[test]
fn cdf_and_survival_match_mpmath() {
    let mut worst = Worst::new("cdf and survival vs mpmath (relative)");
    for &(dof, x, p, q) in CDF {
        for (value, reference) in [(cdf(x, dof).unwrap(), p), (survival(x, dof).unwrap(), q)] {
            if reference == 0.0 {
                assert!(value < 1e-300, "dof {dof}, x {x}: {value} against 0");
                continue;
            }
            let error = relative_error(value, reference);
            assert!(
                error <= TOLERANCE,
                "dof {dof}, x {x}: {value} against {reference} ({error:e})"
            );
            worst.see(error, dof, x);
        }
    }
    worst.report();
}

/// $\ln\Gamma$ (Stirling, shifted below 15) within 1e-14 of mpmath's, relative.
#[test]
fn ln_gamma_matches_mpmath() {
    let mut worst = Worst::new("ln Γ vs mpmath (relative, absolute below 1)");
    for &(x, reference) in LN_GAMMA {
        let error = if reference.abs() < 1.0 {
            (ln_gamma(x) - reference).abs()
        } else {
            relative_error(ln_gamma(x), reference)
        };
        assert!(
            error <= 1e-14,
            "ln Γ({x}) = {} against {reference}",
            ln_gamma(x)
        );
        worst.see(error, 0, x);
    }
    worst.report();
}

/// Against an independent implementation, statrs (Cephes' incomplete gamma): its CDF on
/// a grid of dof 1..=100 and x from 0.01 k to 6 k + 20, to 1e-12 absolute (statrs' own
/// error reaches 1.0e-13, at dof 69 and 99, x = k, where ours is within an ulp of mpmath);
/// and its CDF at
/// our quantiles, $F_k(x_p) = p$, to 1e-12 relative for p ≤ 0.99. (Not statrs' own
/// quantiles: it inverts its CDF by a search whose stopping rule leaves errors up to 1e-10
/// relative at dof 2, p = 0.95, and 0.998 at dof 1, p = 10⁻⁶.)
#[test]
fn agrees_with_statrs() {
    let mut worst_cdf = Worst::new("cdf vs statrs (absolute)");
    let mut worst_quantile = Worst::new("statrs' cdf at the quantile vs p (relative)");
    for dof in 1..=100 {
        let k = dof as f64;
        let reference = ChiSquared::new(k).unwrap();
        for x in [
            0.01 * k,
            0.3 * k,
            0.9 * k,
            k,
            1.1 * k + 1.0,
            2.0 * k,
            6.0 * k + 20.0,
        ] {
            let error = (cdf(x, dof).unwrap() - reference.cdf(x)).abs();
            assert!(error <= TOLERANCE, "dof {dof}, x {x}: {error:e}");
            worst_cdf.see(error, dof, x);
        }
        for p in [1e-6, 0.01, 0.3, 0.5, 0.9, 0.95, 0.99] {
            let error = relative_error(reference.cdf(quantile(p, dof).unwrap()), p);
            assert!(error <= TOLERANCE, "dof {dof}, p {p}: {error:e}");
            worst_quantile.see(error, dof, p);
        }
    }
    worst_cdf.report();
    worst_quantile.report();
}

/// The quantile inverts the CDF: $F_k(x_p) = p$ and $1 - F_k(x_p) = 1 - p$, each in its
/// own tail to 1e-13 relative, over 1..=40 degrees of freedom and 61 probabilities from
/// $5 \cdot 10^{-13}$ to $1 - 5 \cdot 10^{-13}$; and the quantile increases strictly with $p$.
#[test]
fn quantile_inverts_the_cdf_and_increases() {
    let mut worst = Worst::new("F(quantile(p)) vs p, each tail (relative)");
    // 5·10⁻¹³ … 0.5 on a log scale, then the mirror image 1 − 0.2 … 1 − 5·10⁻¹³.
    let probabilities: [f64; 61] = core::array::from_fn(|i| {
        let t = 0.5 * num_traits::Float::powf(10.0, -12.0 + 12.0 * i.min(60 - i) as f64 / 30.0);
        if i <= 30 { t } else { 1.0 - t }
    });
    for dof in 1..=40 {
        let mut previous = 0.0;
        for &p in &probabilities {
            let x = quantile(p, dof).unwrap();
            let error = if p < 0.5 {
                relative_error(cdf(x, dof).unwrap(), p)
            } else {
                relative_error(survival(x, dof).unwrap(), 1.0 - p)
            };
            assert!(error <= 1e-13, "dof {dof}, p {p}: {error:e}");
            worst.see(error, dof, p);
            assert!(x > previous, "dof {dof}, p {p}: {x} after {previous}");
            previous = x;
        }
    }
    worst.report();
}

/// Extreme arguments stay finite, positive and ordered: probabilities down to the smallest
/// subnormal and up to $1 - 2^{-53}$, from 1 to [`MAX_DOF`] degrees of freedom; a quantile
/// below the smallest positive f64 is 0.
#[test]
fn extreme_arguments() {
    let probabilities = [
        f64::from_bits(1),
        f64::MIN_POSITIVE,
        1e-300,
        1e-100,
        1e-20,
        0.5,
        1.0 - 1e-15,
        1.0 - f64::EPSILON / 2.0,
    ];
    for dof in [1, 2, 3, 7, 64, 1000, MAX_DOF] {
        let mut previous = -1.0;
        for &p in &probabilities {
            let x = quantile(p, dof).unwrap();
            assert!(x.is_finite() && x >= 0.0, "dof {dof}, p {p:e}: {x}");
            assert!(x >= previous, "dof {dof}, p {p:e}: {x} after {previous}");
            previous = x;
        }
    }
    // dof = 1: x ≈ (π/2) p², below the subnormals for p below about 1e-162.
    assert_eq!(quantile(1e-200, 1).unwrap(), 0.0);
    assert!(quantile(1e-150, 1).unwrap() > 0.0);
    // dof = 2 is the exponential: x = −2 ln(1 − p), relative 1e-15 even at p = 1e-300.
    for p in [1e-300, 1e-20, 0.3] {
        let exact = -2.0 * num_traits::Float::ln_1p(-p);
        assert!(
            relative_error(quantile(p, 2).unwrap(), exact) < 1e-15,
            "p {p}"
        );
    }
}

/// The edges: $F_k(0) = 0$, $F_k(\infty) = 1$ and the survival function's mirror images.
#[test]
fn cdf_edges() {
    for dof in [1, 2, 50] {
        assert_eq!(cdf(0.0, dof), Ok(0.0));
        assert_eq!(cdf(-3.0, dof), Ok(0.0));
        assert_eq!(cdf(f64::INFINITY, dof), Ok(1.0));
        assert_eq!(survival(0.0, dof), Ok(1.0));
        assert_eq!(survival(f64::NEG_INFINITY, dof), Ok(1.0));
        assert_eq!(survival(f64::INFINITY, dof), Ok(0.0));
        assert_eq!(survival(1e308, dof), Ok(0.0));
        assert!(cdf(f64::MIN_POSITIVE, dof).unwrap() >= 0.0);
    }
}

/// Parameters out of range are refused with [`Error::InvalidParameter`] naming them.
#[test]
fn refuses_invalid_parameters() {
    for p in [0.0, 1.0, -0.5, 1.5, f64::NAN, f64::INFINITY, -0.0] {
        match quantile(p, 3) {
            Err(Error::InvalidParameter { name, value, .. }) => {
                assert_eq!(name, "probability");
                assert!(value.to_bits() == p.to_bits());
            }
            other => panic!("p {p}: {other:?}"),
        }
    }
    for dof in [0, MAX_DOF + 1, usize::MAX] {
        for result in [quantile(0.5, dof), cdf(1.0, dof), survival(1.0, dof)] {
            assert!(matches!(
                result,
                Err(Error::InvalidParameter {
                    name: "degrees of freedom",
                    ..
                })
            ));
        }
    }
    assert!(matches!(
        cdf(f64::NAN, 2),
        Err(Error::InvalidParameter { name: "x", .. })
    ));
    assert!(matches!(
        survival(f64::NAN, 2),
        Err(Error::InvalidParameter { name: "x", .. })
    ));
}
