//! Indexed triangle meshes with optional per-vertex normals, texture coordinates,
//! colours and opacities.

use glam::{DMat4, DVec3, Mat3, Mat4, Vec2, Vec3};

/// An indexed triangle mesh. `normals` and `uvs`, when present, have one entry per
/// position. Triangles are counter-clockwise when seen from their front side.
#[derive(Clone, Debug, Default)]
pub struct TriangleMesh {
    pub positions: Vec<Vec3>,
    pub normals: Option<Vec<Vec3>>,
    pub uvs: Option<Vec<Vec2>>,
    pub indices: Vec<[u32; 3]>,
    /// Per-vertex surface colour and opacity (RenderMan's varying `Cs` and `Os`),
    /// replacing the material's where given.
    pub colors: Option<Vec<Vec3>>,
    pub opacities: Option<Vec<Vec3>>,
}

impl TriangleMesh {
    /// Bytes held by the mesh arrays.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(self.positions.as_slice())
            + self
                .normals
                .as_ref()
                .map_or(0, |n| std::mem::size_of_val(n.as_slice()))
            + self
                .uvs
                .as_ref()
                .map_or(0, |u| std::mem::size_of_val(u.as_slice()))
            + std::mem::size_of_val(self.indices.as_slice())
            + [&self.colors, &self.opacities]
                .iter()
                .map(|c| {
                    c.as_ref()
                        .map_or(0, |c| std::mem::size_of_val(c.as_slice()))
                })
                .sum::<usize>()
    }

    /// Applies an object-to-world transform: points by `m`, normals by its inverse
    /// transpose (renormalised). A mirroring transform flips triangle winding, so the
    /// indices are reordered to keep "counter-clockwise = front".
    pub fn transform(&mut self, m: &Mat4) {
        self.transform_about(&m.as_dmat4(), DVec3::ZERO);
    }

    /// [`transform`](Self::transform) in f64, storing each point as `m·p − origin`
    /// (rounded to f32 once): far from the world origin, offsets from a nearby
    /// origin keep the detail that f32 world coordinates lose.
    pub fn transform_about(&mut self, m: &DMat4, origin: DVec3) {
        for p in &mut self.positions {
            *p = (m.transform_point3(p.as_dvec3()) - origin).as_vec3();
        }
        let linear = Mat3::from_mat4(m.as_mat4());
        if let Some(ns) = &mut self.normals {
            let nm = linear.inverse().transpose();
            for n in ns {
                *n = (nm * *n).normalize_or_zero();
            }
        }
        if linear.determinant() < 0.0 {
            for t in &mut self.indices {
                t.swap(1, 2);
            }
        }
    }

    /// Smooth per-vertex normals: the area-weighted average of the incident face
    /// normals (unnormalised cross products). Vertices on no triangle get +z.
    pub fn compute_vertex_normals(&mut self) {
        let mut acc = vec![Vec3::ZERO; self.positions.len()];
        for t in &self.indices {
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            let n = (b - a).cross(c - a);
            for &i in t {
                acc[i as usize] += n;
            }
        }
        for n in &mut acc {
            *n = n.try_normalize().unwrap_or(Vec3::Z);
        }
        self.normals = Some(acc);
    }

    /// Checks that every index is in range and every number finite.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.positions.len() as u64;
        if let Some(t) = self
            .indices
            .iter()
            .find(|t| t.iter().any(|&i| u64::from(i) >= n))
        {
            return Err(format!(
                "triangle {:?} refers to a vertex beyond the {} given",
                t, n
            ));
        }
        if self.positions.iter().any(|p| !p.is_finite()) {
            return Err("non-finite vertex position".into());
        }
        if let Some(ns) = &self.normals {
            if ns.len() != self.positions.len() {
                return Err("normal count differs from vertex count".into());
            }
        }
        if let Some(uv) = &self.uvs {
            if uv.len() != self.positions.len() {
                return Err("texture-coordinate count differs from vertex count".into());
            }
        }
        for c in [&self.colors, &self.opacities].into_iter().flatten() {
            if c.len() != self.positions.len() {
                return Err("colour or opacity count differs from vertex count".into());
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirroring_keeps_front_faces_front() {
        let mut m = TriangleMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            indices: vec![[0, 1, 2]],
            ..Default::default()
        };
        m.compute_vertex_normals();
        m.transform(&Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0)));
        let [a, b, c] = m.indices[0].map(|i| m.positions[i as usize]);
        // Still counter-clockwise seen from +z: the face normal keeps pointing +z.
        assert!((b - a).cross(c - a).z > 0.0);
        assert!(m.normals.as_ref().unwrap()[0].z > 0.99);
    }
}
