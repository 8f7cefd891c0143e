//! Wavefront MTL material libraries, read by us rather than by `tobj`.
//!
//! tobj 4.0.5 panics on a colour line with fewer than three numbers (`Kd 1`: its
//! `parse_float3` unwraps a short array) and reports its other MTL errors without a
//! line. A guard around it (`catch_unwind`) would still leave the line unknown, and
//! no other kept OBJ crate reads MTL with positions, so this reader parses the
//! statements the renderer uses and checks the numbers of the others, with every
//! error at `file.mtl:line`. It returns tobj's own types, so tobj still resolves
//! `usemtl` names to indices while it reads the OBJ.
//!
//! Statements (MTL spec, Wavefront "Advanced Visualizer" appendix B):
//! `newmtl NAME`; `Ka`/`Kd`/`Ks`/`Ke`/`Tf` with one number (grey) or three;
//! `Ns`, `Ni`, `d` (optionally `d -halo F`), `Tr` with one number; `illum` with an
//! integer. Texture maps and unknown statements are ignored, as tobj does.

use std::path::Path;

use crate::error::{Error, Result};

/// The materials of an MTL file and their indices by name (tobj's `MTLLoadResult`).
pub type Library = (Vec<tobj::Material>, ahash::AHashMap<String, usize>);

/// Reads and parses the MTL file at `path`.
pub fn load_mtl(path: &Path) -> Result<Library> {
    let text = super::input::read_text(path)?;
    parse_mtl(path, &text)
}

/// Parses MTL text (`path` names it in errors).
pub fn parse_mtl(path: &Path, text: &str) -> Result<Library> {
    let mut mats: Vec<tobj::Material> = Vec::new();
    let mut names = ahash::AHashMap::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let err = |msg: String| Error::input(path, line, msg);
        let l = raw.split('#').next().unwrap_or("").trim();
        let mut words = l.split_whitespace();
        let Some(key) = words.next() else { continue };
        let args: Vec<&str> = words.collect();
        if key == "newmtl" {
            let name = l["newmtl".len()..].trim();
            if name.is_empty() {
                return Err(err("newmtl needs a material name".into()));
            }
            names.insert(name.to_string(), mats.len());
            mats.push(tobj::Material {
                name: name.to_string(),
                ..Default::default()
            });
            continue;
        }
        let numbers = |args: &[&str]| -> Result<Vec<f32>> {
            args.iter()
                .map(|a| {
                    a.parse::<f32>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| err(format!("{key}: expected a finite number, got \"{a}\"")))
                })
                .collect()
        };
        let one = |args: &[&str]| -> Result<f32> {
            match numbers(args)?.as_slice() {
                [v] => Ok(*v),
                _ => Err(err(format!("{key} needs one number, got {}", args.len()))),
            }
        };
        let is_property = matches!(
            key,
            "Ka" | "Kd" | "Ks" | "Ke" | "Tf" | "Ns" | "Ni" | "d" | "Tr" | "illum"
        );
        if !is_property {
            // Texture maps (map_Kd, bump, …) and statements we do not use.
            continue;
        }
        let Some(m) = mats.last_mut() else {
            return Err(err(format!("{key} before any newmtl")));
        };
        match key {
            "Ka" | "Kd" | "Ks" | "Ke" | "Tf" => {
                let rgb = match numbers(&args)?.as_slice() {
                    // "g and b are optional; if only r is given, g and b equal r".
                    [r] => [*r; 3],
                    [r, g, b] => [*r, *g, *b],
                    _ => {
                        return Err(err(format!(
                            "{key} needs one or three numbers, got {}",
                            args.len()
                        )))
                    }
                };
                match key {
                    "Ka" => m.ambient = Some(rgb),
                    "Kd" => m.diffuse = Some(rgb),
                    "Ks" => m.specular = Some(rgb),
                    "Ke" => m.emissive = Some(rgb),
                    _ => {}
                }
            }
            "Ns" => m.shininess = Some(one(&args)?),
            "Ni" => m.optical_density = Some(one(&args)?),
            "d" => {
                let a = if args.first() == Some(&"-halo") {
                    &args[1..]
                } else {
                    &args[..]
                };
                m.dissolve = Some(one(a)?);
            }
            "Tr" => m.dissolve = Some(1.0 - one(&args)?),
            _ => {
                // illum: an integer illumination model, 0 ..= 10.
                let v = match args.as_slice() {
                    [a] => a.parse::<u8>().ok(),
                    _ => None,
                };
                m.illumination_model = Some(v.ok_or_else(|| {
                    err(format!(
                        "illum needs one integer 0..=255, got \"{}\"",
                        args.join(" ")
                    ))
                })?);
            }
        }
    }
    Ok((mats, names))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_statements_and_names_bad_lines() {
        let (m, names) = parse_mtl(
            Path::new("a.mtl"),
            "# x\nnewmtl red\nKd 1 0 0\nKs 0.5\nNs 20\nmap_Kd t.png\n",
        )
        .unwrap();
        assert_eq!(m.len(), 1);
        assert_eq!(names["red"], 0);
        assert_eq!(m[0].diffuse, Some([1.0, 0.0, 0.0]));
        assert_eq!(m[0].specular, Some([0.5; 3]));
        assert_eq!(m[0].shininess, Some(20.0));
        for (text, line) in [
            ("newmtl a\nKd 1 2\n", 2),
            ("newmtl a\n\nKd 1 x 0\n", 3),
            ("Kd 1 1 1\n", 1),
            ("newmtl a\nNs\n", 2),
            ("newmtl a\nNs 1e39\n", 2),
            ("newmtl a\nillum -1\n", 2),
            ("newmtl\n", 1),
        ] {
            let e = parse_mtl(Path::new("a.mtl"), text).unwrap_err().to_string();
            assert!(e.starts_with(&format!("a.mtl:{line}:")), "{text:?}: {e}");
        }
    }
}
