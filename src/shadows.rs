//! The render's shadow maps and ray caster: what the lights' `shadow` lookups read
//! ([`crate::shading::shadow`]), built lazily — on the first lookup that needs
//! them, once per render, shared by every strip — by the renderer itself.
//!
//! A depth map is rendered by the scene's own hider through the whole pipeline, in
//! a depth-only pass: a copy of the scene seen from the light, with every surface
//! two-sided in one `constant` material, no lights and no atmosphere, one sample
//! per texel and a width-1 box filter, into a sink that keeps only depth (Williams
//! 1978's first pass; Foley §16.4.4).
//!
//! * A spot light of half-angle ≤ `MAX_SPOT_HALF_ANGLE` gets one perspective view along
//!   its axis whose field of view holds the cone plus `CUBE_MARGIN` texels.
//! * A point light (or a wider spot) gets six 90° cube faces, each widened by
//!   `CUBE_MARGIN` texels.
//! * A distant light gets a parallel projection fitted to the scene's bound: the
//!   perspective view of the scene warped by [`Parallel`] (the eye at infinity).
//!
//! The pass runs on a thread of its own (the strip that asked for the map waits
//! for it, as do any others that need it meanwhile), with the render's thread
//! count: the strip workers' per-thread scratch stays theirs.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use glam::{Mat4, Vec3};

use crate::camera::Camera;
use crate::error::Result;
use crate::film::Strip;
use crate::filter::FilterKind;
use crate::ray::{tessellate::scene_bound, Bvh};
use crate::render::{render, RenderOptions};
use crate::scene::{Scene, Shape};
use crate::shading::program::{Emission, Op};
use crate::shading::shadow::{
    DepthFace, MapView, Parallel, ShadowKind, ShadowMap, ShadowOp, ShadowSource, CUBE_MARGIN,
    MAX_SPOT_HALF_ANGLE,
};
use crate::shading::texture::cube::face_axes;
use crate::shading::Material;
use crate::sink::{ImageInfo, Sink};

/// What was built, for `--stats`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ShadowStats {
    /// Depth maps rendered, their faces, the bytes they hold and the time taken.
    pub maps: u64,
    pub faces: u64,
    pub map_bytes: u64,
    pub t_maps: Duration,
    /// The BVH: triangles, bytes, build time (tessellation included).
    pub bvh_triangles: u64,
    pub bvh_bytes: u64,
    pub t_bvh: Duration,
    /// Shadow rays cast.
    pub rays: u64,
}

/// The shadow maps and BVH of one render.
pub struct RenderShadows<'a> {
    scene: &'a Scene,
    threads: usize,
    /// One slot per map-reading shadow instruction of the scene's lights, by the
    /// instruction's address.
    maps: Vec<(usize, OnceLock<Option<ShadowMap>>)>,
    bvh: OnceLock<Bvh>,
    t_maps: Mutex<Duration>,
    t_bvh: Mutex<Duration>,
    rays: AtomicU64,
}

/// The shadow instructions of the scene's lights.
fn shadow_ops(scene: &Scene) -> impl Iterator<Item = &ShadowOp> {
    scene.lights.iter().flat_map(|l| {
        l.program.instrs.iter().filter_map(|i| match &i.op {
            Op::Shadow(s) => Some(&**s),
            _ => None,
        })
    })
}

