//! Disc morphology in metres and the refined grid G' (paper 3.1: "dilation and erosion
//! ... refined grid G'").
//!
//! Every operation acts on the **obstacle set** (cells with occupancy 0) and returns a
//! grid with the input's cell size and layers. The structuring element is the disc
//! [`Disc`] of cell offsets `(dx, dy)` with `dx^2 + dy^2 <= (radius_m / cell_size)^2`.
//! Cells outside the grid count as **free**: the field boundary is a geofence, not an
//! obstacle, so dilation never grows in from outside and erosion eats obstacles that
//! touch the boundary. The grid is read as a window on the infinite lattice, and opening
//! and closing are exact on that lattice (the closing looks at the dilation beyond the
//! boundary too).
//!
//! - [`dilate`]: grows obstacles: a cell becomes an obstacle if an obstacle lies within
//!   the disc.
//! - [`erode`]: shrinks obstacles: an obstacle stays only if the whole disc around it is
//!   obstacle.
//! - [`open`]: erode then dilate: removes obstacle specks (and any part of an obstacle)
//!   thinner than the disc's diameter; never adds an obstacle.
//! - [`open_by_reconstruction`]: removes the obstacle clusters in which the disc does
//!   not fit and keeps the others whole; what [`refine`] uses.
//! - [`close`]: dilate then erode: seals gaps between obstacles narrower than about the
//!   disc's diameter; never removes an obstacle.
//!
//! - [`Refinement`]: G' kept up to date as G changes, recomputed only in the window a
//!   change reaches, equal to a full [`refine`] bit for bit.
//!
//! All four run in linear time by thresholding the exact distance transform
//! ([`crate::distance`]): dilation is the set of cells whose centre is within the radius
//! of an obstacle centre, erosion the complement of the dilation of the free set.
//!
//! ```
//! use field_model::{Grid, Cell, morphology::{refine_with_report, RefineParams}};
//! let g = Grid::from_ascii(&[
//!     "...........",
//!     ".###.###...",
//!     ".###.###...",
//!     ".###.###.#.",
//!     "...........",
//! ], 1.0).unwrap();
//! // Drop the lone speck, seal the one-cell gap, keep no margin.
//! let p = RefineParams { speck_radius_m: 1.0, gap_radius_m: 1.5, safety_margin_m: 0.0 };
//! let (g2, report) = refine_with_report(&g, &p).unwrap();
//! assert!(g2.is_free(Cell::new(9, 1)), "speck removed");
//! assert!(!g2.is_free(Cell::new(4, 2)), "gap sealed");
//! assert_eq!((report.specks_removed, report.gaps_sealed, report.gap_cells.len()), (1, 1, 3));
//! assert!(!g2.is_free(Cell::new(1, 1)), "block corners kept");
//! ```

pub mod incremental;

pub use incremental::{Refinement, RefinementUpdate};

use crate::distance::{radius_sq_cells, within_sq_distance};
use crate::error::FieldError;
use crate::grid::{Cell, FREE, Grid, MOVES_8, OBSTACLE};
use serde::{Deserialize, Serialize};

/// A disc structuring element given in metres, discretised on a grid's cells: the
/// offsets `(dx, dy)` with `dx^2 + dy^2 <= (radius_m / cell_size)^2` (up to a relative
/// rounding tolerance of 1e-12, so a radius of exactly k cells includes offset `(k, 0)`).
/// A radius under one cell is the single offset `(0, 0)`: every operation is then the
/// identity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disc {
    radius_m: f64,
    radius_sq_cells: u64,
}

impl Disc {
    /// The disc of `radius_m` metres on cells of `cell_size` metres. The radius must be
    /// finite and `>= 0`, the cell size finite and `> 0`.
    pub fn new(radius_m: f64, cell_size: f64) -> Result<Self, FieldError> {
        check_radius("radius_m", radius_m)?;
        if !(cell_size.is_finite() && cell_size > 0.0) {
            return Err(FieldError::InvalidParameter {
                name: "cell_size",
                value: cell_size,
                why: "a cell size is a finite number of metres > 0",
            });
        }
        Ok(Self {
            radius_m,
            radius_sq_cells: radius_sq_cells(radius_m, cell_size),
        })
    }

    /// Radius in metres.
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }

    /// `floor((radius_m / cell_size)^2)`: offsets with `dx^2 + dy^2` up to this belong.
    pub fn radius_sq_cells(&self) -> u64 {
        self.radius_sq_cells
    }

    /// The largest `|dx|` (or `|dy|`) in the disc, in cells.
    pub fn reach_cells(&self) -> u32 {
        self.radius_sq_cells.isqrt().min(u32::MAX as u64) as u32
    }

    /// Whether the offset belongs to the disc.
    pub fn contains(&self, dx: i64, dy: i64) -> bool {
        let (dx, dy) = (dx.unsigned_abs(), dy.unsigned_abs());
        dx.checked_mul(dx)
            .and_then(|x| dy.checked_mul(dy).and_then(|y| x.checked_add(y)))
            .is_some_and(|d| d <= self.radius_sq_cells)
    }

    /// The offsets of the disc, row by row from `dy = -reach`. About
    /// pi * (radius in cells)^2 of them: meant for small discs (tests, pictures).
    pub fn offsets(&self) -> impl Iterator<Item = (i64, i64)> + '_ {
        let r = self.reach_cells() as i64;
        (-r..=r).flat_map(move |dy| {
            (-r..=r)
                .filter(move |&dx| self.contains(dx, dy))
                .map(move |dx| (dx, dy))
        })
    }
}

