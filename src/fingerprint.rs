//! The fingerprint of a render: a BLAKE3 hash of everything that decides its pixels.
//!
//! Band parts and resumable renders must prove that they belong to one and the same
//! image. Rather than list the settings that change pixels (and forget the next one
//! added), the fingerprint hashes the whole [`Scene`] *as rendered*: after loading
//! (so the contents of every referenced OBJ or patch file are in it, not their
//! names) and after every command-line override; texture files, which are read
//! lazily, are hashed by content beside it. It is streamed through the
//! scene's `Debug` form, which prints every field, and prints each float in its
//! shortest round-trip form, so two scenes hash alike only if every value is equal
//! bit for bit (up to the sign of zero and NaN payloads, which no scene parser
//! produces). It also covers settings that do not change pixels (strip height,
//! coherence switches): parts and resumed renders must agree on those too, which is
//! stricter than needed but never wrong (strip height decides band boundaries and
//! the resume file's layout anyway).

use std::fmt::Write as _;

use crate::scene::Scene;

/// A 32-byte BLAKE3 digest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fingerprint(pub [u8; 32]);

impl Fingerprint {
    /// The fingerprint of `scene` as it will be rendered.
    pub fn of_scene(scene: &Scene) -> Fingerprint {
        let mut w = HashWriter(blake3::Hasher::new());
        // The format version first, so that a change of what is hashed (or of
        // the Debug form) never makes old parts look compatible by accident.
        write!(w, "scanrender scene v2\n{scene:?}").expect("hashing cannot fail");
        // Textures are read lazily, when first looked up, and a texture's Debug
        // form is its file name: their contents are hashed here (an unreadable
        // file hashes its error, and fails the render anyway).
        for t in scene.texture_refs() {
            w.0.update(b"\ntexture ");
            w.0.update(t.path.as_os_str().as_encoded_bytes());
            let read = std::fs::File::open(&t.path).and_then(|f| w.0.update_reader(f).map(|_| ()));
            if let Err(e) = read {
                w.0.update(format!(" unreadable: {e}").as_bytes());
            }
        }
        Fingerprint(*w.0.finalize().as_bytes())
    }

    /// Lower-case hex, 64 digits.
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Parses 64 hex digits.
    pub fn from_hex(s: &str) -> Option<Fingerprint> {
        if s.len() != 64 || !s.is_ascii() {
            return None;
        }
        let mut out = [0u8; 32];
        for (i, o) in out.iter_mut().enumerate() {
            *o = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
        }
        Some(Fingerprint(out))
    }

    /// This fingerprint extended with more settings (the output encoding of a
    /// resumable render): a hash of the pair.
    pub fn with(&self, more: &[u8]) -> Fingerprint {
        let mut h = blake3::Hasher::new();
        h.update(&self.0);
        h.update(more);
        Fingerprint(*h.finalize().as_bytes())
    }
}

/// Feeds formatted text straight into the hasher: a big mesh's Debug form is
/// megabytes, and is never held as a string.
struct HashWriter(blake3::Hasher);

impl std::fmt::Write for HashWriter {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.0.update(s.as_bytes());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const SCENE: &str = r#"
[image]
width = 16
height = 8
[camera]
eye = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
[[material]]
name = "m"
shader = "constant"
[[object]]
type = "polygon"
vertices = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]
material = "m"
"#;

    #[test]
    fn every_value_counts() {
        let s = Scene::from_toml_str(Path::new("s.toml"), SCENE).unwrap();
        let a = Fingerprint::of_scene(&s);
        assert_eq!(a, Fingerprint::of_scene(&s.clone()));
        let mut t = s.clone();
        t.image.seed = 1;
        assert_ne!(a, Fingerprint::of_scene(&t));
        let mut t = s.clone();
        t.image.filter_width = f32::from_bits(2.0f32.to_bits() + 1);
        assert_ne!(a, Fingerprint::of_scene(&t));
        let mut t = s.clone();
        if let crate::scene::Shape::Mesh(m) = &mut t.objects[0].shape {
            m.positions[0].x = f32::from_bits(m.positions[0].x.to_bits() + 1);
        }
        assert_ne!(a, Fingerprint::of_scene(&t));
        assert_ne!(a, a.with(b"png8"));
        assert_eq!(Fingerprint::from_hex(&a.to_hex()), Some(a));
        assert_eq!(Fingerprint::from_hex("zz"), None);
    }

    /// A texture file's contents count, though the scene only names it.
    #[test]
    fn texture_contents_count() {
        let dir = tempfile::tempdir().unwrap();
        let tex = dir.path().join("tex.png");
        let save = |v: u8| {
            image::RgbImage::from_pixel(4, 4, image::Rgb([v, 0, 0]))
                .save(&tex)
                .unwrap()
        };
        let text = SCENE.replace(
            "shader = \"constant\"",
            "shader = \"paintedplastic\"\ntexturename = \"tex.png\"",
        );
        let scene_path = dir.path().join("s.toml");
        save(10);
        let s = Scene::from_toml_str(&scene_path, &text).unwrap();
        assert_eq!(s.texture_refs().len(), 1);
        let a = Fingerprint::of_scene(&s);
        assert_eq!(a, Fingerprint::of_scene(&s));
        save(11);
        assert_ne!(a, Fingerprint::of_scene(&s));
    }
}
