//! Crack proof for bicubic patches (issue 4, acceptance 2).
//!
//! A closed "cube-sphere" of 6·k² bicubic Bézier patches whose shared boundary
//! control points are bit-identical (computed from integer lattice coordinates on
//! the cube, then pushed out to the unit sphere). From inside it, near a wall, near
//! patches subdivide deeply and far ones barely; with a magenta background and a
//! width-1 box filter, any sample that falls through a crack shows up as a pixel
//! with alpha < 1.

use std::collections::HashMap;

use glam::{DVec2, DVec3, Vec3};
use scanrender::camera::{Camera, Projection};
use scanrender::filter::FilterKind;
use scanrender::geometry::bicubic::BezierPatch;
use scanrender::patchscan::{to_camera, PatchScan, Quad};
use scanrender::scene::{HiderKind, ImageSettings, Object, RenderSettings, Shape};
use scanrender::shading::{Light, Material};
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene};

/// SplitMix64: a small deterministic generator for the views.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform direction on the unit sphere.
    fn dir(&mut self) -> DVec3 {
        let z = 2.0 * self.unit() - 1.0;
        let a = std::f64::consts::TAU * self.unit();
        let r = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(r * a.cos(), r * a.sin(), z)
    }
}

/// The sphere point of integer lattice point `(i, j, l)` of a cube with `n = 3k`
/// cells per side: a pure function of the integers, so every patch that uses the
/// point gets the same bits.
fn lattice_point(n: i64, q: [i64; 3]) -> Vec3 {
    let c = q.map(|v| 2.0 * v as f64 / n as f64 - 1.0);
    let p = DVec3::from_array(c);
    (p / p.length()).as_vec3()
}

/// Face of the cube: (n, a, b) → integer lattice point.
type FaceMap = fn(i64, i64, i64) -> [i64; 3];

/// 6 faces × k² patches. Each face is a map (a, b) ∈ [0, n]² → lattice point on one
/// face of the cube (the object is two-sided, so orientation does not matter).
///
/// With `bumpy`, each patch's four interior control points (its own, not shared)
/// are pushed outwards by a patch-dependent factor, so neighbours curve very
/// differently and subdivide to different depths: T-junctions everywhere. The
/// surface stays closed (boundary curves are untouched) and outside the unit ball
/// up to the chord sag of the lattice.
fn cube_sphere(k: usize, bumpy: bool) -> Vec<BezierPatch> {
    let n = 3 * k as i64;
    let faces: [FaceMap; 6] = [
        |n, a, b| [n, a, b], // +x
        |_, a, b| [0, b, a], // −x
        |n, a, b| [b, n, a], // +y
        |_, a, b| [a, 0, b], // −y
        |n, a, b| [a, b, n], // +z
        |_, a, b| [b, a, 0], // −z
    ];
    let mut out = Vec::new();
    for face in faces {
        for pv in 0..k as i64 {
            for pu in 0..k as i64 {
                let mut cp = [Vec3::ZERO; 16];
                for v in 0..4 {
                    for u in 0..4 {
                        let q = face(n, 3 * pu + u, 3 * pv + v);
                        let mut p = lattice_point(n, q);
                        if bumpy && (1..3).contains(&u) && (1..3).contains(&v) {
                            let i = out.len() as i64;
                            p *= 1.0 + 0.15 * ((i * 7 + 3) % 5) as f32;
                        }
                        cp[4 * v as usize + u as usize] = p;
                    }
                }
                out.push(BezierPatch { cp });
            }
        }
    }
    out
}

const W: u32 = 128;
const H: u32 = 96;

/// A random view from inside the unit sphere, `gap` from the wall.
fn view(rng: &mut Rng) -> Camera {
    let gap = 0.02 + 0.2 * rng.unit();
    let eye = rng.dir() * (1.0 - gap);
    // Look anywhere, but half of the time roughly along the nearby wall (grazing
    // views, where the near patches are split deepest).
    let mut dir = rng.dir();
    if rng.unit() < 0.5 {
        let n = eye.normalize();
        dir = (dir - n * dir.dot(n) * 0.9).normalize();
    }
    let mut up = rng.dir();
    if up.cross(dir).length() < 0.1 {
        up = dir.any_orthonormal_vector();
    }
    Camera {
        eye: eye.as_vec3(),
        look_at: (eye + dir).as_vec3(),
        up: up.as_vec3(),
        fov_y: (30.0 + 60.0 * rng.unit()) as f32,
        near: 0.01,
        far: 10.0,
        view: None,
    }
}

