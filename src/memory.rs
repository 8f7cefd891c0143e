//! A memory estimate made before rendering, from the scene and the render settings
//! alone: what `--stats` reports and `--max-memory` compares against.
//!
//! It adds up what the renderer holds for the whole render and what each strip in
//! flight holds, from the sizes of the structures involved:
//!
//! * the scene's geometry (already loaded), and the screen tables built from it:
//!   the strip bins of the triangles and the vertices projected to build them
//!   ([`crate::strip_bins`], triangle hiders) or the source of each primitive and
//!   its strip bin (Reyes), and the camera-space patch table;
//! * per strip in flight (`threads + 1` of them, see [`crate::render`]): the
//!   strip's pixels — encoded bytes when the sink encodes, else RGBA + Z floats —
//!   and the records of the strip's active triangles (triangle hiders) or the
//!   queue entries of its active primitives (Reyes);
//! * per worker: the sample buffer of one tile plus its filter margin (colour,
//!   alpha, depth, offsets; Reyes adds a tie key per sample), and the strip's
//!   sample row storage;
//! * the sink's write buffer, and for a sink taking float strips (EXR) the two
//!   further strips its writer holds while it compresses;
//! * the process itself (code, tables, thread stacks, allocator): ~10 MB measured
//!   for a 16×16 render.
//!
//! Measured against peak RSS (docs/benchmarks.md, "Memory estimate") it is within
//! −20 % … +70 % of it: what it leaves out is mostly transient (the OBJ reader's own
//! copy of a mesh while loading, allocator slack), what it over-counts is sample
//! storage a small scene never touches (buffers are reset lazily).
//!
//! Not included: subdivision pieces and micropolygon grids, whose number depends on
//! the surfaces; [`crate::caps`] bounds them per strip (at most `Caps::pending`
//! pieces, ~120 MB, in the worst case — far less in practice).

use crate::render::RenderOptions;
use crate::scene::{HiderKind, Scene, Shape};

/// Bytes per sample of a tile's sample buffer: colour (12), alpha (4), depth (4),
/// x and y offsets (8); the Reyes z-buffer adds an 8-byte tie key (`zbuffer::Stored`)
/// and the 4-byte fixed-point x.
const SAMPLE_BYTES: u64 = 28;
const REYES_SAMPLE_BYTES: u64 = 12;
/// A vertex projected while `strip_bins` builds the bins (raster x, y in f64 and
/// a flag; freed before the first strip).
const VERTEX_BYTES: u64 = 17;
/// A triangle's slot in its strip bin and its span of strips.
const TRIANGLE_BYTES: u64 = 5;
/// A strip's record of one active triangle (`screen::ScreenTri`).
const STRIP_TRIANGLE_BYTES: u64 = 112;
/// A Reyes source primitive for the whole render (`hider::reyes::ReyesHider`: its
/// `Source`, 12 B, and its strip-bin slot and span, 5 B) plus what binning holds
/// for a moment (its slot and last strip, 8 B); one per triangle (pairs forming
/// quads share one, counted as two here).
const REYES_PRIM_BYTES: u64 = 25;
/// A mesh vertex in camera space while the Reyes hider names a mesh's pieces.
const REYES_VERTEX_BYTES: u64 = 12;
/// A strip's queue entry of one Reyes source primitive (`bucket::Queued`, the
/// piece itself rebuilt when popped) and its slot in the strip's active list.
const REYES_STRIP_PRIM_BYTES: u64 = 52;
/// A patch-table entry (`screen::TablePatch`: ids and the y range).
const PATCH_BYTES: u64 = 24;
/// The sinks' write buffers (PNG 256 KiB, EXR 1 MiB) and per-row scratch.
const SINK_BYTES: u64 = 1 << 20;
/// The process before any scene: code, sRGB tables, thread stacks, allocator.
const BASE_BYTES: u64 = 10 << 20;

