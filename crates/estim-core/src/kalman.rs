//! The Kalman filter of SPEC.md §3.

use crate::linalg::{
    Ldlt, ensure_finite, entry_sum, first_non_finite, is_finite, mirror_lower, mirror_upper,
    product_columns, product_columns_checked, product_columns_within, skips_row_blocks,
};
use crate::{DiscreteStep, Error, Estimate, MeasurementModel, ProcessModel, Quantity, Real, Step};
use nalgebra::{SMatrix, SVector};

/// What an update tells about its measurement: the innovation, its covariance and the NIS
/// (SPEC.md §3), for gating and consistency checks.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `M`: the measurement dimension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation<T: Real, const M: usize> {
    /// $\nu = z - h(\hat x^-)$ ($z - H\hat x^-$ for a linear model).
    pub residual: SVector<T, M>,
    /// $S = H P^- H^\mathsf{T} + R$ (exactly symmetric).
    pub covariance: SMatrix<T, M, M>,
    /// $\mathrm{NIS} = \nu^\mathsf{T} S^{-1} \nu \ge 0$, χ² with `M` degrees of freedom for
    /// a consistent filter.
    pub nis: T,
}

/// The result of [`update_gaussian`]: the posterior, the gain that produced it and the
/// innovation.
///
/// # Generic parameters
/// - `T`: the scalar.
/// - `N`: the state dimension.
/// - `M`: the measurement dimension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Posterior<T: Real, const N: usize, const M: usize> {
    /// $\hat x^+$.
    pub state: SVector<T, N>,
    /// $P^+$ (exactly symmetric).
    pub covariance: SMatrix<T, N, N>,
    /// The gain $K = P^- H^\mathsf{T} S^{-1}$.
    pub gain: SMatrix<T, N, M>,
    /// $\nu$, $S$ and the NIS.
    pub innovation: Innovation<T, M>,
}

/// The measurement update of a Gaussian $(\hat x^-, P^-)$ with residual $\nu$, Jacobian
/// $H$ and noise $R$ (SPEC.md §3 steps 1–3), shared by every filter of the family:
///
/// $$U = P^- H^\mathsf{T},\quad S = H U + R = L D L^\mathsf{T},\quad K = U S^{-1},\quad
///   \hat x^+ = \hat x^- + K \nu,$$
/// $$P^+ = (I - KH) P^- (I - KH)^\mathsf{T} + K R K^\mathsf{T}
///       = P^- + V K^\mathsf{T} + K V^\mathsf{T},\quad V = \tfrac12 K S - U.$$
///
/// The Joseph form is evaluated as the rank-$2m$ update on the right, which equals it for
/// any gain $K$ (expand both sides) and costs $O(n^2 m)$ instead of $O(n^3)$; the gain
/// comes from the $LDL^\mathsf{T}$ (square-root-free Cholesky) solve of $S$, a single
/// division when `M = 1`. $U$ is computed once; of the symmetric results $S$ and $P^+$ only
/// the lower triangle is computed, then mirrored, so both are exactly symmetric:
/// $S_{ij} = (HU)\_{ij} + R_{ij}$ and
/// $P^+\_{ij} = (P^-\_{ij} + W_{ij}) + W_{ji}$ with $W = V K^\mathsf{T}$ for $i \ge j$
/// ($P^-$ and $R$ are symmetric: the lower triangles are read there).
///
/// Returns the [`Posterior`] without touching its inputs.
///
/// # Errors
/// [`Error::NotPositiveDefinite`] for [`Quantity::InnovationCovariance`] when $S$ cannot be
/// factorized, or a pivot of it is below the rounding error of the products it was summed
/// from (`pivot_floor`: $S$ singular to working precision); [`Error::NonFiniteResult`] when $\hat x^+$, $P^+$ or the NIS is not finite.
#[inline]
pub fn update_gaussian<T: Real, const N: usize, const M: usize>(
    x: &SVector<T, N>,
    p: &SMatrix<T, N, N>,
    residual: &SVector<T, M>,
    h: &SMatrix<T, M, N>,
    r: &SMatrix<T, M, M>,
) -> Result<Posterior<T, N, M>, Error> {
    let mut state = *x;
    let mut covariance = *p;
    let (gain, innovation) = update_in_place(&mut state, &mut covariance, residual, h, None, r)?;
    Ok(Posterior {
        state,
        covariance,
        gain,
        innovation,
    })
}

