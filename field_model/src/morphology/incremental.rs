//! G' kept up to date as G changes: [`Refinement`] recomputes opening, closing and
//! dilation only in the window a change can reach, with a result equal, bit for bit, to
//! a full [`refine`](super::refine) of the new G.
//!
//! Each stage of `refine` is a local function of the previous one, except the
//! reconstruction:
//!
//! - seed (opening by the speck disc, reach `rs` cells, plus no-fly): depends on G within
//!   `2 rs` cells (Chebyshev), so it changes only within the changed cells' bounding box
//!   grown by `2 rs`;
//! - reconstruction: a cell's value depends on its whole 8-connected cluster. Every
//!   cluster of the new G that meets the box grown by `2 rs + 1` is filled again; a
//!   cluster that misses it has the same cells, neighbours and seeds as before. With a
//!   speck radius under one cell the opening is the identity and this stage is local;
//! - closing by the gap disc (reach `rg`): depends on the opened set within `2 rg`;
//! - dilation by the margin disc (reach `rm`): depends on the closed set within `rm`.
//!
//! Each stage after the first starts from the bounding box of the cells the previous one
//! actually changed, and runs the same distance-transform threshold as `refine` on that
//! box grown by the stage's reach, read from a frame grown once more by the reach (cells
//! beyond the grid are free in both, as in `refine`). When a window, or the clusters to
//! fill, would cover more than [`FULL_REFINE_SHARE`] of the grid, or the grid's shape,
//! cell size or no-fly layer changed, [`Refinement::update`] runs the full `refine`.

use super::{
    RefineParams, RefineStages, close_mask, dilate_mask, neighbours_8, open_mask, refine_stages,
    with_mask,
};
use crate::distance::radius_sq_cells;
use crate::error::FieldError;
use crate::grid::{Cell, Grid, Layer, OBSTACLE};

/// Above this share of the grid's cells a window (or the clusters a change joins) is
/// not worth the bookkeeping: [`Refinement::update`] refines the whole grid instead.
pub const FULL_REFINE_SHARE: f64 = 0.25;

/// G' of a grid G together with the stages that made it, so that a change of G can be
/// carried into G' locally ([`Refinement::update`]). Memory: about 4 bytes per cell on
/// top of G'.
#[derive(Clone, Debug, PartialEq)]
pub struct Refinement {
    params: RefineParams,
    /// Share of the grid above which an update refines in full.
    full_share: f64,
    /// G's occupancy at the last update.
    occupancy: Vec<u8>,
    no_fly: Layer<bool>,
    /// Opening of G by the speck disc, or'ed with no-fly: what seeds the reconstruction.
    seed: Vec<bool>,
    /// Obstacles of G after the opening by reconstruction, no-fly added.
    opened: Vec<bool>,
    /// `opened` after the closing.
    closed: Vec<bool>,
    /// G'.
    refined: Grid,
}

/// What one [`Refinement::update`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RefinementUpdate {
    /// Cells of G whose obstacle state changed since the last update.
    pub changed_cells: usize,
    /// Cells of G' whose obstacle state changed.
    pub refined_changed: usize,
    /// Cells the windowed stages computed (windows and frames, all stages summed);
    /// the grid's size times the stages when `full`.
    pub cells_computed: usize,
    /// Whether the whole grid was refined (a window too large, or the grid's shape,
    /// cell size or no-fly layer changed).
    pub full: bool,
}

