//! Shade trees end to end: a user's graph equal to the library's plastic renders the
//! same image in every hider; work a scene does not need is skipped (no lights for a
//! constant scene, a spot light aimed away skipped for every chunk, dead nodes
//! removed); and a node type registered from Rust renders from a scene file.

mod common;

use std::sync::Arc;

use common::*;
use scanrender::scene::HiderKind;
use scanrender::shading::eval::Arg;
use scanrender::shading::{NodeKernel, NodeRegistry, PortSpec, ShaderType, Value};
use scanrender::sink::MemorySink;
use scanrender::{render, RenderOptions, Scene, Stats};

const HIDERS: [HiderKind; 3] = [HiderKind::Scanline, HiderKind::Reference, HiderKind::Reyes];

/// A small scene: the low-resolution bunny under a key, a fill and an ambient light,
/// with `material` (named "m") and `extra` tables.
fn bunny(material: &str, extra: &str) -> String {
    let obj = root().join("scenes/data/bunny-lowres.obj");
    format!(
        r#"[image]
width = 72
height = 64
samples = 4
[camera]
eye = [0.0, 0.1, 0.42]
look_at = [0.0, 0.1, 0.0]
fov_y = 30.0
near = 0.01
[[light]]
type = "ambient"
intensity = 0.1
[[light]]
type = "distant"
direction = [-0.5, -1.0, -0.8]
[[light]]
type = "distant"
direction = [1.0, 0.2, -0.5]
color = [0.6, 0.7, 1.0]
intensity = 0.4
{material}
[[object]]
type = "mesh"
file = "{}"
material = "m"
transform = [{{ scale = [1.6, 1.6, 1.6] }}, {{ translate = [0.02, -0.04, 0.0] }}]
{extra}
"#,
        obj.display()
    )
}

fn run(text: &str, hider: HiderKind) -> (MemorySink, Stats) {
    let mut s = Scene::from_toml_str(&root().join("t.toml"), text).unwrap();
    s.render.hider = hider;
    let mut sink = MemorySink::default();
    let stats = render(&s, &RenderOptions::default(), &mut sink).unwrap();
    (sink, stats)
}

/// plastic.toml's graph written out inline (nodes in another order, other names).
const USER_PLASTIC: &str = r#"[[material]]
name = "m"
color = [0.8, 0.6, 0.4]
output = "result"

[material.nodes]
result  = { type = "surface", Ci = "premult", Oi = "Os" }
premult = { type = "mul", a = "Os", b = "total" }
total   = { type = "add", a = "base", b = "shine" }
shine   = { type = "mul", a = "sc", b = "hl" }
sc      = { type = "mul", a = [1, 1, 1], b = 0.3 }
hl      = { type = "specular", N = "nf", V = "toeye", roughness = 0.2 }
toeye   = { type = "neg", a = "inorm" }
inorm   = { type = "normalize", v = "I" }
base    = { type = "mul", a = "Cs", b = "light" }
light   = { type = "add", a = "ka", b = "kd" }
ka      = { type = "mul", a = 1.0, b = "amb" }
kd      = { type = "mul", a = 0.9, b = "dif" }
amb     = { type = "ambient" }
dif     = { type = "diffuse", N = "nf" }
nf      = { type = "faceforward", N = "nn", I = "I" }
nn      = { type = "normalize", v = "N" }
"#;

const LIB_PLASTIC: &str = r#"[[material]]
name = "m"
shader = "plastic"
color = [0.8, 0.6, 0.4]
Kd = 0.9
Ks = 0.3
roughness = 0.2
"#;

#[test]
fn a_user_graph_equal_to_plastic_renders_the_same_image_in_every_hider() {
    for h in HIDERS {
        let (a, _) = run(&bunny(USER_PLASTIC, ""), h);
        let (b, sb) = run(&bunny(LIB_PLASTIC, ""), h);
        let mut max = 0f32;
        for (p, q) in a.rgba.iter().zip(&b.rgba) {
            for k in 0..4 {
                max = max.max((p[k] - q[k]).abs());
            }
        }
        let lit = b.rgba.iter().filter(|p| p[3] > 0.0).count();
        println!("{h:?}: max difference {max:e} over {lit} covered pixels");
        assert!(lit > 800, "the bunny is in view");
        assert!(max <= 1e-6, "{h:?}: {max}");
        assert!(sb.points_shaded > 0);
    }
}

#[test]
fn a_constant_scene_evaluates_no_light() {
    let m = "[[material]]\nname = \"m\"\nshader = \"constant\"\ncolor = [1, 0.5, 0.2]";
    for h in HIDERS {
        let (sink, st) = run(&bunny(m, ""), h);
        assert!(sink.rgba.iter().any(|p| p[3] > 0.0));
        println!(
            "{h:?}: {} points shaded, {} light evaluations, {} skipped",
            st.points_shaded,
            st.shading.lights_evaluated(),
            st.shading.lights_skipped()
        );
        assert!(st.points_shaded > 0);
        assert_eq!(st.shading.lights_evaluated(), 0, "{h:?}");
        assert_eq!(st.shading.lights_skipped(), 0, "{h:?}");
    }
}

