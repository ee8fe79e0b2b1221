//! The CSV files of the guide's [1-D files][]: reading a recording with every problem reported by
//! line, and writing files atomically (a temporary file renamed on success, so nothing is ever
//! half-written).
//!
//! [1-D files]: estim_core::guide::recorded_data#the-1-d-files

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// One input row: an accelerometer sample and an optional position fix (the guide's [1-D files][]).
///
/// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputRow {
    /// Time, s.
    pub t: f64,
    /// Measured acceleration $\tilde a$, m/s².
    pub accel: f64,
    /// Position fix $z$, m, where there is one.
    pub pos: Option<f64>,
}

/// One row of a simulator's truth file: `t,p,v,a,b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    /// Time, s.
    pub t: f64,
    /// True position, m.
    pub p: f64,
    /// True velocity, m/s.
    pub v: f64,
    /// True acceleration, m/s².
    pub a: f64,
    /// True accelerometer bias, m/s².
    pub b: f64,
}

/// One output row: `t,p,v,b,sigma_p,sigma_v,sigma_b` (the guide's [1-D files][]).
///
/// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputRow {
    /// Time, s.
    pub t: f64,
    /// Position estimate, m.
    pub p: f64,
    /// Velocity estimate, m/s.
    pub v: f64,
    /// Bias estimate, m/s².
    pub b: f64,
    /// $(\sigma_p, \sigma_v, \sigma_b)$ of the filter, where there is a filter.
    pub sigma: Option<[f64; 3]>,
}

/// What is wrong in a file, at a line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Problem {
    /// The file has no header.
    #[error("the file is empty")]
    Empty,
    /// The file has a header but no data rows.
    #[error("the file has a header but no data rows")]
    NoRows,
    /// A required column is not in the header.
    #[error("missing column {column:?} (the header must name {required})")]
    MissingColumn {
        /// The column not found.
        column: &'static str,
        /// Every column the reader needs, comma-separated.
        required: String,
    },
    /// A row has fewer fields than the header.
    #[error("short row: {found} fields where the header has {expected}")]
    ShortRow {
        /// Fields in the header.
        expected: usize,
        /// Fields in the row.
        found: usize,
    },
    /// A row has more fields than the header: a decimal comma (`0,01`) or a stray
    /// separator, which would otherwise shift every later column.
    #[error("long row: {found} fields where the header has {expected} (a decimal comma?)")]
    LongRow {
        /// Fields in the header.
        expected: usize,
        /// Fields in the row.
        found: usize,
    },
    /// A field is not a number.
    #[error("column {column:?}: {text:?} is not a number")]
    Unparsable {
        /// The column.
        column: &'static str,
        /// The text found.
        text: String,
    },
    /// A field is NaN or infinite.
    #[error("column {column:?}: {text:?} is not finite")]
    NonFinite {
        /// The column.
        column: &'static str,
        /// The text found.
        text: String,
    },
    /// A required field is empty.
    #[error("column {0:?} is empty")]
    EmptyField(&'static str),
    /// Time does not increase.
    #[error("time {t} does not increase (previous row: {previous})")]
    NotIncreasing {
        /// The previous row's time.
        previous: f64,
        /// This row's time.
        t: f64,
    },
    /// Time steps are uneven.
    #[error("time step {step} differs from 1/fs = {expected} by more than 1e-6 s")]
    Uneven {
        /// The expected step $1/F_s$.
        expected: f64,
        /// The step found.
        step: f64,
    },
    /// The CSV is malformed (bad quoting, invalid UTF-8…).
    #[error("malformed CSV: {0}")]
    Malformed(String),
    /// A number outside its column's domain: a σ that is not $> 0$, a latitude beyond ±90°
    /// (the GNSS file of the guide's [3-D files][]).
    ///
    /// [3-D files]: estim_core::guide::recorded_data#the-3-d-files
    #[error("column {column:?}: {value} is not {requirement}")]
    OutOfRange {
        /// The column.
        column: &'static str,
        /// The value found.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// A column of an all-or-none group is empty while another of the group has a value
    /// (a GNSS velocity without its σ, the guide's [3-D files][]).
    ///
    /// [3-D files]: estim_core::guide::recorded_data#the-3-d-files
    #[error("column {column:?} is empty while {given:?} is not (the columns {group}: all or none)")]
    IncompleteGroup {
        /// The empty column.
        column: &'static str,
        /// A column of the group that has a value.
        given: &'static str,
        /// The group's columns, comma-separated.
        group: &'static str,
    },
}

/// An error reading or writing a file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FileError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
    /// The file's content is invalid at `line` (the header is line 1).
    #[error("{}: line {line}: {problem}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The line, 1-based; the header is line 1.
        line: u64,
        /// What is wrong.
        problem: Problem,
    },
}

