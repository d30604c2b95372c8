//! The clearance rule of the any-angle search, checked exactly and fast.
//!
//! A segment `ab` is clear with clearance `r` when both ends lie inside the grid's
//! closed rectangle `[0, W s] x [0, H s]` and every obstacle square is at Euclidean
//! distance at least `r` from it, and never touches it (distance > 0, which matters
//! only for `r = 0`). Distances are [`segment_box_distance`], so the verdict is the
//! one [`crate::geometry::segment_clearance`] gives; only the squares that can be
//! within `r` are visited (a capsule scan, linear in the segment length), where
//! `segment_clearance` scans the whole bounding box.
//!
//! For the many checks of one search, a [`ClearanceMap`] precomputes which cells are
//! safe (nothing in them can break the rule) and which are doomed (everything in them
//! does), so a check reads a bit map along the segment and measures exactly only
//! near obstacles, and only the obstacle squares that can matter there: those within
//! the clearance of the cell that have a free neighbour (the nearest point of the
//! obstacles to a free point always lies on such a square). Both give the same
//! verdicts, which the tests cross-check.

use crate::geometry::{Point, point_segment_distance, segment_box_distance};
use crate::grid::Grid;

/// Whether the segment `ab` keeps `clearance_m` from every obstacle square (and never
/// touches one) and both ends lie inside the grid.
///
/// This is the rule the any-angle path is built and checked with. `clearance_m` must
/// be finite and non-negative; otherwise no segment is clear.
pub fn segment_is_clear(grid: &Grid, a: Point, b: Point, clearance_m: f64) -> bool {
    let well_posed = clearance_m.is_finite() && clearance_m >= 0.0;
    if !(well_posed && inside(grid, a) && inside(grid, b)) {
        return false;
    }
    let s = grid.cell_size();
    let r = clearance_m;
    // A square whose centre is nearer than r is nearer than r; one whose centre is at
    // least r + s/sqrt(2) away is at least r away. Only the band between needs the
    // exact distance.
    let far = r + s * std::f64::consts::FRAC_1_SQRT_2 * (1.0 + 1e-9) + 1e-9 * s;
    for_each_obstacle_near(grid, a, b, r, |lo, hi| {
        let centre = Point::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y));
        let dc = point_segment_distance(centre, a, b);
        if dc < r {
            return false;
        }
        if dc >= far {
            return true;
        }
        let d = segment_box_distance(a, b, lo, hi);
        if r > 0.0 { d >= r } else { d > 0.0 }
    })
}

/// Whether a point keeps `clearance_m` from every obstacle square and lies inside the
/// grid (the rule of [`segment_is_clear`] for a segment of length zero).
pub fn point_is_clear(grid: &Grid, p: Point, clearance_m: f64) -> bool {
    segment_is_clear(grid, p, p, clearance_m)
}

/// Whether a point lies inside the grid's closed rectangle.
pub(crate) fn inside(grid: &Grid, p: Point) -> bool {
    let (w, h) = grid.extent_m();
    p.x >= 0.0 && p.y >= 0.0 && p.x <= w && p.y <= h
}

