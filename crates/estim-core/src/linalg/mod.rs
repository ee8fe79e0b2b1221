//! Small dense linear algebra on fixed-size matrices, shared by every filter.
//!
//! One implementation of each mechanism, used everywhere: the square-root-free Cholesky
//! factorization [`Ldlt`] (positive-definiteness checks, gain solves, NIS and NEES), the
//! finiteness and symmetry checks, exact symmetrization, and the rank-one update and
//! downdate of a Cholesky factor ([`cholesky_update`], [`cholesky_downdate`]). Nothing here
//! allocates, and no function panics: every index is bounded by the const dimensions.

use crate::{Error, Quantity, Real};
use nalgebra::SMatrix;

mod factor;
mod kernel;
mod ldlt;
mod rank_one;

pub(crate) use factor::{PsdFactor, Udu, ldl, psd_factor, solve_unit_upper, udu};
pub(crate) use kernel::{Terms, product_columns, product_columns_checked, product_terms_checked};
pub use ldlt::Ldlt;
pub use rank_one::{cholesky_downdate, cholesky_update};

/// Returns the first non-finite entry of `a` as `(row, col)`, or `None` if all are finite.
#[inline]
pub fn first_non_finite<T: Real, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
) -> Option<(usize, usize)> {
    for c in 0..C {
        for r in 0..R {
            if !a[(r, c)].is_finite() {
                return Some((r, c));
            }
        }
    }
    None
}

/// `Ok` if every entry of `a` is finite, else [`Error::NonFinite`] naming `quantity` and
/// the first non-finite entry.
///
/// The test is one sum of the entries and one branch; only a sum that is not finite (an
/// entry that is not, or an overflow of finite ones) has the entries looked at one by one,
/// off the hot path.
#[inline]
pub fn ensure_finite<T: Real, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
    quantity: Quantity,
) -> Result<(), Error> {
    if R * C == 1 {
        // One entry: its classification (a test of its exponent bits) measured faster
        // than the subtraction and comparison of `is_finite` (f64 (3, 1) update).
        return match first_non_finite(a) {
            None => Ok(()),
            Some((row, col)) => Err(Error::NonFinite { quantity, row, col }),
        };
    }
    if is_finite(entry_sum(a)) {
        Ok(())
    } else {
        non_finite_entry(a, quantity)
    }
}

/// The exact check behind [`ensure_finite`]'s sum.
#[cold]
#[inline(never)]
fn non_finite_entry<T: Real, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
    quantity: Quantity,
) -> Result<(), Error> {
    match first_non_finite(a) {
        None => Ok(()),
        Some((row, col)) => Err(Error::NonFinite { quantity, row, col }),
    }
}

/// `Ok` if every entry of a computed result is finite, else [`Error::NonFiniteResult`].
#[inline]
pub fn ensure_finite_result<T: Real, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
    quantity: Quantity,
) -> Result<(), Error> {
    // The guard first (one sum, no branch per entry); the entries one by one only when it
    // is not finite, which an overflowing sum of finite entries can also make it.
    if is_finite(entry_sum(a)) || first_non_finite(a).is_none() {
        Ok(())
    } else {
        Err(Error::NonFiniteResult { quantity })
    }
}

/// $\sum_{ij} a_{ij}$ in eight lanes added pairwise: the guard of
/// [`product_columns_checked`] for a vector or matrix (finite when every entry is finite
/// and the sum does not overflow, never finite otherwise: NaN and ±∞ propagate through
/// additions). One sum replaces `R·C` branches, and the guards of several results can be
/// tested with one branch; the eight independent partial sums keep the loop free of a
/// serial chain of additions, so it vectorizes.
#[inline(always)]
pub(crate) fn entry_sum<T: Real, const R: usize, const C: usize>(a: &SMatrix<T, R, C>) -> T {
    const LANES: usize = 8;
    let (chunks, rest) = a.as_slice().as_chunks::<LANES>();
    // Lanes start from −0, the identity of addition (x + (−0) = x for every x, −0 and NaN
    // included), which the compiler folds away; from +0 each lane would cost an addition.
    let mut acc = [-T::zero(); LANES];
    for chunk in chunks {
        for (sum, v) in acc.iter_mut().zip(chunk) {
            *sum += *v;
        }
    }
    for (sum, v) in acc.iter_mut().zip(rest) {
        *sum += *v;
    }
    tree_sum8(&acc)
}