fn check_radius(name: &'static str, value: f64) -> Result<(), FieldError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(FieldError::InvalidParameter {
            name,
            value,
            why: "a radius is a finite number of metres >= 0",
        })
    }
}

/// Obstacle cells as a mask, row-major.
fn obstacle_mask(grid: &Grid) -> Vec<bool> {
    grid.occupancy().iter().map(|&v| v == OBSTACLE).collect()
}

/// `grid` with its occupancy replaced by `mask` (true = obstacle); layers kept.
fn with_mask(grid: &Grid, mask: &[bool]) -> Grid {
    let mut out = grid.clone();
    let occ = mask
        .iter()
        .map(|&o| if o { OBSTACLE } else { FREE })
        .collect();
    // Same length by construction.
    if out.set_occupancy(occ).is_err() {
        debug_assert!(false, "mask length differs from the grid");
    }
    out
}

/// Cells within the disc of an obstacle: the dilation of the obstacle set.
fn dilate_mask(w: usize, h: usize, obstacle: &[bool], r2: u64) -> Vec<bool> {
    if r2 == 0 {
        return obstacle.to_vec();
    }
    within_sq_distance(w, h, |i| obstacle[i], r2)
}

/// Obstacle cells whose whole disc is obstacle, counting outside cells as free.
fn erode_mask(w: usize, h: usize, obstacle: &[bool], r2: u64) -> Vec<bool> {
    if r2 == 0 {
        return obstacle.to_vec();
    }
    let near_free = within_sq_distance(w, h, |i| !obstacle[i], r2);
    let mut out = vec![false; w * h];
    for y in 0..h {
        // Squared distance to the nearest outside cell, (-1, y) and the like.
        let by = (y + 1).min(h - y) as u64;
        for x in 0..w {
            let i = y * w + x;
            let b = by.min((x + 1).min(w - x) as u64);
            out[i] = obstacle[i] && !near_free[i] && b * b > r2;
        }
    }
    out
}

/// The largest frame (cells) [`close`] may build around a grid of `n` cells.
fn max_frame_cells(n: usize) -> u64 {
    4 * n as u64 + (1 << 24)
}

/// Closing on the infinite lattice: the dilation is computed on the grid framed by R
/// free cells on every side, so the erosion sees the dilation beyond the boundary.
fn close_mask(
    w: usize,
    h: usize,
    obstacle: &[bool],
    r2: u64,
    radius_m: f64,
) -> Result<Vec<bool>, FieldError> {
    if r2 == 0 {
        return Ok(obstacle.to_vec());
    }
    let r = r2.isqrt();
    let pw = w as u64 + 2 * r;
    let ph = h as u64 + 2 * r;
    if pw
        .checked_mul(ph)
        .is_none_or(|n| n > max_frame_cells(w * h))
    {
        return Err(FieldError::InvalidParameter {
            name: "radius_m",
            value: radius_m,
            why: "closing frames the grid by the radius on every side; this radius is too large for the grid",
        });
    }
    let (pw, ph, r) = (pw as usize, ph as usize, r as usize);
    let mut framed = vec![false; pw * ph];
    for y in 0..h {
        framed[(y + r) * pw + r..(y + r) * pw + r + w]
            .copy_from_slice(&obstacle[y * w..(y + 1) * w]);
    }
    let dilated = within_sq_distance(pw, ph, |i| framed[i], r2);
    // Positions beyond the frame are farther than R from every grid cell: irrelevant.
    let near_undilated = within_sq_distance(pw, ph, |i| !dilated[i], r2);
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = !near_undilated[(y + r) * pw + x + r];
        }
    }
    Ok(out)
}

fn open_mask(w: usize, h: usize, obstacle: &[bool], r2: u64) -> Vec<bool> {
    dilate_mask(w, h, &erode_mask(w, h, obstacle, r2), r2)
}

/// The 8-connected clusters of `obstacle` that hold a cell of `seed`, whole.
fn reconstruct(w: usize, h: usize, obstacle: &[bool], seed: &[bool]) -> Vec<bool> {
    let mut out = vec![false; w * h];
    let mut stack: Vec<usize> = Vec::new();
    for i in 0..w * h {
        if !(seed[i] && obstacle[i]) || out[i] {
            continue;
        }
        out[i] = true;
        stack.push(i);
        while let Some(j) = stack.pop() {
            for k in neighbours_8(w, h, j) {
                if obstacle[k] && !out[k] {
                    out[k] = true;
                    stack.push(k);
                }
            }
        }
    }
    out
}

