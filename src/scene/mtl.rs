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
//! integer. The texture maps `map_Kd` (colour), `map_bump` / `bump` / `map_Bump`
//! (bump height) and `map_d` (opacity) with their options ([`Map`]); other maps and
//! unknown statements are ignored, as tobj does.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A texture map statement of a material (`map_Kd -clamp on wood.png`).
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    /// The image, relative to the MTL file's folder as the MTL spec says.
    pub file: PathBuf,
    /// The MTL file and the statement's line (for errors in the image).
    pub mtl: PathBuf,
    pub line: usize,
    /// `-clamp on`: clamp (s, t) to [0, 1] instead of repeating the image.
    pub clamp: bool,
    /// `-bm F` (bump maps): the height multiplier.
    pub bm: f32,
    /// `-imfchan r|g|b|m|l`: the channel of a scalar map (0..=2, 3 = alpha; `l`,
    /// luminance, is read as the first channel, exact for grey images); `None` is
    /// the default.
    pub channel: Option<u8>,
}

/// The maps of a material that the renderer uses.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Maps {
    pub kd: Option<Map>,
    pub bump: Option<Map>,
    pub d: Option<Map>,
}

/// tobj's material has no place for map options: the maps travel in its
/// `unknown_param` under these keys, encoded by [`encode`] (NUL-separated: no path
/// holds a NUL; the material must be
/// tobj's type so that tobj resolves `usemtl`).
const MAP_KEYS: [&str; 3] = [
    "scanrender:map_Kd",
    "scanrender:map_bump",
    "scanrender:map_d",
];

fn encode(m: &Map) -> String {
    format!(
        "{}\0{}\0{}\0{}\0{}\0{}",
        m.line,
        u8::from(m.clamp),
        m.bm.to_bits(),
        m.channel.map_or(-1, i32::from),
        m.mtl.display(),
        m.file.display()
    )
}

fn decode(v: &str) -> Option<Map> {
    let mut it = v.splitn(6, '\0');
    let line = it.next()?.parse().ok()?;
    let clamp = it.next()? == "1";
    let bm = f32::from_bits(it.next()?.parse().ok()?);
    let channel = u8::try_from(it.next()?.parse::<i32>().ok()?).ok();
    let mtl = PathBuf::from(it.next()?);
    let file = PathBuf::from(it.next()?);
    Some(Map {
        file,
        mtl,
        line,
        clamp,
        bm,
        channel,
    })
}

/// The texture maps [`parse_mtl`] found for `m`.
pub fn maps(m: &tobj::Material) -> Maps {
    let get = |k: usize| m.unknown_param.get(MAP_KEYS[k]).and_then(|v| decode(v));
    Maps {
        kd: get(0),
        bump: get(1),
        d: get(2),
    }
}