/// The tolerance on the time step of an input file, s (the guide's [1-D files][]).
///
/// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
pub const TIME_STEP_TOLERANCE: f64 = 1e-6;

/// The physical lines of a byte stream, found as the bytes pass through: `\n`, `\r\n` and a
/// lone `\r` each end a line. Holds only the lines not yet passed by the reader
/// ([`LineBreaks::line_at`]), so its memory does not grow with the file.
#[derive(Debug)]
struct LineBreaks {
    /// The lines not yet passed: the byte offset where each starts (for a line after a
    /// `\r\n`, the offset of the `\n`, where the CSV reader may place a record), the offset of
    /// its first byte, and whether it is empty (its first byte ends it).
    starts: std::collections::VecDeque<(u64, u64, bool)>,
    /// Bytes seen so far.
    seen: u64,
    /// The last byte seen was `\r` (a following `\n` belongs to the same break).
    after_cr: bool,
    /// Lines passed so far.
    passed: u64,
    /// Whether the last line passed is empty.
    passed_empty: bool,
    /// The stream starts with a UTF-8 byte-order mark, which the CSV reader drops before
    /// it counts bytes: its offsets are 3 short of the stream's.
    bom: bool,
}

impl Default for LineBreaks {
    fn default() -> Self {
        Self {
            starts: [(0, 0, false)].into(),
            seen: 0,
            after_cr: false,
            passed: 0,
            passed_empty: false,
            bom: false,
        }
    }
}

impl LineBreaks {
    fn scan(&mut self, bytes: &[u8]) {
        if self.seen == 0 && bytes.starts_with(b"\xef\xbb\xbf") {
            self.bom = true;
        }
        for (i, &c) in bytes.iter().enumerate() {
            if c > b'\r' {
                // Neither `\n` nor `\r`: the common case, one comparison.
                self.after_cr = false;
                continue;
            }
            let at = self.seen + i as u64;
            match c {
                // `\r\n`: one break, counted at the `\r` (the CSV reader may place the next
                // record at the `\n`).
                b'\n' if self.after_cr => {
                    self.after_cr = false;
                    if let Some(last) = self.starts.back_mut() {
                        last.1 = at + 1;
                    }
                }
                b'\n' | b'\r' => {
                    // A line whose first byte ends it is empty.
                    if let Some(last) = self.starts.back_mut()
                        && last.1 == at
                    {
                        last.2 = true;
                    }
                    self.starts.push_back((at + 1, at + 1, false));
                    self.after_cr = c == b'\r';
                }
                _ => self.after_cr = false,
            }
        }
        self.seen += bytes.len() as u64;
    }

    /// The 1-based physical line of a record the CSV reader places at byte `offset`: the
    /// line holding that byte, or, when that line is empty (the reader counts blank lines
    /// into the record after them), the first non-empty line after it. Offsets must be
    /// asked for in increasing order (the records of a reader are).
    fn line_at(&mut self, offset: u64) -> u64 {
        let offset = if self.bom { offset + 3 } else { offset };
        while let Some(&(start, _, empty)) = self.starts.front() {
            let skip_blank = self.passed_empty && self.passed > 0;
            if start <= offset || skip_blank {
                self.starts.pop_front();
                self.passed += 1;
                self.passed_empty = empty;
            } else {
                break;
            }
        }
        self.passed.max(1)
    }
}

/// The line-break count, shared by a [`Records`] and its reader (a `Mutex`, so that a
/// reader can run on another thread, [`read_ahead`]); a poisoned lock is still the count.
fn lock(breaks: &std::sync::Mutex<LineBreaks>) -> std::sync::MutexGuard<'_, LineBreaks> {
    breaks
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A reader that counts the physical line breaks of what passes through it.
struct Counting<R> {
    inner: R,
    breaks: std::sync::Arc<std::sync::Mutex<LineBreaks>>,
}

impl<R: io::Read> io::Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        lock(&self.breaks).scan(&buf[..n]);
        Ok(n)
    }
}

/// A field without the spaces and tabs around it (ASCII whitespace; a zero-width or
/// full-width space is content, and refused as a number). Trimmed here rather than by the
/// CSV reader, whose trimming copies every record.
fn trimmed(field: &str) -> &str {
    field.trim_matches(|c: char| c.is_ascii_whitespace())
}

