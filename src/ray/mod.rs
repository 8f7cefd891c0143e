//! Ray casting against the scene (Foley et al. §15.10): a bounding volume hierarchy
//! over the scene's surfaces as world-space triangles, with occlusion and
//! nearest-hit queries.
//!
//! This is the first piece of ray tracing in scanrender and is kept independent of
//! its one user so far (ray-traced shadows, the exact reference for shadow maps):
//! reflections or a ray-casting hider can query the same structure.
//!
//! The hierarchy is the `obvhs` crate's compressed wide BVH (CWBVH: eight-way
//! nodes of 80 bytes, Ylitie et al. 2017, built from a PLOC binary BVH, Meister &
//! Bittner 2018) with its SIMD traversal (four child boxes at a time): a well-kept
//! crate with a fast builder and traversal, rather than a hierarchy of our own
//! (docs/shadows.md, "Ray casting", gives its build and query numbers).
//! Triangles are intersected with Möller & Trumbore's test.
//!
//! A query's answer is a property of the triangles alone — a segment is occluded iff
//! some triangle meets it — never of the tree's shape or traversal order, so ray
//! results are deterministic whatever the build.

pub mod tessellate;

use std::time::{Duration, Instant};

use glam::{Vec3, Vec3A};
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;

use crate::scene::Scene;

/// A bounding volume hierarchy over world-space triangles.
pub struct Bvh {
    bvh: CwBvh,
    tris: Vec<Triangle>,
    /// Time the build took (tessellation not included).
    pub build_time: Duration,
}

impl std::fmt::Debug for Bvh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Bvh({} triangles)", self.tris.len())
    }
}

impl Bvh {
    /// The hierarchy over `tris` (each `[a, b, c]`; orientation is irrelevant).
    pub fn new(tris: &[[Vec3; 3]]) -> Bvh {
        let t0 = Instant::now();
        let tris: Vec<Triangle> = tris
            .iter()
            .filter(|t| t.iter().all(|p| p.is_finite()))
            .map(|t| Triangle {
                v0: Vec3A::from(t[0]),
                v1: Vec3A::from(t[1]),
                v2: Vec3A::from(t[2]),
            })
            .collect();
        let mut core = Duration::default();
        let bvh = if tris.is_empty() {
            CwBvh::default()
        } else {
            build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut core)
        };
        Bvh {
            bvh,
            tris,
            build_time: t0.elapsed(),
        }
    }

    /// The hierarchy over every surface of `scene` (patches tessellated finely, see
    /// [`tessellate`]).
    pub fn from_scene(scene: &Scene) -> Bvh {
        Bvh::new(&tessellate::scene_triangles(scene))
    }

    pub fn triangles(&self) -> usize {
        self.tris.len()
    }

    /// Bytes held by the nodes, the triangles and the index.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(self.bvh.nodes.as_slice())
            + std::mem::size_of_val(self.bvh.primitive_indices.as_slice())
            + std::mem::size_of_val(self.tris.as_slice())
    }

    fn ray(o: Vec3, d: Vec3, tmin: f32, tmax: f32) -> Option<Ray> {
        (o.is_finite() && d.is_finite() && d != Vec3::ZERO && tmin < tmax)
            .then(|| Ray::new(o.into(), d.into(), tmin, tmax))
    }

    /// Whether the segment `o + t·d`, tmin < t < tmax, meets a triangle (`d` need not
    /// be unit; t is in its units).
    pub fn occluded(&self, o: Vec3, d: Vec3, tmin: f32, tmax: f32) -> bool {
        if self.tris.is_empty() {
            return false;
        }
        let Some(ray) = Bvh::ray(o, d, tmin, tmax) else {
            return false;
        };
        let tris = &self.tris;
        let idx = &self.bvh.primitive_indices;
        !self
            .bvh
            .ray_traverse_miss(ray, |r, id| tris[idx[id] as usize].intersect(r))
    }

    /// The nearest triangle the ray `o + t·d` meets for tmin ≤ t ≤ tmax: its index
    /// (in the order given to [`Bvh::new`], less non-finite ones) and t.
    pub fn nearest(&self, o: Vec3, d: Vec3, tmin: f32, tmax: f32) -> Option<(usize, f32)> {
        if self.tris.is_empty() {
            return None;
        }
        let ray = Bvh::ray(o, d, tmin, tmax)?;
        let tris = &self.tris;
        let idx = &self.bvh.primitive_indices;
        let mut hit = RayHit::none();
        self.bvh
            .ray_traverse(ray, &mut hit, |r, id| tris[idx[id] as usize].intersect(r))
            .then(|| (idx[hit.primitive_id as usize] as usize, hit.t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(z: f32) -> [[Vec3; 3]; 2] {
        let (a, b, c, d) = (
            Vec3::new(-1.0, -1.0, z),
            Vec3::new(1.0, -1.0, z),
            Vec3::new(1.0, 1.0, z),
            Vec3::new(-1.0, 1.0, z),
        );
        [[a, b, c], [a, c, d]]
    }

    #[test]
    fn occlusion_and_nearest_hit_agree_with_brute_force() {
        let mut tris = Vec::new();
        for k in 0..20 {
            tris.extend(quad(k as f32 * 0.5));
        }
        let bvh = Bvh::new(&tris);
        assert_eq!(bvh.triangles(), 40);
        let o = Vec3::new(0.1, 0.2, -1.0);
        let d = Vec3::Z;
        assert!(bvh.occluded(o, d, 0.0, 1.5));
        assert!(!bvh.occluded(o, d, 0.0, 0.9));
        // Between the planes at z = 2.0 and 2.5: nothing.
        assert!(!bvh.occluded(o, d, 3.1, 3.4));
        let (i, t) = bvh.nearest(o, d, 1.2, f32::INFINITY).unwrap();
        assert!((t - 1.5).abs() < 1e-6, "{t}");
        assert!(i == 2 || i == 3, "{i}");
        // Outside the quads' square.
        assert!(!bvh.occluded(Vec3::new(1.5, 0.0, -1.0), d, 0.0, 100.0));
        // A degenerate query hits nothing.
        assert!(!bvh.occluded(o, Vec3::ZERO, 0.0, 1.0));
    }
}
