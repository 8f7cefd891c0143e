//! Martin Newell's tea-set patch format (Kouhia's 1991 "teaset" distribution):
//! line 1 the patch count N; N lines of 16 comma-separated 1-based vertex indices (a
//! row-major 4×4 Bézier control net); the vertex count M; M lines `x,y,z`.

use std::path::Path;

use glam::Vec3;

use crate::error::{Error, Result};
use crate::geometry::bicubic::BezierPatch;

/// Reads a teaset patch file into Bézier patches (object space).
pub fn load_teaset(path: &Path) -> Result<Vec<BezierPatch>> {
    let text = super::input::read_text(path)?;
    parse_teaset(path, &text)
}

/// Parses teaset text (`path` names it in errors).
///
/// One pass over the lines, no allocation per line: a pre-split teapot is 20 MB of
/// text (32 768 patches, 524 288 vertices), and reading it is whole-process time
/// that the patch-count scaling curve counts (docs/benchmarks.md, "Scaling").
pub fn parse_teaset(path: &Path, text: &str) -> Result<Vec<BezierPatch>> {
    // Non-blank lines with their 1-based line numbers.
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let mut next = |what: &str| {
        lines.next().ok_or_else(|| {
            // Counted only here: the line count is an error message's business.
            let last_line = text.lines().count().max(1);
            Error::input(
                path,
                last_line,
                format!("unexpected end of file: expected {what}"),
            )
        })
    };

    let count = |(line, s): (usize, &str), what: &str| -> Result<usize> {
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
    let n = count(next("the patch count")?, "patch")?;
    // Never trust a count: reserve no more than the text can hold (a patch line has
    // at least 31 bytes, a vertex line 6), so a 2-line file saying 16 777 215
    // reserves nothing like 2 GB.
    let mut nets = Vec::with_capacity(n.min(text.len() / 31 + 1));
    for _ in 0..n {
        let (line, s) = next("a patch line of 16 indices")?;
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
        nets.push((line, net));
    }
    let m = count(next("the vertex count")?, "vertex")?;
    let mut verts = Vec::with_capacity(m.min(text.len() / 6 + 1));
    for _ in 0..m {
        let (line, s) = next("a vertex line x,y,z")?;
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
        verts.push(Vec3::from_array(c));
    }
    if let Some((line, s)) = lines.next() {
        return Err(Error::input(
            path,
            line,
            format!("unexpected text after the last vertex: \"{s}\""),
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

/// Splits `s` at its commas into `out` (each field trimmed; fields beyond
/// `out.len()` are counted, not kept) and returns the number of fields. A byte
/// loop: `str::split(',')` was a tenth of the load time of a 20 MB file.
fn split_commas<'a>(s: &'a str, out: &mut [&'a str]) -> usize {
    let (mut n, mut start) = (0, 0);
    for (i, &b) in s.as_bytes().iter().enumerate() {
        if b == b',' {
            if let Some(o) = out.get_mut(n) {
                *o = trim(&s[start..i]);
            }
            n += 1;
            start = i + 1;
        }
    }
    if let Some(o) = out.get_mut(n) {
        *o = trim(&s[start..]);
    }
    n + 1
}

/// `str::trim`, skipped for the usual field that starts and ends with a
/// printable ASCII character (a number).
#[inline]
fn trim(f: &str) -> &str {
    let printable = |b: Option<&u8>| b.is_some_and(|&b| b > b' ' && b < 0x7f);
    if printable(f.as_bytes().first()) && printable(f.as_bytes().last()) {
        f
    } else {
        f.trim()
    }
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
}
