//! TOML scene files → [`Scene`]. The format is documented in `docs/scene-format.md`.
//!
//! Parsing goes through plain serde structs whose leaves are `Spanned`, so every
//! error — TOML syntax, an unknown key, a wrong type, a bad value found while
//! validating — can name the line it comes from.

use std::ops::Range;
use std::path::{Path, PathBuf};

use glam::{DMat4, DVec3, Mat4, Vec3};
use serde::{Deserialize, Deserializer};
use toml::Spanned;

use super::materials::{self, ShaderTable};
use super::{HiderKind, ImageSettings, Object, RenderSettings, Scene, Shape, MAX_IMAGE_SIDE};
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::filter::FilterKind;
use crate::geometry::bicubic::{Basis, BezierPatch};
use crate::geometry::mesh::TriangleMesh;
use crate::shading::{Material, NodeRegistry};

/// A number of the file (integer or float), finite *as the f32 it is stored in*:
/// every numeric key of every table goes through here, so a value such as `1e39`
/// (finite in the file's f64, +inf as an f32) is refused at its own line, for the
/// keys there are and the ones still to come.
#[derive(Clone, Copy, Debug)]
struct Num(f64);

/// Why `v` cannot be stored as a finite f32, if it cannot. The message starts with
/// [`NUM_RANGE`]; the parser puts the key in front (`shading_rate must be ...`).
fn f32_range_problem(v: f64) -> Option<String> {
    if !v.is_finite() {
        Some(format!("{NUM_RANGE}, got non-finite number {v}"))
    } else if v.abs() > f64::from(f32::MAX) {
        Some(format!(
            "{NUM_RANGE} in single precision (at most {:e} in magnitude), got {v:e}",
            f32::MAX
        ))
    } else {
        None
    }
}

const NUM_RANGE: &str = "must be finite";

/// The bare key assigned on the line holding byte `offset` (`key = …`), if any.
fn key_on_line(text: &str, offset: usize) -> Option<&str> {
    let start = text[..offset.min(text.len())]
        .rfind('\n')
        .map_or(0, |i| i + 1);
    let line = text[start..].lines().next()?;
    let key = line.split_once('=')?.0.trim();
    let bare = !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    bare.then_some(key)
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Num;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number")
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> std::result::Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> std::result::Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> std::result::Result<Num, E> {
                match f32_range_problem(v) {
                    None => Ok(Num(v)),
                    Some(msg) => Err(E::custom(msg)),
                }
            }
        }
        d.deserialize_any(V)
    }
}

type V3 = [Num; 3];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    image: Option<RawImage>,
    render: Option<RawRender>,
    camera: Option<Spanned<RawCamera>>,
    #[serde(default)]
    light: Vec<Spanned<ShaderTable>>,
    #[serde(default)]
    material: Vec<Spanned<ShaderTable>>,
    #[serde(default)]
    displacement: Vec<Spanned<ShaderTable>>,
    atmosphere: Option<Spanned<ShaderTable>>,
    #[serde(default)]
    object: Vec<Spanned<RawObject>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawImage {
    width: Option<Spanned<i64>>,
    height: Option<Spanned<i64>>,
    samples: Option<Spanned<i64>>,
    background: Option<Spanned<V3>>,
    filter: Option<Spanned<String>>,
    filter_width: Option<Spanned<Num>>,
    seed: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRender {
    hider: Option<Spanned<String>>,
    shading_rate: Option<Spanned<Num>>,
    flatness: Option<Spanned<Num>>,
    bucket_size: Option<Spanned<i64>>,
    strip_height: Option<Spanned<i64>>,
    patch_dice: Option<Spanned<i64>>,
    reyes_interpolation: Option<Spanned<String>>,
    occlusion_culling: Option<bool>,
    depth_coherence: Option<bool>,
    invisibility_coherence: Option<bool>,
    coverage: Option<Spanned<String>>,
    othreshold: Option<Spanned<Num>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    eye: Spanned<V3>,
    look_at: Spanned<V3>,
    up: Option<Spanned<V3>>,
    fov_y: Option<Spanned<Num>>,
    near: Option<Spanned<Num>>,
    far: Option<Spanned<Num>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    name: Option<String>,
    file: Option<Spanned<String>>,
    material: Option<Spanned<String>>,
    two_sided: Option<bool>,
    shading_rate: Option<Spanned<Num>>,
    #[serde(default)]
    transform: Vec<Spanned<RawTransform>>,
    points: Option<Spanned<Vec<V3>>>,
    basis: Option<Spanned<toml::Value>>,
    vertices: Option<Spanned<Vec<V3>>>,
    nu: Option<Spanned<i64>>,
    nv: Option<Spanned<i64>>,
    uwrap: Option<bool>,
    vwrap: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTransform {
    translate: Option<V3>,
    rotate: Option<[Num; 4]>,
    scale: Option<V3>,
    matrix: Option<Vec<Num>>,
}

/// Error-reporting context: the file and its text.
struct Ctx<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, span: Range<usize>, msg: impl Into<String>) -> Error {
        Error::at_offset(self.path, self.text, span.start, msg)
    }

    fn folder(&self) -> PathBuf {
        self.path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default()
    }
}