/// A rectangle of cells `[x0, x1) x [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Window {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Window {
    fn cell(x: usize, y: usize) -> Self {
        Self {
            x0: x,
            y0: y,
            x1: x + 1,
            y1: y + 1,
        }
    }

    fn include(&mut self, x: usize, y: usize) {
        self.x0 = self.x0.min(x);
        self.y0 = self.y0.min(y);
        self.x1 = self.x1.max(x + 1);
        self.y1 = self.y1.max(y + 1);
    }

    /// Grown by `r` cells on every side, clipped to the `w x h` grid.
    fn grown(self, r: usize, w: usize, h: usize) -> Self {
        Self {
            x0: self.x0.saturating_sub(r),
            y0: self.y0.saturating_sub(r),
            x1: self.x1.saturating_add(r).min(w),
            y1: self.y1.saturating_add(r).min(h),
        }
    }

    fn width(&self) -> usize {
        self.x1 - self.x0
    }

    fn height(&self) -> usize {
        self.y1 - self.y0
    }

    fn len(&self) -> usize {
        self.width() * self.height()
    }

    /// The part of a row-major `w`-wide mask under this window, row-major.
    fn extract(&self, mask: &[bool], w: usize) -> Vec<bool> {
        let mut out = Vec::with_capacity(self.len());
        for y in self.y0..self.y1 {
            out.extend_from_slice(&mask[y * w + self.x0..y * w + self.x1]);
        }
        out
    }
}

/// The bounding box of changes, grown cell by cell.
#[derive(Default)]
struct Changes(Option<Window>);

impl Changes {
    fn add(&mut self, x: usize, y: usize) {
        match &mut self.0 {
            Some(b) => b.include(x, y),
            None => self.0 = Some(Window::cell(x, y)),
        }
    }
}

fn reach(r2: u64) -> usize {
    r2.isqrt().min(u32::MAX as u64) as usize
}

impl Refinement {
    /// G' of `grid` as a full [`refine`](super::refine) makes it, with the stages kept
    /// for later updates. Fails where `refine` fails (invalid radii, a closing frame too
    /// large for the grid).
    pub fn new(grid: &Grid, params: &RefineParams) -> Result<Self, FieldError> {
        let RefineStages {
            seed,
            opened,
            closed,
            refined,
            ..
        } = refine_stages(grid, params)?;
        Ok(Self {
            params: *params,
            full_share: FULL_REFINE_SHARE,
            occupancy: grid.occupancy().to_vec(),
            no_fly: grid.layers.no_fly.clone(),
            seed,
            opened,
            closed,
            refined: with_mask(grid, &refined),
        })
    }

    /// G', equal to `refine(grid, params)` of the grid of the last update.
    pub fn grid(&self) -> &Grid {
        &self.refined
    }

    /// Sets the share of the grid's cells above which [`Refinement::update`] refines in
    /// full rather than by windows ([`FULL_REFINE_SHARE`] by default; `1.0` keeps to
    /// windows whenever the no-fly layer and the grid's shape stay). The result is the
    /// same either way; only the time differs.
    pub fn set_full_refine_share(&mut self, share: f64) {
        self.full_share = share;
    }

    /// The parameters G' is refined with.
    pub fn params(&self) -> &RefineParams {
        &self.params
    }

    /// Carries the changes of `grid` since the last update (or [`Refinement::new`])
    /// into G': afterwards [`Refinement::grid`] equals `refine(grid, params)` bit for bit.
    /// The changed cells are found by comparing occupancy with the last grid (a scan of
    /// one byte per cell); the morphology runs only in the windows they reach.
    pub fn update(&mut self, grid: &Grid) -> Result<RefinementUpdate, FieldError> {
        let same_shape = grid.width() == self.refined.width()
            && grid.height() == self.refined.height()
            && grid.cell_size().to_bits() == self.refined.cell_size().to_bits();
        if !same_shape || grid.layers.no_fly != self.no_fly {
            return self.rebuild(grid, grid.len());
        }
        if grid.layers != self.refined.layers {
            self.refined.layers = grid.layers.clone();
        }
        let changed = changed_indices(&self.occupancy, grid.occupancy());
        let n = grid.len();
        let budget = (n as f64 * self.full_share) as usize;
        let mut stats = RefinementUpdate {
            changed_cells: changed.len(),
            ..RefinementUpdate::default()
        };
        if changed.is_empty() {
            return Ok(stats);
        }
        if changed.len() > budget {
            return self.rebuild(grid, changed.len());
        }
        for &i in &changed {
            self.occupancy[i] = grid.occupancy()[i];
        }
        match self.update_windows(grid, &changed, budget, &mut stats)? {
            true => Ok(stats),
            false => self.rebuild(grid, changed.len()),
        }
    }