fn scene(patches: Vec<BezierPatch>, camera: Camera, hider: HiderKind) -> Scene {
    Scene {
        image: ImageSettings {
            width: W,
            height: H,
            samples: 16,
            background: Vec3::new(1.0, 0.0, 1.0),
            filter: FilterKind::Box,
            filter_width: 1.0,
            seed: 7,
        },
        render: RenderSettings {
            hider,
            flatness: 0.5,
            ..Default::default()
        },
        origin: glam::DVec3::ZERO,
        camera,
        lights: vec![
            Light::ambient(Vec3::ONE, 0.3),
            Light::distant(Vec3::new(0.3, -1.0, -0.5), Vec3::ONE, 0.8),
        ],
        atmosphere: None,
        materials: vec![Material::from_library("green", "matte", &[])
            .unwrap()
            .with_color(Vec3::new(0.2, 0.8, 0.3))],
        objects: vec![Object {
            name: "cube-sphere".into(),
            shape: Shape::Patches(patches),
            material: 0,
            two_sided: true,
            shading_rate: None,
            transform: glam::Mat4::IDENTITY,
            parametric: Default::default(),
        }],
        ..Default::default()
    }
}

/// Every pixel of every view, with both hiders, is fully covered: no sample falls
/// through a crack between patches subdivided to different depths.
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn cube_sphere_from_inside_has_no_background_samples() {
    let patches = cube_sphere(3, true);
    assert_eq!(patches.len(), 54);
    let mut rng = Rng(0x5eed_4ace);
    let mut total_quads = 0;
    for v in 0..40 {
        let camera = view(&mut rng);
        for hider in [HiderKind::Scanline, HiderKind::Reference] {
            let mut sc = scene(patches.clone(), camera.clone(), hider);
            // Strip height changes the regions pieces are culled against; one-row
            // strips are the most demanding.
            sc.render.strip_height = [16, 1, 7][v % 3];
            let mut sink = MemorySink::default();
            let stats = render(&sc, &RenderOptions::default(), &mut sink).unwrap();
            total_quads += stats.patch_quads;
            let holes: Vec<usize> = (0..sink.rgba.len())
                .filter(|&i| sink.rgba[i][3] < 1.0)
                .collect();
            assert!(
                holes.is_empty(),
                "view {v} ({hider:?}, {camera:?}): {} pixels with background samples, \
                 first at ({}, {}) alpha {}",
                holes.len(),
                holes[0] % W as usize,
                holes[0] / W as usize,
                sink.rgba[holes[0]][3]
            );
            for (i, p) in sink.rgba.iter().enumerate() {
                assert!(p.iter().all(|c| c.is_finite()), "pixel {i}: {p:?}");
                assert!(sink.z[i].is_finite() && sink.z[i] > 0.0, "z {}", sink.z[i]);
            }
        }
    }
    // The views really did subdivide.
    eprintln!("{total_quads} quads over all strips and views");
    assert!(total_quads > 10_000, "{total_quads} quads");
}

// ---------------------------------------------------------------------------------
// Vertex chains along every shared edge.

/// Identity of a patch boundary edge: its two end control points (bits), in
/// canonical order.
type EdgeKey = ([u32; 3], [u32; 3]);

fn bits(p: Vec3) -> [u32; 3] {
    p.to_array().map(f32::to_bits)
}

/// The edges of patch `p` as (key, reversed, which st coordinate runs along it,
/// the fixed value of the other). Edge order: bottom t=0, right s=1, top t=1,
/// left s=0; each in increasing parameter.
fn patch_edges(p: &BezierPatch) -> [(EdgeKey, bool, usize, f64); 4] {
    let c = &p.cp;
    let e = |a: Vec3, b: Vec3, along: usize, fixed: f64| {
        let (ka, kb) = (bits(a), bits(b));
        if ka <= kb {
            ((ka, kb), false, along, fixed)
        } else {
            ((kb, ka), true, along, fixed)
        }
    };
    [
        e(c[0], c[3], 0, 0.0),
        e(c[3], c[15], 1, 1.0),
        e(c[12], c[15], 0, 1.0),
        e(c[0], c[12], 1, 0.0),
    ]
}

