//! Shared helpers for the integration tests.
#![allow(dead_code)]

pub mod stress;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root (where Cargo.toml is).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs the `scanrender` binary with `args`.
pub fn scanrender(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scanrender"))
        .args(args)
        .output()
        .expect("run scanrender")
}

/// Runs `scanrender render SCENE -o OUT` with `extra` arguments.
pub fn render_cli(scene: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    scanrender(&args)
}

/// Writes `text` as `name` in `dir` and returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A small valid scene: a constant-white square filling the middle of the frame
/// over a contrasting background. `extra` is appended (more objects, tables).
pub fn square_scene(extra: &str) -> String {
    format!(
        r#"[image]
width = 32
height = 24
samples = 4
background = [0.0, 0.0, 0.25]

[camera]
eye = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0

[[material]]
name = "white"
shader = "constant"
color = [1.0, 1.0, 1.0]

[[object]]
type = "polygon"
vertices = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]
material = "white"
{extra}"#
    )
}

/// Files in `dir` (names only), sorted.
pub fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// sRGB-encoded PSNR (dB) between two same-sized linear RGBA images (RGB only),
/// as `../shared/peers/compare.py` measures PNGs.
pub fn psnr_srgb(a: &[[f32; 4]], b: &[[f32; 4]]) -> f64 {
    assert_eq!(a.len(), b.len());
    let enc = |c: f32| {
        let c = f64::from(c.clamp(0.0, 1.0));
        if c <= 0.003_130_8 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        }
    };
    let mut se = 0.0;
    for (p, q) in a.iter().zip(b) {
        for c in 0..3 {
            let d = enc(p[c]) - enc(q[c]);
            se += d * d;
        }
    }
    let mse = se / (a.len() * 3) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (1.0 / mse).log10()
    }
}

/// Adds an opaque, two-sided matte wall: the rectangle [x0, x1] × [y0, y1] in the
/// plane z, in a material of its own, with the object's own shading rate.
pub fn add_wall(
    s: &mut scanrender::Scene,
    (z, x0, x1, y0, y1): (f32, f32, f32, f32, f32),
    shading_rate: Option<f32>,
) {
    use glam::Vec3;
    use scanrender::geometry::mesh::TriangleMesh;
    use scanrender::scene::{Object, Shape};
    use scanrender::shading::Material;
    s.materials.push(
        Material::from_library("wall", "matte", &[])
            .unwrap()
            .with_color(Vec3::new(0.3, 0.6, 0.3)),
    );
    s.objects.push(Object {
        name: "wall".into(),
        shape: Shape::Mesh(TriangleMesh {
            positions: vec![
                Vec3::new(x0, y0, z),
                Vec3::new(x1, y0, z),
                Vec3::new(x1, y1, z),
                Vec3::new(x0, y1, z),
            ],
            normals: None,
            uvs: None,
            indices: vec![[0, 1, 2], [0, 2, 3]],
            colors: None,
            opacities: None,
        }),
        material: s.materials.len() - 1,
        two_sided: true,
        shading_rate,
        transform: glam::Mat4::IDENTITY,
        parametric: Default::default(),
    });
}

/// Asserts that a run failed with exit code 2, saying `says` on stderr, and left
/// nothing under `out`, nor `out.partial` in `dir` unless it is the kept state of
/// a resumable render (beside its journal `out.resume`).
pub fn assert_refused(dir: &Path, out: &Path, o: &Output, says: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(says), "expected \"{says}\" in: {err}");
    assert!(!out.exists(), "{} was written", out.display());
    let name = out.file_name().unwrap().to_string_lossy();
    let (partial, journal) = (format!("{name}.partial"), format!("{name}.resume"));
    let files = files_in(dir);
    assert!(
        files.contains(&journal) || !files.contains(&partial),
        "{partial} was left"
    );
}

/// A UV sphere of radius 1 at the origin: (s, t) = (φ / 2π, θ / π), θ from +y, φ
/// about +y from −z towards +x — the latitude–longitude parametrisation — with the
/// exact normals at its vertices.
pub fn sphere_obj(nu: usize, nv: usize) -> String {
    let mut s = String::new();
    for j in 0..=nv {
        let th = std::f32::consts::PI * j as f32 / nv as f32;
        for i in 0..=nu {
            let ph = 2.0 * std::f32::consts::PI * i as f32 / nu as f32;
            let (x, y, z) = (th.sin() * ph.sin(), th.cos(), -th.sin() * ph.cos());
            s += &format!(
                "v {x} {y} {z}\nvn {x} {y} {z}\nvt {} {}\n",
                i as f32 / nu as f32,
                // OBJ's v runs up: (s, t) = (u, 1 − v).
                1.0 - j as f32 / nv as f32
            );
        }
    }
    let id = |i: usize, j: usize| j * (nu + 1) + i + 1;
    for j in 0..nv {
        for i in 0..nu {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            s += &format!(
                "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}\nf {a}/{a}/{a} {c}/{c}/{c} {d}/{d}/{d}\n"
            );
        }
    }
    s
}
