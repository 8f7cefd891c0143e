//! Wavefront OBJ (and MTL) loading through `tobj`, with line numbers in errors.
//!
//! tobj reports *what* went wrong but not *where*; we count the lines it has consumed
//! when it fails. Index-range errors are only found when tobj finishes a model, so
//! for those (and for non-finite vertices) we locate the first offending line
//! ourselves. MTL files are read by [`super::mtl`], which reports their own lines.

use std::cell::RefCell;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use glam::{Vec2, Vec3};

use crate::error::{Error, Result};
use crate::geometry::mesh::TriangleMesh;
use crate::shading::{param, Material};

/// A `BufRead` that counts the bytes handed to its consumer, so that an error can
/// be placed on its line afterwards (counting newlines as they pass cost ~5 % of
/// the parse).
struct ByteCounter<R> {
    inner: R,
    consumed: usize,
}

impl<R: BufRead> Read for ByteCounter<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = {
            let avail = self.fill_buf()?;
            let n = avail.len().min(buf.len());
            buf[..n].copy_from_slice(&avail[..n]);
            n
        };
        self.consume(n);
        Ok(n)
    }
}

impl<R: BufRead> BufRead for ByteCounter<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        self.inner.fill_buf()
    }

    fn consume(&mut self, amt: usize) {
        self.consumed += amt;
        self.inner.consume(amt);
    }
}

/// The 1-based line of `text` being (or last) read after `consumed` bytes.
fn line_after(text: Option<Vec<u8>>, consumed: usize) -> usize {
    let Some(text) = text else {
        return 1;
    };
    let taken = &text[..consumed.min(text.len())];
    let newlines = taken.iter().filter(|&&b| b == b'\n').count();
    let mid_line = taken.last().is_some_and(|&b| b != b'\n');
    newlines + usize::from(mid_line).max(usize::from(newlines == 0))
}

/// The meshes of an OBJ file, one per material used, each with its MTL material.
pub type ObjParts = Vec<(TriangleMesh, Option<Material>)>;

/// Loads an OBJ file as one triangle mesh per material used (triangulated, with a
/// single index per vertex). Missing normals are computed (smooth, area-weighted).
/// Materials come from the OBJ's MTL files when it has any. Only regular files are
/// read (see [`super::input`]).
pub fn load_obj(path: &Path) -> Result<ObjParts> {
    let (file, _) = super::input::open_regular(path)?;
    check_indices(path, BufReader::new(file))?;
    let (file, _) = super::input::open_regular(path)?;
    let folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
    read_obj(
        path,
        BufReader::new(file),
        &|| std::fs::read(path).ok(),
        &|mtl| super::mtl::load_mtl(&folder.join(mtl)),
    )
}