fn disc_sq(grid: &Grid, radius_m: f64) -> Result<u64, FieldError> {
    Ok(Disc::new(radius_m, grid.cell_size())?.radius_sq_cells())
}

/// Dilation of the obstacle set by the disc of `radius_m` metres: a cell is an obstacle
/// of the result if an obstacle centre lies within `radius_m` of its centre. Cells
/// outside the grid are free, so nothing grows in from beyond the boundary.
/// O(width x height).
pub fn dilate(grid: &Grid, radius_m: f64) -> Result<Grid, FieldError> {
    let r2 = disc_sq(grid, radius_m)?;
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    Ok(with_mask(
        grid,
        &dilate_mask(w, h, &obstacle_mask(grid), r2),
    ))
}

/// Erosion of the obstacle set by the disc of `radius_m` metres: an obstacle stays only
/// if every cell within `radius_m` of it is an obstacle. Cells outside the grid are free,
/// so obstacles within `radius_m` of the boundary are eroded. O(width x height).
pub fn erode(grid: &Grid, radius_m: f64) -> Result<Grid, FieldError> {
    let r2 = disc_sq(grid, radius_m)?;
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    Ok(with_mask(grid, &erode_mask(w, h, &obstacle_mask(grid), r2)))
}

/// Opening of the obstacle set (erode, then dilate) by the disc of `radius_m` metres:
/// keeps the union of all discs that fit inside obstacles, so obstacle specks and strips
/// thinner than the disc vanish, convex corners are rounded, and no obstacle is ever
/// added. Beware that it removes real thin obstacles too (a fence, a tree row one cell
/// wide). O(width x height).
pub fn open(grid: &Grid, radius_m: f64) -> Result<Grid, FieldError> {
    let r2 = disc_sq(grid, radius_m)?;
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    Ok(with_mask(grid, &open_mask(w, h, &obstacle_mask(grid), r2)))
}

/// Opening by reconstruction of the obstacle set: every 8-connected obstacle cluster in
/// which the disc of `radius_m` metres fits somewhere (one that survives [`open`] in
/// part) is kept whole; the others, the specks, are removed. Unlike a plain opening it
/// neither rounds corners nor cuts thin parts off large obstacles; like it, it never adds
/// an obstacle and removes isolated thin obstacles (a lone fence). O(width x height).
pub fn open_by_reconstruction(grid: &Grid, radius_m: f64) -> Result<Grid, FieldError> {
    let r2 = disc_sq(grid, radius_m)?;
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let o = obstacle_mask(grid);
    Ok(with_mask(
        grid,
        &reconstruct(w, h, &o, &open_mask(w, h, &o, r2)),
    ))
}

/// Closing of the obstacle set (dilate, then erode) by the disc of `radius_m` metres:
/// free cells every disc position around which touches an obstacle become obstacles, so
/// gaps and pockets narrower than about the disc's diameter are sealed; no obstacle is
/// ever removed. Exact on the infinite lattice with free cells outside: a gap between an
/// obstacle and the boundary is not sealed. O((width + 2R) x (height + 2R)) for a reach
/// of R cells; a radius whose frame would exceed `4 x cells + 2^24` cells is an error.
pub fn close(grid: &Grid, radius_m: f64) -> Result<Grid, FieldError> {
    let r2 = disc_sq(grid, radius_m)?;
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    Ok(with_mask(
        grid,
        &close_mask(w, h, &obstacle_mask(grid), r2, radius_m)?,
    ))
}

/// Parameters of [`refine`], all radii in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RefineParams {
    /// Opening radius: obstacle clusters (8-connected) in which no disc of this radius
    /// fits are removed as sensing noise; the others are kept whole. `0.0` (off) by
    /// default, because that also removes real thin obstacles standing alone (a fence, a
    /// single tree, a tree row one cell wide); enable it for noisy sensed maps.
    pub speck_radius_m: f64,
    /// Closing radius: gaps between obstacles narrower than about twice this are sealed.
    /// `1.0` by default: a gap under 2 m is narrower than a spraying UAV's span.
    pub gap_radius_m: f64,
    /// Safety margin: obstacles grow by this radius, giving the configuration space in
    /// which a UAV can be treated as a point (see [`refine`] for the exact guarantee).
    /// `1.0` by default; scenarios set their own.
    pub safety_margin_m: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            speck_radius_m: 0.0,
            gap_radius_m: 1.0,
            safety_margin_m: 1.0,
        }
    }
}

impl RefineParams {
    /// Every radius must be finite and `>= 0`.
    pub fn validate(&self) -> Result<(), FieldError> {
        check_radius("speck_radius_m", self.speck_radius_m)?;
        check_radius("gap_radius_m", self.gap_radius_m)?;
        check_radius("safety_margin_m", self.safety_margin_m)
    }

    /// The guaranteed clearance of G' cell centres, metres: the exact minimum, over the
    /// lattice offsets outside the safety-margin disc, of the distance from a cell centre
    /// to the obstacle square at that offset. Every free cell centre of `refine`'s G' is
    /// at least this far from every obstacle square of the refined set (see [`refine`]).
    /// At least `safety_margin_m - sqrt(2)/2 * cell_size` and at least half a cell. (For
    /// margins over 2^20 cells it returns that first bound instead of the exact value.)
    pub fn guaranteed_centre_clearance_m(&self, cell_size: f64) -> f64 {
        margin_clearance(self.safety_margin_m, cell_size, 0.5)
    }

