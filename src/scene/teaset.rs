//! Martin Newell's tea-set patch format (Kouhia's 1991 "teaset" distribution):
//! line 1 the patch count N; N lines of 16 comma-separated 1-based vertex indices (a
//! row-major 4×4 Bézier control net); the vertex count M; M lines `x,y,z`.
//!
//! A pre-split teapot is 13 MB of text (32 768 patches, 295 297 shared
//! vertices), and reading it is whole-process time that the patch-count scaling
//! curve counts (docs/benchmarks.md, "Scaling"). So the file is read 64 KiB at a
//! time (no 13 MB buffer to fault in) and each line is parsed where it lies in that
//! buffer, in one pass over its bytes: `fast_float2`'s partial parser (Lemire,
//! "Number parsing at a gigabyte per second", 2021) finds where a number ends as
//! it converts it, so there is no search for the line's end, no split into
//! fields and no UTF-8 check first (what it takes is ASCII). That fast path
//! takes the usual line (ASCII numbers, commas, spaces or tabs); any other line
//! — blank, other white space, a malformed one — is cut out, checked as UTF-8,
//! trimmed and read field by field, which accepts what `str::parse` accepts and
//! words the errors.

use std::io::Read;
use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result};
use crate::geometry::bicubic::BezierPatch;

/// Reads a teaset patch file into Bézier patches (object space).
///
/// Called on a rayon pool of more than one thread (the CLI loads the scene on
/// a pool of `--threads` workers), a file of [`PARALLEL_MIN`] bytes or more is
/// read and parsed by all of them at once ([`parse_parallel`]); otherwise, and
/// whenever that meets a line it does not take, it is read on the calling
/// thread as one stream, which words any error.
pub fn load_teaset(path: &Path) -> Result<Vec<BezierPatch>> {
    let (file, len) = super::input::open_regular(path)?;
    super::input::check_text_size(path, len)?;
    #[cfg(unix)]
    if len >= PARALLEL_MIN && crate::pool::on_pool() {
        if let Some(patches) = parse_parallel(&file, len) {
            return Ok(patches);
        }
    }
    // Bounded even if the file grows while it is read (checked at the end).
    let file = file.take(super::input::MAX_TEXT_BYTES + 1);
    let mut lines = Lines::new(file);
    let patches = parse_lines(path, &mut lines, len as usize)?;
    if lines.bytes_read() > super::input::MAX_TEXT_BYTES {
        return Err(super::input::grew_error(path));
    }
    Ok(patches)
}

/// Parses teaset text (`path` names it in errors).
pub fn parse_teaset(path: &Path, text: &str) -> Result<Vec<BezierPatch>> {
    parse_lines(path, &mut Lines::new(text.as_bytes()), text.len())
}

/// Bytes read at a time.
const CHUNK: usize = 1 << 16;

/// A stream's lines, parsed where they lie in its buffer.
struct Lines<R> {
    r: R,
    buf: Vec<u8>,
    /// Unread bytes are `buf[pos..filled]`, of which `buf[pos..end]` are whole
    /// lines (`end` is just past a newline, or `filled` at the end of the input).
    pos: usize,
    end: usize,
    filled: usize,
    eof: bool,
    /// File offset of `buf[0]`.
    base: u64,
    /// Lines taken so far.
    line: usize,
}

impl<R: Read> Lines<R> {
    fn new(r: R) -> Self {
        Lines {
            r,
            buf: Vec::new(),
            pos: 0,
            end: 0,
            filled: 0,
            eof: false,
            base: 0,
            line: 0,
        }
    }

    fn bytes_read(&self) -> u64 {
        self.base + self.filled as u64
    }

    /// Makes sure a whole line is waiting at `pos`; `false` at the end of the
    /// input.
    fn fill(&mut self, path: &Path) -> Result<bool> {
        if self.pos < self.end {
            return Ok(true);
        }
        // The partial line left over goes to the front.
        self.buf.copy_within(self.pos..self.filled, 0);
        self.base += self.pos as u64;
        self.filled -= self.pos;
        (self.pos, self.end) = (0, 0);
        let mut searched = 0;
        loop {
            let new = &self.buf[searched..self.filled];
            if let Some(i) = new.iter().rposition(|&b| b == b'\n') {
                self.end = searched + i + 1;
                return Ok(true);
            }
            if self.eof {
                self.end = self.filled;
                return Ok(self.filled > 0);
            }
            // A line longer than the buffer grows it.
            if self.buf.len() - self.filled < CHUNK {
                self.buf.resize(self.filled + CHUNK, 0);
            }
            searched = self.filled;
            match self.r.read(&mut self.buf[self.filled..]) {
                Ok(0) => self.eof = true,
                Ok(n) => self.filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(Error::io(path, e)),
            }
        }
    }

