//! Bad input gets a clear `file:line: message` error, exit code 2, and no output
//! file (not even a `.partial`). One test per kind of bad input.

mod common;

use common::*;
use std::path::Path;

/// Renders `scene_text` (as scene.toml, with `files` written beside it) and checks
/// the failure: exit code 2, stderr naming `expect_file:expect_line`, containing
/// `expect_msg`, and nothing written under the output name.
fn fails(
    scene_text: &str,
    files: &[(&str, &str)],
    expect_file: &str,
    expect_line: usize,
    expect_msg: &str,
) {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "scene.toml", scene_text);
    for (name, text) in files {
        write(dir.path(), name, text);
    }
    let before = files_in(dir.path());
    let out = dir.path().join("out.png");
    let o = render_cli(&scene, &out, &["--quiet"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "exit code; stderr: {stderr}");
    let want = format!("{expect_file}:{expect_line}: ");
    assert!(stderr.contains(&want), "expected `{want}` in: {stderr}");
    assert!(
        stderr.contains(expect_msg),
        "expected `{expect_msg}` in: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(files_in(dir.path()), before, "no file may be written");
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle in text")
        + 1
}

#[test]
fn toml_syntax_error() {
    let s = square_scene("").replace("width = 32", "width = = 32");
    fails(&s, &[], "scene.toml", 2, "");
}

#[test]
fn unknown_key() {
    let s = square_scene("").replace("width = 32", "widht = 32");
    fails(&s, &[], "scene.toml", 2, "widht");
}

#[test]
fn missing_key() {
    let s = square_scene("").replace("eye = [0.0, 0.0, 5.0]\n", "");
    fails(&s, &[], "scene.toml", line_of(&s, "[camera]"), "eye");
}

#[test]
fn missing_camera_table() {
    let s = "[image]\nwidth = 8\n";
    fails(s, &[], "scene.toml", 1, "camera");
}

#[test]
fn mistyped_key() {
    let s = square_scene("").replace("samples = 4", "samples = \"four\"");
    fails(&s, &[], "scene.toml", 4, "invalid type");
}

#[test]
fn unknown_object_type() {
    let s = square_scene("").replace("type = \"polygon\"", "type = \"meshh\"");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "meshh"),
        "unknown object type \"meshh\"",
    );
}

#[test]
fn unknown_enum_values() {
    let s = square_scene("").replace("[camera]", "filter = \"sinc\"\n\n[camera]");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "sinc"),
        "unknown filter \"sinc\"",
    );
    let s = square_scene("[render]\nhider = \"raytrace\"\n");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "raytrace"),
        "unknown hider",
    );
    let s = square_scene("[render]\ncoverage = \"analytic\"\n");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "analytic"),
        "unknown coverage",
    );
    let s = square_scene("[render]\nhider = \"reyes\"\ncoverage = \"exact\"\n");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "exact"),
        "needs hider = \"scanline\"",
    );
    let s = square_scene("").replace("shader = \"constant\"", "shader = \"velvet\"");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "velvet"),
        "unknown shader",
    );
    let s = square_scene("[[light]]\ntype = \"area\"\n");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "area"),
        "unknown light type",
    );
    let s = square_scene("").replace("material = \"white\"", "material = \"black\"");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "\"black\""),
        "unknown material",
    );
}

#[test]
fn missing_obj_file() {
    let s = square_scene("[[object]]\ntype = \"mesh\"\nfile = \"nothere.obj\"\n");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "nothere.obj"),
        "cannot read",
    );
}

#[test]
fn malformed_obj_file() {
    let s = square_scene("[[object]]\ntype = \"mesh\"\nfile = \"bad.obj\"\n");
    let obj = "# a triangle\nv 0 0 0\nv 1 0 0\nv 0 x 0\nf 1 2 3\n";
    fails(&s, &[("bad.obj", obj)], "bad.obj", 4, "malformed OBJ");
    fails(
        &s,
        &[("bad.obj", "v 0 x 0\nf 1 2 3\n")],
        "bad.obj",
        1,
        "malformed OBJ",
    );
    let obj = "v 0 0 0\nv 1 0 0\n\n\nv 0 1 x";
    fails(&s, &[("bad.obj", obj)], "bad.obj", 5, "malformed OBJ");
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n";
    fails(&s, &[("bad.obj", obj)], "bad.obj", 5, "out of bounds");
    fails(&s, &[("bad.obj", "v 0 0 0\n")], "bad.obj", 1, "no faces");
}

