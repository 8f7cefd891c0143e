//! Image textures (Foley §16.3.2, §17.4.2–17.4.3; RenderMan `texture()`,
//! `environment()`): files read once, shared by every thread, filtered over each
//! point's footprint.
//!
//! * `point` — the nearest texel of the full-resolution image (aliases).
//! * `bilinear` — the four nearest texels of the full-resolution image.
//! * `trilinear` — Williams' MIP map: bilinear in the two pyramid levels around the
//!   footprint's size, blended (`level`).
//! * `sat` — Crow's summed-area table: the box mean over the footprint's bounding
//!   rectangle (`sat`).
//! * `ewa` — Heckbert's elliptical weighted average over the MIP level of the
//!   footprint's minor axis (`ewa`).
//!
//! The footprint is the pixel's image in texture space: the screen derivatives
//! (∂s/∂x, ∂t/∂x) and (∂s/∂y, ∂t/∂y), which the compiler derives from the hiders'
//! analytic (scan-line) or grid-difference (Reyes) derivatives — whatever node
//! computes s and t. `blur` widens it by a distance in texture space and `width`
//! scales it (RenderMan's options of those names).
//!
//! Textures are opened only when a live node of a used material reads them (the
//! scene loader opens them after compiling, so a missing file is a load error with
//! the node's line); the MIP pyramid and the summed-area table are built on their
//! first use. 8-bit images stay 8-bit at every level.

pub mod cube;
mod ewa;
mod level;
mod load;
mod sat;
mod trilinear;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use glam::Vec3;

use super::eval::Lane;
use level::Level;
use sat::Sat;

/// How a lookup filters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Filter {
    Point,
    Bilinear,
    Trilinear,
    Sat,
    Ewa,
}

impl Filter {
    pub const NAMES: &'static [&'static str] = &["point", "bilinear", "trilinear", "sat", "ewa"];

    pub fn from_name(s: &str) -> Option<Filter> {
        Some(match s {
            "point" => Filter::Point,
            "bilinear" => Filter::Bilinear,
            "trilinear" => Filter::Trilinear,
            "sat" => Filter::Sat,
            "ewa" => Filter::Ewa,
            _ => return None,
        })
    }

    /// Whether it reads the footprint (the derivatives of s and t).
    pub fn needs_footprint(self) -> bool {
        matches!(self, Filter::Trilinear | Filter::Sat | Filter::Ewa)
    }
}

/// The filter of lookups that name none. Chosen from the measurements in
/// docs/benchmarks.md ("Texture filters").
pub const DEFAULT_FILTER: Filter = Filter::Trilinear;

/// What lies beyond [0, 1] in s or t.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Wrap {
    Periodic,
    Clamp,
    Black,
}

impl Wrap {
    pub const NAMES: &'static [&'static str] = &["periodic", "clamp", "black"];

    pub fn from_name(s: &str) -> Option<Wrap> {
        Some(match s {
            "periodic" => Wrap::Periodic,
            "clamp" => Wrap::Clamp,
            "black" => Wrap::Black,
            _ => return None,
        })
    }
}

/// How 8-bit texels are decoded: colour images are sRGB-encoded; data (bump
/// heights, masks) is linear. Float images are always linear.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ColorSpace {
    Srgb,
    Linear,
}

/// One image with the filtering structures built from it on first use.
struct Image {
    base: Level,
    pyramid: OnceLock<Vec<Level>>,
    sat: OnceLock<Sat>,
}

impl Image {
    fn new(base: Level) -> Image {
        Image {
            base,
            pyramid: OnceLock::new(),
            sat: OnceLock::new(),
        }
    }

    fn bytes(&self) -> usize {
        let pyr: usize = self
            .pyramid
            .get()
            .map_or(0, |p| p.iter().skip(1).map(Level::bytes).sum());
        self.base.bytes() + pyr + self.sat.get().map_or(0, Sat::bytes)
    }

    fn levels(&self, cs: ColorSpace) -> &[Level] {
        self.pyramid.get_or_init(|| level::pyramid(&self.base, cs))
    }

