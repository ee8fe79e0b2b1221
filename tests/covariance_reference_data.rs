//! The high-precision reference for the Kalman measurement update,
//! `tests/data/covariance_reference.txt`, written by `tests/reference/covariance_reference.py`
//! (mpmath at 50 digits; rerun with `python3 tests/reference/covariance_reference.py`).
//!
//! Each [`Case`] is one update `S = H P Hᵀ + R`, `K = P Hᵀ S⁻¹`, `x⁺ = x + K (z − H x)`,
//! `P⁺ = (I − KH) P (I − KH)ᵀ + K R Kᵀ`, `NIS = νᵀ S⁻¹ ν`: the inputs are exact doubles (the
//! 50-digit computation starts from exactly these values), the outputs are the 50-digit results
//! rounded to nearest double. 30 cases: models `pv2` (n = 2), `ins3` (n = 3), `gnss15`
//! (n = 15, m = 6), each with a selector `H` (rows of the identity) and a dense `H`, at prior to
//! measurement variance ratios 1, 1e4, 1e8, 1e12, 1e16.
//!
//! The file: `#` comment lines, then one block per case, blocks separated by a blank line, each
//! line `key: values` (whitespace-separated) with the keys `case n m ratio selector x P H R z
//! x_post P_post nis` in that order. Matrices are row-major; `selector` is `-` for a dense `H`.

use estim::nalgebra::{DMatrix, DVector};

/// One measurement update of the reference.
#[derive(Debug)]
pub struct Case {
    /// `<model>/<selector|dense>/<ratio>`, e.g. `pv2/selector/1e12`.
    pub name: String,
    /// State dimension.
    pub n: usize,
    /// Measurement dimension.
    pub m: usize,
    /// Prior to measurement variance ratio: `P = ratio · P_base` with `R` of unit scale.
    pub ratio: f64,
    /// The measured state indices when `H` is those rows of the identity, `None` for a dense `H`.
    pub selector: Option<Vec<usize>>,
    /// Prior state.
    pub x: DVector<f64>,
    /// Prior covariance (exactly symmetric, positive definite).
    pub p: DMatrix<f64>,
    /// Measurement matrix, `m × n`.
    pub h: DMatrix<f64>,
    /// Measurement noise covariance (exactly symmetric, positive definite).
    pub r: DMatrix<f64>,
    /// Measurement.
    pub z: DVector<f64>,
    /// Posterior state (50 digits, rounded).
    pub x_post: DVector<f64>,
    /// Posterior covariance (50 digits, rounded; exactly symmetric).
    pub p_post: DMatrix<f64>,
    /// Normalized innovation squared `νᵀ S⁻¹ ν` (50 digits, rounded).
    pub nis: f64,
}

/// All the cases of `tests/data/covariance_reference.txt`, in file order.
///
/// # Panics
///
/// On a malformed file, naming the line.
pub fn cases() -> Vec<Case> {
    parse(include_str!("data/covariance_reference.txt"))
}

const FILE: &str = "tests/data/covariance_reference.txt";

/// The lines of one block: (1-based line number, key, values).
struct Block<'a> {
    lines: std::vec::IntoIter<(usize, &'a str, &'a str)>,
    first_line: usize,
}

impl<'a> Block<'a> {
    /// The values of the next line, which must have the key `key`.
    fn take(&mut self, key: &str) -> (usize, &'a str) {
        match self.lines.next() {
            Some((line, k, values)) if k == key => (line, values),
            Some((line, k, _)) => panic!("{FILE}:{line}: expected key `{key}`, found `{k}`"),
            None => panic!(
                "{FILE}: the case starting at line {} ends before key `{key}`",
                self.first_line
            ),
        }
    }

    fn scalar<T: std::str::FromStr>(&mut self, key: &str) -> T {
        let (line, values) = self.take(key);
        values
            .parse()
            .unwrap_or_else(|_| panic!("{FILE}:{line}: `{key}: {values}` is not a valid value"))
    }

    fn numbers(&mut self, key: &str, count: usize) -> Vec<f64> {
        let (line, values) = self.take(key);
        let v: Vec<f64> = values
            .split_whitespace()
            .map(|s| {
                s.parse()
                    .unwrap_or_else(|_| panic!("{FILE}:{line}: `{key}`: `{s}` is not a number"))
            })
            .collect();
        assert!(
            v.len() == count,
            "{FILE}:{line}: `{key}` has {} numbers, expected {count}",
            v.len()
        );
        v
    }

    fn vector(&mut self, key: &str, len: usize) -> DVector<f64> {
        DVector::from_vec(self.numbers(key, len))
    }

    /// A row-major `rows × cols` matrix.
    fn matrix(&mut self, key: &str, rows: usize, cols: usize) -> DMatrix<f64> {
        DMatrix::from_row_slice(rows, cols, &self.numbers(key, rows * cols))
    }
}

fn parse(text: &str) -> Vec<Case> {
    // Group the `key: values` lines into blocks separated by blank lines.
    let mut blocks: Vec<Vec<(usize, &str, &str)>> = vec![Vec::new()];
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with('#') {
            continue;
        }
        if line.is_empty() {
            if !blocks.last().is_some_and(Vec::is_empty) {
                blocks.push(Vec::new());
            }
            continue;
        }
        let (key, values) = line
            .split_once(':')
            .unwrap_or_else(|| panic!("{FILE}:{}: expected `key: values`, found `{line}`", i + 1));
        blocks
            .last_mut()
            .expect("there is always a current block")
            .push((i + 1, key.trim(), values.trim()));
    }
    blocks
        .into_iter()
        .filter(|b| !b.is_empty())
        .map(|lines| {
            let first_line = lines[0].0;
            let mut block = Block {
                lines: lines.into_iter(),
                first_line,
            };
            let case = parse_case(&mut block);
            if let Some((line, key, _)) = block.lines.next() {
                panic!("{FILE}:{line}: unexpected key `{key}` after `nis`");
            }
            case
        })
        .collect()
}

