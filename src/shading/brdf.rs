//! Illumination models (Foley et al. ch. 16): the closed forms, and the batch
//! kernels the illumination nodes run over the lights that reach a chunk.
//!
//! Every kernel sums over the non-ambient lights that are on for the chunk, and —
//! like RenderMan's `illuminance(P, N, π/2)` — only over those on the front of the
//! surface (N·L > 0, with L the unit vector towards the light).
//!
//! * `diffuse`: Σ Cl · N·L (Lambert, Eq. 16.9, RenderMan's diffuse()).
//! * Blinn lobe: Σ Cl · (N·H)ⁿ, H = normalize(L + V) (Eq. 16.17; RenderMan's
//!   specular() with n = scale / roughness).
//! * Phong lobe: Σ Cl · (R·V)ⁿ, R = 2 (N·L) N − L (Eq. 16.14).
//! * Cook–Torrance (Eq. 16.39–16.47): Σ Cl · (N·L) · R_s with
//!   R_s = F·D·G / (4 (N·L)(N·V)). D is the Beckmann distribution in its normalised
//!   form D(β) = e^{−(tan β / m)²} / (π m² cos⁴ β), whose projected integral over the
//!   hemisphere is 1; Foley's Eq. 16.40 writes it with the constant 1/(4 m²) and puts
//!   a 1/π before the product (Eq. 16.39) — the two are the same function, since
//!   (1/π)·(1/(4 m²)) = (1/4)·(1/(π m²)). A weighted sum of distributions models
//!   several scales of roughness (Eq. 16.41); G is the masking/shadowing term of
//!   Eq. 16.44 and F the unpolarised Fresnel reflectance of Eq. 16.46 (dielectric,
//!   from the index of refraction) or, with an extinction coefficient κ > 0, of a
//!   conductor with complex index η − iκ (Eq. 16.47).

use glam::Vec3;

use super::eval::{ii_at, LitLight, CHUNK};

/// Runs `$body` with `$lf(i)` / `$cf(i)` giving a light's L and Cl at point i,
/// specialised on whether each is uniform or varying: four copies of the loop, each
/// with concrete closures the compiler inlines.
macro_rules! for_light {
    ($l:expr, $n:expr, |$lf:ident, $cf:ident| $body:block) => {{
        let l: &LitLight = $l;
        let n: usize = $n;
        let lv: [&[f32]; 3] = std::array::from_fn(|k| &l.l_v[k][..if l.l_varying { n } else { 0 }]);
        let cv: [&[f32]; 3] =
            std::array::from_fn(|k| &l.cl_v[k][..if l.cl_varying { n } else { 0 }]);
        let (lu, cu) = (l.l_u, l.cl_u);
        match (l.l_varying, l.cl_varying) {
            (false, false) => {
                let $lf = |_: usize| lu;
                let $cf = |_: usize| cu;
                $body
            }
            (false, true) => {
                let $lf = |_: usize| lu;
                let $cf = |i: usize| ii_at(cv, i);
                $body
            }
            (true, false) => {
                let $lf = |i: usize| ii_at(lv, i);
                let $cf = |_: usize| cu;
                $body
            }
            (true, true) => {
                let $lf = |i: usize| ii_at(lv, i);
                let $cf = |i: usize| ii_at(cv, i);
                $body
            }
        }
    }};
}

fn clear(d: &mut [&mut [f32]]) {
    for dl in d.iter_mut() {
        dl.fill(0.0);
    }
}

fn direct(lights: &[LitLight]) -> impl Iterator<Item = &LitLight> {
    lights.iter().filter(|l| !l.ambient && !l.off)
}

