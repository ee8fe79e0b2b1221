//! The three covariance forms of the guide's [covariance forms][]: how a filter stores $P$ and
//! carries it through a predict and an update, each keeping it a covariance at any conditioning.
//!
//! | form | stores | update | predict |
//! |---|---|---|---|
//! | [`Joseph`] (the default) | $P$ ([`DenseFactor`]) | $(I - KH) P (I - KH)^\mathsf{T} + K R K^\mathsf{T}$, evaluated as written | $\Phi P \Phi^\mathsf{T} + Q_d$ |
//! | [`Ud`] | $P = U D U^\mathsf{T}$ ([`UdFactor`]) | Bierman's scalar update per decorrelated component | Thornton's modified weighted Gram–Schmidt |
//! | [`SquareRoot`] | $P = S S^\mathsf{T}$, $S$ lower triangular ([`CholeskyFactor`]) | Givens rotations of the array $[\sqrt r\ \ hS;\ 0\ \ S]$ per component | Householder triangularization of $[\Phi S\ \ G_q D_q^{1/2}]$ |
//!
//! A form is chosen by a type: `KalmanFilter<T, N, Ud>` (see
//! [`KalmanFilter::with_form`](crate::KalmanFilter::with_form)); [`FormKind`] is the same
//! choice as a run-time value, for command lines.
//!
//! Every form refuses a step whose result is not a valid covariance and leaves the filter
//! unchanged: the Joseph form factorizes its result ($LDL^\mathsf{T}$), the factored forms
//! check their pivots ($D > 0$, $\mathrm{diag}\\,S > 0$, finite).
//!
//! A vector measurement with a full $R$ is decorrelated for the factored forms:
//! $R = U_R D_R U_R^\mathsf{T}$, $z^{\prime} = U_R^{-1} z$, $H^{\prime} = U_R^{-1} H$, and
//! the components of $z^{\prime}$ are processed one by one with variances $D_R$ (the guide's
//! [covariance forms][]). $Q_d$ is factored $Q_d = G_q D_q G_q^\mathsf{T}$ once per distinct $Q_d$
//! (the factor is cached).
//!
//! [covariance forms]: crate::guide::kalman_filter#three-covariance-forms

use crate::linalg::{
    Ldlt, PsdFactor, Udu, ensure_noise_covariance, entry_sum, first_non_finite, is_finite,
    mirror_lower, psd_factor, solve_unit_upper, udu,
};
use crate::{Error, Innovation, Quantity, Real};
use core::fmt::Debug;
use core::hash::Hash;
use nalgebra::{SMatrix, SVector};

mod joseph;
mod sqrt;
mod ud;

pub use joseph::DenseFactor;
pub use sqrt::CholeskyFactor;
pub use ud::UdFactor;

mod sealed {
    pub trait Sealed {}
}

/// A covariance form: the choice of how a filter stores and propagates $P$ (the guide's
/// [covariance forms][]). Implemented by [`Joseph`], [`Ud`] and [`SquareRoot`]; sealed.
///
/// [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
pub trait CovarianceForm:
    sealed::Sealed + Copy + Default + Debug + PartialEq + Eq + Hash + Send + Sync + 'static
{
    /// What the filter stores for an `N`-state covariance.
    type Factor<T: Real, const N: usize>: CovarianceFactor<T, N>;
    /// The form's name on a command line: `joseph`, `ud` or `sqrt`.
    const NAME: &'static str;
    /// The same choice as a value.
    const KIND: FormKind;
}

/// The Joseph form (the default): $P$ stored as it is; the update
/// $P^+ = (I - KH) P^- (I - KH)^\mathsf{T} + K R K^\mathsf{T}$ evaluated as written, a sum of
/// two positive semi-definite products (the guide's [Kalman filter loop][] step 4), then factorized
/// to prove it positive definite. $O(n^3)$ per update.
///
/// [Kalman filter loop]: crate::guide::kalman_filter#the-filter-loop
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Joseph;

/// The UD form: $P = U D U^\mathsf{T}$ with $U$ unit upper triangular and $D > 0$ (Bierman
/// 1977, *Factorization Methods for Discrete Sequential Estimation*, ch. V–VI; Thornton &
/// Bierman 1977). $O(n^2)$ per scalar measurement; the time update costs about twice the
/// Joseph form's. Positive definite by construction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Ud;

/// The square-root form: $P = S S^\mathsf{T}$ with $S$ lower triangular and a positive
/// diagonal (Morf & Kailath 1975; Carlson 1973; Grewal & Andrews, *Kalman Filtering*,
/// ch. 6), updated by orthogonal transformations only. Works with $\sqrt P$, so it keeps
/// twice the significant digits of the other forms at the same precision. The same type
/// selects the square-root sigma-point filters
/// ([`SigmaPointForm`](crate::SigmaPointForm)).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct SquareRoot;

impl sealed::Sealed for Joseph {}
impl sealed::Sealed for Ud {}
impl sealed::Sealed for SquareRoot {}

impl CovarianceForm for Joseph {
    type Factor<T: Real, const N: usize> = DenseFactor<T, N>;
    const NAME: &'static str = "joseph";
    const KIND: FormKind = FormKind::Joseph;
}
impl CovarianceForm for Ud {
    type Factor<T: Real, const N: usize> = UdFactor<T, N>;
    const NAME: &'static str = "ud";
    const KIND: FormKind = FormKind::Ud;
}
impl CovarianceForm for SquareRoot {
    type Factor<T: Real, const N: usize> = CholeskyFactor<T, N>;
    const NAME: &'static str = "sqrt";
    const KIND: FormKind = FormKind::SquareRoot;
}

