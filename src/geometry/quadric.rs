//! RenderMan's quadric surfaces (RenderMan Interface 3.2, §5.4 "Quadrics"): sphere,
//! cylinder, cone, disk, paraboloid, hyperboloid and torus, each a surface of
//! revolution about the z axis swept through `thetamax` and parametrised over the
//! unit square: u runs around the axis (θ = u·thetamax), v along the profile.
//!
//! They are not polynomial surfaces, so they are kept exact: the hiders evaluate
//! points, derivatives and normals at their own (u, v) ([`Quadric::eval`],
//! [`Quadric::derivs`]), and bound pieces of the domain by the convex hull of at
//! most nine points ([`Quadric::hull`]): the profile over [v0, v1] lies in the hull
//! of two or three points in its plane (a segment, the triangle of a circular arc's
//! end tangents, a parabola's quadratic Bézier polygon), the circle of rotation over
//! [θ0, θ1] ≤ 90° in the triangle of its end tangents, and a rotated profile point is
//! bilinear in the two, so the surface piece lies in the hull of the products.
//!
//! The normal is dP/du × dP/dv (RI 3.2: outward for a positive thetamax); at a pole
//! (the sphere's top, the cone's apex, the disk's centre) where dP/du vanishes it is
//! the limit along the profile.

use glam::{DVec3, Vec3};

/// Which surface, with its own parameters (object space, angles in radians).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QuadricKind {
    /// `Sphere radius zmin zmax thetamax`: φ from asin(zmin/r) to asin(zmax/r).
    Sphere {
        radius: f64,
        phimin: f64,
        phimax: f64,
    },
    /// `Cylinder radius zmin zmax thetamax`.
    Cylinder { radius: f64, zmin: f64, zmax: f64 },
    /// `Cone height radius thetamax`: from radius at z = 0 to the apex at `height`.
    Cone { height: f64, radius: f64 },
    /// `Disk height radius thetamax`: from radius (v = 0) to the centre (v = 1).
    Disk { height: f64, radius: f64 },
    /// `Paraboloid rmax zmin zmax thetamax`: r = rmax·√(z/zmax).
    Paraboloid { rmax: f64, zmin: f64, zmax: f64 },
    /// `Hyperboloid point1 point2 thetamax`: the segment p1–p2 swept about z.
    Hyperboloid { p1: DVec3, p2: DVec3 },
    /// `Torus majorradius minorradius phimin phimax thetamax`.
    Torus {
        major: f64,
        minor: f64,
        phimin: f64,
        phimax: f64,
    },
}

/// A quadric: its kind and sweep angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quadric {
    pub kind: QuadricKind,
    /// Sweep about z, radians (RI's thetamax, in (−2π, 0) ∪ (0, 2π]).
    pub thetamax: f64,
}

/// Largest sweep of one piece for [`Quadric::hull`] (its triangle needs < 180°).
pub const MAX_HULL_ANGLE: f64 = std::f64::consts::FRAC_PI_2;