/// Parses the arguments of a map statement: options, then the file name (the rest
/// of the line, which may contain spaces).
fn parse_map(
    key: &str,
    args: &[&str],
    err: &dyn Fn(String) -> Error,
) -> Result<(bool, f32, Option<u8>, String)> {
    let (mut clamp, mut bm, mut channel) = (false, 1.0f32, None);
    let mut i = 0;
    let number = |a: Option<&&str>, opt: &str| -> Result<f32> {
        a.and_then(|a| a.parse::<f32>().ok())
            .filter(|v| v.is_finite())
            .ok_or_else(|| err(format!("{key} {opt} needs a finite number")))
    };
    while i < args.len() && args[i].starts_with('-') && args[i].len() > 1 {
        let opt = args[i];
        i += 1;
        match opt {
            "-clamp" | "-blendu" | "-blendv" | "-cc" => {
                let on = match args.get(i).copied() {
                    Some("on") => true,
                    Some("off") => false,
                    _ => return Err(err(format!("{key} {opt} needs on or off"))),
                };
                i += 1;
                if opt == "-clamp" {
                    clamp = on;
                }
            }
            "-bm" => {
                bm = number(args.get(i), opt)?;
                i += 1;
            }
            "-boost" | "-texres" => {
                number(args.get(i), opt)?;
                i += 1;
            }
            "-mm" => {
                number(args.get(i), opt)?;
                number(args.get(i + 1), opt)?;
                i += 2;
            }
            "-o" | "-s" | "-t" => {
                // u [v [w]]: one to three numbers.
                number(args.get(i), opt)?;
                i += 1;
                for _ in 0..2 {
                    if args.get(i).is_some_and(|a| a.parse::<f32>().is_ok()) {
                        i += 1;
                    }
                }
            }
            "-imfchan" => {
                channel = Some(match args.get(i).copied() {
                    Some("r") | Some("l") => 0,
                    Some("g") => 1,
                    Some("b") => 2,
                    Some("m") => 3,
                    _ => {
                        return Err(err(format!(
                            "{key} -imfchan needs r, g, b, m or l (z is not supported)"
                        )))
                    }
                });
                i += 1;
            }
            _ => return Err(err(format!("{key}: unknown option \"{opt}\""))),
        }
    }
    let file = args[i.min(args.len())..].join(" ");
    if file.is_empty() {
        return Err(err(format!("{key} needs a file name")));
    }
    Ok((clamp, bm, channel, file))
}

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
        let map = match key {
            "map_Kd" => Some(0),
            "map_bump" | "map_Bump" | "bump" => Some(1),
            "map_d" => Some(2),
            _ => None,
        };
        if let Some(k) = map {
            let (clamp, bm, channel, file) = parse_map(key, &args, &err)?;
            let Some(m) = mats.last_mut() else {
                return Err(err(format!("{key} before any newmtl")));
            };
            let folder = path.parent().unwrap_or(Path::new(""));
            let map = Map {
                file: folder.join(file),
                mtl: path.to_path_buf(),
                line,
                clamp,
                bm,
                channel,
            };
            m.unknown_param
                .insert(MAP_KEYS[k].to_string(), encode(&map));
            continue;
        }
        if !is_property {
            // Other texture maps and statements we do not use.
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
        let kd = maps(&m[0]).kd.unwrap();
        assert_eq!(kd.file, Path::new("t.png"));
        assert_eq!((kd.line, kd.clamp, kd.channel), (6, false, None));
        // Options, a file name with a space, paths relative to the MTL's folder.
        let (m, _) = parse_mtl(
            Path::new("lib/a.mtl"),
            "newmtl b\nbump -bm 0.25 -o 0 0 -s 1 1 1 -clamp on -imfchan g my h.png\nmap_d -imfchan m d.tga\n",
        )
        .unwrap();
        let mp = maps(&m[0]);
        let b = mp.bump.unwrap();
        assert_eq!(b.file, Path::new("lib/my h.png"));
        assert_eq!((b.bm, b.clamp, b.channel, b.line), (0.25, true, Some(1), 2));
        assert_eq!(mp.d.unwrap().channel, Some(3));
        assert!(mp.kd.is_none());
        for (text, line) in [
            ("newmtl a\nKd 1 2\n", 2),
            ("newmtl a\n\nKd 1 x 0\n", 3),
            ("Kd 1 1 1\n", 1),
            ("newmtl a\nNs\n", 2),
            ("newmtl a\nNs 1e39\n", 2),
            ("newmtl a\nillum -1\n", 2),
            ("newmtl\n", 1),
            ("newmtl a\nmap_Kd\n", 2),
            ("newmtl a\nmap_Kd -clamp\n", 2),
            ("newmtl a\nbump -bm x h.png\n", 2),
            ("newmtl a\nmap_d -zz 1 d.png\n", 2),
            ("newmtl a\nmap_d -imfchan z d.png\n", 2),
            ("map_Kd t.png\n", 1),
        ] {
            let e = parse_mtl(Path::new("a.mtl"), text).unwrap_err().to_string();
            assert!(e.starts_with(&format!("a.mtl:{line}:")), "{text:?}: {e}");
        }
    }
}
