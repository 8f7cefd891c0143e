//! Shade-tree nodes against closed forms (Foley ch. 16), each to 1e-5: Lambert,
//! Phong and Blinn peaks and half-widths, Warn's spotlight (cone, exponent, flaps),
//! Foley's attenuation (Eq. 16.8), depth cueing (Eq. 16.11–16.12), faceforward,
//! reflect and refract. The Fresnel, Beckmann and masking terms are tested where
//! they are defined (src/shading/brdf.rs).

use std::path::Path;
use std::sync::Arc;

use glam::{Mat4, Vec3};
use scanrender::shading::compile::compile;
use scanrender::shading::graph::parse_graph_file;
use scanrender::shading::{
    param, shade, Global, Light, Material, NodeRegistry, ShadeOut, ShadeScratch, ShadingBatch,
    ShadingContext, ShadingStats,
};

const EPS: f32 = 1e-5;

/// A surface material from graph text.
fn material(text: &str) -> Material {
    let g = parse_graph_file(Path::new("test.toml"), text).unwrap();
    let p = compile(&g, &[], &NodeRegistry::default()).unwrap();
    Material {
        surface: Arc::new(p),
        ..Material::default_named("m")
    }
}

/// Shades points (P, N) seen from `eye` with `lights`; returns Ci.
fn shade_points(mat: &Material, lights: &[Light], eye: Vec3, pts: &[(Vec3, Vec3)]) -> Vec<Vec3> {
    shade_with(mat, lights, None, eye, pts)
}

fn shade_with(
    mat: &Material,
    lights: &[Light],
    atmosphere: Option<&scanrender::shading::Program>,
    eye: Vec3,
    pts: &[(Vec3, Vec3)],
) -> Vec<Vec3> {
    let ctx = ShadingContext {
        lights,
        atmosphere,
        eye,
        // RenderMan camera space: looking down +z from the eye.
        world_to_camera: Mat4::look_at_lh(eye, eye + Vec3::Z, Vec3::Y),
        bump_displacement: true,
        shadows: None,
    };
    let mut b = ShadingBatch::default();
    b.begin(ctx.needs(mat), pts.len());
    for (i, &(p, n)) in pts.iter().enumerate() {
        for (g, v) in [(Global::P, p), (Global::N, n), (Global::Ng, n)] {
            if b.has(g) {
                b.set(g, i, v);
            }
        }
    }
    let mut out = ShadeOut::default();
    shade(
        &ctx,
        mat,
        &b,
        &mut out,
        &mut ShadeScratch::default(),
        &mut ShadingStats::default(),
    );
    out.ci
}

fn unit_at(deg: f32) -> Vec3 {
    let a = deg.to_radians();
    Vec3::new(a.sin(), 0.0, a.cos())
}

#[test]
fn lambert_follows_the_cosine_law() {
    let m = Material::from_library("m", "matte", &[param("Ka", 0.0), param("Kd", 1.0)]).unwrap();
    let lights = [Light::distant(Vec3::new(0.0, 0.0, -1.0), Vec3::ONE, 1.0)];
    for deg in [0.0f32, 30.0, 45.0, 60.0, 89.0] {
        let c = shade_points(
            &m,
            &lights,
            Vec3::new(0.0, 0.0, 10.0),
            &[(Vec3::ZERO, unit_at(deg))],
        );
        let want = deg.to_radians().cos();
        assert!((c[0].x - want).abs() < EPS, "{deg}°: {} vs {want}", c[0].x);
    }
    // Behind the surface: nothing (the normal is turned to the eye first).
    let c = shade_points(
        &m,
        &lights,
        Vec3::new(0.0, 0.0, -10.0),
        &[(Vec3::ZERO, Vec3::Z)],
    );
    assert!(c[0].x.abs() < EPS);
}

/// A light from `dir_to_light` (unit), the eye along `view` (unit) from the origin:
/// the highlight term alone.
fn highlight(shader: &str, n: f32, to_light: Vec3, view: Vec3) -> f32 {
    let m = Material::from_library(
        "h",
        shader,
        &[
            param("ka", 0.0),
            param("kd", 0.0),
            param("ks", 1.0),
            param("exponent", n),
        ],
    )
    .unwrap();
    let lights = [Light::distant(-to_light, Vec3::ONE, 1.0)];
    shade_points(&m, &lights, view * 5.0, &[(Vec3::ZERO, Vec3::Z)])[0].x
}

