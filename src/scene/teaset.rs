//! Martin Newell's tea-set patch format (Kouhia's 1991 "teaset" distribution):
//! line 1 the patch count N; N lines of 16 comma-separated 1-based vertex indices (a
//! row-major 4×4 Bézier control net); the vertex count M; M lines `x,y,z`.
//!
//! A pre-split teapot is 20 MB of text (32 768 patches, 524 288 vertices), and
//! reading it is whole-process time that the patch-count scaling curve counts
//! (docs/benchmarks.md, "Scaling"). So the file is streamed a line at a time
//! (no 20 MB buffer to fault in), and each line is read in one pass over its bytes
//! with `fast_float2`'s partial parser (Lemire, "Number parsing at a gigabyte per
//! second", 2021), which finds where a number ends as it converts it: no split
//! into fields first. That fast path takes the usual line (ASCII numbers, commas,
//! spaces or tabs); any other line goes through the field-by-field reading, which
//! accepts what `str::parse` accepts and words the errors.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result};
use crate::geometry::bicubic::BezierPatch;

/// Reads a teaset patch file into Bézier patches (object space).
pub fn load_teaset(path: &Path) -> Result<Vec<BezierPatch>> {
    let (file, len) = super::input::open_regular(path)?;
    super::input::check_text_size(path, len)?;
    // Bounded even if the file grows while it is read (checked at the end).
    let limit = super::input::MAX_TEXT_BYTES + 1;
    let mut lines = Lines::new(BufReader::with_capacity(1 << 16, file.take(limit)));
    let patches = parse_lines(path, &mut lines, len as usize)?;
    if lines.bytes > super::input::MAX_TEXT_BYTES {
        return Err(super::input::grew_error(path));
    }
    Ok(patches)
}

/// Parses teaset text (`path` names it in errors).
pub fn parse_teaset(path: &Path, text: &str) -> Result<Vec<BezierPatch>> {
    parse_lines(path, &mut Lines::new(text.as_bytes()), text.len())
}

/// The non-blank lines of a stream, trimmed, with their 1-based line numbers.
struct Lines<R> {
    r: R,
    buf: Vec<u8>,
    /// Lines read so far (the number of the current one).
    line: usize,
    /// Bytes read so far.
    bytes: u64,
    /// The current line's trimmed range in `buf`.
    cur: (usize, usize),
}

impl<R: BufRead> Lines<R> {
    fn new(r: R) -> Self {
        Lines {
            r,
            buf: Vec::with_capacity(256),
            line: 0,
            bytes: 0,
            cur: (0, 0),
        }
    }

    /// Reads the next non-blank line (UTF-8, checked); `false` at the end of
    /// the input.
    fn advance(&mut self, path: &Path) -> Result<bool> {
        loop {
            self.buf.clear();
            let n = (self.r.read_until(b'\n', &mut self.buf)).map_err(|e| Error::io(path, e))?;
            if n == 0 {
                return Ok(false);
            }
            let start = self.bytes;
            self.bytes += n as u64;
            self.line += 1;
            let text = std::str::from_utf8(&self.buf).map_err(|e| {
                let at = start + e.valid_up_to() as u64;
                Error::input(
                    path,
                    self.line,
                    format!("invalid UTF-8 (byte {at} of the file); text files must be UTF-8"),
                )
            })?;
            // `str::trim` (Unicode white space), as a byte range of the line.
            let t = text.trim_start();
            let a = text.len() - t.len();
            let b = a + t.trim_end().len();
            if b > a {
                self.cur = (a, b);
                return Ok(true);
            }
        }
    }

    /// The line [`advance`](Self::advance) read, trimmed, and its number.
    fn current(&self) -> (usize, &[u8]) {
        (self.line, &self.buf[self.cur.0..self.cur.1])
    }
}

/// A line [`Lines::current`] returned, as text.
fn text(s: &[u8]) -> &str {
    std::str::from_utf8(s).expect("Lines::advance checks UTF-8 and cuts at char boundaries")
}

/// Parses the lines of a teaset file (`len`: its size in bytes, which bounds
/// what a count may reserve).
fn parse_lines<R: BufRead>(
    path: &Path,
    lines: &mut Lines<R>,
    len: usize,
) -> Result<Vec<BezierPatch>> {
    let count = |(line, s): (usize, &[u8]), what: &str| -> Result<usize> {
        let s = text(s);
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
    };
    let n = count(next(path, lines, "the patch count")?, "patch")?;
    // Never trust a count: reserve no more than the text can hold (a patch line has
    // at least 31 bytes, a vertex line 6), so a 2-line file saying 16 777 215
    // reserves nothing like 2 GB.
    let mut nets = Vec::with_capacity(n.min(len / 31 + 1));
    for _ in 0..n {
        let (line, s) = next(path, lines, "a patch line of 16 indices")?;
        let net = match fast_indices(s) {
            Some(net) => net,
            None => slow_indices(path, line, text(s))?,
        };
        nets.push((line, net));
    }
    let m = count(next(path, lines, "the vertex count")?, "vertex")?;
    let mut verts = Vec::with_capacity(m.min(len / 6 + 1));
    for _ in 0..m {
        let (line, s) = next(path, lines, "a vertex line x,y,z")?;
        let c = match fast_vertex(s) {
            Some(c) => c,
            None => slow_vertex(path, line, text(s))?,
        };
        verts.push(Vec3::from_array(c));
    }
    if lines.advance(path)? {
        let (line, s) = lines.current();
        return Err(Error::input(
            path,
            line,
            format!("unexpected text after the last vertex: \"{}\"", text(s)),
        ));
    }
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

/// The next non-blank line, or an error at the last line saying what was expected.
fn next<'a, R: BufRead>(
    path: &Path,
    lines: &'a mut Lines<R>,
    what: &str,
) -> Result<(usize, &'a [u8])> {
    if !lines.advance(path)? {
        return Err(Error::input(
            path,
            lines.line.max(1),
            format!("unexpected end of file: expected {what}"),
        ));
    }
    Ok(lines.current())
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
/// comma), or the end of the line after the last. `None` when neither follows.
#[inline]
fn after_field(b: &[u8], i: usize, k: usize, n: usize) -> Option<usize> {
    let i = skip_blanks(b, i);
    if k + 1 < n {
        (b.get(i) == Some(&b',')).then_some(i + 1)
    } else {
        (i == b.len()).then_some(i)
    }
}

/// The usual patch line: 16 decimal indices ≥ 1, commas, spaces or tabs.
/// `None` for anything else (left to [`slow_indices`]).
fn fast_indices(b: &[u8]) -> Option<[usize; 16]> {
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
    Some(net)
}

/// The usual vertex line: three finite decimal numbers, commas, spaces or tabs.
/// `None` for anything else (left to [`slow_vertex`]). `fast_float2` rounds
/// correctly, as `str::parse` does, so the values are the same bits.
fn fast_vertex(b: &[u8]) -> Option<[f32; 3]> {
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
    Some(c)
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
            if let Some(fast) = fast_vertex(line.as_bytes()) {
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
            if let Some(fast) = fast_indices(line.as_bytes()) {
                assert_eq!(Some(fast), slow, "{line}");
            }
        }
        // The fast paths do take the usual lines.
        assert!(fast_vertex(b"1.3993983,-0.048835933,2.4").is_some());
        assert!(fast_indices(idx(",").as_bytes()).is_some());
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
}
