//! serde support (feature `serde`): estimates, linear models, steps and form kinds.
//!
//! Each type is written as its defining fields — what its constructor takes — and read
//! back through that constructor, so a deserialized value is validated exactly as a built
//! one is: a covariance that is not positive definite, a non-finite matrix, an asymmetric
//! noise covariance is a deserialization error naming the quantity, never a value.
//!
//! Floats are written by the serializer: with serde_json, enable its `float_roundtrip`
//! feature so that every value reads back to the same bits (its default parser can miss the
//! last one).

use crate::{
    ContinuousLinearSystem, ContinuousNoise, DiscreteLinearSystem, DiscreteNoise, Estimate,
    FormKind, LinearMeasurement, Real, Step,
};
use core::str::FromStr;
use nalgebra::{SMatrix, SVector};
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// One type written as a plain struct of its defining fields (`$repr`) and read back through
/// a validating constructor.
macro_rules! through_repr {
    (
        $ty:ident < $($cg:ident),* >, $repr:ident, $name:literal, |$s:ident|
        { $($field:ident : $fty:ty = $get:expr),* $(,)? },
        |$r:ident| $build:expr
    ) => {
        #[derive(Serialize, Deserialize)]
        #[serde(rename = $name, deny_unknown_fields)]
        struct $repr<T: Real, $(const $cg: usize),*> {
            $($field: $fty),*
        }

        impl<T: Real + Serialize, $(const $cg: usize),*> Serialize for $ty<T, $($cg),*> {
            fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                let $s = self;
                $repr::<T, $($cg),*> { $($field: $get),* }.serialize(serializer)
            }
        }

        impl<'de, T: Real + Deserialize<'de>, $(const $cg: usize),*> Deserialize<'de>
            for $ty<T, $($cg),*>
        {
            fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                let $r = $repr::<T, $($cg),*>::deserialize(deserializer)?;
                $build.map_err(D::Error::custom)
            }
        }
    };
}

through_repr!(Estimate<N>, EstimateRepr, "Estimate", |e|
    { state: SVector<T, N> = *e.state(), covariance: SMatrix<T, N, N> = *e.covariance() },
    |r| Estimate::new(r.state, r.covariance));

through_repr!(DiscreteLinearSystem<N>, DiscreteLinearSystemRepr, "DiscreteLinearSystem", |m|
    { transition_matrix: SMatrix<T, N, N> = *m.transition_matrix() },
    |r| DiscreteLinearSystem::new(r.transition_matrix));

through_repr!(ContinuousLinearSystem<N>, ContinuousLinearSystemRepr, "ContinuousLinearSystem", |m|
    { system_matrix: SMatrix<T, N, N> = *m.system_matrix() },
    |r| ContinuousLinearSystem::new(r.system_matrix));

through_repr!(DiscreteNoise<N>, DiscreteNoiseRepr, "DiscreteNoise", |m|
    { covariance: SMatrix<T, N, N> = *m.covariance_matrix() },
    |r| DiscreteNoise::new(r.covariance));

through_repr!(ContinuousNoise<N, P>, ContinuousNoiseRepr, "ContinuousNoise", |m|
    {
        shaping: SMatrix<T, N, P> = *m.shaping(),
        spectral_density: SMatrix<T, P, P> = *m.spectral_density(),
    },
    |r| ContinuousNoise::new(r.shaping, r.spectral_density));

through_repr!(LinearMeasurement<N, M>, LinearMeasurementRepr, "LinearMeasurement", |m|
    {
        matrix: SMatrix<T, M, N> = *m.matrix(),
        noise_covariance: SMatrix<T, M, M> = *m.noise_covariance_matrix(),
    },
    |r| LinearMeasurement::new(r.matrix, r.noise_covariance));

through_repr!(Step<>, StepRepr, "Step", |s|
    { t: T = s.t, dt: T = s.dt },
    |r| Step::new(r.t, r.dt));

/// A form kind is written as its name (`"joseph"`, `"ud"`, `"sqrt"`).
impl Serialize for FormKind {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for FormKind {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = <&str>::deserialize(deserializer)?;
        FormKind::from_str(name)
            .map_err(|_| D::Error::unknown_variant(name, &["joseph", "ud", "sqrt"]))
    }
}