    /// The guaranteed clearance of whole G' free cells, metres: as
    /// [`RefineParams::guaranteed_centre_clearance_m`] but for any point of a free cell
    /// (the distance between the two squares). At least
    /// `safety_margin_m - sqrt(2) * cell_size`; 0 when the margin is under one cell.
    pub fn guaranteed_cell_clearance_m(&self, cell_size: f64) -> f64 {
        margin_clearance(self.safety_margin_m, cell_size, 1.0)
    }

    /// The smallest dilation radius, metres, that makes every point of every free G'
    /// cell at least `clearance_m` from every obstacle square (so any path that stays
    /// inside free G' cells keeps the clearance exactly, whatever its vertices). Planners
    /// that must keep a safety margin refine with it instead of the margin itself.
    pub fn dilation_for_cell_clearance(clearance_m: f64, cell_size: f64) -> f64 {
        if !(clearance_m.is_finite()
            && clearance_m > 0.0
            && cell_size.is_finite()
            && cell_size > 0.0)
        {
            return clearance_m.max(0.0);
        }
        let k0 = ((clearance_m / cell_size).powi(2)).floor() as u64;
        // The guarantee grows with the disc's squared radius in cells; step through the
        // integer squared radii until it holds (a few dozen steps at most).
        for k in k0..k0 + 64 * (k0 + 8) {
            let r = ((k as f64).sqrt() + 1e-9) * cell_size;
            if margin_clearance(r, cell_size, 1.0) >= clearance_m - 1e-12 {
                return r;
            }
        }
        clearance_m + std::f64::consts::SQRT_2 * cell_size
    }
}

/// Minimum over lattice offsets `(dx, dy)` outside the disc of `margin_m` of
/// `hypot(max(|dx| - shrink, 0), max(|dy| - shrink, 0)) * cell_size`.
fn margin_clearance(margin_m: f64, cell_size: f64, shrink: f64) -> f64 {
    if !(margin_m.is_finite() && margin_m >= 0.0 && cell_size.is_finite() && cell_size > 0.0) {
        return 0.0;
    }
    let r2 = radius_sq_cells(margin_m, cell_size);
    let r = r2.isqrt();
    if r > 1 << 20 {
        // Not worth a scan this long: the analytic bound (every square point is within
        // shrink * sqrt 2 of its lattice point), still a guarantee.
        return (margin_m - shrink * std::f64::consts::SQRT_2 * cell_size).max(0.0);
    }
    let gap = |d: u64| (d as f64 - shrink).max(0.0);
    // For each dx the nearest offset outside the disc has the smallest such dy; the
    // distance grows with dy, and for dx > r + 1 with dx.
    (0..=r + 1)
        .map(|dx| {
            let dy = if dx * dx > r2 {
                0
            } else {
                (r2 - dx * dx).isqrt() + 1
            };
            gap(dx).hypot(gap(dy))
        })
        .fold(f64::INFINITY, f64::min)
        * cell_size
}

/// What [`refine`] changed, so that a caller can explain G' (all counts in cells unless
/// said otherwise).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RefineReport {
    /// Obstacle cells of G.
    pub obstacles_before: usize,
    /// Obstacle cells of G'.
    pub obstacles_after: usize,
    /// Specks removed: 8-connected clusters of obstacle cells the opening cleared.
    pub specks_removed: usize,
    /// The obstacle cells of G the opening cleared, row-major.
    pub speck_cells: Vec<Cell>,
    /// No-fly cells that G's occupancy held free and G' makes obstacles.
    pub no_fly_added: usize,
    /// Gaps sealed: 8-connected clusters of free cells the closing filled.
    pub gaps_sealed: usize,
    /// The free cells the closing filled, row-major.
    pub gap_cells: Vec<Cell>,
    /// Cells the safety-margin dilation added.
    pub margin_cells: usize,
    /// [`RefineParams::guaranteed_centre_clearance_m`] for this grid's cell size.
    pub centre_clearance_m: f64,
}

/// The refined grid G' of paper 3.1: opening by `speck_radius_m` removes obstacle specks,
/// closing by `gap_radius_m` seals gaps too narrow to fly, dilation by `safety_margin_m`
/// gives the configuration space planners fly a point through. Same shape, cell size and
/// layers as `grid`. See [`refine_with_report`] for what changed.
///
/// The opening is done by reconstruction ([`open_by_reconstruction`]): a speck is an
/// 8-connected obstacle cluster in which the disc does not fit, and every other cluster
/// is kept whole. A plain [`open`] would also clear the corners of every building and
/// the thin parts of large obstacles, which G' must not declare free.
///
/// No-fly cells (layer `no_fly`) are obstacles of G' whatever the occupancy says, and
/// the opening never clears them: a geofence is not noise.
///
/// Guarantee: let K be the refined obstacle set (after opening and closing, before the
/// margin). The dilation is by cell centres while obstacles are squares, so a free cell
/// of G' has its centre more than `safety_margin_m` from every centre of K, hence at least
/// [`RefineParams::guaranteed_centre_clearance_m`] (which is more than
/// `safety_margin_m - sqrt(2)/2 * cell_size`) from every square of K, and any point of it
/// at least [`RefineParams::guaranteed_cell_clearance_m`] (more than
/// `safety_margin_m - sqrt(2) * cell_size`). Planners that need clearance `m` from K
/// should add that slack to the margin. Obstacles of G cleared as specks are not in K.
pub fn refine(grid: &Grid, params: &RefineParams) -> Result<Grid, FieldError> {
    refine_with_report(grid, params).map(|(g, _)| g)
}