/// `true` when `v` is finite: $v - v = 0$ exactly then (NaN and ±∞ give NaN). One
/// subtraction and one comparison.
#[inline(always)]
#[allow(clippy::eq_op)] // v − v is the point: it is NaN exactly for NaN and ±∞
pub(crate) fn is_finite<T: Real>(v: T) -> bool {
    v - v == T::zero()
}

/// $\sum_i a_i$ of eight terms added pairwise (a balanced tree): three dependent
/// additions instead of eight, so that a check summed last adds little latency to the
/// filter step it guards.
#[inline(always)]
pub(crate) fn tree_sum8<T: Real>(a: &[T; 8]) -> T {
    ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
}

/// The exact symmetric part $\tfrac12 (A + A^\mathsf{T})$.
///
/// Floating-point addition is commutative, so the result is symmetric bit for bit.
#[inline]
pub fn symmetrize<T: Real, const N: usize>(a: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    let mut s = *a;
    symmetrize_in_place(&mut s);
    s
}

/// [`symmetrize`] in place: each pair $(a_{rc}, a_{cr})$ is read before it is written, so
/// the numbers are the same.
#[inline]
pub(crate) fn symmetrize_in_place<T: Real, const N: usize>(a: &mut SMatrix<T, N, N>) {
    let half = T::lit(0.5);
    for c in 0..N {
        for r in (c + 1)..N {
            let v = (a[(r, c)] + a[(c, r)]) * half;
            a[(r, c)] = v;
            a[(c, r)] = v;
        }
    }
}

/// Copies the lower triangle of `a` onto its upper one, making `a` exactly symmetric.
#[inline]
pub(crate) fn mirror_lower<T: Real, const N: usize>(a: &mut SMatrix<T, N, N>) {
    // Column by column of the destination (contiguous in memory), so that the copies can
    // be stored in pairs and a later load of a column finds whole stores to forward from.
    for j in 1..N {
        for i in 0..j {
            a[(i, j)] = a[(j, i)];
        }
    }
}

/// Copies the upper triangle of `a` onto its lower one ([`mirror_lower`] the other way).
#[inline]
pub(crate) fn mirror_upper<T: Real, const N: usize>(a: &mut SMatrix<T, N, N>) {
    for j in 0..N {
        for i in (j + 1)..N {
            a[(i, j)] = a[(j, i)];
        }
    }
}

/// Checks symmetry to a relative tolerance:
/// $|A_{ij} - A_{ji}| \le \mathrm{tol}\\\\,\sqrt{|A_{ii}|\\\\,|A_{jj}|}$ for all $i \ne j$.
///
/// The scale $\sqrt{|A_{ii} A_{jj}|}$ bounds $|A_{ij}|$ for a positive semi-definite matrix
/// (Cauchy–Schwarz), so the test is independent of the units of each state.
pub fn ensure_symmetric<T: Real, const N: usize>(
    a: &SMatrix<T, N, N>,
    tol: T,
    quantity: Quantity,
) -> Result<(), Error> {
    for c in 0..N {
        for r in (c + 1)..N {
            let d = (a[(r, c)] - a[(c, r)]).abs();
            let scale = (a[(r, r)].abs() * a[(c, c)].abs()).sqrt();
            // Anything but `d <= tol·scale` fails, NaN included.
            let within = matches!(
                d.partial_cmp(&(tol * scale)),
                Some(core::cmp::Ordering::Less | core::cmp::Ordering::Equal)
            );
            if !within {
                return Err(Error::NotSymmetric {
                    quantity,
                    row: r,
                    col: c,
                    difference: d.to_f64(),
                });
            }
        }
    }
    Ok(())
}