/// The body of [`update_gaussian`], turning $(\hat x^-, P^-)$ into $(\hat x^+, P^+)$ in
/// place and returning the gain and the innovation; on error both are left as they were.
/// Always inlined, so that [`KalmanFilter::update`] writes $P^+$ straight into the filter
/// (copying a matrix just written entry by entry would stall on those stores).
#[inline(always)]
fn update_in_place<T: Real, const N: usize, const M: usize>(
    x: &mut SVector<T, N>,
    p: &mut SMatrix<T, N, N>,
    residual: &SVector<T, M>,
    h: &SMatrix<T, M, N>,
    selected: Option<&[usize; M]>,
    r: &SMatrix<T, M, M>,
) -> Result<(SMatrix<T, N, M>, Innovation<T, M>), Error> {
    let half = T::lit(0.5);
    let mut u = SMatrix::<T, N, M>::zeros();
    let mut s = SMatrix::<T, M, M>::zeros();
    let floor = match selected {
        Some(states) => {
            // H selects states: U = P Hᵀ is columns of P and S = H U + R entries of U,
            // gathered, not multiplied. The pivot floor is the dense one for this H
            // (Σ_k H_jk² P_kk = P at the selected state), so that the two refuse alike: a
            // state selected twice with a noiseless R leaves a pivot of rounding noise.
            if states.iter().any(|&k| k >= N) {
                return Err(selector_refusal(states));
            }
            for (j, &c) in states.iter().enumerate() {
                for i in 0..N {
                    u[(i, j)] = p[(i, c)];
                }
            }
            for j in 0..M {
                for i in j..M {
                    s[(i, j)] = u[(states[i], j)] + r[(i, j)];
                }
            }
            rounding_floor::<T, N, M>(&SVector::from_fn(|j, _| u[(states[j], j)]), r)
        }
        None => {
            // U = P Hᵀ (P symmetric).
            product_columns::<T, N, N, M>(p, |l, k| h[(k, l)], false, |i, k, v| u[(i, k)] = v);
            // S = H U + R, lower triangle.
            product_columns::<T, M, N, M>(
                h,
                |l, j| u[(l, j)],
                true,
                |i, j, v| {
                    if i >= j {
                        s[(i, j)] = v + r[(i, j)];
                    }
                },
            );
            pivot_floor(h, p, r)
        }
    };
    mirror_lower(&mut s);
    let factor = Ldlt::factor(&s, &floor, Quantity::InnovationCovariance)?;
    // K = U S⁻¹.
    let k = factor.solve_right(&u);
    // By reference: a matrix operand by value is copied into the call.
    #[allow(clippy::op_ref)]
    let x_new = *x + &k * residual;
    let nis = factor.inverse_quadratic_form(residual);
    // V = ½ K S − U, then P⁺ = (P + V Kᵀ) + K Vᵀ for i ≥ j, written in place into the
    // lower triangle (the upper one and the saved diagonal still hold P, to restore it if
    // the step is refused), checked by one guard with x̂⁺ and the NIS, mirrored up.
    let mut v = -u;
    product_columns::<T, N, M, M>(
        &k,
        |c, j| s[(c, j)] * half,
        false,
        |i, j, w| {
            v[(i, j)] += w;
        },
    );
    let diagonal = p.diagonal();
    product_columns::<T, N, M, N>(
        &v,
        |c, j| k[(j, c)],
        true,
        |i, j, w| {
            if i >= j {
                p[(i, j)] += w;
            }
        },
    );
    // The guard of P⁺ is summed as its entries are made, as in the predict: at (6, 3)
    // that measured about 8% faster than summing P⁺ afterwards (interleaved timing).
    let check = product_columns_checked::<T, N, M, N>(
        &k,
        |c, j| v[(j, c)],
        true,
        |i, j, w| {
            if i >= j {
                let entry = p[(i, j)] + w;
                p[(i, j)] = entry;
                entry
            } else {
                -T::zero()
            }
        },
    );
    accept_lower_written(&x_new, nis, p, &diagonal, check)?;
    *x = x_new;
    Ok((
        k,
        Innovation {
            residual: *residual,
            covariance: s,
            nis,
        },
    ))
}

