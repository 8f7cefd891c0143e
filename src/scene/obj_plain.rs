//! Plain OBJ files — `v x y z` and `f i j k …` lines only, as scanned meshes
//! usually are — read straight into a [`TriangleMesh`].
//!
//! tobj keeps every face as a record of three `(v, vt, vn)` index triples (104 B
//! whatever the file holds) and a hash map from triples to vertices until the
//! model is done: 740 MB beyond the finished mesh for a 5.6 M-triangle bunny, the
//! largest part of that render's peak memory (docs/benchmarks.md, "Scaling"). Here
//! a plain file costs its positions, its triangles and one index per vertex while
//! it is read. The result is exactly tobj's (`triangulate`, `single_index`):
//! the same fan triangulation, vertices numbered in order of first use, the same
//! f32 parsing. Anything else — texture coordinates, normals, groups, materials,
//! lines, `v` with a w or colours, slashes, a malformed line — makes the reader
//! give up ([`read_plain`] returns `None`), and the caller reads the file with
//! tobj, which also reports its errors.

use std::io::BufRead;

use glam::Vec3;

use crate::geometry::mesh::TriangleMesh;

/// Reads a plain OBJ from `r` (`vertices` and `triangles`: how many the file
/// holds, for the allocations; a wrong count only costs a reallocation). `None`
/// when the file is not plain.
pub(super) fn read_plain<R: BufRead>(
    mut r: R,
    vertices: usize,
    triangles: usize,
) -> std::io::Result<Option<TriangleMesh>> {
    let mut file_positions: Vec<Vec3> = Vec::with_capacity(vertices);
    let mut indices: Vec<[u32; 3]> = Vec::with_capacity(triangles);
    let (mut line, mut corners) = (Vec::new(), Vec::new());
    loop {
        line.clear();
        if r.read_until(b'\n', &mut line)? == 0 {
            break;
        }
        let Ok(text) = std::str::from_utf8(&line) else {
            return Ok(None);
        };
        // tobj's tokenisation: whitespace-separated words, the first one decides.
        let mut words = text.split_whitespace();
        match words.next() {
            None | Some("#") => {}
            Some("v") => {
                let mut c = [0f32; 3];
                for v in &mut c {
                    match words.next().map(str::parse::<f32>) {
                        Some(Ok(x)) => *v = x,
                        _ => return Ok(None),
                    }
                }
                if words.next().is_some() {
                    return Ok(None);
                }
                file_positions.push(Vec3::from_array(c));
            }
            Some("f") => {
                corners.clear();
                for w in words {
                    let Ok(i) = w.parse::<isize>() else {
                        return Ok(None);
                    };
                    // As tobj: negative indices count back from the last vertex
                    // read so far, positive ones are 1-based.
                    let i = if i < 0 {
                        file_positions.len() as isize + i
                    } else {
                        i - 1
                    };
                    match u32::try_from(i) {
                        Ok(i) if i < u32::MAX => corners.push(i),
                        _ => return Ok(None),
                    }
                }
                if corners.len() < 3 {
                    return Ok(None);
                }
                // tobj's fan: (0, k, k + 1).
                for k in 1..corners.len() - 1 {
                    indices.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            // What a plain file does not have; other words tobj ignores too.
            Some("vt" | "vn" | "l" | "o" | "g" | "mtllib" | "usemtl") => return Ok(None),
            Some(_) => {}
        }
    }
    // tobj's single index: vertices numbered in order of first use by the
    // triangles, unused ones left out.
    let mut number = vec![u32::MAX; file_positions.len()];
    let mut positions = Vec::with_capacity(file_positions.len());
    for t in &mut indices {
        for i in t.iter_mut() {
            let Some(n) = number.get_mut(*i as usize) else {
                // Beyond the last vertex: tobj's error.
                return Ok(None);
            };
            if *n == u32::MAX {
                *n = positions.len() as u32;
                positions.push(file_positions[*i as usize]);
            }
            *i = *n;
        }
    }
    Ok(Some(TriangleMesh {
        positions,
        indices,
        ..Default::default()
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What tobj makes of `text` (the path the reader replaces).
    fn by_tobj(text: &str) -> (Vec<f32>, Vec<u32>) {
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let (models, _) = tobj::load_obj_buf(&mut text.as_bytes(), &opts, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .unwrap();
        assert_eq!(models.len(), 1);
        let m = &models[0].mesh;
        (m.positions.clone(), m.indices.clone())
    }

    #[test]
    fn plain_files_read_as_tobj_reads_them() {
        // Vertices used out of order (and one not at all), a quad, a pentagon,
        // relative and signed indices, comments, blank lines, a smoothing group.
        let text = "# c\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 9 9 9\nv 0.5 1.5 -2e-3\n\n\
                    s 1\nf 3 1 2\nf 1 2 3 4\nf -1 -3 -4 +1 2\n  f\t4 3 6 \r\n";
        let m = read_plain(text.as_bytes(), 6, 7).unwrap().unwrap();
        let (pos, idx) = by_tobj(text);
        let flat: Vec<f32> = m.positions.iter().flat_map(|p| p.to_array()).collect();
        assert_eq!(flat, pos);
        let flat: Vec<u32> = m.indices.iter().flatten().copied().collect();
        assert_eq!(flat, idx);
        assert_eq!(m.indices.len(), 1 + 2 + 3 + 1);
        assert_eq!(m.positions.len(), 5, "the unused vertex is left out");
    }

    #[test]
    fn anything_else_is_left_to_tobj() {
        for text in [
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1 2 3\n",
            "v 0 0 0 2\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\ng a\nf 1 2 3\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 # tail\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
            "v 0 0 x\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        ] {
            assert!(
                read_plain(text.as_bytes(), 3, 1).unwrap().is_none(),
                "{text}"
            );
        }
        assert!(read_plain(&b"v 0 0 0\nv \xff 0 0\n"[..], 2, 0)
            .unwrap()
            .is_none());
    }
}