fn v3(v: &V3) -> Vec3 {
    Vec3::new(v[0].0 as f32, v[1].0 as f32, v[2].0 as f32)
}

fn f32_of(n: &Spanned<Num>) -> f32 {
    n.get_ref().0 as f32
}

/// An integer key within [lo, hi].
fn int_in(
    c: &Ctx,
    v: &Option<Spanned<i64>>,
    key: &str,
    lo: i64,
    hi: i64,
    default: i64,
) -> Result<i64> {
    match v {
        None => Ok(default),
        Some(s) => {
            let x = *s.get_ref();
            if x < lo || x > hi {
                Err(c.err(
                    s.span(),
                    format!("{key} must be between {lo} and {hi}, got {x}"),
                ))
            } else {
                Ok(x)
            }
        }
    }
}

/// A number > 0 (or ≥ 0 with `allow_zero`).
fn positive(
    c: &Ctx,
    v: &Option<Spanned<Num>>,
    key: &str,
    default: f32,
    allow_zero: bool,
) -> Result<f32> {
    match v {
        None => Ok(default),
        Some(s) => {
            let x = f32_of(s);
            if x > 0.0 || (allow_zero && x == 0.0) {
                Ok(x)
            } else {
                let what = if allow_zero { ">= 0" } else { "> 0" };
                Err(c.err(s.span(), format!("{key} must be {what}, got {x}")))
            }
        }
    }
}

/// A shading rate (`[render]` or per object): > 0 and finite as an f32 (a file
/// number beyond f32's range would otherwise become infinity).
fn parse_shading_rate(c: &Ctx, v: &Option<Spanned<Num>>) -> Result<Option<f32>> {
    let Some(s) = v else { return Ok(None) };
    let x = positive(c, v, "shading_rate", 1.0, false)?;
    if !x.is_finite() {
        return Err(c.err(
            s.span(),
            format!(
                "shading_rate must be finite (at most {:e}), got {:e}",
                f32::MAX,
                s.get_ref().0
            ),
        ));
    }
    Ok(Some(x))
}

fn color(c: &Ctx, v: &Option<Spanned<V3>>, key: &str, default: Vec3) -> Result<Vec3> {
    match v {
        None => Ok(default),
        Some(s) => {
            let col = v3(s.get_ref());
            if col.min_element() < 0.0 {
                return Err(c.err(s.span(), format!("{key} components must be >= 0")));
            }
            Ok(col)
        }
    }
}

