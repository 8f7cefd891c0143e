//! Engine-rendered environment maps: the scene seen from a point as a cube map
//! (Greene 1986; the cube form of Blinn & Newell's reflection map, Foley §16.6), for
//! a reflecting object's `environment` lookups — what PRMan users render in a
//! pre-pass. Six square renders through the whole pipeline (the scene's hider,
//! lights, shadows, atmosphere and filter), each a 90° view along one face's axis
//! ([`crate::shading::texture::cube`]), stacked top to bottom into one image six
//! times as tall as wide: exactly the layout the `environment` node reads as a cube
//! map. `scanrender envmap` is its command line.

use glam::Vec3;

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::film::Strip;
use crate::render::{render, RenderOptions};
use crate::scene::Scene;
use crate::shading::texture::cube::face_axes;
use crate::sink::{ImageInfo, Sink};
use crate::stats::Stats;

/// The scene copy that renders face `f` of a cube map of `size`² texels a face,
/// seen from `from`. (The reflecting object itself is left out when the scene is
/// loaded: [`Scene::load_hiding`], so that its material's map need not exist yet.)
pub fn face_scene(scene: &Scene, from: Vec3, size: u32, f: usize) -> Scene {
    let (axis, up) = face_axes(f);
    let mut s = scene.clone();
    s.image.width = size;
    s.image.height = size;
    s.camera = Camera {
        eye: from,
        look_at: from + axis,
        up,
        fov_y: 90.0,
        near: scene.camera.near,
        far: scene.camera.far,
        view: None,
    };
    s
}

/// Renders the cube map of `scene` seen from `from` into `sink` (an image `size`
/// wide and `6·size` tall, faces +x, −x, +y, −y, +z, −z from the top), and returns
/// the six renders' statistics.
pub fn render_cube(
    scene: &Scene,
    from: Vec3,
    size: u32,
    opts: &RenderOptions,
    sink: &mut dyn Sink,
) -> Result<Vec<Stats>> {
    if !from.is_finite() {
        return Err(Error::Usage("the cube map's centre must be finite".into()));
    }
    let mut faces = Faces {
        inner: sink,
        face: 0,
        size,
        begun: false,
    };
    let mut stats = Vec::with_capacity(6);
    for f in 0..6 {
        faces.face = f as u32;
        stats.push(render(&face_scene(scene, from, size, f), opts, &mut faces)?);
    }
    sink.finish()?;
    Ok(stats)
}

/// Forwards each face's strips into its sixth of the stacked image.
struct Faces<'a> {
    inner: &'a mut dyn Sink,
    face: u32,
    size: u32,
    begun: bool,
}

impl Sink for Faces<'_> {
    fn begin(&mut self, _: &ImageInfo) -> Result<()> {
        if !self.begun {
            self.begun = true;
            let (w, h) = (self.size, 6 * self.size);
            self.inner.begin(&ImageInfo {
                width: w,
                height: h,
                full_width: w,
                full_height: h,
                origin: (0, 0),
            })?;
        }
        Ok(())
    }

    fn write_strip(&mut self, mut strip: Strip) -> Result<()> {
        strip.y0 += self.face * self.size;
        self.inner.write_strip(strip)
    }

    /// The stacked image is finished once, after the last face.
    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}