/// [`load_obj`] for OBJ text in memory, reported as `path`; `mtl(name)` gives the
/// bytes of the material library `name` (as written after `mtllib`), or `None`
/// if there is none. For library callers with their own storage, and fuzzing.
pub fn parse_obj(
    path: &Path,
    obj: &[u8],
    mtl: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Result<ObjParts> {
    check_indices(path, obj)?;
    let folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
    read_obj(path, obj, &|| Some(obj.to_vec()), &|name| {
        let mtl_path = folder.join(name);
        match mtl(name) {
            Some(bytes) => {
                let text = super::input::text_of(&mtl_path, bytes)?;
                super::mtl::parse_mtl(&mtl_path, &text)
            }
            None => Err(Error::io(
                &mtl_path,
                std::io::Error::from(std::io::ErrorKind::NotFound),
            )),
        }
    })
}

/// Largest face index accepted (in magnitude): far beyond any real mesh, and small
/// enough that tobj's index arithmetic (`3·i + 2`) cannot overflow.
const MAX_INDEX: i64 = 1 << 40;

/// A pass over the OBJ before tobj reads it, rejecting at its line every face or
/// line index that tobj would turn into an overflowing offset: 0, a relative
/// (negative) index reaching before the first element defined so far, or one
/// beyond [`MAX_INDEX`]. (tobj resolves `-k` as `count − k` cast to usize, which
/// wraps to ~2^64 and overflowed its `3·i + 2` bounds check — a panic found by
/// fuzzing.) Streams the text, so it costs a read and no memory.
fn check_indices<R: BufRead>(path: &Path, mut r: R) -> Result<()> {
    let (mut counts, mut line, mut n) = ([0i64; 3], Vec::new(), 0usize);
    loop {
        line.clear();
        if r.read_until(b'\n', &mut line)
            .map_err(|e| Error::io(path, e))?
            == 0
        {
            return Ok(());
        }
        n += 1;
        let l = line.trim_ascii_start();
        let kind = match l {
            [b'v', b' ' | b'\t', ..] => Some(0),
            [b'v', b't', b' ' | b'\t', ..] => Some(1),
            [b'v', b'n', b' ' | b'\t', ..] => Some(2),
            _ => None,
        };
        if let Some(k) = kind {
            counts[k] += 1;
            continue;
        }
        if !matches!(l, [b'f' | b'l', b' ' | b'\t', ..]) {
            continue;
        }
        for corner in l[2..].split(|b| b.is_ascii_whitespace()) {
            for (k, part) in corner.split(|&b| b == b'/').enumerate().take(3) {
                let Some(idx) = std::str::from_utf8(part)
                    .ok()
                    .and_then(|p| p.parse::<i64>().ok())
                else {
                    continue; // empty (v//vn) or malformed: tobj reports those
                };
                let bad = idx == 0 || idx.abs() > MAX_INDEX || (idx < 0 && -idx > counts[k]);
                if bad {
                    let what = ["vertex", "texture coordinate", "normal"][k];
                    return Err(Error::input(
                        path,
                        n,
                        format!(
                            "malformed OBJ: {what} index {idx} refers to none of the {} defined before it",
                            counts[k]
                        ),
                    ));
                }
            }
        }
    }
}

/// The OBJ reader proper: `reader` streams the OBJ, `text` re-reads it whole for
/// error lines (only on an error), `mtl` loads a material library by name.
fn read_obj<R: BufRead>(
    path: &Path,
    reader: R,
    text: &dyn Fn() -> Option<Vec<u8>>,
    mtl: &dyn Fn(&str) -> Result<super::mtl::Library>,
) -> Result<ObjParts> {
    let mut reader = ByteCounter {
        inner: reader,
        consumed: 0,
    };
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    // tobj's loader callback can only return its own error kinds: keep ours (with
    // the MTL file's line) aside and return it once tobj is done.
    let mtl_error: RefCell<Option<Error>> = RefCell::new(None);
    let result = tobj::load_obj_buf(&mut reader, &opts, |name| {
        match mtl(&name.to_string_lossy()) {
            Ok(lib) => Ok(lib),
            // A missing MTL file is not fatal (as in most OBJ readers).
            Err(Error::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
                Err(tobj::LoadError::OpenFileFailed)
            }
            Err(e) => {
                mtl_error.borrow_mut().get_or_insert(e);
                Err(tobj::LoadError::MaterialParseError)
            }
        }
    });
    if let Some(e) = mtl_error.into_inner() {
        return Err(e);
    }
    let (models, mtls) = match result {
        Ok(v) => v,
        Err(e) => {
            let line = match e {
                tobj::LoadError::FaceVertexOutOfBounds
                | tobj::LoadError::FaceTexCoordOutOfBounds
                | tobj::LoadError::FaceNormalOutOfBounds => {
                    find_bad_index(text()).unwrap_or_else(|| line_after(text(), reader.consumed))
                }
                _ => line_after(text(), reader.consumed),
            };
            // tobj reads lines as UTF-8 and says only "read error" when one is not.
            let utf8 = matches!(e, tobj::LoadError::ReadError)
                && text().is_some_and(|t| std::str::from_utf8(&t).is_err());
            let what = if utf8 {
                "invalid UTF-8 (OBJ files must be UTF-8 or ASCII)".to_string()
            } else {
                e.to_string()
            };
            return Err(Error::input(path, line, format!("malformed OBJ: {what}")));
        }
    };
    // Materials that failed to load are not fatal (as in most OBJ readers); an MTL
    // that exists and is malformed was reported above.
    let mtls = mtls.unwrap_or_default();

    let mut parts: Vec<(Option<usize>, TriangleMesh)> = Vec::new();
    for model in models {
        let m = model.mesh;
        let key = m.material_id.filter(|&i| i < mtls.len());
        let idx = match parts.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                parts.push((key, TriangleMesh::default()));
                parts.len() - 1
            }
        };
        let mesh = &mut parts[idx].1;
        let base = mesh.positions.len() as u32;
        let nv = m.positions.len() / 3;
        mesh.positions.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        let has_n = m.normals.len() == m.positions.len();
        let has_uv = m.texcoords.len() / 2 == nv && nv > 0;
        if has_n {
            mesh.normals.get_or_insert_with(Vec::new).extend(
                m.normals
                    .chunks_exact(3)
                    .map(|n| Vec3::new(n[0], n[1], n[2]).normalize_or_zero()),
            );
        }
        if has_uv {
            // OBJ's v runs up the image, RenderMan's t down it: (s, t) = (u, 1 − v),
            // so that texture maps made for OBJ files come out upright.
            mesh.uvs.get_or_insert_with(Vec::new).extend(
                m.texcoords
                    .chunks_exact(2)
                    .map(|t| Vec2::new(t[0], 1.0 - t[1])),
            );
        }
        mesh.indices.extend(
            m.indices
                .chunks_exact(3)
                .map(|t| [base + t[0], base + t[1], base + t[2]]),
        );
    }
    if parts.iter().all(|(_, m)| m.indices.is_empty()) {
        return Err(Error::input(path, 1, "OBJ file has no faces"));
    }
    let mut out = Vec::new();
    for (key, mut mesh) in parts {
        // Mixed models (some with normals, some without): recompute all.
        if mesh
            .normals
            .as_ref()
            .is_some_and(|n| n.len() != mesh.positions.len())
            || mesh.normals.is_none()
        {
            mesh.compute_vertex_normals();
        }
        if mesh
            .uvs
            .as_ref()
            .is_some_and(|u| u.len() != mesh.positions.len())
        {
            mesh.uvs = None;
        }
        mesh.validate().map_err(|m| {
            // tobj accepts numbers that overflow f32 ("1e39" is +inf): name the line.
            let line = find_non_finite_vertex(text()).unwrap_or(1);
            Error::input(path, line, m)
        })?;
        let mat = key.map(|i| material_from_mtl(&mtls[i])).transpose()?;
        out.push((mesh, mat));
    }
    Ok(out)
}