    /// The whole lines waiting (after [`fill`](Self::fill)).
    fn rest(&self) -> &[u8] {
        &self.buf[self.pos..self.end]
    }

    /// Takes the line of `n` bytes (its newline included) at `pos`.
    fn take(&mut self, n: usize) {
        self.pos += n;
        self.line += 1;
    }

    /// The next non-blank line, trimmed, through `f` (which gets its number);
    /// `None` at the end of the input.
    fn next_text<T>(
        &mut self,
        path: &Path,
        f: impl FnOnce(usize, &str) -> Result<T>,
    ) -> Result<Option<T>> {
        loop {
            if !self.fill(path)? {
                return Ok(None);
            }
            let rest = self.rest();
            let n = rest
                .iter()
                .position(|&b| b == b'\n')
                .map_or(rest.len(), |i| i + 1);
            let line = self.line + 1;
            let text = std::str::from_utf8(&rest[..n]).map_err(|e| {
                let at = self.base + (self.pos + e.valid_up_to()) as u64;
                Error::input(
                    path,
                    line,
                    format!("invalid UTF-8 (byte {at} of the file); text files must be UTF-8"),
                )
            })?;
            let text = text.trim();
            if text.is_empty() {
                self.take(n);
                continue;
            }
            let v = f(line, text)?;
            self.take(n);
            return Ok(Some(v));
        }
    }

    /// The next non-blank line through `fast` (the usual line: its value and
    /// length, newline included) or else `slow` (any line, trimmed, with its
    /// number), and the line's number. At the end of the input, an error at
    /// the last line saying `what` was expected.
    fn next_data<T>(
        &mut self,
        path: &Path,
        what: &str,
        fast: impl Fn(&[u8]) -> Option<(T, usize)>,
        slow: impl FnOnce(usize, &str) -> Result<T>,
    ) -> Result<(usize, T)> {
        if self.fill(path)? {
            if let Some((v, n)) = fast(self.rest()) {
                self.take(n);
                return Ok((self.line, v));
            }
        }
        let got = self.next_text(path, |line, s| Ok((line, slow(line, s)?)))?;
        got.ok_or_else(|| {
            Error::input(
                path,
                self.line.max(1),
                format!("unexpected end of file: expected {what}"),
            )
        })
    }
}

/// Parses the lines of a teaset file (`len`: its size in bytes, which bounds
/// what a count may reserve).
fn parse_lines<R: Read>(path: &Path, lines: &mut Lines<R>, len: usize) -> Result<Vec<BezierPatch>> {
    let count = |what: &'static str| {
        move |line: usize, s: &str| -> Result<usize> {
            s.parse::<usize>()
                .ok()
                .filter(|&n| n > 0 && n < 1 << 24)
                .ok_or_else(|| {
                    Error::input(
                        path,
                        line,
                        format!("expected the {what} count, got \"{s}\""),
                    )
                })
        }
    };
    let no_fast = |_: &[u8]| None;
    let (_, n) = lines.next_data(path, "the patch count", no_fast, count("patch"))?;
    // Never trust a count: reserve no more than the text can hold (a patch line has
    // at least 31 bytes, a vertex line 6), so a 2-line file saying 16 777 215
    // reserves nothing like 2 GB.
    let mut nets = Vec::with_capacity(n.min(len / 31 + 1));
    for _ in 0..n {
        let slow = |line, s: &str| slow_indices(path, line, s);
        let got = lines.next_data(path, "a patch line of 16 indices", fast_indices, slow)?;
        nets.push(got);
    }
    let (_, m) = lines.next_data(path, "the vertex count", no_fast, count("vertex"))?;
    let mut verts = Vec::with_capacity(m.min(len / 6 + 1));
    for _ in 0..m {
        let slow = |line, s: &str| slow_vertex(path, line, s);
        let (_, c) = lines.next_data(path, "a vertex line x,y,z", fast_vertex, slow)?;
        verts.push(Vec3::from_array(c));
    }
    let after = |line, s: &str| -> Result<()> {
        Err(Error::input(
            path,
            line,
            format!("unexpected text after the last vertex: \"{s}\""),
        ))
    };
    lines.next_text(path, after)?;
    nets.iter()
        .map(|(line, net)| {
            let mut cp = [Vec3::ZERO; 16];
            for (k, &i) in net.iter().enumerate() {
                cp[k] = *verts.get(i - 1).ok_or_else(|| {
                    Error::input(
                        path,
                        *line,
                        format!("vertex index {i} is beyond the {m} vertices"),
                    )
                })?;
            }
            Ok(BezierPatch { cp })
        })
        .collect()
}

