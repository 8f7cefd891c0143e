//! Compositing the semi-transparent surfaces of a sample, shared by every hider.
//!
//! Each hider resolves the nearest opaque surface of a sample as before and, in
//! addition, lists the semi-transparent surfaces in front of it as *layers* with
//! their shaded colour and opacity (RenderMan's Ci and Oi: the colour premultiplied
//! by the opacity). The layers are sorted by depth (ties by a stable key, so the
//! order of the objects in the file cannot matter) and composited front to back
//! over the opaque surface — Foley et al. Eq. 16.25–16.26 ("filtered
//! transparency"), per colour channel, with the transmittance T so far:
//!
//! ```text
//!   C += T · Ci;   T *= 1 − Oi;   …   C += T · C_opaque
//! ```
//!
//! until every channel's accumulated opacity 1 − T reaches the threshold
//! (RenderMan's `othreshold`, `[render] othreshold`): what lies behind is then taken
//! as hidden. Coverage (the sample's alpha) is scalar: the mean transmittance of the
//! three channels.

use glam::Vec3;

use crate::film::SampleBuffer;

/// A semi-transparent surface at a sample.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Layer {
    pub sample: u32,
    pub z: f32,
    /// Orders layers of equal depth.
    pub key: u128,
    /// Premultiplied colour and opacity.
    pub c: Vec3,
    pub o: Vec3,
}

/// RenderMan's default `othreshold`.
pub const DEFAULT_OTHRESHOLD: f32 = 0.996;

/// Composites `layers` (any order) over the samples' opaque colour, alpha and
/// depth. Layers at or behind a sample's opaque depth are hidden.
pub(crate) fn composite(samples: &mut SampleBuffer, layers: &mut [Layer], othreshold: f32) {
    if layers.is_empty() {
        return;
    }
    layers.sort_unstable_by(|a, b| {
        a.sample
            .cmp(&b.sample)
            .then(a.z.total_cmp(&b.z))
            .then(a.key.cmp(&b.key))
    });
    let mut i = 0;
    while i < layers.len() {
        let k = layers[i].sample as usize;
        let opaque_z = samples.depth[k];
        let mut acc = Vec3::ZERO;
        let mut t = Vec3::ONE;
        let mut zmin = opaque_z;
        let mut done = false;
        while i < layers.len() && layers[i].sample as usize == k {
            let f = layers[i];
            i += 1;
            if done || f.z >= opaque_z {
                continue;
            }
            acc += f.c * t;
            t *= Vec3::ONE - f.o;
            zmin = zmin.min(f.z);
            if (Vec3::ONE - t).min_element() >= othreshold {
                done = true;
            }
        }
        if done {
            // Opaque enough: nothing behind shows.
            samples.color[k] = acc;
            samples.alpha[k] = 1.0 - (t.x + t.y + t.z) / 3.0;
        } else {
            samples.color[k] = acc + samples.color[k] * t;
            let tm = (t.x + t.y + t.z) / 3.0;
            samples.alpha[k] = 1.0 - tm * (1.0 - samples.alpha[k]);
        }
        samples.depth[k] = zmin;
    }
}
