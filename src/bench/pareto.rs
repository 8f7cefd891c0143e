//! The Pareto front of (time, error) points, and how far a point lies from it.
//!
//! A setting is Pareto-optimal when no other setting of the same scene is at least
//! as fast *and* at least as accurate, and strictly better in one of the two. The
//! front, read as a step function, gives the least time that reaches a given error:
//! `front_time(psnr) = min { t_q : psnr_q ≥ psnr }`. A setting "lies within 10 % in
//! time of the front" when its time is at most 1.1 × the front's time at its own
//! error.

/// One measured setting: time (s) and PSNR (dB; higher is better).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    pub seconds: f64,
    pub psnr: f64,
}

/// Indices of the Pareto-optimal points, by increasing time.
pub fn front(points: &[Point]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len()).collect();
    // By time, then best error first, so that a sweep keeps the first of equal times.
    order.sort_by(|&a, &b| {
        let (p, q) = (points[a], points[b]);
        p.seconds
            .total_cmp(&q.seconds)
            .then(q.psnr.total_cmp(&p.psnr))
            .then(a.cmp(&b))
    });
    let mut best = f64::NEG_INFINITY;
    let mut out = Vec::new();
    for i in order {
        // Sorted by time: a point is optimal iff it beats the error of every
        // faster (or equally fast and listed earlier) point.
        if points[i].psnr > best {
            best = points[i].psnr;
            out.push(i);
        }
    }
    out
}

/// The least time among `points` that reaches at least `psnr` dB, if any does.
pub fn front_time(points: &[Point], psnr: f64) -> Option<f64> {
    points
        .iter()
        .filter(|p| p.psnr >= psnr)
        .map(|p| p.seconds)
        .min_by(f64::total_cmp)
}

/// A point's time over the front's time at its error (1 = on the front).
pub fn time_ratio(points: &[Point], p: Point) -> f64 {
    match front_time(points, p.psnr) {
        Some(t) if t > 0.0 => p.seconds / t,
        _ => 1.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(seconds: f64, psnr: f64) -> Point {
        Point { seconds, psnr }
    }

    #[test]
    fn dominated_points_leave_the_front() {
        let p = [
            pt(1.0, 30.0),
            pt(2.0, 40.0),
            pt(1.5, 35.0),
            pt(2.5, 38.0), // slower and worse than (2, 40)
            pt(3.0, 45.0),
            pt(1.0, 29.0), // as fast as (1, 30), worse
        ];
        assert_eq!(front(&p), vec![0, 2, 1, 4]);
        assert_eq!(front_time(&p, 38.0), Some(2.0));
        assert_eq!(front_time(&p, 50.0), None);
        assert!((time_ratio(&p, p[3]) - 1.25).abs() < 1e-12);
        assert_eq!(time_ratio(&p, p[1]), 1.0);
    }
}