/// The usual file — a count line, N fast patch lines, a count line, M fast
/// vertex lines, nothing after them (a final newline or not) — read and parsed
/// on the current rayon pool (Unix: positioned reads of one open file). The
/// file is cut into byte ranges, one piece each; a piece streams its range
/// (64 KiB at a time, as [`Lines`] does) and parses the lines that *start* in
/// it (the first line of a later piece starts after the first newline at or
/// past its range's first byte less one), each by [`fast_indices`],
/// [`fast_count`] or [`fast_vertex`]. The pieces are joined in order and the
/// whole must be that sequence with matching counts, so the patches are those
/// [`parse_lines`] reads. `None` for any other file (a blank or unusual line, a
/// count that does not match, an index beyond the vertices, a read error, a
/// file that grew past [`super::input::MAX_TEXT_BYTES`]), which [`parse_lines`]
/// then reads, and words the error for.
#[cfg(unix)]
fn parse_parallel(file: &std::fs::File, len: u64) -> Option<Vec<BezierPatch>> {
    use rayon::prelude::*;
    // Several pieces a thread, so that work stealing evens out the slower
    // patch lines (all in the first pieces).
    let pieces = rayon::current_num_threads() as u64 * 8;
    let cuts: Vec<u64> = (0..=pieces).map(|k| len * k / pieces).collect();
    let parts: Vec<Piece> = cuts
        .par_windows(2)
        .enumerate()
        .map(|(k, w)| {
            // The last piece reads to the end of the file, however long it is now.
            let end = if k as u64 + 1 == pieces {
                u64::MAX
            } else {
                w[1]
            };
            parse_piece(file, w[0], end, (w[1] - w[0]) as usize)
        })
        .collect::<Option<_>>()?;
    // The pieces' line kinds, joined: C N^n C V^m.
    let mut runs: Vec<(Kind, usize)> = Vec::with_capacity(4);
    for (kind, n) in parts.iter().flat_map(|p| p.runs.iter().copied()) {
        match runs.last_mut() {
            Some((k, m)) if *k == kind && kind != Kind::Count => *m += n,
            _ => runs.push((kind, n)),
        }
    }
    let counts: Vec<usize> = parts
        .iter()
        .flat_map(|p| p.counts.iter().copied())
        .collect();
    let [(Kind::Count, 1), (Kind::Net, n), (Kind::Count, 1), (Kind::Vertex, m)] = runs[..] else {
        return None;
    };
    if counts != [n, m] {
        return None;
    }
    // Vertex i (0-based) is in the piece whose first vertex is the last at or
    // before it (the pieces' vertices are not copied into one array).
    let first = starts(parts.iter().map(|p| p.verts.len()));
    let vertex = |i: usize| -> Option<Vec3> {
        let k = first.partition_point(|&f| f <= i) - 1;
        parts[k]
            .verts
            .get(i - first[k])
            .map(|&v| Vec3::from_array(v))
    };
    // Patch k is net k − first_net[j] of the piece j whose first net is the
    // last at or before k. The collect is indexed, so each patch is written in
    // its place (an `Option` collect is not: it gathered per-thread lists and
    // then copied the 6 MB of a 32 768-patch file into one vector); a bad index
    // is flagged instead.
    let first_net = starts(parts.iter().map(|p| p.nets.len()));
    let bad = std::sync::atomic::AtomicBool::new(false);
    let patches: Vec<BezierPatch> = (0..n)
        .into_par_iter()
        .map(|k| {
            let j = first_net.partition_point(|&f| f <= k) - 1;
            let mut cp = [Vec3::ZERO; 16];
            let got = parts[j].nets.get(k - first_net[j]).and_then(|net| {
                for (c, &i) in cp.iter_mut().zip(net) {
                    *c = vertex((i as usize).checked_sub(1)?)?;
                }
                Some(())
            });
            if got.is_none() {
                bad.store(true, std::sync::atomic::Ordering::Relaxed);
            }
            BezierPatch { cp }
        })
        .collect();
    (!bad.into_inner()).then_some(patches)
}