/// The error of a CSV record that could not be read: an I/O error, or malformed CSV at its
/// physical line.
fn malformed(path: &Path, breaks: &std::sync::Mutex<LineBreaks>, e: csv::Error) -> FileError {
    match e.kind() {
        csv::ErrorKind::Io(_) => FileError::Io {
            path: path.to_path_buf(),
            source: io::Error::other(e.to_string()),
        },
        _ => FileError::Invalid {
            path: path.to_path_buf(),
            line: e.position().map_or(1, |p| lock(breaks).line_at(p.byte())),
            problem: Problem::Malformed(e.to_string()),
        },
    }
}

/// A recording read from a file: its rows and, for each, the physical line it was read
/// from (what an editor shows), so that a problem found later — by the filter — is
/// reported where it is in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The rows, in file order.
    pub rows: Vec<InputRow>,
    /// The 1-based line of each row (the header is on line 1 or later, after blank lines).
    pub lines: Vec<u64>,
}

impl Recording {
    /// The line of row `index` (the last row's line past the end; 1 for an empty recording).
    pub fn line(&self, index: usize) -> u64 {
        self.lines
            .get(index)
            .or(self.lines.last())
            .copied()
            .unwrap_or(1)
    }
}

/// Reads an input file (the guide's [1-D files][]): a header naming at least `t`, `accel` and `pos`
/// (in any order; other columns are ignored), then one row per accelerometer sample with times
/// strictly increasing and spaced by $1/F_s$ within [`TIME_STEP_TOLERANCE`]; `pos` empty
/// where there is no fix. Every row has exactly the header's number of fields.
///
/// # Errors
/// [`FileError::Io`] if the file cannot be read; [`FileError::Invalid`] naming the line and
/// the [`Problem`] otherwise.
///
/// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
pub fn read_input(path: &Path, fs: f64) -> Result<Vec<InputRow>, FileError> {
    Ok(read_recording(path, fs)?.rows)
}

/// [`read_input`] with the physical line of every row ([`Recording`]): an
/// [`InputReader`] collected.
///
/// # Errors
/// As [`read_input`].
pub fn read_recording(path: &Path, fs: f64) -> Result<Recording, FileError> {
    let mut rows = Vec::new();
    let mut lines = Vec::new();
    for row in InputReader::open(path, fs)? {
        let (line, row) = row?;
        rows.push(row);
        lines.push(line);
    }
    Ok(Recording { rows, lines })
}

/// Whether a column of a [`Layout`] must have a value in every row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// An empty field is refused ([`Problem::EmptyField`]).
    Required,
    /// An empty field is `None` (a row without a fix, say).
    Optional,
}

/// How the time column of a [`Layout`] advances from row to row (the guide's
/// [rules for recorded data][]).
///
/// [rules for recorded data]: estim_core::guide::recorded_data#rules-for-every-reader-and-writer
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeRule {
    /// Strictly increasing (an IMU or GNSS file of the guide's [3-D files][]: any rate).
    ///
    /// [3-D files]: estim_core::guide::recorded_data#the-3-d-files
    Increasing,
    /// Strictly increasing and spaced by `step` within [`TIME_STEP_TOLERANCE`] (an input file
    /// of the guide's [1-D files][]: `step` = $1/F_s$).
    ///
    /// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
    Grid {
        /// The expected step, s.
        step: f64,
    },
}