pub(super) fn parse_scene(
    path: &Path,
    text: &str,
    registry: &NodeRegistry,
    hide: &[String],
) -> Result<Scene> {
    let c = Ctx { path, text };
    let mut raw: RawScene = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(1, |s| crate::error::line_of(text, s.start));
        // toml's message repeats the source excerpt; keep the first line only.
        let mut msg = e
            .message()
            .lines()
            .next()
            .unwrap_or("invalid TOML")
            .to_string();
        if msg.starts_with(NUM_RANGE) {
            let key = e.span().and_then(|s| key_on_line(text, s.start));
            msg = format!("{} {msg}", key.unwrap_or("a number"));
        }
        Error::input(path, line, msg)
    })?;

    let image = parse_image(&c, raw.image.as_ref())?;
    let render = parse_render(&c, raw.render.as_ref())?;
    let camera = match &raw.camera {
        None => return Err(Error::input(path, 1, "missing [camera] table")),
        Some(cam) => parse_camera(&c, cam)?,
    };
    let env = materials::Env {
        path,
        text,
        registry,
        textures: Default::default(),
    };
    let lights = materials::parse_lights(&env, &mut raw.light)?;
    let displacements = materials::parse_displacements(&env, &mut raw.displacement)?;
    let (mut materials, material_locs) =
        materials::parse_materials(&env, &mut raw.material, &displacements)?;
    let atmosphere = materials::parse_atmosphere(&env, raw.atmosphere.as_mut())?;
    let origin = Scene::origin_for(&camera);
    let mut objects = Vec::new();
    let stored_to_camera = camera.projection_about(origin, 1, 1).stored_to_camera;
    if let Some(h) = hide.iter().find(|h| {
        !raw.object
            .iter()
            .any(|o| o.get_ref().name.as_ref() == Some(*h))
    }) {
        return Err(Error::Usage(format!(
            "{}: no object is named \"{h}\"",
            path.display()
        )));
    }
    for (i, o) in raw.object.iter().enumerate() {
        if o.get_ref().name.as_ref().is_some_and(|n| hide.contains(n)) {
            continue;
        }
        let first = objects.len();
        parse_object(&c, o, i, origin, &mut materials, &mut objects)?;
        check_positions(&c, o, &objects[first..], origin, &stored_to_camera)?;
    }
    // Textures are opened only for the materials an object uses (an unused
    // textured material needs no file), after everything is compiled.
    for (i, m) in materials.iter().enumerate() {
        if !objects.iter().any(|o| o.material == i) {
            continue;
        }
        let at = material_locs
            .get(i)
            .cloned()
            .unwrap_or(crate::shading::Loc {
                file: std::sync::Arc::from(path),
                line: 1,
            });
        materials::open_textures(&m.surface, &at)?;
        if let Some(d) = &m.displacement {
            materials::open_textures(d, &at)?;
        }
    }
    Ok(Scene {
        image,
        render,
        origin,
        camera,
        lights,
        materials,
        atmosphere,
        objects,
        output: Default::default(),
        warnings: Vec::new(),
    })
}

fn parse_image(c: &Ctx, raw: Option<&RawImage>) -> Result<ImageSettings> {
    let d = ImageSettings::default();
    let Some(r) = raw else { return Ok(d) };
    let max = i64::from(MAX_IMAGE_SIDE);
    let filter = match &r.filter {
        None => d.filter,
        Some(s) => FilterKind::from_name(s.get_ref()).ok_or_else(|| {
            c.err(
                s.span(),
                format!(
                    "unknown filter \"{}\" (expected one of {})",
                    s.get_ref(),
                    FilterKind::NAMES.join(", ")
                ),
            )
        })?,
    };
    let filter_width = positive(c, &r.filter_width, "filter_width", d.filter_width, false)?;
    if filter_width > 32.0 {
        let s = r.filter_width.as_ref().expect("set when > default");
        return Err(c.err(
            s.span(),
            format!("filter_width must be at most 32 pixels, got {filter_width}"),
        ));
    }
    Ok(ImageSettings {
        width: int_in(c, &r.width, "width", 1, max, i64::from(d.width))? as u32,
        height: int_in(c, &r.height, "height", 1, max, i64::from(d.height))? as u32,
        samples: int_in(c, &r.samples, "samples", 1, 4096, i64::from(d.samples))? as u32,
        background: color(c, &r.background, "background", d.background)?,
        filter,
        filter_width,
        seed: int_in(c, &r.seed, "seed", 0, i64::MAX, 0)? as u64,
    })
}

