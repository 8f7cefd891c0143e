//! What the bucket loop splits and dices: a piece of a bicubic patch (and of the
//! meshes diced as bilinear patches, [`super::prim`]) or of a quadric
//! ([`super::qprim`]). Both follow the same bound / split / dice rules and the same
//! crack-free edge discipline; this enum only dispatches.

use super::prim::{Bound, Decision, Dir, Frustum, Prim, View};
use super::qprim::QPrim;

// Pieces travel boxed (`bucket::Item::Prim(Box<Piece>)`) and most are patches:
// boxing the larger variant too would add an allocation per split for nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum Piece {
    Patch(Prim),
    Quadric(QPrim),
}

impl Piece {
    #[inline]
    pub fn src(&self) -> u32 {
        match self {
            Piece::Patch(p) => p.src,
            Piece::Quadric(q) => q.src,
        }
    }

    #[inline]
    pub fn path(&self) -> u64 {
        match self {
            Piece::Patch(p) => p.path,
            Piece::Quadric(q) => q.path,
        }
    }

    /// The raster bound, grown by `grow` (the displacement bound).
    pub fn bound(&self, view: &View, grow: f32) -> Option<Bound> {
        match self {
            Piece::Patch(p) => p.bound(view, grow),
            Piece::Quadric(q) => q.bound(view, grow),
        }
    }

    pub fn decide(
        &mut self,
        view: &View,
        side: f64,
        grow: f32,
        frustum: &Frustum,
        max_grid: u32,
    ) -> Decision {
        match self {
            Piece::Patch(p) => p.decide(view, side, grow, frustum, max_grid),
            Piece::Quadric(q) => q.decide(view, side, grow, frustum, max_grid),
        }
    }

    pub fn forced(&mut self, view: &View, side: f64, eye: bool) -> Decision {
        match self {
            Piece::Patch(p) => p.forced(view, side, eye),
            Piece::Quadric(q) => q.forced(view, side, eye),
        }
    }

    pub fn split(&self, dir: Dir, eye: bool) -> (Piece, Piece) {
        match self {
            Piece::Patch(p) => {
                let (a, b) = p.split(dir, eye);
                (Piece::Patch(a), Piece::Patch(b))
            }
            Piece::Quadric(q) => {
                let (a, b) = q.split(dir, eye);
                (Piece::Quadric(a), Piece::Quadric(b))
            }
        }
    }

    /// The piece's rectangle of its source's (u, v) domain, [u0, u1, v0, v1].
    pub fn dom(&self) -> [f64; 4] {
        match self {
            Piece::Patch(p) => p.dom.map(f64::from),
            Piece::Quadric(q) => q.dom,
        }
    }
}