#[test]
fn missing_patch_file() {
    let s = square_scene("[[object]]\ntype = \"patches\"\nfile = \"teapot\"\n");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "\"teapot\""),
        "cannot read",
    );
}

#[test]
fn malformed_patch_file() {
    let s = square_scene("[[object]]\ntype = \"patches\"\nfile = \"p\"\n");
    let idx: Vec<String> = (1..=16).map(|i| i.to_string()).collect();
    let mut good = format!("1\n{}\n16\n", idx.join(","));
    for i in 0..16 {
        good += &format!("{},{},0\n", i % 4, i / 4);
    }
    let bad = good.replace("3,1,0", "3,1,nope");
    fails(&s, &[("p", &bad)], "p", line_of(&bad, "nope"), "vertex");
    let bad = good.replacen("1,2,3,", "1,2,", 1);
    fails(&s, &[("p", &bad)], "p", 2, "16 vertex indices");
}

#[test]
fn non_finite_numbers() {
    let s = square_scene("").replace("fov_y = 40.0", "fov_y = nan");
    fails(&s, &[], "scene.toml", line_of(&s, "nan"), "non-finite");
    let s = square_scene("").replace("eye = [0.0, 0.0, 5.0]", "eye = [0.0, inf, 5.0]");
    fails(&s, &[], "scene.toml", line_of(&s, "inf"), "non-finite");
}

#[test]
fn zero_or_negative_sizes_and_samples() {
    let s = square_scene("").replace("width = 32", "width = 0");
    fails(&s, &[], "scene.toml", 2, "width must be between 1");
    let s = square_scene("").replace("height = 24", "height = -5");
    fails(&s, &[], "scene.toml", 3, "height must be between 1");
    let s = square_scene("").replace("samples = 4", "samples = 0");
    fails(&s, &[], "scene.toml", 4, "samples must be between 1");
    let s = square_scene("").replace("[camera]", "filter_width = -1.0\n\n[camera]");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "filter_width"),
        "filter_width must be > 0",
    );
}

#[test]
fn near_not_less_than_far() {
    let s = square_scene("").replace("fov_y = 40.0", "fov_y = 40.0\nnear = 10.0\nfar = 1.0");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "near = 10"),
        "near (10) must be less than far (1)",
    );
}

#[test]
fn absurd_dimensions() {
    let s = square_scene("").replace("width = 32", "width = 2000000");
    fails(
        &s,
        &[],
        "scene.toml",
        2,
        "width must be between 1 and 1048576",
    );
}

#[test]
fn bad_command_line_overrides() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write(dir.path(), "scene.toml", &square_scene(""));
    let out = dir.path().join("o.png");
    let sc = scene.to_str().unwrap();
    let o = out.to_str().unwrap();
    for args in [
        vec!["render", sc, "-o", o, "--samples", "0"],
        vec!["render", sc, "-o", o, "--width", "0"],
        vec!["render", sc, "-o", o, "--crop", "1,2,3"],
        vec!["render", sc, "-o", o, "--crop", "10,5,0,4"],
        vec!["render", sc, "-o", o, "--bit-depth", "12"],
        vec![
            "render",
            sc,
            "-o",
            o,
            "--coverage",
            "exact",
            "--hider",
            "reyes",
        ],
        vec!["render", sc, "-o", o, "--coverage", "area"],
        vec!["render", sc, "-o", &format!("{o}.tiff")],
        vec!["render", "/nonexistent/scene.toml", "-o", o],
    ] {
        let r = scanrender(&args);
        assert_eq!(
            r.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        assert!(!out.exists() && !Path::new(&format!("{o}.partial")).exists());
    }
}