#[test]
fn phong_peak_and_half_width() {
    for n in [10.0f32, 50.0] {
        // Light at 30° on one side, eye at the mirror angle: (R·V)^n = 1.
        let l = unit_at(30.0);
        let v = Vec3::new(-l.x, 0.0, l.z);
        assert!((highlight("phong", n, l, v) - 1.0).abs() < EPS);
        // Off the mirror direction by α with cos^n α = ½: half the peak.
        let alpha = 0.5f32.powf(1.0 / n).acos().to_degrees();
        let v = unit_at(-30.0 + alpha);
        let h = highlight("phong", n, l, v);
        assert!((h - 0.5).abs() < EPS, "n {n}: {h}");
    }
}

#[test]
fn blinn_peak_and_half_width() {
    for n in [10.0f32, 50.0] {
        let l = unit_at(40.0);
        let v = unit_at(-40.0);
        assert!((highlight("blinn", n, l, v) - 1.0).abs() < EPS);
        // Turning the eye by 2β turns H by β: (N·H)^n = ½ at cos^n β = ½.
        let beta = 0.5f32.powf(1.0 / n).acos().to_degrees();
        let v = unit_at(-40.0 + 2.0 * beta);
        let h = highlight("blinn", n, l, v);
        assert!((h - 0.5).abs() < EPS, "n {n}: {h}");
    }
}

/// A diffuse probe: Σ Cl·(N·L) with N facing the light, i.e. |Cl|.
fn probe() -> Material {
    material(
        r#"
kind = "surface"
output = "out"
[nodes]
d   = { type = "diffuse", N = "N" }
out = { type = "surface", Ci = "d", Oi = [1, 1, 1] }
"#,
    )
}

fn lit_by(light: &Light, p: Vec3, n: Vec3) -> f32 {
    shade_points(&probe(), std::slice::from_ref(light), p + n, &[(p, n)])[0].x
}

#[test]
fn warn_spotlight_cone_exponent_and_flaps() {
    let spot = |flaps: bool| {
        let mut ps = vec![
            param("position", Vec3::new(0.0, 0.0, 4.0)),
            param("direction", Vec3::new(0.0, 0.0, -1.0)),
            param("exponent", 3.0),
            param("cone_deg", 30.0),
        ];
        if flaps {
            ps.push(param("flaps_min", Vec3::new(-0.5, -10.0, -10.0)));
            ps.push(param("flaps_max", Vec3::new(10.0, 10.0, 10.0)));
        }
        Light::from_library("s", "spot", &ps).unwrap()
    };
    let s = spot(false);
    // On the axis: full intensity.
    assert!((lit_by(&s, Vec3::ZERO, Vec3::Z) - 1.0).abs() < EPS);
    // 20° off axis, normal facing the light: cos^3 20°.
    let x = 4.0 * 20f32.to_radians().tan();
    let p = Vec3::new(x, 0.0, 0.0);
    let n = (Vec3::new(0.0, 0.0, 4.0) - p).normalize();
    let want = 20f32.to_radians().cos().powi(3);
    assert!((lit_by(&s, p, n) - want).abs() < EPS);
    // Outside the 30° cone: cut off.
    let x = 4.0 * 31f32.to_radians().tan();
    let p = Vec3::new(x, 0.0, 0.0);
    let n = (Vec3::new(0.0, 0.0, 4.0) - p).normalize();
    assert_eq!(lit_by(&s, p, n), 0.0);
    // Flaps cut x < −0.5 only.
    let f = spot(true);
    let p = Vec3::new(-1.0, 0.0, 0.0);
    let n = (Vec3::new(0.0, 0.0, 4.0) - p).normalize();
    assert!(lit_by(&s, p, n) > 0.5);
    assert_eq!(lit_by(&f, p, n), 0.0);
    let p = Vec3::new(1.0, 0.0, 0.0);
    let n = (Vec3::new(0.0, 0.0, 4.0) - p).normalize();
    assert!((lit_by(&f, p, n) - lit_by(&s, p, n)).abs() < EPS);
}