fn parse_render(c: &Ctx, raw: Option<&RawRender>) -> Result<RenderSettings> {
    let d = RenderSettings::default();
    let Some(r) = raw else { return Ok(d) };
    let hider = match &r.hider {
        None => d.hider,
        Some(s) => super::parse_hider(s.get_ref()).map_err(|m| c.err(s.span(), m))?,
    };
    let othreshold = positive(c, &r.othreshold, "othreshold", d.othreshold, false)?;
    if othreshold > 1.0 {
        let s = r.othreshold.as_ref().expect("given when above the default");
        return Err(c.err(
            s.span(),
            format!("othreshold must be in (0, 1], got {othreshold}"),
        ));
    }
    Ok(RenderSettings {
        othreshold,
        hider,
        shading_rate: parse_shading_rate(c, &r.shading_rate)?.unwrap_or(d.shading_rate),
        flatness: positive(c, &r.flatness, "flatness", d.flatness, false)?,
        // Unset stays unset: the hider rendering the scene picks its default.
        bucket_size: match &r.bucket_size {
            None => None,
            v => Some(int_in(c, v, "bucket_size", 1, 4096, 0)? as u32),
        },
        strip_height: int_in(
            c,
            &r.strip_height,
            "strip_height",
            1,
            65536,
            i64::from(RenderSettings::default_strip_height(hider)),
        )? as u32,
        patch_dice: int_in(
            c,
            &r.patch_dice,
            "patch_dice",
            1,
            256,
            i64::from(d.patch_dice),
        )? as u32,
        reyes_smooth: match &r.reyes_interpolation {
            None => d.reyes_smooth,
            Some(s) => match s.get_ref().as_str() {
                "smooth" => true,
                "flat" => false,
                other => {
                    return Err(c.err(
                        s.span(),
                        format!(
                            "unknown reyes_interpolation \"{other}\" (expected smooth or flat)"
                        ),
                    ))
                }
            },
        },
        occlusion_culling: r.occlusion_culling.unwrap_or(d.occlusion_culling),
        depth_coherence: r.depth_coherence.unwrap_or(d.depth_coherence),
        invisibility_coherence: r.invisibility_coherence.unwrap_or(d.invisibility_coherence),
        exact_coverage: match &r.coverage {
            None => d.exact_coverage,
            Some(s) => {
                let exact = super::parse_coverage(s.get_ref()).map_err(|m| c.err(s.span(), m))?;
                if exact && hider != HiderKind::Scanline {
                    return Err(c.err(
                        s.span(),
                        "coverage = \"exact\" needs hider = \"scanline\"".to_string(),
                    ));
                }
                exact
            }
        },
    })
}

fn parse_camera(c: &Ctx, cam: &Spanned<RawCamera>) -> Result<Camera> {
    let r = cam.get_ref();
    let camera = Camera {
        eye: v3(r.eye.get_ref()),
        look_at: v3(r.look_at.get_ref()),
        up: r.up.as_ref().map_or(Vec3::Y, |u| v3(u.get_ref())),
        fov_y: r.fov_y.as_ref().map_or(45.0, f32_of),
        near: r.near.as_ref().map_or(0.1, f32_of),
        far: r.far.as_ref().map_or(1.0e4, f32_of),
        view: None,
    };
    camera.validate().map_err(|m| {
        // Point at the key most likely at fault.
        let span = if m.contains("too far") || m.contains("must be finite") {
            Some(r.eye.span())
        } else if m.starts_with("near") || m.contains("far (") {
            r.near.as_ref().or(r.far.as_ref()).map(|s| s.span())
        } else if m.contains("fov") {
            r.fov_y.as_ref().map(|s| s.span())
        } else if m.contains("up") {
            r.up.as_ref().map(|s| s.span())
        } else {
            Some(r.look_at.span())
        };
        c.err(span.unwrap_or(cam.span()), m)
    })?;
    Ok(camera)
}

