#![no_main]
//! The shade-tree compiler: any shader file text parses and compiles to a program or
//! fails with an input error at a line; a compiled surface shader then runs over a
//! small batch and gives finite colours.
use libfuzzer_sys::fuzz_target;
use scanrender::shading::compile::compile;
use scanrender::shading::graph::parse_graph_file;
use scanrender::shading::{
    shade, Global, Light, Material, NodeRegistry, ShadeOut, ShadeScratch, ShaderKind, ShadingBatch,
    ShadingContext, ShadingStats,
};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = std::path::Path::new("f.toml");
    let graph = match parse_graph_file(path, text) {
        Ok(g) => g,
        Err(e) => {
            assert!(matches!(e, scanrender::Error::Input { .. }), "{e}");
            return;
        }
    };
    let prog = match compile(&graph, &[], &NodeRegistry::default()) {
        Ok(p) => p,
        Err(e) => {
            assert!(matches!(e, scanrender::Error::Input { .. }), "{e}");
            return;
        }
    };
    if prog.kind != ShaderKind::Surface {
        return;
    }
    let mat = Material {
        surface: std::sync::Arc::new(prog),
        ..Material::default_named("m")
    };
    let lights = [
        Light::ambient(glam::Vec3::ONE, 0.2),
        Light::distant(glam::Vec3::new(0.3, -1.0, -0.5), glam::Vec3::ONE, 1.0),
    ];
    let ctx = ShadingContext {
        lights: &lights,
        atmosphere: None,
        eye: glam::Vec3::new(0.0, 0.0, 5.0),
        world_to_camera: glam::Mat4::IDENTITY,
        bump_displacement: true,
        origin: glam::Vec3::ZERO,
        shadows: None,
    };
    let mut b = ShadingBatch::default();
    b.begin(ctx.needs(&mat), 3);
    for i in 0..3 {
        let f = i as f32;
        for g in Global::ALL {
            if b.has(g) && scanrender::shading::batch::HIDER_GLOBALS.contains(&g) {
                if g.lanes() == 3 {
                    b.set(g, i, glam::Vec3::new(0.1 * f, 1.0 - f, 0.5).normalize());
                } else {
                    b.set1(g, i, 0.25 * f);
                }
            }
        }
    }
    let mut out = ShadeOut::default();
    shade(
        &ctx,
        &mat,
        &b,
        &mut out,
        &mut ShadeScratch::default(),
        &mut ShadingStats::default(),
    );
    assert!(out.ci.iter().chain(&out.oi).all(|c| c.is_finite()));
});
