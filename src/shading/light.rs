//! Light sources (Foley et al. §16.1): ambient, distant, point with the
//! attenuation of Eq. 16.8, and Warn's spotlight (§16.1.6).

use glam::Vec3;

#[derive(Clone, Debug, PartialEq)]
pub enum LightKind {
    /// Uniform light from everywhere; only the `ka` term sees it.
    Ambient,
    /// Parallel light travelling along `direction` (unit).
    Distant { direction: Vec3 },
    /// A point light with attenuation `min(1 / (c1 + c2·d + c3·d²), 1)`.
    Point { position: Vec3, c: [f32; 3] },
    /// Warn spotlight: a point light aimed along `direction`, falling off as
    /// `cos^exponent` of the angle off axis, cut off outside `cos_cone`.
    Spot {
        position: Vec3,
        direction: Vec3,
        exponent: f32,
        cos_cone: f32,
        c: [f32; 3],
    },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    pub color: Vec3,
    pub intensity: f32,
}

impl Light {
    pub fn ambient(color: Vec3, intensity: f32) -> Light {
        Light {
            kind: LightKind::Ambient,
            color,
            intensity,
        }
    }

    pub fn distant(direction: Vec3, color: Vec3, intensity: f32) -> Light {
        Light {
            kind: LightKind::Distant {
                direction: direction.normalize(),
            },
            color,
            intensity,
        }
    }

    /// colour × intensity.
    #[inline]
    pub fn radiance(&self) -> Vec3 {
        self.color * self.intensity
    }

    /// Direction *towards* the light from `p` (unit) and the light's colour arriving
    /// at `p`. Ambient lights return zero colour (they are summed separately).
    #[inline]
    pub fn illuminate(&self, p: Vec3) -> (Vec3, Vec3) {
        match &self.kind {
            LightKind::Ambient => (Vec3::Z, Vec3::ZERO),
            LightKind::Distant { direction } => (-*direction, self.radiance()),
            LightKind::Point { position, c } => {
                let d = *position - p;
                let dist = d.length();
                (
                    d / dist.max(f32::MIN_POSITIVE),
                    self.radiance() * attenuation(c, dist),
                )
            }
            LightKind::Spot {
                position,
                direction,
                exponent,
                cos_cone,
                c,
            } => {
                let d = *position - p;
                let dist = d.length();
                let l = d / dist.max(f32::MIN_POSITIVE);
                let cos = (-l).dot(*direction);
                if cos < *cos_cone {
                    return (l, Vec3::ZERO);
                }
                (
                    l,
                    self.radiance() * attenuation(c, dist) * cos.max(0.0).powf(*exponent),
                )
            }
        }
    }
}

/// Foley Eq. 16.8: `f_att = min(1 / (c1 + c2·d + c3·d²), 1)`.
#[inline]
fn attenuation(c: &[f32; 3], d: f32) -> f32 {
    let denom = c[0] + c[1] * d + c[2] * d * d;
    if denom <= 1.0 {
        1.0
    } else {
        1.0 / denom
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_light_attenuates_per_eq_16_8() {
        let l = Light {
            kind: LightKind::Point {
                position: Vec3::new(0.0, 0.0, 4.0),
                c: [0.0, 0.0, 1.0],
            },
            color: Vec3::ONE,
            intensity: 8.0,
        };
        let (dir, c) = l.illuminate(Vec3::ZERO);
        assert!((dir - Vec3::Z).length() < 1e-6);
        assert!((c.x - 0.5).abs() < 1e-6); // 8 / 16
    }

    #[test]
    fn spot_cuts_off_outside_cone() {
        let l = Light {
            kind: LightKind::Spot {
                position: Vec3::new(0.0, 0.0, 1.0),
                direction: Vec3::new(0.0, 0.0, -1.0),
                exponent: 2.0,
                cos_cone: 30f32.to_radians().cos(),
                c: [1.0, 0.0, 0.0],
            },
            color: Vec3::ONE,
            intensity: 1.0,
        };
        assert!((l.illuminate(Vec3::ZERO).1.x - 1.0).abs() < 1e-6);
        assert_eq!(l.illuminate(Vec3::new(1.0, 0.0, 0.0)).1, Vec3::ZERO); // 45° off axis
        let c = l.illuminate(Vec3::new(0.2, 0.0, 0.0)).1.x;
        let cos = 1.0 / (1.0f32 + 0.04).sqrt();
        assert!((c - cos * cos).abs() < 1e-5);
    }
}
