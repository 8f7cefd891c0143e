//! Exact point-in-triangle tests shared by all triangle hiders.
//!
//! Edge functions (Pineda 1988) evaluated in f64 on f64 raster coordinates, with the
//! **top-left rule** for samples exactly on an edge (as in Direct3D/OpenGL
//! rasterisation): a sample on a shared edge belongs to exactly one of the two
//! triangles, so nothing is missed or counted twice.
//!
//! To make that hold *bit for bit*, each edge is evaluated from a canonical endpoint
//! order (lexicographic by (y, x)) whatever the triangle's winding: the two triangles
//! sharing an edge then compute the same number and differ only in its sign.

/// The pixel (column or row) holding raster coordinate `v`: `floor(v)` as an
/// integer, clamped to ±2^50 first so that arithmetic on it cannot overflow however
/// far off screen a vertex projects (a control point at 1e22 projects beyond
/// i64's range, and `floor(v) as i64 + m` then overflowed). NaN gives 0.
#[inline]
pub fn pixel_of(v: f64) -> i64 {
    const LIM: f64 = (1u64 << 50) as f64;
    // floor without `f64::floor` (a library call on baseline x86-64): truncate,
    // then step down where truncation rounded up (exact below 2^52).
    let v = v.clamp(-LIM, LIM);
    let t = v as i64;
    t - i64::from((t as f64) > v)
}

/// One edge, canonicalised: `e(x, y) = s·((qx−px)(y−py) − (qy−py)(x−px))` is
/// positive inside the triangle, `s = ±1`.
#[derive(Clone, Copy, Debug)]
pub struct Edge {
    px: f64,
    py: f64,
    dx: f64,
    dy: f64,
    s: f64,
    /// Whether samples with e = 0 are inside (top or left edge).
    inclusive: bool,
}

impl Edge {
    fn new(a: (f64, f64), b: (f64, f64), orient: f64) -> Edge {
        let swap = (b.1, b.0) < (a.1, a.0);
        let (p, q) = if swap { (b, a) } else { (a, b) };
        let s = if swap { -orient } else { orient };
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        // Gradient of the inside-positive function: (−dy·s, dx·s). The edge is "left"
        // if the inside lies to its right (gx > 0), "top" if horizontal with the inside
        // below it (raster y grows downwards).
        let gx = -dy * s;
        let gy = dx * s;
        Edge {
            px: p.0,
            py: p.1,
            dx,
            dy,
            s,
            inclusive: gx > 0.0 || (gx == 0.0 && gy > 0.0),
        }
    }

    /// The inside-positive edge function at (x, y).
    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        self.s * (self.dx * (y - self.py) - self.dy * (x - self.px))
    }

    /// Is (x, y) on the inside of this edge (top-left rule on the line)?
    #[inline]
    pub fn covers(&self, x: f64, y: f64) -> bool {
        self.inside(self.eval(x, y))
    }

    /// Is a point whose edge function is `e` inside (top-left rule on the line)?
    #[inline]
    pub fn inside(&self, e: f64) -> bool {
        e > 0.0 || (e == 0.0 && self.inclusive)
    }
}

/// A triangle set up for sample tests and depth interpolation.
#[derive(Clone, Copy, Debug)]
pub struct TriSetup {
    /// Edge k runs from vertex k to vertex k+1; its function, divided by the area,
    /// is the barycentric coordinate of vertex k+2.
    pub edges: [Edge; 3],
    inv_area: f64,
    /// 1/z at the three vertices.
    pub inv_z: [f64; 3],
}

impl TriSetup {
    /// `None` for zero-area (or non-finite) triangles, which cover nothing.
    pub fn new(x: &[f64; 3], y: &[f64; 3], z: &[f32; 3]) -> Option<TriSetup> {
        let area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
        if area2 == 0.0 || !area2.is_finite() {
            return None;
        }
        let orient = area2.signum();
        let v = |i: usize| (x[i], y[i]);
        let edges = [
            Edge::new(v(0), v(1), orient),
            Edge::new(v(1), v(2), orient),
            Edge::new(v(2), v(0), orient),
        ];
        Some(TriSetup {
            edges,
            inv_area: 1.0 / area2.abs(),
            inv_z: z.map(|z| 1.0 / f64::from(z)),
        })
    }

    /// Is the sample (x, y) inside (top-left rule on edges)?
    #[inline]
    pub fn covers(&self, x: f64, y: f64) -> bool {
        self.edges[0].covers(x, y) && self.edges[1].covers(x, y) && self.edges[2].covers(x, y)
    }

    /// The three edge functions at (x, y), for [`TriSetup::covers_at`],
    /// [`TriSetup::bary_at`] and [`TriSetup::depth_at`]: a sampler that needs more
    /// than coverage evaluates the edges once (the same bits as each method's own).
    #[inline]
    pub fn edge_values(&self, x: f64, y: f64) -> [f64; 3] {
        [
            self.edges[0].eval(x, y),
            self.edges[1].eval(x, y),
            self.edges[2].eval(x, y),
        ]
    }