/// $P^- = \Phi P \Phi^\mathsf{T} + Q_d$ for a symmetric $P$, in place, with the check of
/// the propagated mean $f(\hat x)$ (`state`): the product $A = \Phi P$ in full, then only
/// the triangle $i \ge j$ of $A \Phi^\mathsf{T} + Q_d$ ($Q_d$ is symmetric: its lower
/// triangle is read), mirrored up — exactly symmetric, at about three quarters of the
/// cost of the two full products.
///
/// The guard is one sum of the entries of the new lower triangle, added up in the product
/// kernel as they are made ([`product_columns_checked`]), and of `state` ([`entry_sum`]):
/// finite unless something is not, or the sum overflowed; only then are the entries looked at
/// one by one ([`refusal`]). On a refusal `p` is restored: for `N ≤ SMALL` from a copy
/// (registers; such a P is mirrored before the check, so that its stores go out
/// together), otherwise from its untouched upper triangle and saved diagonal.
#[inline(always)]
fn propagate_covariance<T: Real, const N: usize>(
    state: &SVector<T, N>,
    phi: &SMatrix<T, N, N>,
    p: &mut SMatrix<T, N, N>,
    q: &SMatrix<T, N, N>,
    tail: usize,
) -> Result<(), Error> {
    // The tail pays where the product kernel can skip whole row blocks of ΦP (with
    // eight-row `f32` blocks, the 6-row tail of n = 15 cannot be).
    let tail = tail.min(N);
    if N >= TAIL_MIN && tail > 0 && skips_row_blocks::<T>(N, N - tail) {
        return propagate_with_tail(state, phi, p, q, tail);
    }
    // For a small P a copy (registers); for a large one only its diagonal.
    let prior = if N <= SMALL { *p } else { SMatrix::zeros() };
    let diagonal = p.diagonal();
    #[allow(clippy::op_ref)] // by reference: no copy of P into the call
    let a = phi * &*p;
    // The guard is summed as the entries are made, as in the update (no re-reading of
    // entries just stored).
    let check = product_columns_checked::<T, N, N, N>(
        &a,
        |k, j| phi[(j, k)],
        true,
        |i, j, v| write_lower(p, q, i, j, v),
    );
    if N > SMALL {
        return accept_lower_written(state, -T::zero(), p, &diagonal, check);
    }
    mirror_lower(p);
    if !is_finite(check + entry_sum(state))
        && let Some(quantity) = refusal(state, T::zero(), p)
    {
        *p = prior;
        return Err(Error::NonFiniteResult { quantity });
    }
    Ok(())
}

/// Stores $P^-\_{ij} = v + Q_{ij}$ for $i \ge j$ and returns it for the guard; −0 (nothing
/// to the guard) above the diagonal, which is left as it was.
#[inline(always)]
fn write_lower<T: Real, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    q: &SMatrix<T, N, N>,
    i: usize,
    j: usize,
    v: T,
) -> T {
    if i >= j {
        let entry = v + q[(i, j)];
        p[(i, j)] = entry;
        entry
    } else {
        -T::zero()
    }
}

/// The end of a predict or an update that wrote the new covariance's lower triangle into
/// `p` (its upper triangle and `diagonal` still holding the old one) and summed it into
/// `check`: one guard with the new `state` and the NIS (−0 for a predict, which adds
/// nothing), then the refusal and restore, or the mirror.
#[inline(always)]
fn accept_lower_written<T: Real, const N: usize>(
    state: &SVector<T, N>,
    nis: T,
    p: &mut SMatrix<T, N, N>,
    diagonal: &SVector<T, N>,
    check: T,
) -> Result<(), Error> {
    if !is_finite(check + entry_sum(state) + nis)
        && let Some(quantity) = refusal(state, nis, p)
    {
        restore_from_lower_written(p, diagonal);
        return Err(Error::NonFiniteResult { quantity });
    }
    mirror_lower(p);
    Ok(())
}