/// Checks a covariance that a model hands to a step — $Q_d$ or $R$ — where that is cheap
/// (the guide's [covariance forms][]): finite, a non-negative diagonal, and symmetric within
/// $|A_{ij} - A_{ji}| \le \sqrt\varepsilon\\,\sqrt{A_{ii} A_{jj}}$ (as
/// [`ensure_symmetric`]). $O(n^2)$ comparisons; a square root only for a pair that is not
/// exactly symmetric. Definiteness is left to the step, which factors or checks its result.
///
/// # Errors
/// [`Error::NonFinite`], [`Error::NegativeDiagonal`] or [`Error::NotSymmetric`] for
/// `quantity`.
///
/// [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
#[inline]
pub fn ensure_noise_covariance<T: Real, const N: usize>(
    a: &SMatrix<T, N, N>,
    quantity: Quantity,
) -> Result<(), Error> {
    ensure_finite(a, quantity)?;
    let mut diagonal_ok = true;
    let mut symmetric = true;
    for j in 0..N {
        diagonal_ok &= a[(j, j)] >= T::zero();
        for i in (j + 1)..N {
            symmetric &= a[(i, j)] == a[(j, i)];
        }
    }
    if diagonal_ok && symmetric {
        return Ok(());
    }
    noise_covariance_refusal(a, quantity)
}

/// The slow half of [`ensure_noise_covariance`]: which check fails, if any (a pair that is
/// not exactly symmetric may still be within the tolerance).
#[cold]
#[inline(never)]
fn noise_covariance_refusal<T: Real, const N: usize>(
    a: &SMatrix<T, N, N>,
    quantity: Quantity,
) -> Result<(), Error> {
    for j in 0..N {
        let v = a[(j, j)];
        if v < T::zero() {
            return Err(Error::NegativeDiagonal {
                quantity,
                index: j,
                value: v.to_f64(),
            });
        }
    }
    ensure_symmetric(a, T::default_epsilon().sqrt(), quantity)
}

/// Validates a covariance matrix: finite, symmetric within `tol` (see [`ensure_symmetric`])
/// and positive definite ([`Ldlt`]); returns its exact symmetric part.
pub fn validate_covariance<T: Real, const N: usize>(
    a: &SMatrix<T, N, N>,
    tol: T,
    quantity: Quantity,
) -> Result<SMatrix<T, N, N>, Error> {
    ensure_finite(a, quantity)?;
    ensure_symmetric(a, tol, quantity)?;
    let s = symmetrize(a);
    Ldlt::new(&s, quantity)?;
    Ok(s)
}

/// Validates a positive *semi*-definite noise covariance (a $Q$ may be singular): finite,
/// symmetric within `tol`, non-negative diagonal, and $A + \delta I$ positive definite for
/// $\delta = \sqrt{\varepsilon}\\\\,\max_i A_{ii}$ (the zero matrix is accepted). Returns the exact
/// symmetric part.
pub fn validate_psd<T: Real, const N: usize>(
    a: &SMatrix<T, N, N>,
    tol: T,
    quantity: Quantity,
) -> Result<SMatrix<T, N, N>, Error> {
    ensure_finite(a, quantity)?;
    ensure_symmetric(a, tol, quantity)?;
    let s = symmetrize(a);
    let mut max_diag = T::zero();
    for i in 0..N {
        let d = s[(i, i)];
        if d < T::zero() {
            return Err(Error::NegativeDiagonal {
                quantity,
                index: i,
                value: d.to_f64(),
            });
        }
        if d > max_diag {
            max_diag = d;
        }
    }
    if max_diag == T::zero() {
        // A PSD matrix with a zero diagonal is zero.
        return match s.iter().position(|v| *v != T::zero()) {
            None => Ok(s),
            Some(k) => Err(Error::NotPositiveDefinite {
                quantity,
                pivot: k % N,
                value: 0.0,
            }),
        };
    }
    let delta = T::default_epsilon().sqrt() * max_diag;
    let mut shifted = s;
    for i in 0..N {
        shifted[(i, i)] += delta;
    }
    Ldlt::new(&shifted, quantity)?;
    Ok(s)
}

/// The states an $H$ selects, when every row of $H$ is a row of the identity
/// ($z_j = x_{s_j}$: a position fix, the measured coordinates of a tracker); `None` for any
/// other $H$. The filters recognize the structure this way, with nothing declared: an
/// update then gathers $P H^\mathsf{T}$ and $H P H^\mathsf{T}$ from $P$ instead of
/// multiplying, with the same result to the bit. At most $mn$ comparisons, and a dense
/// $H$ is usually told apart at its first entry.
#[inline]
pub(crate) fn selected_states<T: Real, const M: usize, const N: usize>(
    h: &SMatrix<T, M, N>,
) -> Option<[usize; M]> {
    let mut states = [0usize; M];
    for (j, state) in states.iter_mut().enumerate() {
        let mut found = None;
        for k in 0..N {
            let v = h[(j, k)];
            if v == T::one() && found.is_none() {
                found = Some(k);
            } else if v != T::zero() {
                return None;
            }
        }
        *state = found?;
    }
    Some(states)
}

