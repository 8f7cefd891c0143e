//! The RIB interpreter: options, the attribute and transform stack, shaders and
//! lights, instancing and archives (RenderMan Interface 3.2, §4 "Graphics State").
//! Geometric primitives are in [`super::prims`].
//!
//! Transformations follow RenderMan: every request post-multiplies the current
//! transformation (CTM), so the last one is applied to the points first. Before
//! `WorldBegin` the CTM is the camera transformation (world → RenderMan camera
//! space); at `WorldBegin` it is saved as the camera and reset, so inside the world
//! block the CTM maps object space to world space, which is the scene's world
//! space. RenderMan's camera space is left-handed with +z forward; ours looks down
//! −z, so the scene's camera is that transform followed by z ↦ −z.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{DMat4, DVec3, Vec2, Vec3};

use super::lexer::Pos;
use super::params::{standard, Class, Decl, Param, Ty, Values};
use super::parser::{Args, Call, Parser};
use crate::camera::{Camera, CameraView};
use crate::error::{Error, Result};
use crate::filter::FilterKind;
use crate::geometry::bicubic::Basis;
use crate::scene::{HiderKind, ImageSettings, Object, Output, Quantize, RenderSettings, Scene};
use crate::shading::compile::{self, Override, TexCtx};
use crate::shading::graph::{Graph, Input, Loc};
use crate::shading::texture::TextureCache;
use crate::shading::{
    library, Interpolation, Light, Material, NodeRegistry, Program, ShaderKind, ShaderType,
};

/// Deepest `ReadArchive` nesting (an archive that reads itself stops here).
const MAX_ARCHIVE_DEPTH: u32 = 32;
/// Deepest `ObjectInstance` nesting inside object definitions.
const MAX_INSTANCE_DEPTH: u32 = 32;
/// Most pixel samples per axis.
const MAX_SAMPLES_AXIS: f64 = 64.0;

/// The projection.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Proj {
    /// Field of view in degrees (of the shorter screen-window side).
    Perspective(f64),
    Orthographic,
}

/// Options: per frame, fixed at `WorldBegin`.
#[derive(Clone, Debug)]
pub(super) struct Options {
    xres: u32,
    yres: u32,
    pixel_aspect: f64,
    frame_aspect: Option<f64>,
    screen_window: Option<[f64; 4]>,
    crop: [f64; 4],
    proj: Proj,
    near: f64,
    far: f64,
    samples: (u32, u32),
    filter: (FilterKind, f64),
    exposure: (f64, f64),
    quantize: Quantize,
    display: Option<(String, String, String)>,
    bucket: Option<u32>,
    jitter: bool,
    flatness: Option<f32>,
    pub searchpath: HashMap<String, Vec<PathBuf>>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            xres: 640,
            yres: 480,
            pixel_aspect: 1.0,
            frame_aspect: None,
            screen_window: None,
            crop: [0.0, 1.0, 0.0, 1.0],
            // RI 3.2 §4.1.1: the default projection is orthographic.
            proj: Proj::Orthographic,
            near: 1e-10,
            far: 1e30,
            samples: (2, 2),
            filter: (FilterKind::Gaussian, 2.0),
            exposure: (1.0, 1.0),
            quantize: Quantize {
                one: 255.0,
                min: 0.0,
                max: 255.0,
                dither: 0.5,
            },
            display: None,
            bucket: None,
            jitter: true,
            flatness: None,
            searchpath: HashMap::new(),
        }
    }
}

/// A light handle: RIB numbers lights or names them.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub(super) enum Handle {
    Num(i64),
    Name(String),
}

impl std::fmt::Display for Handle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Handle::Num(n) => write!(f, "{n}"),
            Handle::Name(s) => write!(f, "\"{s}\""),
        }
    }
}

/// The attribute state (§4.2), saved by `AttributeBegin`.
#[derive(Clone)]
pub(super) struct Attrs {
    /// Object → world inside the world block (object → RenderMan camera before it).
    pub ctm: DMat4,
    pub color: Vec3,
    pub opacity: Vec3,
    pub surface: Arc<Program>,
    /// Where the surface was set (to report texture files that cannot be read).
    pub surface_at: (Arc<Path>, Pos),
    pub displacement: Option<Arc<Program>>,
    /// How far displacement may move the surface, world units.
    pub displacement_bound: f32,
    pub shading_rate: f32,
    pub smooth: bool,
    pub two_sided: bool,
    /// The current orientation is opposite to the coordinate system's.
    pub inside: bool,
    pub ubasis: Basis,
    pub vbasis: Basis,
    pub st: Option<[Vec2; 4]>,
    /// Lights (indices into the scene's) switched on.
    pub lights_on: Vec<bool>,
    pub name: Option<String>,
}

/// What `AttributeEnd`/`TransformEnd`/… restore.
enum Saved {
    Attrs(Box<Attrs>),
    Transform(DMat4),
    World,
    Frame,
    Solid,
    Motion,
}

/// A recorded object definition (`ObjectBegin` … `ObjectEnd`): its requests, with
/// the file they came from, replayed at each `ObjectInstance`.
#[derive(Clone)]
struct Definition {
    calls: Vec<(Arc<Path>, Call)>,
}

/// The material a primitive gets: its surface, displacement, Cs, Os.
#[derive(PartialEq, Eq, Hash)]
struct MaterialKey {
    surface: usize,
    displacement: usize,
    color: [u32; 3],
    opacity: [u32; 3],
    bound: u32,
}

pub(super) struct Rib<'r> {
    registry: &'r NodeRegistry,
    /// Folder of the top-level file: relative names resolve against it.
    pub dir: PathBuf,
    /// The file being read (archives change it).
    pub file: Arc<Path>,
    pub opts: Options,
    pub attrs: Attrs,
    stack: Vec<Saved>,
    in_world: bool,
    world_seen: bool,
    /// A second world block's primitives are skipped.
    skip_world: bool,
    frames: u32,
    camera: Option<DMat4>,
    /// Shading rate at `WorldBegin`: the scene's own.
    world_rate: f32,
    coordsys: HashMap<String, DMat4>,
    lights: Vec<Light>,
    light_handles: HashMap<Handle, usize>,
    /// Which lights some primitive saw on, and whether primitives disagreed.
    light_used: Vec<bool>,
    light_sets: HashSet<Vec<bool>>,
    pub materials: Vec<Material>,
    material_keys: HashMap<MaterialKey, usize>,
    /// Materials whose textures have been opened.
    opened: HashSet<usize>,
    pub objects: Vec<Object>,
    atmosphere: Option<Arc<Program>>,
    definitions: HashMap<Handle, Definition>,
    recording: Option<(Handle, Definition, Pos)>,
    instance_depth: u32,
    archive_depth: u32,
    /// Names given with `Declare`.
    declared: HashMap<String, Decl>,
    /// `MakeTexture` outputs → the image they were made from.
    made_textures: HashMap<String, String>,
    textures: Arc<TextureCache>,
    warned: HashSet<String>,
    pub warnings: Vec<String>,
    default_surface: Arc<Program>,
}

/// `ArgError` → an input error of the current file.
macro_rules! at {
    ($self:expr, $e:expr) => {
        $e.map_err(|(pos, msg): $crate::scene::rib::parser::ArgError| $self.err(pos, msg))?
    };
}
pub(super) use at;