/// An MTL material as the library's plastic (matte when it has no specular colour):
/// Kd → Cs, Ks → specularcolor, Ns → the Blinn exponent (roughness = scale / Ns).
/// One with texture maps is the library's `mtl` shader (shaders/mtl.toml): map_Kd
/// multiplies the colour, map_bump / bump is a bump height (× `-bm`), map_d
/// multiplies the opacity. Its images are opened here — the object takes the
/// material, so they are read in any case — and one that cannot be read is an error
/// at its MTL line. `d` (dissolve; `Tr` is 1 − d) is the material's opacity Os,
/// which map_d multiplies.
fn material_from_mtl(m: &tobj::Material) -> Result<Material> {
    // The MTL reader checked the number is finite; out-of-range values are clamped.
    let dissolve = m.dissolve.unwrap_or(1.0).clamp(0.0, 1.0);
    material_from_mtl_opaque(m).map(|x| x.with_opacity(dissolve))
}

/// [`material_from_mtl`] before its opacity.
fn material_from_mtl_opaque(m: &tobj::Material) -> Result<Material> {
    let kd = m.diffuse.unwrap_or([0.8; 3]);
    let ks = m.specular.unwrap_or([0.0; 3]);
    let has_spec = ks.iter().any(|&v| v > 0.0);
    let exponent = m.shininess.filter(|&n| n > 0.0).unwrap_or(10.0);
    let sanitize = |c: [f32; 3]| Vec3::from(c).max(Vec3::ZERO).min(Vec3::splat(f32::MAX));
    let roughness = crate::shading::SPECULAR_SCALE / exponent.min(1e6);
    let maps = super::mtl::maps(m);
    if maps != super::mtl::Maps::default() {
        return textured_material(m, &maps, has_spec, sanitize(ks), roughness)
            .map(|x| x.with_color(sanitize(kd)));
    }
    let mat = if has_spec {
        Material::from_library(
            &m.name,
            "plastic",
            &[
                param("Kd", 1.0),
                param("Ks", 1.0),
                param("specularcolor", sanitize(ks)),
                param("roughness", roughness),
            ],
        )
    } else {
        Material::from_library(&m.name, "matte", &[])
    };
    Ok(mat
        .map(|x| x.with_color(sanitize(kd)))
        .unwrap_or_else(|_| Material::default_named(&m.name)))
}