/// The running totals before each of `lens`: where each piece's values start.
fn starts(lens: impl Iterator<Item = usize>) -> Vec<usize> {
    lens.scan(0, |n, len| {
        let f = *n;
        *n += len;
        Some(f)
    })
    .collect()
}

/// Files at least this large are parsed in parallel (when on a pool): below
/// it, starting the parse on every thread gains nothing measurable.
const PARALLEL_MIN: u64 = 1 << 20;

/// What a line of the usual file is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Count,
    Net,
    Vertex,
}

/// The lines that start in one byte range of the file: the run lengths of
/// their kinds in order, and the values of each kind.
#[derive(Default)]
struct Piece {
    runs: Vec<(Kind, usize)>,
    counts: Vec<usize>,
    nets: Vec<[u32; 16]>,
    verts: Vec<[f32; 3]>,
}

/// [`std::io::Read`] of a file from an offset by positioned reads, so that
/// several pieces read one open file at once.
#[cfg(unix)]
struct ReadAt<'a> {
    file: &'a std::fs::File,
    at: u64,
}

#[cfg(unix)]
impl Read for ReadAt<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        use std::os::unix::fs::FileExt;
        let n = self.file.read_at(buf, self.at)?;
        self.at += n as u64;
        Ok(n)
    }
}

/// The lines of `file` that start in [`start`, `end`) (see [`parse_parallel`]),
/// a range of about `span` bytes; `None` if one is not a fast line, at a read
/// error, or past the size limit.
#[cfg(unix)]
fn parse_piece(file: &std::fs::File, start: u64, end: u64, span: usize) -> Option<Piece> {
    let from = start.saturating_sub(1);
    let mut lines = Lines::new(ReadAt { file, at: from });
    let path = Path::new("");
    if start > 0 {
        // Through the first newline at or after `start − 1`: the line there
        // belongs to the piece before (it started before `start`).
        if !lines.fill(path).ok()? {
            return Some(Piece::default());
        }
        let n = memchr::memchr(b'\n', lines.rest())? + 1;
        lines.take(n);
    }
    // Room for the lines a range of usual lines holds (a written patch line
    // has some 60–100 bytes, a vertex line 20–40), reserved and not touched:
    // only what is filled is faulted in, and the vectors seldom move.
    let mut p = Piece {
        nets: Vec::with_capacity(span / 64 + 1),
        verts: Vec::with_capacity(span / 20 + 1),
        ..Piece::default()
    };
    let mut last = Kind::Count;
    while from + lines.base + (lines.pos as u64) < end {
        if !lines.fill(path).ok()? {
            break;
        }
        if from + lines.bytes_read() > super::input::MAX_TEXT_BYTES {
            return None;
        }
        let rest = lines.rest();
        // The likely kind first: the one of the line before.
        let (kind, used) = match last {
            Kind::Vertex => None,
            _ => fast_indices(rest).and_then(|(net, n)| {
                // Kept in 4 bytes: a count is below 2^24, so a larger index is
                // an error, which the line reader words.
                let mut small = [0u32; 16];
                for (s, &i) in small.iter_mut().zip(&net) {
                    *s = u32::try_from(i).ok()?;
                }
                p.nets.push(small);
                Some((Kind::Net, n))
            }),
        }
        .or_else(|| {
            fast_vertex(rest).map(|(v, n)| {
                p.verts.push(v);
                (Kind::Vertex, n)
            })
        })
        .or_else(|| {
            fast_count(rest).map(|(c, n)| {
                p.counts.push(c);
                (Kind::Count, n)
            })
        })?;
        lines.take(used);
        match p.runs.last_mut() {
            Some((k, m)) if *k == kind && kind != Kind::Count => *m += 1,
            _ => p.runs.push((kind, 1)),
        }
        last = kind;
    }
    Some(p)
}

/// A count line at the start of `b` — decimal digits, then a newline or CR LF —
/// whose count is in 1 .. 2^24 ([`parse_lines`]'s range), and its length.
/// `None` for anything else.
fn fast_count(b: &[u8]) -> Option<(usize, usize)> {
    let digits = b.iter().take_while(|d| d.is_ascii_digit()).count();
    if digits == 0 || digits > 8 {
        return None;
    }
    let n = b[..digits]
        .iter()
        .fold(0usize, |n, &d| n * 10 + usize::from(d - b'0'));
    let next = match (b.get(digits), b.get(digits + 1)) {
        (Some(b'\n'), _) => digits + 1,
        (Some(b'\r'), Some(b'\n')) => digits + 2,
        _ => return None,
    };
    (n > 0 && n < 1 << 24).then_some((n, next))
}

