//! The camera: world space → camera space → raster space.
//!
//! Camera space is right-handed with the eye at the origin looking down −z and y up
//! (as in OpenGL and Foley et al. §6.5). We carry *depth* `d = −z_cam > 0` instead of
//! z so that nearer means smaller. Raster space has x to the right and y **down**, in
//! pixels, with pixel (i, j) covering [i, i+1)×[j, j+1).
//!
//! Two projections (Foley et al. §6.1): perspective, where raster x is affine in
//! x/d, and orthographic (parallel), where it is affine in x. Either way a point's
//! raster position is `(cx·w + sx·x, cy·w − sy·y) / w` with the homogeneous
//! `w = d` (perspective) or `w = 1` (orthographic), so every hider that tests planes
//! in homogeneous raster coordinates, or interpolates attributes with 1/w
//! (perspective-correct; plain screen-linear when w = 1), handles both.
//!
//! A scene gives the camera either by eye, look-at point and vertical field of view
//! (the TOML format), or by an explicit world → camera transform and screen window
//! ([`CameraView`]: RenderMan's camera transformation, `ScreenWindow` and
//! `Projection`, mapped from its left-handed camera space, +z forward, by negating z).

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

/// A validated camera.
#[derive(Clone, Debug)]
pub struct Camera {
    pub eye: Vec3,
    pub look_at: Vec3,
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_y: f32,
    pub near: f32,
    pub far: f32,
    /// When given, the camera is this transform and screen window instead of eye,
    /// look-at, up and field of view.
    pub view: Option<CameraView>,
}

impl Default for Camera {
    /// At (0, 0, 5) looking at the origin, 45° vertically.
    fn default() -> Self {
        Camera {
            eye: Vec3::new(0.0, 0.0, 5.0),
            look_at: Vec3::ZERO,
            up: Vec3::Y,
            fov_y: 45.0,
            near: 0.1,
            far: 1.0e4,
            view: None,
        }
    }
}

/// An explicit camera (RenderMan's): where it is, and which part of its screen plane
/// the image shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraView {
    /// World → camera space (ours: right-handed, looking down −z). Any invertible
    /// affine transform; a mirroring one (RenderMan's left-handed world) is allowed.
    pub world_to_camera: Mat4,
    /// The image's extent on the screen plane, [left, right, bottom, top]: in units
    /// of x/d and y/d for a perspective camera (the tangents of the half-angles),
    /// of camera-space x and y for an orthographic one.
    pub window: [f64; 4],
    pub perspective: bool,
}

/// The camera bound to an image size: everything needed to project points.
///
/// Geometry is stored relative to the scene's origin (`Scene::origin`): the
/// f64 `stored_to_camera` maps it to camera space (f64 all the way to raster
/// coordinates, so a scene far from the world origin projects as precisely as one
/// at it). Shading works in world space, through the f32 `world_to_camera`.
#[derive(Clone, Debug)]
pub struct Projection {
    /// World → camera (right-handed, looking down −z), for shading.
    pub world_to_camera: Mat4,
    /// Stored (origin-relative) geometry → camera.
    pub stored_to_camera: DMat4,
    /// The scene origin the stored geometry is relative to.
    pub origin: DVec3,
    pub near: f32,
    pub far: f32,
    /// Raster x = cx + sx · x_cam / w, raster y = cy − sy · y_cam / w, with w = d
    /// (perspective) or 1 (orthographic).
    sx: f64,
    sy: f64,
    cx: f64,
    cy: f64,
    /// Camera → stored geometry, f64, inverted once here rather than per point.
    camera_to_stored: DMat4,
    /// The eye (perspective), or the camera's origin (orthographic).
    pub eye: Vec3,
    /// False for an orthographic camera.
    pub perspective: bool,
    /// Whether world → camera reverses orientation: then a surface whose world-space
    /// winding is counter-clockwise seen from its front appears clockwise on the
    /// screen, and back-face culling tests the other sign.
    pub mirrored: bool,
    /// World-space viewing direction (unit): an orthographic camera's incident
    /// direction I is this times the depth (RenderMan's parallel rays).
    pub forward: Vec3,
}