/// The error an update reports when its $S$ or $P^+$ fails (the guide's [covariance forms][]: an
/// error names the right quantity): if the measurement noise `r` is itself not positive definite
/// (indefinite, or singular: $R = 0$ on a repeated fix), the failure is $R$'s and is reported as
/// [`Quantity::MeasurementNoise`]; otherwise `error` as it is. Off the hot path: called only
/// on a failure.
///
/// [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
#[cold]
#[inline(never)]
pub(crate) fn blame_measurement_noise<T: Real, const M: usize>(
    error: Error,
    r: &SMatrix<T, M, M>,
) -> Error {
    let about_the_step = match error {
        Error::NotPositiveDefinite { quantity, .. } | Error::NonFiniteResult { quantity } => {
            matches!(
                quantity,
                Quantity::Covariance | Quantity::InnovationCovariance
            )
        }
        _ => false,
    };
    if !about_the_step {
        return error;
    }
    match factor::psd_factor(r, Quantity::MeasurementNoise) {
        Err(indefinite) => indefinite,
        Ok(_) => match Ldlt::new(r, Quantity::MeasurementNoise) {
            Err(singular) => singular,
            Ok(_) => error,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn symmetrize_is_exact() {
        let a = Matrix3::<f64>::new(1.0, 0.1, 0.3, 0.2, 2.0, 0.7, 0.30000000000000004, 0.5, 3.0);
        let s = symmetrize(&a);
        assert_eq!(s, s.transpose());
    }

    #[test]
    fn finiteness_checks_find_the_entry() {
        let mut a = Matrix3::<f64>::identity();
        assert!(ensure_finite_result(&a, Quantity::State).is_ok());
        a[(2, 1)] = f64::INFINITY;
        assert_eq!(first_non_finite(&a), Some((2, 1)));
        assert!(ensure_finite_result(&a, Quantity::State).is_err());
        a[(2, 1)] = f64::NAN;
        assert!(ensure_finite_result(&a, Quantity::State).is_err());
        // ensure_finite names the first non-finite entry; its guard sum overflowing on
        // finite entries is not a refusal; −∞ and +∞ that would cancel are both found.
        assert_eq!(
            ensure_finite(&a, Quantity::Measurement),
            Err(Error::NonFinite {
                quantity: Quantity::Measurement,
                row: 2,
                col: 1
            })
        );
        let huge = Matrix3::<f64>::from_element(f64::MAX);
        assert!(!is_finite(entry_sum(&huge)));
        assert!(ensure_finite(&huge, Quantity::Measurement).is_ok());
        let mut opposite = Matrix3::<f32>::zeros();
        opposite[(0, 1)] = f32::INFINITY;
        opposite[(1, 2)] = f32::NEG_INFINITY;
        assert!(ensure_finite(&opposite, Quantity::Measurement).is_err());
        let one = nalgebra::Vector1::new(f64::NAN);
        assert!(ensure_finite(&one, Quantity::Measurement).is_err());
        assert!(ensure_finite(&nalgebra::Vector1::new(f64::MAX), Quantity::State).is_ok());
    }

    #[test]
    fn psd_accepts_singular_refuses_negative() {
        let q = Matrix3::<f64>::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0);
        assert!(validate_psd(&q, 1e-8, Quantity::ProcessNoise).is_ok());
        let neg = Matrix3::<f64>::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0);
        assert!(matches!(
            validate_psd(&neg, 1e-8, Quantity::ProcessNoise),
            Err(Error::NegativeDiagonal { index: 0, .. })
        ));
        let indefinite = Matrix3::<f64>::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 2.0);
        assert!(validate_psd(&indefinite, 1e-8, Quantity::ProcessNoise).is_err());
    }

    #[test]
    fn mirrors_make_exactly_symmetric_matrices() {
        let a = Matrix3::<f64>::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0);
        let mut lower = a;
        mirror_lower(&mut lower);
        assert_eq!(
            lower,
            Matrix3::new(1.0, 4.0, 7.0, 4.0, 5.0, 8.0, 7.0, 8.0, 9.0)
        );
    }
}