/// Visits the obstacle squares (`lo`, `hi` corners) that may lie within `radius` of
/// segment `ab`: every square at distance at most `radius` is visited, some a little
/// farther may be. Stops and returns false as soon as `visit` does.
pub(crate) fn for_each_obstacle_near(
    grid: &Grid,
    a: Point,
    b: Point,
    radius: f64,
    mut visit: impl FnMut(Point, Point) -> bool,
) -> bool {
    let s = grid.cell_size();
    let width = grid.width() as i64;
    let height = grid.height() as i64;
    let occupancy = grid.occupancy();
    // Pad every range a little so rounding never drops a square at distance radius.
    let pad = 1e-7 * s;
    let rr = radius.max(0.0) + pad;
    let (ymin, ymax) = (a.y.min(b.y), a.y.max(b.y));
    let row0 = (((ymin - rr) / s).floor() as i64).max(0);
    let row1 = (((ymax + rr) / s).floor() as i64).min(height - 1);
    let d = b - a;
    for row in row0..=row1 {
        let band_lo = row as f64 * s - rr;
        let band_hi = (row + 1) as f64 * s + rr;
        // The part of the segment whose y lies in the band, as an x-interval.
        let (x_lo, x_hi) = if d.y == 0.0 {
            (a.x.min(b.x), a.x.max(b.x))
        } else {
            let t0 = (band_lo - a.y) / d.y;
            let t1 = (band_hi - a.y) / d.y;
            let (t0, t1) = (t0.min(t1).max(0.0), t0.max(t1).min(1.0));
            if t0 > t1 {
                continue;
            }
            let (xa, xb) = (a.x + d.x * t0, a.x + d.x * t1);
            (xa.min(xb), xa.max(xb))
        };
        let col0 = (((x_lo - rr) / s).floor() as i64).max(0);
        let col1 = (((x_hi + rr) / s).floor() as i64).min(width - 1);
        if col0 > col1 {
            continue;
        }
        let base = (row * width) as usize;
        for col in col0..=col1 {
            if occupancy[base + col as usize] != 0 {
                continue;
            }
            let lo = Point::new(col as f64 * s, row as f64 * s);
            let hi = Point::new(lo.x + s, lo.y + s);
            if !visit(lo, hi) {
                return false;
            }
        }
    }
    true
}

/// The clearance rule of [`segment_is_clear`] for many segments on one grid.
///
/// A cell is "safe" when every obstacle square is at least `r` from all of its closed
/// square (and not touching it), so nothing inside it can break the rule. The map of
/// safe cells is computed once (a row pass and a column pass, O(cells x reach)), with
/// bit rows of unsafe cells per row and per column: a segment whose cells are all
/// safe is accepted by a word or two per row (or column) it crosses; otherwise its
/// supercover is walked and only obstacles around unsafe cells are measured exactly.
/// Same verdicts as [`segment_is_clear`], for callers that check many segments on one
/// grid (planners, string pulling): build it once, ask it often.
///
/// ```
/// use field_model::{Grid, Point};
/// use field_model::search::{ClearanceMap, segment_is_clear};
/// let g = Grid::from_ascii(&["......", "..##..", "......"], 1.0).unwrap();
/// let map = ClearanceMap::new(&g, 0.25);
/// let (a, b) = (Point::new(0.5, 0.5), Point::new(5.5, 0.5));
/// assert_eq!(map.segment_clear(a, b), segment_is_clear(&g, a, b, 0.25));
/// assert!(!map.segment_clear(Point::new(0.5, 1.5), Point::new(5.5, 1.5)));
/// ```
pub struct ClearanceMap<'a> {
    grid: &'a Grid,
    r: f64,
    /// The clearance is finite and non-negative; when it is not, no segment is clear
    /// (as with [`segment_is_clear`]).
    well_posed: bool,
    /// Window radius, in cells, holding every obstacle square nearer than `r` to a
    /// cell.
    reach: i64,
    safe: Vec<bool>,
    /// Cells every point of which is nearer than `r` to some obstacle square (the
    /// farthest point of the cell is): a segment touching one is not clear.
    doomed: Vec<bool>,
    /// Unsafe cells as bits, row by row (`row_words` words per row)...
    row_bits: Vec<u64>,
    row_words: usize,
    /// ... and column by column (`col_words` words per column), so a run of cells
    /// along either axis is asked with a word or two, from a map small enough to
    /// stay in cache.
    col_bits: Vec<u64>,
    col_words: usize,
    /// For each cell, the obstacle squares (row-major indices, ascending) that may come
    /// within `r` of a point of it: `near[near_start[i]..near_start[i + 1]]`. Only
    /// squares with a free 8-neighbour, and the cell's own square when it is an
    /// obstacle; empty for safe cells. Both empty when the lists would be too large
    /// (a clearance of many cells): then the whole window around the cell is measured.
    near_start: Vec<u32>,
    near: Vec<u32>,
}

impl<'a> ClearanceMap<'a> {
    /// The map for clearance `r` metres on `grid`. `r` must be finite and
    /// non-negative; otherwise no segment is clear, as with [`segment_is_clear`].
    pub fn new(grid: &'a Grid, r: f64) -> Self {
        Self::with_list_budget(grid, r, MAX_NEAR_ENTRIES)
    }