impl Quadric {
    /// Checks the parameters: finite, positive sizes, a sweep in (0°, 360°] either
    /// way, and a non-empty profile. Returns a message naming the problem.
    pub fn validate(&self) -> Result<(), String> {
        let t = self.thetamax;
        if !(t.is_finite() && t != 0.0 && t.abs() <= std::f64::consts::TAU * (1.0 + 1e-12)) {
            return Err(format!(
                "thetamax must be in [-360, 0) or (0, 360] degrees, got {}",
                t.to_degrees()
            ));
        }
        let pos = |x: f64, what: &str| {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(format!("{what} must be > 0, got {x}"))
            }
        };
        let fin = |x: f64, what: &str| {
            if x.is_finite() {
                Ok(())
            } else {
                Err(format!("{what} must be finite"))
            }
        };
        match self.kind {
            QuadricKind::Sphere {
                radius,
                phimin,
                phimax,
            } => {
                pos(radius, "radius")?;
                if phimin.partial_cmp(&phimax) != Some(std::cmp::Ordering::Less) {
                    return Err("zmin must be less than zmax within the sphere".into());
                }
            }
            QuadricKind::Cylinder { radius, zmin, zmax } => {
                pos(radius, "radius")?;
                fin(zmin, "zmin")?;
                fin(zmax, "zmax")?;
                if zmin == zmax {
                    return Err("zmin and zmax must differ".into());
                }
            }
            QuadricKind::Cone { height, radius } => {
                pos(radius, "radius")?;
                fin(height, "height")?;
                if height == 0.0 {
                    return Err("height must not be 0".into());
                }
            }
            QuadricKind::Disk { height, radius } => {
                pos(radius, "radius")?;
                fin(height, "height")?;
            }
            QuadricKind::Paraboloid { rmax, zmin, zmax } => {
                pos(rmax, "rmax")?;
                fin(zmin, "zmin")?;
                fin(zmax, "zmax")?;
                if zmax == 0.0 {
                    return Err("zmax must not be 0".into());
                }
                if zmin / zmax < 0.0 || zmin / zmax > 1.0 {
                    return Err(format!(
                        "zmin must lie between 0 and zmax, got zmin {zmin}, zmax {zmax}"
                    ));
                }
                if zmin == zmax {
                    return Err("zmin and zmax must differ".into());
                }
            }
            QuadricKind::Hyperboloid { p1, p2 } => {
                if !(p1.is_finite() && p2.is_finite()) {
                    return Err("point1 and point2 must be finite".into());
                }
                if p1 == p2 {
                    return Err("point1 and point2 must differ".into());
                }
            }
            QuadricKind::Torus {
                major,
                minor,
                phimin,
                phimax,
            } => {
                fin(major, "majorradius")?;
                pos(minor, "minorradius")?;
                if !(phimin.is_finite() && phimax.is_finite() && phimin != phimax) {
                    return Err("phimin and phimax must be finite and differ".into());
                }
            }
        }
        Ok(())
    }

    /// θ at u. A full sweep maps u = 1 exactly onto u = 0, so the seam's two edges
    /// are the same points bit for bit (no crack along it).
    #[inline]
    fn theta(&self, u: f64) -> f64 {
        if u >= 1.0 && self.full_sweep() {
            0.0
        } else {
            u * self.thetamax
        }
    }

    /// Does the sweep close the surface (|thetamax| = 360°, to rounding)?
    #[inline]
    pub fn full_sweep(&self) -> bool {
        self.thetamax.abs() >= std::f64::consts::TAU * (1.0 - 1e-12)
    }

    /// The profile at v (the surface at θ = 0) and its derivative along v.
    fn profile(&self, v: f64) -> (DVec3, DVec3) {
        match self.kind {
            QuadricKind::Sphere {
                radius,
                phimin,
                phimax,
            } => {
                let dphi = phimax - phimin;
                let phi = phimin + v * dphi;
                let (s, c) = phi.sin_cos();
                (
                    DVec3::new(radius * c, 0.0, radius * s),
                    DVec3::new(-radius * s, 0.0, radius * c) * dphi,
                )
            }
            QuadricKind::Cylinder { radius, zmin, zmax } => (
                DVec3::new(radius, 0.0, zmin + v * (zmax - zmin)),
                DVec3::new(0.0, 0.0, zmax - zmin),
            ),
            QuadricKind::Cone { height, radius } => (
                DVec3::new(radius * (1.0 - v), 0.0, v * height),
                DVec3::new(-radius, 0.0, height),
            ),
            QuadricKind::Disk { height, radius } => (
                DVec3::new(radius * (1.0 - v), 0.0, height),
                DVec3::new(-radius, 0.0, 0.0),
            ),
            QuadricKind::Paraboloid { rmax, zmin, zmax } => {
                let z = zmin + v * (zmax - zmin);
                let q = (z / zmax).max(0.0);
                let r = rmax * q.sqrt();
                // dr/dv = rmax / (2 √(z/zmax)) · (zmax − zmin)/zmax: infinite at the
                // tip, where the normal is the axis anyway.
                let dr = if r > 0.0 {
                    rmax * rmax / (2.0 * r) * (zmax - zmin) / zmax
                } else {
                    0.0
                };
                (DVec3::new(r, 0.0, z), DVec3::new(dr, 0.0, zmax - zmin))
            }
            QuadricKind::Hyperboloid { p1, p2 } => (p1 + (p2 - p1) * v, p2 - p1),
            QuadricKind::Torus {
                major,
                minor,
                phimin,
                phimax,
            } => {
                let dphi = phimax - phimin;
                let phi = phimin + v * dphi;
                let (s, c) = phi.sin_cos();
                (
                    DVec3::new(major + minor * c, 0.0, minor * s),
                    DVec3::new(-minor * s, 0.0, minor * c) * dphi,
                )
            }
        }
    }

    /// The point at (u, v), object space.
    #[inline]
    pub fn eval(&self, u: f64, v: f64) -> DVec3 {
        let (c, _) = self.profile(v);
        rotate(c, self.theta(u))
    }

    /// The point and its derivatives along u and v.
    pub fn derivs(&self, u: f64, v: f64) -> (DVec3, DVec3, DVec3) {
        let (c, dc) = self.profile(v);
        let th = self.theta(u);
        let p = rotate(c, th);
        let (s, co) = th.sin_cos();
        // d/dθ of the rotation of c, times dθ/du.
        let dpdu = DVec3::new(-c.x * s - c.y * co, c.x * co - c.y * s, 0.0) * self.thetamax;
        (p, dpdu, rotate(dc, th))
    }

    /// Unit normal dP/du × dP/dv at (u, v); at a pole (dP/du = 0) the limit, from a
    /// point slightly inside the domain.
    pub fn normal(&self, u: f64, v: f64) -> DVec3 {
        let (_, du, dv) = self.derivs(u, v);
        let n = du.cross(dv);
        let scale = du.length() * dv.length();
        if n.length_squared() > (1e-12 * scale).powi(2) && scale > 0.0 {
            return n.normalize();
        }
        // Step towards the domain's interior along v and u.
        let vv = if v > 0.5 { v - 1e-6 } else { v + 1e-6 };
        let uu = if u > 0.5 { u - 1e-6 } else { u + 1e-6 };
        let (_, du, dv) = self.derivs(uu, vv);
        du.cross(dv).normalize_or_zero()
    }

    /// Points whose convex hull contains the surface over [u0, u1] × [v0, v1]
    /// (object space), and how many of the nine are used. The sweep
    /// |u1 − u0|·|thetamax| and, for the sphere and torus, the profile angle must be
    /// at most [`MAX_HULL_ANGLE`].
    pub fn hull(&self, u0: f64, u1: f64, v0: f64, v1: f64) -> ([DVec3; 9], usize) {
        let (t0, t1) = (self.theta(u0), u1 * self.thetamax);
        let arc = arc_hull(t0, t1);
        let mut prof = [DVec3::ZERO; 3];
        let np = self.profile_hull(v0, v1, &mut prof);
        let mut out = [DVec3::ZERO; 9];
        let mut n = 0;
        for a in &arc {
            for c in &prof[..np] {
                out[n] = DVec3::new(c.x * a.0 - c.y * a.1, c.x * a.1 + c.y * a.0, c.z);
                n += 1;
            }
        }
        (out, n)
    }

    /// Points whose hull (in 3D) contains the profile over [v0, v1].
    fn profile_hull(&self, v0: f64, v1: f64, out: &mut [DVec3; 3]) -> usize {
        let (a, _) = self.profile(v0);
        let (b, _) = self.profile(v1);
        out[0] = a;
        out[1] = b;
        match self.kind {
            QuadricKind::Sphere {
                radius,
                phimin,
                phimax,
            } => {
                let (p0, p1) = (
                    phimin + v0 * (phimax - phimin),
                    phimin + v1 * (phimax - phimin),
                );
                out[2] = circle_apex(DVec3::ZERO, radius, p0, p1);
                3
            }
            QuadricKind::Torus {
                major,
                minor,
                phimin,
                phimax,
            } => {
                let (p0, p1) = (
                    phimin + v0 * (phimax - phimin),
                    phimin + v1 * (phimax - phimin),
                );
                out[2] = circle_apex(DVec3::new(major, 0.0, 0.0), minor, p0, p1);
                3
            }
            QuadricKind::Paraboloid { rmax, zmax, .. } => {
                // z = k r²: the tangents at r0 and r1 meet at ((r0 + r1)/2, k r0 r1),
                // the middle control point of the arc as a quadratic Bézier.
                let k = zmax / (rmax * rmax);
                out[2] = DVec3::new(0.5 * (a.x + b.x), 0.0, k * a.x * b.x);
                3
            }
            _ => 2,
        }
    }

    /// Does the profile collapse onto the axis at v = 0 or v = 1 (a pole: every u
    /// gives the same point)?
    pub fn pole(&self, v: f64) -> bool {
        let (c, _) = self.profile(v);
        c.x == 0.0 && c.y == 0.0
    }
}