/// `d = Σ Cl · max(0, N·L)` over the direct lights.
pub(crate) fn diffuse(d: &mut [&mut [f32]], nn: [&[f32]; 3], lights: &[LitLight], n: usize) {
    clear(d);
    for l in direct(lights) {
        if !l.l_varying && !l.cl_varying {
            // The common case (distant lights): one vectorisable loop.
            let (lu, cu) = (l.l_u, l.cl_u);
            let (n0, n1, n2) = (&nn[0][..n], &nn[1][..n], &nn[2][..n]);
            let [d0, d1, d2] = d else { unreachable!() };
            for i in 0..n {
                let nl = (n0[i] * lu.x + n1[i] * lu.y + n2[i] * lu.z).max(0.0);
                d0[i] += cu.x * nl;
                d1[i] += cu.y * nl;
                d2[i] += cu.z * nl;
            }
            continue;
        }
        for_light!(l, n, |lf, cf| {
            for i in 0..n {
                let nl = ii_at(nn, i).dot(lf(i)).max(0.0);
                let c = cf(i) * nl;
                d[0][i] += c.x;
                d[1][i] += c.y;
                d[2][i] += c.z;
            }
        });
    }
}

/// Which highlight a [`lobe`] computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Lobe {
    /// (N·H)ⁿ with the half vector.
    Blinn,
    /// (R·V)ⁿ with the mirror direction of L.
    Phong,
}

/// `d = Σ Cl · cosⁿ` of the Blinn or Phong lobe, n = `exponent(i)`.
///
/// Three passes per light so that the arithmetic runs in plain loops the compiler
/// vectorises: the lobe's cosine and whether the light is in front (N·L > 0),
/// then the power (libm's `powf`, point by point, for the front only), then the
/// sum. Adding +0 where the light is behind leaves the sum's bits as skipping it
/// would: the sum starts at +0 and can never become −0.
pub(crate) fn lobe(
    d: &mut [&mut [f32]],
    nn: [&[f32]; 3],
    v: [&[f32]; 3],
    lights: &[LitLight],
    n: usize,
    kind: Lobe,
    exponent: impl Fn(usize) -> f32,
) {
    clear(d);
    let (n0, n1, n2) = (&nn[0][..n], &nn[1][..n], &nn[2][..n]);
    let (v0, v1, v2) = (&v[0][..n], &v[1][..n], &v[2][..n]);
    let mut ex = [0f32; CHUNK];
    let mut cos = [0f32; CHUNK];
    // 1 where the light is in front, else 0 (f32, for vectorised selects).
    let mut front = [0f32; CHUNK];
    let (ex, cos, front) = (&mut ex[..n], &mut cos[..n], &mut front[..n]);
    for (i, e) in ex.iter_mut().enumerate() {
        *e = exponent(i);
    }
    for l in direct(lights) {
        for_light!(l, n, |lf, _cf| {
            for i in 0..n {
                let (nv, ll) = (Vec3::new(n0[i], n1[i], n2[i]), lf(i));
                let vv = Vec3::new(v0[i], v1[i], v2[i]);
                let nl = nv.dot(ll);
                front[i] = if nl > 0.0 { 1.0 } else { 0.0 };
                cos[i] = match kind {
                    Lobe::Blinn => nv.dot((ll + vv).normalize_or_zero()),
                    Lobe::Phong => (nv * (2.0 * nl) - ll).dot(vv),
                }
                .max(0.0);
            }
        });
        for i in 0..n {
            if front[i] != 0.0 {
                cos[i] = cos[i].powf(ex[i]);
            }
        }
        for (k, dk) in d.iter_mut().enumerate() {
            if l.cl_varying {
                add_front(&mut dk[..n], &l.cl_v[k][..n], cos, front);
            } else {
                add_front(&mut dk[..n], l.cl_u[k], cos, front);
            }
        }
    }
}

/// A light colour component: one value for the chunk, or one per point.
trait Component: Copy {
    fn at(self, i: usize) -> f32;
    /// The component for points 0..n (lets the compiler drop bounds checks).
    fn fit(self, n: usize) -> Self;
}

impl Component for f32 {
    #[inline(always)]
    fn at(self, _: usize) -> f32 {
        self
    }
    #[inline(always)]
    fn fit(self, _: usize) -> f32 {
        self
    }
}

impl Component for &[f32] {
    #[inline(always)]
    fn at(self, i: usize) -> f32 {
        self[i]
    }
    #[inline(always)]
    fn fit(self, n: usize) -> Self {
        &self[..n]
    }
}