/// The shape of a recorded-data file (the guide's [rules for recorded data][]): the named columns a
/// reader takes, in the order it yields them, and how time advances. The first column is the time;
/// the header may name them in any order, among other columns, which are ignored.
///
/// [rules for recorded data]: estim_core::guide::recorded_data#rules-for-every-reader-and-writer
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout<const C: usize> {
    /// Each column's header name and whether it needs a value; `columns[0]` is the time.
    pub columns: [(&'static str, Need); C],
    /// How the time column advances.
    pub time: TimeRule,
}

impl Layout<3> {
    /// The layout of an input file of the 1-D INS (the guide's [1-D files][]), `t,accel,pos` on the
    /// grid $1/F_s$, `pos` optional.
    ///
    /// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
    pub fn input(fs: f64) -> Layout<3> {
        Layout {
            columns: [
                ("t", Need::Required),
                ("accel", Need::Required),
                ("pos", Need::Optional),
            ],
            time: TimeRule::Grid { step: 1.0 / fs },
        }
    }
}

/// One row of [`Records`]: its physical line and the layout's columns, `None` for an empty
/// optional field.
pub type Row<const C: usize> = (u64, [Option<f64>; C]);

/// The streaming reader of recorded data (the guide's [rules for recorded data][]), for any
/// [`Layout`] of `C` columns: [`open`](Self::open) reads the header, then each row, checked, is the
/// iterator's next item with its physical line, as `[Option<f64>; C]` in the layout's order (`None`
/// only for an empty optional field). Memory does not depend on the file's length. Lines are
/// counted in the bytes themselves: `\n`, `\r\n` and a lone `\r` each end a line, a blank line
/// counts, and a record with a quoted field spanning lines is at the line where it starts.
/// Every row has exactly the header's number of fields. After the first error the iterator
/// ends.
///
/// ```no_run
/// use estim_nav::files::{Layout, Need, Records, TimeRule};
/// # fn main() -> Result<(), estim_nav::files::FileError> {
/// // An IMU file in the guide's 3-D file format (chapter recorded_data; any rate), its first four columns.
/// let layout = Layout {
///     columns: [
///         ("t", Need::Required),
///         ("dtheta_x", Need::Required),
///         ("dtheta_y", Need::Required),
///         ("dtheta_z", Need::Required),
///     ],
///     time: TimeRule::Increasing,
/// };
/// for row in Records::open("imu.csv".as_ref(), layout)? {
///     let (line, [t, x, y, z]) = row?;
///     println!("line {line}: t = {t:?}, dθ = ({x:?}, {y:?}, {z:?})");
/// }
/// # Ok(())
/// # }
/// ```
///
/// [rules for recorded data]: estim_core::guide::recorded_data#rules-for-every-reader-and-writer
pub struct Records<const C: usize> {
    path: PathBuf,
    records: csv::Reader<Counting<io::BufReader<File>>>,
    /// The record buffer, reused row after row (no allocation per row).
    record: csv::StringRecord,
    breaks: std::sync::Arc<std::sync::Mutex<LineBreaks>>,
    layout: Layout<C>,
    /// Where each of the layout's columns is in the file.
    positions: [usize; C],
    width: usize,
    header_line: u64,
    previous: Option<f64>,
    rows: u64,
    done: bool,
}

impl<const C: usize> std::fmt::Debug for Records<C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Records")
            .field("path", &self.path)
            .field("layout", &self.layout)
            .field("rows", &self.rows)
            .finish_non_exhaustive()
    }
}