    /// [`Self::new`] with the near lists built only when they hold at most
    /// `max_entries` entries (the tests exercise both ways of measuring).
    pub(crate) fn with_list_budget(grid: &'a Grid, r: f64, max_entries: usize) -> Self {
        let well_posed = r.is_finite() && r >= 0.0;
        let r = if well_posed { r } else { 0.0 };
        let s = grid.cell_size();
        let reach = (r / s).ceil().clamp(0.0, 1e6) as i64 + 1;
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        // Strictly farther than r, with a margin for rounding: cells at exactly r are
        // left to the exact check. In cells, squared.
        let need = (r * (1.0 + 1e-9) + 1e-12 * s) / s;
        let need2 = need * need;
        let far = reach + 1;
        // Row pass: gap (in whole cells) from each cell to the nearest obstacle cell
        // in its row, as max(|dx| - 1, 0); `far` when none is within reach.
        // Strictly nearer than r, with the same margin, for doomed cells.
        let doom = ((r * (1.0 - 1e-9) - 1e-12 * s) / s).max(0.0);
        let doom2 = doom * doom;
        let occupancy = grid.occupancy();
        // Row pass: column distance |dx| from each cell to the nearest obstacle cell in
        // its row, capped at `far`.
        let mut dist = vec![far; w * h];
        for y in 0..h {
            let row = &occupancy[y * w..(y + 1) * w];
            let mut last: Option<usize> = None;
            for x in 0..w {
                if row[x] == 0 {
                    last = Some(x);
                }
                if let Some(l) = last {
                    dist[y * w + x] = ((x - l) as i64).min(far);
                }
            }
            let mut next: Option<usize> = None;
            for x in (0..w).rev() {
                if row[x] == 0 {
                    next = Some(x);
                }
                if let Some(n) = next {
                    dist[y * w + x] = dist[y * w + x].min(((n - x) as i64).min(far));
                }
            }
        }
        // Column pass over the rows within reach. Between the closed squares of cells
        // `dx, dy` apart the least distance has components max(|d| - 1, 0) and the
        // greatest (from the farther point of one cell) |d|.
        let mut safe = vec![true; w * h];
        let mut doomed = vec![false; w * h];
        for y in 0..h {
            let y0 = (y as i64 - reach).max(0) as usize;
            let y1 = ((y as i64 + reach) as usize).min(h - 1);
            for x in 0..w {
                let mut near2 = f64::INFINITY;
                let mut far2 = f64::INFINITY;
                for yy in y0..=y1 {
                    let dx = dist[yy * w + x];
                    if dx >= far {
                        continue;
                    }
                    let dy = (yy as i64 - y as i64).abs();
                    let (gx, gy) = ((dx - 1).max(0), (dy - 1).max(0));
                    near2 = near2.min((gx * gx + gy * gy) as f64);
                    far2 = far2.min((dx * dx + dy * dy) as f64);
                    if far2 < doom2 {
                        break; // Doomed, hence unsafe too: nothing more to learn.
                    }
                }
                safe[y * w + x] = !(near2 == 0.0 || near2 < need2);
                doomed[y * w + x] = far2 < doom2;
            }
        }
        let row_words = w.div_ceil(64);
        let col_words = h.div_ceil(64);
        let mut row_bits = vec![0u64; row_words * h];
        let mut col_bits = vec![0u64; col_words * w];
        for y in 0..h {
            for x in 0..w {
                if !safe[y * w + x] {
                    row_bits[y * row_words + x / 64] |= 1 << (x % 64);
                    col_bits[x * col_words + y / 64] |= 1 << (y % 64);
                }
            }
        }
        let (near_start, near) =
            near_lists(grid, &safe, reach, need2, max_entries).unwrap_or_default();
        Self {
            grid,
            r,
            well_posed,
            reach,
            safe,
            doomed,
            row_bits,
            row_words,
            col_bits,
            col_words,
            near_start,
            near,
        }
    }