impl<'r> Rib<'r> {
    pub fn new(path: &Path, dir: &Path, registry: &'r NodeRegistry) -> Rib<'r> {
        let default_surface = Arc::new(
            crate::shading::instantiate(
                "defaultsurface",
                dir,
                &[],
                registry,
                "defaultsurface (RIB default)",
            )
            .expect("the library's defaultsurface compiles"),
        );
        let file: Arc<Path> = Arc::from(path);
        Rib {
            registry,
            dir: dir.to_path_buf(),
            file: file.clone(),
            opts: Options::default(),
            attrs: Attrs {
                ctm: DMat4::IDENTITY,
                color: Vec3::ONE,
                opacity: Vec3::ONE,
                surface: default_surface.clone(),
                surface_at: (file, Pos { line: 1, col: 1 }),
                displacement: None,
                displacement_bound: 0.0,
                shading_rate: 1.0,
                smooth: true,
                two_sided: true,
                inside: false,
                ubasis: Basis::BEZIER,
                vbasis: Basis::BEZIER,
                st: None,
                lights_on: Vec::new(),
                name: None,
            },
            stack: Vec::new(),
            in_world: false,
            world_seen: false,
            skip_world: false,
            frames: 0,
            camera: None,
            world_rate: 1.0,
            coordsys: HashMap::new(),
            lights: Vec::new(),
            light_handles: HashMap::new(),
            light_used: Vec::new(),
            light_sets: HashSet::new(),
            materials: Vec::new(),
            material_keys: HashMap::new(),
            opened: HashSet::new(),
            objects: Vec::new(),
            atmosphere: None,
            definitions: HashMap::new(),
            recording: None,
            instance_depth: 0,
            archive_depth: 0,
            declared: HashMap::new(),
            made_textures: HashMap::new(),
            textures: Default::default(),
            warned: HashSet::new(),
            warnings: Vec::new(),
            default_surface,
        }
    }

    /// An error at `at` of the current file.
    pub fn err(&self, at: Pos, msg: impl Into<String>) -> Error {
        Error::input_at(&self.file, at.line as usize, at.col as usize, msg)
    }

    /// Warns once per `key`, naming the place of the first occurrence.
    pub fn warn(&mut self, key: &str, at: Pos, msg: impl Into<String>) {
        if self.warned.insert(key.to_string()) {
            self.warnings.push(format!(
                "{}:{}:{}: {}",
                self.file.display(),
                at.line,
                at.col,
                msg.into()
            ));
        }
    }

    /// Interprets the RIB text `bytes` of file `path`.
    pub fn run(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        let saved = std::mem::replace(&mut self.file, Arc::from(path));
        let mut parser = Parser::new(bytes);
        let result = loop {
            match parser.next_call() {
                Err(e) => break Err(self.err(e.at, e.msg)),
                Ok(None) => break Ok(()),
                Ok(Some(call)) => {
                    if let Err(e) = self.request(call) {
                        break Err(e);
                    }
                }
            }
        };
        self.file = saved;
        result
    }

    /// One request: recorded while an object is being defined, else interpreted.
    fn request(&mut self, call: Call) -> Result<()> {
        if let Some((_, def, _)) = &mut self.recording {
            if call.name != "ObjectEnd" && call.name != "ObjectBegin" {
                def.calls.push((self.file.clone(), call));
                return Ok(());
            }
        }
        self.dispatch(&call)
    }

    fn dispatch(&mut self, c: &Call) -> Result<()> {
        let mut a = Args::new(c);
        match c.name.as_str() {
            // ---- options ----
            "Format" => {
                let at = a.here();
                let v = at!(self, a.nums(3, "xresolution yresolution pixelaspectratio"));
                at!(self, a.end());
                let max = f64::from(crate::scene::MAX_IMAGE_SIDE);
                if !(v[0] >= 1.0 && v[0] <= max && v[1] >= 1.0 && v[1] <= max) {
                    return Err(self.err(
                        at,
                        format!(
                            "Format: resolution must be 1 to {max} pixels, got {} × {}",
                            v[0], v[1]
                        ),
                    ));
                }
                if v[0].fract() != 0.0 || v[1].fract() != 0.0 {
                    return Err(self.err(at, "Format: the resolution must be whole numbers"));
                }
                let pa = if v[2] > 0.0 { v[2] } else { 1.0 };
                self.opts.xres = v[0] as u32;
                self.opts.yres = v[1] as u32;
                self.opts.pixel_aspect = pa;
            }
            "FrameAspectRatio" => {
                let at = a.here();
                let r = at!(self, a.num("frameaspectratio"));
                at!(self, a.end());
                if r <= 0.0 {
                    return Err(self.err(at, format!("FrameAspectRatio must be > 0, got {r}")));
                }
                self.opts.frame_aspect = Some(r);
            }
            "ScreenWindow" => {
                let at = a.here();
                let v = at!(self, a.nums(4, "left right bottom top"));
                at!(self, a.end());
                if !(v[0] < v[1] && v[2] < v[3]) {
                    return Err(self.err(at, "ScreenWindow needs left < right and bottom < top"));
                }
                self.opts.screen_window = Some([v[0], v[1], v[2], v[3]]);
            }
            "CropWindow" => {
                let at = a.here();
                let v = at!(self, a.nums(4, "xmin xmax ymin ymax"));
                at!(self, a.end());
                let ok = |lo: f64, hi: f64| {
                    (0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi) && lo < hi
                };
                if !ok(v[0], v[1]) || !ok(v[2], v[3]) {
                    return Err(self.err(
                        at,
                        "CropWindow needs 0 <= xmin < xmax <= 1 and 0 <= ymin < ymax <= 1",
                    ));
                }
                self.opts.crop = [v[0], v[1], v[2], v[3]];
            }
            "Projection" => {
                let name = at!(self, a.string("name"));
                let params = at!(self, a.params());
                match name.as_str() {
                    "perspective" => {
                        let mut fov = 90.0;
                        for p in &params {
                            if p.name == "fov" {
                                let v = self.floats(p, 1)?;
                                if !(v[0] > 0.0 && v[0] < 180.0) {
                                    return Err(self.err(
                                        p.vat,
                                        format!("fov must be in (0, 180) degrees, got {}", v[0]),
                                    ));
                                }
                                fov = v[0];
                            } else {
                                self.warn(
                                    &format!("proj-{}", p.name),
                                    p.at,
                                    format!(
                                        "Projection: parameter \"{}\" is not supported (ignored)",
                                        p.name
                                    ),
                                );
                            }
                        }
                        self.opts.proj = Proj::Perspective(fov);
                    }
                    "orthographic" => self.opts.proj = Proj::Orthographic,
                    other => {
                        return Err(self.err(
                            c.args[0].at,
                            format!(
                            "unknown projection \"{other}\" (expected perspective or orthographic)"
                        ),
                        ))
                    }
                }
                // The projection starts the camera transformation afresh (RI 3.2 §4.1.1).
                self.attrs.ctm = DMat4::IDENTITY;
            }
            "Clipping" => {
                let at = a.here();
                let v = at!(self, a.nums(2, "near far"));
                at!(self, a.end());
                if !(v[0] > 0.0 && v[0] < v[1]) {
                    return Err(self.err(
                        at,
                        format!("Clipping needs 0 < near < far, got {} {}", v[0], v[1]),
                    ));
                }
                self.opts.near = v[0].max(f64::from(f32::MIN_POSITIVE));
                self.opts.far = v[1].min(1e30);
            }
            "PixelSamples" => {
                let at = a.here();
                let v = at!(self, a.nums(2, "xsamples ysamples"));
                at!(self, a.end());
                if !(v[0] >= 1.0
                    && v[1] >= 1.0
                    && v[0] <= MAX_SAMPLES_AXIS
                    && v[1] <= MAX_SAMPLES_AXIS)
                {
                    return Err(self.err(
                        at,
                        format!(
                            "PixelSamples must be 1 to {MAX_SAMPLES_AXIS} per axis, got {} {}",
                            v[0], v[1]
                        ),
                    ));
                }
                self.opts.samples = (v[0].round() as u32, v[1].round() as u32);
            }
            "PixelFilter" => {
                let name_at = a.here();
                let name = at!(self, a.string("filter name"));
                let at = a.here();
                let w = at!(self, a.nums(2, "xwidth ywidth"));
                at!(self, a.end());
                let kind = match name.as_str() {
                    "box" => FilterKind::Box,
                    "triangle" => FilterKind::Triangle,
                    "gaussian" => FilterKind::Gaussian,
                    "catmull-rom" => FilterKind::CatmullRom,
                    "mitchell" => FilterKind::Mitchell,
                    "sinc" => {
                        self.warn("sinc", name_at, "PixelFilter \"sinc\" is rendered with the mitchell filter (its windowed, non-negative-lobed relative)");
                        FilterKind::Mitchell
                    }
                    "separable-catmull-rom" => FilterKind::CatmullRom,
                    other => {
                        return Err(self.err(
                            name_at,
                            format!("unknown filter \"{other}\" (expected box, triangle, gaussian, catmull-rom, sinc or mitchell)"),
                        ))
                    }
                };
                if !(w[0] > 0.0 && w[1] > 0.0 && w[0] <= 32.0 && w[1] <= 32.0) {
                    return Err(self.err(
                        at,
                        format!(
                            "PixelFilter widths must be in (0, 32], got {} {}",
                            w[0], w[1]
                        ),
                    ));
                }
                if w[0] != w[1] {
                    self.warn(
                        "filterwidths",
                        at,
                        format!(
                            "PixelFilter widths {} and {} differ: both axes use {}",
                            w[0],
                            w[1],
                            w[0].max(w[1])
                        ),
                    );
                }
                self.opts.filter = (kind, w[0].max(w[1]));
            }
            "Exposure" => {
                let at = a.here();
                let v = at!(self, a.nums(2, "gain gamma"));
                at!(self, a.end());
                if !(v[0] >= 0.0 && v[1] > 0.0) {
                    return Err(self.err(
                        at,
                        format!(
                            "Exposure needs gain >= 0 and gamma > 0, got {} {}",
                            v[0], v[1]
                        ),
                    ));
                }
                self.opts.exposure = (v[0], v[1]);
            }
            "Quantize" => {
                let ty_at = a.here();
                let ty = at!(self, a.string("type"));
                let at = a.here();
                let v = at!(self, a.nums(4, "one min max ditheramplitude"));
                at!(self, a.end());
                if !(v[0] >= 0.0 && v[1] <= v[2] && v[3] >= 0.0 && v[0] <= 65535.0) {
                    return Err(self.err(
                        at,
                        "Quantize needs one in [0, 65535], min <= max and dither >= 0",
                    ));
                }
                match ty.as_str() {
                    "rgba" => {
                        self.opts.quantize = Quantize {
                            one: v[0] as f32,
                            min: v[1] as f32,
                            max: v[2] as f32,
                            dither: v[3] as f32,
                        }
                    }
                    "z" => self.warn(
                        "quantize-z",
                        ty_at,
                        "Quantize \"z\" is not supported: depth is written as floats (EXR)",
                    ),
                    other => {
                        return Err(self.err(
                            ty_at,
                            format!("unknown Quantize type \"{other}\" (expected rgba or z)"),
                        ))
                    }
                }
            }
            "Display" => {
                let name = at!(self, a.string("name"));
                let ty_at = a.here();
                let ty = at!(self, a.string("type"));
                let mode_at = a.here();
                let mode = at!(self, a.string("mode"));
                let _ = at!(self, a.params());
                if name.starts_with('+') {
                    self.warn(
                        &format!("display+{name}"),
                        c.at,
                        format!("Display \"{name}\": only one display is written (the first)"),
                    );
                    return Ok(());
                }
                if !matches!(
                    mode.as_str(),
                    "rgb" | "rgba" | "rgbz" | "rgbaz" | "z" | "a" | "az"
                ) {
                    self.warn(
                        &format!("mode{mode}"),
                        mode_at,
                        format!("Display mode \"{mode}\" is written as rgba"),
                    );
                }
                if !matches!(
                    ty.as_str(),
                    "file" | "tiff" | "framebuffer" | "png" | "openexr" | "exr"
                ) {
                    self.warn(
                        &format!("dtype{ty}"),
                        ty_at,
                        format!("Display type \"{ty}\" is written as a file"),
                    );
                }
                if ty == "framebuffer" {
                    self.warn("framebuffer", ty_at, "Display \"framebuffer\": there is no window; the image is written to a file");
                }
                self.opts.display = Some((name, ty, mode));
            }
            "Hider" => {
                let at = a.here();
                let ty = at!(self, a.string("type"));
                let params = at!(self, a.params());
                if ty != "hidden" {
                    self.warn(
                        &format!("hider{ty}"),
                        at,
                        format!(
                            "Hider \"{ty}\" is not supported: the hidden-surface hider is used"
                        ),
                    );
                }
                for p in &params {
                    match p.name.as_str() {
                        "jitter" => {
                            let v = self.floats(p, 1)?;
                            self.opts.jitter = v[0] != 0.0;
                            if v[0] == 0.0 {
                                self.warn("jitter", p.at, "Hider \"jitter\" 0: samples stay jittered (positions are a pure function of pixel and seed)");
                            }
                        }
                        "depthfilter" => {
                            let s = self.string_param(p)?;
                            if s != "min" {
                                self.warn("depthfilter", p.at, format!("depthfilter \"{s}\" is not supported: depth is the nearest sample's (\"min\")"));
                            }
                        }
                        other => self.warn(
                            &format!("hiderp{other}"),
                            p.at,
                            format!("Hider parameter \"{other}\" is not supported (ignored)"),
                        ),
                    }
                }
            }
            "Option" => {
                let name = at!(self, a.string("name"));
                let params = at!(self, a.params());
                self.option(&name, &params)?;
            }
            "Declare" => {
                let name = at!(self, a.string("name"));
                let at = a.here();
                let decl = at!(self, a.string("declaration"));
                at!(self, a.end());
                let (d, n) =
                    Decl::parse(&decl).map_err(|m| self.err(at, format!("Declare: {m}")))?;
                if n.is_some() {
                    return Err(self.err(
                        at,
                        format!("Declare: the declaration \"{decl}\" must not repeat a name"),
                    ));
                }
                self.declared.insert(name, d);
            }
            "GeometricApproximation" => {
                let ty = at!(self, a.string("type"));
                let at = a.here();
                let v = at!(self, a.num("value"));
                at!(self, a.end());
                if ty == "flatness" {
                    if v.is_nan() || v <= 0.0 {
                        return Err(self.err(at, format!("flatness must be > 0, got {v}")));
                    }
                    self.opts.flatness = Some(v as f32);
                } else {
                    self.warn(
                        &format!("geoapprox{ty}"),
                        c.at,
                        format!("GeometricApproximation \"{ty}\" is not supported"),
                    );
                }
            }
            "version" => {}
            // ---- blocks ----
            "FrameBegin" => {
                let _ = at!(self, a.num("frame"));
                self.frames += 1;
                if self.frames > 1 {
                    self.warn(
                        "frames",
                        c.at,
                        "only the first frame of the file is rendered",
                    );
                }
                self.stack.push(Saved::Frame);
                self.stack.push(Saved::Attrs(Box::new(self.attrs.clone())));
            }
            "FrameEnd" => {
                self.pop_to(c, |s| matches!(s, Saved::Frame), "FrameBegin")?;
            }
            "WorldBegin" => {
                if self.in_world {
                    return Err(self.err(c.at, "WorldBegin inside a world block"));
                }
                if self.world_seen {
                    self.warn("worlds", c.at, "only the first world block is rendered");
                    self.skip_world = true;
                }
                self.in_world = true;
                self.world_seen = true;
                if self.camera.is_none() {
                    self.camera = Some(self.attrs.ctm);
                    self.world_rate = self.attrs.shading_rate;
                }
                self.coordsys
                    .insert("camera".into(), self.attrs.ctm.inverse());
                self.attrs.ctm = DMat4::IDENTITY;
                self.coordsys.insert("world".into(), DMat4::IDENTITY);
                // The attributes under the world marker, so that an AttributeEnd
                // without its AttributeBegin meets the marker and is an error.
                self.stack.push(Saved::Attrs(Box::new(self.attrs.clone())));
                self.stack.push(Saved::World);
            }
            "WorldEnd" => {
                self.pop_to(c, |s| matches!(s, Saved::World), "WorldBegin")?;
                if let Some(Saved::Attrs(_)) = self.stack.last() {
                    let s = self.stack.pop().expect("checked");
                    self.restore(s);
                }
                self.in_world = false;
            }
            "AttributeBegin" => self.stack.push(Saved::Attrs(Box::new(self.attrs.clone()))),
            "AttributeEnd" => {
                self.pop_one(c, "AttributeBegin", |s| matches!(s, Saved::Attrs(_)))?
            }
            "TransformBegin" => self.stack.push(Saved::Transform(self.attrs.ctm)),
            "TransformEnd" => {
                self.pop_one(c, "TransformBegin", |s| matches!(s, Saved::Transform(_)))?
            }
            "SolidBegin" => {
                let _ = at!(self, a.string("operation"));
                self.warn("solid", c.at, "SolidBegin: constructive solid geometry is not supported; the primitives are rendered as they are");
                self.stack.push(Saved::Solid);
            }
            "SolidEnd" => self.pop_one(c, "SolidBegin", |s| matches!(s, Saved::Solid))?,
            "MotionBegin" => {
                self.warn(
                    "motion",
                    c.at,
                    "MotionBegin: motion blur is not supported; every motion sample is rendered",
                );
                self.stack.push(Saved::Motion);
            }
            "MotionEnd" => self.pop_one(c, "MotionBegin", |s| matches!(s, Saved::Motion))?,
            // ---- transforms ----
            "Identity" => {
                at!(self, a.end());
                self.attrs.ctm = DMat4::IDENTITY;
            }
            "Transform" | "ConcatTransform" => {
                let at = a.here();
                let (v, _) = at!(self, a.num_array("a 4×4 matrix"));
                at!(self, a.end());
                if v.len() != 16 {
                    return Err(
                        self.err(at, format!("{} needs 16 numbers, got {}", c.name, v.len()))
                    );
                }
                // RenderMan's row-vector matrix is glam's column-major layout.
                let m = DMat4::from_cols_slice(&v);
                if m.determinant() == 0.0 || !m.determinant().is_finite() {
                    return Err(self.err(at, format!("{}: the matrix is singular", c.name)));
                }
                if m.row(3) != glam::DVec4::W {
                    return Err(self.err(at, format!("{}: projective matrices are not supported (the last column must be 0 0 0 1)", c.name)));
                }
                if c.name == "Transform" {
                    // Relative to the camera inside the world block (RI 3.2 §4.3).
                    self.attrs.ctm = match (self.in_world, self.camera) {
                        (true, Some(cam)) => cam.inverse() * m,
                        _ => m,
                    };
                } else {
                    self.attrs.ctm *= m;
                }
            }
            "Translate" => {
                let v = at!(self, a.nums(3, "dx dy dz"));
                at!(self, a.end());
                self.attrs.ctm *= DMat4::from_translation(DVec3::new(v[0], v[1], v[2]));
            }
            "Rotate" => {
                let at = a.here();
                let v = at!(self, a.nums(4, "angle dx dy dz"));
                at!(self, a.end());
                let axis = DVec3::new(v[1], v[2], v[3]);
                let Some(axis) = axis.try_normalize() else {
                    return Err(self.err(at, "Rotate: the axis must not be zero"));
                };
                self.attrs.ctm *= DMat4::from_axis_angle(axis, v[0].to_radians());
            }
            "Scale" => {
                let at = a.here();
                let v = at!(self, a.nums(3, "sx sy sz"));
                at!(self, a.end());
                if v[0] * v[1] * v[2] == 0.0 {
                    return Err(self.err(at, "Scale: the factors must not be zero"));
                }
                self.attrs.ctm *= DMat4::from_scale(DVec3::new(v[0], v[1], v[2]));
            }
            "Skew" => {
                let at = a.here();
                let v = at!(self, a.nums(7, "angle dx1 dy1 dz1 dx2 dy2 dz2"));
                at!(self, a.end());
                let m = skew(
                    v[0],
                    DVec3::new(v[1], v[2], v[3]),
                    DVec3::new(v[4], v[5], v[6]),
                )
                .map_err(|m| self.err(at, format!("Skew: {m}")))?;
                self.attrs.ctm *= m;
            }
            "Perspective" => {
                let at = a.here();
                let fov = at!(self, a.num("fov"));
                at!(self, a.end());
                if !self.in_world && self.attrs.ctm == DMat4::IDENTITY && fov > 0.0 && fov < 180.0 {
                    // As the first camera transformation it is the perspective
                    // projection itself.
                    self.opts.proj = Proj::Perspective(fov);
                } else {
                    self.warn("perspective", at, "Perspective: a projective transformation is only supported as the first camera transformation (ignored)");
                }
            }
            "CoordinateSystem" | "ScopedCoordinateSystem" => {
                let name = at!(self, a.string("name"));
                at!(self, a.end());
                self.coordsys.insert(name, self.attrs.ctm);
            }
            "CoordSysTransform" => {
                let at = a.here();
                let name = at!(self, a.string("name"));
                at!(self, a.end());
                match self.coordsys.get(&name) {
                    Some(m) => self.attrs.ctm = *m,
                    None if !self.in_world && name == "camera" => self.attrs.ctm = DMat4::IDENTITY,
                    None => {
                        return Err(self.err(
                            at,
                            format!("CoordSysTransform: no coordinate system named \"{name}\""),
                        ))
                    }
                }
            }
            // ---- attributes ----
            "Color" => {
                let at = a.here();
                let v = at!(self, a.nums(3, "red green blue"));
                at!(self, a.end());
                if v.iter().any(|&x| x < 0.0) {
                    return Err(self.err(at, "Color components must be >= 0"));
                }
                self.attrs.color = Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
            }
            "Opacity" => {
                let at = a.here();
                let v = at!(self, a.nums(3, "red green blue"));
                at!(self, a.end());
                if v.iter().any(|&x| !(0.0..=1.0).contains(&x)) {
                    return Err(self.err(at, "Opacity components must be in [0, 1]"));
                }
                self.attrs.opacity = Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
            }
            "TextureCoordinates" => {
                let v = at!(self, a.nums(8, "s1 t1 s2 t2 s3 t3 s4 t4"));
                at!(self, a.end());
                let p = |k: usize| Vec2::new(v[2 * k] as f32, v[2 * k + 1] as f32);
                let st = [p(0), p(1), p(2), p(3)];
                let identity = [Vec2::ZERO, Vec2::X, Vec2::Y, Vec2::ONE];
                self.attrs.st = (st != identity).then_some(st);
            }
            "ShadingRate" => {
                let at = a.here();
                let r = at!(self, a.num("size"));
                at!(self, a.end());
                if !(r > 0.0 && (r as f32).is_finite()) {
                    return Err(self.err(at, format!("ShadingRate must be > 0, got {r}")));
                }
                self.attrs.shading_rate = r as f32;
            }
            "ShadingInterpolation" => {
                let at = a.here();
                let ty = at!(self, a.string("type"));
                at!(self, a.end());
                self.attrs.smooth = match ty.as_str() {
                    "smooth" => true,
                    "constant" => false,
                    other => return Err(self.err(at, format!("unknown ShadingInterpolation \"{other}\" (expected constant or smooth)"))),
                };
            }
            "Sides" => {
                let at = a.here();
                let n = at!(self, a.num("sides"));
                at!(self, a.end());
                self.attrs.two_sided = match n as i64 {
                    1 if n == 1.0 => false,
                    2 if n == 2.0 => true,
                    _ => return Err(self.err(at, format!("Sides must be 1 or 2, got {n}"))),
                };
            }
            "Orientation" => {
                let at = a.here();
                let o = at!(self, a.string("orientation"));
                at!(self, a.end());
                let lh = self.coord_left_handed();
                self.attrs.inside = match o.as_str() {
                    "outside" => false,
                    "inside" => true,
                    "lh" => !lh,
                    "rh" => lh,
                    other => {
                        return Err(self.err(
                            at,
                            format!(
                            "unknown Orientation \"{other}\" (expected outside, inside, lh or rh)"
                        ),
                        ))
                    }
                };
            }
            "ReverseOrientation" => {
                at!(self, a.end());
                self.attrs.inside = !self.attrs.inside;
            }
            "Matte" => {
                let _ = at!(self, a.num("onoff"));
                at!(self, a.end());
                self.warn(
                    "matte",
                    c.at,
                    "Matte objects are not supported: they are rendered as ordinary surfaces",
                );
            }
            "Basis" => {
                let ub = self.basis(&mut a)?;
                let us = at!(self, a.count("ustep", 1e6));
                let vb = self.basis(&mut a)?;
                let vs = at!(self, a.count("vstep", 1e6));
                at!(self, a.end());
                if us == 0 || vs == 0 {
                    return Err(self.err(c.at, "Basis: steps must be at least 1"));
                }
                self.attrs.ubasis = Basis::custom(ub.m, us);
                self.attrs.vbasis = Basis::custom(vb.m, vs);
            }
            "Attribute" => {
                let name = at!(self, a.string("name"));
                let params = at!(self, a.params());
                self.attribute(&name, &params)?;
            }
            "Surface" => {
                let at = a.here();
                let name = at!(self, a.string("shader name"));
                let params = at!(self, a.params());
                let p = match self.shader(ShaderKind::Surface, &name, &params, at)? {
                    Some(p) => p,
                    None => {
                        self.warn(
                            &format!("surface-{name}"),
                            at,
                            format!(
                                "unknown surface shader \"{name}\": rendered with defaultsurface"
                            ),
                        );
                        self.default_surface.clone()
                    }
                };
                self.attrs.surface = p;
                self.attrs.surface_at = (self.file.clone(), at);
            }
            "Displacement" => {
                let at = a.here();
                let name = at!(self, a.string("shader name"));
                let params = at!(self, a.params());
                self.attrs.displacement =
                    self.shader(ShaderKind::Displacement, &name, &params, at)?;
                if self.attrs.displacement.is_none() {
                    self.warn(
                        &format!("disp-{name}"),
                        at,
                        format!("unknown displacement shader \"{name}\" (ignored)"),
                    );
                }
            }
            "Atmosphere" => {
                let at = a.here();
                let name = at!(self, a.string("shader name"));
                let params = at!(self, a.params());
                match self.shader(ShaderKind::Atmosphere, &name, &params, at)? {
                    Some(p) => {
                        if self
                            .atmosphere
                            .as_ref()
                            .is_some_and(|q| !Arc::ptr_eq(q, &p))
                        {
                            self.warn("atmospheres", at, "one atmosphere applies to the whole scene: the last one given is used");
                        }
                        self.atmosphere = Some(p);
                    }
                    None => self.warn(
                        &format!("atm-{name}"),
                        at,
                        format!("unknown atmosphere shader \"{name}\" (ignored)"),
                    ),
                }
            }
            "Interior" | "Exterior" | "Imager" | "Deformation" => {
                let _ = at!(self, a.string("shader name"));
                let _ = at!(self, a.params());
                self.warn(
                    &c.name,
                    c.at,
                    format!("{} shaders are not supported (ignored)", c.name),
                );
            }
            "LightSource" | "AreaLightSource" => {
                let at = a.here();
                let name = at!(self, a.string("shader name"));
                let handle = self.handle(&mut a)?;
                let params = at!(self, a.params());
                self.light(c, &name, handle, &params, at)?;
            }
            "Illuminate" => {
                let at = a.here();
                let handle = self.handle(&mut a)?;
                let on = at!(self, a.num("onoff"));
                at!(self, a.end());
                match self.light_handles.get(&handle) {
                    Some(&i) => self.attrs.lights_on[i] = on != 0.0,
                    None => return Err(self.err(at, format!("Illuminate: no light {handle}"))),
                }
            }
            // ---- objects, archives, textures ----
            "ObjectBegin" => {
                let handle = self.handle(&mut a)?;
                at!(self, a.end());
                if self.recording.is_some() {
                    return Err(self.err(c.at, "ObjectBegin inside an object definition"));
                }
                self.recording = Some((handle, Definition { calls: Vec::new() }, c.at));
            }
            "ObjectEnd" => {
                at!(self, a.end());
                match self.recording.take() {
                    Some((h, def, _)) => {
                        self.definitions.insert(h, def);
                    }
                    None => return Err(self.err(c.at, "ObjectEnd without ObjectBegin")),
                }
            }
            "ObjectInstance" => {
                let at = a.here();
                let handle = self.handle(&mut a)?;
                at!(self, a.end());
                let Some(def) = self.definitions.get(&handle).cloned() else {
                    return Err(self.err(at, format!("ObjectInstance: no object {handle} defined")));
                };
                if self.instance_depth >= MAX_INSTANCE_DEPTH {
                    return Err(self.err(at, "ObjectInstance: objects nested too deep"));
                }
                self.instance_depth += 1;
                // The definition runs in an attribute block of its own.
                let depth = self.stack.len();
                self.stack.push(Saved::Attrs(Box::new(self.attrs.clone())));
                let file = self.file.clone();
                let mut result = Ok(());
                for (f, call) in &def.calls {
                    self.file = f.clone();
                    result = self.dispatch(call);
                    if result.is_err() {
                        break;
                    }
                }
                self.file = file;
                self.instance_depth -= 1;
                result?;
                if self.stack.len() != depth + 1 {
                    return Err(self.err(
                        at,
                        "ObjectInstance: the object's begin and end requests do not balance",
                    ));
                }
                self.pop_one(c, "AttributeBegin", |s| matches!(s, Saved::Attrs(_)))?;
            }
            "ReadArchive" => {
                let at = a.here();
                let name = at!(self, a.string("file name"));
                let _ = at!(self, a.params());
                self.read_archive(&name, at)?;
            }
            "MakeTexture" | "MakeLatLongEnvironment" => {
                let at = a.here();
                let input = at!(self, a.string("picture name"));
                let output = at!(self, a.string("texture name"));
                // RI 3.2 §8.1: MakeTexture's wrap modes, then the filter and its
                // widths (MakeLatLongEnvironment has no wrap modes); the lookups
                // filter by the shaders' own settings (src/shading/texture).
                if c.name == "MakeTexture" {
                    let _ = at!(self, a.string("swrap"));
                    let _ = at!(self, a.string("twrap"));
                }
                let _ = at!(self, a.string("filter"));
                let _ = at!(self, a.nums(2, "swidth twidth"));
                let _ = at!(self, a.params());
                // Textures are read from the picture itself (MIP maps are built at
                // load): the texture name stands for the picture from here on.
                self.made_textures.insert(output, input);
                self.warn("maketexture", at, format!("{}: no file is written; the texture name stands for the picture it is made from", c.name));
            }
            "MakeShadow" | "MakeCubeFaceEnvironment" | "MakeBump" => {
                let _ = at!(self, a.params());
                self.warn(
                    &c.name,
                    c.at,
                    format!("{} is not supported (ignored)", c.name),
                );
            }
            "ErrorHandler" | "ArchiveRecord" | "Bound" | "Detail" | "RelativeDetail"
            | "DetailRange" | "ColorSamples" | "Shutter" | "PixelVariance" | "DepthOfField"
            | "ClippingPlane" | "TrimCurve" => {
                self.warn(
                    &c.name,
                    c.at,
                    format!("{} is not supported (ignored)", c.name),
                );
            }
            _ => return self.primitive(c),
        }
        Ok(())
    }

    /// Pops the stack through the most recent entry matching `what`, restoring the
    /// attributes saved above it (a `WorldEnd` or `FrameEnd` closes what is open).
    fn pop_to(&mut self, c: &Call, what: impl Fn(&Saved) -> bool, begin: &str) -> Result<()> {
        if !self.stack.iter().any(&what) {
            return Err(self.err(c.at, format!("{} without {begin}", c.name)));
        }
        while let Some(s) = self.stack.pop() {
            let done = what(&s);
            self.restore(s);
            if done {
                break;
            }
        }
        Ok(())
    }

    /// Pops exactly one entry, which must match `what`.
    fn pop_one(&mut self, c: &Call, begin: &str, what: impl Fn(&Saved) -> bool) -> Result<()> {
        match self.stack.last() {
            Some(s) if what(s) => {
                let s = self.stack.pop().expect("checked");
                self.restore(s);
                Ok(())
            }
            Some(_) => Err(self.err(
                c.at,
                format!(
                    "{} does not match the block open here (begin/end requests are not nested)",
                    c.name
                ),
            )),
            None => Err(self.err(c.at, format!("{} without {begin}", c.name))),
        }
    }

    fn restore(&mut self, s: Saved) {
        match s {
            Saved::Attrs(a) => {
                // Lights defined inside the block stay defined, and off.
                let mut a = *a;
                a.lights_on.resize(self.lights.len(), false);
                self.attrs = a;
            }
            Saved::Transform(m) => self.attrs.ctm = m,
            Saved::World | Saved::Frame | Saved::Solid | Saved::Motion => {}
        }
    }

    /// Is the current coordinate system left-handed (RenderMan's camera space is)?
    fn coord_left_handed(&self) -> bool {
        let to_camera = if self.in_world {
            self.camera.unwrap_or(DMat4::IDENTITY) * self.attrs.ctm
        } else {
            self.attrs.ctm
        };
        to_camera.determinant() > 0.0
    }

    /// Whether a primitive's front is opposite its formula normal in world
    /// coordinates: the world cross product of its (u, v) derivatives or edges is
    /// its RenderMan normal times sign(det CTM), flipped again by an inside
    /// orientation.
    pub fn reversed(&self) -> bool {
        (self.attrs.ctm.determinant() < 0.0) != self.attrs.inside
    }

    fn basis(&mut self, a: &mut Args) -> Result<Basis> {
        let at = a.here();
        if a.next_is_num() {
            let (v, _) = at!(self, a.num_array("a 4×4 basis matrix"));
            if v.len() != 16 {
                return Err(self.err(
                    at,
                    format!("Basis: a basis matrix needs 16 numbers, got {}", v.len()),
                ));
            }
            let mut m = [[0.0; 4]; 4];
            for (k, x) in v.iter().enumerate() {
                m[k / 4][k % 4] = *x;
            }
            return Ok(Basis::custom(m, 1));
        }
        let name = at!(self, a.string("basis name or matrix"));
        Basis::by_name(&name).ok_or_else(|| {
            self.err(
                at,
                format!("unknown basis \"{name}\" (expected bezier, b-spline, catmull-rom, hermite, power or 16 numbers)"),
            )
        })
    }

    fn handle(&mut self, a: &mut Args) -> Result<Handle> {
        let at = a.here();
        if a.next_is_num() {
            let x = at!(self, a.num("handle"));
            if x.fract() != 0.0 {
                return Err(self.err(
                    at,
                    format!("a handle must be a whole number or a string, got {x}"),
                ));
            }
            Ok(Handle::Num(x as i64))
        } else {
            Ok(Handle::Name(at!(self, a.string("handle"))))
        }
    }

    /// `n` numbers of a parameter.
    pub fn floats(&self, p: &Param, n: usize) -> Result<Vec<f64>> {
        match p.nums() {
            Some(v) if v.len() == n => Ok(v.to_vec()),
            Some(v) => Err(self.err(
                p.vat,
                format!("\"{}\" needs {n} numbers, got {}", p.name, v.len()),
            )),
            None => Err(self.err(p.vat, format!("\"{}\" needs numbers, got strings", p.name))),
        }
    }

    fn string_param(&self, p: &Param) -> Result<String> {
        match p.strs() {
            Some([s]) => Ok(s.clone()),
            _ => Err(self.err(p.vat, format!("\"{}\" needs one string", p.name))),
        }
    }

    /// The declaration of a primitive variable: inline, `Declare`d, or standard.
    pub fn decl(&self, p: &Param) -> Result<Decl> {
        if let Some(d) = p.inline {
            return Ok(d);
        }
        self.declared
            .get(&p.name)
            .copied()
            .or_else(|| standard(&p.name))
            .ok_or_else(|| {
                self.err(
                    p.at,
                    format!(
                        "undeclared parameter \"{}\" (declare it with Declare, or inline as \"class type {}\")",
                        p.name, p.name
                    ),
                )
            })
    }

    fn option(&mut self, name: &str, params: &[Param]) -> Result<()> {
        for p in params {
            match (name, p.name.as_str()) {
                ("limits", "bucketsize") => {
                    let v = self.floats(p, 2)?;
                    if !(v[0] >= 1.0 && v[1] >= 1.0 && v[0] <= 4096.0 && v[1] <= 4096.0) {
                        return Err(self.err(p.vat, "bucketsize must be 1 to 4096 pixels"));
                    }
                    if v[0] != v[1] {
                        self.warn(
                            "bucket",
                            p.at,
                            "buckets are square: the larger bucketsize is used",
                        );
                    }
                    self.opts.bucket = Some(v[0].max(v[1]) as u32);
                }
                ("limits", "gridsize") => {
                    let v = self.floats(p, 1)?;
                    if v[0] < 1.0 {
                        return Err(self.err(p.vat, "gridsize must be at least 1"));
                    }
                    if v[0] != f64::from(crate::hider::reyes::MAX_GRID) {
                        self.warn(
                            "gridsize",
                            p.at,
                            format!(
                                "gridsize: grids hold at most {} micropolygons (fixed)",
                                crate::hider::reyes::MAX_GRID
                            ),
                        );
                    }
                }
                (
                    "searchpath",
                    kind @ ("shader" | "texture" | "archive" | "procedural" | "resource"),
                ) => {
                    let s = self.string_param(p)?;
                    let old = self.opts.searchpath.get(kind).cloned().unwrap_or_default();
                    let mut paths = Vec::new();
                    for part in s.split(':') {
                        match part {
                            "" => {}
                            "@" | "&" => paths.extend(old.iter().cloned()),
                            dir => paths.push(self.resolve_dir(dir)),
                        }
                    }
                    self.opts.searchpath.insert(kind.to_string(), paths);
                }
                ("statistics", _) => {}
                _ => self.warn(
                    &format!("option-{name}-{}", p.name),
                    p.at,
                    format!(
                        "Option \"{name}\" \"{}\" is not supported (ignored)",
                        p.name
                    ),
                ),
            }
        }
        Ok(())
    }

    fn attribute(&mut self, name: &str, params: &[Param]) -> Result<()> {
        for p in params {
            match (name, p.name.as_str()) {
                ("displacementbound", "sphere") => {
                    let v = self.floats(p, 1)?;
                    if v[0] < 0.0 {
                        return Err(self.err(p.vat, "displacementbound sphere must be >= 0"));
                    }
                    // Object units: scaled to world by the CTM's largest axis.
                    let m = self.attrs.ctm;
                    let scale = [m.x_axis, m.y_axis, m.z_axis]
                        .iter()
                        .map(|a| a.truncate().length())
                        .fold(0.0, f64::max);
                    self.attrs.displacement_bound = (v[0] * scale) as f32;
                }
                ("displacementbound", "coordinatesystem") => {
                    let s = self.string_param(p)?;
                    if s != "object" && s != "shader" && s != "current" {
                        self.warn(
                            "dbcoord",
                            p.at,
                            format!("displacementbound in \"{s}\" space is taken in object space"),
                        );
                    }
                }
                ("identifier", "name") => self.attrs.name = Some(self.string_param(p)?),
                ("dice", "binary") | ("dice", "rasterorient") => {
                    let _ = self.floats(p, 1)?;
                    self.warn(
                        &format!("dice{}", p.name),
                        p.at,
                        format!("Attribute \"dice\" \"{}\": grids are always diced by edge rates (ignored)", p.name),
                    );
                }
                _ => self.warn(
                    &format!("attr-{name}-{}", p.name),
                    p.at,
                    format!(
                        "Attribute \"{name}\" \"{}\" is not supported (ignored)",
                        p.name
                    ),
                ),
            }
        }
        Ok(())
    }

    fn resolve_dir(&self, dir: &str) -> PathBuf {
        let p = Path::new(dir);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.dir.join(p)
        }
    }

