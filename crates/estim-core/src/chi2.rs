//! The χ² distribution without `std` and without allocation: its CDF, its complement and
//! its quantile, for the thresholds of a [`ChiSquareGate`](crate::ChiSquareGate).
//!
//! The CDF of $\chi^2_k$ is the regularized lower incomplete gamma function at half the
//! arguments,
//! $$F_k(x) = P\left(\tfrac k2, \tfrac x2\right),\qquad
//!   P(a, y) = \frac{1}{\Gamma(a)} \int_0^y t^{a-1} e^{-t}\\,dt,\qquad Q(a, y) = 1 - P(a, y)$$
//! (Abramowitz & Stegun 26.4.19), computed as Numerical Recipes (3rd ed., §6.2) does: the
//! series
//! $$P(a, y) = D(a, y) \sum_{n \ge 0} \frac{y^n}{a (a+1) \cdots (a+n)},\qquad
//!   D(a, y) = \frac{y^a e^{-y}}{\Gamma(a)},$$
//! for $y < a + 1$, and otherwise Legendre's continued fraction for $Q$,
//! $$Q(a, y) = D(a, y) \cfrac{1}{y + 1 - a - \cfrac{1 \cdot (1 - a)}{y + 3 - a -
//!   \cfrac{2 (2 - a)}{y + 5 - a - \cdots}}},$$
//! evaluated by the modified Lentz method; each tail is computed directly (never as
//! $1 - $ a number near 1).
//!
//! The prefactor $D$ is where digits go if it is taken as $\exp(a \ln y - y - \ln\Gamma(a))$:
//! the rounding error of the exponent, $\varepsilon$ times the size of its terms, becomes the
//! relative error of $D$. Below $a = 15$ it is computed as written instead, $y^a$ and
//! $e^{-y}$ each to an ulp and, for the $a = k/2$ of a χ², $\Gamma(a)$ as a product of exact
//! factors, $(a - 1)!$ or $\sqrt\pi \cdot \tfrac12 \cdot \tfrac32 \cdots (a - 1)$; from
//! $a = 15$ up as
//! $$D = \exp\Bigl(-a\\,\phi(d) + \tfrac12 \ln\tfrac{a}{2\pi} - c(a)\Bigr),\qquad
//!   d = \frac{y - a}{a},\quad \phi(d) = d - \ln(1 + d),$$
//! with $\phi$ summed as a series where $|d| < \tfrac12$ and $c(a)$ the correction of
//! Stirling's series, seven terms (truncation error below $10^{-19}$): the large terms
//! $a \ln y$, $y$ and $\ln\Gamma(a)$ cancel in exact arithmetic instead of in rounding.
//! $\ln\Gamma$ elsewhere (other $a$, the starting point below) is Stirling's series,
//! shifted up by $\Gamma(a + 1) = a\Gamma(a)$ below 15.
//!
//! The quantile $x_p$ with $F_k(x_p) = p$ starts from the Wilson–Hilferty approximation
//! $x \approx k\bigl(1 - \tfrac{2}{9k} + z_p\sqrt{2/(9k)}\bigr)^3$ (and, in the lower tail,
//! from the root of the bound $P(a, y) \le y^a / \Gamma(a + 1)$, which lies below the
//! quantile), then takes Newton steps on $\ln(P/p)$ for $p < \tfrac12$ or on
//! $\ln\bigl((1 - p)/Q\bigr)$ otherwise (the tail that is small, so the upper quantiles keep
//! their digits: $1 - p$ is exact in f64 for $p \ge \tfrac12$), inside a bracket that every
//! evaluation narrows; a step that would leave the bracket is replaced by bisection. It
//! stops when a Newton step is below $10^{-11}$ of the iterate: the next error, quadratic in
//! that step, is below rounding.
//!
//! Everything is computed in `f64`, whatever the filter's scalar: a threshold is computed
//! once per gate, not per update, and `f64` is what makes its digits right for `f32` filters
//! too (a NIS in `f32` converts to `f64` exactly, so the comparison is exact). Measured
//! against mpmath at 60 digits (the tests): the quantiles for 1 to 30, 100, 1000, $10^5$ and
//! $10^7$ degrees of freedom at probabilities from $10^{-6}$ to $1 - 10^{-9}$ within
//! $1.3 \cdot 10^{-15}$ relative ($5.5\\,\varepsilon$, at one degree of freedom and
//! $p = \tfrac12$, where the quantile's condition number 2.3 amplifies the few-ε error of
//! $P$), in at most 5 evaluations of $P$ or $Q$; the CDF and its complement within
//! $5 \cdot 10^{-14}$ relative down to values of $10^{-130}$.