    /// The grid.
    pub fn grid(&self) -> &'a Grid {
        self.grid
    }

    /// The clearance, metres (0 when the map was built with an ill-posed one).
    pub fn clearance(&self) -> f64 {
        self.r
    }

    /// Whether cell `(x, y)` is safe: inside the grid and every obstacle square at least
    /// the clearance (and more than nothing) from all of its closed square.
    #[inline]
    pub(crate) fn cell_safe(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && x < self.grid.width() as i64
            && y < self.grid.height() as i64
            && self.safe[y as usize * self.grid.width() as usize + x as usize]
    }

    /// Whether the segment is clear ([`segment_is_clear`] with this map's clearance).
    ///
    /// Marches along the axis the segment changes least in; in each row (or column)
    /// it crosses, the run of cells it may touch (padded by rounding slack) is asked
    /// for unsafe cells by one prefix count. Only unsafe cells are looked at: a doomed
    /// one the segment touches fails it, the others have the obstacles around them
    /// measured exactly against the whole segment.
    pub fn segment_clear(&self, a: Point, b: Point) -> bool {
        if !self.well_posed || !inside(self.grid, a) || !inside(self.grid, b) {
            return false;
        }
        const EPS: f64 = 1e-9;
        let s = self.grid.cell_size();
        let (w, h) = (self.grid.width() as i64, self.grid.height() as i64);
        let (ax, ay, bx, by) = (a.x / s, a.y / s, b.x / s, b.y / s);
        let by_rows = (bx - ax).abs() >= (by - ay).abs();
        let (u0, v0, u1, v1, nu, nv) = if by_rows {
            (ax, ay, bx, by, w, h)
        } else {
            (ay, ax, by, bx, h, w)
        };
        let (vmin, vmax) = (v0.min(v1), v0.max(v1));
        // Coordinates are non-negative (inside the grid), so truncation is floor for
        // everything that matters, and a value just below zero lands on 0 either way.
        let lo = ((vmin - EPS) as i64).max(0);
        let hi = ((vmax + EPS) as i64).min(nv - 1);
        let slope = if v1 != v0 { (u1 - u0) / (v1 - v0) } else { 0.0 };
        let (bits, words) = if by_rows {
            (&self.row_bits, self.row_words)
        } else {
            (&self.col_bits, self.col_words)
        };
        let seg = Measured::new(a, b, self.r, s);
        let lists = !self.near_start.is_empty();
        // The squares last measured (or the window last measured, without lists):
        // neighbouring cells share most of theirs.
        let mut done: &[u32] = &[];
        let mut done_window: Option<(i64, i64)> = None;
        for v in lo..=hi {
            let (ul, ur) = if v1 == v0 {
                (u0.min(u1), u0.max(u1))
            } else {
                // The part of the segment in this row (column), padded by rounding slack.
                let va = (v as f64 - EPS).max(vmin);
                let vb = (v as f64 + 1.0 + EPS).min(vmax);
                if va > vb {
                    continue;
                }
                let (ua, ub) = (u0 + slope * (va - v0), u0 + slope * (vb - v0));
                (ua.min(ub), ua.max(ub))
            };
            let c0 = ((ul - EPS) as i64).max(0);
            let c1 = ((ur + EPS) as i64).min(nu - 1);
            if c0 > c1 || !any_bit(bits, v as usize * words, c0 as usize, c1 as usize) {
                continue;
            }
            for c in c0..=c1 {
                let (x, y) = if by_rows { (c, v) } else { (v, c) };
                let i = (y * w + x) as usize;
                if self.safe[i] {
                    continue;
                }
                if self.doomed[i] {
                    let lo = Point::new(x as f64 * s, y as f64 * s);
                    let hi = Point::new(lo.x + s, lo.y + s);
                    if segment_box_distance(a, b, lo, hi) == 0.0 {
                        return false;
                    }
                }
                if lists {
                    let near =
                        &self.near[self.near_start[i] as usize..self.near_start[i + 1] as usize];
                    if !self.near_clear(&seg, near, done) {
                        return false;
                    }
                    done = near;
                } else {
                    if !self.window_clear(&seg, x, y, done_window) {
                        return false;
                    }
                    done_window = Some((x, y));
                }
            }
        }
        true
    }

    /// Whether every square of `near` not also in `done` (both ascending) keeps the
    /// clearance from the segment.
    fn near_clear(&self, seg: &Measured, near: &[u32], done: &[u32]) -> bool {
        let w = self.grid.width() as usize;
        let s = self.grid.cell_size();
        let mut k = 0;
        for &q in near {
            while k < done.len() && done[k] < q {
                k += 1;
            }
            if k < done.len() && done[k] == q {
                continue;
            }
            let (ox, oy) = ((q as usize % w) as f64, (q as usize / w) as f64);
            let lo = Point::new(ox * s, oy * s);
            if !seg.keeps_clear_of(lo, s) {
                return false;
            }
        }
        true
    }
}