#[test]
fn bad_shading_rates() {
    // Per object (the key goes into the square's [[object]] table), and in [render].
    for (value, msg) in [
        ("0", "shading_rate must be > 0, got 0"),
        ("-4.0", "shading_rate must be > 0, got -4"),
        ("1e39", "shading_rate must be finite"),
    ] {
        let s = square_scene(&format!("shading_rate = {value}\n"));
        fails(&s, &[], "scene.toml", line_of(&s, "shading_rate"), msg);
        let s = square_scene(&format!("\n[render]\nshading_rate = {value}\n"));
        fails(&s, &[], "scene.toml", line_of(&s, "shading_rate"), msg);
    }
    let s = square_scene("shading_rate = \"fine\"\n");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "shading_rate"),
        "invalid type",
    );
}

// --- Shade trees (docs/shading.md): graph errors and out-of-range parameters.

/// The square scene with its material replaced by `material` (a [[material]] table
/// named "white", which the square uses) and `extra` appended.
fn with_material(material: &str, extra: &str) -> String {
    let s = square_scene(extra);
    let start = s.find("[[material]]").unwrap();
    let end = s.find("[[object]]").unwrap();
    format!("{}{material}\n\n{}", &s[..start], &s[end..])
}

fn graph(nodes: &str, output: &str) -> String {
    with_material(
        &format!(
            "[[material]]\nname = \"white\"\noutput = \"{output}\"\n\n[material.nodes]\n{nodes}"
        ),
        "",
    )
}

#[test]
fn graph_unknown_node_type() {
    let s = graph(
        "c = { type = \"glitter\" }\nout = { type = \"surface\", Ci = \"c\" }",
        "out",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "glitter"),
        "unknown node type \"glitter\"",
    );
}

#[test]
fn graph_unknown_input() {
    let s = graph(
        "d = { type = \"diffuse\", N = \"N\", Q = 1 }\nout = { type = \"surface\", Ci = \"d\" }",
        "out",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "Q = 1"),
        "has no input \"Q\"",
    );
}

#[test]
fn graph_type_mismatch() {
    // A colour into a normal input.
    let s = graph(
        "d = { type = \"diffuse\", N = \"Cs\" }\nout = { type = \"surface\", Ci = \"d\" }",
        "out",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "N = \"Cs\""),
        "expected normal, got color",
    );
    // A triple where a float goes.
    let s = graph(
        "c = { type = \"sqrt\", a = \"P\" }\nm = { type = \"comp\", v = \"Cs\", index = \"c\" }\nout = { type = \"surface\", Ci = \"m\" }",
        "out",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "index = \"c\""),
        "expected float, got point",
    );
}

#[test]
fn graph_cycle() {
    let s = graph(
        "a = { type = \"add\", a = \"b\", b = 1 }\nb = { type = \"mul\", a = \"a\", b = 2 }\nout = { type = \"surface\", Ci = \"a\" }",
        "out",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "a = { type"),
        "cycle in the shade tree",
    );
}

#[test]
fn graph_missing_output() {
    let s = with_material(
        "[[material]]\nname = \"white\"\n\n[material.nodes]\nc = { type = \"mul\", a = \"Cs\", b = 2 }",
        "",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "name = \"white\"") - 1,
        "no `output` node",
    );
    let s = graph("c = { type = \"mul\", a = \"Cs\", b = 2 }", "c");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "output ="),
        "must be a surface output node",
    );
    let s = graph("c = { type = \"mul\", a = \"Cs\", b = 2 }", "nothere");
    fails(&s, &[], "scene.toml", line_of(&s, "output ="), "not a node");
}

#[test]
fn graph_unknown_reference_and_wrong_kind_global() {
    let s = graph("out = { type = \"surface\", Ci = \"colour\" }", "out");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "colour"),
        "is not a node, parameter or global",
    );
    let s = graph("out = { type = \"surface\", Ci = \"L\" }", "out");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "Ci = \"L\""),
        "not available in surface shaders",
    );
}

