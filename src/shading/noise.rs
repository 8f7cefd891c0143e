//! Solid noise for procedural textures (Foley §16.3.4; Perlin, "An Image
//! Synthesizer", SIGGRAPH 1985): Perlin's improved gradient noise ("Improving
//! Noise", SIGGRAPH 2002) with its reference permutation, its analytic gradient,
//! and turbulence.
//!
//! `noise1` is RenderMan's `noise(point)`: values in [0, 1], 0.5 at the integer
//! lattice, smooth (C²) everywhere; `noise3` gives three decorrelated channels.

use glam::Vec3;

/// Ken Perlin's reference permutation (2002).
const PERM: [u8; 256] = [
    151, 160, 137, 91, 90, 15, 131, 13, 201, 95, 96, 53, 194, 233, 7, 225, 140, 36, 103, 30, 69,
    142, 8, 99, 37, 240, 21, 10, 23, 190, 6, 148, 247, 120, 234, 75, 0, 26, 197, 62, 94, 252, 219,
    203, 117, 35, 11, 32, 57, 177, 33, 88, 237, 149, 56, 87, 174, 20, 125, 136, 171, 168, 68, 175,
    74, 165, 71, 134, 139, 48, 27, 166, 77, 146, 158, 231, 83, 111, 229, 122, 60, 211, 133, 230,
    220, 105, 92, 41, 55, 46, 245, 40, 244, 102, 143, 54, 65, 25, 63, 161, 1, 216, 80, 73, 209, 76,
    132, 187, 208, 89, 18, 169, 200, 196, 135, 130, 116, 188, 159, 86, 164, 100, 109, 198, 173,
    186, 3, 64, 52, 217, 226, 250, 124, 123, 5, 202, 38, 147, 118, 126, 255, 82, 85, 212, 207, 206,
    59, 227, 47, 16, 58, 17, 182, 189, 28, 42, 223, 183, 170, 213, 119, 248, 152, 2, 44, 154, 163,
    70, 221, 153, 101, 155, 167, 43, 172, 9, 129, 22, 39, 253, 19, 98, 108, 110, 79, 113, 224, 232,
    178, 185, 112, 104, 218, 246, 97, 228, 251, 34, 242, 193, 238, 210, 144, 12, 191, 179, 162,
    241, 81, 51, 145, 235, 249, 14, 239, 107, 49, 192, 214, 31, 181, 199, 106, 157, 184, 84, 204,
    176, 115, 121, 50, 45, 127, 4, 150, 254, 138, 236, 205, 93, 222, 114, 67, 29, 24, 72, 243, 141,
    128, 195, 78, 66, 215, 61, 156, 180,
];

#[inline(always)]
fn perm(i: i32) -> i32 {
    i32::from(PERM[(i & 255) as usize])
}

/// The 12 edge gradients of the cube (plus 4 repeats), by hash (Perlin 2002).
#[inline(always)]
fn grad(hash: i32) -> Vec3 {
    match hash & 15 {
        0 => Vec3::new(1.0, 1.0, 0.0),
        1 => Vec3::new(-1.0, 1.0, 0.0),
        2 => Vec3::new(1.0, -1.0, 0.0),
        3 => Vec3::new(-1.0, -1.0, 0.0),
        4 => Vec3::new(1.0, 0.0, 1.0),
        5 => Vec3::new(-1.0, 0.0, 1.0),
        6 => Vec3::new(1.0, 0.0, -1.0),
        7 => Vec3::new(-1.0, 0.0, -1.0),
        8 => Vec3::new(0.0, 1.0, 1.0),
        9 => Vec3::new(0.0, -1.0, 1.0),
        10 => Vec3::new(0.0, 1.0, -1.0),
        11 => Vec3::new(0.0, -1.0, -1.0),
        12 => Vec3::new(1.0, 1.0, 0.0),
        13 => Vec3::new(0.0, -1.0, 1.0),
        14 => Vec3::new(-1.0, 1.0, 0.0),
        _ => Vec3::new(0.0, -1.0, -1.0),
    }
}

#[inline(always)]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

#[inline(always)]
fn dfade(t: f32) -> f32 {
    30.0 * t * t * (t * (t - 2.0) + 1.0)
}

