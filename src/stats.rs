//! Counters and stage timings, summed over strips (thread time, not wall time).

use std::fmt;
use std::time::Duration;

use crate::shading::ShadingStats;

#[derive(Clone, Debug, Default)]
pub struct Stats {
    pub triangles_in: u64,
    pub triangles_culled: u64,
    pub triangles_clipped: u64,
    /// Triangle/tile pairs the hider looked at.
    pub triangle_tiles: u64,
    /// Point-in-triangle tests made.
    pub sample_tests: u64,
    /// Samples resolved (including filter margins, which neighbouring tiles share).
    pub samples: u64,
    pub samples_covered: u64,
    pub points_shaded: u64,
    /// Lane–Carpenter patch pieces split, and flat quads produced (summed over
    /// strips: a patch crossing strips is subdivided in each).
    pub patch_splits: u64,
    pub patch_quads: u64,
    /// Patch pieces emitted unflat because a work bound of [`crate::caps`] was
    /// reached.
    pub patch_capped: u64,
    /// Unflat patch pieces left out once their area budget was spent.
    pub patch_dropped: u64,
    /// The flatness and (Reyes) shading rate asked for, when below the smallest
    /// used and so clamped ([`crate::patchscan::MIN_FLATNESS`],
    /// [`crate::hider::reyes::MIN_SHADING_RATE`]).
    pub flatness_clamped: Option<f32>,
    pub shading_rate_clamped: Option<f32>,
    /// The memory estimate made before rendering (bytes; [`crate::memory`]).
    pub memory_estimate: u64,
    pub strips: u64,
    pub tiles: u64,
    pub pixels: u64,
    /// Scan-line hider: edges entered into edge tables.
    pub edges: u64,
    /// Scan-line hider: spans (runs between active edges) walked.
    pub spans: u64,
    /// Scan-line hider: plane (1/z) evaluations made to order polygons.
    pub depth_evals: u64,
    /// Evaluations skipped by reusing the previous sub-scanline's order (Romney).
    pub depth_evals_saved_depth_coherence: u64,
    /// Evaluations skipped because polygons were in the invisible table (Crocker).
    pub depth_evals_saved_invisibility: u64,
    /// Polygon × sub-scanline entries in the invisible table.
    pub invisible_polygon_lines: u64,
    /// Sub-scanlines redone after an invisible polygon proved visible.
    pub line_redos: u64,
    pub t_load: Duration,
    pub t_project: Duration,
    pub t_subdivide: Duration,
    pub t_hide: Duration,
    pub t_shade: Duration,
    pub t_filter: Duration,
    /// The sink's work on finished strips on the workers (EXR block compression).
    pub t_encode: Duration,
    pub t_write: Duration,
    pub t_total: Duration,
    // --- Reyes hider (src/hider/reyes); zero for the other hiders. ---
    /// Primitives (patches, mesh quads and triangles as bilinear patches) taken up
    /// by strips.
    pub reyes_prims: u64,
    /// Splits made (each makes two children).
    pub reyes_split: u64,
    /// Primitives culled against the frustum (hull outside a side, near or far plane).
    pub reyes_culled: u64,
    /// Splits of primitives spanning the eye plane, and pieces diced at the limit
    /// (their micropolygons reaching behind the eye plane culled).
    pub reyes_eye_split: u64,
    pub reyes_eye_diced: u64,
    /// Pieces diced as they were because a work bound was reached (split depth, or
    /// the per-primitive, per-strip or pending bound of [`crate::caps`]).
    pub reyes_capped: u64,
    /// Primitives and grids skipped in a bucket because they lay behind its z-buffer.
    pub reyes_prims_occluded: u64,
    pub reyes_grids_occluded: u64,
    pub reyes_grids: u64,
    pub reyes_upolys: u64,
    /// Micropolygon triangles culled: back-facing or zero-area, per bucket.
    pub reyes_upolys_culled: u64,
    /// Micropolygons whose vertices a strip shaded: those meeting its sample rows
    /// that can win a sample (a grid across a strip boundary counts in each strip
    /// only for its part there).
    pub reyes_upolys_shaded: u64,
    /// Micropolygon × bucket pairs sampled.
    pub reyes_upolys_sampled: u64,
    /// Grid vertices moved by displacement shaders, and those of them moved further
    /// than their material's `displacement_bound` (a grid across strips is
    /// displaced in each).
    pub reyes_displaced: u64,
    pub reyes_displace_exceeded: u64,
    /// Splitting and bounding pieces, popping the bucket queue included (read once
    /// per run of pieces, not per piece: `hider::reyes::bucket`), and dicing.
    pub t_reyes_split: Duration,
    pub t_reyes_dice: Duration,
    /// Shade-tree programs run and lights evaluated or skipped (src/shading).
    pub shading: ShadingStats,
    // --- The skip audit: work done only when the scene or output needs it. ---
    /// Samples whose depth was interpolated for the output alone (the scan-line
    /// hider settles pure spans without depth when the sink keeps none: PNG).
    pub depth_samples: u64,
    /// Shaded points whose texture coordinates (s, t, u, v, their derivatives)
    /// were interpolated: only for shaders that read them.
    pub st_points: u64,
    /// Reyes: grids that kept per-vertex opacity, and transparent fragments
    /// composited (both zero when every shaded surface is opaque).
    pub transparent_grids: u64,
    pub transparent_fragments: u64,
    /// Textures the scene's shaders name, and those a render opened (read from
    /// disk): only look-ups by shaded points open a texture.
    pub textures_referenced: u64,
    pub textures_opened: u64,
    /// Shadow maps and the ray-casting BVH built for the render (src/shadows.rs).
    pub shadows: crate::shadows::ShadowStats,
    /// Messages to show once (deduplicated).
    pub warnings: Vec<String>,
}