impl ClearanceMap<'_> {
    /// Whether every obstacle square in the window around cell `(x, y)` (less the
    /// window around `done`, already measured) keeps the clearance from the segment.
    fn window_clear(&self, seg: &Measured, x: i64, y: i64, done: Option<(i64, i64)>) -> bool {
        let (w, h) = (self.grid.width() as i64, self.grid.height() as i64);
        let s = self.grid.cell_size();
        let occupancy = self.grid.occupancy();
        let k = self.reach;
        for oy in (y - k).max(0)..=(y + k).min(h - 1) {
            for ox in (x - k).max(0)..=(x + k).min(w - 1) {
                if let Some((px, py)) = done
                    && (ox - px).abs() <= k
                    && (oy - py).abs() <= k
                {
                    continue;
                }
                if occupancy[(oy * w + ox) as usize] != 0 {
                    continue;
                }
                if !seg.keeps_clear_of(Point::new(ox as f64 * s, oy as f64 * s), s) {
                    return false;
                }
            }
        }
        true
    }
}

/// Most entries the near lists of a [`ClearanceMap`] may hold (16 MB of them).
const MAX_NEAR_ENTRIES: usize = 4 << 20;

/// A segment prepared for measuring against many obstacle squares.
struct Measured {
    a: Point,
    b: Point,
    ab: crate::geometry::Vector,
    len2: f64,
    r: f64,
    r2: f64,
    far2: f64,
}

impl Measured {
    fn new(a: Point, b: Point, r: f64, s: f64) -> Self {
        let ab = b - a;
        // A square whose centre is at least `far` away is at least r away.
        let far = r + s * std::f64::consts::FRAC_1_SQRT_2 * (1.0 + 1e-9) + 1e-9 * s;
        Self {
            a,
            b,
            ab,
            len2: ab.norm_squared(),
            r,
            r2: r * r,
            far2: far * far,
        }
    }

    /// Whether the square `[lo, lo + s]` keeps the clearance (and is not touched).
    ///
    /// As in `segment_is_clear`: a square whose centre is nearer than r is nearer than
    /// r, one whose centre is far enough is clear, and only the band between needs the
    /// exact distance. Both shortcuts hold with margins of about half a cell, so
    /// comparing squares instead of distances cannot change a verdict.
    #[inline]
    fn keeps_clear_of(&self, lo: Point, s: f64) -> bool {
        let centre = Point::new(lo.x + 0.5 * s, lo.y + 0.5 * s);
        let t = if self.len2 > 0.0 {
            ((centre - self.a).dot(&self.ab) / self.len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dc2 = (centre - (self.a + self.ab * t)).norm_squared();
        if dc2 < self.r2 {
            return false;
        }
        if dc2 >= self.far2 {
            return true;
        }
        let hi = Point::new(lo.x + s, lo.y + s);
        let d = segment_box_distance(self.a, self.b, lo, hi);
        !(d < self.r || d <= 0.0)
    }
}

/// The near lists of [`ClearanceMap`] in compressed rows: for every unsafe cell, the
/// obstacle squares whose gap to it (in whole cells, per axis `max(|d| - 1, 0)`) is
/// under `need` cells (`need2` squared), or zero. A square counts when one of its
/// 8-neighbours inside the grid is free: the point of the obstacles nearest to a free
/// point lies on the boundary of their union, and every boundary point lies on such
/// a square. An obstacle cell also lists its own square, for segments that never
/// leave the obstacles. Squares are taken in index order, so every list ascends.
/// `None` when the lists could hold more than `max_entries`.
fn near_lists(
    grid: &Grid,
    safe: &[bool],
    reach: i64,
    need2: f64,
    max_entries: usize,
) -> Option<(Vec<u32>, Vec<u32>)> {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let occupancy = grid.occupancy();
    let obstacle =
        |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && occupancy[(y * w + x) as usize] == 0;
    let free = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && !obstacle(x, y);
    let mut offsets = Vec::new();
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            let (gx, gy) = ((dx.abs() - 1).max(0), (dy.abs() - 1).max(0));
            let g2 = (gx * gx + gy * gy) as f64;
            if g2 == 0.0 || g2 < need2 {
                offsets.push((dx, dy));
            }
        }
    }
    let cells = (w * h) as usize;
    let boundary: Vec<bool> = (0..cells as i64)
        .map(|q| {
            let (ox, oy) = (q % w, q / w);
            obstacle(ox, oy) && (-1..=1).any(|dy| (-1..=1).any(|dx| free(ox + dx, oy + dy)))
        })
        .collect();
    let squares = boundary.iter().filter(|b| **b).count();
    if squares.saturating_mul(offsets.len()) > max_entries || cells >= u32::MAX as usize {
        return None;
    }
    let mut count = vec![0u32; cells + 1];
    // Visits (square, cell) pairs in square order.
    let visit = |f: &mut dyn FnMut(usize, usize)| {
        for oy in 0..h {
            for ox in 0..w {
                if !obstacle(ox, oy) {
                    continue;
                }
                let q = (oy * w + ox) as usize;
                if !boundary[q] {
                    f(q, q);
                    continue;
                }
                for &(dx, dy) in &offsets {
                    let (x, y) = (ox + dx, oy + dy);
                    if x < 0 || y < 0 || x >= w || y >= h {
                        continue;
                    }
                    let i = (y * w + x) as usize;
                    if !safe[i] {
                        f(q, i);
                    }
                }
            }
        }
    };
    visit(&mut |_, i| count[i + 1] += 1);
    for i in 0..cells {
        count[i + 1] += count[i];
    }
    let mut near = vec![0u32; count[cells] as usize];
    let mut next = count.clone();
    visit(&mut |q, i| {
        near[next[i] as usize] = q as u32;
        next[i] += 1;
    });
    Some((count, near))
}