/// The state dimension from which a predict uses a declared diagonal tail of $\Phi$
/// ([`SystemModel::diagonal_tail`](crate::SystemModel::diagonal_tail)): measured faster at
/// n = 15 (f64 (15, 6) GNSS/INS, tail 6: about 6 % off the step) and slower at n = 6 (tail
/// 3), where the rows it skips are few and the products it replaces are short.
const TAIL_MIN: usize = 9;

/// [`propagate_covariance`] for a $\Phi$ whose last `tail` rows are zero off the diagonal
/// (`0 < tail ≤ N`), with the same result: the products that only add exact zeros are
/// skipped. With `head = N − tail`:
///
/// - $A = \Phi P$: rows $i <$ `head` by the product kernel (a row block that straddles
///   `head` whole), rows $i \ge$ `head` as $A_{ij} = \Phi_{ii} P_{ij}$;
/// - $P^- = A \Phi^\mathsf{T} + Q_d$, lower triangle: columns $j <$ `head` by the kernel,
///   columns $j \ge$ `head` as $P^-\_{ij} = A_{ij} \Phi_{jj} + Q_{ij}$.
///
/// The guard, the refusal and the restore are those of [`propagate_covariance`] for a large
/// $P$: the lower triangle written in place, its entries summed as they are made, the upper
/// triangle and the saved diagonal holding $P$ until the check passes.
#[inline(always)]
fn propagate_with_tail<T: Real, const N: usize>(
    state: &SVector<T, N>,
    phi: &SMatrix<T, N, N>,
    p: &mut SMatrix<T, N, N>,
    q: &SMatrix<T, N, N>,
    tail: usize,
) -> Result<(), Error> {
    let head = N - tail;
    let diagonal = p.diagonal();
    // A = ΦP: the head rows by the kernel, the tail rows A_ij = Φ_ii P_ij.
    let mut a = SMatrix::<T, N, N>::zeros();
    product_columns_within::<T, N, N, N>(
        phi,
        |k, j| p[(k, j)],
        false,
        head,
        N,
        |i, j, v| {
            a[(i, j)] = v;
            -T::zero()
        },
    );
    for j in 0..N {
        for i in head..N {
            a[(i, j)] = phi[(i, i)] * p[(i, j)];
        }
    }
    // P⁻ = AΦᵀ + Q, lower triangle: the head columns by the kernel, the tail columns
    // P⁻_ij = A_ij Φ_jj + Q_ij.
    let mut check = product_columns_within::<T, N, N, N>(
        &a,
        |k, j| phi[(j, k)],
        true,
        N,
        head,
        |i, j, v| write_lower(p, q, i, j, v),
    );
    for j in head..N {
        for i in j..N {
            check += write_lower(p, q, i, j, a[(i, j)] * phi[(j, j)]);
        }
    }
    accept_lower_written(state, -T::zero(), p, &diagonal, check)
}

/// The error for a selector naming a state that does not exist (a user's
/// [`MeasurementModel::selected_states`]; [`LinearMeasurement`](crate::LinearMeasurement)
/// validates its own).
#[cold]
#[inline(never)]
fn selector_refusal<const M: usize>(states: &[usize; M]) -> Error {
    let bad = states.iter().copied().max().unwrap_or(0);
    Error::InvalidParameter {
        name: "selected state",
        value: bad as f64,
        requirement: "an index below the state dimension N",
    }
}

/// The state dimensions up to which a predict keeps a copy of $P$ (a few registers) so that
/// it may mirror $P^-$ before checking it.
const SMALL: usize = 4;