#[test]
fn a_spot_light_aimed_away_is_skipped_for_every_chunk() {
    let spot = r#"[[light]]
name = "away"
type = "spot"
position = [0.0, 0.5, 0.5]
direction = [0.0, 1.0, 0.2]
cone_deg = 25.0
intensity = 5.0
"#;
    for h in HIDERS {
        let (with, st) = run(&bunny(LIB_PLASTIC, spot), h);
        let (without, _) = run(&bunny(LIB_PLASTIC, ""), h);
        let away = st
            .shading
            .lights
            .iter()
            .find(|l| l.name.starts_with("away"))
            .expect("the spot is counted");
        println!(
            "{h:?}: spot evaluated {} skipped {}",
            away.evaluated, away.skipped
        );
        assert_eq!(away.evaluated, 0, "{h:?}");
        assert!(away.skipped > 0, "{h:?}");
        // The other lights are evaluated for each of those chunks.
        let dist = st
            .shading
            .lights
            .iter()
            .find(|l| l.name.starts_with("light1"))
            .unwrap();
        assert_eq!(dist.evaluated, away.skipped);
        assert_eq!(with.rgba, without.rgba, "{h:?}: the spot adds nothing");
    }
}

#[test]
fn dead_nodes_are_removed_and_counted() {
    let m = r#"[[material]]
name = "m"
output = "out"
[material.nodes]
unused = { type = "turbulence", P = "P", octaves = 4 }
also   = { type = "mul", a = "unused", b = 3 }
c      = { type = "mul", a = "Os", b = "Cs" }
out    = { type = "surface", Ci = "c", Oi = "Os" }
"#;
    let s = Scene::from_toml_str(&root().join("t.toml"), &bunny(m, "")).unwrap();
    let p = &s.materials[0].surface;
    assert_eq!(p.stats.nodes, 3);
    assert_eq!(p.stats.nodes_dead, 2);
    assert!(
        p.instrs
            .iter()
            .all(|i| !i.op.name().starts_with("turbulence")),
        "{}",
        p.listing()
    );
    // One instruction is left to run per point: Os·Cs.
    assert_eq!(p.instrs.len(), 1, "{}", p.listing());
    // --stats reports it.
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "s.toml", &bunny(m, ""));
    let o = render_cli(&scene, &dir.path().join("o.png"), &["--stats", "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("2 dead"), "{err}");
}

/// A node type from Rust: stripes along world x, `1` where ⌊x / width⌋ is even.
struct Stripes;

impl NodeKernel for Stripes {
    fn name(&self) -> &str {
        "stripes"
    }
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new("P", ShaderType::Point, None),
            PortSpec::new("width", ShaderType::Float, Some(Value::Float(0.02))),
        ]
    }
    fn output(&self) -> ShaderType {
        ShaderType::Float
    }
    fn eval(&self, args: &[Arg<'_>], out: &mut [&mut [f32]]) {
        let (p, w) = (&args[0], &args[1]);
        for (i, o) in out[0].iter_mut().enumerate() {
            let k = (p.at(0, i) / w.at(0, i)).floor() as i64;
            *o = if k.rem_euclid(2) == 0 { 1.0 } else { 0.0 };
        }
    }
}

#[test]
fn a_node_type_registered_from_rust_renders_from_a_scene_file() {
    let m = r#"[[material]]
name = "m"
output = "out"
[material.nodes]
band = { type = "stripes", P = "P", width = 0.015 }
col  = { type = "mix", a = [0, 0, 1], b = [1, 1, 0], t = "band" }
out  = { type = "surface", Ci = "col", Oi = [1, 1, 1] }
"#;
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s.toml", &bunny(m, ""));
    // Without the registration the node type is unknown.
    let e = Scene::load(&path).unwrap_err().to_string();
    assert!(e.contains("unknown node type \"stripes\""), "{e}");
    let mut reg = NodeRegistry::new();
    reg.register(Arc::new(Stripes)).unwrap();
    assert!(reg.register(Arc::new(Stripes)).is_err(), "names are unique");
    let scene = Scene::load_with(&path, &reg).unwrap();
    for h in HIDERS {
        let mut s = scene.clone();
        s.render.hider = h;
        let mut sink = MemorySink::default();
        render(&s, &RenderOptions::default(), &mut sink).unwrap();
        // (Reyes interpolates vertex colours across micropolygons, so stripes blend.)
        let yellow = sink
            .rgba
            .iter()
            .filter(|p| p[3] > 0.99 && p[0] > p[2] + 0.5)
            .count();
        let blue = sink
            .rgba
            .iter()
            .filter(|p| p[3] > 0.99 && p[2] > p[0] + 0.5)
            .count();
        println!("{h:?}: {yellow} yellow, {blue} blue pixels");
        assert!(yellow > 150 && blue > 150, "{h:?}: {yellow} {blue}");
    }
}