/// A covariance form chosen at run time (a command-line flag): parse `joseph`, `ud` or
/// `sqrt` (also `square-root`; lower case, else [`UnknownForm`]), then dispatch to a
/// function generic over [`CovarianceForm`].
///
/// ```
/// use estim_core::{FormKind, Joseph, Ud, SquareRoot, CovarianceForm};
/// fn run<F: CovarianceForm>() -> &'static str { F::NAME }
/// let kind: FormKind = "ud".parse().unwrap();
/// let name = match kind {
///     FormKind::Joseph => run::<Joseph>(),
///     FormKind::Ud => run::<Ud>(),
///     FormKind::SquareRoot => run::<SquareRoot>(),
/// };
/// assert_eq!(name, "ud");
/// assert_eq!(kind.to_string(), "ud");
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum FormKind {
    /// [`Joseph`].
    #[default]
    Joseph,
    /// [`Ud`].
    Ud,
    /// [`SquareRoot`].
    SquareRoot,
}

impl FormKind {
    /// Every form, in the order of the guide's [covariance forms][].
    ///
    /// [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
    pub const ALL: [FormKind; 3] = [FormKind::Joseph, FormKind::Ud, FormKind::SquareRoot];

    /// The name on a command line: `joseph`, `ud` or `sqrt`.
    pub const fn name(self) -> &'static str {
        match self {
            FormKind::Joseph => Joseph::NAME,
            FormKind::Ud => Ud::NAME,
            FormKind::SquareRoot => SquareRoot::NAME,
        }
    }
}

impl core::fmt::Display for FormKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for FormKind {
    type Err = UnknownForm;
    fn from_str(s: &str) -> Result<Self, UnknownForm> {
        match s {
            "joseph" => Ok(FormKind::Joseph),
            "ud" => Ok(FormKind::Ud),
            "sqrt" | "square-root" => Ok(FormKind::SquareRoot),
            _ => Err(UnknownForm),
        }
    }
}

/// The error of parsing a [`FormKind`] from a name that is none of `joseph`, `ud`, `sqrt`
/// and `square-root` (lower case, as written: `"UD"` is not a name).
///
/// ```
/// use estim_core::{FormKind, UnknownForm};
/// assert_eq!("UD".parse::<FormKind>(), Err(UnknownForm));
/// assert_eq!(
///     UnknownForm.to_string(),
///     "unknown covariance form: expected joseph, ud, sqrt or square-root (lower case)"
/// );
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct UnknownForm;

impl core::fmt::Display for UnknownForm {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(
            "unknown covariance form: expected joseph, ud, sqrt or square-root (lower case)",
        )
    }
}

impl core::error::Error for UnknownForm {}

/// What a filter stores for its covariance under a [`CovarianceForm`], and the steps on it.
/// Implemented by [`DenseFactor`], [`UdFactor`] and [`CholeskyFactor`]; sealed.
///
/// The step methods are the forms' internals, called by
/// [`KalmanFilter`](crate::KalmanFilter) after it has checked every input (finite $\Phi$,
/// $H$ and measurement; $R$ finite, symmetric, with a non-negative diagonal); each form's
/// predict checks $Q_d$ the same way, and factors it, once per distinct $Q_d$. On
/// `Err` they leave `self` and the state unchanged; on `Ok` the stored factor is a valid
/// covariance.
pub trait CovarianceFactor<T: Real, const N: usize>:
    sealed::Sealed + Copy + Debug + PartialEq
{
    /// Factors a covariance (symmetric positive definite; its lower triangle is read).
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] for [`Quantity::Covariance`] if it cannot be factored.
    fn from_covariance(p: &SMatrix<T, N, N>) -> Result<Self, Error>;

    /// $P$, reconstructed from the factor (exactly symmetric).
    fn covariance(&self) -> SMatrix<T, N, N>;

    /// The diagonal of $P$, the variances, without reconstructing $P$.
    fn variances(&self) -> SVector<T, N>;

    /// $H P H^\mathsf{T} + R$ (exactly symmetric), from the factor.
    fn innovation_covariance<const M: usize>(
        &self,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
    ) -> SMatrix<T, M, M>;

    /// The time update $P \leftarrow \Phi P \Phi^\mathsf{T} + Q_d$, with the propagated mean
    /// `state` checked alongside.
    #[doc(hidden)]
    fn predict(
        &mut self,
        state: &SVector<T, N>,
        phi: &SMatrix<T, N, N>,
        q: &SMatrix<T, N, N>,
    ) -> Result<(), Error>;

    /// The congruence $P \leftarrow J P J^\mathsf{T}$ of the covariance reset after a
    /// correction on a manifold ([`Manifold::plus_jacobian`](crate::Manifold::plus_jacobian)),
    /// in the form's own way, so that the factor stays a valid one: the Joseph form
    /// computes the product and factorizes it, the UD form orthogonalizes the rows of $JL$
    /// (MWGS with no noise), the square-root form triangularizes $(JS)^\mathsf{T}$
    /// (Householder). The noise cache is not touched.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] for [`Quantity::Covariance`] if the result is not
    /// positive definite (a singular $J$); [`Error::NonFiniteResult`] if it overflows or $J$
    /// is not finite.
    #[doc(hidden)]
    fn transform(&mut self, j: &SMatrix<T, N, N>) -> Result<(), Error>;

    /// The measurement update of `x` and the factor with residual $\nu$, Jacobian $H$
    /// (`selected`: $H$ is these rows of the identity) and noise $R$ (`decorrelation`: its
    /// decorrelation, when known).
    #[doc(hidden)]
    fn update<const M: usize>(
        &mut self,
        x: &mut SVector<T, N>,
        residual: &SVector<T, M>,
        h: &SMatrix<T, M, N>,
        selected: Option<&[usize; M]>,
        r: &SMatrix<T, M, M>,
        decorrelation: Option<&Decorrelation<T, M>>,
    ) -> Result<Innovation<T, M>, Error>;
}