/// What is not finite after a predict or an update, if anything: the state, the NIS (zero
/// for a predict), or an entry of the lower triangle of the new covariance written into
/// `p`.
#[cold]
#[inline(never)]
fn refusal<T: Real, const N: usize>(
    state: &SVector<T, N>,
    nis: T,
    p: &SMatrix<T, N, N>,
) -> Option<Quantity> {
    if first_non_finite(state).is_some() {
        return Some(Quantity::State);
    }
    if !nis.is_finite() {
        return Some(Quantity::InnovationCovariance);
    }
    let lower_finite = (0..N).all(|j| (j..N).all(|i| p[(i, j)].is_finite()));
    (!lower_finite).then_some(Quantity::Covariance)
}

/// Undoes a write of the lower triangle: the symmetric matrix whose strictly upper
/// triangle `p` still holds and whose diagonal is `diagonal`.
#[cold]
#[inline(never)]
fn restore_from_lower_written<T: Real, const N: usize>(
    p: &mut SMatrix<T, N, N>,
    diagonal: &SVector<T, N>,
) {
    mirror_upper(p);
    for i in 0..N {
        p[(i, i)] = diagonal[i];
    }
}

/// The rounding floor of the pivots of $S = H P H^\mathsf{T} + R$: pivot $j$ has no correct
/// digits unless it exceeds $n\\,\varepsilon\\,s_j$ with
/// $s_j = n \sum_k H_{jk}^2 P_{kk} + |R_{jj}|$, a bound on the terms $S_{jj}$ is summed
/// from (Cauchy–Schwarz: $|(HPH^\mathsf{T})\_{jj}| \le (\sum_k |H_{jk}| \sqrt{P_{kk}})^2 \le
/// n \sum_k H_{jk}^2 P_{kk}$). Costs $mn$ multiplications and no square roots.
#[inline]
fn pivot_floor<T: Real, const N: usize, const M: usize>(
    h: &SMatrix<T, M, N>,
    p: &SMatrix<T, N, N>,
    r: &SMatrix<T, M, M>,
) -> SVector<T, M> {
    // (H ∘ H) diag(P) by the product kernel: the sums over k run in vector lanes.
    let h2 = h.component_mul(h);
    let mut weights = SVector::<T, M>::zeros();
    product_columns::<T, M, N, 1>(&h2, |k, _| p[(k, k)], false, |j, _, v| weights[j] = v);
    rounding_floor::<T, N, M>(&weights, r)
}

/// $n\,\varepsilon\,(n\,w_j + |R_{jj}|)$ with $w_j = \sum_k H_{jk}^2 P_{kk}$: the floor
/// of [`pivot_floor`], from the weights (for a selector $H$, $w_j$ is $P$ at the selected
/// state).
#[inline(always)]
fn rounding_floor<T: Real, const N: usize, const M: usize>(
    weights: &SVector<T, M>,
    r: &SMatrix<T, M, M>,
) -> SVector<T, M> {
    let n = T::lit(N as f64);
    let scale = n * T::default_epsilon();
    SVector::from_fn(|j, _| scale * (n * weights[j] + r[(j, j)].abs()))
}

/// The Kalman filter of SPEC.md §3, with the Joseph-form covariance update.
///
/// - [`predict`](Self::predict): $\hat x^-\_{k+1} = f(\hat x^+\_k)$ ($= \Phi_k \hat x^+\_k$),
///   $P^-\_{k+1} = \Phi_k P^+\_k \Phi_k^\mathsf{T} + Q_k$ (step 4).
/// - [`update`](Self::update): gain, estimate and Joseph covariance (steps 1–3) by
///   [`update_gaussian`].
///
/// A step without a measurement is a predict alone. The time step may change from one
/// predict to the next. With a nonlinear [`ProcessModel`] or [`MeasurementModel`] the same
/// two calls are the extended Kalman filter: the models supply $f$, $h$ and their Jacobians.
///
/// The stored $P$ is exactly symmetric. Nothing allocates. Every failed call returns
/// [`Error`] and leaves the filter bit-for-bit unchanged.
///
/// # Generic parameters
/// - `T`: the scalar, `f64` or `f32`.
/// - `N`: the state dimension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanFilter<T: Real, const N: usize> {
    estimate: Estimate<T, N>,
    time: T,
}

