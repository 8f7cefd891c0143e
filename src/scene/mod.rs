//! The scene: everything a render needs, in world space, validated.
//!
//! A [`Scene`] is built either from a TOML scene file ([`Scene::load`], format in
//! `docs/scene-format.md`) or in code by a library caller. Geometry is stored in
//! world space; the camera decides how it reaches the screen (see [`crate::camera`]).

pub mod input;
mod materials;
mod mtl;
mod obj;
mod obj_plain;
mod parse;
pub mod rib;
mod teaset;

use std::path::{Path, PathBuf};

use std::sync::Arc;

use glam::{DVec3, Mat4, Vec2, Vec3};

use crate::camera::Camera;
use crate::error::Result;
use crate::filter::FilterKind;
use crate::geometry::bicubic::BezierPatch;
use crate::geometry::mesh::TriangleMesh;
use crate::geometry::quadric::Quadric;
use crate::shading::{Light, Material, NodeRegistry, Program};

pub use obj::{load_obj, parse_obj, ObjParts};
pub use teaset::{load_teaset, parse_teaset};

/// Largest accepted image side, in pixels (2^20).
pub const MAX_IMAGE_SIDE: u32 = 1 << 20;

/// Which visible-surface algorithm resolves samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HiderKind {
    /// Brute-force per-sample z-buffer over triangles: the correctness oracle.
    Reference,
    /// Reyes: bound/split/dice into shaded micropolygon grids, bucketed z-buffer.
    Reyes,
    /// Scan-line engine of Foley et al. §15.6 (edge, active-edge and polygon tables,
    /// depth and invisibility coherence): the default.
    Scanline,
}

impl HiderKind {
    pub const NAMES: &'static [&'static str] = &["scanline", "reference", "reyes"];

    /// The scene-file name of the hider (inverse of [`HiderKind::from_name`]).
    pub fn name(self) -> &'static str {
        match self {
            HiderKind::Reference => "reference",
            HiderKind::Reyes => "reyes",
            HiderKind::Scanline => "scanline",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "reference" => Some(HiderKind::Reference),
            "reyes" => Some(HiderKind::Reyes),
            "scanline" => Some(HiderKind::Scanline),
            _ => None,
        }
    }
}

/// `[image]`: output size, sampling and reconstruction.
#[derive(Clone, Debug)]
pub struct ImageSettings {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel; stratified sx×sy (see [`crate::sampler`]).
    pub samples: u32,
    /// Linear RGB shown where no surface is hit.
    pub background: Vec3,
    pub filter: FilterKind,
    /// Filter support, in pixels (full width, not radius).
    pub filter_width: f32,
    pub seed: u64,
}

impl Default for ImageSettings {
    fn default() -> Self {
        ImageSettings {
            width: 640,
            height: 480,
            samples: 4,
            background: Vec3::ZERO,
            filter: FilterKind::Gaussian,
            filter_width: 2.0,
            seed: 0,
        }
    }
}

/// `[render]`: engine choices. None of these change *what* is rendered, only how
/// (except `flatness`/`shading_rate`, which trade accuracy for time).
#[derive(Clone, Debug)]
pub struct RenderSettings {
    pub hider: HiderKind,
    /// Micropolygon area in pixels (RenderMan ShadingRate): the scene-wide value,
    /// which an object's own [`Object::shading_rate`] overrides.
    pub shading_rate: f32,
    /// Patch flatness tolerance, pixels.
    pub flatness: f32,
    /// Bucket (tile) side in pixels as the scene (TOML `bucket_size`, RIB
    /// `Option "limits" "bucketsize"`, `--bucket-size`) sets it; `None` for the
    /// hider's own default. Read it with [`RenderSettings::bucket`].
    pub bucket_size: Option<u32>,
    /// Rows per output strip.
    pub strip_height: u32,
    /// Uniform tessellation of each bicubic patch (per side) used by the triangle hiders.
    pub patch_dice: u32,
    /// Reyes: Gouraud (`true`, "smooth") or flat colour per micropolygon.
    pub reyes_smooth: bool,
    /// Reyes: skip grids hidden behind what a bucket already holds (no effect on
    /// the picture; off only to measure it).
    pub occlusion_culling: bool,
    /// Scan-line hider: reuse the previous sub-scanline's depth order (Romney).
    pub depth_coherence: bool,
    /// Scan-line hider: skip polygons hidden on the previous sub-scanline (Crocker).
    pub invisibility_coherence: bool,
    /// Scan-line hider: antialias with exact horizontal coverage of the spans on
    /// `samples` jittered sub-scanlines per pixel row, instead of jittered point
    /// samples (`coverage = "exact"`).
    pub exact_coverage: bool,
    /// Compositing semi-transparent surfaces stops once the accumulated opacity of
    /// every channel reaches this (RenderMan `othreshold`; in (0, 1]).
    pub othreshold: f32,
}