/// Rotates `c` by θ about z.
#[inline]
fn rotate(c: DVec3, th: f64) -> DVec3 {
    let (s, co) = th.sin_cos();
    DVec3::new(c.x * co - c.y * s, c.x * s + c.y * co, c.z)
}

/// The unit circle's arc from angle t0 to t1 (|t1 − t0| < 180°) lies in the
/// triangle of its ends and the meeting point of their tangents, as (cos, sin) pairs.
fn arc_hull(t0: f64, t1: f64) -> [(f64, f64); 3] {
    let (s0, c0) = t0.sin_cos();
    let (s1, c1) = t1.sin_cos();
    let tm = 0.5 * (t0 + t1);
    let k = 1.0 / (0.5 * (t1 - t0)).cos();
    let (sm, cm) = tm.sin_cos();
    [(c0, s0), (c1, s1), (cm * k, sm * k)]
}

/// The apex of the tangent triangle of the circle of `radius` about `centre` (in the
/// x–z plane) between profile angles p0 and p1.
fn circle_apex(centre: DVec3, radius: f64, p0: f64, p1: f64) -> DVec3 {
    let pm = 0.5 * (p0 + p1);
    let k = radius / (0.5 * (p1 - p0)).cos();
    let (s, c) = pm.sin_cos();
    centre + DVec3::new(k * c, 0.0, k * s)
}