/// Every position of an object must stay finite as an f32 through its transform
/// (world space) and the camera's (camera space, where the hiders work): a point
/// at 3e38 scaled by 2, or a world point far beyond an eye far from the origin,
/// overflows there and would reach the hiders as inf/NaN.
fn check_positions(
    c: &Ctx,
    o: &Spanned<RawObject>,
    objects: &[Object],
    origin: DVec3,
    stored_to_camera: &DMat4,
) -> Result<()> {
    for obj in objects {
        let fit = match &obj.shape {
            Shape::Mesh(m) => {
                positions_fit(&m.positions, std::slice::from_ref, origin, stored_to_camera)
            }
            Shape::Patches(ps) => positions_fit(ps, |p| &p.cp, origin, stored_to_camera),
            // Not made by scene files (RIB only, which checks its own).
            Shape::Quadric(_) => true,
        };
        if !fit {
            return Err(c.err(
                o.get_ref().kind.span(),
                "object positions overflow single precision once transformed to world or camera space",
            ));
        }
    }
    Ok(())
}

/// Are the points of `items` (`points_of` each; stored relative to `origin`,
/// f32) finite, and do the world points (`p + origin`) and camera points
/// (`stored_to_camera · p`), formed in f64, fit f32?
///
/// Usually decided on the points' bound: every point of a box maps into the
/// convex hull of its corners' images (both maps are affine), so if the corners
/// land well inside the range (half of it: a margin far beyond f64 rounding) so
/// do the points. Otherwise point by point. (At 32 768 teapot patches
/// transforming every point was a tenth of the load.) On a pool the bound is
/// taken by all its threads: min, max and `&` give the same result in any
/// grouping.
fn positions_fit<T: Sync>(
    items: &[T],
    points_of: impl Fn(&T) -> &[Vec3] + Sync,
    origin: DVec3,
    stored_to_camera: &DMat4,
) -> bool {
    use rayon::prelude::*;
    let within = |q: DVec3, lim: f64| q.abs().max_element() <= lim;
    let images_within = |q: DVec3, lim: f64| {
        within(q + origin, lim) && within(stored_to_camera.transform_point3(q), lim)
    };
    let max = f64::from(f32::MAX);
    type Bound = (Vec3, Vec3, bool);
    let empty: Bound = (Vec3::INFINITY, Vec3::NEG_INFINITY, true);
    let bound_of = |chunk: &[T]| -> Bound {
        let (mut lo, mut hi, mut finite) = empty;
        for p in chunk.iter().flat_map(&points_of) {
            finite &= p.is_finite();
            (lo, hi) = (lo.min(*p), hi.max(*p));
        }
        (lo, hi, finite)
    };
    let join = |a: Bound, b: Bound| (a.0.min(b.0), a.1.max(b.1), a.2 & b.2);
    let (lo, hi, finite) = if crate::pool::on_pool() {
        items.par_chunks(4096).map(bound_of).reduce(|| empty, join)
    } else {
        bound_of(items)
    };
    if !finite {
        return false;
    }
    let corners_safe = (0..8).all(|k| {
        let corner = glam::BVec3::new(k & 1 != 0, k & 2 != 0, k & 4 != 0);
        images_within(Vec3::select(corner, hi, lo).as_dvec3(), 0.5 * max)
    });
    corners_safe
        || items
            .iter()
            .flat_map(&points_of)
            .all(|p| images_within(p.as_dvec3(), max))
}

