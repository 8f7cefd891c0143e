//! Geometry: primitives in world space, knowing nothing of hiders.

pub mod bicubic;
pub mod patchmesh;