impl Camera {
    /// Checks the geometric validity of the camera *in the f32 arithmetic it is
    /// used in*; returns a message naming the problem. (Values that differ in the
    /// file's f64 may coincide, overflow or underflow as f32.)
    pub fn validate(&self) -> Result<(), String> {
        if let Some(v) = &self.view {
            return self.validate_view(v);
        }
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
        self.validate_near()?;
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

    /// near > 0 and a normal f32 (shared by both kinds of camera).
    fn validate_near(&self) -> Result<(), String> {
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
        Ok(())
    }

    fn validate_view(&self, v: &CameraView) -> Result<(), String> {
        let m = v.world_to_camera;
        let det = m.determinant();
        if !m.is_finite() || !det.is_finite() || det == 0.0 {
            return Err("the camera transform is singular or not finite".into());
        }
        if m.row(3) != glam::Vec4::W {
            return Err("the camera transform must be affine (no perspective row)".into());
        }
        let [l, r, b, t] = v.window;
        if !(l.is_finite() && r.is_finite() && b.is_finite() && t.is_finite() && l < r && b < t) {
            return Err(format!(
                "the screen window must have left < right and bottom < top, got {l} {r} {b} {t}"
            ));
        }
        // A window narrower than f32 resolves makes the raster scale overflow.
        if !(((r - l) as f32).is_normal() && ((t - b) as f32).is_normal()) {
            return Err(format!("the screen window is too small: {l} {r} {b} {t}"));
        }
        self.validate_near()?;
        if self.near.is_nan() || self.far.is_nan() || self.near >= self.far {
            return Err(format!(
                "near ({}) must be less than far ({})",
                self.near, self.far
            ));
        }
        Ok(())
    }

    /// Binds the camera to a `width`×`height` raster. Without a [`CameraView`] the
    /// pixel aspect is square, the vertical extent is `fov_y` and the horizontal one
    /// follows from the aspect ratio; with one, the screen window spans the raster.
    pub fn projection(&self, width: u32, height: u32) -> Projection {
        self.projection_about(DVec3::ZERO, width, height)
    }

    /// The eye in world space: the look-from point, or where a [`CameraView`]'s
    /// transform puts the camera's origin.
    pub fn eye_position(&self) -> DVec3 {
        match &self.view {
            Some(v) => v
                .world_to_camera
                .as_dmat4()
                .inverse()
                .transform_point3(DVec3::ZERO),
            None => self.eye.as_dvec3(),
        }
    }

    /// [`projection`](Self::projection) for geometry stored relative to `origin`.
    /// The view matrix is built in f64 from the eye and target relative to the
    /// origin (for the loader's far-away scenes the eye is the origin, and the
    /// matrix a pure rotation); an explicit [`CameraView`] is composed with the
    /// translation to the origin in f64.
    pub fn projection_about(&self, origin: DVec3, width: u32, height: u32) -> Projection {
        let (h, w) = (f64::from(height), f64::from(width));
        if let Some(v) = &self.view {
            let m = v.world_to_camera;
            let [l, r, b, t] = v.window;
            let stored_to_camera = m.as_dmat4() * DMat4::from_translation(origin);
            let camera_to_stored = stored_to_camera.inverse();
            let eye = (camera_to_stored.transform_point3(DVec3::ZERO) + origin).as_vec3();
            let forward = camera_to_stored
                .transform_vector3(DVec3::NEG_Z)
                .normalize_or_zero()
                .as_vec3();
            // raster x = (x/w − l)/(r − l)·W, raster y = (t − y/w)/(t − b)·H.
            let (sx, sy) = (w / (r - l), h / (t - b));
            return Projection {
                world_to_camera: m,
                near: self.near,
                far: self.far,
                sx,
                sy,
                cx: -l * sx,
                cy: t * sy,
                stored_to_camera,
                origin,
                camera_to_stored,
                eye,
                perspective: v.perspective,
                mirrored: m.determinant() < 0.0,
                forward,
            };
        }
        let (eye, at) = (self.eye.as_dvec3(), self.look_at.as_dvec3());
        let stored_to_camera = DMat4::look_at_rh(eye - origin, at - origin, self.up.as_dvec3());
        let world_to_camera = (stored_to_camera * DMat4::from_translation(-origin)).as_mat4();
        let t = (f64::from(self.fov_y).to_radians() * 0.5).tan();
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
            stored_to_camera,
            origin,
            camera_to_stored: stored_to_camera.inverse(),
            eye: self.eye,
            perspective: true,
            mirrored: false,
            forward: (self.look_at - self.eye).normalize_or_zero(),
        }
    }
}