/// `d += c·w` where `front` is 1 (a plain loop over one lane, which vectorises).
#[inline]
fn add_front(d: &mut [f32], c: impl Component, w: &[f32], front: &[f32]) {
    let n = d.len();
    let (c, w, front) = (c.fit(n), &w[..n], &front[..n]);
    for i in 0..n {
        let s = c.at(i) * w[i];
        d[i] += if front[i] != 0.0 { s } else { 0.0 };
    }
}

/// The Cook–Torrance specular term over the direct lights (see the module docs).
#[allow(clippy::too_many_arguments)]
pub(crate) fn cook_torrance(
    d: &mut [&mut [f32]],
    nn: [&[f32]; 3],
    v: [&[f32]; 3],
    ior: &[f32],
    kappa: &[f32],
    lobes: &[(&[f32], &[f32])],
    lights: &[LitLight],
    n: usize,
) {
    clear(d);
    for l in direct(lights) {
        for_light!(l, n, |lf, cf| {
            for i in 0..n {
                let (nv3, ll, vv) = (ii_at(nn, i), lf(i), ii_at(v, i));
                let (nl, nv) = (nv3.dot(ll), nv3.dot(vv));
                if nl <= 0.0 || nv <= 0.0 {
                    continue;
                }
                let h = (ll + vv).normalize_or_zero();
                let (nh, vh) = (nv3.dot(h), vv.dot(h));
                let dist: f32 = lobes.iter().map(|(m, w)| w[i] * beckmann(nh, m[i])).sum();
                let g = geometry(nh, nv, nl, vh);
                let f = if kappa[i] > 0.0 {
                    fresnel_conductor(vh, ior[i], kappa[i])
                } else {
                    fresnel_dielectric(vh, ior[i])
                };
                let s = cf(i) * (f * dist * g / (4.0 * nv));
                d[0][i] += s.x;
                d[1][i] += s.y;
                d[2][i] += s.z;
            }
        });
    }
}

/// The normalised Beckmann distribution at cos β = `cos_b`, roughness m (rms slope):
/// e^{−(tan β / m)²} / (π m² cos⁴ β). Zero for cos β ≤ 0 or m ≤ 0.
pub fn beckmann(cos_b: f32, m: f32) -> f32 {
    if cos_b <= 0.0 || m <= 0.0 {
        return 0.0;
    }
    let c2 = cos_b * cos_b;
    let tan2 = (1.0 - c2) / c2;
    (-tan2 / (m * m)).exp() / (std::f32::consts::PI * m * m * c2 * c2)
}

/// Foley Eq. 16.44: G = min(1, 2 (N·H)(N·V)/(V·H), 2 (N·H)(N·L)/(V·H)).
pub fn geometry(nh: f32, nv: f32, nl: f32, vh: f32) -> f32 {
    if vh <= 0.0 {
        return 0.0;
    }
    (2.0 * nh * nv / vh).min(2.0 * nh * nl / vh).clamp(0.0, 1.0)
}

/// Foley Eq. 16.46: unpolarised Fresnel reflectance of a dielectric of relative index
/// η at c = cos θ = V·H: F = ½ (g − c)²/(g + c)² · (1 + ((c(g + c) − 1)/(c(g − c) + 1))²),
/// g² = η² + c² − 1. Total internal reflection (g² < 0) gives 1.
pub fn fresnel_dielectric(c: f32, eta: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    let g2 = eta * eta + c * c - 1.0;
    if g2 < 0.0 {
        return 1.0;
    }
    let g = g2.sqrt();
    if g + c == 0.0 {
        return 1.0;
    }
    let a = (g - c) / (g + c);
    let b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
    (0.5 * a * a * (1.0 + b * b)).min(1.0)
}

/// Foley Eq. 16.47: Fresnel reflectance of a conductor with complex index η − iκ at
/// cos θ = c (unpolarised: the mean of the s and p reflectances).
pub fn fresnel_conductor(c: f32, eta: f32, kappa: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    let s2 = 1.0 - c * c;
    let (e2, k2) = (eta * eta, kappa * kappa);
    let t0 = e2 - k2 - s2;
    let root = (t0 * t0 + 4.0 * e2 * k2).sqrt();
    let a2 = (0.5 * (root + t0)).max(0.0);
    let b2 = (0.5 * (root - t0)).max(0.0);
    let a = a2.sqrt();
    let rs = (a2 + b2 - 2.0 * a * c + c * c) / (a2 + b2 + 2.0 * a * c + c * c);
    let rp = if c > 0.0 {
        let st = s2 / c; // sin θ tan θ
        rs * (a2 + b2 - 2.0 * a * st + st * st) / (a2 + b2 + 2.0 * a * st + st * st)
    } else {
        1.0
    };
    (0.5 * (rs + rp)).clamp(0.0, 1.0)
}

