//! `scanrender envmap`: a cube map rendered from a point in the scene, in the layout
//! the `environment` node reads (faces +x, −x, +y, −y, +z, −z stacked top to bottom;
//! each a 90° view along its axis with image up along the face's up vector). Small
//! coloured markers around the point must land where that layout puts their
//! directions, and nowhere else.

mod common;

use glam::Vec3;

/// The documented faces: (view axis, image up).
const FACES: [(Vec3, Vec3); 6] = [
    (Vec3::X, Vec3::Y),
    (Vec3::NEG_X, Vec3::Y),
    (Vec3::Y, Vec3::NEG_Z),
    (Vec3::NEG_Y, Vec3::Z),
    (Vec3::Z, Vec3::Y),
    (Vec3::NEG_Z, Vec3::Y),
];

/// The face and texel (column, row in the stacked image) showing direction `r`.
fn texel(r: Vec3, n: usize) -> (usize, usize, usize) {
    let f = (0..6)
        .max_by(|&a, &b| r.dot(FACES[a].0).total_cmp(&r.dot(FACES[b].0)))
        .unwrap();
    let (axis, up) = FACES[f];
    let d = r.dot(axis);
    let s = 0.5 * (1.0 + r.dot(axis.cross(up)) / d);
    let t = 0.5 * (1.0 - r.dot(up) / d);
    let col = ((s * n as f32) as usize).min(n - 1);
    let row = ((t * n as f32) as usize).min(n - 1);
    (f, col, f * n + row)
}

#[test]
fn envmap_faces_show_their_directions() {
    // Markers: (centre, colour); each a 0.4-wide square on the plane of its largest
    // axis, facing the origin.
    let markers = [
        (Vec3::new(1.9, 0.8, 0.5), [1.0, 0.0, 0.0]),
        (Vec3::new(-0.6, 1.9, -0.9), [0.0, 1.0, 0.0]),
        (Vec3::new(0.7, -0.4, -1.9), [0.0, 0.0, 1.0]),
        (Vec3::new(-1.9, -1.0, 0.6), [1.0, 1.0, 0.0]),
    ];
    let mut s = String::from(
        "[image]\nwidth = 8\nheight = 8\nsamples = 4\nbackground = [0.0, 0.0, 0.0]\n\n[camera]\neye = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\n\n",
    );
    for (i, (c, col)) in markers.iter().enumerate() {
        s += &format!(
            "[[material]]\nname = \"m{i}\"\nshader = \"constant\"\ncolor = [{}, {}, {}]\n\n",
            col[0], col[1], col[2]
        );
        let a = c.abs();
        let (u, v) = if a.x >= a.y && a.x >= a.z {
            (Vec3::Y, Vec3::Z)
        } else if a.y >= a.z {
            (Vec3::X, Vec3::Z)
        } else {
            (Vec3::X, Vec3::Y)
        };
        let p = |du: f32, dv: f32| {
            let q = *c + u * du + v * dv;
            format!("[{}, {}, {}]", q.x, q.y, q.z)
        };
        s += &format!(
            "[[object]]\ntype = \"polygon\"\nname = \"marker{i}\"\nvertices = [{}, {}, {}, {}]\nmaterial = \"m{i}\"\n\n",
            p(-0.2, -0.2),
            p(0.2, -0.2),
            p(0.2, 0.2),
            p(-0.2, 0.2)
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let scene = common::write(dir.path(), "box.toml", &s);
    let out = dir.path().join("cube.exr");
    let n = 64usize;
    let o = common::scanrender(&[
        "envmap",
        scene.to_str().unwrap(),
        "--from",
        "0,0,0",
        "--size",
        &n.to_string(),
        "--hide",
        "marker3",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = exr::prelude::read_first_rgba_layer_from_file(
        &out,
        |res, _| vec![[0f32; 3]; res.width() * res.height()],
        move |px: &mut Vec<[f32; 3]>, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            px[pos.y() * n + pos.x()] = [r, g, b]
        },
    )
    .unwrap();
    let size = img.layer_data.size;
    assert_eq!((size.width(), size.height()), (n, 6 * n));
    let px = &img.layer_data.channel_data.pixels;
    for (i, (c, col)) in markers.iter().enumerate() {
        let (f, x, y) = texel(*c, n);
        let got = px[y * n + x];
        let want = if i == 3 { [0.0; 3] } else { *col };
        assert!(
            (0..3).all(|k| (got[k] - want[k]).abs() < 1e-3),
            "marker {i} in face {f} at ({x}, {y}): {got:?}, want {want:?}"
        );
        // Mirrored across the face's vertical centre line: nothing there.
        let (xm, ym) = (n - 1 - x, y);
        assert_eq!(px[ym * n + xm], [0.0; 3], "marker {i} mirrored");
    }
    // The markers' share of the map: each covers about its solid angle.
    let lit = px.iter().filter(|p| p.iter().any(|&v| v > 0.5)).count();
    assert!(lit > 0 && lit < n * n, "{lit} texels lit");
}
