//! The case beside `wrong_nonlinear_augmented_dimension.rs` with the right sum: it builds
//! (so that trybuild runs `cargo build`, which evaluates the `const` assertion) and runs.
use estim::augment::{NonlinearAugmentedSystem, ShapingSystem};
use estim::models::Pendulum;
use estim::nalgebra::Matrix2x1;
use estim::Error;

fn main() -> Result<(), Error> {
    let pendulum = Pendulum::new(9.81, 0.1, 1e-3)?;
    let torque = ShapingSystem::gauss_markov(0.3, 0.8)?;
    let _model: NonlinearAugmentedSystem<f64, _, _, 2, 1, 3> =
        NonlinearAugmentedSystem::coloured_process_noise(
            pendulum,
            *pendulum.noise(),
            &Matrix2x1::new(0.0, 1.0),
            &torque,
        )?;
    Ok(())
}