    /// RGBA at (s, t) filtered over the footprint axes d0, d1 (texture space).
    fn lookup(&self, q: &Query, cs: ColorSpace) -> [f32; 4] {
        let l = self;
        let (s, t) = (q.s, q.t);
        match q.filter {
            Filter::Point => l.base.point(s, t, q.swrap, q.twrap, cs),
            Filter::Bilinear => l.base.bilinear(s, t, q.swrap, q.twrap, cs),
            Filter::Trilinear => {
                let fp = Footprints {
                    s: &[q.s],
                    t: &[q.t],
                    dsx: &[q.d0[0]],
                    dtx: &[q.d0[1]],
                    dsy: &[q.d1[0]],
                    dty: &[q.d1[1]],
                };
                let mut c = [[0f32; 1]; 4];
                let out = c.each_mut().map(|c| &mut c[..]);
                trilinear::lookup(self.levels(cs), &fp, q.swrap, q.twrap, cs, out);
                c.map(|c| c[0])
            }
            Filter::Sat => {
                let sat = l.sat.get_or_init(|| Sat::build(&l.base, cs));
                let (w, h) = (f64::from(l.base.w as u32), f64::from(l.base.h as u32));
                // The footprint parallelogram's bounding box, at least a texel.
                let hs = (0.5 * (q.d0[0].abs() + q.d1[0].abs()) as f64 * w).max(0.5);
                let ht = (0.5 * (q.d0[1].abs() + q.d1[1].abs()) as f64 * h).max(0.5);
                let (cx, cy) = (f64::from(s) * w, f64::from(t) * h);
                let (hs, ht) = (hs.min(1e9), ht.min(1e9));
                let m = sat.box_mean(cx - hs, cy - ht, cx + hs, cy + ht, q.swrap, q.twrap);
                expand(m, l.base.ch)
            }
            Filter::Ewa => ewa::lookup(self.levels(cs), s, t, q.d0, q.d1, q.swrap, q.twrap, cs),
        }
    }

    /// [`Image::lookup`] of each footprint, into `out` (RGBA planes): trilinear
    /// lookups run as a batch ([`trilinear`]).
    fn lookup_batch(&self, fp: &Footprints, how: How, cs: ColorSpace, mut out: [&mut [f32]; 4]) {
        if how.filter == Filter::Trilinear {
            return trilinear::lookup(self.levels(cs), fp, how.swrap, how.twrap, cs, out);
        }
        for j in 0..fp.len() {
            let c = self.lookup(&fp.query(j, how), cs);
            for (o, c) in out.iter_mut().zip(c) {
                o[j] = c;
            }
        }
    }
}

struct Loaded {
    image: Image,
    /// A cube map's six faces (an image six times as tall as wide), cut out on
    /// first use.
    faces: OnceLock<Vec<Image>>,
}

/// One texture file as a colour space reads it.
pub struct Texture {
    pub path: PathBuf,
    pub colorspace: ColorSpace,
    loaded: OnceLock<Result<Loaded, String>>,
    lookups: AtomicU64,
}

impl std::fmt::Debug for Texture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Texture({}, {:?})", self.path.display(), self.colorspace)
    }
}

impl Texture {
    fn new(path: PathBuf, colorspace: ColorSpace) -> Texture {
        Texture {
            path,
            colorspace,
            loaded: OnceLock::new(),
            lookups: AtomicU64::new(0),
        }
    }

    /// Reads the file (once; later calls return the first result).
    pub fn open(&self) -> Result<(), String> {
        let r = self.loaded.get_or_init(|| {
            let (base, eight) = load::read(&self.path)?;
            let _ = eight;
            Ok(Loaded {
                image: Image::new(base),
                faces: OnceLock::new(),
            })
        });
        r.as_ref().map(|_| ()).map_err(Clone::clone)
    }

    pub fn is_open(&self) -> bool {
        matches!(self.loaded.get(), Some(Ok(_)))
    }

