//! Geometry: primitives (triangle meshes, bicubic patches, quadrics) and the
//! operations on them (transforming, evaluating, splitting). Knows nothing of hiders
//! or file formats.

pub mod bicubic;
pub mod mesh;
pub mod patchmesh;
pub mod quadric;
pub mod sphere;
