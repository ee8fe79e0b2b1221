//! The CSV files of SPEC.md §5.7: reading a recording with every problem reported by line,
//! and writing files atomically (a temporary file renamed on success, so nothing is ever
//! half-written).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// One input row: an accelerometer sample and an optional position fix (SPEC.md §5.7).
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

/// One output row: `t,p,v,b,sigma_p,sigma_v,sigma_b` (SPEC.md §5.7).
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
    #[error("missing column {0:?} (the header must name t, accel and pos)")]
    MissingColumn(&'static str),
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

/// The tolerance on the time step of an input file, s (SPEC.md §5.7).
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

/// A reader that counts the physical line breaks of what passes through it.
struct Counting<R> {
    inner: R,
    breaks: std::rc::Rc<std::cell::RefCell<LineBreaks>>,
}

impl<R: io::Read> io::Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.breaks.borrow_mut().scan(&buf[..n]);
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
fn malformed(path: &Path, breaks: &std::cell::RefCell<LineBreaks>, e: csv::Error) -> FileError {
    match e.kind() {
        csv::ErrorKind::Io(_) => FileError::Io {
            path: path.to_path_buf(),
            source: io::Error::other(e.to_string()),
        },
        _ => FileError::Invalid {
            path: path.to_path_buf(),
            line: e
                .position()
                .map_or(1, |p| breaks.borrow_mut().line_at(p.byte())),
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

/// Reads an input file (SPEC.md §5.7): a header naming at least `t`, `accel` and `pos` (in
/// any order; other columns are ignored), then one row per accelerometer sample with times
/// strictly increasing and spaced by $1/F_s$ within [`TIME_STEP_TOLERANCE`]; `pos` empty
/// where there is no fix. Every row has exactly the header's number of fields.
///
/// # Errors
/// [`FileError::Io`] if the file cannot be read; [`FileError::Invalid`] naming the line and
/// the [`Problem`] otherwise.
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

/// A streaming reader of an input file (SPEC.md §5.7, §9): the header is read by
/// [`open`](Self::open), then each row, checked, as the iterator's next item with its
/// physical line — memory independent of the file's length. Lines are counted in the bytes
/// themselves: `\n`, `\r\n` and a lone `\r` each end a line, a blank line counts, and a
/// record with a quoted field spanning lines is at the line where it starts. Every row has
/// exactly the header's number of fields. After the first error the iterator ends.
pub struct InputReader {
    path: PathBuf,
    records: csv::Reader<Counting<io::BufReader<File>>>,
    /// The record buffer, reused row after row (no allocation per row).
    record: csv::StringRecord,
    breaks: std::rc::Rc<std::cell::RefCell<LineBreaks>>,
    columns: (usize, usize, usize),
    width: usize,
    header_line: u64,
    expected_dt: f64,
    previous: Option<f64>,
    rows: u64,
    done: bool,
}

impl std::fmt::Debug for InputReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InputReader")
            .field("path", &self.path)
            .field("rows", &self.rows)
            .finish_non_exhaustive()
    }
}

impl InputReader {
    /// Opens `path` and reads its header (the columns `t`, `accel`, `pos` in any order,
    /// other columns ignored); rows are to be spaced by $1/F_s$ = `1/fs`.
    ///
    /// # Errors
    /// [`FileError::Io`] if the file cannot be read; [`FileError::Invalid`] for an empty
    /// file, a malformed header or a missing column.
    pub fn open(path: &Path, fs: f64) -> Result<Self, FileError> {
        let file = File::open(path).map_err(|source| FileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let breaks = std::rc::Rc::new(std::cell::RefCell::new(LineBreaks::default()));
        let counting = Counting {
            inner: io::BufReader::new(file),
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
            .map_or(1, |p| breaks.borrow_mut().line_at(p.byte()));
        let column = |name: &'static str| {
            header
                .iter()
                .position(|h| trimmed(h) == name)
                .ok_or_else(|| invalid(header_line, Problem::MissingColumn(name)))
        };
        let columns = (column("t")?, column("accel")?, column("pos")?);
        Ok(Self {
            path: path.to_path_buf(),
            width: header.len(),
            records,
            record: csv::StringRecord::new(),
            breaks,
            columns,
            header_line,
            expected_dt: 1.0 / fs,
            previous: None,
            rows: 0,
            done: false,
        })
    }

    fn invalid(&self, line: u64, problem: Problem) -> FileError {
        FileError::Invalid {
            path: self.path.clone(),
            line,
            problem,
        }
    }

    fn malformed(&self, e: csv::Error) -> FileError {
        malformed(&self.path, &self.breaks, e)
    }

    /// The next row and its line, or `None` at the end of the file (an error if the file
    /// had no row at all).
    fn next_row(&mut self) -> Option<Result<(u64, InputRow), FileError>> {
        loop {
            match self.records.read_record(&mut self.record) {
                Ok(false) if self.rows == 0 => {
                    return Some(Err(self.invalid(self.header_line + 1, Problem::NoRows)));
                }
                Ok(false) => return None,
                Err(e) => return Some(Err(self.malformed(e))),
                Ok(true) => {}
            }
            let record = &self.record;
            let line = record
                .position()
                .map_or(0, |p| self.breaks.borrow_mut().line_at(p.byte()));
            if record.len() == 1 && record.get(0).map(trimmed) == Some("") {
                continue; // a blank line
            }
            let check = RowCheck {
                path: &self.path,
                columns: self.columns,
                width: self.width,
                expected_dt: self.expected_dt,
            };
            let row = match check.row(record, line, self.previous) {
                Ok(row) => row,
                Err(e) => return Some(Err(e)),
            };
            self.previous = Some(row.t);
            self.rows += 1;
            return Some(Ok((line, row)));
        }
    }
}

/// What a row is checked against: the header's columns and width and the time grid.
struct RowCheck<'a> {
    path: &'a Path,
    columns: (usize, usize, usize),
    width: usize,
    expected_dt: f64,
}

impl RowCheck<'_> {
    /// Checks and converts one record at `line`, the row before it at time `previous`.
    fn row(
        &self,
        record: &csv::StringRecord,
        line: u64,
        previous: Option<f64>,
    ) -> Result<InputRow, FileError> {
        let invalid = |line: u64, problem: Problem| FileError::Invalid {
            path: self.path.to_path_buf(),
            line,
            problem,
        };
        let width = self.width;
        if record.len() != width {
            let (expected, found) = (width, record.len());
            let problem = if found < width {
                Problem::ShortRow { expected, found }
            } else {
                Problem::LongRow { expected, found }
            };
            return Err(invalid(line, problem));
        }
        let (ct, ca, cp) = self.columns;
        let expected_dt = self.expected_dt;
        let field = |index: usize, name: &'static str| -> Result<Option<f64>, FileError> {
            let text = trimmed(record.get(index).unwrap_or(""));
            if text.is_empty() {
                return Ok(None);
            }
            let value: f64 = text.parse().map_err(|_| {
                invalid(
                    line,
                    Problem::Unparsable {
                        column: name,
                        text: text.to_string(),
                    },
                )
            })?;
            if value.is_finite() {
                Ok(Some(value))
            } else {
                Err(invalid(
                    line,
                    Problem::NonFinite {
                        column: name,
                        text: text.to_string(),
                    },
                ))
            }
        };
        let required = |index, name| {
            field(index, name)?.ok_or_else(|| invalid(line, Problem::EmptyField(name)))
        };
        let t = required(ct, "t")?;
        let accel = required(ca, "accel")?;
        let pos = field(cp, "pos")?;
        if let Some(prev) = previous {
            if t <= prev {
                return Err(invalid(line, Problem::NotIncreasing { previous: prev, t }));
            }
            let step = t - prev;
            if (step - expected_dt).abs() > TIME_STEP_TOLERANCE {
                return Err(invalid(
                    line,
                    Problem::Uneven {
                        expected: expected_dt,
                        step,
                    },
                ));
            }
        }
        Ok(InputRow { t, accel, pos })
    }
}