/// $S = W\\,\mathrm{diag}(w)\\,W^\mathsf{T} + R$ with $W = H L$ for the lower-triangular factor
/// `lower` of either factored form and its weights $w_k$ = `weight(k)` ($D$ for UD, 1 for
/// the square root), the lower triangle computed and mirrored (exactly symmetric).
/// $W_{ck} = \sum_{i \ge k} H_{ci} L_{ik}$ leaves out the products with the zeros above
/// $L$'s diagonal; for a selector $H$ (`selected`) row $c$ of $W$ is row $s_c$ of $L$,
/// without a product, and each sum stops at the measured state. The same terms in the same
/// order as the dense products, only exact zeros left out.
#[inline(always)]
pub(crate) fn innovation_from_lower<T: Real, const N: usize, const M: usize>(
    h: &SMatrix<T, M, N>,
    lower: &SMatrix<T, N, N>,
    weight: impl Fn(usize) -> T,
    selected: Option<&[usize; M]>,
    r: &SMatrix<T, M, M>,
) -> SMatrix<T, M, M> {
    let w = match selected {
        Some(states) => SMatrix::<T, M, N>::from_fn(|c, k| lower[(states[c].min(N - 1), k)]),
        None => SMatrix::from_fn(|c, k| {
            let mut v = T::zero();
            for i in k..N {
                v += h[(c, i)] * lower[(i, k)];
            }
            v
        }),
    };
    let mut s = SMatrix::<T, M, M>::zeros();
    for j in 0..M {
        for i in j..M {
            let mut v = r[(i, j)];
            // A selector's rows of the factor end at the measured state.
            let extent = selected.map_or(N, |st| st[i].min(st[j]).min(N - 1) + 1);
            for k in 0..extent {
                v += w[(i, k)] * weight(k) * w[(j, k)];
            }
            s[(i, j)] = v;
        }
    }
    mirror_lower(&mut s);
    s
}

/// $(\Phi L)^\mathsf{T}$ in `f64` (the working precision of the factored time updates) for a lower-triangular `lower` ($L$; `UNIT`: its diagonal is 1,
/// as the UD form's is): $(\Phi L)\_{ik} = \sum_{j \ge k} \Phi_{ij} L_{jk}$, the products with
/// the zeros above $L$'s diagonal left out (and $\Phi_{ik} \cdot 1$ not computed). The rows of
/// $\Phi L$ as contiguous columns: the first half of the array that the factored time updates
/// orthogonalize. The same terms in the same order as the dense product, only exact zeros
/// left out.
#[inline(always)]
pub(crate) fn lower_product_transposed<T: Real, const N: usize, const UNIT: bool>(
    phi: &SMatrix<T, N, N>,
    lower: &SMatrix<T, N, N>,
) -> SMatrix<f64, N, N> {
    // Each entry widened once (N² conversions, where the sums read N³/2 of them).
    let phi = phi.map(|v| v.to_f64());
    let lower = lower.map(|v| v.to_f64());
    let mut out = SMatrix::<f64, N, N>::zeros();
    for i in 0..N {
        for k in 0..N {
            let mut v = if UNIT {
                phi[(i, k)]
            } else {
                phi[(i, k)] * lower[(k, k)]
            };
            for j in (k + 1)..N {
                v += phi[(i, j)] * lower[(j, k)];
            }
            out[(k, i)] = v;
        }
    }
    out
}

/// A vector measurement as independent scalar ones (the guide's [covariance forms][]):
/// $H^{\prime} = U_R^{-1} H$, $\nu^{\prime} = U_R^{-1}\nu$, variances $D_R$ with
/// $R = U_R D_R U_R^\mathsf{T}$; a diagonal $R$ is taken as it is (and a selector $H$ stays
/// one).
///
/// [covariance forms]: crate::guide::kalman_filter#three-covariance-forms
pub(crate) struct Scalars<T: Real, const N: usize, const M: usize> {
    pub(crate) h: SMatrix<T, M, N>,
    pub(crate) variances: SVector<T, M>,
    pub(crate) residual: SVector<T, M>,
    pub(crate) selected: Option<[usize; M]>,
}