/// One segment of a side's chain along a shared edge: canonical edge parameters
/// (u0 < u1) and camera-space end points.
#[derive(Clone, Copy, Debug)]
struct Seg {
    u0: f64,
    u1: f64,
    a: DVec3,
    b: DVec3,
}

fn raster(proj: &Projection, p: DVec3) -> Option<DVec2> {
    (-p.z >= f64::from(proj.near)).then(|| {
        let (x, y) = proj.camera_to_raster_f64(p);
        DVec2::new(x, y)
    })
}

fn seg_dist(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-300)).clamp(0.0, 1.0);
    (a + ab * t - p).length()
}

struct ChainReport {
    shared_edges: usize,
    common_vertices: usize,
    t_junctions: usize,
    worst_t_px: f64,
}

/// Subdivides `patches` for `region` as the renderer does and checks every shared
/// edge: vertices both sides have are identical bits; a vertex only one side has (a
/// T-junction) lies within 1e-9 px of the other side's segment.
fn check_chains(
    patches: &[BezierPatch],
    proj: &Projection,
    tol: f64,
    region: [f64; 4],
) -> ChainReport {
    let mut scan = PatchScan::new(proj, tol, region);
    for (i, p) in patches.iter().enumerate() {
        scan.add(to_camera(p, proj), i as u32);
    }
    let mut quads: Vec<Quad> = Vec::new();
    // Lazily, a scan line at a time.
    let mut y = region[1];
    while scan.pending() > 0 && y < region[3] {
        scan.advance(y, &mut quads);
        y += 1.0;
    }
    scan.finish(&mut quads);
    assert!(scan.stats.forced == 0, "no piece hit the depth limit");

    let edges: Vec<[(EdgeKey, bool, usize, f64); 4]> = patches.iter().map(patch_edges).collect();
    // Which patches own each edge key.
    let mut owners: HashMap<EdgeKey, Vec<u32>> = HashMap::new();
    for (i, es) in edges.iter().enumerate() {
        for e in es {
            owners.entry(e.0).or_default().push(i as u32);
        }
    }
    // Closed surface: every edge is shared by exactly two patches.
    assert!(owners.values().all(|o| o.len() == 2), "closed, manifold");

    // Segments per (edge, side patch).
    let mut chains: HashMap<(EdgeKey, u32), Vec<Seg>> = HashMap::new();
    for q in &quads {
        for (key, rev, along, fixed) in edges[q.patch as usize] {
            let other = 1 - along;
            for k in 0..4 {
                let (i, j) = (k, (k + 1) % 4);
                let on = |m: usize| [q.st[m].x, q.st[m].y][other] == fixed;
                if !(on(i) && on(j)) {
                    continue;
                }
                let par = |m: usize| {
                    let u = [q.st[m].x, q.st[m].y][along];
                    if rev {
                        1.0 - u
                    } else {
                        u
                    }
                };
                let (ui, uj) = (par(i), par(j));
                let seg = if ui < uj {
                    Seg {
                        u0: ui,
                        u1: uj,
                        a: q.p[i],
                        b: q.p[j],
                    }
                } else {
                    Seg {
                        u0: uj,
                        u1: ui,
                        a: q.p[j],
                        b: q.p[i],
                    }
                };
                chains.entry((key, q.patch)).or_default().push(seg);
            }
        }
    }
    for c in chains.values_mut() {
        c.sort_by(|a, b| a.u0.total_cmp(&b.u0));
        for w in c.windows(2) {
            assert!(w[0].u1 <= w[1].u0, "segments of one side do not overlap");
            if w[0].u1 == w[1].u0 {
                assert_eq!(w[0].b, w[1].a, "a side's chain is continuous, bit for bit");
            }
        }
    }

    let mut rep = ChainReport {
        shared_edges: 0,
        common_vertices: 0,
        t_junctions: 0,
        worst_t_px: 0.0,
    };
    for (key, own) in &owners {
        let (Some(c0), Some(c1)) = (chains.get(&(*key, own[0])), chains.get(&(*key, own[1])))
        else {
            continue; // not (or only partly) in the region: culled on one side
        };
        rep.shared_edges += 1;
        for (me, other) in [(c0, c1), (c1, c0)] {
            // Every vertex of `me` (segment starts and the last end).
            let verts = me
                .iter()
                .map(|s| (s.u0, s.a))
                .chain(me.last().map(|s| (s.u1, s.b)));
            for (u, p) in verts {
                let Some(seg) = other.iter().find(|s| s.u0 <= u && u <= s.u1) else {
                    continue; // the other side's piece here was culled
                };
                if u == seg.u0 || u == seg.u1 {
                    let q = if u == seg.u0 { seg.a } else { seg.b };
                    assert_eq!(p, q, "vertex at u = {u} differs between the sides");
                    rep.common_vertices += 1;
                } else {
                    rep.t_junctions += 1;
                    if let (Some(rp), Some(ra), Some(rb)) =
                        (raster(proj, p), raster(proj, seg.a), raster(proj, seg.b))
                    {
                        let d = seg_dist(rp, ra, rb);
                        rep.worst_t_px = rep.worst_t_px.max(d);
                        assert!(d < 1e-9, "T-junction at u = {u} is {d} px off the chord");
                    } else {
                        // Crossing the near plane: compare in camera space.
                        let ab = seg.b - seg.a;
                        let t = (p - seg.a).dot(ab) / ab.length_squared();
                        let d = (seg.a + ab * t - p).length();
                        assert!(d < 1e-12, "T-junction {d} off the chord (camera space)");
                    }
                }
            }
        }
    }
    rep
}