/// Spaces and tabs from `i` on: where the next field starts.
#[inline]
fn skip_blanks(b: &[u8], mut i: usize) -> usize {
    while matches!(b.get(i), Some(b' ' | b'\t')) {
        i += 1;
    }
    i
}

/// After field `k` of `n` ending at `i`: the start of the next field (past its
/// comma), or, after the last, the start of the next line (past this one's
/// newline or CR LF; the input may also just end). `None` when neither follows.
#[inline]
fn after_field(b: &[u8], i: usize, k: usize, n: usize) -> Option<usize> {
    let i = skip_blanks(b, i);
    if k + 1 < n {
        return (b.get(i) == Some(&b',')).then_some(i + 1);
    }
    match (b.get(i), b.get(i + 1)) {
        (None, _) => Some(i),
        (Some(b'\n'), _) => Some(i + 1),
        (Some(b'\r'), Some(b'\n')) => Some(i + 2),
        _ => None,
    }
}

/// The usual patch line at the start of `b`: 16 decimal indices ≥ 1, commas,
/// spaces or tabs; the indices and the line's length. `None` for anything else
/// (left to [`slow_indices`]).
fn fast_indices(b: &[u8]) -> Option<([usize; 16], usize)> {
    let mut net = [0usize; 16];
    let mut i = 0;
    for (k, v) in net.iter_mut().enumerate() {
        i = skip_blanks(b, i);
        let start = i;
        while let Some(&d) = b.get(i).filter(|d| d.is_ascii_digit()) {
            *v = v.checked_mul(10)?.checked_add(usize::from(d - b'0'))?;
            i += 1;
        }
        if i == start || *v == 0 {
            return None;
        }
        i = after_field(b, i, k, 16)?;
    }
    Some((net, i))
}

/// The usual vertex line at the start of `b`: three finite decimal numbers,
/// commas, spaces or tabs; the numbers and the line's length. `None` for
/// anything else (left to [`slow_vertex`]). `fast_float2` rounds correctly, as
/// `str::parse` does, so the values are the same bits.
fn fast_vertex(b: &[u8]) -> Option<([f32; 3], usize)> {
    let mut c = [0f32; 3];
    let mut i = 0;
    for (k, v) in c.iter_mut().enumerate() {
        i = skip_blanks(b, i);
        let (x, used) = fast_float2::parse_partial::<f32, _>(&b[i..]).ok()?;
        if !x.is_finite() {
            return None;
        }
        *v = x;
        i = after_field(b, i + used, k, 3)?;
    }
    Some((c, i))
}

/// A patch line field by field (`str::parse`, fields trimmed), with the error.
fn slow_indices(path: &Path, line: usize, s: &str) -> Result<[usize; 16]> {
    let mut f = [""; 16];
    let fields = split_commas(s, &mut f);
    if fields != 16 {
        return Err(Error::input(
            path,
            line,
            format!("a patch needs 16 vertex indices, got {fields}"),
        ));
    }
    let mut net = [0usize; 16];
    for (k, t) in f.into_iter().enumerate() {
        net[k] = t.parse::<usize>().ok().filter(|&i| i >= 1).ok_or_else(|| {
            Error::input(
                path,
                line,
                format!("bad vertex index \"{t}\" (1-based integers)"),
            )
        })?;
    }
    Ok(net)
}

/// A vertex line field by field (`str::parse`, fields trimmed), with the error.
fn slow_vertex(path: &Path, line: usize, s: &str) -> Result<[f32; 3]> {
    let bad = || {
        Error::input(
            path,
            line,
            format!("expected a vertex \"x,y,z\" of finite numbers, got \"{s}\""),
        )
    };
    let mut f = [""; 3];
    if split_commas(s, &mut f) != 3 {
        return Err(bad());
    }
    let mut c = [0f32; 3];
    for (k, t) in f.into_iter().enumerate() {
        c[k] = t
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(bad)?;
    }
    Ok(c)
}