    /// Lookups made so far.
    pub fn lookups(&self) -> u64 {
        self.lookups.load(Ordering::Relaxed)
    }

    /// Bytes held: the image, and the pyramid and table if built.
    pub fn bytes(&self) -> usize {
        match self.loaded.get() {
            Some(Ok(l)) => {
                l.image.bytes()
                    + l.faces
                        .get()
                        .map_or(0, |f| f.iter().map(Image::bytes).sum())
            }
            _ => 0,
        }
    }

    /// (width, height) of the image, if open.
    pub fn size(&self) -> Option<(usize, usize)> {
        match self.loaded.get() {
            Some(Ok(l)) => Some((l.image.base.w, l.image.base.h)),
            _ => None,
        }
    }

    /// RGBA at (s, t) filtered over the footprint axes d0, d1 (texture space).
    pub fn lookup(&self, q: &Query) -> [f32; 4] {
        let Some(Ok(l)) = self.loaded.get() else {
            return [0.0; 4];
        };
        l.image.lookup(q, self.colorspace)
    }

    /// [`Texture::lookup`] of each footprint, into `out` (RGBA planes, each at least
    /// as long as the footprints).
    pub fn lookup_batch(&self, fp: &Footprints, how: How, mut out: [&mut [f32]; 4]) {
        match self.loaded.get() {
            Some(Ok(l)) => l.image.lookup_batch(fp, how, self.colorspace, out),
            _ => {
                for o in &mut out {
                    o[..fp.len()].fill(0.0);
                }
            }
        }
    }

    /// Whether the image is a cube map: six square faces stacked, six times as
    /// tall as wide.
    pub fn is_cube(&self) -> bool {
        matches!(self.size(), Some((w, h)) if h == 6 * w)
    }

    /// [`Texture::lookup`] in face `f` of a cube map (see [`cube`]).
    pub fn lookup_face(&self, f: usize, q: &Query) -> [f32; 4] {
        let Some(Ok(l)) = self.loaded.get() else {
            return [0.0; 4];
        };
        let faces = l.faces.get_or_init(|| {
            let n = l.image.base.w;
            (0..6)
                .map(|k| Image::new(l.image.base.rows(k * n, n)))
                .collect()
        });
        faces[f].lookup(q, self.colorspace)
    }
}

fn expand(c: [f32; 4], ch: usize) -> [f32; 4] {
    match ch {
        1 => [c[0], c[0], c[0], 1.0],
        2 => [c[0], c[0], c[0], c[1]],
        3 => [c[0], c[1], c[2], 1.0],
        _ => c,
    }
}

/// How a run of lookups filters and wraps.
#[derive(Clone, Copy, Debug)]
pub struct How {
    pub filter: Filter,
    pub swrap: Wrap,
    pub twrap: Wrap,
}

/// The footprints of a run of lookups, a slice per coordinate (structure of arrays,
/// as the evaluator holds them): (s, t) and the axes (∂s/∂x, ∂t/∂x), (∂s/∂y, ∂t/∂y)
/// of each. All slices as long as `s`.
#[derive(Clone, Copy, Debug)]
pub struct Footprints<'a> {
    pub s: &'a [f32],
    pub t: &'a [f32],
    pub dsx: &'a [f32],
    pub dtx: &'a [f32],
    pub dsy: &'a [f32],
    pub dty: &'a [f32],
}

impl<'a> Footprints<'a> {
    pub fn len(&self) -> usize {
        self.s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.s.is_empty()
    }

    /// Footprints `j0 .. j0 + m`.
    pub fn range(&self, j0: usize, m: usize) -> Footprints<'a> {
        let r = |v: &'a [f32]| &v[j0..j0 + m];
        Footprints {
            s: r(self.s),
            t: r(self.t),
            dsx: r(self.dsx),
            dtx: r(self.dtx),
            dsy: r(self.dsy),
            dty: r(self.dty),
        }
    }

    /// Footprint `j` as one query.
    pub fn query(&self, j: usize, how: How) -> Query {
        Query {
            s: self.s[j],
            t: self.t[j],
            d0: [self.dsx[j], self.dtx[j]],
            d1: [self.dsy[j], self.dty[j]],
            filter: how.filter,
            swrap: how.swrap,
            twrap: how.twrap,
        }
    }
}

