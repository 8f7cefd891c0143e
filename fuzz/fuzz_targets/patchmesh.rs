//! RenderMan PatchMesh: the grid expansion on arbitrary sizes, bases, wraps and
//! control points (any f32 bits, NaN and infinities included), then the same mesh
//! as a TOML `patchmesh` object through the scene parser.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scanrender::geometry::bicubic::Basis;
use scanrender_fuzz::scene_path;

const BASES: [&str; 4] = ["bezier", "b-spline", "catmull-rom", "hermite"];

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let nu = 1 + usize::from(data[0] % 16);
    let nv = 1 + usize::from(data[1] % 16);
    let (ub, vb) = (
        BASES[usize::from(data[2] & 3)],
        BASES[usize::from(data[2] >> 2 & 3)],
    );
    let (uwrap, vwrap) = (data[2] & 16 != 0, data[2] & 32 != 0);
    // A point count off by a little now and then, to reach the count errors.
    let n = (nu * nv)
        .saturating_add(usize::from(data[2] >> 6))
        .saturating_sub(1);
    let pts: Vec<glam::Vec3> = data[3..]
        .chunks_exact(12)
        .take(n)
        .map(|c| {
            let f = |k: usize| f32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
            glam::Vec3::new(f(0), f(4), f(8))
        })
        .collect();
    let (bu, bv) = (Basis::by_name(ub).unwrap(), Basis::by_name(vb).unwrap());
    let _ = scanrender::geometry::patchmesh::patch_mesh(&pts, nu, nv, &bu, &bv, uwrap, vwrap);
    // The same through the scene file.
    let points: Vec<String> = pts
        .iter()
        .map(|p| format!("[{:e}, {:e}, {:e}]", p.x, p.y, p.z).replace("NaN", "nan"))
        .collect();
    let text = format!(
        "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n[[object]]\ntype = \"patchmesh\"\n\
         nu = {nu}\nnv = {nv}\nbasis = [\"{ub}\", \"{vb}\"]\nuwrap = {uwrap}\nvwrap = {vwrap}\n\
         points = [{}]\n",
        points.join(", ")
    );
    let _ = scanrender::Scene::from_toml_str(&scene_path(), &text);
});
