//! The product kernel of the filters: register-blocked products that hand out one triangle
//! of a symmetric result and sum a finiteness guard as the entries are made.

use super::tree_sum8;
use crate::Real;
use nalgebra::SMatrix;

/// The most rows per register block of [`product_columns`].
const MAX_BLOCK: usize = 8;

/// From this many terms on, [`block_sums`] reads each term's rows of an `f64` matrix as
/// one slice: measured (callgrind) 4 % fewer instructions for the Joseph step at n = 15 and
/// 6 % for the 15-state INS's predict, but 2–27 % more at n = 6 and in `f32` (2 % at
/// n = 15) than indexing entry by entry, which the compiler unrolls there.
const SLICED_FROM: usize = 12;

/// Rows per register block of [`product_columns`]: 32 bytes, two SSE2 registers (one AVX
/// register) — four `f64` or eight `f32`.
#[inline(always)]
fn block_rows<T>() -> usize {
    (32 / core::mem::size_of::<T>()).clamp(1, MAX_BLOCK)
}

/// The product kernel of the filters: for every column `j < C` of a result, the sums
/// $s_{ij} = \sum_k a_{ik}\\, b(k, j)$, handed to `out(i, j, s_ij)`, for all rows `i`, or,
/// with `lower`, for the rows of the blocks of [`block_rows`] rows that hold rows `i ≥ j`
/// (a block straddling the diagonal also yields a few `i < j`, which `out` skips).
///
/// Each block's sums stay in registers while `k` runs, and `b` is read once per `k`; with
/// `lower`, a symmetric product costs about half of a full one. Nothing allocates; every
/// index is below the const dimensions.
#[inline(always)]
pub(crate) fn product_columns<T: Real, const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<T, R, K>,
    b: impl Fn(usize, usize) -> T,
    lower: bool,
    mut out: impl FnMut(usize, usize, T),
) {
    columns::<T, R, K, C, false>(a, &b, lower, |i, j, s| {
        out(i, j, s);
        -T::zero()
    });
}

/// [`product_columns`] whose `out` returns the value it stored (or −0 for a skipped
/// entry: the identity of addition, which costs nothing), and which returns the sum of those values: a guard, finite when every value is
/// finite and the sum does not overflow, never finite when a value is not (NaN and ±∞
/// propagate through additions). A caller that finds the guard non-finite checks the
/// stored values one by one ([`first_non_finite`]) to tell the two cases apart, off the hot
/// path. The guard is summed in one register per row of the block, next to the sums: one
/// addition per entry, no chain of dependent additions and no re-reading of the result.
#[inline(always)]
pub(crate) fn product_columns_checked<T: Real, const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<T, R, K>,
    b: impl Fn(usize, usize) -> T,
    lower: bool,
    out: impl FnMut(usize, usize, T) -> T,
) -> T {
    columns::<T, R, K, C, true>(a, &b, lower, out)
}

/// The terms of a matrix $B$ (`K` × `C`) that are not exactly zero, column by column: for
/// column `j`, the rows `k` with $b_{kj} \ne 0$ in increasing order and their values — the
/// operand of [`product_terms_checked`], which skips the zero terms. Built in one pass
/// over $B$; `K` ≤ 255 (the rows are kept as bytes).
#[derive(Clone, Copy)]
pub(crate) struct Terms<T, const K: usize, const C: usize> {
    count: [u8; C],
    index: [[u8; K]; C],
    value: [[T; K]; C],
}

impl<T: Real, const K: usize, const C: usize> Terms<T, K, C> {
    /// No terms.
    #[inline(always)]
    pub(crate) fn new() -> Self {
        Self {
            count: [0; C],
            index: [[0; K]; C],
            value: [[T::zero(); K]; C],
        }
    }

    /// Fills in the nonzero terms of the matrix whose entry $(k, j)$ is `b(k, j)`: `false`
    /// (and the terms unspecified) when there are more than `limit` of them (the building
    /// stops at the column where the count passes it) or more than 255 rows.
    #[inline(always)]
    pub(crate) fn fill(&mut self, b: impl Fn(usize, usize) -> T, limit: usize) -> bool {
        if K > 255 {
            return false;
        }
        let mut total = 0;
        for j in 0..C {
            let mut n = 0;
            for k in 0..K {
                let v = b(k, j);
                if v != T::zero() {
                    self.index[j][n.min(K - 1)] = k as u8;
                    self.value[j][n.min(K - 1)] = v;
                    n += 1;
                }
            }
            self.count[j] = n as u8;
            total += n;
            if total > limit {
                return false;
            }
        }
        true
    }
}