fn parse_case(b: &mut Block<'_>) -> Case {
    let name = b.take("case").1.to_owned();
    let n: usize = b.scalar("n");
    let m: usize = b.scalar("m");
    let ratio: f64 = b.scalar("ratio");
    let (line, sel) = b.take("selector");
    let selector = (sel != "-").then(|| {
        let idx: Vec<usize> = sel
            .split_whitespace()
            .map(|s| {
                s.parse()
                    .ok()
                    .filter(|&i| i < n)
                    .unwrap_or_else(|| panic!("{FILE}:{line}: bad selector index `{s}`"))
            })
            .collect();
        assert!(
            idx.len() == m,
            "{FILE}:{line}: {} selector indices, expected m = {m}",
            idx.len()
        );
        idx
    });
    Case {
        name,
        n,
        m,
        ratio,
        selector,
        x: b.vector("x", n),
        p: b.matrix("P", n, n),
        h: b.matrix("H", m, n),
        r: b.matrix("R", m, m),
        z: b.vector("z", m),
        x_post: b.vector("x_post", n),
        p_post: b.matrix("P_post", n, n),
        nis: b.scalar("nis"),
    }
}

fn exactly_symmetric(a: &DMatrix<f64>) -> bool {
    a.is_square() && (0..a.nrows()).all(|i| (0..i).all(|j| a[(i, j)] == a[(j, i)]))
}

/// A sanity test of the data: 30 well-formed cases, and at ratio 1 (well conditioned) a plain
/// `f64` textbook update agrees with the reference.
#[test]
fn reference_data_is_consistent() {
    let cases = cases();
    assert_eq!(cases.len(), 30);
    let mut names = std::collections::HashSet::new();
    for c in &cases {
        let name = &c.name;
        assert!(names.insert(name.as_str()), "{name}: duplicate case");
        let (n, m) = (c.n, c.m);
        assert_eq!((c.x.len(), c.z.len(), c.x_post.len()), (n, m, n), "{name}");
        assert_eq!(c.h.shape(), (m, n), "{name}");
        let label = name
            .rsplit('/')
            .next()
            .expect("rsplit yields at least one item");
        assert_eq!(label.parse::<f64>().ok(), Some(c.ratio), "{name}: ratio");
        match &c.selector {
            Some(sel) => {
                assert!(name.contains("/selector/"), "{name}");
                for (row, &col) in sel.iter().enumerate() {
                    for j in 0..n {
                        let e = if j == col { 1.0 } else { 0.0 };
                        assert_eq!(c.h[(row, j)], e, "{name}: H is not the selector");
                    }
                }
            }
            None => assert!(name.contains("/dense/"), "{name}"),
        }
        assert!(exactly_symmetric(&c.p), "{name}: P not exactly symmetric");
        assert!(exactly_symmetric(&c.r), "{name}: R not exactly symmetric");
        assert!(
            exactly_symmetric(&c.p_post),
            "{name}: P_post not exactly symmetric"
        );
        assert!(
            c.p_post.diagonal().iter().all(|&d| d > 0.0),
            "{name}: P_post diagonal"
        );
        assert!(c.nis.is_finite() && c.nis >= 0.0, "{name}: nis");

        if c.ratio != 1.0 {
            continue;
        }
        let ht = c.h.transpose();
        let s_inv = (&c.h * &c.p * &ht + &c.r)
            .try_inverse()
            .expect("S is invertible");
        let k = &c.p * &ht * &s_inv;
        let nu = &c.z - &c.h * &c.x;
        let x_post = &c.x + &k * &nu;
        let ikh = DMatrix::identity(n, n) - &k * &c.h;
        let p_post = &ikh * &c.p * ikh.transpose() + &k * &c.r * k.transpose();
        let nis = nu.dot(&(&s_inv * &nu));
        let tol = 1e-12;
        let sigma = |i: usize| c.p_post[(i, i)].sqrt();
        for i in 0..n {
            // Relative to the entry, or to σ_i for an entry near zero.
            let scale = c.x_post[i].abs().max(sigma(i));
            assert!(
                (x_post[i] - c.x_post[i]).abs() <= tol * scale,
                "{name}: x_post[{i}] {} vs {}",
                x_post[i],
                c.x_post[i]
            );
            for j in 0..n {
                // Relative to the entry, or to σ_i σ_j for an entry below 1e-3 σ_i σ_j (the
                // metric of the script's error table).
                let (e, ss) = (c.p_post[(i, j)].abs(), sigma(i) * sigma(j));
                let scale = if e >= 1e-3 * ss { e } else { ss };
                assert!(
                    (p_post[(i, j)] - c.p_post[(i, j)]).abs() <= tol * scale,
                    "{name}: P_post[({i}, {j})] {} vs {}",
                    p_post[(i, j)],
                    c.p_post[(i, j)]
                );
            }
        }
        assert!(
            (nis - c.nis).abs() <= tol * c.nis,
            "{name}: nis {nis} vs {}",
            c.nis
        );
    }
}
