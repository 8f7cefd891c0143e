//! The pinhole camera: world space → camera space → raster space.
//!
//! Camera space is right-handed with the eye at the origin looking down −z and y up
//! (as in OpenGL and Foley et al. §6.5). We carry *depth* `d = −z_cam > 0` instead of
//! z so that nearer means smaller. Raster space has x to the right and y **down**, in
//! pixels, with pixel (i, j) covering [i, i+1)×[j, j+1).

use glam::{DMat4, DVec3, Mat4, Vec3};

/// Smallest vertical field of view, degrees. Below it the projection scale
/// (pixels per unit at unit depth, up to 2^19 / tan(fov/2)) outgrows what f32
/// camera-space positions can resolve: `fov_y = 1e-45` passed "> 0" and rendered
/// an empty image.
pub const MIN_FOV_Y: f32 = 1e-3;

/// How far beyond the image's edges, in pixels, triangles may reach before they are
/// clipped (a guard band). Edge functions are evaluated from a canonical vertex;
/// a vertex 10^17 px away (a control point at 1e16) left no precision for the
/// samples on screen and the triangle vanished. Within 2^24 px the f64 edge
/// functions keep ~2^-26 px precision on screen.
pub const GUARD_BAND: f64 = (1u64 << 24) as f64;

/// A validated perspective camera.
#[derive(Clone, Debug)]
pub struct Camera {
    pub eye: Vec3,
    pub look_at: Vec3,
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_y: f32,
    pub near: f32,
    pub far: f32,
}

/// The camera bound to an image size: everything needed to project points.
#[derive(Clone, Debug)]
pub struct Projection {
    /// World → camera (right-handed, looking down −z).
    pub world_to_camera: Mat4,
    pub near: f32,
    pub far: f32,
    /// Raster x = cx + sx · x_cam / d, raster y = cy − sy · y_cam / d.
    sx: f64,
    sy: f64,
    cx: f64,
    cy: f64,
    /// Camera → world, f64, inverted once here rather than per point.
    camera_to_world: DMat4,
    pub eye: Vec3,
}

impl Camera {
    /// Checks the geometric validity of the camera *in the f32 arithmetic it is
    /// used in*; returns a message naming the problem. (Values that differ in the
    /// file's f64 may coincide, overflow or underflow as f32.)
    pub fn validate(&self) -> Result<(), String> {
        if !(self.eye.is_finite() && self.look_at.is_finite() && self.up.is_finite()) {
            return Err("camera eye, look_at and up must be finite".into());
        }
        let dir = self.look_at - self.eye;
        if !dir.is_finite() {
            return Err(
                "camera eye and look_at are too far apart: their difference overflows f32".into(),
            );
        }
        // glam normalises through length², which overflows beyond ~1.8e19.
        if !dir.length_squared().is_finite() {
            return Err(
                "camera eye and look_at are too far apart: their squared distance overflows f32"
                    .into(),
            );
        }
        // length² underflows to 0 for a tiny difference: as good as coincident.
        if dir.length_squared() <= 0.0 || dir.normalize_or_zero() == Vec3::ZERO {
            return Err("camera eye and look_at coincide (as f32)".into());
        }
        if dir
            .normalize()
            .cross(self.up.normalize_or_zero())
            .length_squared()
            < 1e-12
        {
            return Err("camera up is parallel to the viewing direction (or zero)".into());
        }
        if !(self.fov_y >= MIN_FOV_Y && self.fov_y < 180.0) {
            return Err(format!(
                "fov_y must be in [{MIN_FOV_Y}, 180) degrees, got {}",
                self.fov_y
            ));
        }
        if self.near.is_nan() || self.near <= 0.0 {
            return Err(format!("near must be > 0, got {}", self.near));
        }
        if !self.near.is_normal() {
            return Err(format!(
                "near must be at least {:e} (a normal f32), got {:e}",
                f32::MIN_POSITIVE,
                self.near
            ));
        }
        if self.near >= self.far {
            return Err(format!(
                "near ({}) must be less than far ({})",
                self.near, self.far
            ));
        }
        // The view matrix carries dot(eye, axis) terms: a huge eye overflows there.
        let m = Mat4::look_at_rh(self.eye, self.look_at, self.up);
        if !m.is_finite() || !m.determinant().is_finite() || m.determinant() == 0.0 {
            return Err(
                "camera eye is too far from the origin: its view transform overflows f32".into(),
            );
        }
        Ok(())
    }

    /// Binds the camera to a `width`×`height` raster. The pixel aspect is square, the
    /// vertical extent is `fov_y` and the horizontal one follows from the aspect ratio.
    pub fn projection(&self, width: u32, height: u32) -> Projection {
        let world_to_camera = Mat4::look_at_rh(self.eye, self.look_at, self.up);
        let t = (f64::from(self.fov_y).to_radians() * 0.5).tan();
        let h = f64::from(height);
        let w = f64::from(width);
        // y_cam/d = ±t maps to the top/bottom image edge; x uses the same scale.
        let s = h * 0.5 / t;
        Projection {
            world_to_camera,
            near: self.near,
            far: self.far,
            sx: s,
            sy: s,
            cx: w * 0.5,
            cy: h * 0.5,
            camera_to_world: world_to_camera.as_dmat4().inverse(),
            eye: self.eye,
        }
    }
}