impl<'a> RenderShadows<'a> {
    /// The shadows of `scene`, or `None` when no light has a shadow lookup.
    /// `threads` is the render's thread count (for the depth passes).
    pub fn new(scene: &'a Scene, threads: usize) -> Option<RenderShadows<'a>> {
        let mut maps = Vec::new();
        let mut any = false;
        for op in shadow_ops(scene) {
            any = true;
            if op.spec.kind == ShadowKind::Map {
                maps.push((op as *const ShadowOp as usize, OnceLock::new()));
            }
        }
        any.then(|| RenderShadows {
            scene,
            threads,
            maps,
            bvh: OnceLock::new(),
            t_maps: Mutex::new(Duration::ZERO),
            t_bvh: Mutex::new(Duration::ZERO),
            rays: AtomicU64::new(0),
        })
    }

    /// What was built so far.
    pub fn stats(&self) -> ShadowStats {
        let mut s = ShadowStats::default();
        for (_, m) in &self.maps {
            if let Some(Some(m)) = m.get() {
                s.maps += 1;
                s.faces += match &m.view {
                    MapView::Point { faces, .. } => faces.len() as u64,
                    MapView::Parallel { .. } => 1,
                };
                s.map_bytes += m.bytes() as u64;
            }
        }
        s.t_maps = *self.t_maps.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(b) = self.bvh.get() {
            s.bvh_triangles = b.triangles() as u64;
            s.bvh_bytes = b.bytes() as u64;
        }
        s.t_bvh = *self.t_bvh.lock().unwrap_or_else(|e| e.into_inner());
        s.rays = self.rays.load(Ordering::Relaxed);
        s
    }

    fn build_map(&self, op: &ShadowOp) -> Option<ShadowMap> {
        let t0 = Instant::now();
        let em = *op.emission.get()?;
        let map = std::thread::scope(|s| {
            s.spawn(|| build_map(self.scene, em, op.spec.resolution, self.threads))
                .join()
                .ok()
                .and_then(|r| r.ok())
        });
        *self.t_maps.lock().unwrap_or_else(|e| e.into_inner()) += t0.elapsed();
        map.flatten()
    }
}

impl ShadowSource for RenderShadows<'_> {
    fn map(&self, op: &ShadowOp) -> Option<&ShadowMap> {
        let key = op as *const ShadowOp as usize;
        let slot = &self.maps.iter().find(|(k, _)| *k == key)?.1;
        slot.get_or_init(|| self.build_map(op)).as_ref()
    }

    fn occluded(&self, o: Vec3, d: Vec3, tmin: f32, tmax: f32) -> bool {
        self.rays.fetch_add(1, Ordering::Relaxed);
        let bvh = self.bvh.get_or_init(|| {
            let t0 = Instant::now();
            let b = Bvh::from_scene(self.scene);
            *self.t_bvh.lock().unwrap_or_else(|e| e.into_inner()) += t0.elapsed();
            b
        });
        bvh.occluded(o, d, tmin, tmax)
    }
}

/// A sink that keeps the depth of every pixel.
struct DepthSink {
    width: usize,
    depth: Vec<f32>,
}

impl Sink for DepthSink {
    fn begin(&mut self, info: &ImageInfo) -> Result<()> {
        self.width = info.width as usize;
        self.depth = vec![f32::INFINITY; info.width as usize * info.height as usize];
        Ok(())
    }