/// The row-major indices of the (up to eight) neighbours of index `j` in a `w x h`
/// grid.
pub(crate) fn neighbours_8(w: usize, h: usize, j: usize) -> impl Iterator<Item = usize> {
    let (x, y) = ((j % w) as i64, (j / w) as i64);
    MOVES_8.into_iter().filter_map(move |(dx, dy)| {
        let (nx, ny) = (x + dx as i64, y + dy as i64);
        (nx >= 0 && ny >= 0 && nx < w as i64 && ny < h as i64)
            .then(|| ny as usize * w + nx as usize)
    })
}

/// The obstacle masks of each stage of [`refine`], row-major.
pub(crate) struct RefineStages {
    /// G's obstacles.
    pub(crate) original: Vec<bool>,
    /// The opening's seed: obstacle cells a speck disc fits in, and no-fly cells.
    pub(crate) seed: Vec<bool>,
    /// After the opening by reconstruction, with every no-fly cell an obstacle.
    pub(crate) opened: Vec<bool>,
    /// After the closing.
    pub(crate) closed: Vec<bool>,
    /// After the dilation by the safety margin: G''s obstacles.
    pub(crate) refined: Vec<bool>,
}

/// Every stage of [`refine`] on `grid`: written once for the full refine and for
/// [`Refinement`], which keeps them to update them where the field changes.
pub(crate) fn refine_stages(
    grid: &Grid,
    params: &RefineParams,
) -> Result<RefineStages, FieldError> {
    params.validate()?;
    let s = grid.cell_size();
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let no_fly = |i: usize| grid.layers.no_fly.get(i);
    let original = obstacle_mask(grid);
    // Specks: clusters holding no disc and no no-fly cell.
    let mut seed = open_mask(w, h, &original, radius_sq_cells(params.speck_radius_m, s));
    for (i, o) in seed.iter_mut().enumerate() {
        *o |= no_fly(i);
    }
    let mut opened = reconstruct(w, h, &original, &seed);
    for (i, o) in opened.iter_mut().enumerate() {
        *o |= no_fly(i);
    }
    let closed = close_mask(
        w,
        h,
        &opened,
        radius_sq_cells(params.gap_radius_m, s),
        params.gap_radius_m,
    )?;
    let refined = dilate_mask(w, h, &closed, radius_sq_cells(params.safety_margin_m, s));
    Ok(RefineStages {
        original,
        seed,
        opened,
        closed,
        refined,
    })
}

/// [`refine`], with a report of what each stage changed.
pub fn refine_with_report(
    grid: &Grid,
    params: &RefineParams,
) -> Result<(Grid, RefineReport), FieldError> {
    let RefineStages {
        original,
        opened,
        closed,
        refined,
        ..
    } = refine_stages(grid, params)?;
    let no_fly_added = (0..original.len())
        .filter(|&i| grid.layers.no_fly.get(i) && !original[i])
        .count();

    let speck_mask: Vec<bool> = original
        .iter()
        .zip(&opened)
        .map(|(&a, &b)| a && !b)
        .collect();
    let gap_mask: Vec<bool> = opened.iter().zip(&closed).map(|(&a, &b)| !a && b).collect();
    let report = RefineReport {
        obstacles_before: original.iter().filter(|&&o| o).count(),
        obstacles_after: refined.iter().filter(|&&o| o).count(),
        specks_removed: clusters(grid, &speck_mask),
        speck_cells: cells_of(grid, &speck_mask),
        no_fly_added,
        gaps_sealed: clusters(grid, &gap_mask),
        gap_cells: cells_of(grid, &gap_mask),
        margin_cells: closed
            .iter()
            .zip(&refined)
            .filter(|&(&a, &b)| !a && b)
            .count(),
        centre_clearance_m: params.guaranteed_centre_clearance_m(grid.cell_size()),
    };
    Ok((with_mask(grid, &refined), report))
}

fn cells_of(grid: &Grid, mask: &[bool]) -> Vec<Cell> {
    mask.iter()
        .enumerate()
        .filter(|(_, m)| **m)
        .map(|(i, _)| grid.cell(i))
        .collect()
}

