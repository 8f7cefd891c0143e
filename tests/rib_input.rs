//! RIB input (issue 15): every supported request parses into the scene it asks
//! for, and bad RIB is refused with `file:line:col`, exit code 2, no output file
//! and no panic. The scene images against Aqsis are in `rib_scenes.rs`.

mod common;

use common::*;
use scanrender::filter::FilterKind;
use scanrender::scene::rib::from_bytes;
use scanrender::scene::Shape;
use scanrender::shading::NodeRegistry;
use scanrender::{Error, Scene};
use std::path::Path;

fn parse(text: &str) -> Result<Scene, Error> {
    from_bytes(
        Path::new("t.rib"),
        text.as_bytes(),
        &NodeRegistry::default(),
    )
}

fn every() -> Scene {
    let path = root().join("tests/data/rib/every.rib");
    scanrender::scene::rib::load(&path, &NodeRegistry::default()).unwrap()
}

fn count(s: &Scene, f: impl Fn(&Shape) -> bool) -> usize {
    s.objects.iter().filter(|o| f(&o.shape)).count()
}

#[test]
fn every_request_is_read() {
    let s = every();
    // Options.
    assert_eq!((s.image.width, s.image.height), (64, 48));
    assert_eq!(s.image.samples, 4);
    assert_eq!(s.image.filter, FilterKind::CatmullRom);
    assert_eq!(s.image.filter_width, 3.0);
    assert_eq!(s.render.bucket_size, Some(16));
    assert_eq!(s.output.exposure, Some((1.0, 2.2)));
    assert_eq!(
        s.output.quantize.map(|q| (q.one, q.dither)),
        Some((255.0, 0.5))
    );
    assert!(s.output.alpha);
    assert_eq!(
        s.output
            .file
            .as_deref()
            .and_then(|f| f.file_name())
            .unwrap(),
        "every.png"
    );
    assert_eq!((s.camera.near, s.camera.far), (0.1, 1000.0));
    assert!(s.camera.view.unwrap().perspective);
    // Lights: ambient, distant, point, spot; the area light (a point light) is
    // turned off by `Illuminate 5 0`.
    assert_eq!(s.lights.len(), 4);
    assert!(s.atmosphere.is_some());
    // Geometry: 7 quadrics in the world, the instanced sphere; polygons and
    // patches as meshes and patches.
    assert_eq!(count(&s, |sh| matches!(sh, Shape::Quadric(_))), 8);
    assert_eq!(count(&s, |sh| matches!(sh, Shape::Mesh(_))), 4);
    assert_eq!(count(&s, |sh| matches!(sh, Shape::Patches(_))), 4);
    // Per-vertex colours reach the mesh; GeneralPolygon's triangular hole is cut
    // out of its square (ear clipping with a hole: V + 2H − 2 = 7 triangles).
    let meshes: Vec<_> = s
        .objects
        .iter()
        .filter_map(|o| match &o.shape {
            Shape::Mesh(m) => Some(m),
            _ => None,
        })
        .collect();
    assert!(meshes[0].colors.is_some());
    assert_eq!(meshes[1].indices.len(), 7);
    // Sides 1 inside the first attribute block, 2 (RenderMan's default) elsewhere.
    assert!(!s.objects[0].two_sided);
    assert!(s.objects[1].two_sided);
    // What is not rendered as asked is warned, once, with its line and column.
    for (what, line) in [
        ("AreaLightSource", 40),
        ("Matte", 51),
        ("\"bumpy\"", 53),
        ("MakeShadow", 85),
        ("NuPatch", 86),
        ("FooBar", 87),
    ] {
        let w: Vec<_> = s.warnings.iter().filter(|w| w.contains(what)).collect();
        assert_eq!(w.len(), 1, "{what}: {:?}", s.warnings);
        assert!(w[0].contains(&format!("every.rib:{line}:")), "{}", w[0]);
    }
}

#[test]
fn the_every_request_scene_renders_with_every_hider() {
    let path = root().join("tests/data/rib/every.rib");
    for hider in ["scanline", "reyes", "reference"] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("e.png");
        let o = render_cli(&path, &out, &["--hider", hider, "--quiet"]);
        assert!(
            o.status.success(),
            "{hider}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(out.exists());
    }
}