/// The f32 point of a quadric (what meshes and grids store).
#[inline]
pub fn to_f32(p: DVec3) -> Vec3 {
    p.as_vec3()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    fn all() -> Vec<Quadric> {
        let q = |kind, thetamax| Quadric { kind, thetamax };
        vec![
            q(
                QuadricKind::Sphere {
                    radius: 1.5,
                    phimin: -FRAC_PI_2,
                    phimax: 0.4,
                },
                TAU,
            ),
            q(
                QuadricKind::Cylinder {
                    radius: 0.6,
                    zmin: -0.2,
                    zmax: 1.6,
                },
                300f64.to_radians(),
            ),
            q(
                QuadricKind::Cone {
                    height: 1.8,
                    radius: 0.8,
                },
                TAU,
            ),
            q(
                QuadricKind::Disk {
                    height: 0.3,
                    radius: 0.7,
                },
                -200f64.to_radians(),
            ),
            q(
                QuadricKind::Paraboloid {
                    rmax: 0.8,
                    zmin: 0.1,
                    zmax: 1.2,
                },
                TAU,
            ),
            q(
                QuadricKind::Hyperboloid {
                    p1: DVec3::new(0.8, 0.0, 0.0),
                    p2: DVec3::new(0.3, 0.6, 2.2),
                },
                TAU,
            ),
            q(
                QuadricKind::Torus {
                    major: 0.7,
                    minor: 0.25,
                    phimin: 0.0,
                    phimax: TAU,
                },
                TAU,
            ),
        ]
    }

    #[test]
    fn points_match_the_specification() {
        let s = Quadric {
            kind: QuadricKind::Sphere {
                radius: 2.0,
                phimin: -FRAC_PI_2,
                phimax: FRAC_PI_2,
            },
            thetamax: TAU,
        };
        assert!((s.eval(0.0, 0.5) - DVec3::new(2.0, 0.0, 0.0)).length() < 1e-12);
        assert!((s.eval(0.25, 0.5) - DVec3::new(0.0, 2.0, 0.0)).length() < 1e-12);
        assert!((s.eval(0.3, 1.0) - DVec3::new(0.0, 0.0, 2.0)).length() < 1e-12);
        // Outward normals for a positive sweep, the axis at the poles.
        assert!((s.normal(0.1, 0.5) - s.eval(0.1, 0.5) / 2.0).length() < 1e-9);
        assert!((s.normal(0.7, 1.0) - DVec3::Z).length() < 1e-5);
        assert!((s.normal(0.7, 0.0) + DVec3::Z).length() < 1e-5);
        // The seam closes exactly.
        assert_eq!(s.eval(1.0, 0.3), s.eval(0.0, 0.3));
        let c = Quadric {
            kind: QuadricKind::Cone {
                height: 2.0,
                radius: 1.0,
            },
            thetamax: PI,
        };
        assert!((c.eval(1.0, 0.5) - DVec3::new(-0.5, 0.0, 1.0)).length() < 1e-12);
        assert!(c.pole(1.0) && !c.pole(0.0));
        let d = Quadric {
            kind: QuadricKind::Disk {
                height: 1.0,
                radius: 1.0,
            },
            thetamax: TAU,
        };
        assert!((d.normal(0.2, 0.4) - DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn derivatives_match_differences() {
        for q in all() {
            for (u, v) in [(0.1, 0.2), (0.5, 0.5), (0.93, 0.77)] {
                let (p, du, dv) = q.derivs(u, v);
                let h = 1e-6;
                let fu = (q.eval(u + h, v) - q.eval(u - h, v)) / (2.0 * h);
                let fv = (q.eval(u, v + h) - q.eval(u, v - h)) / (2.0 * h);
                assert!((p - q.eval(u, v)).length() < 1e-12);
                assert!((du - fu).length() < 1e-5 * (1.0 + du.length()), "{q:?} du");
                assert!((dv - fv).length() < 1e-5 * (1.0 + dv.length()), "{q:?} dv");
            }
        }
    }

    /// Every surface point of a piece is inside the hull of its points: tested as
    /// "not separated by any of the hull's face planes" through a brute-force check
    /// against random directions (a point outside a convex hull is separated from it
    /// along some direction).
    #[test]
    fn hulls_contain_their_pieces() {
        let dirs: Vec<DVec3> = (0..400)
            .map(|i| {
                let a = i as f64 * 2.399_963;
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / 400.0;
                let r = (1.0 - z * z).sqrt();
                DVec3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect();
        for q in all() {
            let n = 8;
            for i in 0..n {
                for j in 0..n {
                    let (u0, u1) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
                    let (v0, v1) = (j as f64 / n as f64, (j + 1) as f64 / n as f64);
                    let (h, k) = q.hull(u0, u1, v0, v1);
                    for a in 0..=6 {
                        for b in 0..=6 {
                            let p = q.eval(
                                u0 + (u1 - u0) * a as f64 / 6.0,
                                v0 + (v1 - v0) * b as f64 / 6.0,
                            );
                            for d in &dirs {
                                let max = h[..k].iter().map(|x| x.dot(*d)).fold(f64::MIN, f64::max);
                                assert!(p.dot(*d) <= max + 1e-9, "{q:?} piece {i},{j}");
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn bad_parameters_are_refused() {
        let q = |kind, thetamax| Quadric { kind, thetamax }.validate();
        assert!(q(
            QuadricKind::Sphere {
                radius: -1.0,
                phimin: 0.0,
                phimax: 1.0
            },
            TAU
        )
        .is_err());
        assert!(q(
            QuadricKind::Cylinder {
                radius: 1.0,
                zmin: 0.0,
                zmax: 1.0
            },
            0.0
        )
        .is_err());
        assert!(q(
            QuadricKind::Paraboloid {
                rmax: 1.0,
                zmin: -1.0,
                zmax: 1.0
            },
            TAU
        )
        .is_err());
        for good in all() {
            good.validate().unwrap();
        }
    }
}