impl<const C: usize> Records<C> {
    /// Opens `path` and reads its header, which must name every column of `layout`.
    ///
    /// # Errors
    /// [`FileError::Io`] if the file cannot be read; [`FileError::Invalid`] for an empty
    /// file, a malformed header or a missing column.
    pub fn open(path: &Path, layout: Layout<C>) -> Result<Self, FileError> {
        let file = File::open(path).map_err(|source| FileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let breaks = std::sync::Arc::new(std::sync::Mutex::new(LineBreaks::default()));
        let counting = Counting {
            inner: io::BufReader::with_capacity(1 << 16, file),
            breaks: breaks.clone(),
        };
        let mut records = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .from_reader(counting);
        let invalid = |line: u64, problem: Problem| FileError::Invalid {
            path: path.to_path_buf(),
            line,
            problem,
        };
        let mut header = csv::StringRecord::new();
        if !records
            .read_record(&mut header)
            .map_err(|e| malformed(path, &breaks, e))?
        {
            return Err(invalid(1, Problem::Empty));
        }
        let header_line = header
            .position()
            .map_or(1, |p| lock(&breaks).line_at(p.byte()));
        let mut positions = [0; C];
        for (position, &(name, _)) in positions.iter_mut().zip(&layout.columns) {
            *position = header
                .iter()
                .position(|h| trimmed(h) == name)
                .ok_or_else(|| {
                    invalid(
                        header_line,
                        Problem::MissingColumn {
                            column: name,
                            required: layout.columns.map(|(n, _)| n).join(", "),
                        },
                    )
                })?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            width: header.len(),
            records,
            record: csv::StringRecord::new(),
            breaks,
            layout,
            positions,
            header_line,
            previous: None,
            rows: 0,
            done: false,
        })
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The layout the file is read with.
    pub fn layout(&self) -> &Layout<C> {
        &self.layout
    }

    fn invalid(&self, line: u64, problem: Problem) -> FileError {
        FileError::Invalid {
            path: self.path.clone(),
            line,
            problem,
        }
    }

    /// The next row and its line, or `None` at the end of the file (an error if the file
    /// had no row at all).
    fn next_row(&mut self) -> Option<Result<Row<C>, FileError>> {
        loop {
            match self.records.read_record(&mut self.record) {
                Ok(false) if self.rows == 0 => {
                    return Some(Err(self.invalid(self.header_line + 1, Problem::NoRows)));
                }
                Ok(false) => return None,
                Err(e) => return Some(Err(malformed(&self.path, &self.breaks, e))),
                Ok(true) => {}
            }
            let line = self
                .record
                .position()
                .map_or(0, |p| lock(&self.breaks).line_at(p.byte()));
            if self.record.len() == 1 && self.record.get(0).map(trimmed) == Some("") {
                continue; // a blank line
            }
            let values = match self.check() {
                Ok(values) => values,
                Err(problem) => return Some(Err(self.invalid(line, problem))),
            };
            self.previous = values[0];
            self.rows += 1;
            return Some(Ok((line, values)));
        }
    }

    /// Checks and converts the current record (the guide's [rules for recorded data][]): its width,
    /// each column's number, and the time against the row before.
    ///
    /// [rules for recorded data]: estim_core::guide::recorded_data#rules-for-every-reader-and-writer
    fn check(&self) -> Result<[Option<f64>; C], Problem> {
        let record = &self.record;
        let (expected, found) = (self.width, record.len());
        if found < expected {
            return Err(Problem::ShortRow { expected, found });
        }
        if found > expected {
            return Err(Problem::LongRow { expected, found });
        }
        let mut values = [None; C];
        for ((value, &position), &(column, need)) in values
            .iter_mut()
            .zip(&self.positions)
            .zip(&self.layout.columns)
        {
            let text = trimmed(record.get(position).unwrap_or(""));
            if text.is_empty() {
                if need == Need::Required {
                    return Err(Problem::EmptyField(column));
                }
                continue;
            }
            let x: f64 = text.parse().map_err(|_| Problem::Unparsable {
                column,
                text: text.to_string(),
            })?;
            if !x.is_finite() {
                return Err(Problem::NonFinite {
                    column,
                    text: text.to_string(),
                });
            }
            *value = Some(x);
        }
        if let (Some(previous), Some(t)) = (self.previous, values[0]) {
            if t <= previous {
                return Err(Problem::NotIncreasing { previous, t });
            }
            if let TimeRule::Grid { step: expected } = self.layout.time {
                let step = t - previous;
                if (step - expected).abs() > TIME_STEP_TOLERANCE {
                    return Err(Problem::Uneven { expected, step });
                }
            }
        }
        Ok(values)
    }
}

impl<const C: usize> Iterator for Records<C> {
    type Item = Result<Row<C>, FileError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.next_row();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}

/// A streaming reader of an input file of the 1-D INS (the guide's [1-D files][],
/// [rules for recorded data][]): [`Records`] of [`Layout::input`], each row as an [`InputRow`] with
/// its physical line.
///
/// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
/// [rules for recorded data]: estim_core::guide::recorded_data#rules-for-every-reader-and-writer
#[derive(Debug)]
pub struct InputReader {
    records: Records<3>,
}

impl InputReader {
    /// Opens `path` and reads its header (the columns `t`, `accel`, `pos` in any order,
    /// other columns ignored); rows are to be spaced by $1/F_s$ = `1/fs`.
    ///
    /// # Errors
    /// [`FileError::Io`] if the file cannot be read; [`FileError::Invalid`] for an empty
    /// file, a malformed header or a missing column.
    pub fn open(path: &Path, fs: f64) -> Result<Self, FileError> {
        Ok(Self {
            records: Records::open(path, Layout::input(fs))?,
        })
    }
}

impl Iterator for InputReader {
    type Item = Result<(u64, InputRow), FileError>;

    fn next(&mut self) -> Option<Self::Item> {
        Some(
            self.records
                .next()?
                .and_then(|(line, values)| match values {
                    [Some(t), Some(accel), pos] => Ok((line, InputRow { t, accel, pos })),
                    // Unreachable: `Records` refuses an empty required field.
                    _ => Err(self.records.invalid(line, Problem::EmptyField("t"))),
                }),
        )
    }
}

/// Writes `path` atomically: `write` fills a temporary file in the same directory, which
/// replaces `path` only when everything succeeded. On error nothing is left behind.
///
/// # Errors
/// [`FileError::Io`] for any failure (of `write` too).
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), FileError> {
    let io_error = |source| FileError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut builder = tempfile::Builder::new();
    builder.prefix(".estim-").suffix(".tmp");
    // A finished file gets ordinary permissions (tempfile's default is owner-only).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    let temp = builder.tempfile_in(&dir).map_err(io_error)?;
    {
        let mut w = BufWriter::with_capacity(1 << 16, temp.as_file());
        write(&mut w).map_err(io_error)?;
        w.flush().map_err(io_error)?;
    }
    temp.as_file().sync_all().map_err(io_error)?;
    temp.persist(path).map_err(|e| io_error(e.error))?;
    Ok(())
}

/// Rows handed to the writer of [`write_rows_atomic`], in batches.
const BATCH: usize = 1024;

