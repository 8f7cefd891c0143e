//! The covered samples of a tile as the fill finds them: runs of one pixel's samples
//! on one sub-scanline that see the same polygon.
//!
//! With per-pixel shading (shading rate ≥ 1, MSAA-style) a run is sorted at once
//! into what shading needs: a *hit* (the first of the pixel's samples on that
//! polygon: shaded, its colour given to the run) or a *copy* (a later run of a
//! polygon the pixel already has a hit for: it takes that sample's colour). Doing it
//! as the fill goes saves a list of every run and a second pass over it. With
//! per-sample shading the runs are kept as they are and every sample becomes a hit
//! afterwards.

use super::shade::PolyHit;

/// A run of covered samples of one pixel and sub-scanline that see the same
/// polygon: the first one's index, sub-scanline and x (kept so shading needs no
/// index arithmetic to find the position again).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Covered {
    pub sample: u32,
    /// Samples in the run: `sample .. sample + n`.
    pub n: u32,
    /// The pixel's first sample.
    pub pixel: u32,
    pub line: u32,
    pub x: f64,
}

/// Where the last run went, so that the next sample can extend it.
#[derive(Clone, Copy, Debug, Default)]
enum Last {
    #[default]
    None,
    Hit {
        pixel: u32,
        line: u32,
    },
    Copy {
        pixel: u32,
        line: u32,
    },
}

/// A position in a [`Runs`], to go back to when a line is redone.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Mark {
    covered: usize,
    hits: usize,
    copies: usize,
    n_covered: u64,
}

/// The tile's covered samples, as runs or as hits and copies (see the module doc).
#[derive(Debug, Default)]
pub(crate) struct Runs {
    per_pixel: bool,
    /// Per-sample shading: the runs themselves.
    pub covered: Vec<Covered>,
    /// Per-pixel shading: the shaded runs…
    pub hits: Vec<PolyHit>,
    /// …and the (source sample, first destination, count) colour copies.
    pub copies: Vec<(u32, u32, u32)>,
    /// Covered samples so far.
    pub n_covered: u64,
    last: Last,
}

impl Runs {
    /// Empties the lists for a new tile, shaded per pixel or per sample.
    pub fn reset(&mut self, per_pixel: bool) {
        self.per_pixel = per_pixel;
        self.covered.clear();
        self.hits.clear();
        self.copies.clear();
        self.n_covered = 0;
        self.last = Last::None;
    }

    pub fn mark(&self) -> Mark {
        Mark {
            covered: self.covered.len(),
            hits: self.hits.len(),
            copies: self.copies.len(),
            n_covered: self.n_covered,
        }
    }

    /// Forgets the runs added since `m`, calling `clear` on each one's samples.
    pub fn rewind(&mut self, m: Mark, mut clear: impl FnMut(std::ops::Range<usize>)) {
        for c in &self.covered[m.covered..] {
            clear(c.sample as usize..(c.sample + c.n) as usize);
        }
        for h in &self.hits[m.hits..] {
            clear(h.sample as usize..(h.sample + h.n) as usize);
        }
        for &(_, dst, n) in &self.copies[m.copies..] {
            clear(dst as usize..(dst + n) as usize);
        }
        self.covered.truncate(m.covered);
        self.hits.truncate(m.hits);
        self.copies.truncate(m.copies);
        self.n_covered = m.n_covered;
        self.last = Last::None;
    }

    /// A new run of the `n` samples from `k` (ids already in `ids`) of the pixel
    /// whose first sample is `pixel`, on sub-scanline `line`, the first at raster x.
    #[inline]
    pub fn push_run(&mut self, ids: &[u32], k: usize, n: usize, pixel: usize, line: u32, x: f64) {
        self.n_covered += n as u64;
        let (pixel_u, n_u) = (pixel as u32, n as u32);
        if !self.per_pixel {
            self.covered.push(Covered {
                sample: k as u32,
                n: n_u,
                pixel: pixel_u,
                line,
                x,
            });
            return;
        }
        let p = ids[k];
        // The pixel's first sample on this polygon is shaded; later runs on it
        // take its colour.
        if let Some(j) = ids[pixel..k].iter().position(|&q| q == p) {
            self.copies.push(((pixel + j) as u32, k as u32, n_u));
            self.last = Last::Copy {
                pixel: pixel_u,
                line,
            };
        } else {
            self.hits.push(PolyHit {
                sample: k as u32,
                poly: p,
                n: n_u,
                line,
                x,
            });
            self.last = Last::Hit {
                pixel: pixel_u,
                line,
            };
        }
    }

    /// Covered sample `k` (its id already in `ids`): it extends the last run if that
    /// is the same pixel, line and polygon and ends at `k`, else starts one.
    #[inline]
    pub fn push_sample(&mut self, ids: &[u32], k: usize, pixel: usize, line: u32, x: f64) {
        let pixel_u = pixel as u32;
        let extended = if !self.per_pixel {
            match self.covered.last_mut() {
                Some(c)
                    if c.line == line
                        && c.pixel == pixel_u
                        && (c.sample + c.n) as usize == k
                        && ids[c.sample as usize] == ids[k] =>
                {
                    c.n += 1;
                    true
                }
                _ => false,
            }
        } else {
            match self.last {
                Last::Hit {
                    pixel: lp,
                    line: ll,
                } if lp == pixel_u && ll == line => {
                    let h = self.hits.last_mut().expect("a hit was pushed");
                    let ok = (h.sample + h.n) as usize == k && ids[h.sample as usize] == ids[k];
                    if ok {
                        h.n += 1;
                    }
                    ok
                }
                Last::Copy {
                    pixel: lp,
                    line: ll,
                } if lp == pixel_u && ll == line => {
                    let c = self.copies.last_mut().expect("a copy was pushed");
                    let ok = (c.1 + c.2) as usize == k && ids[c.1 as usize] == ids[k];
                    if ok {
                        c.2 += 1;
                    }
                    ok
                }
                _ => false,
            }
        };
        if extended {
            self.n_covered += 1;
        } else {
            self.push_run(ids, k, 1, pixel, line, x);
        }
    }
}