impl Stats {
    /// Adds the per-strip counters and times of `o`.
    pub fn merge(&mut self, o: &Stats) {
        self.triangle_tiles += o.triangle_tiles;
        self.sample_tests += o.sample_tests;
        self.samples += o.samples;
        self.samples_covered += o.samples_covered;
        self.points_shaded += o.points_shaded;
        self.patch_splits += o.patch_splits;
        self.patch_quads += o.patch_quads;
        self.patch_capped += o.patch_capped;
        self.patch_dropped += o.patch_dropped;
        self.t_subdivide += o.t_subdivide;
        self.strips += o.strips;
        self.tiles += o.tiles;
        self.pixels += o.pixels;
        self.edges += o.edges;
        self.spans += o.spans;
        self.depth_evals += o.depth_evals;
        self.depth_evals_saved_depth_coherence += o.depth_evals_saved_depth_coherence;
        self.depth_evals_saved_invisibility += o.depth_evals_saved_invisibility;
        self.invisible_polygon_lines += o.invisible_polygon_lines;
        self.line_redos += o.line_redos;
        self.t_hide += o.t_hide;
        self.t_shade += o.t_shade;
        self.t_filter += o.t_filter;
        self.t_encode += o.t_encode;
        self.t_write += o.t_write;
        self.reyes_prims += o.reyes_prims;
        self.reyes_split += o.reyes_split;
        self.reyes_culled += o.reyes_culled;
        self.reyes_eye_split += o.reyes_eye_split;
        self.reyes_eye_diced += o.reyes_eye_diced;
        self.reyes_capped += o.reyes_capped;
        self.reyes_prims_occluded += o.reyes_prims_occluded;
        self.reyes_grids_occluded += o.reyes_grids_occluded;
        self.reyes_grids += o.reyes_grids;
        self.reyes_upolys += o.reyes_upolys;
        self.reyes_upolys_culled += o.reyes_upolys_culled;
        self.reyes_upolys_shaded += o.reyes_upolys_shaded;
        self.reyes_upolys_sampled += o.reyes_upolys_sampled;
        self.reyes_displaced += o.reyes_displaced;
        self.reyes_displace_exceeded += o.reyes_displace_exceeded;
        self.t_reyes_split += o.t_reyes_split;
        self.t_reyes_dice += o.t_reyes_dice;
        self.shading.merge(&o.shading);
        self.depth_samples += o.depth_samples;
        self.st_points += o.st_points;
        self.transparent_grids += o.transparent_grids;
        self.transparent_fragments += o.transparent_fragments;
        for w in &o.warnings {
            self.warn(w);
        }
    }

