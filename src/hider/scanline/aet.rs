//! The active-edge table (AET) of Foley et al. §15.6: the edges that cross the
//! current sub-scanline, kept sorted by x.
//!
//! From one sub-scanline to the next, edges whose y-max has been passed retire,
//! edges whose bucket in the edge table is reached enter, and every x is recomputed
//! from the edge's origin (not accumulated, so strips agree bit for bit). The order
//! changes only where edges crossed or entered, so the list is nearly sorted and an
//! insertion sort restores it in about linear time.

use super::tables::EdgeTable;

#[derive(Default)]
pub(crate) struct ActiveEdges {
    /// Edge ids, sorted by (x, id).
    pub ids: Vec<u32>,
    /// Their intercepts with the current sub-scanline.
    pub xs: Vec<f64>,
    /// Next unread position in the edge table's bucket order.
    next: usize,
    /// Scratch: the edges entering on this line, and the merge output.
    new_ids: Vec<u32>,
    new_xs: Vec<f64>,
    merge_ids: Vec<u32>,
    merge_xs: Vec<f64>,
}

impl ActiveEdges {
    /// Empties the table for a new tile (keeping its storage).
    pub fn reset(&mut self) {
        self.ids.clear();
        self.xs.clear();
        self.next = 0;
    }

    /// Moves the table to sub-scanline `line` at height `y`.
    pub fn advance(&mut self, et: &EdgeTable, line: u32, y: f64) {
        // Retire edges whose lower end lies at or above this line, and intercept
        // the survivors with this line, in one pass.
        let mut k = 0;
        self.xs.clear();
        for i in 0..self.ids.len() {
            let e = self.ids[i];
            if et.last[e as usize] > line {
                self.ids[k] = e;
                self.xs.push(et.x_at(e, y));
                k += 1;
            }
        }
        self.ids.truncate(k);
        // The survivors are nearly sorted (they only move where edges crossed):
        // insertion sort on (x, id), a total order, so the AET of a line is a pure
        // function of the line whatever the previous order was.
        insertion_sort(&mut self.ids, &mut self.xs);
        // The edges of this line's bucket are sorted on their own and merged in:
        // appending them and insertion-sorting would move each one across the whole
        // table (quadratic on lines where many edges start).
        self.new_ids.clear();
        self.new_xs.clear();
        while self.next < et.order.len() && et.first[et.order[self.next] as usize] <= line {
            let e = et.order[self.next];
            if et.last[e as usize] > line {
                self.new_ids.push(e);
                self.new_xs.push(et.x_at(e, y));
            }
            self.next += 1;
        }
        if self.new_ids.is_empty() {
            return;
        }
        insertion_sort(&mut self.new_ids, &mut self.new_xs);
        if self.new_ids.len() * 8 <= self.ids.len() {
            // A few entering edges (the usual line): each goes in at its place,
            // found by binary search, the tail shifted by a memmove — cheaper than
            // copying the whole table through a merge. Inserting them in order,
            // each after the previous, gives the merge's result.
            let mut from = 0;
            for (&e, &x) in self.new_ids.iter().zip(&self.new_xs) {
                let at = from
                    + self.ids[from..]
                        .iter()
                        .zip(&self.xs[from..])
                        .position(|(&a, &xa)| before(x, e, xa, a))
                        .unwrap_or(self.ids.len() - from);
                self.ids.insert(at, e);
                self.xs.insert(at, x);
                from = at + 1;
            }
            return;
        }
        let (old_ids, old_xs) = (std::mem::take(&mut self.ids), std::mem::take(&mut self.xs));
        let (mut i, mut j) = (0, 0);
        let mut ids = std::mem::take(&mut self.merge_ids);
        let mut xs = std::mem::take(&mut self.merge_xs);
        ids.clear();
        xs.clear();
        while i < old_ids.len() || j < self.new_ids.len() {
            let take_old = j == self.new_ids.len()
                || (i < old_ids.len()
                    && before(old_xs[i], old_ids[i], self.new_xs[j], self.new_ids[j]));
            if take_old {
                ids.push(old_ids[i]);
                xs.push(old_xs[i]);
                i += 1;
            } else {
                ids.push(self.new_ids[j]);
                xs.push(self.new_xs[j]);
                j += 1;
            }
        }
        self.ids = ids;
        self.xs = xs;
        self.merge_ids = old_ids;
        self.merge_xs = old_xs;
    }
}

/// The AET order: by x, then by edge id.
#[inline]
fn before(xa: f64, a: u32, xb: f64, b: u32) -> bool {
    xa < xb || (xa == xb && a < b)
}

fn insertion_sort(ids: &mut [u32], xs: &mut [f64]) {
    for i in 1..ids.len() {
        let (e, x) = (ids[i], xs[i]);
        let mut j = i;
        while j > 0 && before(x, e, xs[j - 1], ids[j - 1]) {
            ids[j] = ids[j - 1];
            xs[j] = xs[j - 1];
            j -= 1;
        }
        ids[j] = e;
        xs[j] = x;
    }
}