use crate::Error;

/// The largest number of degrees of freedom accepted (and tested): the series and the
/// continued fraction need $O(\sqrt{k})$ terms near the median; a quantile at this bound
/// takes about 50 µs.
pub const MAX_DOF: usize = 10_000_000;

const EPS: f64 = f64::EPSILON;
/// $\ln\sqrt{2\pi}$.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_7;
/// $\sqrt\pi = \Gamma(\tfrac12)$.
const SQRT_PI: f64 = 1.772_453_850_905_515_9;
/// From here up, $\ln\Gamma$ and the prefactor use Stirling's series directly.
const STIRLING_MIN: f64 = 15.0;
/// A Newton step below this fraction of the iterate ends the quantile's iteration.
const CONVERGED: f64 = 1e-11;
/// Newton or bisection steps of a quantile (about 5 are taken from the starting point).
const MAX_STEPS: usize = 200;

/// The CDF of χ² with `dof` degrees of freedom, $F_k(x) = P(k/2, x/2)$: 0 for $x \le 0$,
/// 1 for $x = +\infty$.
///
/// # Errors
/// [`Error::InvalidParameter`] if `x` is NaN, or `dof` is 0 or above [`MAX_DOF`].
pub fn cdf(x: f64, dof: usize) -> Result<f64, Error> {
    let a = half_dof(dof)?;
    Ok(match argument(x)? {
        Some(y) => incomplete_gamma(a, y).p,
        None if x > 0.0 => 1.0,
        None => 0.0,
    })
}

/// The complement of the CDF, $1 - F_k(x) = Q(k/2, x/2)$, computed directly (the p-value
/// of a NIS $x$, accurate where it is far below 1): 1 for $x \le 0$, 0 for $x = +\infty$.
///
/// # Errors
/// As [`cdf`].
pub fn survival(x: f64, dof: usize) -> Result<f64, Error> {
    let a = half_dof(dof)?;
    Ok(match argument(x)? {
        Some(y) => incomplete_gamma(a, y).q,
        None if x > 0.0 => 0.0,
        None => 1.0,
    })
}

/// The quantile $x_p$ of χ² with `dof` degrees of freedom: the $x$ with $F_k(x) = p$,
/// to full `f64` precision (see the [module](self) for the method and the errors measured).
/// A quantile below the smallest positive `f64` is 0 (`dof` = 1, where $x_p \approx \tfrac\pi2
/// p^2$, and `probability` below about $10^{-162}$); one among the subnormals has fewer
/// digits.
///
/// ```
/// use estim_core::chi2;
/// let x = chi2::quantile(0.99, 3)?;
/// assert!((x - 11.344_866_730_144_373).abs() < 1e-13);
/// assert!((chi2::cdf(x, 3)? - 0.99).abs() < 1e-15);
/// # Ok::<(), estim_core::Error>(())
/// ```
///
/// # Errors
/// [`Error::InvalidParameter`] if `probability` is not in $(0, 1)$, or `dof` is 0 or above
/// [`MAX_DOF`].
pub fn quantile(probability: f64, dof: usize) -> Result<f64, Error> {
    let a = half_dof(dof)?;
    if !(probability > 0.0 && probability < 1.0) {
        return Err(Error::InvalidParameter {
            name: "probability",
            value: probability,
            requirement: "in (0, 1)",
        });
    }
    let lower = probability < 0.5;
    // Exact for probability ≥ 1/2 (Sterbenz).
    let target = if lower {
        probability
    } else {
        1.0 - probability
    };
    Ok(2.0 * gamma_quantile(a, target, lower).0)
}

