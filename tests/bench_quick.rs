//! `scanrender bench --quick` keeps working: on tiny images it writes the CSV files,
//! the Markdown tables and the plots, with finite errors for every setting of
//! every scene and the scaling curves filled in; a second run reuses the cached
//! references. (Release only: it renders ~70 small images as child processes.)

mod common;

use std::path::Path;

fn csv_rows(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    // The label column is quoted and may hold commas: split it off by quotes.
    let rows = lines
        .map(|l| {
            let mut out = Vec::new();
            let mut rest = l;
            while !rest.is_empty() {
                if let Some(r) = rest.strip_prefix('"') {
                    let end = r.find('"').unwrap();
                    out.push(r[..end].to_string());
                    rest = r[end + 1..].strip_prefix(',').unwrap_or("");
                } else {
                    let end = rest.find(',').unwrap_or(rest.len());
                    out.push(rest[..end].to_string());
                    rest = rest.get(end + 1..).unwrap_or("");
                }
            }
            out
        })
        .collect();
    (head, rows)
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release")]
fn quick_bench_writes_tables_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let (out, cache) = (dir.path().join("out"), dir.path().join("cache"));
    let root = common::root();
    let run = |extra: &[&str]| {
        let mut a = vec![
            "bench",
            "--quick",
            "--root",
            root.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--cache",
            cache.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        common::scanrender(&a)
    };
    let o = run(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let said = String::from_utf8_lossy(&o.stdout);
    eprintln!("{said}");
    for f in [
        "pareto.csv",
        "pareto.md",
        "scaling.csv",
        "scaling.md",
        "pareto-bunny.png",
        "pareto-teapot.png",
        "pareto-textured-plane.png",
        "pareto-showcase.png",
        "scaling-size.png",
        "scaling-primitives.png",
        "scaling-threads.png",
    ] {
        let p = out.join(f);
        assert!(p.is_file(), "{f} missing");
        if f.ends_with(".png") {
            let img = image::open(&p).unwrap();
            assert!(img.width() >= 600 && img.height() >= 400, "{f}");
        }
    }
    let (head, rows) = csv_rows(&out.join("pareto.csv"));
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    let (scene, psnr, secs, def, front) = (
        col("scene"),
        col("psnr_db"),
        col("seconds"),
        col("default"),
        col("pareto"),
    );
    for name in ["bunny", "teapot", "textured-plane", "showcase"] {
        let rs: Vec<&Vec<String>> = rows.iter().filter(|r| r[scene] == name).collect();
        assert!(rs.len() >= 3, "{name}: {} settings", rs.len());
        assert_eq!(rs.iter().filter(|r| r[def] == "true").count(), 1, "{name}");
        assert!(rs.iter().any(|r| r[front] == "true"), "{name}: no front");
        for r in &rs {
            let p: f64 = r[psnr].parse().unwrap();
            let t: f64 = r[secs].parse().unwrap();
            assert!(p.is_finite() && p > 5.0 && t > 0.0, "{name}: {r:?}");
        }
    }
    assert!(said.contains("Pareto-optimal settings"), "{said}");
    let (head, rows) = csv_rows(&out.join("scaling.csv"));
    let curve = head.iter().position(|h| h == "curve").unwrap();
    for c in ["image size", "patches", "triangles", "threads"] {
        assert!(rows.iter().any(|r| r[curve] == c), "no {c} curve");
    }
    let md = std::fs::read_to_string(out.join("pareto.md")).unwrap();
    assert!(md.contains("![bunny: time against PSNR](pareto-bunny.png)"));

    // The references are cached: a second run renders none.
    let refs = common::files_in(&cache.join("references"));
    let o = run(&["--set", "pareto", "--only", "bunny,teapot"]);
    assert!(o.status.success());
    assert!(!String::from_utf8_lossy(&o.stderr).contains("reference rendered"));
    assert_eq!(common::files_in(&cache.join("references")), refs);
}