    /// A file name looked up in the search path of `kind`, then beside the scene.
    fn find(&self, kind: &str, name: &str) -> PathBuf {
        let p = Path::new(name);
        if p.is_absolute() {
            return p.to_path_buf();
        }
        for d in self.opts.searchpath.get(kind).into_iter().flatten() {
            let q = d.join(p);
            if q.exists() {
                return q;
            }
        }
        let beside = self
            .file
            .parent()
            .map(|d| d.join(p))
            .unwrap_or_else(|| p.to_path_buf());
        if beside.exists() {
            return beside;
        }
        self.dir.join(p)
    }

    fn read_archive(&mut self, name: &str, at: Pos) -> Result<()> {
        if self.archive_depth >= MAX_ARCHIVE_DEPTH {
            return Err(self.err(at, format!("ReadArchive: archives nested more than {MAX_ARCHIVE_DEPTH} deep (does one read itself?)")));
        }
        let path = self.find("archive", name);
        let bytes = super::read_file(&path).map_err(|e| {
            self.err(
                at,
                format!("ReadArchive: cannot read {}: {e}", path.display()),
            )
        })?;
        if bytes.len() as u64 > super::MAX_RIB_BYTES {
            return Err(self.err(at, format!("ReadArchive: {} is too large", path.display())));
        }
        let bytes = super::gunzip_if_needed(&path, &bytes)?;
        self.archive_depth += 1;
        let r = self.run(&path, &bytes);
        self.archive_depth -= 1;
        r
    }