    /// The skip audit: what this render did not compute, and why (`--stats`,
    /// section "skipped").
    pub fn skipped(&self) -> String {
        let sh = &self.shading;
        let lights_unused = sh.lights.iter().filter(|l| l.evaluated == 0).count();
        [
            "skipped (work a render does only when the scene or the output needs it):".to_string(),
            format!(
                "  depth samples      {:>14}  (interpolated for the output only when it keeps depth: EXR, not PNG)",
                self.depth_samples
            ),
            format!(
                "  (s,t) points       {:>14}  (texture coordinates interpolated only for shaders that read s, t, u, v)",
                self.st_points
            ),
            format!(
                "  lights skipped     {:>14}  (light × chunk pairs the light could not reach; {} of {} lights never evaluated)",
                sh.lights_skipped(),
                lights_unused,
                sh.lights.len()
            ),
            format!(
                "  textures opened    {:>14}  (of {} referenced: a texture is read only when a shaded point looks it up)",
                self.textures_opened, self.textures_referenced
            ),
            format!(
                "  transparent grids  {:>14}  (Reyes keeps opacity and composites fragments only for surfaces with Oi < 1)",
                self.transparent_grids
            ),
            format!(
                "  transparent frags  {:>14}  (fragments composited front to back)",
                self.transparent_fragments
            ),
            format!(
                "  shadow maps        {:>14}  (built only for lights that cast shadows; {} BVH triangles, for ray-traced shadows only)",
                self.shadows.maps, self.shadows.bvh_triangles
            ),
        ]
        .join("\n")
    }