impl Iterator for InputReader {
    type Item = Result<(u64, InputRow), FileError>;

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
        let mut w = BufWriter::new(temp.as_file());
        write(&mut w).map_err(io_error)?;
        w.flush().map_err(io_error)?;
    }
    temp.as_file().sync_all().map_err(io_error)?;
    temp.persist(path).map_err(|e| io_error(e.error))?;
    Ok(())
}

/// Writes an input file (`t,accel,pos`), atomically. Numbers are written in the shortest
/// round-trip form (ryu), so reading them back gives the same `f64` bits.
///
/// # Errors
/// [`FileError::Io`].
pub fn write_input(path: &Path, rows: &[InputRow]) -> Result<(), FileError> {
    write_atomic(path, |w| {
        writeln!(w, "t,accel,pos")?;
        for r in rows {
            write_fields(w, &[Some(r.t), Some(r.accel), r.pos])?;
        }
        Ok(())
    })
}

/// Writes a truth file (`t,p,v,a,b`), atomically.
///
/// # Errors
/// [`FileError::Io`].
pub fn write_truth(path: &Path, rows: &[TruthRow]) -> Result<(), FileError> {
    write_atomic(path, |w| {
        writeln!(w, "t,p,v,a,b")?;
        for r in rows {
            write_fields(w, &[Some(r.t), Some(r.p), Some(r.v), Some(r.a), Some(r.b)])?;
        }
        Ok(())
    })
}

/// Writes an output file (`t,p,v,b,sigma_p,sigma_v,sigma_b`, SPEC.md §5.7), atomically; the
/// σ columns are empty where there is no filter.
///
/// # Errors
/// [`FileError::Io`].
pub fn write_output(path: &Path, rows: &[OutputRow]) -> Result<(), FileError> {
    write_atomic(path, |w| {
        writeln!(w, "{OUTPUT_HEADER}")?;
        for r in rows {
            write_output_row(w, r)?;
        }
        Ok(())
    })
}

/// The header line of an output file (SPEC.md §5.7).
pub const OUTPUT_HEADER: &str = "t,p,v,b,sigma_p,sigma_v,sigma_b";

/// Writes one output row (after [`OUTPUT_HEADER`]), numbers in the shortest form that reads
/// back to the same `f64` (ryu: `0.01`, `1.0`, `1e-7`), empty σ where there is no filter:
/// what [`write_output`] writes per row, for writers that stream.
///
/// # Errors
/// Any error of `w`.
pub fn write_output_row(w: &mut dyn Write, r: &OutputRow) -> io::Result<()> {
    let [sp, sv, sb] = r.sigma.map_or([None; 3], |s| s.map(Some));
    write_fields(w, &[Some(r.t), Some(r.p), Some(r.v), Some(r.b), sp, sv, sb])
}

/// One CSV row of numbers, each in the shortest form that reads back to the same `f64`
/// (ryu), `None` as an empty field: the one number writer of every file here.
fn write_fields(w: &mut dyn Write, fields: &[Option<f64>]) -> io::Result<()> {
    let mut numbers = ryu::Buffer::new();
    for (i, x) in fields.iter().enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        if let Some(x) = x {
            w.write_all(numbers.format(*x).as_bytes())?;
        }
    }
    w.write_all(b"\n")
}