#[test]
fn comments_arrays_over_lines_and_layout_do_not_matter() {
    let a = parse(
        "Format 32 24 1 # the size\nWorldBegin\nPolygon \"P\" [0 0 0\n 1 0 0 # a comment\n\n 1 1 0]\nWorldEnd\n",
    )
    .unwrap();
    let b = parse("Format 32 24 1 WorldBegin Polygon \"P\" [0 0 0 1 0 0 1 1 0] WorldEnd").unwrap();
    let pos = |s: &Scene| match &s.objects[0].shape {
        Shape::Mesh(m) => m.positions.clone(),
        _ => panic!(),
    };
    assert_eq!(pos(&a), pos(&b));
    assert_eq!((a.image.width, a.image.height), (32, 24));
}

#[test]
fn inline_and_declared_parameter_types() {
    // An inline declaration, a Declare'd name and a standard one give the same
    // material parameter.
    let ks = |text: &str| {
        let s = parse(text).unwrap();
        let m = &s.materials[s.objects[0].material];
        format!("{m:?}")
    };
    let inline =
        ks("WorldBegin Surface \"plastic\" \"uniform float Ks\" 0.25 Sphere 1 -1 1 360 WorldEnd");
    let declared = ks(
        "Declare \"Ks\" \"uniform float\" WorldBegin Surface \"plastic\" \"Ks\" [0.25] Sphere 1 -1 1 360 WorldEnd",
    );
    let standard = ks("WorldBegin Surface \"plastic\" \"Ks\" 0.25 Sphere 1 -1 1 360 WorldEnd");
    assert_eq!(inline, standard);
    assert_eq!(declared, standard);
    let other = ks("WorldBegin Surface \"plastic\" \"Ks\" 0.75 Sphere 1 -1 1 360 WorldEnd");
    assert_ne!(other, standard);
    // Declared varying colour per vertex, and an inline one.
    for decl in [
        "Declare \"Cs\" \"varying color\" WorldBegin Polygon \"P\" [0 0 0 1 0 0 1 1 0] \"Cs\" [1 0 0 0 1 0 0 0 1] WorldEnd",
        "WorldBegin Polygon \"P\" [0 0 0 1 0 0 1 1 0] \"varying color Cs\" [1 0 0 0 1 0 0 0 1] WorldEnd",
    ] {
        let s = parse(decl).unwrap();
        match &s.objects[0].shape {
            Shape::Mesh(m) => assert_eq!(m.colors.as_ref().unwrap().len(), 3),
            _ => panic!(),
        }
    }
}

#[test]
fn camera_space_is_left_handed_with_z_forward() {
    // A point on the camera's +z axis is at the image centre; +x is to the right
    // and +y up on the screen.
    let s = parse("Format 100 100 1 Projection \"perspective\" \"fov\" 90 WorldBegin WorldEnd")
        .unwrap();
    let p = s.camera.projection(100, 100);
    let r = |x: f32, y: f32, z: f32| p.camera_to_raster(p.to_camera(glam::Vec3::new(x, y, z)));
    let c = r(0.0, 0.0, 5.0);
    assert!(
        (c.0 - 50.0).abs() < 1e-6 && (c.1 - 50.0).abs() < 1e-6,
        "{c:?}"
    );
    let right = r(5.0, 0.0, 5.0);
    assert!(
        (right.0 - 100.0).abs() < 1e-4,
        "fov 90: x = z on the right edge {right:?}"
    );
    assert!(r(0.0, 1.0, 5.0).1 < 50.0, "+y is up");
    // Orthographic: the default screen window [-1, 1]² whatever the depth.
    let s = parse("Format 100 100 1 Projection \"orthographic\" WorldBegin WorldEnd").unwrap();
    let p = s.camera.projection(100, 100);
    for z in [1.0, 50.0] {
        let q = p.camera_to_raster(p.to_camera(glam::Vec3::new(1.0, -1.0, z)));
        assert!(
            (q.0 - 100.0).abs() < 1e-4 && (q.1 - 100.0).abs() < 1e-4,
            "{q:?}"
        );
    }
}