    /// Records `msg` to be shown once.
    pub fn warn(&mut self, msg: &str) {
        if !self.warnings.iter().any(|w| w == msg) {
            self.warnings.push(msg.to_string());
        }
    }
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = |d: Duration| d.as_secs_f64();
        writeln!(
            f,
            "stage times (s; hide/shade/filter are summed over threads):"
        )?;
        writeln!(f, "  load     {:10.3}", s(self.t_load))?;
        writeln!(f, "  project  {:10.3}", s(self.t_project))?;
        writeln!(f, "  subdiv   {:10.3}", s(self.t_subdivide))?;
        writeln!(f, "  hide     {:10.3}", s(self.t_hide))?;
        writeln!(f, "  shade    {:10.3}", s(self.t_shade))?;
        writeln!(f, "  filter   {:10.3}", s(self.t_filter))?;
        writeln!(f, "  encode   {:10.3}", s(self.t_encode))?;
        writeln!(f, "  write    {:10.3}", s(self.t_write))?;
        writeln!(f, "  total    {:10.3} (wall)", s(self.t_total))?;
        writeln!(
            f,
            "memory estimate      {:>14} bytes ({:.1} MB)",
            self.memory_estimate,
            self.memory_estimate as f64 / 1e6
        )?;
        writeln!(f, "counts:")?;
        writeln!(f, "  triangles          {:>14}", self.triangles_in)?;
        writeln!(f, "  triangles culled   {:>14}", self.triangles_culled)?;
        writeln!(f, "  triangles clipped  {:>14}", self.triangles_clipped)?;
        writeln!(f, "  patch splits       {:>14}", self.patch_splits)?;
        writeln!(f, "  patch quads        {:>14}", self.patch_quads)?;
        writeln!(f, "  patch pieces capped{:>14}", self.patch_capped)?;
        writeln!(f, "  patch pieces left out{:>12}", self.patch_dropped)?;
        writeln!(f, "  strips             {:>14}", self.strips)?;
        writeln!(f, "  tiles              {:>14}", self.tiles)?;
        writeln!(f, "  triangle×tile      {:>14}", self.triangle_tiles)?;
        writeln!(f, "  sample tests       {:>14}", self.sample_tests)?;
        writeln!(f, "  samples            {:>14}", self.samples)?;
        writeln!(f, "  samples covered    {:>14}", self.samples_covered)?;
        writeln!(f, "  points shaded      {:>14}", self.points_shaded)?;
        if self.edges > 0 {
            writeln!(f, "  edges              {:>14}", self.edges)?;
            writeln!(f, "  spans              {:>14}", self.spans)?;
            writeln!(f, "  depth evaluations  {:>14}", self.depth_evals)?;
            writeln!(
                f,
                "  avoided (depth coh){:>14}",
                self.depth_evals_saved_depth_coherence
            )?;
            writeln!(
                f,
                "  avoided (invis coh){:>14}",
                self.depth_evals_saved_invisibility
            )?;
            writeln!(
                f,
                "  invisible poly×line{:>14}",
                self.invisible_polygon_lines
            )?;
            writeln!(f, "  line redos         {:>14}", self.line_redos)?;
        }
        write!(f, "  pixels             {:>14}", self.pixels)?;
        if self.reyes_prims > 0 {
            writeln!(f)?;
            writeln!(
                f,
                "reyes (strips re-derive shared primitives, so counts include repeats):"
            )?;
            writeln!(
                f,
                "  split    {:10.3} s   dice {:10.3} s",
                s(self.t_reyes_split),
                s(self.t_reyes_dice)
            )?;
            writeln!(f, "  primitives         {:>14}", self.reyes_prims)?;
            writeln!(f, "  prims split        {:>14}", self.reyes_split)?;
            writeln!(f, "  prims culled       {:>14}", self.reyes_culled)?;
            writeln!(f, "  eye splits         {:>14}", self.reyes_eye_split)?;
            writeln!(f, "  eye-limit diced    {:>14}", self.reyes_eye_diced)?;
            writeln!(f, "  pieces capped      {:>14}", self.reyes_capped)?;
            writeln!(f, "  prims occluded     {:>14}", self.reyes_prims_occluded)?;
            writeln!(f, "  grids diced        {:>14}", self.reyes_grids)?;
            writeln!(f, "  grids occluded     {:>14}", self.reyes_grids_occluded)?;
            writeln!(f, "  upolys created     {:>14}", self.reyes_upolys)?;
            writeln!(f, "  upolys shaded      {:>14}", self.reyes_upolys_shaded)?;
            writeln!(f, "  upolys culled      {:>14}", self.reyes_upolys_culled)?;
            if self.reyes_displaced > 0 {
                writeln!(f, "  points displaced   {:>14}", self.reyes_displaced)?;
                writeln!(
                    f,
                    "  beyond their bound {:>14}",
                    self.reyes_displace_exceeded
                )?;
            }
            write!(f, "  upoly×bucket       {:>14}", self.reyes_upolys_sampled)?;
        }
        let sd = &self.shadows;
        write!(
            f,
            "\nshadows:\n  shadow maps        {:>14}  ({} faces, {} bytes, {:.3} s)\n  bvh triangles      {:>14}  ({} bytes, {:.3} s)\n  shadow rays        {:>14}",
            sd.maps,
            sd.faces,
            sd.map_bytes,
            s(sd.t_maps),
            sd.bvh_triangles,
            sd.bvh_bytes,
            s(sd.t_bvh),
            sd.rays
        )?;
        writeln!(f)?;
        write!(f, "{}", self.skipped())?;
        let sh = &self.shading;
        if !sh.shaders.is_empty() || !sh.lights.is_empty() {
            writeln!(f)?;
            write!(
                f,
                "shading (instructions: per chunk of ≤ 256 points; inst×pts: per point):"
            )?;
            let mut shaders = sh.shaders.clone();
            shaders.sort_by(|a, b| a.name.cmp(&b.name));
            for s in &shaders {
                let c = &s.compile;
                write!(
                    f,
                    "\n  {:<28} {} instrs ({} nodes, {} dead, {} folded, {} merged, {} removed)\n    points {:>12}  chunks {:>9}  instructions {:>11}  inst×pts {:>13}",
                    s.name,
                    s.point_instructions.checked_div(s.points).unwrap_or(0),
                    c.nodes,
                    c.nodes_dead,
                    c.folded,
                    c.merged,
                    c.dead_instrs,
                    s.points,
                    s.chunks,
                    s.instructions,
                    s.point_instructions
                )?;
            }
            let mut lights = sh.lights.clone();
            lights.sort_by(|a, b| a.name.cmp(&b.name));
            write!(
                f,
                "\n  lights evaluated   {:>14}  (light × chunk)\n  lights skipped     {:>14}  (could not reach the chunk)",
                sh.lights_evaluated(),
                sh.lights_skipped()
            )?;
            for l in &lights {
                write!(
                    f,
                    "\n    {:<26} evaluated {:>10}  skipped {:>10}",
                    l.name, l.evaluated, l.skipped
                )?;
            }
        }
        Ok(())
    }
}
