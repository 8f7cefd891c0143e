//! Counters and stage timings, summed over strips (thread time, not wall time).

use std::fmt;
use std::time::Duration;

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
    pub t_write: Duration,
    pub t_total: Duration,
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
        self.t_write += o.t_write;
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
        writeln!(f, "  write    {:10.3}", s(self.t_write))?;
        writeln!(f, "  total    {:10.3} (wall)", s(self.t_total))?;
        writeln!(f, "counts:")?;
        writeln!(f, "  triangles          {:>14}", self.triangles_in)?;
        writeln!(f, "  triangles culled   {:>14}", self.triangles_culled)?;
        writeln!(f, "  triangles clipped  {:>14}", self.triangles_clipped)?;
        writeln!(f, "  patch splits       {:>14}", self.patch_splits)?;
        writeln!(f, "  patch quads        {:>14}", self.patch_quads)?;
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
        write!(f, "  pixels             {:>14}", self.pixels)
    }
}