/// Whether any bit `c0..=c1` is set in the bit row starting at word `base`.
#[inline]
fn any_bit(bits: &[u64], base: usize, c0: usize, c1: usize) -> bool {
    let (w0, w1) = (c0 / 64, c1 / 64);
    let head = !0u64 << (c0 % 64);
    let tail = !0u64 >> (63 - c1 % 64);
    if w0 == w1 {
        return bits[base + w0] & head & tail != 0;
    }
    bits[base + w0] & head != 0
        || bits[base + w0 + 1..base + w1].iter().any(|&word| word != 0)
        || bits[base + w1] & tail != 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::segment_clearance;
    use crate::grid::Cell;

    #[test]
    fn agrees_with_segment_clearance_on_random_segments() {
        let mut g = Grid::new(30, 20, 0.7).expect("grid");
        let mut rnd = crate::test_uniform(99);
        for _ in 0..60 {
            let c = Cell::new((rnd() * 30.0) as u32 % 30, (rnd() * 20.0) as u32 % 20);
            g.set_obstacle(c, true);
        }
        let (w, h) = g.extent_m();
        for k in 0..4000 {
            let a = Point::new(rnd() * w, rnd() * h);
            let b = if k % 5 == 0 {
                a
            } else {
                Point::new(rnd() * w, rnd() * h)
            };
            let r = [0.0, 0.2, 0.7, 1.3][k % 4];
            let exact = if r > 0.0 {
                segment_clearance(&g, a, b, r) >= r
            } else {
                segment_clearance(&g, a, b, 1.0) > 0.0
            };
            assert_eq!(
                segment_is_clear(&g, a, b, r),
                exact,
                "{a:?} -> {b:?}, r {r}"
            );
        }
    }

    #[test]
    fn clearance_map_agrees_with_segment_is_clear() {
        let mut rnd = crate::test_uniform(7);
        for round in 0..8 {
            let s = [1.0, 0.7, 2.0, 0.5][round % 4];
            let mut g = Grid::new(25, 18, s).expect("grid");
            for _ in 0..(20 + 10 * round) {
                let c = Cell::new((rnd() * 25.0) as u32 % 25, (rnd() * 18.0) as u32 % 18);
                g.set_obstacle(c, true);
            }
            let (w, h) = g.extent_m();
            for k in 0..3000 {
                let r = [0.0, 0.3, 0.5, 1.0, 1.5, 2.5][k % 6] * s;
                let map = ClearanceMap::new(&g, r);
                // Lattice points too: they sit on cell edges and corners.
                let snap = |v: f64| {
                    if k % 3 == 0 {
                        (v / (0.5 * s)).round() * 0.5 * s
                    } else {
                        v
                    }
                };
                let a = Point::new(snap(rnd() * w), snap(rnd() * h));
                let b = if k % 7 == 0 {
                    a
                } else {
                    Point::new(snap(rnd() * w), snap(rnd() * h))
                };
                assert_eq!(
                    map.segment_clear(a, b),
                    segment_is_clear(&g, a, b, r),
                    "{a:?} -> {b:?}, r {r}"
                );
            }
        }
    }

    #[test]
    fn clearance_map_agrees_on_blocks_with_and_without_near_lists() {
        // Blocks have interior squares the near lists leave out, and segments that
        // never leave an obstacle; lattice points put segments exactly at r.
        let mut rnd = crate::test_uniform(21);
        for round in 0..6 {
            let s = [1.0, 0.7, 500.0][round % 3];
            let mut g = Grid::new(30, 24, s).expect("grid");
            for _ in 0..5 {
                let (x0, y0) = ((rnd() * 26.0) as u32, (rnd() * 20.0) as u32);
                let (bw, bh) = (2 + (rnd() * 6.0) as u32, 2 + (rnd() * 6.0) as u32);
                for y in y0..(y0 + bh).min(24) {
                    for x in x0..(x0 + bw).min(30) {
                        g.set_obstacle(Cell::new(x, y), true);
                    }
                }
            }
            let (w, h) = g.extent_m();
            for (k, r) in [0.0, 0.5, 1.0, 2.0, 2.5].into_iter().enumerate() {
                let r = r * s;
                let lists = ClearanceMap::new(&g, r);
                let windows = ClearanceMap::with_list_budget(&g, r, 0);
                assert!(!lists.near_start.is_empty() && windows.near_start.is_empty());
                for j in 0..1500 {
                    let snap = |v: f64| {
                        if (j + k) % 3 == 0 {
                            (v / (0.5 * s)).round() * 0.5 * s
                        } else {
                            v
                        }
                    };
                    let a = Point::new(snap(rnd() * w), snap(rnd() * h));
                    let b = if j % 5 == 0 {
                        Point::new(snap(a.x + (rnd() - 0.5) * 3.0 * s), a.y)
                    } else {
                        Point::new(snap(rnd() * w), snap(rnd() * h))
                    };
                    let exact = segment_is_clear(&g, a, b, r);
                    assert_eq!(lists.segment_clear(a, b), exact, "{a:?} -> {b:?}, r {r}");
                    assert_eq!(windows.segment_clear(a, b), exact, "{a:?} -> {b:?}, r {r}");
                }
            }
        }
    }

    #[test]
    fn leaving_the_grid_or_bad_clearance_is_not_clear() {
        let g = Grid::new(4, 4, 1.0).expect("grid");
        assert!(segment_is_clear(
            &g,
            Point::new(0.0, 0.0),
            Point::new(4.0, 4.0),
            0.5
        ));
        assert!(!segment_is_clear(
            &g,
            Point::new(0.5, 0.5),
            Point::new(4.5, 0.5),
            0.0
        ));
        assert!(!segment_is_clear(
            &g,
            Point::new(0.5, 0.5),
            Point::new(1.5, 0.5),
            f64::NAN
        ));
        assert!(!segment_is_clear(
            &g,
            Point::new(0.5, 0.5),
            Point::new(1.5, 0.5),
            -1.0
        ));
        for bad in [f64::NAN, -1.0, f64::INFINITY] {
            let map = ClearanceMap::new(&g, bad);
            assert!(!map.segment_clear(Point::new(0.5, 0.5), Point::new(1.5, 0.5)));
        }
        let map = ClearanceMap::new(&g, 0.0);
        assert!(map.segment_clear(Point::new(0.5, 0.5), Point::new(1.5, 0.5)));
        assert!(!map.segment_clear(Point::new(0.5, 0.5), Point::new(4.5, 0.5)));
    }
}
