//! The augmentation combinators of the guide's [augmentation][].
//!
//! [augmentation]: estim_core::guide::augmentation

use crate::{ShapingSystem, Split};
use estim_core::linalg::ensure_finite;
use estim_core::{
    ContinuousLinearSystem, ContinuousNoise, Error, LinearMeasurement, Quantity, Real,
};
use nalgebra::SMatrix;

/// The build error of a wrong augmented state dimension.
const STATE_SUM: &str = "AugmentedSystem<T, N1, N2, N, P>: the augmented state dimension N must \
     equal N1 + N2 (the base model's states plus the shaping system's)";
/// The build error of a wrong augmented noise dimension.
const NOISE_SUM: &str = "AugmentedSystem<T, N1, N2, N, P>: the augmented noise dimension P must \
     equal P1 + P2 (the base model's white-noise inputs plus the shaping system's)";

/// A continuous model whose state has been augmented with a shaping system's (the guide's
/// [augmentation][]): the state is $x = [x_1;\ x_2]$, $x_1$ the base model's `N1` states and $x_2$
/// the shaping system's `N2`, and the model is an ordinary [`ContinuousLinearSystem`]
/// ([`system`](Self::system)) with an ordinary [`ContinuousNoise`] ([`noise`](Self::noise)),
/// so every discretizer and filter takes it unchanged.
///
/// - [`coloured_process_noise`](Self::coloured_process_noise) (the guide's
///   [coloured process noise][]): the base is driven by a coloured noise $w_1 = H_2 x_2$ (beside
///   its own white noise, if any):
///   $$F = \begin{bmatrix} F_1 & G_1 H_2 \\\\ 0 & F_2 \end{bmatrix},\quad
///   G = \begin{bmatrix} G_1^{\prime} & 0 \\\\ 0 & G_2 \end{bmatrix},\quad
///   Q = \mathrm{blkdiag}(Q_1^{\prime}, Q_2),\quad H = \begin{bmatrix} H_1 & 0 \end{bmatrix}.$$
/// - [`coloured_measurement_noise`](Self::coloured_measurement_noise) (the guide's
///   [coloured measurement noise][]): a measurement of the base is corrupted by a coloured noise
///   $v_1 = H_2 x_2$:
///   $$F = \mathrm{blkdiag}(F_1, F_2),\quad G = \mathrm{blkdiag}(G_1, G_2),\quad
///   Q = \mathrm{blkdiag}(Q_1, Q_2),\quad H = \begin{bmatrix} H_1 & H_2 \end{bmatrix}.$$
///
/// The sums are named by the caller, in the type: a wrong `N` or `P` fails `cargo build`
/// with a message that says which sum is wrong. Augmentations nest: pass
/// [`system`](Self::system) and [`noise`](Self::noise) as the base of the next one. Split
/// an estimate of the augmented state with [`state_split`](Self::state_split).
///
/// ```
/// use estim_augment::{AugmentedSystem, ShapingSystem};
/// use estim_core::{ContinuousLinearSystem, ContinuousNoise};
/// use nalgebra::{Matrix2, Matrix2x1, Matrix1, Matrix3};
///
/// // The guide's 1-D error model (chapter aiding): a double integrator (δp, δv) driven by −b (Gauss–Markov, σ, τ) and by
/// // white −w_a (spectral density N_a²).
/// let (n_a, sigma, tau) = (9.80665e-3, 6.864655e-2, 6.0);
/// let integrator = ContinuousLinearSystem::new(Matrix2::new(0.0, 1.0, 0.0, 0.0))?;
/// let accel_noise = ContinuousNoise::new(Matrix2x1::new(0.0, -1.0), Matrix1::new(n_a * n_a))?;
/// let bias = ShapingSystem::gauss_markov(sigma, tau)?;
/// let ins: AugmentedSystem<f64, 2, 1, 3, 2> = AugmentedSystem::coloured_process_noise(
///     &integrator,
///     &accel_noise,
///     &Matrix2x1::new(0.0, -1.0), // G₁: how −b enters
///     &bias,
/// )?;
/// assert_eq!(
///     *ins.system().system_matrix(),
///     Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0 / tau)
/// );
/// # Ok::<(), estim_core::Error>(())
/// ```
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N1`: the base model's state dimension ($x_1$).
/// - `N2`: the shaping system's state dimension ($x_2$).
/// - `N`: the augmented state dimension; must equal `N1 + N2`.
/// - `P`: the number of white-noise inputs of the augmented model; must equal the base's
///   plus the shaping system's (`P1 + P2`).
///
/// [augmentation]: estim_core::guide::augmentation
/// [coloured process noise]: estim_core::guide::augmentation#coloured-process-noise
/// [coloured measurement noise]: estim_core::guide::augmentation#coloured-measurement-noise
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AugmentedSystem<
    T: Real,
    const N1: usize,
    const N2: usize,
    const N: usize,
    const P: usize,
> {
    system: ContinuousLinearSystem<T, N>,
    noise: ContinuousNoise<T, N, P>,
    states: Split<N1, N2, N>,
}

impl<T: Real, const N1: usize, const N2: usize, const N: usize, const P: usize>
    AugmentedSystem<T, N1, N2, N, P>
{
    /// Augments for **coloured process noise** (the guide's [coloured process noise][]). The base
    /// $\dot x_1 = F_1 x_1 + G_1 w_1 + G_1^{\prime} w_1^{\prime}$ (`system`;
    /// `coloured_input` $= G_1$; `white_noise` $= (G_1^{\prime}, Q_1^{\prime})$, its own
    /// white noise) is driven by the coloured noise $w_1 = H_2 x_2$, output of `shaping`
    /// $\dot x_2 = F_2 x_2 + G_2 w_2$. The augmented model, with noise
    /// $[w_1^{\prime};\ w_2]$:
    /// $$F = \begin{bmatrix} F_1 & G_1 H_2 \\\\ 0 & F_2 \end{bmatrix},\quad
    ///   G = \begin{bmatrix} G_1^{\prime} & 0 \\\\ 0 & G_2 \end{bmatrix},\quad
    ///   Q = \begin{bmatrix} Q_1^{\prime} & 0 \\\\ 0 & Q_2 \end{bmatrix}.$$
    /// A base without white noise of its own passes `P1 = 0`,
    /// `ContinuousNoise::new(SMatrix::zeros(), SMatrix::zeros())`, and gets [the guide's][]
    /// $G = [0;\ G_2]$. Measurements of the base become $H = [H_1\ 0]$ through
    /// [`augment_measurement`](Self::augment_measurement).
    ///
    /// # Generic parameters
    /// - `P1`: the base's white-noise inputs $w_1^{\prime}$.
    /// - `P2`: the shaping system's white-noise inputs $w_2$.
    /// - `M`: the dimension of the coloured noise $w_1$.
    ///
    /// # Errors
    /// [`Error::NonFinite`] (for [`Quantity::NoiseShaping`]) if `coloured_input` is not
    /// finite; [`Error::NonFinite`] (for [`Quantity::TransitionMatrix`]) if $G_1 H_2$
    /// overflows.
    ///
    /// [coloured process noise]: estim_core::guide::augmentation#coloured-process-noise
    /// [the guide's]: estim_core::guide::augmentation
    pub fn coloured_process_noise<const P1: usize, const P2: usize, const M: usize>(
        system: &ContinuousLinearSystem<T, N1>,
        white_noise: &ContinuousNoise<T, N1, P1>,
        coloured_input: &SMatrix<T, N1, M>,
        shaping: &ShapingSystem<T, N2, P2, M>,
    ) -> Result<Self, Error> {
        // The sums, checked here so that the compiler's note points at the caller's line.
        const { assert!(N == N1 + N2, "{}", STATE_SUM) };
        const { assert!(P == P1 + P2, "{}", NOISE_SUM) };
        let (states, inputs) = (
            Split::<N1, N2, N>::checked_by_caller(),
            Split::<P1, P2, P>::checked_by_caller(),
        );
        ensure_finite(coloured_input, Quantity::NoiseShaping)?;
        let f = states.block_matrix(
            states,
            system.system_matrix(),
            &(coloured_input * shaping.output_matrix()),
            &SMatrix::zeros(),
            shaping.system().system_matrix(),
        );
        Self::assemble(states, inputs, f, white_noise, shaping)
    }

    /// Augments for **coloured measurement noise** (the guide's [coloured measurement noise][]).
    /// The base $\dot x_1 = F_1 x_1 + G_1 w_1$ (`system`, `noise`) is measured as
    /// $y = H_1 x_1 + v_1 + v$ (`measurement_matrix` $= H_1$), where $v_1 = H_2 x_2$ is the
    /// coloured output of `shaping` and $v \sim \mathcal N(0, R)$ is the white noise that
    /// remains (`white_noise_covariance` $= R$). Returns the augmented model, with noise
    /// $[w_1;\ w_2]$,
    /// $$F = \begin{bmatrix} F_1 & 0 \\\\ 0 & F_2 \end{bmatrix},\quad
    ///   G = \begin{bmatrix} G_1 & 0 \\\\ 0 & G_2 \end{bmatrix},\quad
    ///   Q = \begin{bmatrix} Q_1 & 0 \\\\ 0 & Q_2 \end{bmatrix},$$
    /// and the measurement $H = [H_1\ H_2]$ with noise $R$.
    ///
    /// $R$ is explicit and never assumed: it may be tiny, and it may be zero, in which case
    /// $S = H P H^\mathsf{T} + R$ can become singular (once the filter knows $H_1 x_1 + v_1$
    /// exactly); the filter's update then returns [`Error::NotPositiveDefinite`], naming
    /// the cause (a singular $R$ as [`Quantity::MeasurementNoise`]), and leaves its state as
    /// it was, never NaN (the guide's [coloured measurement noise][]). A small positive $R$ (a
    /// fraction of the sensor's quantization, say) avoids it.
    ///
    /// # Generic parameters
    /// - `P1`: the base's white-noise inputs $w_1$.
    /// - `P2`: the shaping system's white-noise inputs $w_2$.
    /// - `M`: the measurement dimension.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for $H_1$ or $R$; [`Error::NotSymmetric`],
    /// [`Error::NegativeDiagonal`] or [`Error::NotPositiveDefinite`] for $R$ (it must be
    /// positive semi-definite).
    ///
    /// [coloured measurement noise]: estim_core::guide::augmentation#coloured-measurement-noise
    pub fn coloured_measurement_noise<const P1: usize, const P2: usize, const M: usize>(
        system: &ContinuousLinearSystem<T, N1>,
        noise: &ContinuousNoise<T, N1, P1>,
        measurement_matrix: &SMatrix<T, M, N1>,
        white_noise_covariance: &SMatrix<T, M, M>,
        shaping: &ShapingSystem<T, N2, P2, M>,
    ) -> Result<(Self, LinearMeasurement<T, N, M>), Error> {
        // The sums, checked here so that the compiler's note points at the caller's line.
        const { assert!(N == N1 + N2, "{}", STATE_SUM) };
        const { assert!(P == P1 + P2, "{}", NOISE_SUM) };
        let (states, inputs) = (
            Split::<N1, N2, N>::checked_by_caller(),
            Split::<P1, P2, P>::checked_by_caller(),
        );
        let measurement = LinearMeasurement::new(
            states.stack_columns(measurement_matrix, shaping.output_matrix()),
            *white_noise_covariance,
        )?;
        let f = states.block_diagonal(
            states,
            system.system_matrix(),
            shaping.system().system_matrix(),
        );
        Ok((
            Self::assemble(states, inputs, f, noise, shaping)?,
            measurement,
        ))
    }

    /// The common part: $G = \mathrm{blkdiag}(G_1, G_2)$, $Q = \mathrm{blkdiag}(Q_1, Q_2)$.
    fn assemble<const P1: usize, const P2: usize, const M: usize>(
        states: Split<N1, N2, N>,
        inputs: Split<P1, P2, P>,
        f: SMatrix<T, N, N>,
        base_noise: &ContinuousNoise<T, N1, P1>,
        shaping: &ShapingSystem<T, N2, P2, M>,
    ) -> Result<Self, Error> {
        let g = states.block_diagonal(inputs, base_noise.shaping(), shaping.noise().shaping());
        let q = inputs.block_diagonal(
            inputs,
            base_noise.spectral_density(),
            shaping.noise().spectral_density(),
        );
        Ok(Self {
            system: ContinuousLinearSystem::new(f)?,
            noise: ContinuousNoise::new(g, q)?,
            states,
        })
    }

    /// The augmented dynamics $\dot x = F x$.
    pub fn system(&self) -> &ContinuousLinearSystem<T, N> {
        &self.system
    }

    /// The augmented white noise $G w$, spectral density $Q$.
    pub fn noise(&self) -> &ContinuousNoise<T, N, P> {
        &self.noise
    }

    /// `(system, noise)`, e.g. for a discretizer or as the base of a further augmentation.
    pub fn into_parts(self) -> (ContinuousLinearSystem<T, N>, ContinuousNoise<T, N, P>) {
        (self.system, self.noise)
    }

    /// The split $x = [x_1;\ x_2]$ of the augmented state: split an estimate into
    /// $(x_1, x_2, P_{11}, P_{12}, P_{22})$ with
    /// [`split_estimate`](Split::split_estimate), or assemble the initial one with
    /// [`concat_estimate`](Split::concat_estimate).
    pub fn state_split(&self) -> Split<N1, N2, N> {
        self.states
    }

    /// A measurement of the base state as a measurement of the augmented state:
    /// $H = [H_1\ 0]$, same $R$ (the guide's [coloured process noise][]).
    ///
    /// # Errors
    /// None for a measurement that was valid (the `Result` comes from re-validating it).
    ///
    /// [coloured process noise]: estim_core::guide::augmentation#coloured-process-noise
    pub fn augment_measurement<const M: usize>(
        &self,
        base: &LinearMeasurement<T, N1, M>,
    ) -> Result<LinearMeasurement<T, N, M>, Error> {
        LinearMeasurement::new(
            self.states.stack_columns(base.matrix(), &SMatrix::zeros()),
            *base.noise_covariance_matrix(),
        )
    }

    /// An input matrix of the base state as one of the augmented state (the guide's
    /// [coloured process noise][]): $\begin{bmatrix} G_1 \\\\ 0 \end{bmatrix}$ — the
    /// `coloured_input` when this model is the base of a further
    /// [`coloured_process_noise`](Self::coloured_process_noise).
    ///
    /// [coloured process noise]: estim_core::guide::augmentation#coloured-process-noise
    pub fn augment_input<const K: usize>(&self, base: &SMatrix<T, N1, K>) -> SMatrix<T, N, K> {
        self.states.stack_rows(base, &SMatrix::zeros())
    }
}