#[test]
fn shader_parameters_out_of_range() {
    for (key, needle) in [
        ("roughness = -0.1", "roughness must be > 0"),
        ("Ks = -1", "Ks must be >= 0"),
    ] {
        let s = with_material(
            &format!("[[material]]\nname = \"white\"\nshader = \"plastic\"\n{key}"),
            "",
        );
        fails(&s, &[], "scene.toml", line_of(&s, key), needle);
    }
    let s = with_material(
        "[[material]]\nname = \"white\"\nshader = \"cooktorrance\"\nior = 0",
        "",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "ior = 0"),
        "ior must be > 0",
    );
    for (key, needle) in [
        ("cone_deg = 180", "cone_deg must be in (0, 180)"),
        ("cone_deg = 0", "cone_deg must be in (0, 180)"),
    ] {
        let s = square_scene(&format!(
            "[[light]]\ntype = \"spot\"\nposition = [0, 0, 3]\ndirection = [0, 0, -1]\n{key}\n"
        ));
        fails(&s, &[], "scene.toml", line_of(&s, key), needle);
    }
    let s = square_scene("[[light]]\nshader = \"spotlight\"\nfrom = [0, 0, 3]\nconeangle = 3.5\n");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "coneangle"),
        "coneangle must be in (0, π)",
    );
}

#[test]
fn unknown_shader_parameter_and_kind() {
    let s = with_material(
        "[[material]]\nname = \"white\"\nshader = \"matte\"\nKs = 0.5",
        "",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "Ks = 0.5"),
        "has no parameter \"Ks\"",
    );
    let s = with_material("[[material]]\nname = \"white\"\nshader = \"velvet\"", "");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "velvet"),
        "unknown shader \"velvet\"",
    );
    let s = with_material("[[material]]\nname = \"white\"\nshader = \"spotlight\"", "");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "spotlight"),
        "is a light shader",
    );
}

#[test]
fn errors_in_a_shader_file_name_its_own_line() {
    let shader = "kind = \"surface\"\noutput = \"out\"\n\n[nodes]\nd = { type = \"diffuse\", N = \"Cs\" }\nout = { type = \"surface\", Ci = \"d\" }\n";
    let s = with_material("[[material]]\nname = \"white\"\nshader = \"mine.toml\"", "");
    fails(
        &s,
        &[("mine.toml", shader)],
        "mine.toml",
        5,
        "expected normal, got color",
    );
}

// --- Textures: missing or corrupt files, unknown filters and wrap modes.

fn textured(node: &str) -> String {
    graph(
        &format!(
            "c = {{ type = \"texture\", {node} }}\nout = {{ type = \"surface\", Ci = \"c\" }}"
        ),
        "out",
    )
}

#[test]
fn texture_files_missing_or_corrupt() {
    let s = textured("file = \"nothere.png\"");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "nothere.png"),
        "cannot read texture",
    );
    let s = textured("file = \"bad.png\"");
    fails(
        &s,
        &[("bad.png", "this is not a png")],
        "scene.toml",
        line_of(&s, "bad.png"),
        "cannot decode texture",
    );
    // Through a library shader's parameter: reported at the material.
    let s = with_material(
        "[[material]]\nname = \"white\"\nshader = \"paintedplastic\"\ntexturename = \"gone.png\"",
        "",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "name = \"white\"") - 1,
        "gone.png",
    );
}

#[test]
fn texture_unknown_filter_wrap_and_colorspace() {
    let s = textured("file = \"t.png\", filter = \"cubic\"");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "cubic"),
        "unknown filter \"cubic\"",
    );
    let s = textured("file = \"t.png\", swrap = \"mirror\"");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "mirror"),
        "unknown swrap \"mirror\"",
    );
    let s = textured("file = \"t.png\", colorspace = \"rec709\"");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "rec709"),
        "unknown colorspace",
    );
    let s = with_material(
        "[[material]]\nname = \"white\"\nshader = \"paintedplastic\"\ntexturename = \"t.png\"\ntexture_filter = \"gauss\"",
        "",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "name = \"white\"") - 1,
        "unknown filter \"gauss\"",
    );
}

// --- issue 14: shadows, transparency, environment maps