/// $a = k/2$, or the error for a `dof` out of range.
fn half_dof(dof: usize) -> Result<f64, Error> {
    if dof == 0 || dof > MAX_DOF {
        return Err(Error::InvalidParameter {
            name: "degrees of freedom",
            value: dof as f64,
            requirement: "an integer from 1 to 10 000 000",
        });
    }
    Ok(dof as f64 / 2.0)
}

/// $y = x/2$ for a finite positive `x`; `None` for $x \le 0$ or $+\infty$.
fn argument(x: f64) -> Result<Option<f64>, Error> {
    if x.is_nan() {
        return Err(Error::InvalidParameter {
            name: "x",
            value: x,
            requirement: "not NaN",
        });
    }
    Ok((x > 0.0 && x < f64::INFINITY).then_some(0.5 * x))
}

/// $P(a, y)$ and $Q(a, y)$, each with its ratio to the density
/// $p_a(y) = y^{a-1} e^{-y} / \Gamma(a)$ (what a Newton step on $\ln P$ or $\ln Q$ needs).
#[derive(Debug, Clone, Copy)]
struct Incomplete {
    p: f64,
    q: f64,
    p_over_density: f64,
    q_over_density: f64,
}

/// $P(a, y)$ and $Q(a, y)$ for $a > 0$ and a finite $y > 0$: the series below $a + 1$, the
/// continued fraction above (the module's equations).
fn incomplete_gamma(a: f64, y: f64) -> Incomplete {
    let d = prefactor(a, y);
    // Both need O(√a) terms near y ≈ a, fewer elsewhere.
    let max_terms = 100 + 20 * (sqrt(a) as usize);
    if y < a + 1.0 {
        // sum = Σ yⁿ / (a (a+1) ⋯ (a+n)): P = D · sum, and P / p_a(y) = y · sum.
        let mut ap = a;
        let mut term = 1.0 / a;
        let mut sum = term;
        for _ in 0..max_terms {
            ap += 1.0;
            term *= y / ap;
            sum += term;
            if term <= sum * EPS {
                break;
            }
        }
        let p = d * sum;
        let q = 1.0 - p;
        let p_over_density = y * sum;
        Incomplete {
            p,
            q,
            p_over_density,
            q_over_density: q / p * p_over_density,
        }
    } else {
        // Modified Lentz: h is the continued fraction, Q = D · h, Q / p_a(y) = y · h.
        const TINY: f64 = 1e-300;
        let mut b = y + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut dd = 1.0 / b;
        let mut h = dd;
        for i in 1..=max_terms {
            let i = i as f64;
            let an = -i * (i - a);
            b += 2.0;
            dd = an * dd + b;
            if dd.abs() < TINY {
                dd = TINY;
            }
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            dd = 1.0 / dd;
            let delta = dd * c;
            h *= delta;
            if (delta - 1.0).abs() <= EPS {
                break;
            }
        }
        let q = d * h;
        let p = 1.0 - q;
        let q_over_density = y * h;
        Incomplete {
            p,
            q,
            p_over_density: p / q * q_over_density,
            q_over_density,
        }
    }
}