/// What the producer of [`write_rows_atomic`] sends its writer.
enum Batch<R> {
    /// Rows to write, in order.
    Rows(Vec<R>),
    /// Everything was produced: keep the file.
    Commit,
}

/// Where the producer of [`write_rows_atomic`] puts its rows: [`push`](Self::push) one at a
/// time; they are written, in order, by a thread of their own.
pub struct RowSink<R> {
    path: PathBuf,
    batch: Vec<R>,
    full: std::sync::mpsc::SyncSender<Batch<R>>,
    empty: std::sync::mpsc::Receiver<Vec<R>>,
    /// A send failed: the writer stopped on an error of its own.
    writer_stopped: bool,
}

impl<R> std::fmt::Debug for RowSink<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RowSink")
            .field("path", &self.path)
            .field("pending", &self.batch.len())
            .finish_non_exhaustive()
    }
}

impl<R> RowSink<R> {
    /// Queues `row` for writing.
    ///
    /// # Errors
    /// [`FileError::Io`] if the writer has stopped on an error (a full disk, say);
    /// [`write_rows_atomic`] then returns the writer's own error.
    pub fn push(&mut self, row: R) -> Result<(), FileError> {
        self.batch.push(row);
        if self.batch.len() >= BATCH {
            self.send()?;
        }
        Ok(())
    }

    fn send(&mut self) -> Result<(), FileError> {
        let next = self
            .empty
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(BATCH));
        let rows = std::mem::replace(&mut self.batch, next);
        self.full.send(Batch::Rows(rows)).map_err(|_| {
            self.writer_stopped = true;
            FileError::Io {
                path: self.path.clone(),
                source: io::Error::other("the writer stopped"),
            }
        })
    }
}

/// Streams rows into `path` atomically (the guide's [rules for recorded data][]): `produce` pushes
/// rows into a [`RowSink`] while a second thread formats them with `write_row` under `header` into
/// a temporary file beside `path` ([`write_atomic`]), which replaces `path` only if `produce`
/// returns `Ok` and every write succeeded. Memory is a few batches of rows, whatever their
/// number; reading and filtering run beside the formatting and writing, on two cores.
///
/// ```
/// use estim_nav::files::{self, OutputRow, FileError};
/// # fn main() -> Result<(), FileError> {
/// let dir = tempfile::tempdir().expect("a temporary directory");
/// let path = dir.path().join("out.csv");
/// files::write_rows_atomic(&path, files::OUTPUT_HEADER, files::write_output_row, |sink| {
///     for k in 0..3 {
///         let t = k as f64 * 0.01;
///         sink.push(OutputRow { t, p: t, v: 1.0, b: 0.0, sigma: None })?;
///     }
///     Ok::<(), FileError>(())
/// })?;
/// let text = std::fs::read_to_string(&path).expect("written");
/// assert_eq!(text, "t,p,v,b,sigma_p,sigma_v,sigma_b\n0.0,0.0,1.0,0.0,,,\n\
///                   0.01,0.01,1.0,0.0,,,\n0.02,0.02,1.0,0.0,,,\n");
/// # Ok(())
/// # }
/// ```
///
/// # Errors
/// `produce`'s error (nothing is left at `path`), or the writer's [`FileError::Io`].
///
/// [rules for recorded data]: estim_core::guide::recorded_data#rules-for-every-reader-and-writer
pub fn write_rows_atomic<R, E>(
    path: &Path,
    header: &str,
    write_row: impl Fn(&mut dyn Write, &R) -> io::Result<()> + Send,
    produce: impl FnOnce(&mut RowSink<R>) -> Result<(), E>,
) -> Result<(), E>
where
    R: Send,
    E: From<FileError>,
{
    use std::sync::mpsc::sync_channel;
    let (full, batches) = sync_channel::<Batch<R>>(4);
    let (recycle, empty) = sync_channel::<Vec<R>>(8);
    std::thread::scope(|scope| {
        let writer = scope.spawn(move || {
            write_atomic(path, |w| {
                w.write_all(header.as_bytes())?;
                w.write_all(b"\n")?;
                for batch in batches {
                    match batch {
                        Batch::Rows(mut rows) => {
                            for row in &rows {
                                write_row(w, row)?;
                            }
                            rows.clear();
                            // A full recycling queue drops the buffer.
                            let _ = recycle.try_send(rows);
                        }
                        Batch::Commit => return Ok(()),
                    }
                }
                // The producer stopped without committing: discard the file.
                Err(io::Error::other("not committed"))
            })
        });
        let mut sink = RowSink {
            path: path.to_path_buf(),
            batch: Vec::with_capacity(BATCH),
            full,
            empty,
            writer_stopped: false,
        };
        let produced = produce(&mut sink).and_then(|()| {
            if !sink.batch.is_empty() {
                sink.send()?;
            }
            sink.full.send(Batch::Commit).map_err(|_| {
                sink.writer_stopped = true;
                FileError::Io {
                    path: path.to_path_buf(),
                    source: io::Error::other("the writer stopped"),
                }
            })?;
            Ok(())
        });
        let writer_stopped = sink.writer_stopped;
        drop(sink);
        let written = writer.join().unwrap_or_else(|_| {
            Err(FileError::Io {
                path: path.to_path_buf(),
                source: io::Error::other("the writer thread panicked"),
            })
        });
        match produced {
            // The producer's error, unless it only reports that the writer stopped.
            Err(e) if !writer_stopped => Err(e),
            _ => written.map_err(E::from),
        }
    })
}

