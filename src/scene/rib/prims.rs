//! RIB geometric primitives (RenderMan Interface 3.2, §5): polygons (convex, general
//! with holes, and the mesh forms), bilinear and bicubic patches and patch meshes,
//! and the quadrics, with their primitive variables P, Pw, N, Cs, Os, s, t and st in
//! the classes the specification gives them.
//!
//! Polygons become world-space triangle meshes (general polygons triangulated by
//! ear clipping with holes, the `earcutr` crate); patches become Bézier patches in
//! world space (exact basis conversion); quadrics stay exact in their object space.
//! Each triangle is wound so that its world-space cross product points to the
//! primitive's RenderMan front (`Rib::reversed`).

use glam::{Vec2, Vec3};

use super::lexer::Pos;
use super::params::{Class, Param, Sizes, Ty};
use super::parser::{Args, Call};
use super::requests::{at, triples, values_for, Rib};
use crate::error::Result;
use crate::geometry::bicubic::{Basis, BezierPatch};
use crate::geometry::mesh::TriangleMesh;
use crate::geometry::quadric::{Quadric, QuadricKind};
use crate::scene::Shape;

/// Most vertices (or control points) one primitive may have.
const MAX_VERTICES: usize = 1 << 26;

/// A primitive variable with its class.
struct Var<T> {
    class: Class,
    v: Vec<T>,
}

impl<T: Copy> Var<T> {
    /// The value for a corner: vertex `vid`, face `face`, running corner `corner`.
    fn at(&self, vid: usize, face: usize, corner: usize) -> T {
        match self.class {
            Class::Constant => self.v[0],
            Class::Uniform => self.v[face],
            Class::Varying | Class::Vertex => self.v[vid],
            Class::FaceVarying => self.v[corner],
        }
    }

    /// Per vertex or constant: can a welded mesh carry it?
    fn welded(&self) -> bool {
        matches!(self.class, Class::Constant | Class::Varying | Class::Vertex)
    }
}

/// The primitive variables of one primitive.
#[derive(Default)]
struct Vars {
    p: Vec<Vec3>,
    n: Option<Var<Vec3>>,
    cs: Option<Var<Vec3>>,
    os: Option<Var<Vec3>>,
    st: Option<Var<Vec2>>,
    /// Where P was given.
    p_at: Pos,
}

impl Vars {
    /// A constant (or single-face uniform) Cs/Os: the material's.
    fn uniform_color(v: &Option<Var<Vec3>>, faces: usize) -> Option<Vec3> {
        match v {
            Some(Var {
                class: Class::Constant,
                v,
            }) => Some(v[0]),
            Some(Var {
                class: Class::Uniform,
                v,
            }) if faces == 1 => Some(v[0]),
            _ => None,
        }
    }
}