/// [`product_columns_checked`] with $b$ given by its nonzero [`Terms`]: for every column
/// `j`, $s_{ij} = \sum_k a_{ik}\\, b_{kj}$ over the terms $b_{kj} \ne 0$ only, in
/// increasing `k`, for every row `i` (or, with `lower`, handed out for $i \ge j$ only) —
/// the dense kernel's sums with the products by exact zeros left out, the same numbers
/// when `a` is finite (a finite $x$ times zero is ±0, which adds nothing but the sign of
/// a zero sum). Each column is [`term_column`]; `out` returns the value it stored for the
/// guard, as in [`product_columns_checked`].
#[inline(always)]
pub(crate) fn product_terms_checked<T: Real, const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<T, R, K>,
    terms: &Terms<T, K, C>,
    lower: bool,
    mut out: impl FnMut(usize, usize, T) -> T,
) -> T {
    let mut check = [-T::zero(); 4];
    for j in 0..C {
        // With `lower`, from the block of four rows that holds row j (a constant first
        // row for each block, so that the sums stay in registers).
        let s = match if lower { j / 4 } else { 0 } {
            0 => term_column::<T, R, K, C, 0>(a, terms, j),
            1 => term_column::<T, R, K, C, 4>(a, terms, j),
            2 => term_column::<T, R, K, C, 8>(a, terms, j),
            3 => term_column::<T, R, K, C, 12>(a, terms, j),
            4 => term_column::<T, R, K, C, 16>(a, terms, j),
            5 => term_column::<T, R, K, C, 20>(a, terms, j),
            _ => term_column::<T, R, K, C, 24>(a, terms, j),
        };
        // Every row by a constant index; the guard in four lanes of neighbouring rows, as
        // the sums are paired in registers.
        for (i, &v) in s.iter().enumerate() {
            if !lower || i >= j {
                check[i % 4] += out(i, j, v);
            }
        }
    }
    (check[0] + check[1]) + (check[2] + check[3])
}

/// The sums of column `j` of a [`product_terms_checked`] for the rows from `FROM` (from
/// the first product, as the dense kernel; an empty column sums to zero), the rows above
/// left zero. With `FROM` and `R` constants the whole column of sums stays in registers
/// while the terms run; a column of `a` is one array per term.
#[inline(always)]
fn term_column<T: Real, const R: usize, const K: usize, const C: usize, const FROM: usize>(
    a: &SMatrix<T, R, K>,
    terms: &Terms<T, K, C>,
    j: usize,
) -> [T; R] {
    let columns = &a.data.0;
    let n = usize::from(terms.count[j]);
    let mut pairs = terms.index[j][..n].iter().zip(&terms.value[j][..n]);
    let mut s = [T::zero(); R];
    if let Some((&k, &f)) = pairs.next() {
        let column = &columns[usize::from(k)];
        for i in FROM.min(R)..R {
            s[i] = column[i] * f;
        }
        for (&k, &f) in pairs {
            let column = &columns[usize::from(k)];
            for i in FROM.min(R)..R {
                s[i] += column[i] * f;
            }
        }
    }
    s
}

/// The kernel behind [`product_columns`] and [`product_columns_checked`] (`CHECK`: sum the
/// guard).
#[inline(always)]
fn columns<T: Real, const R: usize, const K: usize, const C: usize, const CHECK: bool>(
    a: &SMatrix<T, R, K>,
    b: &impl Fn(usize, usize) -> T,
    lower: bool,
    mut out: impl FnMut(usize, usize, T) -> T,
) -> T {
    let block = block_rows::<T>();
    let full = R / block;
    let rem = R % block;
    // From −0, the identity of addition, so that the first addition folds away (as in
    // `entry_sum`).
    let mut check = [-T::zero(); MAX_BLOCK];
    let mut emit = |r0: usize, rows: usize, j: usize, s: &[T; MAX_BLOCK]| {
        for l in 0..rows {
            let v = out(r0 + l, j, s[l]);
            if CHECK {
                check[l] += v;
            }
        }
    };
    for j in 0..C {
        for b0 in (if lower { j / block } else { 0 })..full {
            let r0 = b0 * block;
            emit(r0, block, j, &block_sums::<T, R, K>(a, b, j, r0, block));
        }
        if rem > 0 {
            let r0 = full * block;
            emit(r0, rem, j, &block_sums::<T, R, K>(a, b, j, r0, rem));
        }
    }
    // Only the lanes of a block hold checks (`block` is a constant where this is inlined).
    if block >= MAX_BLOCK {
        tree_sum8(&check)
    } else if block >= 4 {
        (check[0] + check[1]) + (check[2] + check[3])
    } else if block >= 2 {
        check[0] + check[1]
    } else {
        check[0]
    }
}