impl RenderSettings {
    /// The bucket side of this render: the scene's, else
    /// [`RenderSettings::default_bucket_size`] of its hider (resolved here, not
    /// when the scene is read, so that `--hider` picks its own default too).
    pub fn bucket(&self) -> u32 {
        self.bucket_size
            .unwrap_or_else(|| RenderSettings::default_bucket_size(self.hider))
    }

    /// The bucket side when the scene does not set one: [`REYES_BUCKET_SIZE`] for
    /// Reyes, 16 for the triangle hiders. The image does not depend on it.
    pub fn default_bucket_size(hider: HiderKind) -> u32 {
        match hider {
            HiderKind::Reyes => REYES_BUCKET_SIZE,
            _ => 16,
        }
    }

    /// Rows per strip when the scene does not say, for a scene rendered by `hider`:
    /// [`REYES_STRIP_HEIGHT`] for Reyes, 16 otherwise. The image does not depend on
    /// it (strips are bit-identical whatever their height).
    pub fn default_strip_height(hider: HiderKind) -> u32 {
        match hider {
            HiderKind::Reyes => REYES_STRIP_HEIGHT,
            _ => RenderSettings::default().strip_height,
        }
    }
}

/// The default bucket side of the Reyes hider. Each bucket re-tests the
/// micropolygons that reach into its filter margin and re-visits every grid that
/// overlaps it, and a Reyes grid is about 16 pixels across, so 16-pixel buckets
/// sampled most grids several times; larger buckets cost z-buffer memory (36 B a
/// sample: 64 pixels and a 2-pixel margin at 16 samples are 2.7 MB a thread) and
/// outgrow the L2 cache (docs/benchmarks.md, "Against Aqsis": 32 to 128 measured
/// alike, 16 and 256 slower).
pub const REYES_BUCKET_SIZE: u32 = 64;

/// The default strip height of Reyes scenes. Every strip re-derives (splits and
/// dices again) the primitives it shares with its neighbours, and Reyes grids are
/// about 16 pixels tall (256 micropolygons of √rate pixels), so with 16-row strips
/// most grids were diced twice; taller strips dice fewer of them again for a
/// little memory (docs/benchmarks.md, "Against Aqsis").
pub const REYES_STRIP_HEIGHT: u32 = 64;

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            hider: HiderKind::Scanline,
            shading_rate: 1.0,
            flatness: 0.5,
            bucket_size: None,
            strip_height: 16,
            patch_dice: 16,
            reyes_smooth: true,
            occlusion_culling: true,
            depth_coherence: true,
            invisibility_coherence: true,
            exact_coverage: false,
            othreshold: crate::hider::transparency::DEFAULT_OTHRESHOLD,
        }
    }
}

/// The surface description of an object.
#[derive(Clone, Debug)]
pub enum Shape {
    /// Triangles (OBJ meshes and inline polygons, fan-triangulated).
    Mesh(TriangleMesh),
    /// Bicubic patches in Bézier form, world space.
    Patches(Vec<BezierPatch>),
    /// A quadric surface in its object space ([`Object::transform`] takes it to
    /// world space), kept exact.
    Quadric(Quadric),
}

/// How a parametric surface (patches, quadrics) relates to its (u, v): RenderMan's
/// orientation and `TextureCoordinates`. Meshes ignore it (their winding and
/// texture coordinates say the same).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Parametric {
    /// The surface's front is the side opposite dP/du × dP/dv (RenderMan: the
    /// current orientation differs from the coordinate system's): normals are
    /// flipped and one-sided culling turns round.
    pub reversed: bool,
    /// Texture coordinates (s, t) at the parametric corners (u, v) = (0, 0), (1, 0),
    /// (0, 1), (1, 1), interpolated bilinearly; `None`: (s, t) = (u, v).
    pub st: Option<[Vec2; 4]>,
}

impl Parametric {
    /// (s, t) at (u, v).
    #[inline]
    pub fn st_at(&self, u: f32, v: f32) -> Vec2 {
        match self.st {
            None => Vec2::new(u, v),
            Some([a, b, c, d]) => (a * (1.0 - u) + b * u) * (1.0 - v) + (c * (1.0 - u) + d * u) * v,
        }
    }
}