/// How a measurement noise $R$ decorrelates ([`decorrelate`]): a diagonal $R$ as it is,
/// any other by its factor $R = U_R D_R U_R^\mathsf{T}$ (or the refusal of it, an
/// indefinite $R$). Found once per distinct $R$ by whoever holds it: a
/// [`LinearMeasurement`](crate::LinearMeasurement) when it is made, so that an update
/// with it factors nothing.
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decorrelation<T: Real, const M: usize> {
    /// `None` for a diagonal $R$; `Some(None)` when $R$ has no factor (the update that
    /// uses it factors it again, to name the pivot in its refusal).
    factor: Option<Option<Udu<T, M>>>,
}

impl<T: Real, const M: usize> Decorrelation<T, M> {
    /// The decorrelation of `r` (symmetric, its lower triangle read).
    #[inline]
    pub(crate) fn of(r: &SMatrix<T, M, M>) -> Self {
        let diagonal = (0..M).all(|j| (0..M).all(|i| i == j || r[(i, j)] == T::zero()));
        Self {
            factor: (!diagonal).then(|| udu(r, false, Quantity::MeasurementNoise).ok()),
        }
    }
}

/// Decorrelates a measurement into [`Scalars`], with the decorrelation of $R$ when it is
/// `known` (else found here).
///
/// # Errors
/// [`Error::NotPositiveDefinite`] for [`Quantity::MeasurementNoise`] if $R$ is indefinite.
#[inline]
pub(crate) fn decorrelate<T: Real, const N: usize, const M: usize>(
    residual: &SVector<T, M>,
    h: &SMatrix<T, M, N>,
    selected: Option<&[usize; M]>,
    r: &SMatrix<T, M, M>,
    known: Option<&Decorrelation<T, M>>,
) -> Result<Scalars<T, N, M>, Error> {
    // One component is its own decorrelation, whatever is known (a constant test).
    let found;
    let factored;
    let factor = if M == 1 {
        &None
    } else {
        match known {
            Some(known) => &known.factor,
            None => {
                found = Decorrelation::of(r).factor;
                &found
            }
        }
    };
    let (u, d) = match factor {
        None => {
            return Ok(Scalars {
                h: *h,
                variances: r.diagonal(),
                residual: *residual,
                selected: selected.copied(),
            });
        }
        Some(Some(factor)) => (&factor.u, &factor.d),
        Some(None) => {
            factored = udu(r, false, Quantity::MeasurementNoise)?;
            (&factored.u, &factored.d)
        }
    };
    let mut h2 = *h;
    solve_unit_upper(u, &mut h2);
    let mut nu = *residual;
    solve_unit_upper(u, &mut nu);
    Ok(Scalars {
        h: h2,
        variances: *d,
        residual: nu,
        selected: None,
    })
}

impl<T: Real, const N: usize, const M: usize> Scalars<T, N, M> {
    /// $f = L^\mathsf{T} h_c^\mathsf{T}$ for the lower-triangular factor `lower` of either
    /// factored form ($f_k = \sum_{i \ge k} L_{ik} h_{ci}$; row $s$ of $L$ for a selector of
    /// state $s$).
    #[inline(always)]
    pub(crate) fn projected(&self, lower: &SMatrix<T, N, N>, c: usize) -> SVector<T, N> {
        match &self.selected {
            Some(states) => {
                let row = states[c].min(N - 1);
                SVector::from_fn(|k, _| lower[(row, k)])
            }
            None => SVector::from_fn(|k, _| {
                let mut v = T::zero();
                for i in k..N {
                    v += lower[(i, k)] * self.h[(c, i)];
                }
                v
            }),
        }
    }

    /// Component `c` against the state updated so far by `dx`: its residual
    /// $\nu^{\prime}\_c - h^{\prime}\_c\\,\delta x$ and variance $r_c$, after checking that
    /// its innovation variance $r_c + f \cdot v$ ($= h P h^\mathsf{T} + r_c$) is positive and
    /// finite and that $r_c > 0$ (a noiseless component would leave $P^+$ singular).
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] for [`Quantity::InnovationCovariance`] or
    /// [`Quantity::Covariance`]; [`Error::NonFiniteResult`] for an overflow.
    #[inline(always)]
    pub(crate) fn component(
        &self,
        c: usize,
        dx: &SVector<T, N>,
        f: &SVector<T, N>,
        v: &SVector<T, N>,
    ) -> Result<(T, T), Error> {
        let mut nu = self.residual[c];
        for i in 0..N {
            nu -= self.h[(c, i)] * dx[i];
        }
        let r = self.variances[c];
        let total = r + f.dot(v);
        if !usable_pivot(total) {
            return Err(innovation_refusal(c, total));
        }
        if r <= T::zero() {
            return Err(not_positive_definite(0, T::zero()));
        }
        Ok((nu, r))
    }
}