#[test]
fn basis_by_name_and_matrix_with_steps() {
    // A 4×4 B-spline mesh by name and by its matrix give the same patch.
    let mesh = "PatchMesh \"bicubic\" 4 \"nonperiodic\" 4 \"nonperiodic\" \"P\" [0 0 0 1 0 0 2 0 1 3 0 0  0 1 0 1 1 1 2 1 0 3 1 0  0 2 1 1 2 0 2 2 0 3 2 1  0 3 0 1 3 0 2 3 1 3 3 0]";
    let cps = |basis: &str| {
        let s = parse(&format!("WorldBegin {basis} {mesh} WorldEnd")).unwrap();
        match &s.objects[0].shape {
            Shape::Patches(p) => p.iter().map(|p| p.cp).collect::<Vec<_>>(),
            _ => panic!(),
        }
    };
    let named = cps("Basis \"b-spline\" 1 \"b-spline\" 1");
    let m = "[-0.16666667 0.5 -0.5 0.16666667 0.5 -1 0.5 0 -0.5 0 0.5 0 0.16666667 0.66666667 0.16666667 0]";
    let matrix = cps(&format!("Basis {m} 1 {m} 1"));
    assert_eq!(named.len(), 1);
    for (a, b) in named[0].iter().zip(&matrix[0]) {
        assert!((*a - *b).length() < 1e-5, "{a} {b}");
    }
}