/// How the image leaves the renderer, as a RenderMan scene asks (`Display`,
/// `Exposure`, `Quantize`, `CropWindow`); a TOML scene leaves the defaults, which
/// the command line decides.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Output {
    /// The file to write when the command line names none.
    pub file: Option<PathBuf>,
    /// The display mode asked for an alpha channel (`"rgba"`).
    pub alpha: bool,
    /// Exposure (gain, gamma) for 8- and 16-bit output, replacing the sRGB
    /// encoding: code = (gain·value)^(1/gamma).
    pub exposure: Option<(f32, f32)>,
    /// Quantize: code values 0..=`one` (255 or 65535 pick the PNG bit depth), and
    /// the amplitude of the dither added before rounding, in codes.
    pub quantize: Option<Quantize>,
    /// The pixel window to render, when the scene asks for one (RenderMan
    /// `CropWindow`): (x0, x1, y0, y1), half-open.
    pub crop: Option<[i64; 4]>,
}

/// RenderMan `Quantize "rgba" one min max dither`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantize {
    pub one: f32,
    pub min: f32,
    pub max: f32,
    pub dither: f32,
}

/// One `[[object]]`: a shape with a material.
#[derive(Clone, Debug)]
pub struct Object {
    pub name: String,
    pub shape: Shape,
    /// Index into [`Scene::materials`].
    pub material: usize,
    /// Render back faces too (RenderMan `Sides 2`); when false back faces are culled.
    pub two_sided: bool,
    /// This object's micropolygon area in pixels (RenderMan `Attribute
    /// "ShadingRate"`), overriding [`RenderSettings::shading_rate`] for it; `None`
    /// inherits the render setting. Must be positive and finite. Read by the Reyes
    /// hider, which dices each primitive at its object's rate; the scan-line hider's
    /// per-pixel or per-sample shading follows the render setting only.
    pub shading_rate: Option<f32>,
    /// Object → world (the composed `transform` list; the geometry is already in
    /// world space, except a quadric's): shaders' "object" space.
    pub transform: Mat4,
    /// Orientation and texture coordinates of patches and quadrics.
    pub parametric: Parametric,
}

impl Object {
    /// The shading rate this object is diced at: its own, or the render setting's.
    pub fn shading_rate(&self, render: &RenderSettings) -> f32 {
        self.shading_rate.unwrap_or(render.shading_rate)
    }
}

/// A complete, validated scene.
#[derive(Clone, Debug)]
pub struct Scene {
    pub image: ImageSettings,
    pub render: RenderSettings,
    /// The world point the stored geometry is measured from: every mesh position
    /// and patch control point holds `world − origin` (in f32). Zero for scenes
    /// near the world origin; [`Scene::origin_for`] the eye for scenes far from it
    /// (the loader's choice), so that a scene translated by 1e5 keeps its
    /// detail: f32 world coordinates there have a resolution of 1/128 unit, the
    /// offsets from the eye that of the scene's own size. The camera, lights and
    /// shading stay in world space; see docs/architecture.md ("Precision").
    pub origin: DVec3,
    pub camera: Camera,
    pub lights: Vec<Light>,
    pub materials: Vec<Material>,
    /// Applied to every shaded point after its surface (`[atmosphere]`).
    pub atmosphere: Option<Arc<Program>>,
    pub objects: Vec<Object>,
    /// What the scene asks of the output file.
    pub output: Output,
    /// Things the scene asked for that are not rendered as asked (RIB requests that
    /// are unknown or unsupported, …), to show the user.
    pub warnings: Vec<String>,
}

impl Default for Scene {
    /// An empty scene with the default settings and camera.
    fn default() -> Self {
        Scene {
            image: ImageSettings::default(),
            render: RenderSettings::default(),
            camera: Camera::default(),
            origin: DVec3::ZERO,
            lights: Vec::new(),
            materials: Vec::new(),
            atmosphere: None,
            objects: Vec::new(),
            output: Output::default(),
            warnings: Vec::new(),
        }
    }
}

impl Scene {
    /// Scenes whose eye is farther than this (in any coordinate) from the world
    /// origin are stored relative to the eye. (Nearer, f32 world coordinates keep
    /// 1/65536 unit or better; and the scenes of every existing test and bundled
    /// file keep their stored values.)
    pub const FAR: f32 = 256.0;

    /// The origin the loader stores `camera`'s scene relative to: the eye if it is
    /// farther than [`Scene::FAR`] from the world origin, else the origin itself.
    pub fn origin_for(camera: &Camera) -> DVec3 {
        if camera.eye.abs().max_element() > Self::FAR {
            camera.eye.as_dvec3()
        } else {
            DVec3::ZERO
        }
    }