/// The one end of every factored step, and the one test of its `Ok`: the new `state` and
/// the NIS (−0 for a predict) finite, the new factor's `pivots` ($D$, or the diagonal of
/// $S$) positive, finite and normal, and the covariance the user reads — `lower`, the lower
/// triangle of $P$ reconstructed from the new factor exactly as
/// [`covariance`](CovarianceFactor::covariance) reconstructs it — accepted by
/// [`ensure_reported`]. `Ok` means the new factor may be stored.
///
/// The factor's other entries need no test of their own: a non-finite entry of row $i$
/// makes $p_{ii}$ non-finite, and the proof refuses that pivot. So only a step that is
/// refused pays for telling the reasons apart ([`classify_refusal`]), and the reasons are
/// told in the order of [`check_factored`]: the NIS, the state, an entry of the factor,
/// a pivot, then the proof's own pivot.
///
/// # Errors
/// [`Error::NonFiniteResult`] naming the NIS, the state or the covariance;
/// [`Error::NotPositiveDefinite`] for [`Quantity::Covariance`] naming the pivot.
#[inline(always)]
pub(crate) fn ensure_factored<T: Real, const N: usize>(
    factor: &SMatrix<T, N, N>,
    pivots: &SVector<T, N>,
    state: &SVector<T, N>,
    nis: T,
    lower: SMatrix<T, N, N>,
) -> Result<(), Error> {
    let mut usable = is_finite(entry_sum(state) + nis);
    for j in 0..N {
        usable &= usable_pivot(pivots[j]);
    }
    let proof = if usable {
        match ensure_reported(lower) {
            Ok(()) => return Ok(()),
            Err(e) => Some(e),
        }
    } else {
        None
    };
    Err(classify_refusal(factor, pivots, state, nis, proof))
}

/// Why [`ensure_factored`] refused a step: the first failure of [`check_factored`], else
/// the proof's error (`proof`, `None` when the proof was not run).
#[cold]
#[inline(never)]
fn classify_refusal<T: Real, const N: usize>(
    factor: &SMatrix<T, N, N>,
    pivots: &SVector<T, N>,
    state: &SVector<T, N>,
    nis: T,
    proof: Option<Error>,
) -> Error {
    match check_factored(factor, pivots, state, nis) {
        Err(e) => e,
        // Unreachable: a guard that failed is one check_factored repeats.
        Ok(()) => proof.unwrap_or(Error::NonFiniteResult {
            quantity: Quantity::Covariance,
        }),
    }
}

/// The reasons [`ensure_factored`] tells apart, in order: the guard (the new `state`, the
/// NIS and the new factor finite), then its `pivots` positive, finite and normal.
///
/// # Errors
/// [`Error::NonFiniteResult`] naming the NIS, the state or the covariance;
/// [`Error::NotPositiveDefinite`] for [`Quantity::Covariance`] naming the pivot.
#[inline(always)]
fn check_factored<T: Real, const N: usize>(
    factor: &SMatrix<T, N, N>,
    pivots: &SVector<T, N>,
    state: &SVector<T, N>,
    nis: T,
) -> Result<(), Error> {
    if !is_finite(entry_sum(factor) + entry_sum(pivots) + entry_sum(state) + nis) {
        let quantity = if !nis.is_finite() {
            Quantity::NormalizedInnovation
        } else if first_non_finite(state).is_some() {
            Quantity::State
        } else {
            Quantity::Covariance
        };
        if quantity != Quantity::Covariance
            || first_non_finite(factor).is_some()
            || first_non_finite(pivots).is_some()
        {
            return Err(Error::NonFiniteResult { quantity });
        }
    }
    for j in 0..N {
        if !usable_pivot(pivots[j]) {
            return Err(not_positive_definite(j, pivots[j]));
        }
    }
    Ok(())
}

/// The promise of a factored form's `Ok`: the covariance its user reads, the lower
/// triangle `lower` of $P$ reconstructed from the new factor exactly as
/// [`covariance`](CovarianceFactor::covariance) reconstructs it, passes the library's own
/// positive-definiteness test, the one [`Estimate::new`](crate::Estimate::new) applies
/// ($LDL^\mathsf{T}$ with pivots $d_j > \varepsilon\\,p_{jj}$; [`Ldlt::new`]), so that the
/// smoother, serde and the consistency harness accept every state a step reports. Near a
/// condition number of $1/\varepsilon$ a factor can be valid (positive pivots) while its
/// rounded reconstruction is not; that step is refused, as the dense form would refuse it.
/// The test only: no factor is stored or returned, no copy of $P$ made (an
/// $O(n^3/6)$ reconstruction and an $O(n^3/6)$ elimination per step). Every factored step
/// of the filters ends here: the Kalman filter's UD and square-root forms, and the
/// sigma-point filters' dense and square-root forms.
///
/// # Errors
/// [`Error::NotPositiveDefinite`] for [`Quantity::Covariance`], naming the pivot.
#[inline(always)]
pub(crate) fn ensure_reported<T: Real, const N: usize>(
    mut lower: SMatrix<T, N, N>,
) -> Result<(), Error> {
    Ldlt::prove_in_place(&mut lower, Quantity::Covariance)
}

/// A scalar innovation variance $\alpha = h P h^\mathsf{T} + r$ that is not positive and
/// finite.
#[cold]
#[inline(never)]
#[allow(clippy::eq_op)] // value ≠ value is NaN
fn innovation_refusal<T: Real>(component: usize, value: T) -> Error {
    if value.is_finite() || value != value {
        Error::NotPositiveDefinite {
            quantity: Quantity::InnovationCovariance,
            pivot: component,
            value: value.to_f64(),
        }
    } else {
        Error::NonFiniteResult {
            quantity: Quantity::InnovationCovariance,
        }
    }
}

/// The last $Q_d$ a form's predict proved a covariance (finite, symmetric, a non-negative
/// diagonal, positive semi-definite by its pivoted factorization): a model that hands the
/// same $Q_d$ every step (any time-invariant model) is proved once. What the Joseph form
/// keeps (it needs the proof, not the factor); the factored forms keep it inside
/// [`NoiseFactor`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct NoiseCheck<T: Real, const N: usize> {
    q: SMatrix<T, N, N>,
    valid: bool,
}