/// $D(a, y) = y^a e^{-y} / \Gamma(a)$. For $a \ge 15$ in the cancellation-free form
/// $\exp\bigl(-a\\,\phi(d) + \tfrac12\ln\tfrac{a}{2\pi} - c(a)\bigr)$, $d = (y - a)/a$;
/// below, as written, with $y^a$ and $e^{-y}$ each correct to an ulp and $\Gamma(a)$ a
/// product of exact factors ([`gamma_of_half_integer`]): the relative error is a few
/// $\varepsilon$, not $\varepsilon$ times the size of $a \ln y$ or $y$ as it would be in
/// $\exp(a \ln y - y - \ln\Gamma(a))$ (used only where $e^{-y}$ would underflow).
fn prefactor(a: f64, y: f64) -> f64 {
    if a >= STIRLING_MIN {
        exp(-a * phi(a, y) + 0.5 * ln(a / core::f64::consts::TAU) - stirling_correction(a))
    } else if y <= 700.0 {
        let gamma = match gamma_of_half_integer(a) {
            Some(g) => g,
            None => exp(ln_gamma(a)),
        };
        powf(y, a) * exp(-y) / gamma
    } else {
        exp(a * ln(y) - y - ln_gamma(a))
    }
}

/// $\phi(d) = d - \ln(1 + d) \ge 0$ for $d = (y - a)/a$: the series
/// $\sum_{k \ge 2} (-d)^k / k$ for $|d| < \tfrac12$ (where the difference would cancel; $y - a$
/// is exact there), otherwise $d - \ln(y/a)$ (not $\ln(1 + d)$, which would lose the digits
/// of a $y \ll a$ in $1 + d$).
fn phi(a: f64, y: f64) -> f64 {
    let d = (y - a) / a;
    if d.abs() >= 0.5 {
        return d - ln(y / a);
    }
    let mut power = d * d;
    let mut sum = 0.0;
    // |d| < 1/2: the terms fall by half at least, below EPS · sum within 56 terms.
    for k in 2..64 {
        let term = power / k as f64;
        sum += term;
        if term.abs() <= EPS * sum {
            break;
        }
        power *= -d;
    }
    sum
}

/// $\ln\Gamma(x)$ for $x > 0$: the logarithm of [`gamma_of_half_integer`] where that
/// applies (exact at the zeros $x = 1, 2$); Stirling's series for $x \ge 15$,
/// $\ln\Gamma(x) = (x - \tfrac12)\ln x - x + \ln\sqrt{2\pi} + c(x)$; otherwise
/// $\ln\Gamma(x + n) - \ln\bigl(x (x+1) \cdots (x+n-1)\bigr)$.
fn ln_gamma(x: f64) -> f64 {
    if let Some(g) = gamma_of_half_integer(x) {
        return ln(g);
    }
    let mut shift = 1.0;
    let mut y = x;
    while y < STIRLING_MIN {
        shift *= y;
        y += 1.0;
    }
    (y - 0.5) * ln(y) - y + LN_SQRT_2PI + stirling_correction(y) - ln(shift)
}

/// $\Gamma(a)$ for $a = k/2 < 15$, $k$ a positive integer (every $a$ of a χ² below 30
/// degrees of freedom): $(a - 1)!$, exact, or
/// $\sqrt\pi \cdot \tfrac12 \cdot \tfrac32 \cdots (a - 1)$, at most 15 roundings;
/// `None` for other $a$.
fn gamma_of_half_integer(a: f64) -> Option<f64> {
    let twice = 2.0 * a;
    if !(1.0..2.0 * STIRLING_MIN).contains(&twice) || twice != (twice as u32) as f64 {
        return None;
    }
    let (mut gamma, mut factor) = if (twice as u32).is_multiple_of(2) {
        (1.0, 1.0)
    } else {
        (SQRT_PI, 0.5)
    };
    while factor < a {
        gamma *= factor;
        factor += 1.0;
    }
    Some(gamma)
}

/// Stirling's correction $c(x) = \ln\Gamma(x) - (x - \tfrac12)\ln x + x - \ln\sqrt{2\pi}
/// = \sum_{j=1}^{7} \frac{B_{2j}}{2j(2j-1)\\,x^{2j-1}}$, for $x \ge 15$ (the first term
/// left out is below $10^{-19}$ there).
fn stirling_correction(x: f64) -> f64 {
    const C: [f64; 7] = [
        1.0 / 12.0,
        -1.0 / 360.0,
        1.0 / 1260.0,
        -1.0 / 1680.0,
        1.0 / 1188.0,
        -691.0 / 360_360.0,
        1.0 / 156.0,
    ];
    let z = 1.0 / (x * x);
    let mut s = 0.0;
    for c in C.iter().rev() {
        s = s * z + c;
    }
    s / x
}