/// The estimate for rendering `scene` with `opts` into a sink that encodes
/// `bytes_per_pixel` bytes a pixel on the workers (`None`: strips arrive as floats).
pub fn estimate(scene: &Scene, opts: &RenderOptions, bytes_per_pixel: Option<usize>) -> u64 {
    let threads = if opts.threads == 0 {
        rayon::current_num_threads().max(1)
    } else {
        opts.threads
    } as u64;
    let (w, h) = match opts.crop {
        Some(c) => (c.width() as u64, c.height() as u64),
        None => (u64::from(scene.image.width), u64::from(scene.image.height)),
    };
    let reyes = scene.render.hider == HiderKind::Reyes;
    let (mut triangles, mut vertices, mut patches, mut quadrics) = (0u64, 0u64, 0u64, 0u64);
    for o in &scene.objects {
        match &o.shape {
            Shape::Mesh(m) => {
                triangles += m.indices.len() as u64;
                vertices += m.positions.len() as u64;
            }
            Shape::Patches(p) => patches += p.len() as u64,
            // Reyes: at most 16 top pieces (quarter sweeps and profiles); the
            // triangle hiders: its flat pieces, a few thousand for a quadric
            // that fills the image, and all of them within the cell budget.
            Shape::Quadric(_) if reyes => patches += 16,
            Shape::Quadric(_) => quadrics += 1,
        }
    }
    let budget = crate::quadric_mesh::cell_budget(w * h) as u64;
    let quadric_triangles = (quadrics * 4096).min(2 * budget);
    triangles += quadric_triangles;
    // A quadric's grid has about half as many vertices as triangles; counting as
    // many keeps the estimate on the safe side.
    vertices += quadric_triangles;
    let strip_h = u64::from(scene.render.strip_height.max(1)).min(h.max(1));
    let margin = crate::filter::Filter::margin_for(scene.image.filter_width) as u64;
    // The triangles one strip sees, as if spread evenly down the image.
    let strip_triangles = triangles * (strip_h + 2 * margin + 1).min(h.max(1)) / h.max(1);
    let (tables, per_strip_tables) = if reyes {
        (
            (triangles + patches) * REYES_PRIM_BYTES + vertices * REYES_VERTEX_BYTES,
            strip_triangles * REYES_STRIP_PRIM_BYTES,
        )
    } else {
        (
            vertices * VERTEX_BYTES + triangles * TRIANGLE_BYTES + patches * PATCH_BYTES,
            strip_triangles * STRIP_TRIANGLE_BYTES,
        )
    };
    let pixel_bytes = bytes_per_pixel.map_or(20, |b| b as u64);
    // A float sink (EXR) also holds the strips its writer is compressing.
    let in_flight = threads + 1 + if bytes_per_pixel.is_none() { 2 } else { 0 };
    let strips = in_flight * w * strip_h * pixel_bytes + (threads + 1) * per_strip_tables;
    let spp = u64::from(scene.image.samples);
    let tile_side = u64::from(scene.render.bucket()) + 2 * margin;
    let per_sample = SAMPLE_BYTES + if reyes { REYES_SAMPLE_BYTES } else { 0 };
    let tile = tile_side * (strip_h + 2 * margin).max(tile_side) * spp * per_sample;
    BASE_BYTES + scene.geometry_bytes() as u64 + tables + strips + threads * tile + SINK_BYTES
}

/// Parses a byte count with an optional binary suffix: `512M`, `1.5G`, `100000`.
pub fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (num, mult) = match t.chars().last().map(|c| c.to_ascii_uppercase()) {
        Some('K') => (&t[..t.len() - 1], 1u64 << 10),
        Some('M') => (&t[..t.len() - 1], 1 << 20),
        Some('G') => (&t[..t.len() - 1], 1 << 30),
        Some('T') => (&t[..t.len() - 1], 1 << 40),
        _ => (t, 1),
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("expected a byte count such as 512M or 2G, got \"{s}\""))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("a byte count must be positive, got \"{s}\""));
    }
    Ok((v * mult as f64).min(u64::MAX as f64) as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_counts_parse_with_suffixes() {
        assert_eq!(parse_bytes("100").unwrap(), 100);
        assert_eq!(parse_bytes("2K").unwrap(), 2048);
        assert_eq!(parse_bytes("1.5g").unwrap(), 3 << 29);
        assert!(parse_bytes("-1M").is_err());
        assert!(parse_bytes("lots").is_err());
    }
}