    /// The camera bound to a `width`×`height` raster, for this scene's stored
    /// geometry (see [`Scene::origin`]).
    pub fn projection(&self, width: u32, height: u32) -> crate::camera::Projection {
        self.camera.projection_about(self.origin, width, height)
    }

    /// Reads and validates a scene file: TOML, or RenderMan RIB when the name ends
    /// in `.rib` or `.rib.gz` (see [`rib`]). Relative paths inside it resolve
    /// against the file's folder. Errors carry `file:line` (RIB: `file:line:col`).
    pub fn load(path: &Path) -> Result<Scene> {
        Scene::load_with(path, &NodeRegistry::default())
    }

    /// [`Scene::load`] with shade-tree node types registered from Rust.
    pub fn load_with(path: &Path, registry: &NodeRegistry) -> Result<Scene> {
        Scene::load_hiding(path, registry, &[])
    }

    /// [`Scene::load_with`] leaving out the objects named in `hide` as if they
    /// were not in the file (so their materials need no texture files: the
    /// environment map a reflecting object will read is rendered without it,
    /// `scanrender envmap --hide`). Every name must be an object's.
    pub fn load_hiding(path: &Path, registry: &NodeRegistry, hide: &[String]) -> Result<Scene> {
        if rib::is_rib_path(path) {
            let mut s = rib::load(path, registry)?;
            // RIB objects are named by `Attribute "identifier" "name"`; hidden ones
            // are left out after reading (their textures were opened all the same).
            if let Some(h) = hide
                .iter()
                .find(|h| !s.objects.iter().any(|o| &o.name == *h))
            {
                return Err(crate::Error::Usage(format!(
                    "no object named \"{h}\" in {} to hide",
                    path.display()
                )));
            }
            s.objects.retain(|o| !hide.contains(&o.name));
            return Ok(s);
        }
        // An unreadable scene file is the caller's mistake (exit code 2), not an I/O
        // failure of the renderer.
        // Only a regular file is read, and non-UTF-8 text is reported at its line.
        let text = input::read_text(path).map_err(|e| match e {
            crate::Error::Io { source, .. } => crate::Error::Usage(format!(
                "cannot read scene file {}: {source}",
                path.display()
            )),
            other => other,
        })?;
        parse::parse_scene(path, &text, registry, hide)
    }

    /// Parses scene text as if it were read from `path` (used for error messages
    /// and to resolve relative file names).
    pub fn from_toml_str(path: &Path, text: &str) -> Result<Scene> {
        parse::parse_scene(path, text, &NodeRegistry::default(), &[])
    }

    /// The opened textures of the scene's shaders (each once).
    pub fn textures(&self) -> Vec<Arc<crate::shading::texture::Texture>> {
        let mut out = self.texture_refs();
        out.retain(|t| t.is_open());
        out
    }

    /// Every texture the scene's shaders refer to, opened or not (each once).
    pub fn texture_refs(&self) -> Vec<Arc<crate::shading::texture::Texture>> {
        let mut out: Vec<Arc<crate::shading::texture::Texture>> = Vec::new();
        let programs = self
            .materials
            .iter()
            .flat_map(|m| std::iter::once(&m.surface).chain(m.displacement.iter()))
            .chain(self.lights.iter().map(|l| &l.program))
            .chain(self.atmosphere.iter());
        for p in programs {
            for (t, _) in p.textures() {
                if !out.iter().any(|o| Arc::ptr_eq(o, t)) {
                    out.push(t.clone());
                }
            }
        }
        out
    }

    /// Approximate bytes held by the scene's geometry (for memory reports).
    pub fn geometry_bytes(&self) -> usize {
        self.objects
            .iter()
            .map(|o| match &o.shape {
                Shape::Mesh(m) => m.bytes(),
                Shape::Patches(p) => std::mem::size_of_val(p.as_slice()),
                Shape::Quadric(q) => std::mem::size_of_val(q),
            })
            .sum()
    }
}

/// Parses an antialiasing mode (also used for the CLI's `--coverage`): whether it is
/// exact horizontal coverage.
pub fn parse_coverage(s: &str) -> std::result::Result<bool, String> {
    match s {
        "jittered" => Ok(false),
        "exact" => Ok(true),
        other => Err(format!(
            "unknown coverage \"{other}\" (expected jittered or exact)"
        )),
    }
}

/// Parses a hider name (also used for the CLI's `--hider`).
pub fn parse_hider(name: &str) -> std::result::Result<HiderKind, String> {
    HiderKind::from_name(name).ok_or_else(|| {
        format!(
            "unknown hider \"{name}\" (expected one of {})",
            HiderKind::NAMES.join(", ")
        )
    })
}
