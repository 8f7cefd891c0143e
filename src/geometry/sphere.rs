//! A closed bicubic approximation of the unit sphere (for tests and examples).

use glam::{DVec3, Vec3};

use super::bicubic::BezierPatch;

/// A "cube sphere": each face of a cube is k × k bicubic Bézier patches whose control
/// points are cube-lattice points pushed onto the unit sphere (so the control net is
/// on the sphere and the surface just inside it). Neighbouring patches — also across
/// the cube's edges — compute a shared control point from the same integer lattice
/// point, so they share it bit for bit and the surface is closed. Patches are
/// oriented outward.
pub fn cube_sphere(k: u32) -> Vec<BezierPatch> {
    let k = i64::from(k.max(1));
    let n = 3 * k;
    let c = |u: i64| 2 * u - n;
    let face = |f: usize, u: i64, v: i64| -> [i64; 3] {
        match f {
            0 => [n, c(u), c(v)],
            1 => [-n, c(v), c(u)],
            2 => [c(v), n, c(u)],
            3 => [c(u), -n, c(v)],
            4 => [c(u), c(v), n],
            _ => [c(v), c(u), -n],
        }
    };
    let point = |q: [i64; 3]| {
        DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)
            .normalize()
            .as_vec3()
    };
    let mut out = Vec::new();
    for f in 0..6 {
        for b in 0..k {
            for a in 0..k {
                let mut cp = [Vec3::ZERO; 16];
                for j in 0..4 {
                    for i in 0..4 {
                        cp[4 * j as usize + i as usize] = point(face(f, 3 * a + i, 3 * b + j));
                    }
                }
                out.push(BezierPatch { cp });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_outward_and_near_the_unit_sphere() {
        for k in 1..=3 {
            let ps = cube_sphere(k);
            assert_eq!(ps.len(), 6 * (k * k) as usize);
            for p in &ps {
                for (s, t) in [(0.5, 0.5), (0.1, 0.8), (0.0, 0.3)] {
                    let q = p.eval(s, t);
                    // Inside the sphere its control net is on (convex hull).
                    assert!((0.78..=1.0001).contains(&q.length()), "{q}");
                    assert!(p.normal(s, t).dot(q.normalize()) > 0.9, "outward at {q}");
                }
            }
            // Every side is held by exactly two patches (bitwise).
            let mut sides = std::collections::HashMap::new();
            for p in &ps {
                for mut e in [p.row(0), p.col(3), p.row(3), p.col(0)] {
                    if (e[3].x, e[3].y, e[3].z) < (e[0].x, e[0].y, e[0].z) {
                        e.reverse();
                    }
                    let key: Vec<u32> = e
                        .iter()
                        .flat_map(|v| v.to_array())
                        .map(f32::to_bits)
                        .collect();
                    *sides.entry(key).or_insert(0) += 1;
                }
            }
            assert!(sides.values().all(|&n| n == 2));
        }
    }
}