impl Rib<'_> {
    /// Geometric primitives and everything not handled as an option or attribute.
    pub(super) fn primitive(&mut self, c: &Call) -> Result<()> {
        let name = c.name.as_str();
        let known = matches!(
            name,
            "Polygon"
                | "GeneralPolygon"
                | "PointsPolygons"
                | "PointsGeneralPolygons"
                | "Patch"
                | "PatchMesh"
                | "Sphere"
                | "Cone"
                | "Cylinder"
                | "Hyperboloid"
                | "Paraboloid"
                | "Disk"
                | "Torus"
        );
        let unsupported = matches!(
            name,
            "NuPatch"
                | "SubdivisionMesh"
                | "HierarchicalSubdivisionMesh"
                | "Points"
                | "Curves"
                | "Blobby"
                | "Procedural"
                | "Geometry"
                | "Volume"
        );
        if unsupported {
            self.warn(
                name,
                c.at,
                format!("{name} is not supported (not rendered)"),
            );
            return Ok(());
        }
        if !known {
            self.warn(
                &format!("unknown-{name}"),
                c.at,
                format!("unknown request {name} (ignored)"),
            );
            return Ok(());
        }
        // Arguments are checked even where the primitive is not rendered.
        let mut a = Args::new(c);
        let allowed = self.geometry_allowed(c)?;
        match name {
            "Polygon" => {
                let params = at!(self, a.params());
                let n = self.vertex_count(c, &params, 3)?;
                let sizes = Sizes {
                    uniform: 1,
                    varying: n,
                    vertex: n,
                    facevarying: n,
                };
                let vars = self.vars(c, &params, sizes, false)?;
                if n < 3 {
                    return Err(self.err(
                        vars.p_at,
                        format!("Polygon needs at least 3 vertices, got {n}"),
                    ));
                }
                let face = vec![vec![(0..n).collect::<Vec<_>>()]];
                if allowed {
                    self.polygons(c, &face, &vars, false)?;
                }
            }
            "GeneralPolygon" => {
                let (loops, lat) = at!(self, a.int_array("nvertices per loop"));
                let params = at!(self, a.params());
                let total = self.total(&loops, lat)?;
                if loops.is_empty() || loops.iter().any(|&k| k < 3) {
                    return Err(
                        self.err(lat, "GeneralPolygon: every loop needs at least 3 vertices")
                    );
                }
                let sizes = Sizes {
                    uniform: 1,
                    varying: total,
                    vertex: total,
                    facevarying: total,
                };
                let vars = self.vars(c, &params, sizes, false)?;
                self.check_points(&vars, total, "GeneralPolygon")?;
                let mut next = 0;
                let face: Vec<Vec<usize>> = loops
                    .iter()
                    .map(|&k| {
                        let l = (next..next + k).collect();
                        next += k;
                        l
                    })
                    .collect();
                if allowed {
                    self.polygons(c, &[face], &vars, true)?;
                }
            }
            "PointsPolygons" | "PointsGeneralPolygons" => {
                let general = name == "PointsGeneralPolygons";
                let (nloops, nlat) = if general {
                    at!(self, a.int_array("nloops per polygon"))
                } else {
                    (Vec::new(), c.at)
                };
                let (nverts, vat) = at!(self, a.int_array("nvertices per face"));
                let (verts, iat) = at!(self, a.int_array("vertex indices"));
                let params = at!(self, a.params());
                let nloops = if general {
                    if self.total(&nloops, nlat)? != nverts.len() {
                        return Err(self.err(
                            nlat,
                            format!(
                                "{name}: the loop counts add up to {}, but {} loops are given",
                                nloops.iter().sum::<usize>(),
                                nverts.len()
                            ),
                        ));
                    }
                    nloops
                } else {
                    vec![1; nverts.len()]
                };
                let corners = self.total(&nverts, vat)?;
                if corners != verts.len() {
                    return Err(self.err(iat, format!("{name}: the face sizes add up to {corners} vertices, but {} indices are given", verts.len())));
                }
                if nverts.iter().any(|&k| k < 3) {
                    return Err(
                        self.err(vat, format!("{name}: every face needs at least 3 vertices"))
                    );
                }
                let nvertex = verts.iter().max().map_or(0, |&m| m + 1);
                let sizes = Sizes {
                    uniform: nloops.len(),
                    varying: nvertex,
                    vertex: nvertex,
                    facevarying: corners,
                };
                let vars = self.vars(c, &params, sizes, false)?;
                self.check_points(&vars, nvertex, name)?;
                let mut polys = Vec::with_capacity(nloops.len());
                let (mut li, mut vi) = (0, 0);
                for &nl in &nloops {
                    let mut face = Vec::with_capacity(nl);
                    for _ in 0..nl {
                        let k = nverts[li];
                        face.push(verts[vi..vi + k].to_vec());
                        li += 1;
                        vi += k;
                    }
                    polys.push(face);
                }
                if allowed {
                    self.polygons(c, &polys, &vars, general)?;
                }
            }
            "Patch" => {
                let tat = a.here();
                let ty = at!(self, a.string("type"));
                let params = at!(self, a.params());
                let n = match ty.as_str() {
                    "bilinear" => 4,
                    "bicubic" => 16,
                    other => {
                        return Err(self.err(
                            tat,
                            format!(
                                "unknown patch type \"{other}\" (expected bilinear or bicubic)"
                            ),
                        ))
                    }
                };
                let sizes = Sizes {
                    uniform: 1,
                    varying: 4,
                    vertex: n,
                    facevarying: 4,
                };
                let vars = self.vars(c, &params, sizes, true)?;
                self.check_points(&vars, n, "Patch")?;
                let patch = if n == 4 {
                    let p = &vars.p;
                    crate::hider::reyes::quad_patch(p[0], p[1], p[3], p[2])
                } else {
                    let cp: [Vec3; 16] = vars.p[..16].try_into().expect("16 points");
                    BezierPatch::from_basis(&cp, &self.attrs.ubasis, &self.attrs.vbasis)
                };
                if allowed {
                    self.patches(c, vec![patch], &vars)?;
                }
            }
            "PatchMesh" => {
                let tat = a.here();
                let ty = at!(self, a.string("type"));
                let nu = at!(self, a.count("nu", MAX_VERTICES as f64));
                let uw = self.wrap(&mut a)?;
                let nv = at!(self, a.count("nv", MAX_VERTICES as f64));
                let vw = self.wrap(&mut a)?;
                let params = at!(self, a.params());
                let bicubic = match ty.as_str() {
                    "bilinear" => false,
                    "bicubic" => true,
                    other => {
                        return Err(self.err(
                            tat,
                            format!(
                                "unknown patch type \"{other}\" (expected bilinear or bicubic)"
                            ),
                        ))
                    }
                };
                if nu == 0 || nv == 0 || nu.saturating_mul(nv) > MAX_VERTICES {
                    return Err(self.err(c.at, format!("PatchMesh: nu and nv must be at least 1 (and nu·nv at most {MAX_VERTICES}), got {nu} × {nv}")));
                }
                let (ub, vb) = if bicubic {
                    (self.attrs.ubasis, self.attrs.vbasis)
                } else {
                    (
                        Basis::custom(Basis::BEZIER.m, 1),
                        Basis::custom(Basis::BEZIER.m, 1),
                    )
                };
                let count = |n: usize, step: usize, wrap: bool| -> Option<usize> {
                    if bicubic {
                        if wrap {
                            (n % step == 0 && n > 0).then_some(n / step)
                        } else {
                            (n >= 4 && (n - 4) % step == 0).then(|| (n - 4) / step + 1)
                        }
                    } else if wrap {
                        Some(n)
                    } else {
                        (n >= 2).then(|| n - 1)
                    }
                };
                let (Some(npu), Some(npv)) = (count(nu, ub.step, uw), count(nv, vb.step, vw))
                else {
                    return Err(self.err(c.at, format!(
                        "PatchMesh: {nu} × {nv} points do not make whole patches (bicubic: nonperiodic n = 4 + k·step, periodic n = k·step; bilinear: n >= 2; steps {} and {})",
                        ub.step, vb.step
                    )));
                };
                let (vu, vv) = (npu + usize::from(!uw), npv + usize::from(!vw));
                let sizes = Sizes {
                    uniform: npu * npv,
                    varying: vu * vv,
                    vertex: nu * nv,
                    facevarying: 4 * npu * npv,
                };
                let vars = self.vars(c, &params, sizes, true)?;
                self.check_points(&vars, nu * nv, "PatchMesh")?;
                let patches = if bicubic {
                    crate::geometry::patchmesh::patch_mesh(&vars.p, nu, nv, &ub, &vb, uw, vw)
                        .map_err(|m| self.err(c.at, m))?
                } else {
                    let mut out = Vec::with_capacity(npu * npv);
                    for j in 0..npv {
                        for i in 0..npu {
                            let p =
                                |di: usize, dj: usize| vars.p[((j + dj) % nv) * nu + (i + di) % nu];
                            out.push(crate::hider::reyes::quad_patch(
                                p(0, 0),
                                p(1, 0),
                                p(1, 1),
                                p(0, 1),
                            ));
                        }
                    }
                    out
                };
                if allowed {
                    self.patches(c, patches, &vars)?;
                }
            }
            _ => return self.quadric(c, &mut a, allowed),
        }
        Ok(())
    }

    fn wrap(&mut self, a: &mut Args) -> Result<bool> {
        let at = a.here();
        let w = at!(self, a.string("wrap mode"));
        match w.as_str() {
            "periodic" => Ok(true),
            "nonperiodic" => Ok(false),
            other => Err(self.err(
                at,
                format!("unknown wrap mode \"{other}\" (expected periodic or nonperiodic)"),
            )),
        }
    }

    /// The sum of counts, bounded.
    fn total(&self, counts: &[usize], at: Pos) -> Result<usize> {
        let mut t: usize = 0;
        for &k in counts {
            t = t.saturating_add(k);
        }
        if t > MAX_VERTICES {
            return Err(self.err(
                at,
                format!("more than {MAX_VERTICES} vertices in one primitive"),
            ));
        }
        Ok(t)
    }

    /// The vertex count of a Polygon: from its P (or Pw).
    fn vertex_count(&self, c: &Call, params: &[Param], min: usize) -> Result<usize> {
        for p in params {
            let w = match p.name.as_str() {
                "P" => 3,
                "Pw" => 4,
                _ => continue,
            };
            let n = p.values.len();
            if n % w != 0 {
                return Err(self.err(
                    p.vat,
                    format!("\"{}\" needs a multiple of {w} numbers, got {n}", p.name),
                ));
            }
            return Ok(n / w);
        }
        let _ = min;
        Err(self.err(c.at, format!("{} needs \"P\"", c.name)))
    }

    fn check_points(&self, vars: &Vars, n: usize, what: &str) -> Result<()> {
        if vars.p.len() != n {
            return Err(self.err(
                vars.p_at,
                format!("{what} needs {n} points, got {}", vars.p.len()),
            ));
        }
        Ok(())
    }

    /// Reads the primitive variables of a parameter list for a primitive of `sizes`.
    /// `parametric`: a patch (where s and t default to u and v).
    fn vars(&mut self, c: &Call, params: &[Param], sizes: Sizes, parametric: bool) -> Result<Vars> {
        let mut vars = Vars {
            p_at: c.at,
            ..Vars::default()
        };
        let mut s: Option<Var<f32>> = None;
        let mut t: Option<Var<f32>> = None;
        let mut have_p = false;
        for p in params {
            let d = self.decl(p)?;
            let typed = |ok: bool, want: &str| -> Result<()> {
                if ok {
                    Ok(())
                } else {
                    Err(self.err(
                        p.at,
                        format!(
                            "\"{}\" must be a {want}, declared {} {}",
                            p.name,
                            d.class.name(),
                            d.ty.name()
                        ),
                    ))
                }
            };
            match p.name.as_str() {
                "P" => {
                    typed(d.ty == Ty::Point && d.len == 1, "point")?;
                    let v = values_for(self, p, d, sizes)?;
                    vars.p = triples(v);
                    vars.p_at = p.vat;
                    have_p = true;
                }
                "Pw" => {
                    typed(d.ty == Ty::HPoint && d.len == 1, "hpoint")?;
                    let v = values_for(self, p, d, sizes)?;
                    let mut rational = false;
                    vars.p = v
                        .chunks_exact(4)
                        .map(|q| {
                            rational |= q[3] != 1.0;
                            let w = if q[3] != 0.0 { q[3] } else { 1.0 };
                            Vec3::new((q[0] / w) as f32, (q[1] / w) as f32, (q[2] / w) as f32)
                        })
                        .collect();
                    if rational && parametric {
                        self.warn("rational", p.at, "rational patches (Pw with w != 1) are rendered with their control points divided by w, which is not exact");
                    }
                    vars.p_at = p.vat;
                    have_p = true;
                }
                "N" | "Np" => {
                    typed(
                        matches!(d.ty, Ty::Normal | Ty::Vector | Ty::Point) && d.len == 1,
                        "normal",
                    )?;
                    let v = values_for(self, p, d, sizes)?;
                    vars.n = Some(Var {
                        class: d.class,
                        v: triples(v),
                    });
                }
                "Cs" | "Os" => {
                    typed(d.ty == Ty::Color && d.len == 1, "color")?;
                    let v = values_for(self, p, d, sizes)?;
                    let cols = triples(v);
                    if cols.iter().any(|c| c.min_element() < 0.0)
                        || (p.name == "Os" && cols.iter().any(|c| c.max_element() > 1.0))
                    {
                        return Err(self.err(
                            p.vat,
                            format!(
                                "\"{}\" components must be >= 0 (and opacities at most 1)",
                                p.name
                            ),
                        ));
                    }
                    let var = Some(Var {
                        class: d.class,
                        v: cols,
                    });
                    if p.name == "Cs" {
                        vars.cs = var;
                    } else {
                        vars.os = var;
                    }
                }
                "s" | "t" => {
                    typed(d.ty == Ty::Float && d.len == 1, "float")?;
                    let v = values_for(self, p, d, sizes)?;
                    let var = Some(Var {
                        class: d.class,
                        v: v.iter().map(|&x| x as f32).collect(),
                    });
                    if p.name == "s" {
                        s = var;
                    } else {
                        t = var;
                    }
                }
                "st" => {
                    typed(d.ty == Ty::Float && d.len == 2, "float[2]")?;
                    let v = values_for(self, p, d, sizes)?;
                    vars.st = Some(Var {
                        class: d.class,
                        v: v.chunks_exact(2)
                            .map(|q| Vec2::new(q[0] as f32, q[1] as f32))
                            .collect(),
                    });
                }
                "Pz" => {
                    return Err(
                        self.err(p.at, "\"Pz\" (height fields) is not supported; give \"P\"")
                    );
                }
                other => {
                    // Checked like any other, then unused.
                    let _ = values_for(self, p, d, sizes)?;
                    self.warn(
                        &format!("var-{other}"),
                        p.at,
                        format!(
                            "primitive variable \"{other}\" is not used by the shaders (ignored)"
                        ),
                    );
                }
            }
        }
        if !have_p {
            return Err(self.err(c.at, format!("{} needs \"P\"", c.name)));
        }
        if vars.p.iter().any(|p| !p.is_finite()) {
            return Err(self.err(vars.p_at, "positions must be finite (as 32-bit floats)"));
        }
        // s and t given apart: combine (a missing one is 0, or v for patches).
        if vars.st.is_none() && (s.is_some() || t.is_some()) {
            let class = s.as_ref().or(t.as_ref()).expect("one is set").class;
            let len = s.as_ref().or(t.as_ref()).expect("one is set").v.len();
            let same = s.as_ref().map_or(true, |x| x.class == class)
                && t.as_ref().map_or(true, |x| x.class == class);
            if !same {
                return Err(self.err(c.at, "\"s\" and \"t\" must have the same class"));
            }
            let get = |x: &Option<Var<f32>>, k: usize| x.as_ref().map_or(0.0, |x| x.v[k]);
            vars.st = Some(Var {
                class,
                v: (0..len)
                    .map(|k| Vec2::new(get(&s, k), get(&t, k)))
                    .collect(),
            });
        }
        Ok(vars)
    }

    /// Polygons (each a list of loops of vertex indices, the first the outline) as
    /// one world-space triangle mesh. `general`: loops may be concave and have holes
    /// (ear clipping); otherwise each is convex and fanned.
    fn polygons(
        &mut self,
        c: &Call,
        polys: &[Vec<Vec<usize>>],
        vars: &Vars,
        general: bool,
    ) -> Result<()> {
        let m = self.attrs.ctm;
        let flip = self.reversed();
        let welded = [
            vars.n.as_ref().map(|v| v.welded()),
            vars.cs.as_ref().map(|v| v.welded()),
            vars.os.as_ref().map(|v| v.welded()),
            vars.st.as_ref().map(|v| v.welded()),
        ]
        .iter()
        .all(|w| w.unwrap_or(true))
            && vars.n.as_ref().map_or(true, |n| n.class != Class::Constant);
        let nfaces = polys.len();
        let color = Vars::uniform_color(&vars.cs, nfaces);
        let opacity = Vars::uniform_color(&vars.os, nfaces);
        let per_vertex_color =
            |v: &Option<Var<Vec3>>| v.is_some() && Vars::uniform_color(v, nfaces).is_none();
        let mut mesh = TriangleMesh::default();
        let nm = m.inverse().transpose();
        let world_n = |n: Vec3| {
            nm.transform_vector3(n.as_dvec3())
                .as_vec3()
                .normalize_or_zero()
        };
        let mut corner = 0usize;
        let mut tris: Vec<[usize; 3]> = Vec::new();
        for (fi, loops) in polys.iter().enumerate() {
            let flat: Vec<usize> = loops.iter().flatten().copied().collect();
            tris.clear();
            if general {
                self.ear_clip(c, loops, &vars.p, &mut tris)?;
            } else {
                for k in 1..flat.len() - 1 {
                    tris.push([0, k, k + 1]);
                }
            }
            // Vertex of each corner of this face.
            let base = mesh.positions.len() as u32;
            if !welded {
                for (k, &vid) in flat.iter().enumerate() {
                    let pos = *vars.p.get(vid).ok_or_else(|| {
                        self.err(
                            vars.p_at,
                            format!(
                                "vertex index {vid} beyond the {} points given",
                                vars.p.len()
                            ),
                        )
                    })?;
                    mesh.positions
                        .push(m.transform_point3(pos.as_dvec3()).as_vec3());
                    let ck = corner + k;
                    if let Some(n) = &vars.n {
                        mesh.normals
                            .get_or_insert_with(Vec::new)
                            .push(world_n(n.at(vid, fi, ck)));
                    }
                    if per_vertex_color(&vars.cs) {
                        mesh.colors
                            .get_or_insert_with(Vec::new)
                            .push(vars.cs.as_ref().expect("set").at(vid, fi, ck));
                    }
                    if per_vertex_color(&vars.os) {
                        mesh.opacities
                            .get_or_insert_with(Vec::new)
                            .push(vars.os.as_ref().expect("set").at(vid, fi, ck));
                    }
                    if let Some(st) = &vars.st {
                        mesh.uvs
                            .get_or_insert_with(Vec::new)
                            .push(st.at(vid, fi, ck));
                    }
                }
            }
            for t in &tris {
                let [a, b, cc] = if flip { [t[0], t[2], t[1]] } else { *t };
                let idx = if welded {
                    [flat[a] as u32, flat[b] as u32, flat[cc] as u32]
                } else {
                    [base + a as u32, base + b as u32, base + cc as u32]
                };
                mesh.indices.push(idx);
            }
            corner += flat.len();
        }
        if welded {
            mesh.positions = vars
                .p
                .iter()
                .map(|p| m.transform_point3(p.as_dvec3()).as_vec3())
                .collect();
            let n = vars.p.len();
            if let Some(nv) = &vars.n {
                mesh.normals = Some((0..n).map(|i| world_n(nv.at(i, 0, i))).collect());
            }
            if per_vertex_color(&vars.cs) {
                let v = vars.cs.as_ref().expect("set");
                mesh.colors = Some((0..n).map(|i| v.at(i, 0, i)).collect());
            }
            if per_vertex_color(&vars.os) {
                let v = vars.os.as_ref().expect("set");
                mesh.opacities = Some((0..n).map(|i| v.at(i, 0, i)).collect());
            }
            if let Some(st) = &vars.st {
                mesh.uvs = Some((0..n).map(|i| st.at(i, 0, i)).collect());
            }
            if let Some(&bad) = mesh.indices.iter().flatten().find(|&&i| i as usize >= n) {
                return Err(self.err(
                    vars.p_at,
                    format!("vertex index {bad} beyond the {n} points given"),
                ));
            }
        }
        if mesh.positions.iter().any(|p| !p.is_finite()) {
            return Err(self.err(
                vars.p_at,
                "positions are not finite in world space (32-bit floats)",
            ));
        }
        if mesh.indices.is_empty() {
            return Ok(());
        }
        let material = self.material(color, opacity)?;
        let what = c.name.to_ascii_lowercase();
        self.add_object(Shape::Mesh(mesh), material, &what);
        Ok(())
    }

    /// Triangulates a polygon with holes (loops of indices into `p`) by ear
    /// clipping in its plane; the triangles index the polygon's corners in loop
    /// order. Degenerate (zero-area) polygons give no triangles.
    fn ear_clip(
        &mut self,
        c: &Call,
        loops: &[Vec<usize>],
        p: &[Vec3],
        out: &mut Vec<[usize; 3]>,
    ) -> Result<()> {
        let flat: Vec<usize> = loops.iter().flatten().copied().collect();
        let pts: Vec<Vec3> = flat
            .iter()
            .map(|&i| {
                p.get(i).copied().ok_or_else(|| {
                    self.err(
                        c.at,
                        format!("vertex index {i} beyond the {} points given", p.len()),
                    )
                })
            })
            .collect::<Result<_>>()?;
        // Newell's normal of the outline picks the plane to project onto.
        let outline = &pts[..loops[0].len()];
        let mut n = Vec3::ZERO;
        for k in 0..outline.len() {
            let (a, b) = (outline[k], outline[(k + 1) % outline.len()]);
            n += Vec3::new(
                (a.y - b.y) * (a.z + b.z),
                (a.z - b.z) * (a.x + b.x),
                (a.x - b.x) * (a.y + b.y),
            );
        }
        if n.length_squared() == 0.0 || !n.is_finite() {
            return Ok(());
        }
        let ax = n.abs();
        let (i, j) = if ax.z >= ax.x && ax.z >= ax.y {
            (0, 1)
        } else if ax.x >= ax.y {
            (1, 2)
        } else {
            (2, 0)
        };
        let mut coords = Vec::with_capacity(2 * pts.len());
        for q in &pts {
            coords.push(f64::from(q[i]));
            coords.push(f64::from(q[j]));
        }
        let mut holes = Vec::new();
        let mut start = 0;
        for l in &loops[..loops.len() - 1] {
            start += l.len();
            holes.push(start);
        }
        let idx = earcutr::earcut(&coords, &holes, 2).map_err(|e| {
            self.err(
                c.at,
                format!("{}: cannot triangulate the polygon ({e:?})", c.name),
            )
        })?;
        // earcut's winding is its own: turn each triangle to the outline's.
        for t in idx.chunks_exact(3) {
            let (a, b, d) = (pts[t[0]], pts[t[1]], pts[t[2]]);
            if (b - a).cross(d - a).dot(n) < 0.0 {
                out.push([t[0], t[2], t[1]]);
            } else {
                out.push([t[0], t[1], t[2]]);
            }
        }
        Ok(())
    }

    /// World-space patches with the current attributes.
    fn patches(&mut self, _c: &Call, patches: Vec<BezierPatch>, vars: &Vars) -> Result<()> {
        let n = patches.len();
        let color = Vars::uniform_color(&vars.cs, n);
        let opacity = Vars::uniform_color(&vars.os, n);
        for (what, v) in [("Cs", &vars.cs), ("Os", &vars.os)] {
            if v.is_some() && Vars::uniform_color(v, n).is_none() {
                self.warn(&format!("patchvar{what}"), vars.p_at, format!("\"{what}\" varying over a patch is not supported: the patch takes its attribute {what}"));
            }
        }
        if vars.st.is_some() || vars.n.is_some() {
            self.warn("patchst", vars.p_at, "\"N\", \"s\", \"t\" and \"st\" on patches are not supported: patches use their own normal and (s, t) from TextureCoordinates");
        }
        let m = self.attrs.ctm.as_mat4();
        let patches: Vec<BezierPatch> = patches.iter().map(|p| p.transform(&m)).collect();
        if patches.iter().any(|p| p.cp.iter().any(|q| !q.is_finite())) {
            return Err(self.err(
                vars.p_at,
                "control points are not finite in world space (32-bit floats)",
            ));
        }
        let material = self.material(color, opacity)?;
        self.add_object(Shape::Patches(patches), material, "patch");
        Ok(())
    }

    fn quadric(&mut self, c: &Call, a: &mut Args, allowed: bool) -> Result<()> {
        let at = a.here();
        let deg = |x: f64| x.to_radians();
        let (kind, thetamax) = match c.name.as_str() {
            "Sphere" => {
                let v = at!(self, a.nums(4, "radius zmin zmax thetamax"));
                let r = v[0];
                if r.is_nan() || r <= 0.0 {
                    return Err(self.err(at, format!("Sphere: radius must be > 0, got {r}")));
                }
                let ph = |z: f64| (z / r).clamp(-1.0, 1.0).asin();
                let (p0, p1) = (ph(v[1].min(v[2])), ph(v[1].max(v[2])));
                (
                    QuadricKind::Sphere {
                        radius: r,
                        phimin: p0,
                        phimax: p1,
                    },
                    deg(v[3]),
                )
            }
            "Cylinder" => {
                let v = at!(self, a.nums(4, "radius zmin zmax thetamax"));
                (
                    QuadricKind::Cylinder {
                        radius: v[0],
                        zmin: v[1],
                        zmax: v[2],
                    },
                    deg(v[3]),
                )
            }
            "Cone" => {
                let v = at!(self, a.nums(3, "height radius thetamax"));
                (
                    QuadricKind::Cone {
                        height: v[0],
                        radius: v[1],
                    },
                    deg(v[2]),
                )
            }
            "Disk" => {
                let v = at!(self, a.nums(3, "height radius thetamax"));
                (
                    QuadricKind::Disk {
                        height: v[0],
                        radius: v[1],
                    },
                    deg(v[2]),
                )
            }
            "Paraboloid" => {
                let v = at!(self, a.nums(4, "rmax zmin zmax thetamax"));
                (
                    QuadricKind::Paraboloid {
                        rmax: v[0],
                        zmin: v[1],
                        zmax: v[2],
                    },
                    deg(v[3]),
                )
            }
            "Hyperboloid" => {
                let v = if a.next_is_num()
                    && matches!(
                        c.args.first().map(|x| &x.v),
                        Some(super::parser::ArgVal::Nums(_))
                    ) {
                    // Hyperboloid [x1 y1 z1] [x2 y2 z2] thetamax
                    let p1 = at!(self, a.nums(3, "point1"));
                    let p2 = at!(self, a.nums(3, "point2"));
                    let t = at!(self, a.num("thetamax"));
                    [p1, p2, vec![t]].concat()
                } else {
                    at!(self, a.nums(7, "x1 y1 z1 x2 y2 z2 thetamax"))
                };
                (
                    QuadricKind::Hyperboloid {
                        p1: glam::DVec3::new(v[0], v[1], v[2]),
                        p2: glam::DVec3::new(v[3], v[4], v[5]),
                    },
                    deg(v[6]),
                )
            }
            "Torus" => {
                let v = at!(
                    self,
                    a.nums(5, "majorradius minorradius phimin phimax thetamax")
                );
                (
                    QuadricKind::Torus {
                        major: v[0],
                        minor: v[1],
                        phimin: deg(v[2]),
                        phimax: deg(v[3]),
                    },
                    deg(v[4]),
                )
            }
            _ => unreachable!("dispatched by name"),
        };
        let q = Quadric { kind, thetamax };
        q.validate()
            .map_err(|m| self.err(at, format!("{}: {m}", c.name)))?;
        let params = at!(self, a.params());
        let sizes = Sizes {
            uniform: 1,
            varying: 4,
            vertex: 4,
            facevarying: 4,
        };
        // Quadrics take no P; read the other variables.
        let mut vars = Vars::default();
        for p in &params {
            let d = self.decl(p)?;
            let v = values_for(self, p, d, sizes)?;
            match (p.name.as_str(), d.ty) {
                ("Cs" | "Os", Ty::Color) => {
                    let var = Some(Var {
                        class: d.class,
                        v: triples(v),
                    });
                    if p.name == "Cs" {
                        vars.cs = var;
                    } else {
                        vars.os = var;
                    }
                }
                (other, _) => self.warn(
                    &format!("qvar-{other}"),
                    p.at,
                    format!(
                        "primitive variable \"{other}\" on a quadric is not supported (ignored)"
                    ),
                ),
            }
        }
        let color = Vars::uniform_color(&vars.cs, 1);
        let opacity = Vars::uniform_color(&vars.os, 1);
        for (what, v) in [("Cs", &vars.cs), ("Os", &vars.os)] {
            if v.is_some() && Vars::uniform_color(v, 1).is_none() {
                self.warn(&format!("qvarying{what}"), c.at, format!("\"{what}\" varying over a quadric is not supported: it takes its attribute {what}"));
            }
        }
        if !allowed {
            return Ok(());
        }
        if !self.attrs.ctm.is_finite() {
            return Err(self.err(c.at, "the current transformation is not finite"));
        }
        let material = self.material(color, opacity)?;
        let what = c.name.to_ascii_lowercase();
        self.add_object(Shape::Quadric(q), material, &what);
        Ok(())
    }
}
