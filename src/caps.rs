//! Work bounds per strip for subdivision, shared by the patch scan (scan-line and
//! reference hiders) and the Reyes split loop: no input — a patch through the eye,
//! a control point at 1e19, an object scaled by 1e30 — may make subdivision grow
//! without limit. The bounds are proportional to the strip's pixels (work bounded
//! by the image, not by the input), with a floor for small strips. When a bound is
//! reached the piece at hand is not split further but drawn as it is (the patch
//! scan emits its corners as a quad, Reyes dices it at its frozen edge rates), which
//! degrades the picture locally instead of exhausting memory; the renders count it
//! (`--stats`) and the CLI warns once. Legal scenes stay far below the bounds: the
//! teapot at 4096×3072 needs ~25 splits per patch and strip and ~800 per strip
//! (scan-line), ~600 per strip (Reyes), and draws no piece unflat.
//!
//! A bound reached depends on the strip, so a render that reaches one may differ
//! with the strip height — the price of staying within memory on such input; a
//! render that reaches none is unaffected.

/// Work bounds of one strip's subdivision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Caps {
    /// Splits of the pieces of one source primitive (a patch; in Reyes also a mesh
    /// triangle or quad).
    pub per_prim: u64,
    /// Splits of all primitives together.
    pub per_strip: u64,
    /// Pieces waiting to be processed: bounds memory whatever the bounds above
    /// allow (a piece is ~0.7–0.9 KB, so 2^17 of them ≈ 120 MB).
    pub pending: usize,
    /// Pixels that pieces drawn unflat (at a bound or the depth limit) may cover
    /// together, counted by their raster bounds within the strip: a triangle hider's
    /// work grows with the area its triangles cover, and the unflat pieces of a
    /// patch with a control point at 3e38 are each as large as the screen (tens of
    /// thousands of them kept a 640×480 render busy for minutes). Pieces beyond it
    /// are left out.
    pub forced_area: f64,
}

impl Caps {
    /// Bounds for the raster region `[x0, y0, x1, y1]` (a strip plus its margin).
    pub fn for_region(region: [f64; 4]) -> Caps {
        let [x0, y0, x1, y1] = region;
        let px = ((x1 - x0).max(0.0) * (y1 - y0).max(0.0)).min(1e12) as u64;
        Caps {
            per_prim: 4096 + px / 4,
            per_strip: 16384 + 4 * px,
            pending: 1 << 17,
            forced_area: 16.0 * px as f64,
        }
    }
}
