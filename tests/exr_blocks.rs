//! EXR output (issue 17): blocks are compressed on the workers strip by strip, and
//! a block that straddles strips is assembled by the sink; the file is the same
//! bytes whatever the strip height or thread count, for every compression, and
//! decodes to the pixels of a float render.

mod common;

use common::*;

fn render_bytes(dir: &std::path::Path, name: &str, extra: &[&str]) -> Vec<u8> {
    let scene = root().join("scenes/bunny.toml");
    let out = dir.join(name);
    let mut args = vec![
        "--quiet",
        "--width",
        "67",
        "--height",
        "75",
        "--samples",
        "1",
    ];
    args.extend_from_slice(extra);
    let o = render_cli(&scene, &out, &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out).unwrap()
}

#[test]
fn exr_bytes_do_not_depend_on_strips_or_threads() {
    let dir = tempfile::tempdir().unwrap();
    for c in ["none", "rle", "zips", "zip", "piz"] {
        // 32 rows a strip is a whole number of blocks for every compression.
        let want = render_bytes(
            dir.path(),
            "a.exr",
            &["--exr-compression", c, "--strip-height", "32"],
        );
        for (strip, threads) in [("7", "1"), ("10", "2")] {
            let got = render_bytes(
                dir.path(),
                "b.exr",
                &[
                    "--exr-compression",
                    c,
                    "--strip-height",
                    strip,
                    "--threads",
                    threads,
                ],
            );
            assert!(got == want, "{c}: strip height {strip}, {threads} threads");
        }
        let half = render_bytes(
            dir.path(),
            "h.exr",
            &["--exr-compression", c, "--exr-half", "--strip-height", "32"],
        );
        let got = render_bytes(
            dir.path(),
            "h2.exr",
            &["--exr-compression", c, "--exr-half", "--strip-height", "5"],
        );
        assert!(got == half, "{c} half");
    }
}

#[test]
fn exr_decodes_to_the_rendered_floats() {
    use exr::prelude::*;
    use scanrender::sink::MemorySink;
    let dir = tempfile::tempdir().unwrap();
    let mut scene = scanrender::Scene::load(&root().join("scenes/bunny.toml")).unwrap();
    scene.image.width = 67;
    scene.image.height = 75;
    scene.image.samples = 1;
    let mut mem = MemorySink::default();
    scanrender::render(&scene, &Default::default(), &mut mem).unwrap();
    for c in ["rle", "piz"] {
        render_bytes(
            dir.path(),
            "d.exr",
            &["--exr-compression", c, "--strip-height", "10"],
        );
        let img = read_all_flat_layers_from_file(dir.path().join("d.exr")).unwrap();
        let ch = &img.layer_data[0].channel_data.list;
        for i in 0..67 * 75 {
            let v = |k: usize| ch[k].sample_data.value_by_flat_index(i).to_f32();
            let (p, z) = (mem.rgba[i], mem.z[i]);
            assert_eq!(
                [v(3), v(2), v(1), v(0)].map(f32::to_bits),
                p.map(f32::to_bits),
                "{c} pixel {i}"
            );
            assert_eq!(v(4).to_bits(), z.to_bits(), "{c} depth {i}");
        }
    }
}
