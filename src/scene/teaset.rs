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
pub fn parse_teaset(path: &Path, text: &str) -> Result<Vec<BezierPatch>> {
    // Non-blank lines with their 1-based line numbers.
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let last_line = text.lines().count().max(1);
    let mut next = |what: &str| {
        lines.next().ok_or_else(|| {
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
        let idx: Vec<&str> = s.split(',').map(str::trim).collect();
        if idx.len() != 16 {
            return Err(Error::input(
                path,
                line,
                format!("a patch needs 16 vertex indices, got {}", idx.len()),
            ));
        }
        let mut net = [0usize; 16];
        for (k, t) in idx.iter().enumerate() {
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
        let c: Vec<f32> = s
            .split(',')
            .map(|t| t.trim().parse::<f32>().ok().filter(|v| v.is_finite()))
            .collect::<Option<Vec<_>>>()
            .filter(|c| c.len() == 3)
            .ok_or_else(|| {
                Error::input(
                    path,
                    line,
                    format!("expected a vertex \"x,y,z\" of finite numbers, got \"{s}\""),
                )
            })?;
        verts.push(Vec3::new(c[0], c[1], c[2]));
    }
    if let Ok((line, s)) = next("") {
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
    }
}