/// The sums of one block of `rows` rows from `r0` of column `j` (`rows` is a constant
/// where this is inlined, so the sums stay in registers).
#[inline(always)]
fn block_sums<T: Real, const R: usize, const K: usize>(
    a: &SMatrix<T, R, K>,
    b: &impl Fn(usize, usize) -> T,
    j: usize,
    r0: usize,
    rows: usize,
) -> [T; MAX_BLOCK] {
    let mut s = [T::zero(); MAX_BLOCK];
    if K == 0 {
        return s;
    }
    // The sums start from the first products rather than from zero: `0 + x` is not `x`
    // to the compiler (it differs for x = −0), so an addition per sum is saved.
    if K < SLICED_FROM || core::mem::size_of::<T>() < 8 {
        let f = b(0, j);
        for l in 0..rows {
            s[l] = a[(r0 + l, 0)] * f;
        }
        for k in 1..K {
            let f = b(k, j);
            for l in 0..rows {
                s[l] += a[(r0 + l, k)] * f;
            }
        }
        return s;
    }
    // Column k of the block is one slice of `a`'s column-major storage: one bounds check
    // per term, none per row. The same sums in the same order as the indexed loop above.
    let data = a.as_slice();
    let column = |k: usize| &data[k * R + r0..k * R + r0 + rows];
    let f = b(0, j);
    for (sl, al) in s.iter_mut().zip(column(0)) {
        *sl = *al * f;
    }
    for k in 1..K {
        let f = b(k, j);
        for (sl, al) in s.iter_mut().zip(column(k)) {
            *sl += *al * f;
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn product_kernels_match_nalgebra() {
        use nalgebra::SMatrix;
        let a = SMatrix::<f64, 7, 5>::from_fn(|i, j| (i as f64 + 1.0) * 0.3 - j as f64 * 0.7);
        let b = SMatrix::<f64, 5, 6>::from_fn(|i, j| (i * j) as f64 * 0.1 - 0.4);
        let full = a * b;
        let mut got = SMatrix::<f64, 7, 6>::from_element(f64::NAN);
        product_columns::<f64, 7, 5, 6>(&a, |k, j| b[(k, j)], false, |i, j, v| got[(i, j)] = v);
        assert!((got - full).abs().max() < 1e-14);
        // Lower: every entry i ≥ j is handed out (some above the diagonal may be too).
        let mut lower = SMatrix::<f64, 7, 6>::from_element(f64::NAN);
        product_columns::<f64, 7, 5, 6>(&a, |k, j| b[(k, j)], true, |i, j, v| lower[(i, j)] = v);
        for j in 0..6 {
            for i in j..7 {
                assert!((lower[(i, j)] - full[(i, j)]).abs() < 1e-14);
            }
        }
        let mut sink = SMatrix::<f64, 7, 6>::zeros();
        let finite = product_columns_checked::<f64, 7, 5, 6>(
            &a,
            |k, j| b[(k, j)],
            true,
            |i, j, v| {
                sink[(i, j)] = v;
                v
            },
        );
        assert!(finite.is_finite());
        let blown = product_columns_checked::<f64, 7, 5, 6>(
            &a,
            |k, j| b[(k, j)],
            true,
            |i, j, v| {
                if (i, j) == (6, 5) { f64::INFINITY } else { v }
            },
        );
        assert!(!blown.is_finite());
        // f32 blocks are eight rows.
        let a32 = a.map(|v| v as f32);
        let b32 = b.map(|v| v as f32);
        let mut got32 = SMatrix::<f32, 7, 6>::zeros();
        product_columns::<f32, 7, 5, 6>(
            &a32,
            |k, j| b32[(k, j)],
            false,
            |i, j, v| got32[(i, j)] = v,
        );
        assert!((got32 - a32 * b32).abs().max() < 1e-5);
    }
}