/// One lookup.
#[derive(Clone, Copy, Debug)]
pub struct Query {
    pub s: f32,
    pub t: f32,
    /// Footprint axes: (∂s/∂x, ∂t/∂x) and (∂s/∂y, ∂t/∂y), after blur and width.
    pub d0: [f32; 2],
    pub d1: [f32; 2],
    pub filter: Filter,
    pub swrap: Wrap,
    pub twrap: Wrap,
}

impl Query {
    /// The footprint scaled by `width` and widened by `blur` (RenderMan's texture
    /// options): each axis keeps its direction and grows by blur.
    pub fn widen(mut self, blur: f32, width: f32) -> Query {
        let grow = |d: [f32; 2], fallback: [f32; 2]| {
            let d = [d[0] * width, d[1] * width];
            if blur <= 0.0 {
                return d;
            }
            let l = (d[0] * d[0] + d[1] * d[1]).sqrt();
            if l > 0.0 {
                let k = (l + blur) / l;
                [d[0] * k, d[1] * k]
            } else {
                [fallback[0] * blur, fallback[1] * blur]
            }
        };
        self.d0 = grow(self.d0, [1.0, 0.0]);
        self.d1 = grow(self.d1, [0.0, 1.0]);
        self
    }
}

/// What a texture instruction looks up: the texture, its filter and wrap modes,
/// and whether it returns a colour (RGB) or one channel.
#[derive(Debug)]
pub struct TexOp {
    pub texture: Arc<Texture>,
    pub filter: Filter,
    pub swrap: Wrap,
    pub twrap: Wrap,
    /// `None`: RGB; `Some(c)`: channel c (3 = alpha).
    pub channel: Option<u8>,
    /// Where the node was written (for errors when the file is opened).
    pub loc: super::graph::Loc,
}

impl TexOp {
    /// Runs the lookups of a chunk: `args` are s, t, ∂s/∂x, ∂t/∂x, ∂s/∂y, ∂t/∂y,
    /// blur, width.
    pub(crate) fn eval(&self, a: &[super::eval::Arg], d: &mut [&mut [f32]], n: usize) {
        const CHUNK: usize = super::eval::CHUNK;
        self.texture.lookups.fetch_add(n as u64, Ordering::Relaxed);
        let how = How {
            filter: self.filter,
            swrap: self.swrap,
            twrap: self.twrap,
        };
        // Uniform arguments splatted (the evaluator passes them splatted already; a
        // caller that does not gets the same), the widened footprint, and the RGBA
        // planes the outputs do not take: allocated only when needed (zeroing them
        // all would cost more than the lookups of a chunk's grey texture).
        let uniform = |k: usize| matches!(a[k].lane(0), Lane::U(_));
        let mut splat: [Vec<f32>; 8] = std::array::from_fn(|k| {
            if uniform(k) {
                vec![0f32; n.min(CHUNK)]
            } else {
                Vec::new()
            }
        });
        let mut wide = Vec::new();
        let mut spare: [Vec<f32>; 4] = std::array::from_fn(|k| match self.channel {
            None if k < 3 => Vec::new(),
            Some(ch) if usize::from(ch) == k => Vec::new(),
            _ => vec![0f32; n.min(CHUNK)],
        });
        // The evaluator's chunks are at most CHUNK points; longer runs go in pieces.
        for i0 in (0..n).step_by(CHUNK) {
            let m = (n - i0).min(CHUNK);
            for (k, sp) in splat.iter_mut().enumerate() {
                if let (Lane::U(x), false) = (a[k].lane(0), sp.is_empty()) {
                    sp[..m].fill(x);
                }
            }
            // Argument k over the piece.
            let col = |k: usize| match a[k].lane(0) {
                Lane::V(v) => &v[i0..i0 + m],
                Lane::U(_) => &splat[k][..m],
            };
            let mut fp = Footprints {
                s: col(0),
                t: col(1),
                dsx: col(2),
                dtx: col(3),
                dsy: col(4),
                dty: col(5),
            };
            // RenderMan's defaults (blur 0, width 1) leave the footprint as it is
            // (bit for bit), so the widening is skipped for a piece of defaults.
            let (blur, width) = (col(6), col(7));
            // (A fold, not `all`: no early exit, so it vectorises.)
            let plain = blur
                .iter()
                .zip(width)
                .fold(true, |p, (&b, &w)| p & (b <= 0.0) & (w == 1.0));
            if !plain {
                let w = n.min(CHUNK);
                wide.resize(4 * w, 0.0);
                for j in 0..m {
                    let q = fp.query(j, how).widen(blur[j], width[j]);
                    for (k, x) in [q.d0[0], q.d0[1], q.d1[0], q.d1[1]].into_iter().enumerate() {
                        wide[k * w + j] = x;
                    }
                }
                let (dsx, rest) = wide.split_at(w);
                let (dtx, rest) = rest.split_at(w);
                let (dsy, dty) = rest.split_at(w);
                (fp.dsx, fp.dtx, fp.dsy, fp.dty) = (&dsx[..m], &dtx[..m], &dsy[..m], &dty[..m]);
            }
            // The outputs take their planes directly; the rest go to `spare`.
            let mut planes = spare.each_mut().map(|p| p.get_mut(..m).unwrap_or_default());
            match (self.channel, &mut *d) {
                (None, [r, g, b, ..]) => {
                    planes[0] = &mut r[i0..i0 + m];
                    planes[1] = &mut g[i0..i0 + m];
                    planes[2] = &mut b[i0..i0 + m];
                }
                (Some(ch), [o, ..]) => planes[usize::from(ch.min(3))] = &mut o[i0..i0 + m],
                _ => {}
            }
            self.texture.lookup_batch(&fp, how, planes);
        }
    }
}