impl<T: Real, const N: usize> KalmanFilter<T, N> {
    /// A filter starting from the validated estimate $(\hat x_0, P_0)$ at time 0.
    pub fn new(initial: Estimate<T, N>) -> Self {
        Self {
            estimate: initial,
            time: T::zero(),
        }
    }

    /// A filter starting from $(\hat x_0, P_0)$ at time `t0`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if `t0` is not finite.
    pub fn with_time(initial: Estimate<T, N>, t0: T) -> Result<Self, Error> {
        Step::new(t0, T::zero())?;
        Ok(Self {
            estimate: initial,
            time: t0,
        })
    }

    /// The current estimate.
    #[inline]
    pub fn estimate(&self) -> &Estimate<T, N> {
        &self.estimate
    }

    /// The current state estimate $\hat x$.
    #[inline]
    pub fn state(&self) -> &SVector<T, N> {
        &self.estimate.state
    }

    /// The current covariance $P$ (exactly symmetric).
    #[inline]
    pub fn covariance(&self) -> &SMatrix<T, N, N> {
        &self.estimate.covariance
    }

    /// The time of the current estimate: `t0` plus the sum of the predicted steps.
    #[inline]
    pub fn time(&self) -> T {
        self.time
    }

    /// Replaces the estimate (after a reset, or for closed-loop error-state filters).
    pub fn set_estimate(&mut self, estimate: Estimate<T, N>) {
        self.estimate = estimate;
    }

    /// Replaces the state estimate, keeping $P$ (the reset of a closed-loop error-state
    /// filter, SPEC.md §5.5).
    ///
    /// # Errors
    /// [`Error::NonFinite`] if `state` is not finite; the filter is unchanged.
    pub fn set_state(&mut self, state: SVector<T, N>) -> Result<(), Error> {
        ensure_finite(&state, Quantity::State)?;
        self.estimate.state = state;
        Ok(())
    }

