//! Geometry: primitives in world space, knowing nothing of hiders.