/// Signed improved noise in about [−1, 1] and its gradient.
fn snoise_grad(p: Vec3) -> (f32, Vec3) {
    // Large coordinates: keep the lattice arithmetic in range (the pattern repeats
    // every 256 units anyway).
    let p = Vec3::new(wrap(p.x), wrap(p.y), wrap(p.z));
    let (fx, fy, fz) = (p.x.floor(), p.y.floor(), p.z.floor());
    let (xi, yi, zi) = (fx as i32, fy as i32, fz as i32);
    let (x, y, z) = (p.x - fx, p.y - fy, p.z - fz);
    let (u, v, w) = (fade(x), fade(y), fade(z));
    let (du, dv, dw) = (dfade(x), dfade(y), dfade(z));
    let a = perm(xi) + yi;
    let (aa, ab) = (perm(a) + zi, perm(a + 1) + zi);
    let b = perm(xi + 1) + yi;
    let (ba, bb) = (perm(b) + zi, perm(b + 1) + zi);
    let corner = |h: i32, o: Vec3| {
        let g = grad(perm(h));
        (g.dot(Vec3::new(x, y, z) - o), g)
    };
    let (n000, g000) = corner(aa, Vec3::new(0.0, 0.0, 0.0));
    let (n100, g100) = corner(ba, Vec3::new(1.0, 0.0, 0.0));
    let (n010, g010) = corner(ab, Vec3::new(0.0, 1.0, 0.0));
    let (n110, g110) = corner(bb, Vec3::new(1.0, 1.0, 0.0));
    let (n001, g001) = corner(aa + 1, Vec3::new(0.0, 0.0, 1.0));
    let (n101, g101) = corner(ba + 1, Vec3::new(1.0, 0.0, 1.0));
    let (n011, g011) = corner(ab + 1, Vec3::new(0.0, 1.0, 1.0));
    let (n111, g111) = corner(bb + 1, Vec3::new(1.0, 1.0, 1.0));
    // Trilinear blend of the corner values with the faded weights, and its
    // derivative (product rule over the weights and the corner gradients).
    let lerp = |t: f32, a: f32, b: f32| a + t * (b - a);
    let x00 = lerp(u, n000, n100);
    let x10 = lerp(u, n010, n110);
    let x01 = lerp(u, n001, n101);
    let x11 = lerp(u, n011, n111);
    let y0 = lerp(v, x00, x10);
    let y1 = lerp(v, x01, x11);
    let value = lerp(w, y0, y1);
    let gl = |t: f32, a: Vec3, b: Vec3| a + (b - a) * t;
    let gx00 = gl(u, g000, g100);
    let gx10 = gl(u, g010, g110);
    let gx01 = gl(u, g001, g101);
    let gx11 = gl(u, g011, g111);
    let gy0 = gl(v, gx00, gx10);
    let gy1 = gl(v, gx01, gx11);
    let mut g = gl(w, gy0, gy1);
    g.x += du
        * lerp(
            w,
            lerp(v, n100 - n000, n110 - n010),
            lerp(v, n101 - n001, n111 - n011),
        );
    g.y += dv * lerp(w, x10 - x00, x11 - x01);
    g.z += dw * (y1 - y0);
    (value, g)
}

fn wrap(x: f32) -> f32 {
    if x.abs() < 1.0e6 {
        x
    } else if x.is_finite() {
        x.rem_euclid(256.0)
    } else {
        0.0
    }
}

/// Signed noise in [−1, 1].
pub fn snoise(p: Vec3) -> f32 {
    snoise_grad(p).0.clamp(-1.0, 1.0)
}

/// RenderMan `float noise(point)`: in [0, 1].
pub fn noise1(p: Vec3) -> f32 {
    (0.5 + 0.5 * snoise(p)).clamp(0.0, 1.0)
}

/// The gradient of [`noise1`].
pub fn noise1_grad(p: Vec3) -> Vec3 {
    0.5 * snoise_grad(p).1
}

/// Offsets that decorrelate the channels of [`noise3`].
const OFFSETS: [Vec3; 3] = [
    Vec3::new(0.0, 0.0, 0.0),
    Vec3::new(31.416, -47.853, 12.793),
    Vec3::new(-23.371, 19.127, -53.011),
];

/// RenderMan `color noise(point)` / `vector noise(point)`: three channels in [0, 1].
pub fn noise3(p: Vec3) -> Vec3 {
    Vec3::new(
        noise1(p + OFFSETS[0]),
        noise1(p + OFFSETS[1]),
        noise1(p + OFFSETS[2]),
    )
}

/// Perlin's turbulence: Σ_{k < octaves} |snoise(2ᵏ p)| / 2ᵏ.
pub fn turbulence(p: Vec3, octaves: u32) -> f32 {
    let mut sum = 0.0;
    let mut f = 1.0;
    for _ in 0..octaves.max(1) {
        sum += snoise(p * f).abs() / f;
        f *= 2.0;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_half_on_the_lattice_and_in_range() {
        assert!((noise1(Vec3::new(3.0, -2.0, 7.0)) - 0.5).abs() < 1e-6);
        let mut lo: f32 = 1.0;
        let mut hi: f32 = 0.0;
        for k in 0..20_000 {
            let t = k as f32 * 0.0137;
            let p = Vec3::new(t.sin() * 9.3, t * 0.71, (t * 1.3).cos() * 5.1);
            let v = noise1(p);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        assert!(lo >= 0.0 && hi <= 1.0);
        assert!(lo < 0.2 && hi > 0.8, "{lo} {hi}");
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let h = 1e-3f32;
        for k in 0..200 {
            let t = k as f32 * 0.173;
            let p = Vec3::new(t.cos() * 3.7, t * 0.37, (t * 0.9).sin() * 2.9);
            let g = noise1_grad(p);
            for (axis, e) in [Vec3::X, Vec3::Y, Vec3::Z].into_iter().enumerate() {
                let fd = (noise1(p + e * h) - noise1(p - e * h)) / (2.0 * h);
                assert!(
                    (fd - g[axis]).abs() < 2e-3,
                    "{p} axis {axis}: {fd} vs {}",
                    g[axis]
                );
            }
        }
    }
}