/// RenderMan `refract(I, N, eta)`: the refracted direction of the unit incident
/// direction I at unit normal N for the ratio of indices eta, or zero at total
/// internal reflection.
pub fn refract(i: Vec3, n: Vec3, eta: f32) -> Vec3 {
    let idn = i.dot(n);
    let k = 1.0 - eta * eta * (1.0 - idn * idn);
    if k < 0.0 {
        Vec3::ZERO
    } else {
        i * eta - n * (eta * idn + k.sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresnel_at_normal_incidence_and_grazing() {
        for eta in [1.2f32, 1.5, 2.4] {
            let want = ((eta - 1.0) / (eta + 1.0)).powi(2);
            assert!((fresnel_dielectric(1.0, eta) - want).abs() < 1e-5, "{eta}");
            assert!((fresnel_dielectric(1e-4, eta) - 1.0).abs() < 2e-3, "{eta}");
            // A conductor with κ = 0 is the dielectric.
            for c in [1.0, 0.7, 0.3] {
                let (a, b) = (fresnel_conductor(c, eta, 0.0), fresnel_dielectric(c, eta));
                assert!((a - b).abs() < 1e-5, "{eta} {c}: {a} {b}");
            }
        }
        // Conductor at normal incidence: ((η−1)² + κ²) / ((η+1)² + κ²).
        let (eta, k) = (0.27f32, 3.4f32);
        let want = ((eta - 1.0).powi(2) + k * k) / ((eta + 1.0).powi(2) + k * k);
        assert!((fresnel_conductor(1.0, eta, k) - want).abs() < 1e-5);
    }

    #[test]
    fn beckmann_integrates_to_one_with_the_cosine_weight() {
        // ∫ D(β) cos β dω over the hemisphere = ∫₀^{π/2} D cos β sin β dβ · 2π.
        for m in [0.1f64, 0.3, 0.6] {
            let steps = 200_000;
            let h = std::f64::consts::FRAC_PI_2 / steps as f64;
            let mut sum = 0.0;
            for k in 0..steps {
                let b = (k as f64 + 0.5) * h;
                let c = b.cos();
                let d = f64::from(beckmann(c as f32, m as f32));
                sum += d * c * b.sin() * h;
            }
            let total = sum * 2.0 * std::f64::consts::PI;
            assert!((total - 1.0).abs() < 1e-5, "m = {m}: {total}");
        }
    }

    #[test]
    fn geometry_is_one_at_normal_incidence() {
        assert!((geometry(1.0, 1.0, 1.0, 1.0) - 1.0).abs() < 1e-6);
        // Grazing view: masked.
        assert!(geometry(0.9, 0.05, 1.0, 0.6) < 0.2);
    }

    #[test]
    fn refract_against_hand_values() {
        // Straight through at normal incidence, bent by Snell's law otherwise.
        let n = Vec3::Z;
        let r = refract(-Vec3::Z, n, 1.0 / 1.5);
        assert!((r - -Vec3::Z).length() < 1e-6);
        let th = 30f32.to_radians();
        let i = Vec3::new(th.sin(), 0.0, -th.cos());
        let eta = 1.0 / 1.5;
        let r = refract(i, n, eta);
        let sin_t = eta * th.sin();
        let want = Vec3::new(sin_t, 0.0, -(1.0 - sin_t * sin_t).sqrt());
        assert!((r - want).length() < 1e-5, "{r} {want}");
        assert!((r.length() - 1.0).abs() < 1e-5);
        // Total internal reflection from the dense side at 60°.
        let th = 60f32.to_radians();
        let i = Vec3::new(th.sin(), 0.0, -th.cos());
        assert_eq!(refract(i, n, 1.5), Vec3::ZERO);
    }
}