/// The chains of quad vertices along both sides of every shared edge of the
/// cube-sphere coincide, for views from inside (deep, uneven subdivision) and a
/// view from outside, over the whole image and over single strips.
#[test]
fn cube_sphere_shared_edge_chains_coincide() {
    let mut t_total = 0;
    let mut common = 0;
    let mut worst = 0f64;
    for (k, tol, seed) in [(2, 0.5, 0x00c4_a145), (3, 0.1, 0x0bad_cafe), (3, 2.0, 7)] {
        let patches = cube_sphere(k, true);
        let mut rng = Rng(seed);
        let mut cams: Vec<Camera> = (0..6).map(|_| view(&mut rng)).collect();
        cams.push(Camera {
            eye: Vec3::new(2.0, 1.5, 2.5),
            look_at: Vec3::ZERO,
            up: Vec3::Y,
            fov_y: 45.0,
            near: 0.01,
            far: 10.0,
            view: None,
        });
        for (ci, cam) in cams.iter().enumerate() {
            let (w, h) = (480, 360);
            let proj = cam.projection(w, h);
            let full = [0.0, 0.0, f64::from(w), f64::from(h)];
            // The whole image, and one strip as the renderer subdivides it (region
            // culling on).
            let strip = [0.0, 160.0, f64::from(w), 176.0];
            for (ri, region) in [full, strip].into_iter().enumerate() {
                let r = check_chains(&patches, &proj, tol, region);
                if ri == 0 {
                    assert!(r.shared_edges > 0, "view {ci}: a shared edge is visible");
                    assert!(r.common_vertices > 0);
                }
                common += r.common_vertices;
                t_total += r.t_junctions;
                worst = worst.max(r.worst_t_px);
            }
        }
    }
    eprintln!("shared-edge vertices: {common} common, {t_total} T-junctions, worst {worst:e} px");
    assert!(t_total > 500, "the views produced T-junctions ({t_total})");
}

/// The construction really is bit-sharing: every lattice point used by several
/// patches has one value.
#[test]
fn cube_sphere_shares_boundary_points_bitwise() {
    let patches = cube_sphere(3, false);
    let mut by_pos: HashMap<[u32; 3], usize> = HashMap::new();
    for p in &patches {
        for c in &p.cp {
            *by_pos.entry(bits(*c)).or_default() += 1;
            assert!((c.length() - 1.0).abs() < 1e-6);
        }
    }
    // 6 faces of (3k+1)² lattice points, minus the duplicates on cube edges and
    // corners: 6n² + 2 distinct points for n = 3k cells.
    let n = 9;
    assert_eq!(by_pos.len(), 6 * n * n + 2);
}