/// Composes the object's transform list like RenderMan: each entry post-multiplies
/// the current transform, so the *last* entry is applied to the points first.
///
/// Composed and applied in f64 (from the file's f32 numbers): far from the world
/// origin f32 products lose the object's own detail (see [`Scene::origin`]).
fn parse_transform(c: &Ctx, list: &[Spanned<RawTransform>]) -> Result<DMat4> {
    let mut m = DMat4::IDENTITY;
    for t in list {
        let r = t.get_ref();
        let given = r.translate.is_some() as u8
            + r.rotate.is_some() as u8
            + r.scale.is_some() as u8
            + r.matrix.is_some() as u8;
        if given != 1 {
            return Err(c.err(
                t.span(),
                "each transform entry needs exactly one of translate, rotate, scale, matrix",
            ));
        }
        let step = if let Some(v) = &r.translate {
            DMat4::from_translation(v3(v).as_dvec3())
        } else if let Some(v) = &r.rotate {
            let axis = Vec3::new(v[1].0 as f32, v[2].0 as f32, v[3].0 as f32);
            let axis = axis
                .try_normalize()
                .ok_or_else(|| c.err(t.span(), "rotation axis must not be zero"))?;
            DMat4::from_axis_angle(axis.as_dvec3(), f64::from(v[0].0 as f32).to_radians())
        } else if let Some(v) = &r.scale {
            let s = v3(v);
            if s.x * s.y * s.z == 0.0 {
                return Err(c.err(t.span(), "scale factors must not be zero"));
            }
            DMat4::from_scale(s.as_dvec3())
        } else {
            let v = r.matrix.as_ref().expect("one is set");
            if v.len() != 16 {
                return Err(c.err(
                    t.span(),
                    format!("matrix needs 16 numbers, got {}", v.len()),
                ));
            }
            // RenderMan order: row vectors, translation in elements 12..14, which is
            // glam's column-major layout.
            let a: Vec<f32> = v.iter().map(|n| n.0 as f32).collect();
            let mm = Mat4::from_cols_slice(&a);
            if mm.determinant() == 0.0 {
                return Err(c.err(t.span(), "matrix is singular"));
            }
            mm.as_dmat4()
        };
        m *= step;
        // The composed matrix fits f32 (the object transform shaders see is f32)
        // and is invertible (normals use its inverse transpose).
        if !m.as_mat4().is_finite() {
            return Err(c.err(t.span(), "transform overflows single precision"));
        }
        // Inverted in f64: glam's f32 inverse overflows through the determinant
        // for large but legal scales (1e30³), whose inverse is fine.
        let inv = m.inverse();
        if m.determinant() == 0.0 || !inv.is_finite() || !inv.as_mat4().is_finite() {
            return Err(c.err(
                t.span(),
                "transform is singular in single precision (factors too small or too large)",
            ));
        }
    }
    Ok(m)
}