impl<T: Real, const N: usize> NoiseCheck<T, N> {
    /// Nothing proved yet.
    pub(crate) fn empty() -> Self {
        Self {
            q: SMatrix::zeros(),
            valid: false,
        }
    }

    /// Proves `q` unless it is the matrix last proved (compared entry by entry: $O(n^2)$
    /// against the $O(n^3)$ factorization), and returns its factor
    /// $Q_d = G D_q G^\mathsf{T}$ ([`psd_factor`]) when it was computed, `None` when `q`
    /// is the last one. A `q` not seen last is checked first ([`ensure_noise_covariance`]).
    /// Nothing is stored: a predict [`remember`](Self::remember)s `q` once its own result
    /// is accepted, so that a refused step leaves the cache, too, as it was.
    ///
    /// # Errors
    /// [`Error::NonFinite`], [`Error::NotSymmetric`] or [`Error::NegativeDiagonal`] for
    /// [`Quantity::ProcessNoise`]; [`Error::NotPositiveDefinite`] if $Q_d$ is indefinite.
    #[inline]
    pub(crate) fn prove(&self, q: &SMatrix<T, N, N>) -> Result<Option<PsdFactor<T, N>>, Error> {
        // Slices compare in a loop that stops at the first difference; nalgebra's matrix
        // `==` goes entry by entry through its iterators (measured 6 300 instructions at
        // n = 15, this 10× fewer). A branch-free compare of every entry vectorizes (60–470
        // fewer instructions) but measured slower: 1.07 → 1.60× the hand-written step's
        // time at f32 (6, 2), probably its wide loads of the Q_d the model has just written
        // waiting on the stores.
        if self.valid && self.q.as_slice() == q.as_slice() {
            return Ok(None);
        }
        ensure_noise_covariance(q, Quantity::ProcessNoise)?;
        psd_factor(q, Quantity::ProcessNoise).map(Some)
    }

    /// [`prove`](Self::prove) without the factor, for a form that needs only the proof:
    /// `true` when `q` was proved here by its factorization (to
    /// [`remember`](Self::remember) once the step is accepted), `false` when it is the last
    /// one proved or diagonal. A diagonal $Q_d$ (every entry off the diagonal exactly zero,
    /// the diagonal finite and $\ge 0$), as a model whose $Q_d = W dt$ changes with the
    /// step's length hands, is positive semi-definite as it stands: a count of its nonzero
    /// entries proves it, cheaper than the comparison with the last one, so it is not
    /// remembered (measured 1 600 instructions per new $Q_d$ at n = 15 for the checks and
    /// the diagonal factor); once a $Q_d$ that is not diagonal has been remembered, the
    /// model is taken to hand such matrices and the count is not tried.
    ///
    /// # Errors
    /// As [`prove`](Self::prove).
    #[inline]
    pub(crate) fn prove_only(&self, q: &SMatrix<T, N, N>) -> Result<bool, Error> {
        if self.valid {
            // The model has handed a Q_d that is not diagonal: no count.
            if self.q.as_slice() == q.as_slice() {
                return Ok(false);
            }
            ensure_noise_covariance(q, Quantity::ProcessNoise)?;
            psd_factor(q, Quantity::ProcessNoise)?;
            return Ok(true);
        }
        // Diagonal when no more entries are nonzero (NaN included) than diagonal ones: a
        // count over the storage, which vectorizes, and a pass down the diagonal.
        let nonzero: usize = q
            .as_slice()
            .iter()
            .map(|&v| usize::from(v != T::zero()))
            .sum();
        let mut diagonal_nonzero = 0;
        let mut diagonal_ok = true;
        for j in 0..N {
            let v = q[(j, j)];
            diagonal_ok &= v >= T::zero() && is_finite(v);
            diagonal_nonzero += usize::from(v != T::zero());
        }
        if diagonal_ok && nonzero == diagonal_nonzero {
            return Ok(false);
        }
        ensure_noise_covariance(q, Quantity::ProcessNoise)?;
        psd_factor(q, Quantity::ProcessNoise)?;
        Ok(true)
    }

    /// Records `q` as proved (after [`prove`](Self::prove), once the step that used it is
    /// accepted).
    #[inline]
    pub(crate) fn remember(&mut self, q: &SMatrix<T, N, N>) {
        self.q.copy_from(q);
        self.valid = true;
    }
}

/// The factor $Q_d = G_q D_q G_q^\mathsf{T}$ of the last $Q_d$ a factored form's predict
/// saw, with the matrix it was computed from ([`NoiseCheck`]): a model that hands the same
/// $Q_d$ every step is factored once.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NoiseFactor<T: Real, const N: usize> {
    last: NoiseCheck<T, N>,
    factor: PsdFactor<T, N>,
}

impl<T: Real, const N: usize> NoiseFactor<T, N> {
    /// No factor yet.
    pub(crate) fn empty() -> Self {
        Self {
            last: NoiseCheck::empty(),
            factor: PsdFactor {
                g: SMatrix::identity(),
                d: SVector::zeros(),
                diagonal: true,
            },
        }
    }