    /// Projects ahead over `dt` (SPEC.md §3 step 4):
    /// $\hat x^- = f(\hat x^+)$, $P^- = \Phi P^+ \Phi^\mathsf{T} + Q_d$, exactly symmetric:
    /// one triangle is computed and mirrored (reading the lower triangle of the symmetric
    /// $Q_d$). The model lends $\Phi$ and $Q_d$ through
    /// [`ProcessModel::with_discrete_step`], so a model that stores them is not copied.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a negative or non-finite `dt`; any error of the
    /// process model; [`Error::NonFiniteResult`] if the prediction overflows. The filter is
    /// then unchanged.
    #[inline]
    pub fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        process: &P,
        dt: T,
    ) -> Result<(), Error> {
        let step = Step::new(self.time, dt)?;
        let tail = process.diagonal_tail();
        let x = self.estimate.state;
        let estimate = &mut self.estimate;
        // The new state is committed where it is lent, once P⁻ is accepted: returned through
        // the nested results it would be copied twice on the stack.
        process.with_discrete_step(&x, step, |state, phi, q| {
            propagate_covariance(state, phi, &mut estimate.covariance, q, tail)?;
            estimate.state = *state;
            Ok(())
        })??;
        self.time += dt;
        Ok(())
    }

    /// As [`predict`](Self::predict), returning the [`DiscreteStep`] it applied
    /// ($f(\hat x)$, $\Phi$, $Q_d$): what a smoother or a user's own bookkeeping records.
    ///
    /// # Errors
    /// As [`predict`](Self::predict); the filter is then unchanged.
    #[inline]
    pub fn predict_step<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        process: &P,
        dt: T,
    ) -> Result<DiscreteStep<T, N>, Error> {
        let step = Step::new(self.time, dt)?;
        let d = process.discrete_step(&self.estimate.state, step)?;
        propagate_covariance(
            &d.state,
            &d.transition_matrix,
            &mut self.estimate.covariance,
            &d.process_noise,
            process.diagonal_tail(),
        )?;
        self.estimate.state = d.state;
        self.time += dt;
        Ok(d)
    }

    /// The innovation of measurement `z` against the current estimate, without updating:
    /// for gating before [`update`](Self::update).
    ///
    /// # Errors
    /// As [`update`](Self::update).
    pub fn innovation<H, const M: usize>(
        &self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementModel<T, N, M> + ?Sized,
    {
        self.posterior(model, z).map(|post| post.innovation)
    }

    /// The gain $K = P^- H^\mathsf{T} S^{-1}$ that [`update`](Self::update) would apply to
    /// a measurement of `model` now (computed by the same code).
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] when $S$ cannot be factorized.
    pub fn gain<H, const M: usize>(&self, model: &H) -> Result<SMatrix<T, N, M>, Error>
    where
        H: MeasurementModel<T, N, M> + ?Sized,
    {
        let predicted = model.measurement(&self.estimate.state);
        self.posterior(model, &predicted).map(|post| post.gain)
    }

    /// Incorporates measurement `z` (SPEC.md §3 steps 1–3) and returns its [`Innovation`].
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite `z` (or a model whose $h(\hat x)$ is not
    /// finite); [`Error::NotPositiveDefinite`] when $S$ cannot be factorized;
    /// [`Error::NonFiniteResult`]. The filter is then unchanged.
    #[inline]
    pub fn update<H, const M: usize>(
        &mut self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<Innovation<T, M>, Error>
    where
        H: MeasurementModel<T, N, M> + ?Sized,
    {
        ensure_finite(z, Quantity::Measurement)?;
        let x = &self.estimate.state;
        let predicted = model.measurement(x);
        ensure_finite(&predicted, Quantity::PredictedMeasurement)?;
        let residual = model.residual(z, &predicted);
        // H and R lent where the model stores them, computed otherwise.
        let (h_computed, r_computed);
        let h = match model.constant_jacobian() {
            Some(h) => h,
            None => {
                h_computed = model.jacobian(x);
                &h_computed
            }
        };
        let r = match model.constant_noise_covariance() {
            Some(r) => r,
            None => {
                r_computed = model.noise_covariance();
                &r_computed
            }
        };
        update_in_place(
            &mut self.estimate.state,
            &mut self.estimate.covariance,
            &residual,
            h,
            model.selected_states(),
            r,
        )
        .map(|(_, innovation)| innovation)
    }

    /// The full result of updating with `z` — posterior, gain and innovation — without
    /// changing the filter. [`update`](Self::update) is this followed by a commit.
    ///
    /// # Errors
    /// As [`update`](Self::update).
    #[inline]
    pub fn posterior<H, const M: usize>(
        &self,
        model: &H,
        z: &SVector<T, M>,
    ) -> Result<Posterior<T, N, M>, Error>
    where
        H: MeasurementModel<T, N, M> + ?Sized,
    {
        ensure_finite(z, Quantity::Measurement)?;
        let x = &self.estimate.state;
        let predicted = model.measurement(x);
        ensure_finite(&predicted, Quantity::PredictedMeasurement)?;
        let residual = model.residual(z, &predicted);
        let mut state = *x;
        let mut covariance = self.estimate.covariance;
        let (gain, innovation) = update_in_place(
            &mut state,
            &mut covariance,
            &residual,
            &model.jacobian(x),
            model.selected_states(),
            &model.noise_covariance(),
        )?;
        Ok(Posterior {
            state,
            covariance,
            gain,
            innovation,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DiscreteLinearSystem, DiscreteNoise, LinearMeasurement};
    use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

    fn bits<const N: usize>(kf: &KalmanFilter<f64, N>) -> ([u64; N], [[u64; N]; N]) {
        let (x, p) = (kf.state(), kf.covariance());
        (
            core::array::from_fn(|i| x[i].to_bits()),
            core::array::from_fn(|i| core::array::from_fn(|j| p[(i, j)].to_bits())),
        )
    }

    /// An update whose P⁺ overflows (P ~ 1e305, an ill-conditioned S) is refused after P⁺
    /// was partly written in place: the restore leaves the filter bit for bit as it was.
    #[test]
    fn overflowing_update_restores_the_filter() {
        let p = Matrix2::new(1e305, 3e304, 3e304, 1e305);
        let mut kf = KalmanFilter::new(Estimate::new(Vector2::new(1.0, -2.0), p).unwrap());
        let sensor =
            LinearMeasurement::new(Matrix2::new(1.0, 0.0, 1.0, 1e-4), Matrix2::zeros()).unwrap();
        let before = bits(&kf);
        assert_eq!(
            kf.update(&sensor, &Vector2::new(1.0, 1.0)),
            Err(Error::NonFiniteResult {
                quantity: Quantity::Covariance
            })
        );
        assert_eq!(bits(&kf), before);
    }

    /// A predict whose P⁻ overflows in some entries only is refused and restored.
    #[test]
    fn overflowing_predict_restores_the_filter() {
        let p = Matrix3::new(1.0, 0.2, 0.1, 0.2, 2.0, 0.3, 0.1, 0.3, 3.0);
        let mut kf = KalmanFilter::new(Estimate::new(Vector3::new(1.0, 2.0, 3.0), p).unwrap());
        let phi = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1e200);
        let process = (
            DiscreteLinearSystem::new(phi).unwrap(),
            DiscreteNoise::new(Matrix3::identity()).unwrap(),
        );
        let before = bits(&kf);
        assert!(kf.predict(&process, 0.1).is_err());
        assert_eq!(bits(&kf), before);
    }

    /// The in-place update and `update_gaussian` give the same posterior, exactly
    /// symmetric, and the Joseph form of SPEC.md §3 written out literally to rounding.
    #[test]
    fn in_place_update_matches_update_gaussian_and_the_literal_joseph_form() {
        let p = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let x = Vector3::new(0.3, -0.1, 2.0);
        let h = nalgebra::Matrix2x3::new(1.0, 0.5, 0.0, 0.0, 1.0, -1.0);
        let r = Matrix2::new(0.5, 0.1, 0.1, 0.8);
        let z = Vector2::new(1.0, 0.4);
        let sensor = LinearMeasurement::new(h, r).unwrap();
        let mut kf = KalmanFilter::new(Estimate::new(x, p).unwrap());
        let post = update_gaussian(&x, &p, &(z - h * x), &h, &r).unwrap();
        let innovation = kf.update(&sensor, &z).unwrap();
        assert_eq!(innovation, post.innovation);
        assert_eq!(kf.state(), &post.state);
        assert_eq!(kf.covariance(), &post.covariance);
        assert_eq!(post.covariance, post.covariance.transpose());
        let s = h * p * h.transpose() + r;
        let k = p * h.transpose() * s.try_inverse().unwrap();
        let i_kh = Matrix3::identity() - k * h;
        let joseph = i_kh * p * i_kh.transpose() + k * r * k.transpose();
        assert!((post.covariance - joseph).abs().max() < 1e-14);
        assert!((post.gain - k).abs().max() < 1e-14);
    }

    /// The predict is ΦPΦᵀ + Q, exactly symmetric.
    #[test]
    fn predict_matches_the_literal_product() {
        let p = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let phi = Matrix3::new(1.0, 0.1, 0.005, 0.0, 1.0, 0.1, 0.2, -0.3, 0.9);
        let q = Matrix3::new(0.1, 0.01, 0.0, 0.01, 0.2, 0.02, 0.0, 0.02, 0.3);
        let process = (
            DiscreteLinearSystem::new(phi).unwrap(),
            DiscreteNoise::new(q).unwrap(),
        );
        let mut kf = KalmanFilter::new(Estimate::new(Vector3::zeros(), p).unwrap());
        kf.predict(&process, 0.1).unwrap();
        let expected = phi * p * phi.transpose() + q;
        assert_eq!(kf.covariance(), &kf.covariance().transpose());
        assert!((kf.covariance() - expected).abs().max() < 1e-14);
    }
}
