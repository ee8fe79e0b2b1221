//! States that are not vectors (SPEC.md §7.2): $x \boxplus \delta$ and $x \boxminus y$.

use crate::Real;
use core::fmt::Debug;
use nalgebra::{SVector, UnitQuaternion};

/// A state space of tangent dimension `N` (SPEC.md §7.2): the operations every filter,
/// smoother and consistency metric uses where it would add to or subtract from a state.
///
/// - $x \boxplus \delta$ ([`plus`](Self::plus)): the state reached from $x$ by the
///   `N`-vector correction $\delta$;
/// - $x \boxminus y$ ([`minus`](Self::minus)): the `N`-vector from $y$ to $x$, so that
///   $y \boxplus (x \boxminus y) = x$.
///
/// A covariance of such a state is an $N \times N$ matrix on the tangent space: for a unit
/// quaternion $N = 3$, although it is stored in four numbers. Vectors
/// ([`SVector`]) are the default state of every filter and model trait, with
/// $\boxplus = +$ and $\boxminus = -$, so a model on vectors never mentions this trait.
/// A model on another state declares it by naming its state type (the last generic
/// parameter of [`SystemModel`](crate::SystemModel),
/// [`MeasurementModel`](crate::MeasurementModel), …), which implements `Manifold`.
///
/// The laws a filter relies on, to rounding: $x \boxplus 0 = x$,
/// $y \boxplus (x \boxminus y) = x$, $(x \boxplus \delta) \boxminus x = \delta$ for
/// $\delta$ within the chart (for rotations, $\lVert\delta\rVert < \pi$).
///
/// ```
/// use estim_core::Manifold;
/// use nalgebra::{UnitQuaternion, Vector3};
///
/// let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
/// let delta = Vector3::new(0.01, 0.02, -0.03);
/// let moved = q.plus(&delta);
/// assert!((moved.minus(&q) - delta).norm() < 1e-15);
/// assert_eq!(Manifold::<f64, 3>::plus(&Vector3::new(1.0, 2.0, 3.0), &delta), Vector3::new(1.01, 2.02, 2.97));
/// ```
pub trait Manifold<T: Real, const N: usize>: Copy + Debug + PartialEq {
    /// $x \boxplus \delta$.
    fn plus(&self, delta: &SVector<T, N>) -> Self;

    /// $x \boxminus y$, the correction from `other` to `self`.
    fn minus(&self, other: &Self) -> SVector<T, N>;

    /// Whether every number of the state is finite (a filter refuses a step whose result
    /// is not).
    fn is_finite(&self) -> bool;

    /// The state as a vector, when it is one: lets a filter take the plain vector path
    /// (no copies, the same bits as before manifolds). `None` for every other space.
    #[inline(always)]
    fn as_vector(&self) -> Option<&SVector<T, N>> {
        None
    }

    /// As [`as_vector`](Self::as_vector), mutably.
    #[inline(always)]
    fn as_vector_mut(&mut self) -> Option<&mut SVector<T, N>> {
        None
    }
}

impl<T: Real, const N: usize> Manifold<T, N> for SVector<T, N> {
    /// $x + \delta$.
    #[inline(always)]
    fn plus(&self, delta: &SVector<T, N>) -> Self {
        self + delta
    }

    /// $x - y$.
    #[inline(always)]
    fn minus(&self, other: &Self) -> SVector<T, N> {
        self - other
    }

    #[inline]
    fn is_finite(&self) -> bool {
        self.iter().all(|x| x.is_finite())
    }

    #[inline(always)]
    fn as_vector(&self) -> Option<&SVector<T, N>> {
        Some(self)
    }

    #[inline(always)]
    fn as_vector_mut(&mut self) -> Option<&mut SVector<T, N>> {
        Some(self)
    }
}

/// A unit-quaternion attitude, perturbed on the right (in the body frame):
/// $$q \boxplus \delta = q \otimes \mathrm{Exp}(\delta),\qquad
///   q \boxminus p = \mathrm{Log}(p^{-1} \otimes q),$$
/// with $\mathrm{Exp}(\delta)$ the rotation by $\lVert\delta\rVert$ about
/// $\delta/\lVert\delta\rVert$ and $\mathrm{Log}$ its inverse, taking the shorter way
/// ($\lVert q \boxminus p\rVert \le \pi$; $q$ and $-q$ are one attitude). The covariance is
/// that of the body-frame rotation vector $\delta$ (SPEC.md §7.2).
impl<T: Real> Manifold<T, 3> for UnitQuaternion<T> {
    #[inline]
    fn plus(&self, delta: &SVector<T, 3>) -> Self {
        self * UnitQuaternion::from_scaled_axis(*delta)
    }

    #[inline]
    fn minus(&self, other: &Self) -> SVector<T, 3> {
        // `scaled_axis` of nalgebra takes the shorter rotation (angle in [0, π]).
        (other.inverse() * self).scaled_axis()
    }

    #[inline]
    fn is_finite(&self) -> bool {
        self.coords.iter().all(|x| x.is_finite())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn the_quaternion_chart_obeys_the_laws_and_takes_the_shorter_way() {
        let q = UnitQuaternion::from_euler_angles(0.7, -1.1, 2.9);
        for delta in [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1e-9, -2e-9, 3e-9),
            Vector3::new(0.3, -0.2, 0.1),
            Vector3::new(2.0, 1.0, -1.5),
        ] {
            let moved = q.plus(&delta);
            assert!((moved.minus(&q) - delta).norm() < 1e-12, "{delta}");
            assert!((q.plus(&moved.minus(&q)).angle_to(&moved)) < 1e-12);
        }
        // x ⊞ 0 = x to the bit.
        assert_eq!(q.plus(&Vector3::zeros()), q);
        // −q is the same attitude: the difference is zero, not 2π.
        let minus_q = UnitQuaternion::new_unchecked(-q.into_inner());
        assert!(minus_q.minus(&q).norm() < 1e-12);
        // A rotation of 3 rad one way is found as 3 rad, one of π + 0.5 the other way round.
        let axis = Vector3::new(0.0, 0.0, 1.0);
        assert!((q.plus(&(axis * 3.0)).minus(&q) - axis * 3.0).norm() < 1e-12);
        let long = q.plus(&(axis * (core::f64::consts::PI + 0.5)));
        assert!((long.minus(&q) + axis * (core::f64::consts::PI - 0.5)).norm() < 1e-12);
    }

    #[test]
    fn vectors_are_the_plain_sum_and_difference() {
        let x = Vector3::new(1.0f32, -2.0, 3.5);
        let d = Vector3::new(0.25f32, 0.5, -1.0);
        assert_eq!(x.plus(&d), x + d);
        assert_eq!(x.minus(&d), x - d);
        assert!(Manifold::<f32, 3>::is_finite(&x));
        assert!(!Manifold::<f32, 3>::is_finite(&Vector3::new(
            f32::NAN,
            0.0,
            0.0
        )));
        assert_eq!(Manifold::<f32, 3>::as_vector(&x), Some(&x));
        let q = UnitQuaternion::<f32>::identity();
        assert!(Manifold::<f32, 3>::as_vector(&q).is_none());
    }
}