/// [`material_from_mtl`] for a material with texture maps.
fn textured_material(
    m: &tobj::Material,
    maps: &super::mtl::Maps,
    has_spec: bool,
    ks: Vec3,
    roughness: f32,
) -> Result<Material> {
    let file = |map: &Option<super::mtl::Map>| {
        map.as_ref()
            .map_or(String::new(), |m| m.file.to_string_lossy().into_owned())
    };
    let wrap = |map: &Option<super::mtl::Map>| {
        if map.as_ref().is_some_and(|m| m.clamp) {
            "clamp"
        } else {
            "periodic"
        }
    };
    let channel = |map: &Option<super::mtl::Map>, alpha_default: bool| {
        map.as_ref().map_or(0.0, |m| {
            let c = m.channel.unwrap_or(if alpha_default && has_alpha(&m.file) {
                3
            } else {
                0
            });
            f32::from(c)
        })
    };
    let mut params = vec![
        param("Ks", if has_spec { 1.0 } else { 0.0 }),
        param("specularcolor", ks),
        param("roughness", roughness),
        param("texturename", file(&maps.kd).as_str()),
        param("texture_wrap", wrap(&maps.kd)),
        param("bumpname", file(&maps.bump).as_str()),
        param("bump_wrap", wrap(&maps.bump)),
        param("bump_channel", channel(&maps.bump, false)),
        param("use_bump", if maps.bump.is_some() { 1.0 } else { 0.0 }),
        param("opacityname", file(&maps.d).as_str()),
        param("opacity_wrap", wrap(&maps.d)),
        // A map_d image with an alpha channel is read for its alpha (the common
        // RGBA download), a grey one for its grey.
        param("opacity_channel", channel(&maps.d, true)),
    ];
    if let Some(b) = &maps.bump {
        params.push(param("bumpscale", b.bm));
    }
    let mat = Material::from_library(&m.name, "mtl", &params)?;
    for map in [&maps.kd, &maps.bump, &maps.d].into_iter().flatten() {
        // The compiler names its textures as it resolved them (from ".").
        let path = Path::new(".").join(&map.file);
        for (t, _) in mat.surface.textures() {
            if t.path == path {
                t.open().map_err(|e| Error::input(&map.mtl, map.line, e))?;
            }
        }
    }
    Ok(mat)
}

/// Whether the image at `path` has an alpha channel (from its header; false if it
/// cannot be read, which opening it reports).
fn has_alpha(path: &Path) -> bool {
    use image::ImageDecoder;
    image::ImageReader::open(path)
        .ok()
        .and_then(|r| r.with_guessed_format().ok())
        .and_then(|r| r.into_decoder().ok())
        .is_some_and(|d| d.color_type().has_alpha())
}

/// The first `v` line with a number that is not finite as an f32 (diagnostics
/// only).
fn find_non_finite_vertex(text: Option<Vec<u8>>) -> Option<usize> {
    let text = text?;
    let text = String::from_utf8_lossy(&text);
    text.lines()
        .position(|line| {
            let mut it = line.split_whitespace();
            it.next() == Some("v") && it.any(|w| w.parse::<f32>().is_ok_and(|v| !v.is_finite()))
        })
        .map(|i| i + 1)
}

/// The first face line that refers to a vertex, texture coordinate or normal that
/// does not exist (diagnostics only; tobj has done the real parsing).
fn find_bad_index(text: Option<Vec<u8>>) -> Option<usize> {
    let text = String::from_utf8_lossy(&text?).into_owned();
    let (mut nv, mut nt, mut nn) = (0i64, 0i64, 0i64);
    for (i, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => nv += 1,
            Some("vt") => nt += 1,
            Some("vn") => nn += 1,
            Some("f") => {
                for corner in it {
                    for (k, part) in corner.split('/').enumerate() {
                        let Ok(idx) = part.parse::<i64>() else {
                            continue;
                        };
                        let count = [nv, nt, nn][k.min(2)];
                        let ok = if idx > 0 {
                            idx <= count
                        } else {
                            idx < 0 && -idx <= count
                        };
                        if !ok {
                            return Some(i + 1);
                        }
                    }
                }
            }
            _ => {}
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `obj_mtl` fuzz target's first crash (tobj overflowing on a relative
    /// index before the first texture coordinate): an error at its line now.
    #[test]
    fn relative_indices_before_the_first_element_are_errors() {
        let obj = include_bytes!("../../tests/data/fuzz/obj_mtl-relative-index-overflow.obj");
        let e = parse_obj(Path::new("f.obj"), obj, &|_| None).unwrap_err();
        assert!(matches!(e, Error::Input { .. }), "{e}");
        let ok = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf -3/-1 -2/1 -1/1\n";
        let parts = parse_obj(Path::new("f.obj"), ok, &|_| None).unwrap();
        assert_eq!(parts[0].0.indices.len(), 1);
    }
}