    /// [`covers`](Self::covers) from the edge values.
    #[inline]
    pub fn covers_at(&self, e: &[f64; 3]) -> bool {
        self.edges[0].inside(e[0]) && self.edges[1].inside(e[1]) && self.edges[2].inside(e[2])
    }

    /// [`screen_bary`](Self::screen_bary) from the edge values.
    #[inline]
    pub fn bary_at(&self, e: &[f64; 3]) -> [f64; 3] {
        [
            e[1] * self.inv_area,
            e[2] * self.inv_area,
            e[0] * self.inv_area,
        ]
    }

    /// [`depth`](Self::depth) from the edge values.
    #[inline]
    pub fn depth_at(&self, e: &[f64; 3]) -> f32 {
        let l = self.bary_at(e);
        (1.0 / (l[0] * self.inv_z[0] + l[1] * self.inv_z[1] + l[2] * self.inv_z[2])) as f32
    }

    /// Screen-space barycentrics (λ0, λ1, λ2) at (x, y).
    #[inline]
    pub fn screen_bary(&self, x: f64, y: f64) -> [f64; 3] {
        self.bary_at(&self.edge_values(x, y))
    }

    /// Camera-space depth at (x, y): 1/z is affine in screen space, so
    /// `z = 1 / Σ λk / zk` (the perspective-correct interpolation of Heckbert &
    /// Moreton 1991; Foley §15.4's 1/z remark).
    #[inline]
    pub fn depth(&self, x: f64, y: f64) -> f32 {
        self.depth_at(&self.edge_values(x, y))
    }

    /// Perspective-correct barycentrics at (x, y): `bk = (λk/zk) / Σ λj/zj`.
    #[inline]
    pub fn perspective_bary(&self, x: f64, y: f64) -> [f32; 3] {
        let l = self.screen_bary(x, y);
        let w = [
            l[0] * self.inv_z[0],
            l[1] * self.inv_z[1],
            l[2] * self.inv_z[2],
        ];
        let s = 1.0 / (w[0] + w[1] + w[2]);
        [(w[0] * s) as f32, (w[1] * s) as f32, (w[2] * s) as f32]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_of_is_the_clamped_floor() {
        for v in [
            -2.5f64,
            -2.0,
            -1e-300,
            -0.0,
            0.0,
            0.5,
            1.0,
            3.999_999_999,
            1e30,
            -1e30,
        ] {
            let want = v.clamp(-(2f64.powi(50)), 2f64.powi(50)).floor() as i64;
            assert_eq!(pixel_of(v), want, "{v}");
        }
        assert_eq!(pixel_of(f64::NAN), 0);
    }

    #[test]
    fn shared_edge_samples_belong_to_exactly_one_triangle() {
        // A quad split along its diagonal, samples on a lattice that hits the
        // diagonal, the outer edges and the vertices exactly.
        let z = [1.0f32; 3];
        let a = TriSetup::new(&[0.0, 4.0, 4.0], &[0.0, 0.0, 4.0], &z).unwrap();
        let b = TriSetup::new(&[0.0, 4.0, 0.0], &[0.0, 4.0, 4.0], &z).unwrap();
        // Reversed winding must not matter.
        let b2 = TriSetup::new(&[0.0, 0.0, 4.0], &[0.0, 4.0, 4.0], &z).unwrap();
        for j in 0..=8 {
            for i in 0..=8 {
                let (x, y) = (i as f64 * 0.5, j as f64 * 0.5);
                if x >= 4.0 || y >= 4.0 {
                    continue;
                }
                let n = a.covers(x, y) as u32 + b.covers(x, y) as u32;
                assert_eq!(n, 1, "sample ({x}, {y}) covered {n} times");
                assert_eq!(b.covers(x, y), b2.covers(x, y));
            }
        }
    }

    #[test]
    fn fan_around_a_vertex_on_a_sample_covers_it_once() {
        let z = [1.0f32; 3];
        let c = (2.0, 2.0);
        let ring = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (1.0, 5.0), (0.0, 4.0)];
        let mut count = 0;
        for k in 0..ring.len() {
            let (p, q) = (ring[k], ring[(k + 1) % ring.len()]);
            let t = TriSetup::new(&[c.0, p.0, q.0], &[c.1, p.1, q.1], &z).unwrap();
            count += t.covers(2.0, 2.0) as u32;
        }
        assert_eq!(count, 1);
    }

    #[test]
    fn depth_is_perspective_correct() {
        // Vertices at depths 1 and 3: halfway in screen space, 1/z = (1 + 1/3)/2.
        let t = TriSetup::new(&[0.0, 2.0, 0.0], &[0.0, 0.0, 2.0], &[1.0, 3.0, 1.0]).unwrap();
        let d = t.depth(1.0, 0.0);
        assert!((d - 1.5).abs() < 1e-6, "{d}");
        let b = t.perspective_bary(1.0, 0.0);
        assert!((b[1] - 0.25).abs() < 1e-6, "{b:?}");
    }
}