    /// The factor $Q_d = G D_q G^\mathsf{T}$ of `q` when it is not the matrix last factored
    /// ([`NoiseCheck::prove`]), `None` when it is: then [`factor`](Self::factor) is its
    /// factor (borrowed, not copied). [`remember`](Self::remember) a computed one once the
    /// step is accepted.
    ///
    /// # Errors
    /// As [`NoiseCheck::prove`].
    #[inline]
    pub(crate) fn fresh(&self, q: &SMatrix<T, N, N>) -> Result<Option<PsdFactor<T, N>>, Error> {
        self.last.prove(q)
    }

    /// The cached factor (of the last $Q_d$ remembered).
    #[inline]
    pub(crate) fn factor(&self) -> &PsdFactor<T, N> {
        &self.factor
    }

    /// Caches `fresh`, when [`fresh`](Self::fresh) computed it, as the factor of `q`.
    #[inline]
    pub(crate) fn remember(&mut self, q: &SMatrix<T, N, N>, fresh: Option<PsdFactor<T, N>>) {
        if let Some(factor) = fresh {
            self.last.remember(q);
            self.factor = factor;
        }
    }
}

/// The error of a step whose result is not a covariance: the pivot that failed.
#[cold]
#[inline(never)]
pub(crate) fn not_positive_definite<T: Real>(pivot: usize, value: T) -> Error {
    Error::NotPositiveDefinite {
        quantity: Quantity::Covariance,
        pivot,
        value: value.to_f64(),
    }
}

/// The error of a factored time update (MWGS, Householder) whose pivot or column norm,
/// computed in `f64`, is not usable: an overflow, or a covariance that is not positive
/// definite.
#[cold]
#[inline(never)]
pub(crate) fn time_update_refusal(pivot: usize, value: f64) -> Error {
    if value.is_finite() {
        not_positive_definite(pivot, value)
    } else {
        Error::NonFiniteResult {
            quantity: Quantity::Covariance,
        }
    }
}