/// The $y$ with $P(a, y) = $ `target` (`lower`) or $Q(a, y) = $ `target`, `target` in
/// $(0, \tfrac12]$: safeguarded Newton steps on $r(y) = \ln(P/p)$ or $\ln(q/Q)$, both
/// increasing in $y$, with $r^{\prime} = p_a(y)/P$ or $p_a(y)/Q$. Returns $y$ and the number
/// of evaluations of $P$ and $Q$.
fn gamma_quantile(a: f64, target: f64, lower: bool) -> (f64, usize) {
    let mut y = start(a, target, lower);
    if y <= 0.0 || y.is_nan() {
        // Below the smallest positive f64 (a = 1/2, target below about 1e-162).
        return (0.0, 0);
    }
    let (mut lo, mut hi) = (0.0_f64, f64::INFINITY);
    for step in 1..=MAX_STEPS {
        let g = incomplete_gamma(a, y);
        let (r, f_over_density) = if lower {
            (ln(g.p / target), g.p_over_density)
        } else {
            (ln(target / g.q), g.q_over_density)
        };
        if r == 0.0 {
            return (y, step);
        }
        if r < 0.0 {
            lo = y;
        } else {
            hi = y;
        }
        let newton = y - r * f_over_density;
        // Converged first: a last step that rounds to y itself lies on the bracket's edge.
        if (newton - y).abs() <= CONVERGED * y {
            return (newton, step);
        }
        if newton > lo && newton < hi {
            y = newton;
        } else if hi == f64::INFINITY {
            y *= 4.0;
        } else if lo == 0.0 {
            y = hi / 8.0;
        } else if hi > 4.0 * lo {
            y = sqrt(lo) * sqrt(hi);
        } else {
            y = lo + 0.5 * (hi - lo);
        }
        if hi < f64::INFINITY && hi - lo <= 2.0 * EPS * hi {
            return (y, step);
        }
    }
    (y, MAX_STEPS)
}

/// The starting point of [`gamma_quantile`]: Wilson–Hilferty, and in the lower tail the
/// larger of it and the root of $y^a / \Gamma(a+1) = p$ (a lower bound of the quantile,
/// exact as $p \to 0$).
fn start(a: f64, target: f64, lower: bool) -> f64 {
    let z = normal_tail_quantile(target);
    let z = if lower { -z } else { z };
    let c = 1.0 / (9.0 * a); // 2 / (9k)
    let base = 1.0 - c + z * sqrt(c);
    let wilson_hilferty = if base > 0.0 {
        a * base * base * base
    } else {
        0.0
    };
    if lower {
        let power = exp((ln(target) + ln_gamma(a + 1.0)) / a);
        wilson_hilferty.max(power)
    } else {
        wilson_hilferty
    }
}

/// $u \ge 0$ with $1 - \Phi(u) = t$ for $t \in (0, \tfrac12]$, to $4.5 \cdot 10^{-4}$
/// (Abramowitz & Stegun 26.2.23): a starting point only.
fn normal_tail_quantile(t: f64) -> f64 {
    let s = sqrt(-2.0 * ln(t));
    s - (2.515_517 + s * (0.802_853 + s * 0.010_328))
        / (1.0 + s * (1.432_788 + s * (0.189_269 + s * 0.001_308)))
}

// The elementary functions through num-traits: the platform's with `std`, libm without.
#[inline]
fn ln(x: f64) -> f64 {
    num_traits::Float::ln(x)
}
#[inline]
fn exp(x: f64) -> f64 {
    num_traits::Float::exp(x)
}
#[inline]
fn powf(x: f64, y: f64) -> f64 {
    num_traits::Float::powf(x, y)
}
#[inline]
fn sqrt(x: f64) -> f64 {
    num_traits::Float::sqrt(x)
}

#[cfg(test)]
mod tests;