    fn write_strip(&mut self, strip: Strip) -> Result<()> {
        let at = strip.y0 as usize * self.width;
        self.depth[at..at + strip.z.len()].copy_from_slice(&strip.z);
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}

/// A unit vector not parallel to `axis`, for a camera's up.
fn up_for(axis: Vec3) -> Vec3 {
    if axis.normalize_or_zero().y.abs() < 0.9 {
        Vec3::Y
    } else {
        Vec3::Z
    }
}

/// Renders the depth of `scene` through `camera` at `res`², with the geometry
/// first moved by `warp` (if given).
fn depth_pass(
    scene: &Scene,
    camera: Camera,
    res: u32,
    warp: Option<&dyn Fn(Vec3) -> Vec3>,
    threads: usize,
) -> Result<DepthFace> {
    let mut d = Scene {
        image: crate::scene::ImageSettings {
            width: res,
            height: res,
            samples: 1,
            background: Vec3::ZERO,
            filter: FilterKind::Box,
            filter_width: 1.0,
            seed: 0,
        },
        render: scene.render.clone(),
        // The maps are looked up with world points: the depth scene holds world
        // positions (the stored ones plus the scene's origin).
        origin: glam::DVec3::ZERO,
        camera,
        lights: Vec::new(),
        materials: vec![Material::from_library("shadow depth", "constant", &[])?],
        atmosphere: None,
        objects: scene.objects.clone(),
        ..Default::default()
    };
    d.render.exact_coverage = false;
    // Quadrics are kept in object space under their transform, which the depth
    // pass drops (and a warp is not affine): they enter as world-space meshes.
    let tol = crate::ray::tessellate::scene_tolerance(scene);
    for o in &mut d.objects {
        // Stored geometry is relative to the scene origin; a quadric's mesh is
        // made in world space from its transform.
        let at = scene.origin;
        let world = |p: &mut Vec3| *p = (p.as_dvec3() + at).as_vec3();
        if let Shape::Quadric(q) = &o.shape {
            let m = crate::ray::tessellate::quadric_world_mesh(o, q, tol);
            o.shape = Shape::Mesh(m);
        } else if at != glam::DVec3::ZERO {
            match &mut o.shape {
                Shape::Mesh(m) => m.positions.iter_mut().for_each(world),
                Shape::Patches(ps) => ps.iter_mut().for_each(|p| p.cp.iter_mut().for_each(world)),
                Shape::Quadric(_) => {}
            }
        }
        o.material = 0;
        o.two_sided = true;
        o.transform = Mat4::IDENTITY;
        if let Some(w) = warp {
            match &mut o.shape {
                Shape::Mesh(m) => m.positions.iter_mut().for_each(|p| *p = w(*p)),
                Shape::Patches(ps) => {
                    for p in ps {
                        p.cp.iter_mut().for_each(|c| *c = w(*c));
                    }
                }
                // None left: made meshes above.
                Shape::Quadric(_) => {}
            }
        }
    }
    let proj = d.camera.projection(res, res);
    let mut sink = DepthSink {
        width: 0,
        depth: Vec::new(),
    };
    render(
        &d,
        &RenderOptions {
            threads,
            crop: None,
        },
        &mut sink,
    )?;
    Ok(DepthFace {
        proj,
        depth: sink.depth,
    })
}

/// Near and far planes holding the distances `lo..hi` along a view axis.
fn clip_range(lo: f32, hi: f32) -> (f32, f32) {
    let far = (hi * 1.001).max(1e-6);
    let near = (lo * 0.999).max(far * 1e-5);
    (near, far.max(near * 1.0001))
}

/// The depth map of a light emitting as `em`, `res` texels a side.
fn build_map(scene: &Scene, em: Emission, res: u32, threads: usize) -> Result<Option<ShadowMap>> {
    let (lo, hi) = scene_bound(scene);
    if !(lo.is_finite() && hi.is_finite()) {
        return Ok(None);
    }
    let corners: Vec<Vec3> = (0..8)
        .map(|k| {
            Vec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    // The share of a widened face the 90° (or the cone) takes.
    let widen = f64::from(res) / f64::from(res.saturating_sub(2 * CUBE_MARGIN).max(1));
    let view = match em {
        Emission::Ambient => return Ok(None),
        Emission::Illuminate { from, cone } => {
            let far = corners
                .iter()
                .map(|c| (*c - from).length())
                .fold(0f32, f32::max);
            let (near, far) = clip_range(0.0, far);
            match cone {
                Some((axis, angle)) if angle <= MAX_SPOT_HALF_ANGLE => {
                    let half = (f64::from(angle).tan() * widen).atan();
                    let cam = Camera {
                        eye: from,
                        look_at: from + axis,
                        up: up_for(axis),
                        fov_y: (2.0 * half).to_degrees() as f32,
                        near,
                        far,
                        view: None,
                    };
                    MapView::Point {
                        from,
                        faces: vec![depth_pass(scene, cam, res, None, threads)?],
                    }
                }
                _ => {
                    let fov = (2.0 * widen.atan()).to_degrees() as f32;
                    let mut faces = Vec::with_capacity(6);
                    for f in 0..6 {
                        let (dir, up) = face_axes(f);
                        let cam = Camera {
                            eye: from,
                            look_at: from + dir,
                            up,
                            fov_y: fov,
                            near,
                            far,
                            view: None,
                        };
                        faces.push(depth_pass(scene, cam, res, None, threads)?);
                    }
                    MapView::Point { from, faces }
                }
            }
        }
        Emission::Solar { axis } => {
            let c = (lo + hi) * 0.5;
            let r = ((hi - lo).length() * 0.5).max(1e-6);
            // The frame's eye 2r behind the centre: scene points lie at d in [r, 3r].
            let frame = Mat4::look_at_rh(c - axis * (2.0 * r), c, up_for(axis));
            let (dmin, dmax) = corners
                .iter()
                .map(|p| -frame.transform_point3(*p).z)
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), d| {
                    (a.min(d), b.max(d))
                });
            // a far beyond the scene keeps 1/(a − d) within a percent over it.
            let a = dmax + 100.0 * (dmax - dmin).max(r * 1e-3);
            let warp = Parallel {
                frame,
                k: 1.0 / r,
                a,
            };
            let (near, far) = clip_range(1.0 / (a - dmin), 1.0 / (a - dmax));
            let cam = Camera {
                eye: Vec3::ZERO,
                look_at: Vec3::NEG_Z,
                up: Vec3::Y,
                fov_y: 90.0,
                near,
                far,
                view: None,
            };
            let w = |p: Vec3| warp.warp(p);
            let mut face = depth_pass(scene, cam, res, Some(&w), threads)?;
            for z in &mut face.depth {
                *z = warp.unwarp_depth(*z);
            }
            MapView::Parallel {
                warp,
                face: Box::new(face),
            }
        }
    };
    Ok(Some(ShadowMap { res, view }))
}
