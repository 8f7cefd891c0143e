//! The one batch interface between hiders and shading.
//!
//! A hider collects the visible points of one material — a scan-line run of
//! samples, or the vertices of a micropolygon grid — into a [`ShadingBatch`]:
//! structure of arrays, one slice per lane of each global. It fills only what the
//! material's programs read ([`ShadingBatch::needs`]), so a shader that never reads
//! the texture coordinates, the surface derivatives or the screen derivatives costs
//! the hider nothing for them.
//!
//! Conventions (RenderMan's, §12.1): positions and directions are in world space;
//! `N` and `Ng` are unit length and oriented as the surface is (the shader turns them
//! to the viewer with `faceforward`); `u`, `v` are the surface parameters and `s`,
//! `t` the texture coordinates; `du`, `dv` the parametric spacing between shaded
//! points; `dPdu`, `dPdv` the surface derivatives; `DxP` … `DyV` the derivatives per
//! raster pixel in x and y.

use glam::{Mat4, Vec3};

use super::eval::Arg;
use super::program::{Global, Needs};

const fn slots() -> ([u16; Global::ALL.len()], usize) {
    let mut base = [0u16; Global::ALL.len()];
    let mut next = 0usize;
    let mut i = 0;
    while i < Global::ALL.len() {
        base[i] = next as u16;
        next += if matches!(
            Global::ALL[i],
            Global::S
                | Global::T
                | Global::U
                | Global::V
                | Global::Du
                | Global::Dv
                | Global::DxS
                | Global::DyS
                | Global::DxT
                | Global::DyT
                | Global::DxU
                | Global::DyU
                | Global::DxV
                | Global::DyV
        ) {
            1
        } else {
            3
        };
        i += 1;
    }
    (base, next)
}

const SLOTS: ([u16; Global::ALL.len()], usize) = slots();

/// The screen derivatives a hider provides (of P, N, then s, t, u, v): computed
/// only if a program reads one.
pub const SCREEN_DERIVATIVES: &[Global] = &[
    Global::DxP,
    Global::DyP,
    Global::DxN,
    Global::DyN,
    Global::DxS,
    Global::DyS,
    Global::DxT,
    Global::DyT,
    Global::DxU,
    Global::DyU,
    Global::DxV,
    Global::DyV,
];

/// Globals a hider provides (the rest the shading runtime derives: I from P and
/// the eye, E, Cs and Os from the material, the light and atmosphere inputs).
pub const HIDER_GLOBALS: &[Global] = &[
    Global::P,
    Global::N,
    Global::Ng,
    Global::S,
    Global::T,
    Global::U,
    Global::V,
    Global::Du,
    Global::Dv,
    Global::DPdu,
    Global::DPdv,
    Global::DxP,
    Global::DyP,
    Global::DxN,
    Global::DyN,
    Global::DxS,
    Global::DyS,
    Global::DxT,
    Global::DyT,
    Global::DxU,
    Global::DyU,
    Global::DxV,
    Global::DyV,
];

/// Which globals are [`HIDER_GLOBALS`], by index.
const IS_HIDER: [bool; Global::ALL.len()] = {
    let mut t = [false; Global::ALL.len()];
    let mut i = 0;
    while i < HIDER_GLOBALS.len() {
        t[HIDER_GLOBALS[i] as usize] = true;
        i += 1;
    }
    t
};

/// The shading inputs of a batch of points, structure of arrays.
#[derive(Clone, Debug)]
pub struct ShadingBatch {
    len: usize,
    needs: Needs,
    lanes: Vec<Vec<f32>>,
    /// Globals set to one value for the whole batch instead of per point.
    uniform: [Option<Vec3>; Global::ALL.len()],
    /// The object's own space, for `transform(…, "object")`.
    pub object_to_world: Mat4,
}

impl Default for ShadingBatch {
    fn default() -> Self {
        ShadingBatch {
            len: 0,
            needs: Needs::NONE,
            lanes: vec![Vec::new(); SLOTS.1],
            uniform: [None; Global::ALL.len()],
            object_to_world: Mat4::IDENTITY,
        }
    }
}

impl ShadingBatch {
    /// Starts a batch of `len` points that must provide `needs` (the material's
    /// [`super::Material::needs`]). Storage is kept from batch to batch.
    pub fn begin(&mut self, needs: Needs, len: usize) {
        // Globals a hider computes together are provided together.
        const GROUPS: &[&[Global]] = &[
            &[Global::S, Global::T, Global::U, Global::V],
            &[Global::Du, Global::Dv],
            &[Global::DPdu, Global::DPdv],
            &[Global::DxP, Global::DyP],
            &[Global::DxN, Global::DyN],
            SCREEN_DERIVATIVES.split_at(4).1,
        ];
        let mut needs = needs;
        for g in GROUPS {
            if needs.any(g) {
                for &x in *g {
                    needs = needs.with(x);
                }
            }
        }
        self.len = len;
        self.needs = needs;
        self.uniform = [None; Global::ALL.len()];
        self.object_to_world = Mat4::IDENTITY;
        self.size_lanes();
    }

