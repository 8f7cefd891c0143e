//! Cube-face environment maps (Greene, "Environment mapping and other applications
//! of world projections", 1986; the cube form of Blinn & Newell's reflection map,
//! Foley §16.6): six square faces, stacked top to bottom in one image six times as
//! tall as wide, in the order +x, −x, +y, −y, +z, −z (OpenEXR's cube layout).
//!
//! Each face is what a 90° camera at the map's centre sees looking along the face's
//! axis, with its image up along [`face_axes`]'s up vector, as it would appear on
//! the screen (the inside of the cube): `scanrender envmap` renders exactly these
//! six views. A direction is looked up in the face of its largest component.

use glam::Vec3;

/// The view axis and image-up vector of face `f` (+x, −x, +y, −y, +z, −z).
pub fn face_axes(f: usize) -> (Vec3, Vec3) {
    match f {
        0 => (Vec3::X, Vec3::Y),
        1 => (Vec3::NEG_X, Vec3::Y),
        2 => (Vec3::Y, Vec3::NEG_Z),
        3 => (Vec3::NEG_Y, Vec3::Z),
        4 => (Vec3::Z, Vec3::Y),
        _ => (Vec3::NEG_Z, Vec3::Y),
    }
}

/// The face that sees direction `r`: its largest component's axis.
pub fn face_of(r: Vec3) -> usize {
    let a = r.abs();
    if a.x >= a.y && a.x >= a.z {
        usize::from(r.x < 0.0)
    } else if a.y >= a.z {
        2 + usize::from(r.y < 0.0)
    } else {
        4 + usize::from(r.z < 0.0)
    }
}

/// (s, t) ∈ [0, 1]² of direction `r` on face `f`'s plane (s right, t down the
/// image), as the face's camera projects it. Directions behind the face (r·axis ≤
/// 0) map far outside.
pub fn face_st(f: usize, r: Vec3) -> (f32, f32) {
    let (axis, up) = face_axes(f);
    let right = axis.cross(up);
    let d = r.dot(axis);
    if d.is_nan() || d <= 0.0 {
        return (f32::MAX, f32::MAX);
    }
    (0.5 * (1.0 + r.dot(right) / d), 0.5 * (1.0 - r.dot(up) / d))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_cover_their_directions_and_centres() {
        for f in 0..6 {
            let (axis, up) = face_axes(f);
            assert_eq!(face_of(axis), f);
            assert_eq!(face_st(f, axis), (0.5, 0.5));
            // Up is the top of the image, right its right edge.
            let (_, t) = face_st(f, axis + up * 0.9);
            assert!(t < 0.1, "face {f}: {t}");
            let (s, _) = face_st(f, axis + axis.cross(up) * 0.9);
            assert!(s > 0.9, "face {f}: {s}");
        }
        assert_eq!(face_of(Vec3::new(0.2, -0.9, 0.5)), 3);
    }
}
