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
}

impl ActiveEdges {
    /// Moves the table to sub-scanline `line` at height `y`.
    pub fn advance(&mut self, et: &EdgeTable, line: u32, y: f64) {
        // Retire edges whose lower end lies at or above this line.
        let mut k = 0;
        for i in 0..self.ids.len() {
            let e = self.ids[i];
            if et.last[e as usize] > line {
                self.ids[k] = e;
                k += 1;
            }
        }
        self.ids.truncate(k);
        // Enter the edges of this line's bucket (at the end; the sort places them).
        while self.next < et.order.len() && et.first[et.order[self.next] as usize] <= line {
            let e = et.order[self.next];
            if et.last[e as usize] > line {
                self.ids.push(e);
            }
            self.next += 1;
        }
        self.xs.clear();
        self.xs.extend(self.ids.iter().map(|&e| et.x_at(e, y)));
        // Insertion sort on (x, id): a total order, so the AET of a line is a pure
        // function of the line whatever the previous order was.
        for i in 1..self.ids.len() {
            let (e, x) = (self.ids[i], self.xs[i]);
            let mut j = i;
            while j > 0 && (self.xs[j - 1] > x || (self.xs[j - 1] == x && self.ids[j - 1] > e)) {
                self.ids[j] = self.ids[j - 1];
                self.xs[j] = self.xs[j - 1];
                j -= 1;
            }
            self.ids[j] = e;
            self.xs[j] = x;
        }
    }
}