fn parse_object(
    c: &Ctx,
    o: &Spanned<RawObject>,
    index: usize,
    origin: DVec3,
    materials: &mut Vec<Material>,
    objects: &mut Vec<Object>,
) -> Result<()> {
    let r = o.get_ref();
    let kind = r.kind.get_ref().as_str();
    let xf64 = parse_transform(c, &r.transform)?;
    // Object → world for shaders ("object" space), and object → stored geometry.
    let xf = xf64.as_mat4();
    let patch_xf = |p: &BezierPatch| p.transform_about(&xf64, origin);
    let two_sided = r.two_sided.unwrap_or(true);
    let shading_rate = parse_shading_rate(c, &r.shading_rate)?;
    let name = r.name.clone().unwrap_or_else(|| format!("object{index}"));
    let material = match &r.material {
        Some(m) => Some(
            materials
                .iter()
                .position(|x| &x.name == m.get_ref())
                .ok_or_else(|| c.err(m.span(), format!("unknown material \"{}\"", m.get_ref())))?,
        ),
        None => None,
    };
    fn default_material(materials: &mut Vec<Material>) -> usize {
        if let Some(i) = materials.iter().position(|m| m.name == "default") {
            return i;
        }
        materials.push(Material::default_named("default"));
        materials.len() - 1
    }
    // A patch object: the patches (world space) with the object's material.
    let push_patches =
        |objects: &mut Vec<Object>, materials: &mut Vec<Material>, patches: Vec<BezierPatch>| {
            let material = material.unwrap_or_else(|| default_material(materials));
            objects.push(Object {
                name: name.clone(),
                shape: Shape::Patches(patches),
                material,
                two_sided,
                shading_rate,
                transform: xf,
                parametric: Default::default(),
            });
        };
    let file = |what: &str| -> Result<(PathBuf, Range<usize>)> {
        let f = r
            .file
            .as_ref()
            .ok_or_else(|| c.err(r.kind.span(), format!("{what} object needs `file`")))?;
        Ok((c.folder().join(f.get_ref()), f.span()))
    };
    // A file that cannot be read is reported at the scene's `file =` line.
    let open_err = |e: Error, span: Range<usize>| match e {
        Error::Io { path, source } => {
            c.err(span, format!("cannot read {}: {source}", path.display()))
        }
        other => other,
    };
    match kind {
        "mesh" => {
            let (path, span) = file("mesh")?;
            let parts = super::obj::load_obj(&path).map_err(|e| open_err(e, span))?;
            for (k, (mut mesh, mtl)) in parts.into_iter().enumerate() {
                mesh.transform_about(&xf64, origin);
                let mat = match (material, mtl) {
                    (Some(m), _) => m,
                    (None, Some(mut m)) => {
                        m.name = format!("{name}:{}", m.name);
                        materials.push(m);
                        materials.len() - 1
                    }
                    (None, None) => default_material(materials),
                };
                objects.push(Object {
                    name: if k == 0 {
                        name.clone()
                    } else {
                        format!("{name}.{k}")
                    },
                    shape: Shape::Mesh(mesh),
                    material: mat,
                    two_sided,
                    shading_rate,
                    transform: xf,
                    parametric: Default::default(),
                });
            }
        }
        "patches" => {
            let (path, span) = file("patches")?;
            let patches = super::teaset::load_teaset(&path).map_err(|e| open_err(e, span))?;
            // In place: a 32 768-patch file's second 6 MB copy was page faults
            // the patch-count scaling curve paid for.
            let mut patches = patches;
            // On a pool (the CLI loads on one of --threads workers), by all of it.
            if crate::pool::on_pool() {
                use rayon::prelude::*;
                patches.par_iter_mut().for_each(|p| *p = patch_xf(p));
            } else {
                patches.iter_mut().for_each(|p| *p = patch_xf(p));
            }
            push_patches(objects, materials, patches);
        }
        "bicubic" => {
            let pts = r
                .points
                .as_ref()
                .ok_or_else(|| c.err(r.kind.span(), "bicubic object needs `points`"))?;
            if pts.get_ref().len() != 16 {
                return Err(c.err(
                    pts.span(),
                    format!(
                        "bicubic points needs 16 control points, got {}",
                        pts.get_ref().len()
                    ),
                ));
            }
            let mut cp = [Vec3::ZERO; 16];
            for (dst, p) in cp.iter_mut().zip(pts.get_ref()) {
                *dst = v3(p);
            }
            let (ub, vb) = parse_basis(c, r.basis.as_ref())?;
            let patch = patch_xf(&BezierPatch::from_basis(&cp, &ub, &vb));
            push_patches(objects, materials, vec![patch]);
        }
        "patchmesh" => {
            // RenderMan `PatchMesh "bicubic" nu uwrap nv vwrap`: an nu×nv grid of
            // control points (u fastest), cut into patches by the bases' steps.
            let pts = r
                .points
                .as_ref()
                .ok_or_else(|| c.err(r.kind.span(), "patchmesh object needs `points`"))?;
            let need = |v: &Option<Spanned<i64>>, key: &str| -> Result<usize> {
                let v = v
                    .as_ref()
                    .ok_or_else(|| c.err(r.kind.span(), format!("patchmesh object needs `{key}`")))?;
                usize::try_from(*v.get_ref())
                    .ok()
                    .filter(|&n| (1..=1 << 16).contains(&n))
                    .ok_or_else(|| c.err(v.span(), format!("{key} must be between 1 and 65536")))
            };
            let (nu, nv) = (need(&r.nu, "nu")?, need(&r.nv, "nv")?);
            let cp: Vec<Vec3> = pts.get_ref().iter().map(v3).collect();
            if cp.len() != nu * nv {
                return Err(c.err(
                    pts.span(),
                    format!("patchmesh needs nu × nv = {} points, got {}", nu * nv, cp.len()),
                ));
            }
            let (ub, vb) = parse_basis(c, r.basis.as_ref())?;
            let (uwrap, vwrap) = (r.uwrap.unwrap_or(false), r.vwrap.unwrap_or(false));
            let patches = crate::geometry::patchmesh::patch_mesh(&cp, nu, nv, &ub, &vb, uwrap, vwrap)
                .map_err(|m| c.err(r.kind.span(), format!("patchmesh: {m}")))?;
            let patches = patches.iter().map(patch_xf).collect();
            push_patches(objects, materials, patches);
        }
        "polygon" => {
            let vs = r
                .vertices
                .as_ref()
                .ok_or_else(|| c.err(r.kind.span(), "polygon object needs `vertices`"))?;
            let n = vs.get_ref().len();
            if n < 3 {
                return Err(c.err(
                    vs.span(),
                    format!("polygon needs at least 3 vertices, got {n}"),
                ));
            }
            // RenderMan `Polygon`: convex and planar, so a fan triangulates it.
            let mut mesh = TriangleMesh {
                positions: vs.get_ref().iter().map(v3).collect(),
                indices: (1..n as u32 - 1).map(|k| [0, k, k + 1]).collect(),
                ..Default::default()
            };
            mesh.transform_about(&xf64, origin);
            mesh.compute_vertex_normals();
            let material = material.unwrap_or_else(|| default_material(materials));
            objects.push(Object {
                name,
                shape: Shape::Mesh(mesh),
                material,
                two_sided,
                shading_rate,
                transform: xf,
                parametric: Default::default(),
            });
        }
        other => {
            return Err(c.err(
                r.kind.span(),
                format!(
                "unknown object type \"{other}\" (expected one of mesh, patches, bicubic, patchmesh, polygon)"
            ),
            ))
        }
    }
    Ok(())
}