/// An environment lookup (Blinn & Newell 1976; Foley §16.6): a latitude–longitude
/// map, or a cube map ([`cube`]: an image six times as tall as wide), read by
/// direction.
#[derive(Debug)]
pub struct EnvOp {
    pub texture: Arc<Texture>,
    pub filter: Filter,
    pub loc: super::graph::Loc,
}

impl EnvOp {
    /// Runs the lookups of a chunk: `args` are R, ∂R/∂x, ∂R/∂y, blur, width. The
    /// footprint in (s, t) is the difference of the map coordinates of R and of
    /// R + ∂R (the seam in s taken the short way round).
    pub(crate) fn eval(&self, a: &[super::eval::Arg], d: &mut [&mut [f32]], n: usize) {
        self.texture.lookups.fetch_add(n as u64, Ordering::Relaxed);
        let diff = |a: (f32, f32), b: (f32, f32)| {
            let mut ds = b.0 - a.0;
            ds -= ds.round();
            [ds, b.1 - a.1]
        };
        if self.texture.is_cube() {
            for i in 0..n {
                let r = a[0].vec3(i);
                let f = cube::face_of(r);
                let c0 = cube::face_st(f, r);
                let at = |dr: Vec3| {
                    let c = cube::face_st(f, r + dr);
                    [c.0 - c0.0, c.1 - c0.1]
                };
                let q = Query {
                    s: c0.0,
                    t: c0.1,
                    d0: at(a[1].vec3(i)),
                    d1: at(a[2].vec3(i)),
                    filter: self.filter,
                    swrap: Wrap::Clamp,
                    twrap: Wrap::Clamp,
                }
                .widen(a[3].at(0, i), a[4].at(0, i));
                let c = self.texture.lookup_face(f, &q);
                for k in 0..3 {
                    d[k][i] = c[k];
                }
            }
            return;
        }
        for i in 0..n {
            let r = a[0].vec3(i);
            let c0 = latlong(r);
            let q = Query {
                s: c0.0,
                t: c0.1,
                d0: diff(c0, latlong(r + a[1].vec3(i))),
                d1: diff(c0, latlong(r + a[2].vec3(i))),
                filter: self.filter,
                swrap: Wrap::Periodic,
                twrap: Wrap::Clamp,
            }
            .widen(a[3].at(0, i), a[4].at(0, i));
            let c = self.texture.lookup(&q);
            for k in 0..3 {
                d[k][i] = c[k];
            }
        }
    }
}