/// Each malformed RIB: exit code 2, `bad.rib:LINE:COL: ` and the message, no panic,
/// nothing written.
#[test]
fn malformed_rib_is_refused_at_its_line_and_column() {
    let cases: &[(&str, &str, &str)] = &[
        ("truncated array", "WorldBegin\nPolygon \"P\" [0 0 0 1 0 0\n", "2:13: array of Polygon not closed"),
        ("wrong arity", "WorldBegin\nSphere 1 -1 1\nWorldEnd\n", "2:1: Sphere needs 4 numbers"),
        ("unknown basis", "Basis \"foo\" 3 \"bezier\" 3\nWorldBegin\nWorldEnd\n", "1:7: unknown basis \"foo\""),
        ("unterminated string", "WorldBegin\nSurface \"plastic\nWorldEnd\n", "2:9: unterminated string"),
        ("bad class", "WorldBegin\nPolygon \"P\" [0 0 0 1 0 0 1 1 0] \"wobbly float Ks\" [1]\nWorldEnd\n", "2:33: Polygon: unknown type \"wobbly\""),
        ("bad type", "WorldBegin\nSurface \"plastic\" \"uniform flot Ks\" 0.5\nWorldEnd\n", "2:19: Surface: unknown type \"flot\""),
        ("negative size", "Format -64 48 1\nWorldBegin\nWorldEnd\n", "1:8: Format: resolution"),
        ("negative samples", "PixelSamples -2 2\nWorldBegin\nWorldEnd\n", "1:14: PixelSamples"),
        ("negative mesh size", "WorldBegin\nPatchMesh \"bicubic\" -4 \"nonperiodic\" 4 \"nonperiodic\" \"P\" [0 0 0]\nWorldEnd\n", "2:21: PatchMesh: nu"),
        ("NaN", "WorldBegin\nTranslate nan 0 0\nSphere 1 -1 1 360\nWorldEnd\n", "2:11: \"nan\" is not a finite number"),
        ("beyond f32", "WorldBegin\nSphere 1e39 -1 1 360\nWorldEnd\n", "2:8: number 1e39 is beyond the range"),
        ("malformed number", "WorldBegin\nSphere 1.2.3 -1 1 360\nWorldEnd\n", "2:8: malformed number"),
        ("binary RIB", "WorldBegin\n\u{81}\u{2}\nWorldEnd\n", "2:1: byte 0x"),
        ("too few points", "WorldBegin\nPatch \"bicubic\" \"P\" [0 0 0 1 0 0]\nWorldEnd\n", "2:21: \"P\" (vertex point) needs 48 numbers"),
        ("index beyond the points", "WorldBegin\nPointsPolygons [3] [0 1 9] \"P\" [0 0 0 1 0 0 1 1 0]\nWorldEnd\n", "2:32: \"P\" (vertex point) needs 30"),
        ("short hole", "WorldBegin\nGeneralPolygon [4 0] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0]\nWorldEnd\n", "2:16: GeneralPolygon: every loop"),
        ("string expected", "WorldBegin\nSurface 3\nWorldEnd\n", "2:9: Surface needs a string"),
        ("stray bracket", "WorldBegin\n]\nWorldEnd\n", "2:1: ']' without a matching '['"),
        ("unmatched end", "WorldBegin\nAttributeEnd\nWorldEnd\n", "2:1: AttributeEnd does not match"),
        ("unknown object", "WorldBegin\nObjectInstance 7\nWorldEnd\n", "2:16: ObjectInstance: no object 7"),
        ("missing archive", "WorldBegin\nReadArchive \"nothere.rib\"\nWorldEnd\n", "2:13: ReadArchive: cannot read"),
        ("huge image", "Format 100000000 100000000 1\nWorldBegin\nWorldEnd\n", "1:8: Format: resolution"),
    ];
    for (what, text, want) in cases {
        let dir = tempfile::tempdir().unwrap();
        let rib = dir.path().join("bad.rib");
        std::fs::write(&rib, text.as_bytes()).unwrap();
        let out = dir.path().join("out.png");
        let o = render_cli(&rib, &out, &["--quiet"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(
            err.contains(&format!("bad.rib:{want}")),
            "{what}: expected bad.rib:{want} in {err}"
        );
        assert!(!err.contains("panicked"), "{what}: {err}");
        assert_eq!(files_in(dir.path()), vec!["bad.rib".to_string()], "{what}");
    }
}

#[test]
fn rib_from_stdin_and_gzip() {
    use std::io::Write;
    let text = b"Format 8 6 1\nDisplay \"x.png\" \"file\" \"rgb\"\nWorldBegin\nSphere 1 -1 1 360\nWorldEnd\n";
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.png");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_scanrender"))
        .args(["render", "-", "-o"])
        .arg(&out)
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(text).unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(image::open(&out).unwrap().width(), 8);
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    gz.write_all(text).unwrap();
    let gzp = dir.path().join("s.rib.gz");
    std::fs::write(&gzp, gz.finish().unwrap()).unwrap();
    let out2 = dir.path().join("g.png");
    let o = render_cli(&gzp, &out2, &["--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Without -o, Display names the file (beside the scene).
    let o = scanrender(&["render", gzp.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.path().join("x.png").exists());
}

/// Quadrics right in front of the eye ask for the finest grids; together they stay
/// within the image's cell budget (found by fuzzing: eight of them at the
/// per-quadric limit held gigabytes of triangles).
#[test]
fn quadrics_at_the_eye_share_a_bounded_budget() {
    let mut rib = String::from(
        "Format 64 48 1\nClipping 0.00001 100\nProjection \"perspective\" \"fov\" 40\nWorldBegin\n",
    );
    for k in 0..8 {
        // Each sphere's surface passes 10 µm in front of the eye.
        rib += &format!(
            "AttributeBegin Translate 0 0 {} Sphere 1 -1 1 360 AttributeEnd\n",
            1.00001 + f64::from(k) * 1e-5
        );
    }
    rib += "WorldEnd\n";
    let s = parse(&rib).unwrap();
    let proj = s.camera.projection(s.image.width, s.image.height);
    let world = scanrender::screen::WorldTriangles::from_scene(&s, &proj);
    let triangles: usize = world.meshes.iter().map(|m| m.indices.len()).sum();
    let budget = scanrender::quadric_mesh::cell_budget(64 * 48);
    assert!(triangles <= 2 * budget + 8 * 32, "{triangles} triangles");
    assert!(
        triangles > budget,
        "the first spheres are refined: {triangles}"
    );
}