    fn rebuild(&mut self, grid: &Grid, changed: usize) -> Result<RefinementUpdate, FieldError> {
        let mut next = Self::new(grid, &self.params)?;
        next.full_share = self.full_share;
        let refined_changed = if self.refined.len() == next.refined.len() {
            self.refined.diff(&next.refined).len()
        } else {
            next.refined.len()
        };
        *self = next;
        Ok(RefinementUpdate {
            changed_cells: changed,
            refined_changed,
            cells_computed: 4 * grid.len(),
            full: true,
        })
    }

    /// The windowed stages; `false` when a window outgrows `budget` (G' is not written
    /// then, the stages may be: the caller rebuilds them all).
    fn update_windows(
        &mut self,
        grid: &Grid,
        changed: &[usize],
        budget: usize,
        stats: &mut RefinementUpdate,
    ) -> Result<bool, FieldError> {
        let (w, h) = (grid.width() as usize, grid.height() as usize);
        let s = grid.cell_size();
        let rs2 = radius_sq_cells(self.params.speck_radius_m, s);
        let rg2 = radius_sq_cells(self.params.gap_radius_m, s);
        let rm2 = radius_sq_cells(self.params.safety_margin_m, s);
        let mut bbox = Changes::default();
        for &i in changed {
            bbox.add(i % w, i / w);
        }
        let Some(bbox) = bbox.0 else { return Ok(true) };
        let obstacle = |i: usize| self.occupancy[i] == OBSTACLE;

        // Opening by reconstruction.
        let mut opened_changes = Changes::default();
        let no_fly = |i: usize| self.no_fly.get(i);
        if rs2 == 0 {
            // The opening is the identity: every obstacle seeds its own cluster.
            for &i in changed {
                let v = obstacle(i) || no_fly(i);
                if self.opened[i] != v {
                    self.opened[i] = v;
                    opened_changes.add(i % w, i / w);
                }
            }
        } else {
            let rs = reach(rs2);
            let seed_win = bbox.grown(2 * rs, w, h);
            let frame = seed_win.grown(2 * rs, w, h);
            let fill_win = seed_win.grown(1, w, h);
            if frame.len() > budget {
                return Ok(false);
            }
            stats.cells_computed += frame.len();
            let sub: Vec<bool> = {
                let mut v = Vec::with_capacity(frame.len());
                for y in frame.y0..frame.y1 {
                    v.extend((frame.x0..frame.x1).map(|x| obstacle(y * w + x)));
                }
                v
            };
            let open_sub = open_mask(frame.width(), frame.height(), &sub, rs2);
            for y in seed_win.y0..seed_win.y1 {
                for x in seed_win.x0..seed_win.x1 {
                    let sub_i = (y - frame.y0) * frame.width() + (x - frame.x0);
                    let i = y * w + x;
                    self.seed[i] = open_sub[sub_i] || no_fly(i);
                }
            }
            // Clusters of the new G that meet the fill window, filled whole.
            let Some(clusters) = clusters_meeting(grid, &self.occupancy, fill_win, budget) else {
                return Ok(false);
            };
            stats.cells_computed += clusters.iter().map(Vec::len).sum::<usize>();
            for cluster in clusters {
                let keep = cluster.iter().any(|&i| self.seed[i]);
                for i in cluster {
                    let v = keep || no_fly(i);
                    if self.opened[i] != v {
                        self.opened[i] = v;
                        opened_changes.add(i % w, i / w);
                    }
                }
            }
            // Cells that became free hold only their no-fly flag.
            for &i in changed {
                if !obstacle(i) && self.opened[i] != no_fly(i) {
                    self.opened[i] = no_fly(i);
                    opened_changes.add(i % w, i / w);
                }
            }
        }
        let Some(opened_box) = opened_changes.0 else {
            return Ok(true);
        };

        // Closing: reads the opened set within 2 rg of the window.
        let rg = reach(rg2);
        let close_win = opened_box.grown(2 * rg, w, h);
        let frame = close_win.grown(2 * rg, w, h);
        if frame.len() > budget {
            return Ok(false);
        }
        stats.cells_computed += frame.len();
        let Ok(closed_sub) = close_mask(
            frame.width(),
            frame.height(),
            &frame.extract(&self.opened, w),
            rg2,
            self.params.gap_radius_m,
        ) else {
            return Ok(false);
        };
        let closed_changes = write_window(&mut self.closed, w, close_win, frame, &closed_sub);
        let Some(closed_box) = closed_changes.0 else {
            return Ok(true);
        };

        // Dilation by the margin: reads the closed set within rm of the window.
        let rm = reach(rm2);
        let dilate_win = closed_box.grown(rm, w, h);
        let frame = dilate_win.grown(rm, w, h);
        if frame.len() > budget {
            return Ok(false);
        }
        stats.cells_computed += frame.len();
        let refined_sub = dilate_mask(
            frame.width(),
            frame.height(),
            &frame.extract(&self.closed, w),
            rm2,
        );
        for y in dilate_win.y0..dilate_win.y1 {
            for x in dilate_win.x0..dilate_win.x1 {
                let v = refined_sub[(y - frame.y0) * frame.width() + (x - frame.x0)];
                let c = Cell::new(x as u32, y as u32);
                stats.refined_changed += usize::from(self.refined.set_obstacle(c, v));
            }
        }
        Ok(true)
    }
}