/// Splits `s` at its commas into `out` (each field trimmed; fields beyond
/// `out.len()` are counted, not kept) and returns the number of fields.
fn split_commas<'a>(s: &'a str, out: &mut [&'a str]) -> usize {
    let mut n = 0;
    for f in s.split(',') {
        if let Some(o) = out.get_mut(n) {
            *o = f.trim();
        }
        n += 1;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_patch(extra: &str) -> String {
        let idx: Vec<String> = (1..=16).map(|i| i.to_string()).collect();
        let mut s = format!("1\n{}\n16\n", idx.join(","));
        for i in 0..16 {
            s += &format!("{}.0,{}.0,0\n", i % 4, i / 4);
        }
        s + extra
    }

    #[test]
    fn parses_a_patch() {
        let p = parse_teaset(Path::new("t"), &one_patch("")).unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].cp[5], Vec3::new(1.0, 1.0, 0.0));
    }

    #[test]
    fn errors_name_the_line() {
        let bad = one_patch("").replace("2.0,1.0,0", "2.0,x,0");
        let e = parse_teaset(Path::new("t"), &bad).unwrap_err().to_string();
        assert!(e.starts_with("t:10:"), "{e}");
        let bad = one_patch("").replacen(",16\n", ",99\n", 1);
        let e = parse_teaset(Path::new("t"), &bad).unwrap_err().to_string();
        assert!(e.starts_with("t:2:") && e.contains("99"), "{e}");
        let e = parse_teaset(Path::new("t"), &one_patch("junk\n"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t:20:"), "{e}");
        // Field counts are checked before the fields: 17 indices, 2 coordinates.
        let bad = one_patch("").replacen(",16\n", ",16,x\n", 1);
        let e = parse_teaset(Path::new("t"), &bad).unwrap_err().to_string();
        assert!(e.starts_with("t:2:") && e.contains("got 17"), "{e}");
        let bad = one_patch("").replace("3.0,3.0,0\n", "3.0,3.0\n");
        let e = parse_teaset(Path::new("t"), &bad).unwrap_err().to_string();
        assert!(e.starts_with("t:19:") && e.contains("\"3.0,3.0\""), "{e}");
        // A file that ends early names its last line.
        let short: String = one_patch("")
            .lines()
            .take(10)
            .map(|l| format!("{l}\n"))
            .collect();
        let e = parse_teaset(Path::new("t"), &short)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t:10:") && e.contains("end of file"), "{e}");
    }

    /// The fast paths take a line only if the field-by-field reading would read
    /// it to the same values; everything else is left to that reading.
    #[test]
    fn fast_paths_agree_with_the_field_reading() {
        let p = Path::new("t");
        for line in [
            "1.4,0,2.4",
            "1.3993983,-0.048835933,2.4",
            " 1 ,\t2, 3",
            "+1.5,-0,.5",
            "5.,1e3,-2.5E-3",
            "1e-50,1e-46,3.4028235e38",
            "3.4028236e38,0,0",
            "1e39,0,0",
            "inf,0,0",
            "nan,0,0",
            "1.5e,0,0",
            "0x10,0,0",
            "1,2",
            "1,2,3,4",
            "1,,3",
            "1, 2\u{a0},3",
            "1_0,2,3",
            "-,2,3",
            "00000000000000000000000000000000001.25,2,3",
        ] {
            let slow = slow_vertex(p, 1, line).ok();
            if let Some((fast, n)) = fast_vertex(line.as_bytes()) {
                assert_eq!(n, line.len(), "{line}");
                assert_eq!(
                    Some(fast.map(f32::to_bits)),
                    slow.map(|c| c.map(f32::to_bits)),
                    "{line}"
                );
            }
        }
        let idx = |t: &str| (1..=16).map(|i| i.to_string()).collect::<Vec<_>>().join(t);
        for line in [
            idx(","),
            idx(" , "),
            idx(",\t"),
            idx(",").replacen("1,", "0,", 1),
            idx(",").replacen("1,", "+1,", 1),
            idx(",").replacen("1,", "99999999999999999999999,", 1),
            idx(",") + ",17",
            idx(",").replacen(",2,", ",,", 1),
        ] {
            let slow = slow_indices(p, 1, &line).ok();
            if let Some((fast, n)) = fast_indices(line.as_bytes()) {
                assert_eq!(n, line.len(), "{line}");
                assert_eq!(Some(fast), slow, "{line}");
            }
        }
        // The fast paths do take the usual lines.
        assert!(fast_vertex(b"1.3993983,-0.048835933,2.4").is_some());
        assert!(fast_indices(idx(",").as_bytes()).is_some());
        // A line is taken with its newline, and only that line.
        assert_eq!(fast_vertex(b"1,2,3\r\n4,5,6\n"), Some(([1.0, 2.0, 3.0], 7)));
        assert_eq!(fast_vertex(b"1,2,3 \n"), Some(([1.0, 2.0, 3.0], 7)));
        assert_eq!(fast_vertex(b"1,2,3\r4\n"), None);
        assert_eq!(fast_vertex(b"1,2\n3\n"), None);
    }

    /// A file is read as its text is: blank lines, CR LF endings and white
    /// space around fields, and an invalid byte named at its line.
    #[test]
    fn files_stream_like_text() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("t");
        let text = one_patch("").replace('\n', " \r\n\n").replace(',', " , ");
        std::fs::write(&f, &text).unwrap();
        assert_eq!(
            load_teaset(&f).unwrap(),
            parse_teaset(&f, &one_patch("")).unwrap()
        );
        let mut bytes = one_patch("").into_bytes();
        let at = bytes.iter().position(|&b| b == b'x').unwrap_or(40);
        bytes[at] = 0xff;
        std::fs::write(&f, &bytes).unwrap();
        let e = load_teaset(&f).unwrap_err().to_string();
        let line = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        assert!(
            e.contains(&format!(":{line}: invalid UTF-8 (byte {at} ")),
            "{e}"
        );
    }

    /// The parallel parse reads the usual file as the line reader does, and
    /// leaves every other file to it; `load_teaset` on a pool takes it for a
    /// large file and falls back for an unusual one, with the same result.
    #[test]
    fn the_parallel_parse_is_the_line_reading() {
        let mut next = crate::sampler::test_stream(0x2545f4914f6cdd1d);
        let (n, m) = (6000, 18000);
        let mut t = format!("{n}\n");
        for _ in 0..n {
            let idx: Vec<String> = (0..16).map(|_| (1 + next() % m).to_string()).collect();
            t += &idx.join(",");
            t += "\n";
        }
        t += &format!("{m}\r\n");
        for _ in 0..m {
            let c: Vec<String> = (0..3)
                .map(|_| format!("{}", (next() % 2_000_001) as f32 / 997.0 - 1000.0))
                .collect();
            t += &c.join(",");
            t += "\n";
        }
        let p = Path::new("t");
        let want = parse_teaset(p, &t).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("t");
        let parallel = |text: &str| {
            std::fs::write(&f, text).unwrap();
            let file = std::fs::File::open(&f).unwrap();
            pool.install(|| parse_parallel(&file, text.len() as u64))
        };
        assert_eq!(parallel(&t).as_ref(), Some(&want));
        // No final newline is still the usual file; so are other separators.
        assert_eq!(parallel(t.trim_end()).as_ref(), Some(&want));
        assert_eq!(parallel(&t.replace(',', " ,\t")).as_ref(), Some(&want));
        // Anything else is left to the line reader.
        let first_vertex = t.find("\r\n").unwrap() + 2;
        for bad in [
            format!("{t}\n"),
            t.replacen('\n', "\n\n", 1),
            t.replacen(&format!("{m}\r\n"), &format!("{}\r\n", m + 1), 1),
            t.replacen(&format!("{n}\n"), &format!("{}\n", n - 1), 1),
            format!("{}{}x", &t[..first_vertex], &t[first_vertex..]),
            t.replacen(',', &format!(",{}", m + 1), 1),
            format!(" {t}"),
            format!("{t}1\n"),
        ] {
            assert_eq!(parallel(&bad), None);
        }
        // On a pool, `load_teaset` takes the parallel parse for a large file
        // and the line reader for an unusual one, with the same patches and
        // the same errors.
        let big = t.replace(',', " ,");
        assert!(big.len() as u64 >= PARALLEL_MIN, "{}", big.len());
        for (text, want) in [
            (big.clone(), Ok(want.clone())),
            (big.replacen('\n', "\n\n", 2), Ok(want.clone())),
            (big.replacen(" ,", " ,x", 1), Err(":2: bad vertex index")),
        ] {
            std::fs::write(&f, &text).unwrap();
            match (pool.install(|| load_teaset(&f)), want) {
                (Ok(got), Ok(want)) => assert_eq!(got, want),
                (Err(e), Err(w)) => assert!(e.to_string().contains(w), "{e}"),
                (got, want) => panic!("{got:?} {want:?}"),
            }
        }
    }

    /// Whatever a small file is mutated into, the parallel parse either gives
    /// the line reader's patches or leaves the file to it (on pools of 2 and 3
    /// threads, so pieces are cut everywhere).
    #[test]
    fn the_parallel_parse_never_disagrees_with_the_line_reader() {
        let mut next = crate::sampler::test_stream(0x853c49e6748fea9b);
        let base = one_patch("").replace("\n16\n", "\n16\r\n");
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("t");
        let pools = [2, 3].map(|n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
        });
        let alphabet = b"0123456789,.-+e \t\r\nx";
        let (mut taken, mut left) = (0, 0);
        for round in 0..600 {
            let mut b = base.clone().into_bytes();
            for _ in 0..1 + round % 3 {
                let at = (next() % b.len() as u64) as usize;
                let c = alphabet[(next() % alphabet.len() as u64) as usize];
                match next() % 3 {
                    0 => b[at] = c,
                    1 => b.insert(at, c),
                    _ => drop(b.remove(at)),
                }
            }
            let text = String::from_utf8(b).unwrap();
            let want = parse_teaset(Path::new("t"), &text).ok();
            std::fs::write(&f, &text).unwrap();
            let file = std::fs::File::open(&f).unwrap();
            for pool in &pools {
                match pool.install(|| parse_parallel(&file, text.len() as u64)) {
                    Some(got) => {
                        assert_eq!(Some(&got), want.as_ref(), "{text:?}");
                        taken += 1;
                    }
                    None => left += 1,
                }
            }
        }
        // Both happen (a mutation often leaves a valid file).
        assert!(taken > 50 && left > 50, "{taken} {left}");
    }

    /// A reader that hands out a few bytes at a time, so lines straddle refills.
    struct Trickle<'a>(&'a [u8], usize);

    impl Read for Trickle<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = self.1.min(buf.len()).min(self.0.len());
            buf[..n].copy_from_slice(&self.0[..n]);
            self.0 = &self.0[n..];
            Ok(n)
        }
    }

    /// The format read the plain way: `str::lines`, `trim`, `split(',')`, `parse`.
    fn reference(text: &str) -> Vec<BezierPatch> {
        let mut l = text.lines().map(str::trim).filter(|l| !l.is_empty());
        let mut fields = |n: usize| -> Vec<String> {
            let f: Vec<String> = l
                .next()
                .unwrap()
                .split(',')
                .map(|f| f.trim().into())
                .collect();
            assert_eq!(f.len(), n);
            f
        };
        let n: usize = fields(1)[0].parse().unwrap();
        let nets: Vec<Vec<usize>> = (0..n)
            .map(|_| fields(16).iter().map(|f| f.parse().unwrap()).collect())
            .collect();
        let m: usize = fields(1)[0].parse().unwrap();
        let v: Vec<Vec3> = (0..m)
            .map(|_| {
                let f: Vec<f32> = fields(3).iter().map(|f| f.parse().unwrap()).collect();
                Vec3::from_slice(&f)
            })
            .collect();
        let cp = |net: &Vec<usize>| std::array::from_fn(|k| v[net[k] - 1]);
        nets.iter().map(|net| BezierPatch { cp: cp(net) }).collect()
    }

    /// Several buffers' worth of lines in every layout the format allows (blank
    /// lines, CR LF, tabs, spaces and other white space, signs, exponents, a line
    /// longer than the buffer, no final newline) read as the plain way reads them,
    /// whatever size the reads come in.
    #[test]
    fn long_files_read_as_plain_text_does() {
        let mut next = crate::sampler::test_stream(0x9e3779b97f4a7c15);
        let (n, m) = (700, 1200);
        let mut t = format!("{n}\r\n\n");
        let seps = [",", " , ", ",\t", "\t,  "];
        for _ in 0..n {
            let idx: Vec<String> = (0..16).map(|_| (1 + next() % m).to_string()).collect();
            t += &idx.join(seps[(next() % 4) as usize]);
            t += ["\n", "\r\n", " \n\n", "\u{a0}\n"][(next() % 4) as usize];
        }
        t += &format!("  {m}\n");
        for k in 0..m {
            let x = (next() % 2_000_001) as f32 / 1000.0 - 1000.0;
            let c = [
                format!("{x}"),
                format!("{:e}", x * 1e-3),
                format!("+{}", (next() % 100) as f32 / 7.0),
            ];
            t += &c.join(seps[(next() % 4) as usize]);
            if k == m / 2 {
                t += &" ".repeat(3 * CHUNK);
            }
            if k + 1 < m {
                t += ["\n", "\r\n", "\n \t\n"][(next() % 3) as usize];
            }
        }
        assert!(t.len() > 4 * CHUNK);
        let want = reference(&t);
        assert_eq!(parse_teaset(Path::new("t"), &t).unwrap(), want);
        for step in [1, 7, 4096, CHUNK + 3] {
            let mut lines = Lines::new(Trickle(t.as_bytes(), step));
            assert_eq!(
                parse_lines(Path::new("t"), &mut lines, t.len()).unwrap(),
                want
            );
        }
    }
}