/// Reads ahead on a second thread (the guide's [rules for recorded data][], the reading half of
/// [`write_rows_atomic`]): `source` (a reader such as [`Records`] or
/// [`files3d::ImuReader`](crate::files3d::ImuReader)) runs on its own thread, in batches of
/// rows passed over a bounded channel, while `consume` takes its items in order on this
/// one. Parsing then runs beside the filtering: memory is a few batches whatever the
/// length, and the items are those of `source`, errors included, in its order. When
/// `consume` returns early the reader stops at its next batch.
///
/// ```
/// use estim_nav::files;
/// let squares: Vec<u64> = files::read_ahead((0..5000u64).map(|k| k * k), |items| items.collect());
/// assert_eq!(squares.len(), 5000);
/// assert_eq!(squares[4999], 4999 * 4999);
/// // Stopping early is fine: the reader thread ends too.
/// let first = files::read_ahead(0..u64::MAX, |items| items.take(3).sum::<u64>());
/// assert_eq!(first, 3);
/// ```
///
/// [rules for recorded data]: estim_core::guide::recorded_data#rules-for-every-reader-and-writer
pub fn read_ahead<I, R>(
    source: I,
    consume: impl FnOnce(&mut dyn Iterator<Item = I::Item>) -> R,
) -> R
where
    I: Iterator + Send,
    I::Item: Send,
{
    use std::sync::mpsc::sync_channel;
    let (full, batches) = sync_channel::<Vec<I::Item>>(4);
    let (recycle, empty) = sync_channel::<Vec<I::Item>>(8);
    std::thread::scope(|scope| {
        scope.spawn(move || {
            let mut source = source;
            loop {
                let mut batch = empty
                    .try_recv()
                    .unwrap_or_else(|_| Vec::with_capacity(BATCH));
                batch.extend(source.by_ref().take(BATCH));
                let last = batch.len() < BATCH;
                if batch.is_empty() || full.send(batch).is_err() || last {
                    return;
                }
            }
        });
        let mut items = Ahead {
            batches: &batches,
            recycle,
            current: Vec::new(),
        };
        let result = consume(&mut items);
        // Dropping the receiver makes the reader's next send fail, so the scope can join it.
        drop(items);
        drop(batches);
        result
    })
}

/// The consuming end of [`read_ahead`]: the current batch, reversed so that its next item
/// is popped from the end, and the queue its emptied buffers go back by.
struct Ahead<'a, T> {
    batches: &'a std::sync::mpsc::Receiver<Vec<T>>,
    recycle: std::sync::mpsc::SyncSender<Vec<T>>,
    current: Vec<T>,
}

impl<T> Iterator for Ahead<'_, T> {
    type Item = T;

    fn next(&mut self) -> Option<T> {
        if let Some(item) = self.current.pop() {
            return Some(item);
        }
        let mut batch = self.batches.recv().ok()?;
        batch.reverse();
        let emptied = std::mem::replace(&mut self.current, batch);
        // A full recycling queue drops the buffer.
        let _ = self.recycle.try_send(emptied);
        self.current.pop()
    }
}

/// Writes one input row (`t,accel,pos`, the guide's [1-D files][]) in the shortest round-trip form.
///
/// # Errors
/// Any error of `w`.
///
/// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
pub fn write_input_row(w: &mut dyn Write, r: &InputRow) -> io::Result<()> {
    write_fields(w, &[Some(r.t), Some(r.accel), r.pos])
}

/// Writes one truth row (`t,p,v,a,b`) in the shortest round-trip form.
///
/// # Errors
/// Any error of `w`.
pub fn write_truth_row(w: &mut dyn Write, r: &TruthRow) -> io::Result<()> {
    write_fields(w, &[Some(r.t), Some(r.p), Some(r.v), Some(r.a), Some(r.b)])
}