/// Indices where the obstacle state of `new` differs from `old` (same length); compares
/// 64-byte blocks first, so an unchanged grid costs a memory comparison.
fn changed_indices(old: &[u8], new: &[u8]) -> Vec<usize> {
    const BLOCK: usize = 64;
    let mut out = Vec::new();
    for (b, (a, n)) in old.chunks(BLOCK).zip(new.chunks(BLOCK)).enumerate() {
        if a == n {
            continue;
        }
        for (k, (x, y)) in a.iter().zip(n).enumerate() {
            if (*x == OBSTACLE) != (*y == OBSTACLE) {
                out.push(b * BLOCK + k);
            }
        }
    }
    out
}

/// Writes `sub` (computed on `frame`) into `mask` over `win` (inside `frame`); returns
/// the bounding box of the cells that changed.
fn write_window(mask: &mut [bool], w: usize, win: Window, frame: Window, sub: &[bool]) -> Changes {
    let mut changes = Changes::default();
    for y in win.y0..win.y1 {
        for x in win.x0..win.x1 {
            let v = sub[(y - frame.y0) * frame.width() + (x - frame.x0)];
            let i = y * w + x;
            if mask[i] != v {
                mask[i] = v;
                changes.add(x, y);
            }
        }
    }
    changes
}

/// The 8-connected obstacle clusters of `occupancy` that hold a cell of `win`, each as
/// its row-major indices; `None` once they hold more than `budget` cells.
fn clusters_meeting(
    grid: &Grid,
    occupancy: &[u8],
    win: Window,
    budget: usize,
) -> Option<Vec<Vec<usize>>> {
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let mut seen = vec![false; occupancy.len()];
    let mut out = Vec::new();
    let mut total = 0;
    for y in win.y0..win.y1 {
        for x in win.x0..win.x1 {
            let start = y * w + x;
            if occupancy[start] != OBSTACLE || seen[start] {
                continue;
            }
            seen[start] = true;
            let mut cluster = vec![start];
            let mut k = 0;
            while let Some(&j) = cluster.get(k) {
                k += 1;
                for n in neighbours_8(w, h, j) {
                    if occupancy[n] == OBSTACLE && !seen[n] {
                        seen[n] = true;
                        cluster.push(n);
                    }
                }
                if total + cluster.len() > budget {
                    return None;
                }
            }
            total += cluster.len();
            out.push(cluster);
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::morphology::refine;

    fn check(r: &mut Refinement, g: &Grid) -> RefinementUpdate {
        let stats = r.update(g).expect("update");
        let full = refine(g, &r.params).expect("refine");
        assert!(
            r.grid() == &full,
            "{stats:?}\nG\n{}\nincremental\n{}\nfull\n{}",
            g.to_ascii(),
            r.grid().to_ascii(),
            full.to_ascii()
        );
        stats
    }

    #[test]
    fn a_change_that_joins_a_speck_to_a_big_cluster_keeps_it() {
        // A 6x6 block (holds the disc) and a speck two cells east of it, far from the
        // rest of a 60x40 field.
        let mut g = Grid::new(60, 40, 1.0).expect("grid");
        for y in 10..16 {
            for x in 10..16 {
                g.set_obstacle(Cell::new(x, y), true);
            }
        }
        g.set_obstacle(Cell::new(17, 12), true);
        let p = RefineParams {
            speck_radius_m: 1.5,
            gap_radius_m: 0.0,
            safety_margin_m: 1.0,
        };
        let mut r = Refinement::new(&g, &p).expect("refine");
        assert!(
            r.grid().is_free(Cell::new(17, 12)),
            "a speck alone is removed"
        );
        // The cell between joins them: the speck belongs to the block now.
        g.set_obstacle(Cell::new(16, 12), true);
        let stats = check(&mut r, &g);
        assert!(!stats.full, "{stats:?}");
        assert!(
            !r.grid().is_free(Cell::new(17, 12)),
            "kept with its cluster"
        );
        // Cut again: a speck once more.
        g.set_obstacle(Cell::new(16, 12), false);
        assert!(!check(&mut r, &g).full);
        assert!(r.grid().is_free(Cell::new(17, 12)));
        // A speck far from the seed window still goes when a long arm joins it to
        // nothing that holds the disc, and stays when the arm reaches the block.
        for x in 17..40 {
            g.set_obstacle(Cell::new(x, 20), true);
        }
        check(&mut r, &g);
        assert!(r.grid().is_free(Cell::new(39, 20)), "a thin arm is a speck");
        for y in 16..21 {
            g.set_obstacle(Cell::new(16, y), true);
        }
        check(&mut r, &g);
        assert!(
            !r.grid().is_free(Cell::new(39, 20)),
            "the arm joins the block"
        );
    }

    #[test]
    fn changes_at_the_grid_edge() {
        let mut g = Grid::new(30, 20, 2.0).expect("grid");
        let p = RefineParams {
            speck_radius_m: 2.0,
            gap_radius_m: 4.0,
            safety_margin_m: 4.0,
        };
        let mut r = Refinement::new(&g, &p).expect("refine");
        // A block in the corner, then a wall along the west edge with a one-cell gap.
        for (x, y) in [
            (0, 0),
            (1, 0),
            (0, 1),
            (1, 1),
            (2, 0),
            (2, 1),
            (0, 2),
            (1, 2),
        ] {
            g.set_obstacle(Cell::new(x, y), true);
        }
        assert!(!check(&mut r, &g).full);
        for y in 0..20 {
            if y != 9 {
                g.set_obstacle(Cell::new(0, y), true);
                g.set_obstacle(Cell::new(1, y), true);
                g.set_obstacle(Cell::new(2, y), true);
            }
        }
        check(&mut r, &g);
        g.set_obstacle(Cell::new(29, 19), true);
        g.set_obstacle(Cell::new(0, 0), false);
        check(&mut r, &g);
        // Nothing changed: nothing computed.
        let stats = check(&mut r, &g);
        assert_eq!((stats.changed_cells, stats.cells_computed), (0, 0));
    }

    #[test]
    fn a_change_of_the_no_fly_layer_or_shape_refines_in_full() {
        let mut g = Grid::from_ascii(&["......", "..##..", "......"], 1.0).expect("grid");
        let p = RefineParams::default();
        let mut r = Refinement::new(&g, &p).expect("refine");
        let n = g.len();
        g.layers.no_fly.set(0, true, n);
        assert!(check(&mut r, &g).full);
        g.layers.interest.set(3, 2.0, n);
        assert!(!check(&mut r, &g).full, "other layers are copied");
        let g = Grid::new(4, 4, 1.0).expect("grid");
        assert!(check(&mut r, &g).full);
    }
}