impl Projection {
    /// Stored geometry point → camera-space point (depth is `-z`), through f64.
    #[inline]
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        self.stored_to_camera
            .transform_point3(p.as_dvec3())
            .as_vec3()
    }

    /// Camera-space point with depth `d = -p.z > 0` → raster (x, y), f64 so that the
    /// hiders' exact edge tests see the same numbers.
    #[inline]
    pub fn camera_to_raster(&self, p: Vec3) -> (f64, f64) {
        self.camera_to_raster_f64(DVec3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)))
    }

    /// The same mapping for an f64 camera-space point (patch subdivision works in
    /// f64 so that chord-snapped vertices stay exactly consistent).
    #[inline]
    pub fn camera_to_raster_f64(&self, q: DVec3) -> (f64, f64) {
        if self.perspective {
            let d = -q.z;
            (self.cx + self.sx * q.x / d, self.cy - self.sy * q.y / d)
        } else {
            (self.cx + self.sx * q.x, self.cy - self.sy * q.y)
        }
    }

    /// The homogeneous coordinate w of a camera-space point: its depth `d = −z`
    /// (perspective) or 1 (orthographic).
    #[inline]
    pub fn w(&self, q: DVec3) -> f64 {
        if self.perspective {
            -q.z
        } else {
            1.0
        }
    }

    /// The homogeneous coordinate of a point at depth `d` (see [`Projection::w`]).
    #[inline]
    pub fn w_of_depth(&self, d: f64) -> f64 {
        if self.perspective {
            d
        } else {
            1.0
        }
    }

    /// Homogeneous raster coordinates `(x·w, y·w)` of a camera-space point: linear in
    /// the point, valid (as a plane test) even where d ≤ 0.
    #[inline]
    pub fn raster_homogeneous(&self, q: DVec3) -> (f64, f64) {
        let w = self.w(q);
        (self.cx * w + self.sx * q.x, self.cy * w - self.sy * q.y)
    }

    /// The raster region [x0, x1] × [y0, y1] as four camera-space half-spaces
    /// `a·x + b·y + c·d + e ≥ 0` (d = −z), valid for points on either side of the eye
    /// plane: rows (a, b, c, e).
    pub fn region_planes(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> [[f64; 4]; 4] {
        // raster x = cx + sx·x/w ≥ x0  ⇔  sx·x + (cx − x0)·w ≥ 0 (w > 0), etc.
        let (c, e) = if self.perspective {
            (1.0, 0.0)
        } else {
            (0.0, 1.0)
        };
        let (sx, sy, cx, cy) = (self.sx, self.sy, self.cx, self.cy);
        [
            [sx, 0.0, (cx - x0) * c, (cx - x0) * e],
            [-sx, 0.0, (x1 - cx) * c, (x1 - cx) * e],
            [0.0, -sy, (cy - y0) * c, (cy - y0) * e],
            [0.0, sy, (y1 - cy) * c, (y1 - cy) * e],
        ]
    }

    /// Camera space → stored geometry (world space less the origin).
    pub fn camera_to_stored(&self, q: DVec3) -> DVec3 {
        self.camera_to_stored.transform_point3(q)
    }

    /// Camera space → world space (f64).
    pub fn camera_to_world(&self, q: DVec3) -> DVec3 {
        self.camera_to_stored(q) + self.origin
    }

    /// The matrix of [`camera_to_stored`](Self::camera_to_stored).
    pub fn camera_to_stored_matrix(&self) -> DMat4 {
        self.camera_to_stored
    }

    /// Inverse of the raster mapping at depth `d`: a raster point back to camera space.
    pub fn raster_to_camera(&self, x: f64, y: f64, d: f64) -> DVec3 {
        let w = self.w_of_depth(d);
        DVec3::new(
            (x - self.cx) / self.sx * w,
            -(y - self.cy) / self.sy * w,
            -d,
        )
    }

    /// The guard band's four clip planes, as (a, b, c, e) with a·x + b·y + c·d + e ≥ 0
    /// inside (camera space, d = −z; [`Projection::region_planes`]): raster x and y within [`GUARD_BAND`] pixels
    /// beyond the image's edges (valid for d > 0, i.e. after near clipping). Linear
    /// in the point, so a clipper interpolates exactly as against the near plane.
    pub fn guard_band_planes(&self) -> [[f64; 4]; 4] {
        let (gx, gy) = (self.cx + GUARD_BAND, self.cy + GUARD_BAND);
        self.region_planes(self.cx - gx, self.cy - gy, self.cx + gx, self.cy + gy)
    }

    /// Is raster point `r` beyond the guard band?
    #[inline]
    pub fn beyond_guard_band(&self, r: (f64, f64)) -> bool {
        !((r.0 - self.cx).abs() <= self.cx + GUARD_BAND
            && (r.1 - self.cy).abs() <= self.cy + GUARD_BAND)
    }

    /// Pixels per unit of x_cam/w, the larger of the two axes: converts a
    /// camera-space size at depth d to (at most) pixels as `size * scale / w`.
    pub fn pixel_scale(&self) -> f64 {
        self.sx.max(self.sy)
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
            view: None,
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
    fn explicit_views_project_through_their_screen_window() {
        // RenderMan's default perspective view of a 200×100 image, fov 90: the
        // screen window [-2, 2] × [-1, 1] (the shorter side spans the field of view).
        let m = Mat4::from_translation(Vec3::new(0.0, 0.0, -5.0));
        let mut c = cam();
        c.view = Some(CameraView {
            world_to_camera: m,
            window: [-2.0, 2.0, -1.0, 1.0],
            perspective: true,
        });
        c.validate().unwrap();
        let p = c.projection(200, 100);
        let r = p.camera_to_raster(p.to_camera(Vec3::new(5.0, 5.0, 0.0)));
        assert!((r.0 - 150.0).abs() < 1e-4 && r.1.abs() < 1e-4, "{r:?}");
        assert!(!p.mirrored && p.perspective);
        assert!((p.eye - Vec3::new(0.0, 0.0, 5.0)).length() < 1e-6);
        // Orthographic: a window of camera units, independent of depth.
        c.view = Some(CameraView {
            world_to_camera: Mat4::from_scale(Vec3::new(1.0, 1.0, -1.0)) * m,
            window: [-4.0, 4.0, -2.0, 2.0],
            perspective: false,
        });
        let p = c.projection(200, 100);
        assert!(p.mirrored && !p.perspective);
        for z in [-3.0, 7.0] {
            let q = p.to_camera(Vec3::new(2.0, -1.0, z));
            let r = p.camera_to_raster(q);
            assert!(
                (r.0 - 150.0).abs() < 1e-4 && (r.1 - 75.0).abs() < 1e-4,
                "{r:?}"
            );
            let back = p.raster_to_camera(r.0, r.1, f64::from(-q.z));
            assert!((back.as_vec3() - q).length() < 1e-5);
            let (hx, hy) = p.raster_homogeneous(q.as_dvec3());
            assert!((hx - r.0).abs() < 1e-9 && (hy - r.1).abs() < 1e-9);
        }
        // The region planes agree with the projection for both kinds.
        for persp in [true, false] {
            c.view.as_mut().unwrap().perspective = persp;
            let p = c.projection(200, 100);
            let planes = p.region_planes(10.0, 20.0, 60.0, 70.0);
            for (x, y, inside) in [(30.0, 40.0, true), (5.0, 40.0, false), (30.0, 80.0, false)] {
                let q = p.raster_to_camera(x, y, 3.0);
                let ok = planes
                    .iter()
                    .all(|pl| pl[0] * q.x + pl[1] * q.y + pl[2] * 3.0 + pl[3] >= 0.0);
                assert_eq!(ok, inside, "{persp} {x} {y}");
            }
        }
        c.view.as_mut().unwrap().window = [1.0, -1.0, -1.0, 1.0];
        assert!(c.validate().is_err());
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