/// `basis = "bezier"` (both directions) or `basis = ["b-spline", "bezier"]` (u, v).
fn parse_basis(c: &Ctx, v: Option<&Spanned<toml::Value>>) -> Result<(Basis, Basis)> {
    let Some(v) = v else {
        return Ok((Basis::BEZIER, Basis::BEZIER));
    };
    let one = |name: &toml::Value| -> Result<Basis> {
        let s = name
            .as_str()
            .ok_or_else(|| c.err(v.span(), "basis names must be strings"))?;
        Basis::by_name(s).ok_or_else(|| {
            c.err(
                v.span(),
                format!("unknown basis \"{s}\" (expected one of bezier, b-spline, catmull-rom, hermite)"),
            )
        })
    };
    match v.get_ref() {
        toml::Value::Array(a) if a.len() == 2 => Ok((one(&a[0])?, one(&a[1])?)),
        toml::Value::Array(_) => {
            Err(c.err(v.span(), "basis must be one name or a [u, v] pair of names"))
        }
        other => {
            let b = one(other)?;
            Ok((b, b))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_fit_by_bound_or_else_point_by_point() {
        // Serially and on a pool (the bound taken in parallel chunks), with the
        // bad point in a later chunk than the first.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        for on_pool in [false, true] {
            let run = |f: &(dyn Fn() -> bool + Sync)| {
                if on_pool {
                    pool.install(f)
                } else {
                    f()
                }
            };
            let rot = DMat4::from_rotation_z(std::f64::consts::FRAC_PI_4);
            let fit = |pts: &[Vec3], m: &DMat4| {
                let mut all = vec![Vec3::splat(0.5); 5000];
                all.extend_from_slice(pts);
                run(&|| positions_fit(&all, std::slice::from_ref, DVec3::ZERO, m))
            };
            let small = [Vec3::ZERO, Vec3::ONE];
            assert!(fit(&small, &rot));
            // The bound's corner (2.5e38, 2.5e38) turns onto the y axis at 3.5e38,
            // past f32::MAX; the points themselves only reach 1.8e38.
            let wide = [Vec3::new(2.5e38, 0.0, 0.0), Vec3::new(0.0, 2.5e38, 0.0)];
            assert!(fit(&wide, &rot));
            let far = [Vec3::new(2.5e38, 2.5e38, 0.0)];
            assert!(!fit(&far, &rot));
            assert!(fit(&far, &DMat4::IDENTITY));
            assert!(!fit(&[Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)], &rot));
            assert!(!fit(
                &[Vec3::new(f32::INFINITY, 0.0, 0.0)],
                &DMat4::IDENTITY
            ));
            // World points too: a far origin.
            let at = |o: f64| {
                run(&|| {
                    positions_fit(
                        &far,
                        std::slice::from_ref,
                        DVec3::splat(o),
                        &DMat4::IDENTITY,
                    )
                })
            };
            assert!(at(1e37) && !at(1e38));
        }
    }
}