#[test]
fn point_light_attenuation_is_eq_16_8() {
    let (c1, c2, c3) = (0.5f32, 0.25, 0.125);
    let l = Light::point(Vec3::new(0.0, 0.0, 0.0), Vec3::ONE, 3.0, [c1, c2, c3]);
    for d in [0.5f32, 1.0, 2.0, 7.0] {
        let p = Vec3::new(0.0, 0.0, -d);
        let got = lit_by(&l, p, Vec3::Z);
        let want = 3.0 * (1.0 / (c1 + c2 * d + c3 * d * d)).min(1.0);
        assert!(
            (got - want).abs() < EPS * want.max(1.0),
            "d {d}: {got} vs {want}"
        );
    }
    // RenderMan's pointlight: 1/d².
    let l = Light::from_library(
        "p",
        "pointlight",
        &[param("intensity", 8.0), param("from", Vec3::ZERO)],
    )
    .unwrap();
    let got = lit_by(&l, Vec3::new(0.0, 0.0, -2.0), Vec3::Z);
    assert!((got - 2.0).abs() < EPS);
}

#[test]
fn depth_cue_is_eq_16_11() {
    let m = Material::from_library("c", "constant", &[]).unwrap();
    let g = scanrender::shading::library::graph("depthcue")
        .unwrap()
        .unwrap();
    let ov = |n: &str, v: f64| scanrender::shading::Override {
        name: n.into(),
        value: scanrender::shading::Input::Num(v),
        loc: scanrender::shading::Loc {
            file: Arc::from(Path::new("t")),
            line: 1,
        },
    };
    let atm = compile(
        &g,
        &[
            ov("near", 2.0),
            ov("far", 10.0),
            ov("s_front", 0.9),
            ov("s_back", 0.2),
        ],
        &NodeRegistry::default(),
    )
    .unwrap();
    let eye = Vec3::new(0.0, 0.0, 0.0);
    for depth in [1.0f32, 2.0, 5.0, 10.0, 20.0] {
        // The camera looks down +z from the origin in this test's camera space.
        let p = Vec3::new(0.0, 0.0, depth);
        let c = shade_with(&m, &[], Some(&atm), eye, &[(p, -Vec3::Z)])[0];
        let f = ((depth - 2.0) / 8.0).clamp(0.0, 1.0);
        let s = 0.9 + (0.2 - 0.9) * f;
        assert!((c.x - s).abs() < EPS, "depth {depth}: {} vs {s}", c.x);
    }
}

/// A node's value (constant-folded at compile time): the graph's Ci is the node's
/// three components.
fn node_value(node: &str) -> Vec3 {
    let m = material(&format!(
        r#"
kind = "surface"
output = "out"
[nodes]
x   = {node}
cx  = {{ type = "comp", v = "x", index = 0 }}
cy  = {{ type = "comp", v = "x", index = 1 }}
cz  = {{ type = "comp", v = "x", index = 2 }}
col = {{ type = "color", x = "cx", y = "cy", z = "cz" }}
out = {{ type = "surface", Ci = "col", Oi = [1, 1, 1] }}
"#
    ));
    shade_points(&m, &[], Vec3::Z, &[(Vec3::ZERO, Vec3::Z)])[0]
}

#[test]
fn faceforward_reflect_refract_against_hand_values() {
    // faceforward(N, I, Nref): N turned against I.
    let v =
        node_value(r#"{ type = "faceforward", N = [0, 0, 1], I = [0, 0, 1], Nref = [0, 0, 1] }"#);
    assert!((v - Vec3::new(0.0, 0.0, -1.0)).length() < EPS);
    let v =
        node_value(r#"{ type = "faceforward", N = [0, 0, 1], I = [0, 0, -1], Nref = [0, 0, 1] }"#);
    assert!((v - Vec3::Z).length() < EPS);
    // reflect(I, N) = I − 2 (I·N) N.
    let v = node_value(r#"{ type = "reflect", I = [1, -1, 0], N = [0, 1, 0] }"#);
    assert!((v - Vec3::new(1.0, 1.0, 0.0)).length() < EPS);
    // refract: Snell at 30° into glass (eta = 1/1.5).
    let (s, c) = (30f32.to_radians().sin(), 30f32.to_radians().cos());
    let v = node_value(&format!(
        r#"{{ type = "refract", I = [{s}, 0, {}], N = [0, 0, 1], eta = {} }}"#,
        -c,
        1.0 / 1.5
    ));
    let st = s / 1.5;
    let want = Vec3::new(st, 0.0, -(1.0 - st * st).sqrt());
    assert!((v - want).length() < EPS, "{v} vs {want}");
    // Total internal reflection gives zero.
    let (s, c) = (60f32.to_radians().sin(), 60f32.to_radians().cos());
    let v = node_value(&format!(
        r#"{{ type = "refract", I = [{s}, 0, {}], N = [0, 0, 1], eta = 1.5 }}"#,
        -c
    ));
    assert!(v.length() < EPS);
}