/// The header line of an input file (the guide's [1-D files][]).
///
/// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
pub const INPUT_HEADER: &str = "t,accel,pos";

/// The header line of a truth file.
pub const TRUTH_HEADER: &str = "t,p,v,a,b";

/// Writes an input file (`t,accel,pos`), atomically. Numbers are written in the shortest
/// round-trip form (zmij), so reading them back gives the same `f64` bits.
///
/// # Errors
/// [`FileError::Io`].
pub fn write_input(path: &Path, rows: &[InputRow]) -> Result<(), FileError> {
    write_atomic(path, |w| {
        writeln!(w, "{INPUT_HEADER}")?;
        rows.iter().try_for_each(|r| write_input_row(w, r))
    })
}

/// Writes a truth file (`t,p,v,a,b`), atomically.
///
/// # Errors
/// [`FileError::Io`].
pub fn write_truth(path: &Path, rows: &[TruthRow]) -> Result<(), FileError> {
    write_atomic(path, |w| {
        writeln!(w, "{TRUTH_HEADER}")?;
        rows.iter().try_for_each(|r| write_truth_row(w, r))
    })
}

/// Writes an output file (`t,p,v,b,sigma_p,sigma_v,sigma_b`, the guide's [1-D files][]),
/// atomically; the σ columns are empty where there is no filter.
///
/// # Errors
/// [`FileError::Io`].
///
/// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
pub fn write_output(path: &Path, rows: &[OutputRow]) -> Result<(), FileError> {
    write_atomic(path, |w| {
        writeln!(w, "{OUTPUT_HEADER}")?;
        rows.iter().try_for_each(|r| write_output_row(w, r))
    })
}

/// The header line of an output file (the guide's [1-D files][]).
///
/// [1-D files]: estim_core::guide::recorded_data#the-1-d-files
pub const OUTPUT_HEADER: &str = "t,p,v,b,sigma_p,sigma_v,sigma_b";

/// Writes one output row (after [`OUTPUT_HEADER`]), numbers in the shortest form that reads
/// back to the same `f64` (`0.01`, `1.0`, `1e-7`), empty σ where there is no filter:
/// what [`write_output`] writes per row, for writers that stream.
///
/// # Errors
/// Any error of `w`.
pub fn write_output_row(w: &mut dyn Write, r: &OutputRow) -> io::Result<()> {
    let [sp, sv, sb] = r.sigma.map_or([None; 3], |s| s.map(Some));
    write_fields(w, &[Some(r.t), Some(r.p), Some(r.v), Some(r.b), sp, sv, sb])
}

/// Writes one CSV row of numbers, each in the shortest form that reads back to the same
/// `f64` (zmij, the Schubfach/xjb shortest round trip: `0.01`, `1.0`, `1e-7`, `1.5e+300`),
/// `None` as an empty field: the one number writer of every recorded-data file (the guide's
/// [rules for recorded data][]), for rows of any width. The row is formatted on the stack and
/// handed to `w` in as few writes as its width allows (one for up to 20 numbers).
///
/// # Errors
/// [`io::ErrorKind::InvalidData`] for a NaN or infinite number (nothing of the row is
/// written after the field before it; a file being written atomically is then discarded);
/// any error of `w`.
///
/// [rules for recorded data]: estim_core::guide::recorded_data#rules-for-every-reader-and-writer
pub fn write_fields(w: &mut dyn Write, fields: &[Option<f64>]) -> io::Result<()> {
    // At most 24 bytes a number (`-2.2250738585072014e-308`), and a separator.
    const ROOM: usize = 25;
    let mut line = [0u8; 20 * ROOM];
    let mut len = 0;
    let mut numbers = zmij::Buffer::new();
    for (i, x) in fields.iter().enumerate() {
        if len + ROOM + 1 > line.len() {
            w.write_all(&line[..len])?;
            len = 0;
        }
        if i > 0 {
            line[len] = b',';
            len += 1;
        }
        if let Some(x) = x {
            if !x.is_finite() {
                // guide/recorded_data.md#rules-for-every-reader-and-writer: never NaN or inf in a
                // file; whatever produced it should have refused first.
                return Err(io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("field {} of a row is {x}, not a finite number", i + 1),
                ));
            }
            let text = numbers.format(*x).as_bytes();
            let end = (len + text.len()).min(line.len());
            line[len..end].copy_from_slice(&text[..end - len]);
            len = end;
        }
    }
    if len == line.len() {
        w.write_all(&line[..len])?;
        len = 0;
    }
    line[len] = b'\n';
    w.write_all(&line[..=len])
}