    /// Grows the lanes of every global the batch provides to its length. They are
    /// never shrunk: only points below the length are read, each as the hider set
    /// it, so a lane that is long enough already (from an earlier batch) needs no
    /// writes at all — [`ShadingBatch::extend`] is called once per Reyes grid.
    fn size_lanes(&mut self) {
        for &g in HIDER_GLOBALS {
            if self.needs.has(g) {
                let b = SLOTS.0[g as usize] as usize;
                for lane in &mut self.lanes[b..b + g.lanes()] {
                    if lane.len() < self.len {
                        lane.resize(self.len, 0.0);
                    }
                }
            }
        }
    }

    /// Appends `by` points to the batch and returns the index of the first: a
    /// hider gathering several pieces of the same material into one batch (Reyes
    /// grids) writes each at its own offset. The points set so far are kept; the
    /// new ones are the hider's to set, as after [`ShadingBatch::begin`].
    pub fn extend(&mut self, by: usize) -> usize {
        let at = self.len;
        self.len += by;
        self.size_lanes();
        at
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// What the batch must provide.
    pub fn needs(&self) -> Needs {
        self.needs
    }

    #[inline]
    pub fn has(&self, g: Global) -> bool {
        self.needs.has(g)
    }

    /// Sets the triple `g` at point `i`.
    #[inline]
    pub fn set(&mut self, g: Global, i: usize, v: Vec3) {
        let b = SLOTS.0[g as usize] as usize;
        self.lanes[b][i] = v.x;
        self.lanes[b + 1][i] = v.y;
        self.lanes[b + 2][i] = v.z;
    }

    /// Sets the float `g` at point `i`.
    #[inline]
    pub fn set1(&mut self, g: Global, i: usize, v: f32) {
        self.lanes[SLOTS.0[g as usize] as usize][i] = v;
    }

    /// Lane `k` of `g`, to fill in place.
    pub fn lane_mut(&mut self, g: Global, k: usize) -> &mut [f32] {
        &mut self.lanes[SLOTS.0[g as usize] as usize + k][..self.len]
    }

    /// The three lanes of the triple `g`.
    pub fn lanes3_mut(&mut self, g: Global) -> [&mut [f32]; 3] {
        let b = SLOTS.0[g as usize] as usize;
        let len = self.len;
        let (_, rest) = self.lanes.split_at_mut(b);
        let (x, rest) = rest.split_first_mut().expect("three lanes");
        let (y, rest) = rest.split_first_mut().expect("three lanes");
        let z = &mut rest[0];
        [&mut x[..len], &mut y[..len], &mut z[..len]]
    }

    /// Copies the lanes of the triple `from` into those of `to` at points `r` (a
    /// hider whose two globals have the same values there: N and Ng of a smooth
    /// surface).
    pub fn copy_lanes3(&mut self, from: Global, to: Global, r: std::ops::Range<usize>) {
        let (a, b) = (
            SLOTS.0[from as usize] as usize,
            SLOTS.0[to as usize] as usize,
        );
        for k in 0..3 {
            let (src, dst) = if a < b {
                let (lo, hi) = self.lanes.split_at_mut(b);
                (&lo[a + k], &mut hi[k])
            } else {
                let (lo, hi) = self.lanes.split_at_mut(a);
                (&hi[k], &mut lo[b + k])
            };
            dst[r.clone()].copy_from_slice(&src[r.clone()]);
        }
    }

    /// The triple `g` at point `i` (as set).
    pub fn get(&self, g: Global, i: usize) -> Vec3 {
        if let Some(u) = self.uniform[g as usize] {
            return u;
        }
        let b = SLOTS.0[g as usize] as usize;
        Vec3::new(self.lanes[b][i], self.lanes[b + 1][i], self.lanes[b + 2][i])
    }

    /// Gives `g` one value for every point of the batch (a float global takes the
    /// x component).
    pub fn set_uniform(&mut self, g: Global, v: Vec3) {
        self.uniform[g as usize] = Some(v);
    }

    /// `g` over points `r` as an evaluator argument (`None` if not provided).
    pub(crate) fn arg(&self, g: Global, r: std::ops::Range<usize>) -> Option<Arg<'_>> {
        if let Some(u) = self.uniform[g as usize] {
            return Some(if g.lanes() == 1 {
                Arg::uniform1(u.x)
            } else {
                Arg::uniform3(u)
            });
        }
        if !self.needs.has(g) || !IS_HIDER[g as usize] {
            return None;
        }
        let b = SLOTS.0[g as usize] as usize;
        Some(if g.lanes() == 1 {
            Arg::varying1(&self.lanes[b][r])
        } else {
            Arg::varying3([
                &self.lanes[b][r.clone()],
                &self.lanes[b + 1][r.clone()],
                &self.lanes[b + 2][r],
            ])
        })
    }
}