    /// The graph of shader `name` of `kind`: a library shader, or a `.toml` graph
    /// file in the shader search path; `None` if there is none.
    fn graph(&self, kind: ShaderKind, name: &str) -> Result<Option<Graph>> {
        let g = if name.ends_with(".toml") {
            let path = self.find("shader", name);
            match library::load(&path.to_string_lossy(), Path::new("")) {
                Ok(g) => g,
                Err(Error::Usage(_)) => return Ok(None),
                Err(e) => return Err(e),
            }
        } else {
            match library::graph(name) {
                Some(g) => g?,
                None => return Ok(None),
            }
        };
        Ok((g.kind == kind).then_some(g))
    }

    /// Compiles shader `name` with the parameter list, point-typed values taken
    /// from the current space to world space. `None` if there is no such shader.
    fn shader(
        &mut self,
        kind: ShaderKind,
        name: &str,
        params: &[Param],
        at: Pos,
    ) -> Result<Option<Arc<Program>>> {
        let Some(graph) = self.graph(kind, name)? else {
            return Ok(None);
        };
        let loc = Loc {
            file: self.file.clone(),
            line: at.line as usize,
        };
        // Shader space is the current one. (Before the world block it is relative
        // to the camera, which is not known yet: such lights are placed as if the
        // camera were at the world origin, see docs/rib.md.)
        let to_world = self.attrs.ctm;
        let mut overrides = Vec::new();
        for p in params {
            let Some(gp) = graph.params.iter().find(|g| g.name == p.name) else {
                self.warn(
                    &format!("param-{name}-{}", p.name),
                    p.at,
                    format!(
                        "shader \"{name}\" has no parameter \"{}\" (ignored; it has {})",
                        p.name,
                        graph
                            .params
                            .iter()
                            .map(|g| g.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                );
                continue;
            };
            let ty = gp.ty.unwrap_or(match &gp.default {
                Input::Num(_) => ShaderType::Float,
                Input::Str(_) => ShaderType::String,
                Input::List(l) if l.len() == 3 => ShaderType::Color,
                Input::List(_) => ShaderType::FloatList,
            });
            let value = self.shader_value(p, ty, &to_world)?;
            crate::scene::materials::check_param(&p.name, &value)
                .map_err(|m| self.err(p.vat, m))?;
            let value = match (p.name.as_str(), &value) {
                // A texture name made by MakeTexture stands for its picture.
                (_, Input::Str(s))
                    if ty == ShaderType::String && self.made_textures.contains_key(s) =>
                {
                    Input::Str(self.made_textures[s].clone())
                }
                _ => value,
            };
            overrides.push(Override {
                name: p.name.clone(),
                value,
                loc: loc.clone(),
            });
        }
        let tex = TexCtx {
            dir: self.texture_dir(),
            cache: self.textures.clone(),
        };
        let mut prog = compile::compile_with(&graph, &overrides, self.registry, Some(tex))
            .map_err(|e| match e {
                Error::Input { msg, .. } => self.err(at, format!("shader \"{name}\": {msg}")),
                other => other,
            })?;
        prog.name = format!(
            "{name} ({}:{})",
            self.file.file_name().map_or_else(
                || self.file.display().to_string(),
                |f| f.to_string_lossy().into_owned()
            ),
            at.line
        );
        Ok(Some(Arc::new(prog)))
    }

    /// Where relative texture names resolve: the first texture search path entry,
    /// else beside the scene.
    fn texture_dir(&self) -> PathBuf {
        self.opts
            .searchpath
            .get("texture")
            .and_then(|v| v.first().cloned())
            .unwrap_or_else(|| self.dir.clone())
    }

    /// A RIB parameter value as a shader input of type `ty`.
    fn shader_value(&self, p: &Param, ty: ShaderType, to_world: &DMat4) -> Result<Input> {
        let want = |n: usize| -> Result<Vec<f64>> {
            match p.nums() {
                Some(v) if v.len() == n => Ok(v.to_vec()),
                Some(v) => Err(self.err(
                    p.vat,
                    format!(
                        "\"{}\" is a {ty} and needs {n} number{}, got {}",
                        p.name,
                        if n == 1 { "" } else { "s" },
                        v.len()
                    ),
                )),
                None => Err(self.err(p.vat, format!("\"{}\" is a {ty}, not a string", p.name))),
            }
        };
        if let Some(d) = p.inline {
            let compatible = match ty {
                ShaderType::Float => matches!(d.ty, Ty::Float | Ty::Integer),
                ShaderType::Color => d.ty == Ty::Color,
                ShaderType::Point | ShaderType::Vector | ShaderType::Normal => {
                    matches!(d.ty, Ty::Point | Ty::Vector | Ty::Normal)
                }
                ShaderType::String => d.ty == Ty::String,
                ShaderType::FloatList => matches!(d.ty, Ty::Float | Ty::Integer),
            };
            if !compatible || d.class != Class::Uniform && d.class != Class::Constant {
                return Err(self.err(
                    p.at,
                    format!(
                        "\"{}\" is declared {} {} but the shader's parameter is a uniform {ty}",
                        p.name,
                        d.class.name(),
                        d.ty.name()
                    ),
                ));
            }
        }
        let triple = |v: Vec<f64>| Input::List(v.into_iter().map(Input::Num).collect());
        Ok(match ty {
            ShaderType::Float => Input::Num(want(1)?[0]),
            ShaderType::Color => triple(want(3)?),
            ShaderType::Point | ShaderType::Vector | ShaderType::Normal => {
                let v = want(3)?;
                let q = DVec3::new(v[0], v[1], v[2]);
                let w = match ty {
                    ShaderType::Point => to_world.transform_point3(q),
                    ShaderType::Vector => to_world.transform_vector3(q),
                    _ => to_world.inverse().transpose().transform_vector3(q),
                };
                triple(vec![w.x, w.y, w.z])
            }
            ShaderType::String => match p.strs() {
                Some([s]) => Input::Str(s.clone()),
                _ => return Err(self.err(p.vat, format!("\"{}\" needs one string", p.name))),
            },
            ShaderType::FloatList => match p.nums() {
                Some(v) if !v.is_empty() => Input::List(v.iter().map(|&x| Input::Num(x)).collect()),
                _ => return Err(self.err(p.vat, format!("\"{}\" needs numbers", p.name))),
            },
        })
    }

    fn light(
        &mut self,
        c: &Call,
        name: &str,
        handle: Handle,
        params: &[Param],
        at: Pos,
    ) -> Result<()> {
        let area = c.name == "AreaLightSource";
        let shader = if area {
            self.warn("arealight", at, "AreaLightSource is rendered as a point light at the origin of its coordinate system (pointlight with the given intensity and lightcolor)");
            "pointlight"
        } else {
            name
        };
        let params: Vec<Param> = if area {
            params
                .iter()
                .filter(|p| matches!(p.name.as_str(), "intensity" | "lightcolor"))
                .cloned()
                .collect()
        } else {
            params.to_vec()
        };
        let Some(program) = self.shader(ShaderKind::Light, shader, &params, at)? else {
            self.warn(
                &format!("light-{name}"),
                at,
                format!("unknown light shader \"{name}\" (the light is left out)"),
            );
            return Ok(());
        };
        let index = self.lights.len();
        self.lights.push(Light {
            name: format!("{name} {handle:?}"),
            program,
        });
        self.light_used.push(false);
        self.light_handles.insert(handle, index);
        self.attrs.lights_on.resize(self.lights.len(), false);
        self.attrs.lights_on[index] = true;
        // Saved attribute states know nothing of it: off when they come back.
        Ok(())
    }

    /// The material for a primitive with the current attributes (and an optional
    /// constant Cs/Os of its own).
    pub fn material(&mut self, color: Option<Vec3>, opacity: Option<Vec3>) -> Result<usize> {
        let a = &self.attrs;
        let key = MaterialKey {
            surface: Arc::as_ptr(&a.surface) as usize,
            displacement: a
                .displacement
                .as_ref()
                .map_or(0, |d| Arc::as_ptr(d) as usize),
            color: color.unwrap_or(a.color).to_array().map(f32::to_bits),
            opacity: opacity.unwrap_or(a.opacity).to_array().map(f32::to_bits),
            bound: a.displacement_bound.to_bits(),
        };
        // Lights: the scene shades every primitive with one light list.
        let on = self.attrs.lights_on.clone();
        for (u, &o) in self.light_used.iter_mut().zip(&on) {
            *u |= o;
        }
        self.light_sets.insert(on);
        if let Some(&i) = self.material_keys.get(&key) {
            return Ok(i);
        }
        let i = self.materials.len();
        self.materials.push(Material {
            name: format!("material{i}"),
            surface: a.surface.clone(),
            displacement: a.displacement.clone(),
            displacement_bound: a.displacement_bound,
            color: color.unwrap_or(a.color),
            opacity: opacity.unwrap_or(a.opacity),
            interpolation: Interpolation::Phong,
        });
        self.material_keys.insert(key, i);
        // Textures are opened for the materials a primitive uses.
        if self.opened.insert(Arc::as_ptr(&a.surface) as usize) {
            let (file, at) = a.surface_at.clone();
            for p in std::iter::once(&a.surface).chain(a.displacement.iter()) {
                for (t, _) in p.textures() {
                    t.open().map_err(|m| {
                        Error::input_at(&file, at.line as usize, at.col as usize, m)
                    })?;
                }
            }
        }
        Ok(i)
    }

    /// Adds a primitive's object with the current attributes.
    pub fn add_object(&mut self, shape: crate::scene::Shape, material: usize, what: &str) {
        let parametric = crate::scene::Parametric {
            reversed: self.reversed(),
            st: self.attrs.st,
        };
        let name = match &self.attrs.name {
            Some(n) => format!("{n}:{what}{}", self.objects.len()),
            None => format!("{what}{}", self.objects.len()),
        };
        self.objects.push(Object {
            name,
            shape,
            material,
            two_sided: self.attrs.two_sided,
            shading_rate: Some(self.attrs.shading_rate),
            transform: self.attrs.ctm.as_mat4(),
            parametric,
        });
    }

    /// Is geometry accepted here (inside the world block, in the first frame)?
    pub fn geometry_allowed(&mut self, c: &Call) -> Result<bool> {
        if !self.in_world {
            return Err(self.err(c.at, format!("{} outside WorldBegin/WorldEnd", c.name)));
        }
        Ok(!self.skip_world)
    }

    /// The scene, once the whole file is read.
    pub fn finish(mut self) -> Result<Scene> {
        let end = Pos { line: 0, col: 0 };
        if let Some((_, _, at)) = &self.recording {
            return Err(self.err(*at, "ObjectBegin without ObjectEnd"));
        }
        if self.in_world {
            self.warnings.push(format!(
                "{}: the file ends inside the world block (no WorldEnd)",
                self.file.display()
            ));
        }
        let o = &self.opts;
        let camera_ctm = self.camera.unwrap_or(DMat4::IDENTITY);
        let aspect = o
            .frame_aspect
            .unwrap_or(f64::from(o.xres) * o.pixel_aspect / f64::from(o.yres));
        let window = o.screen_window.unwrap_or(if aspect >= 1.0 {
            [-aspect, aspect, -1.0, 1.0]
        } else {
            [-1.0, 1.0, -1.0 / aspect, 1.0 / aspect]
        });
        let (window, perspective) = match o.proj {
            Proj::Perspective(fov) => {
                let t = (fov.to_radians() * 0.5).tan();
                (window.map(|x| x * t), true)
            }
            Proj::Orthographic => (window, false),
        };
        let flip = DMat4::from_scale(DVec3::new(1.0, 1.0, -1.0));
        let camera = Camera {
            near: o.near as f32,
            far: o.far as f32,
            view: Some(CameraView {
                world_to_camera: (flip * camera_ctm).as_mat4(),
                window,
                perspective,
            }),
            ..Camera::default()
        };
        camera
            .validate()
            .map_err(|m| self.err(end, format!("camera: {m}")))?;
        let (sx, sy) = o.samples;
        let image = ImageSettings {
            width: o.xres,
            height: o.yres,
            samples: sx * sy,
            filter: o.filter.0,
            filter_width: o.filter.1 as f32,
            ..ImageSettings::default()
        };
        let render = RenderSettings {
            hider: HiderKind::Reyes,
            shading_rate: self.world_rate,
            bucket_size: o.bucket,
            strip_height: RenderSettings::default_strip_height(HiderKind::Reyes),
            flatness: o.flatness.unwrap_or(RenderSettings::default().flatness),
            reyes_smooth: self.attrs.smooth,
            ..RenderSettings::default()
        };
        let crop = {
            let c = o.crop;
            let px = |f: f64, n: u32| (f * f64::from(n)).ceil() as i64;
            let r = [
                px(c[0], o.xres),
                px(c[1], o.xres),
                px(c[2], o.yres),
                px(c[3], o.yres),
            ];
            (c != [0.0, 1.0, 0.0, 1.0] && r[0] < r[1] && r[2] < r[3]).then_some(r)
        };
        let mut output = Output {
            crop,
            // RenderMan's own encoding, linear unless Exposure gives a gamma.
            exposure: Some((o.exposure.0 as f32, o.exposure.1 as f32)),
            quantize: Some(o.quantize),
            ..Output::default()
        };
        if let Some((name, _, mode)) = &o.display {
            output.file = Some(self.dir.join(name));
            output.alpha = mode.contains('a');
        }
        // One light list for the whole scene: the lights some primitive saw on.
        if self.light_sets.len() > 1 {
            self.warnings.push(format!(
                "{}: primitives see different sets of lights (Illuminate, lights inside attribute blocks); every light that is on for any primitive lights all of them",
                self.file.display()
            ));
        }
        let lights = self
            .lights
            .into_iter()
            .zip(&self.light_used)
            .filter(|(_, &u)| u)
            .map(|(l, _)| l)
            .collect();
        Ok(Scene {
            image,
            render,
            camera,
            // RIB scenes are stored in world coordinates (see `Scene::origin`).
            origin: glam::DVec3::ZERO,
            lights,
            materials: self.materials,
            atmosphere: self.atmosphere,
            objects: self.objects,
            output,
            warnings: self.warnings,
        })
    }
}

/// RenderMan's `Skew angle d1 d2`: shears along d2 so that vectors along d1 turn by
/// `angle` degrees towards d2 (RI 3.2 §4.3): p ↦ p + k·(n·p)·a, with a = d̂2, n the
/// unit vector perpendicular to a in the plane of d1 and d2, and k = tan(φ + angle)
/// − tan(φ) for d1's angle φ from n.
fn skew(angle: f64, d1: DVec3, d2: DVec3) -> std::result::Result<DMat4, String> {
    let a = d2
        .try_normalize()
        .ok_or("the second vector must not be zero")?;
    let d1 = d1
        .try_normalize()
        .ok_or("the first vector must not be zero")?;
    let perp = d1 - a * d1.dot(a);
    let n = perp
        .try_normalize()
        .ok_or("the two vectors must not be parallel")?;
    let (alpha, beta) = (d1.dot(n), d1.dot(a));
    let phi = beta.atan2(alpha);
    let target = phi + angle.to_radians();
    if target.abs() >= std::f64::consts::FRAC_PI_2 {
        return Err(format!("an angle of {angle} degrees collapses the space"));
    }
    let k = target.tan() - phi.tan();
    // M = I + k·a·nᵀ (column vectors).
    let cols = [
        DVec3::X + a * (k * n.x),
        DVec3::Y + a * (k * n.y),
        DVec3::Z + a * (k * n.z),
    ];
    Ok(DMat4::from_cols(
        cols[0].extend(0.0),
        cols[1].extend(0.0),
        cols[2].extend(0.0),
        glam::DVec4::W,
    ))
}

/// A parameter's numbers as f32 triples (points, normals, colours).
pub(super) fn triples(v: &[f64]) -> Vec<Vec3> {
    v.chunks_exact(3)
        .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
        .collect()
}

/// Checks a parameter's value count for a primitive and returns its numbers.
pub(super) fn values_for<'p>(
    rib: &Rib,
    p: &'p Param,
    decl: Decl,
    sizes: super::params::Sizes,
) -> Result<&'p [f64]> {
    let want = decl.count(sizes);
    match &p.values {
        Values::Nums(v) if v.len() == want => Ok(v),
        Values::Nums(v) => Err(rib.err(
            p.vat,
            format!(
                "\"{}\" ({} {}{}) needs {want} numbers here, got {}",
                p.name,
                decl.class.name(),
                decl.ty.name(),
                if decl.len > 1 {
                    format!("[{}]", decl.len)
                } else {
                    String::new()
                },
                v.len()
            ),
        )),
        Values::Strs(_) => {
            Err(rib.err(p.vat, format!("\"{}\" needs numbers, got strings", p.name)))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skew_turns_the_first_vector_by_the_angle() {
        let m = skew(30.0, DVec3::X, DVec3::Y).unwrap();
        let x = m.transform_vector3(DVec3::X);
        let ang = x.angle_between(DVec3::X).to_degrees();
        assert!((ang - 30.0).abs() < 1e-9, "{ang}");
        // Along d2 nothing moves.
        assert!((m.transform_vector3(DVec3::Y) - DVec3::Y).length() < 1e-12);
        assert!(skew(95.0, DVec3::X, DVec3::Y).is_err());
        assert!(skew(10.0, DVec3::X, DVec3::X * 2.0).is_err());
        // d1 not perpendicular to d2.
        let d1 = DVec3::new(1.0, 1.0, 0.0);
        let m = skew(20.0, d1, DVec3::Y).unwrap();
        let ang = m.transform_vector3(d1).angle_between(d1).to_degrees();
        assert!((ang - 20.0).abs() < 1e-9, "{ang}");
    }
}