#[test]
fn shadow_keys_on_a_light_that_cannot_cast_shadows() {
    for light in [
        "type = \"ambient\"\nshadows = true",
        "shader = \"ambientlight\"\nshadow_resolution = 512",
    ] {
        let s = square_scene(&format!("[[light]]\n{light}\n"));
        let key = light.lines().nth(1).unwrap();
        fails(
            &s,
            &[],
            "scene.toml",
            line_of(&s, key),
            "cannot cast shadows",
        );
    }
    let s = square_scene("[[light]]\ntype = \"spot\"\nshadows = \"yes\"\n");
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "\"yes\""),
        "shadows must be true",
    );
}

#[test]
fn non_positive_or_fractional_shadow_settings() {
    for (key, msg) in [
        ("shadow_resolution = 0", "shadow_resolution"),
        ("shadow_resolution = -256", "shadow_resolution"),
        ("shadow_resolution = 100.5", "shadow_resolution"),
        ("shadow_samples = 0", "shadow_samples"),
        ("shadow_width = 0.0", "shadow_width"),
        ("shadow_bias = -0.1", "shadow_bias"),
        ("shadow_bias = [0.01]", "shadow_bias"),
    ] {
        let s = square_scene(&format!(
            "[[light]]\ntype = \"spot\"\nshadows = true\n{key}\n"
        ));
        fails(&s, &[], "scene.toml", line_of(&s, key), msg);
    }
}

#[test]
fn missing_environment_map() {
    let s = with_material(
        "[[material]]\nname = \"white\"\nshader = \"shinymetal\"\ntexturename = \"gone.exr\"",
        "",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "name = \"white\"") - 1,
        "gone.exr",
    );
}

#[test]
fn opacity_outside_zero_one() {
    for (o, msg) in [
        ("1.5", "opacity must be in [0, 1]"),
        ("-0.2", "opacity components must be >= 0"),
        ("[0.5, 1.2, 0.5]", "opacity must be in [0, 1]"),
    ] {
        let s = with_material(
            &format!("[[material]]\nname = \"white\"\nshader = \"constant\"\nopacity = {o}"),
            "",
        );
        fails(&s, &[], "scene.toml", line_of(&s, "opacity ="), msg);
    }
}

#[test]
fn othreshold_outside_zero_one() {
    for v in ["0.0", "1.5"] {
        let s = square_scene(&format!("[render]\nothreshold = {v}\n"));
        fails(
            &s,
            &[],
            "scene.toml",
            line_of(&s, "othreshold"),
            "othreshold",
        );
    }
}

#[test]
fn texture_channel_out_of_range() {
    let s = graph(
        "c = { type = \"ftexture\", file = \"t.png\", channel = 5 }\nout = { type = \"surface\", Ci = \"c\" }",
        "out",
    );
    fails(
        &s,
        &[],
        "scene.toml",
        line_of(&s, "channel = 5"),
        "texture channel must be 0, 1, 2 or 3",
    );
}

/// MTL texture maps: an unreadable or corrupt image, an unknown option and a map
/// without a file are errors at the MTL file's line.
#[test]
fn mtl_maps_missing_corrupt_or_malformed() {
    let obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n";
    let scene = square_scene("[[object]]\ntype = \"mesh\"\nfile = \"q.obj\"\n");
    for (mtl, line, says) in [
        ("newmtl a\nmap_Kd gone.png\n", 2, "cannot read texture"),
        (
            "newmtl a\nKd 1 1 1\nmap_d bad.png\n",
            3,
            "cannot decode texture",
        ),
        ("newmtl a\nbump -bm\n", 2, "-bm needs a finite number"),
        (
            "newmtl a\nmap_Kd -warp on t.png\n",
            2,
            "unknown option \"-warp\"",
        ),
        (
            "newmtl a\nmap_Kd -clamp on\n",
            2,
            "map_Kd needs a file name",
        ),
    ] {
        fails(
            &scene,
            &[("q.obj", obj), ("m.mtl", mtl), ("bad.png", "not a png")],
            "m.mtl",
            line,
            says,
        );
    }
}