/// Number of 8-connected clusters of the mask; O(cells in the mask) after one scan.
fn clusters(grid: &Grid, mask: &[bool]) -> usize {
    let mut seen = vec![false; mask.len()];
    let mut stack = Vec::new();
    let mut count = 0;
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        count += 1;
        seen[start] = true;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let c = grid.cell(i);
            for (dx, dy) in MOVES_8 {
                if let Some(n) = grid.checked_cell(c.x as i64 + dx as i64, c.y as i64 + dy as i64) {
                    let j = grid.index(n);
                    if mask[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Point, segment_box_distance};
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};

    fn random_grid(rng: &mut ChaCha8Rng, w: u32, h: u32, density: f64, s: f64) -> Grid {
        let occ = (0..w * h)
            .map(|_| {
                if rng.random_bool(density) {
                    OBSTACLE
                } else {
                    FREE
                }
            })
            .collect();
        Grid::from_occupancy(w, h, s, occ).expect("valid grid")
    }

    /// Obstacle on the infinite lattice: inside the grid and an obstacle.
    fn obstacle_at(g: &Grid, x: i64, y: i64) -> bool {
        g.checked_cell(x, y).is_some_and(|c| !g.is_free(c))
    }

    fn brute_dilate_at(g: &Grid, d: &Disc, x: i64, y: i64) -> bool {
        d.offsets().any(|(dx, dy)| obstacle_at(g, x + dx, y + dy))
    }

    fn brute_dilate(g: &Grid, d: &Disc) -> Vec<bool> {
        g.cells()
            .map(|c| brute_dilate_at(g, d, c.x as i64, c.y as i64))
            .collect()
    }

    fn brute_erode(g: &Grid, d: &Disc) -> Vec<bool> {
        g.cells()
            .map(|c| {
                d.offsets()
                    .all(|(dx, dy)| obstacle_at(g, c.x as i64 + dx, c.y as i64 + dy))
            })
            .collect()
    }

    /// Closing straight from the definition on the lattice: every disc position around
    /// the cell (inside the grid or not) has an obstacle within the disc.
    fn brute_close(g: &Grid, d: &Disc) -> Vec<bool> {
        g.cells()
            .map(|c| {
                d.offsets()
                    .all(|(dx, dy)| brute_dilate_at(g, d, c.x as i64 + dx, c.y as i64 + dy))
            })
            .collect()
    }

    /// Obstacle clusters (8-connected) holding a seed cell, by repeated growth.
    fn brute_reconstruct(g: &Grid, seed: &[bool]) -> Vec<bool> {
        let o = mask(g);
        let mut keep: Vec<bool> = seed.iter().zip(&o).map(|(s, o)| *s && *o).collect();
        loop {
            let grown: Vec<bool> = g
                .cells()
                .map(|c| {
                    o[g.index(c)]
                        && (keep[g.index(c)]
                            || MOVES_8.iter().any(|(dx, dy)| {
                                g.checked_cell(c.x as i64 + *dx as i64, c.y as i64 + *dy as i64)
                                    .is_some_and(|n| keep[g.index(n)])
                            }))
                })
                .collect();
            if grown == keep {
                return keep;
            }
            keep = grown;
        }
    }

    fn mask(g: &Grid) -> Vec<bool> {
        obstacle_mask(g)
    }

    #[test]
    fn dilation_for_cell_clearance_keeps_whole_cells_clear() {
        for (clearance, cs) in [
            (1.5, 1.0),
            (1000.0, 500.0),
            (3.0, 2.0),
            (4.0, 2.0),
            (0.4, 1.0),
        ] {
            let r = RefineParams::dilation_for_cell_clearance(clearance, cs);
            let p = RefineParams {
                safety_margin_m: r,
                ..RefineParams::default()
            };
            assert!(
                p.guaranteed_cell_clearance_m(cs) >= clearance - 1e-9,
                "{clearance} {cs}"
            );
            assert!(
                r >= clearance && r <= clearance + 1.5 * cs,
                "{clearance} {cs} -> {r}"
            );
            // One lattice step smaller no longer guarantees it.
            let k = ((r / cs).powi(2)).round() as u64;
            if k > 0 {
                let smaller = RefineParams {
                    safety_margin_m: (((k - 1) as f64).sqrt() + 1e-9) * cs,
                    ..RefineParams::default()
                };
                assert!(
                    smaller.guaranteed_cell_clearance_m(cs) < clearance,
                    "{clearance} {cs}"
                );
            }
        }
    }

    #[test]
    fn disc_offsets_come_from_metres() {
        let d = Disc::new(1.0, 0.5).expect("disc");
        assert_eq!(d.radius_sq_cells(), 4);
        assert_eq!(d.offsets().count(), 13);
        assert!(d.contains(2, 0) && !d.contains(2, 1));
        let tiny = Disc::new(0.4, 0.5).expect("disc");
        assert_eq!(tiny.offsets().collect::<Vec<_>>(), vec![(0, 0)]);
        // 0.3 / 0.1 is 2.9999999999999996 in floating point: still 3 cells.
        assert!(Disc::new(0.3, 0.1).expect("disc").contains(3, 0));
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            assert!(Disc::new(bad, 1.0).is_err());
        }
        assert!(Disc::new(1.0, 0.0).is_err());
    }

    #[test]
    fn operations_match_brute_force_on_random_grids() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for i in 0..300 {
            let (w, h) = match i % 5 {
                0 => (1, rng.random_range(1..25)),
                1 => (rng.random_range(1..25), 1),
                _ => (rng.random_range(1..20), rng.random_range(1..20)),
            };
            let density = [0.0, 1.0, 0.05, 0.3, 0.6, 0.85][i % 6];
            let s = [1.0, 0.5, 0.3][i % 3];
            let g = random_grid(&mut rng, w, h, density, s);
            let radius = rng.random_range(0.0..3.2) * s;
            let d = Disc::new(radius, s).expect("disc");
            let dil = dilate(&g, radius).expect("dilate");
            assert_eq!(
                mask(&dil),
                brute_dilate(&g, &d),
                "dilate r={radius} on\n{}",
                g.to_ascii()
            );
            let ero = erode(&g, radius).expect("erode");
            assert_eq!(
                mask(&ero),
                brute_erode(&g, &d),
                "erode r={radius} on\n{}",
                g.to_ascii()
            );
            let opened = open(&g, radius).expect("open");
            assert_eq!(mask(&opened), brute_dilate(&ero, &d), "open r={radius}");
            let rec = open_by_reconstruction(&g, radius).expect("open");
            assert_eq!(
                mask(&rec),
                brute_reconstruct(&g, &mask(&opened)),
                "reconstruction"
            );
            let closed = close(&g, radius).expect("close");
            assert_eq!(
                mask(&closed),
                brute_close(&g, &d),
                "close r={radius} on\n{}",
                g.to_ascii()
            );
            // Opening is anti-extensive and closing extensive, both idempotent.
            let o = mask(&g);
            assert!(mask(&opened).iter().zip(&o).all(|(a, b)| !a || *b));
            assert!(mask(&closed).iter().zip(&o).all(|(a, b)| *a || !b));
            assert_eq!(open(&opened, radius).expect("open"), opened);
            assert_eq!(close(&closed, radius).expect("close"), closed);
        }
    }

    #[test]
    fn refine_equals_its_stages_by_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for i in 0..60 {
            let s = [1.0, 0.5][i % 2];
            let (w, h) = (rng.random_range(1..16), rng.random_range(1..16));
            let mut g = random_grid(&mut rng, w, h, 0.3, s);
            let n = g.len();
            for _ in 0..rng.random_range(0..3) {
                let j = rng.random_range(0..n);
                g.layers.no_fly.set(j, true, n);
            }
            let params = RefineParams {
                speck_radius_m: rng.random_range(0.0..2.5) * s,
                gap_radius_m: rng.random_range(0.0..2.5) * s,
                safety_margin_m: rng.random_range(0.0..2.5) * s,
            };
            let (g2, report) = refine_with_report(&g, &params).expect("refine");
            let disc = |r: f64| Disc::new(r, s).expect("disc");
            let o = mask(&g);
            let no_fly: Vec<bool> = (0..n).map(|j| g.layers.no_fly.get(j)).collect();
            let eroded = with_mask(&g, &brute_erode(&g, &disc(params.speck_radius_m)));
            let seed: Vec<bool> = brute_dilate(&eroded, &disc(params.speck_radius_m))
                .iter()
                .zip(&no_fly)
                .map(|(a, b)| *a || *b)
                .collect();
            let kept: Vec<bool> = brute_reconstruct(&g, &seed)
                .iter()
                .zip(&no_fly)
                .map(|(a, b)| *a || *b)
                .collect();
            let closed = with_mask(
                &g,
                &brute_close(&with_mask(&g, &kept), &disc(params.gap_radius_m)),
            );
            let want = brute_dilate(&closed, &disc(params.safety_margin_m));
            assert_eq!(mask(&g2), want, "{params:?} on\n{}", g.to_ascii());
            let specks = o.iter().zip(&kept).filter(|(a, b)| **a && !**b).count();
            assert_eq!(report.speck_cells.len(), specks);
            assert_eq!(report.obstacles_after, want.iter().filter(|b| **b).count());
        }
    }

    #[test]
    fn the_boundary_is_a_geofence_not_an_obstacle() {
        // A wall along the west edge.
        let g = Grid::from_ascii(&["##....", "##....", "##....", "##...."], 1.0).expect("grid");
        let e = erode(&g, 1.0).expect("erode");
        assert_eq!(
            e.free_count(),
            g.len(),
            "outside is free: a 2-wide wall erodes away"
        );
        let d = dilate(&g, 1.0).expect("dilate");
        assert!(!d.is_free(Cell::new(2, 0)) && d.is_free(Cell::new(3, 0)));
        // Closing keeps every obstacle at the boundary and seals nothing against it.
        let c = close(&g, 1.5).expect("close");
        assert_eq!(c, g);
    }

    #[test]
    fn refine_removes_specks_seals_gaps_and_adds_the_margin() {
        let mut g = Grid::from_ascii(
            &[
                "................",
                "..####.####.....",
                "..####.####.....",
                "..####.####...#.",
                "................",
                "................",
            ],
            0.5,
        )
        .expect("grid");
        g.layers.interest.set(0, 3.0, g.len());
        let params = RefineParams {
            speck_radius_m: 0.5,
            gap_radius_m: 0.75,
            safety_margin_m: 0.5,
        };
        let (g2, report) = refine_with_report(&g, &params).expect("refine");
        assert_eq!(g2.layers, g.layers, "layers kept");
        assert_eq!(report.specks_removed, 1);
        assert_eq!(report.speck_cells, vec![Cell::new(14, 2)]);
        assert_eq!(report.gaps_sealed, 1);
        assert_eq!(report.gap_cells.len(), 3, "{:?}", report.gap_cells);
        assert!(report.margin_cells > 0);
        assert_eq!(report.obstacles_after, g2.len() - g2.free_count());
        assert!(g2.is_free(Cell::new(14, 2)));
        assert!(!g2.is_free(Cell::new(6, 3)), "gap sealed");
        assert!(!g2.is_free(Cell::new(2, 2)), "block corner kept");
        assert!(!g2.is_free(Cell::new(1, 3)), "margin");
        assert_eq!(refine(&g, &params).expect("refine"), g2);
    }

    #[test]
    fn refine_keeps_no_fly_cells_through_the_opening() {
        let mut g = Grid::from_ascii(&[".....", "..#..", "....."], 1.0).expect("grid");
        let n = g.len();
        let i = g.index(Cell::new(2, 1));
        g.layers.no_fly.set(i, true, n);
        let j = g.index(Cell::new(4, 0));
        g.layers.no_fly.set(j, true, n); // free in occupancy, no-fly in the layer
        let p = RefineParams {
            speck_radius_m: 1.0,
            gap_radius_m: 0.0,
            safety_margin_m: 0.0,
        };
        let (g2, r) = refine_with_report(&g, &p).expect("refine");
        assert!(!g2.is_free(Cell::new(2, 1)) && !g2.is_free(Cell::new(4, 0)));
        assert_eq!((r.specks_removed, r.no_fly_added), (0, 1));
    }

    #[test]
    fn params_are_validated() {
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let p = RefineParams {
                gap_radius_m: bad,
                ..RefineParams::default()
            };
            let g = Grid::new(3, 3, 1.0).expect("grid");
            assert!(matches!(
                refine(&g, &p),
                Err(FieldError::InvalidParameter {
                    name: "gap_radius_m",
                    ..
                })
            ));
        }
        assert!(RefineParams::default().validate().is_ok());
        let g = Grid::new(3, 3, 1.0).expect("grid");
        assert!(close(&g, 1e9).is_err(), "frame too large");
        assert!(dilate(&g, 1e9).is_ok());
    }

    fn centre_clearance(closed: &Grid, c: Cell) -> f64 {
        let s = closed.cell_size();
        let p = closed.cell_center(c);
        closed
            .cells()
            .filter(|o| !closed.is_free(*o))
            .map(|o| {
                let lo = Point::new(o.x as f64 * s, o.y as f64 * s);
                segment_box_distance(p, p, lo, Point::new(lo.x + s, lo.y + s))
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn refined_free_cells_keep_the_stated_clearance() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for i in 0..40 {
            let s = [1.0, 0.5, 0.7][i % 3];
            let g = random_grid(&mut rng, 18, 14, 0.04, s);
            let params = RefineParams {
                speck_radius_m: 0.0,
                gap_radius_m: rng.random_range(0.0..2.0) * s,
                safety_margin_m: rng.random_range(0.0..4.0) * s,
            };
            let g2 = refine(&g, &params).expect("refine");
            let closed = close(&g, params.gap_radius_m).expect("close");
            let want = params.guaranteed_centre_clearance_m(s);
            assert!(want > params.safety_margin_m - std::f64::consts::FRAC_1_SQRT_2 * s);
            assert!(
                params.guaranteed_cell_clearance_m(s)
                    > params.safety_margin_m - std::f64::consts::SQRT_2 * s
            );
            let mut tight = f64::INFINITY;
            for c in g2.cells().filter(|c| g2.is_free(*c)) {
                let got = centre_clearance(&closed, c);
                assert!(got >= want - 1e-9, "{c:?}: {got} < {want}");
                tight = tight.min(got);
            }
            assert!(tight == f64::INFINITY || tight >= want - 1e-9);
        }
        // The bound is attained: one obstacle in an open field.
        let mut g = Grid::new(21, 21, 1.0).expect("grid");
        g.set_obstacle(Cell::new(10, 10), true);
        let params = RefineParams {
            speck_radius_m: 0.0,
            gap_radius_m: 0.0,
            safety_margin_m: 2.5,
        };
        let g2 = refine(&g, &params).expect("refine");
        let min = g2
            .cells()
            .filter(|c| g2.is_free(*c))
            .map(|c| centre_clearance(&g, c))
            .fold(f64::INFINITY, f64::min);
        assert!(
            (min - params.guaranteed_centre_clearance_m(1.0)).abs() < 1e-12,
            "{min}"
        );
    }
}