/// `true` when `d` is a usable pivot of a factor: positive, finite, and with a finite
/// reciprocal (not subnormal).
#[inline(always)]
pub(crate) fn usable_pivot<T: Real>(d: T) -> bool {
    d > T::zero() && crate::linalg::is_finite(T::one() / d) && d < T::lit(f64::INFINITY)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use nalgebra::{Matrix4, Vector4};

    /// A predict refused after its $Q_d$ was proved (here $\Phi = 0$, $Q_d = 0$: $P^- = 0$,
    /// not positive definite) leaves every form bit for bit as it was, its noise cache
    /// included: the proof of a $Q_d$ is kept only with the step that used it.
    #[test]
    fn a_refused_predict_leaves_the_noise_cache_as_it_was() {
        fn check<C: CovarianceFactor<f64, 4>>(name: &str) {
            let p = Matrix4::from_diagonal(&Vector4::new(4.0, 2.0, 1.0, 0.5));
            let q = Matrix4::from_diagonal(&Vector4::new(1e-4, 1e-4, 1e-3, 1e-3));
            let mut f = C::from_covariance(&p).unwrap();
            f.predict(&SVector::zeros(), &Matrix4::identity(), &q)
                .unwrap();
            let before = std::format!("{f:?}");
            let zero = Matrix4::zeros();
            let result = f.predict(&SVector::zeros(), &zero, &zero);
            assert!(
                matches!(result, Err(Error::NotPositiveDefinite { .. })),
                "{name}: {result:?}"
            );
            assert_eq!(std::format!("{f:?}"), before, "{name}: not bit-identical");
            // And the cache still serves the Q_d it proved.
            f.predict(&SVector::zeros(), &Matrix4::identity(), &q)
                .unwrap();
        }
        check::<DenseFactor<f64, 4>>("joseph");
        check::<UdFactor<f64, 4>>("ud");
        check::<CholeskyFactor<f64, 4>>("sqrt");
    }

    /// The end-of-step test names what [`check_factored`] names, in its order, though it
    /// tests only the state, the NIS, the pivots and the proof on the way to an `Ok`: a
    /// non-finite entry of the factor off its diagonal is caught by the proof (its row's
    /// variance is not finite) and named as the covariance's overflow. At 4 states and at
    /// 15, where the proof forms its factor a column at a time.
    #[test]
    fn the_end_of_step_test_names_the_reason_of_a_refusal() {
        fn check<const N: usize>() {
            let lower = |l: &SMatrix<f64, N, N>, d: &SVector<f64, N>| {
                let p = l * SMatrix::<f64, N, N>::from_diagonal(d) * l.transpose();
                SMatrix::<f64, N, N>::from_fn(|i, j| if i >= j { p[(i, j)] } else { 0.0 })
            };
            let mut l = SMatrix::<f64, N, N>::identity();
            l[(2, 1)] = 0.5;
            l[(N - 1, 2)] = -0.25;
            let d = SVector::<f64, N>::from_fn(|i, _| 4.0 * 0.5f64.powi(i as i32));
            let x = SVector::<f64, N>::zeros();
            assert_eq!(
                ensure_factored(&l, &d, &x, 0.0, lower(&l, &d)),
                Ok(()),
                "{N}"
            );
            for bad in [f64::INFINITY, f64::NAN] {
                for (i, j) in [(N - 1, 0), (N - 1, N - 2), (1, 0)] {
                    let mut m = l;
                    m[(i, j)] = bad;
                    assert_eq!(
                        ensure_factored(&m, &d, &x, 0.0, lower(&m, &d)),
                        Err(Error::NonFiniteResult {
                            quantity: Quantity::Covariance
                        }),
                        "{N}: {bad} at ({i}, {j})"
                    );
                }
                let mut m = l;
                m[(N - 1, 0)] = bad;
                // The NIS and then the state are named before the factor.
                let mut y = x;
                y[1] = bad;
                assert_eq!(
                    ensure_factored(&m, &d, &y, 0.0, lower(&m, &d)),
                    Err(Error::NonFiniteResult {
                        quantity: Quantity::State
                    }),
                    "{N}"
                );
                assert_eq!(
                    ensure_factored(&m, &d, &y, bad, lower(&m, &d)),
                    Err(Error::NonFiniteResult {
                        quantity: Quantity::NormalizedInnovation
                    }),
                    "{N}"
                );
            }
            // A pivot that is not positive is named by its index; one whose reconstruction
            // fails the proof, by the proof's pivot.
            let mut e = d;
            e[2] = -1.0;
            assert!(
                matches!(
                    ensure_factored(&l, &e, &x, 0.0, lower(&l, &d)),
                    Err(Error::NotPositiveDefinite {
                        quantity: Quantity::Covariance,
                        pivot: 2,
                        ..
                    })
                ),
                "{N}"
            );
            let mut singular = lower(&l, &d);
            singular[(N - 1, N - 1)] = 0.0;
            assert!(
                matches!(
                    ensure_factored(&l, &d, &x, 0.0, singular),
                    Err(Error::NotPositiveDefinite {
                        quantity: Quantity::Covariance,
                        pivot,
                        ..
                    }) if pivot == N - 1
                ),
                "{N}"
            );
        }
        check::<4>();
        check::<15>();
    }

    /// The reset's congruence $P \leftarrow J P J^\mathsf{T}$ in every form: the product to
    /// rounding, in f64 and f32; a singular or non-finite $J$ refused by name, the factor
    /// unchanged; the noise cache untouched.
    #[test]
    fn every_form_transforms_its_factor_by_a_congruence() {
        let p = Matrix4::new(
            4.0, 0.3, -0.2, 0.1, //
            0.3, 2.0, 0.4, 0.0, //
            -0.2, 0.4, 1.0, 0.05, //
            0.1, 0.0, 0.05, 0.5,
        ) * 1e-2;
        let j = Matrix4::new(
            0.9, -0.2, 0.1, 0.0, //
            0.25, 0.95, -0.3, 0.0, //
            -0.1, 0.3, 0.92, 0.0, //
            0.0, 0.0, 0.0, 1.0,
        );
        let expected = j * p * j.transpose();
        // A zero row: J P Jᵀ has an exactly zero row and column.
        let mut singular = j;
        singular[(3, 3)] = 0.0;
        let mut nan = j;
        nan[(1, 2)] = f64::NAN;

        fn check<C: CovarianceFactor<f64, 4>>(
            name: &str,
            p: &Matrix4<f64>,
            j: &Matrix4<f64>,
            expected: &Matrix4<f64>,
            singular: &Matrix4<f64>,
            nan: &Matrix4<f64>,
        ) {
            let mut f = C::from_covariance(p).unwrap();
            let before = f;
            f.transform(j).unwrap();
            let error = (f.covariance() - expected).amax() / expected.amax();
            assert!(error < 1e-14, "{name}: {error:e}");
            let mut g = before;
            assert!(
                matches!(
                    g.transform(singular),
                    Err(Error::NotPositiveDefinite {
                        quantity: Quantity::Covariance,
                        ..
                    })
                ),
                "{name}"
            );
            assert_eq!(g, before, "{name}");
            assert!(
                matches!(
                    g.transform(nan),
                    Err(Error::NonFiniteResult {
                        quantity: Quantity::Covariance
                    })
                ),
                "{name}"
            );
            assert_eq!(g, before, "{name}");
        }
        check::<DenseFactor<f64, 4>>("joseph", &p, &j, &expected, &singular, &nan);
        check::<UdFactor<f64, 4>>("ud", &p, &j, &expected, &singular, &nan);
        check::<CholeskyFactor<f64, 4>>("sqrt", &p, &j, &expected, &singular, &nan);

        // f32, and the noise cache survives a transform.
        let q = SMatrix::<f32, 4, 4>::from_diagonal(&Vector4::new(1e-4, 1e-4, 1e-3, 1e-3));
        let phi = SMatrix::<f32, 4, 4>::identity();
        let mut s = CholeskyFactor::<f32, 4>::from_covariance(&p.cast()).unwrap();
        s.predict(&SVector::zeros(), &phi, &q).unwrap();
        let cached = s.noise_cache();
        let before = s.covariance();
        s.transform(&j.cast()).unwrap();
        let expected32 = j.cast::<f32>() * before * j.cast::<f32>().transpose();
        assert!((s.covariance() - expected32).amax() / expected32.amax() < 1e-6);
        assert!(s.noise_cache().last.valid && cached.last.valid && s.noise_cache().last.q == q);
        let mut u = UdFactor::<f32, 4>::from_covariance(&p.cast()).unwrap();
        u.transform(&j.cast()).unwrap();
        let e = (u.covariance() - expected.cast::<f32>()).amax() / expected.amax() as f32;
        assert!(e < 1e-6, "{e:e}");
    }
}