/// (s, t) of direction `r` in a latitude–longitude map: s from the azimuth about
/// +y (s = 0.5 looking down −z), t from the pole (t = 0 at +y).
pub fn latlong(r: Vec3) -> (f32, f32) {
    let r = r.normalize_or_zero();
    let s = 0.5 + r.x.atan2(-r.z) / std::f32::consts::TAU;
    let t = r.y.clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
    (s, t)
}

/// The textures of a scene, by file and colour space: one instance each, shared.
#[derive(Default)]
pub struct TextureCache {
    map: Mutex<HashMap<(PathBuf, ColorSpace), Arc<Texture>>>,
}

impl std::fmt::Debug for TextureCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TextureCache")
    }
}

impl TextureCache {
    /// The texture for `path` (resolved against `dir`) in colour space `cs`, not
    /// opened.
    pub fn get(&self, dir: &Path, path: &str, cs: ColorSpace) -> Arc<Texture> {
        let p = dir.join(path);
        let mut m = self.map.lock().unwrap_or_else(|e| e.into_inner());
        m.entry((p.clone(), cs))
            .or_insert_with(|| Arc::new(Texture::new(p, cs)))
            .clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 64² checkerboard of 8-texel squares, linear, opened.
    fn checker(dir: &Path) -> Arc<Texture> {
        let p = dir.join("c.png");
        image::GrayImage::from_fn(64, 64, |x, y| {
            image::Luma([if (x / 8 + y / 8) % 2 == 0 { 0 } else { 255 }])
        })
        .save(&p)
        .unwrap();
        let t = TextureCache::default().get(dir, "c.png", ColorSpace::Linear);
        t.open().unwrap();
        t
    }

    fn query(filter: Filter, d: f32) -> Query {
        Query {
            // Inside a white square (texel (12, 4)), away from its edges.
            s: 12.5 / 64.0,
            t: 4.5 / 64.0,
            d0: [d, 0.0],
            d1: [0.0, d],
            filter,
            swrap: Wrap::Periodic,
            twrap: Wrap::Periodic,
        }
    }

    /// `width` scales the footprint and `blur` widens it (RenderMan's texture
    /// options): a one-texel footprint sees the white square; scaled by 32, or grown
    /// by a blur of half the texture, it covers many squares and sees their mean, ½.
    #[test]
    fn blur_and_width_widen_the_footprint() {
        let dir = tempfile::tempdir().unwrap();
        let t = checker(dir.path());
        for f in [Filter::Trilinear, Filter::Sat, Filter::Ewa] {
            let q = query(f, 1.0 / 64.0);
            assert!((t.lookup(&q)[0] - 1.0).abs() < 0.05, "{f:?} sharp");
            let wide = t.lookup(&q.widen(0.0, 32.0))[0];
            assert!((wide - 0.5).abs() < 0.1, "{f:?} width 32: {wide}");
            let blurred = t.lookup(&q.widen(0.5, 1.0))[0];
            assert!((blurred - 0.5).abs() < 0.1, "{f:?} blur 0.5: {blurred}");
        }
        // The footprint itself: width scales each axis, blur adds to its length.
        let q = query(Filter::Trilinear, 0.01).widen(0.02, 2.0);
        assert!((q.d0[0] - 0.04).abs() < 1e-6 && q.d0[1] == 0.0);
        // A zero footprint blurred becomes the blur along s and t.
        let q = query(Filter::Trilinear, 0.0).widen(0.1, 1.0);
        assert_eq!((q.d0, q.d1), ([0.1, 0.0], [0.0, 0.1]));
    }
}