impl Projection {
    /// World point → camera-space point (depth is `-z`).
    #[inline]
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        self.world_to_camera.transform_point3(p)
    }

    /// Camera-space point with depth `d = -p.z > 0` → raster (x, y), f64 so that the
    /// hiders' exact edge tests see the same numbers.
    #[inline]
    pub fn camera_to_raster(&self, p: Vec3) -> (f64, f64) {
        let q = DVec3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
        let d = -q.z;
        (self.cx + self.sx * q.x / d, self.cy - self.sy * q.y / d)
    }

    /// The same mapping for an f64 camera-space point (patch subdivision works in
    /// f64 so that chord-snapped vertices stay exactly consistent).
    #[inline]
    pub fn camera_to_raster_f64(&self, q: DVec3) -> (f64, f64) {
        let d = -q.z;
        (self.cx + self.sx * q.x / d, self.cy - self.sy * q.y / d)
    }

    /// Homogeneous raster coordinates `(x·d, y·d)` of a camera-space point: linear in
    /// the point, valid (as a plane test) even where d ≤ 0.
    #[inline]
    pub fn raster_homogeneous(&self, q: DVec3) -> (f64, f64) {
        let d = -q.z;
        (self.cx * d + self.sx * q.x, self.cy * d - self.sy * q.y)
    }

    /// Camera space → world space.
    pub fn camera_to_world(&self, q: DVec3) -> DVec3 {
        self.camera_to_world.transform_point3(q)
    }

    /// Inverse of the raster mapping at depth `d`: a raster point back to camera space.
    pub fn raster_to_camera(&self, x: f64, y: f64, d: f64) -> DVec3 {
        DVec3::new(
            (x - self.cx) / self.sx * d,
            -(y - self.cy) / self.sy * d,
            -d,
        )
    }

    /// The guard band's four clip planes, as (a, b, c) with a·x + b·y + c·d ≥ 0
    /// inside (camera space, d = −z): raster x and y within [`GUARD_BAND`] pixels
    /// beyond the image's edges (valid for d > 0, i.e. after near clipping). Linear
    /// in the point, so a clipper interpolates exactly as against the near plane.
    pub fn guard_band_planes(&self) -> [[f64; 3]; 4] {
        let (gx, gy) = (self.cx + GUARD_BAND, self.cy + GUARD_BAND);
        [
            [self.sx, 0.0, gx],
            [-self.sx, 0.0, gx],
            [0.0, self.sy, gy],
            [0.0, -self.sy, gy],
        ]
    }

    /// Is raster point `r` beyond the guard band?
    #[inline]
    pub fn beyond_guard_band(&self, r: (f64, f64)) -> bool {
        !((r.0 - self.cx).abs() <= self.cx + GUARD_BAND
            && (r.1 - self.cy).abs() <= self.cy + GUARD_BAND)
    }

    /// Pixels per unit of x_cam/d (the same vertically): converts a camera-space size
    /// at depth d to pixels as `size * scale / d`.
    pub fn pixel_scale(&self) -> f64 {
        self.sx
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera {
            eye: Vec3::new(0.0, 0.0, 5.0),
            look_at: Vec3::ZERO,
            up: Vec3::Y,
            fov_y: 90.0,
            near: 0.1,
            far: 100.0,
        }
    }

    #[test]
    fn centre_projects_to_image_centre_and_y_points_down() {
        let p = cam().projection(200, 100);
        let c = p.to_camera(Vec3::ZERO);
        assert!((c.z + 5.0).abs() < 1e-6);
        let (x, y) = p.camera_to_raster(c);
        assert!((x - 100.0).abs() < 1e-9 && (y - 50.0).abs() < 1e-9);
        // fov 90: a point at height 5 at distance 5 is on the top edge (y = 0).
        let (_, y) = p.camera_to_raster(p.to_camera(Vec3::new(0.0, 5.0, 0.0)));
        assert!(y.abs() < 1e-4, "{y}");
        let (x, _) = p.camera_to_raster(p.to_camera(Vec3::new(5.0, 0.0, 0.0)));
        assert!((x - 150.0).abs() < 1e-4, "{x}");
    }

    #[test]
    fn raster_to_camera_inverts_projection() {
        let p = cam().projection(64, 48);
        let q = p.to_camera(Vec3::new(0.3, -0.7, 1.2));
        let (x, y) = p.camera_to_raster(q);
        let back = p.raster_to_camera(x, y, f64::from(-q.z));
        assert!((back.as_vec3() - q).length() < 1e-5);
    }

    #[test]
    fn invalid_cameras_are_rejected() {
        let mut c = cam();
        c.near = 200.0;
        assert!(c.validate().is_err());
        let mut c = cam();
        c.up = Vec3::Z;
        assert!(c.validate().is_err());
        let mut c = cam();
        c.look_at = c.eye;
        assert!(c.validate().is_err());
    }
}
