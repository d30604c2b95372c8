//! Sets of grid cells stored as row spans.
//!
//! A coverage region of 60 000 cells in a field with few obstacles is a few hundred
//! spans, so plans, obstacle reports and field updates stay small on the wire.

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::Cell;

/// Cells `x0..=x1` of row `y` (both ends inclusive).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct RowSpan {
    /// Row (cell y index).
    pub y: u32,
    /// First column of the span.
    pub x0: u32,
    /// Last column of the span (inclusive), `x1 >= x0`.
    pub x1: u32,
}

impl RowSpan {
    /// Number of cells in the span.
    pub fn len(&self) -> u64 {
        u64::from(self.x1.saturating_sub(self.x0)) + 1
    }

    /// Always false: a span holds at least one cell.
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// A set of cells as sorted, disjoint, non-adjacent row spans.
///
/// The invariant (spans sorted by `(y, x0)`, no two spans of a row overlapping or
/// touching, `x0 <= x1`) holds for every value, including decoded ones: decoding
/// normalises whatever spans arrived, so a peer cannot hand us a region that
/// [`Region::contains`] answers wrongly for.
#[derive(Clone, Default, PartialEq, Eq, Hash)]
pub struct Region {
    spans: Vec<RowSpan>,
}

impl Region {
    /// The empty region.
    pub fn new() -> Self {
        Self::default()
    }

    /// The region holding exactly these cells (any order, duplicates allowed).
    pub fn from_cells<I: IntoIterator<Item = Cell>>(cells: I) -> Self {
        let mut cells: Vec<Cell> = cells.into_iter().collect();
        cells.sort_unstable_by_key(|c| (c[1], c[0]));
        cells.dedup();
        let mut spans: Vec<RowSpan> = Vec::new();
        for [x, y] in cells {
            match spans.last_mut() {
                Some(last) if last.y == y && last.x1.checked_add(1) == Some(x) => last.x1 = x,
                _ => spans.push(RowSpan { y, x0: x, x1: x }),
            }
        }
        Region { spans }
    }

    /// The region covered by these spans, normalised: spans with `x1 < x0` are
    /// dropped, overlapping and touching spans of a row are merged.
    pub fn from_spans(mut spans: Vec<RowSpan>) -> Self {
        spans.retain(|s| s.x0 <= s.x1);
        spans.sort_unstable();
        let mut out: Vec<RowSpan> = Vec::with_capacity(spans.len());
        for s in spans {
            match out.last_mut() {
                Some(last) if last.y == s.y && s.x0 <= last.x1.saturating_add(1) => {
                    last.x1 = last.x1.max(s.x1);
                }
                _ => out.push(s),
            }
        }
        Region { spans: out }
    }

    /// The spans, sorted by `(y, x0)`.
    pub fn spans(&self) -> &[RowSpan] {
        &self.spans
    }

    /// Number of cells.
    pub fn cell_count(&self) -> u64 {
        self.spans.iter().map(RowSpan::len).sum()
    }

    /// True when the region holds no cell.
    pub fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }

    /// Whether `cell` is in the region (binary search, O(log spans)).
    pub fn contains(&self, cell: Cell) -> bool {
        let [x, y] = cell;
        let idx = self.spans.partition_point(|s| (s.y, s.x1) < (y, x));
        self.spans
            .get(idx)
            .is_some_and(|s| s.y == y && s.x0 <= x && x <= s.x1)
    }

    /// Every cell, row by row.
    pub fn cells(&self) -> impl Iterator<Item = Cell> + '_ {
        self.spans
            .iter()
            .flat_map(|s| (s.x0..=s.x1).map(move |x| [x, s.y]))
    }

    /// Every cell inside a `width x height` grid, row by row: the cells of
    /// [`Region::cells`] with `x < width` and `y < height`. Spans are clipped before
    /// they are walked, so a span from the bus reaching `u32::MAX` costs no more than
    /// the grid's width.
    pub fn cells_within(&self, width: u32, height: u32) -> impl Iterator<Item = Cell> + '_ {
        let rows = self.spans.partition_point(|s| s.y < height);
        self.spans[..rows]
            .iter()
            .filter(move |s| s.x0 < width)
            .flat_map(move |s| (s.x0..=s.x1.min(width - 1)).map(move |x| [x, s.y]))
    }

    /// The union of two regions.
    pub fn union(&self, other: &Region) -> Region {
        let mut spans = self.spans.clone();
        spans.extend_from_slice(&other.spans);
        Region::from_spans(spans)
    }

    /// The cells of `self` that are not in `other`.
    pub fn difference(&self, other: &Region) -> Region {
        let mut out = Vec::new();
        for s in &self.spans {
            // Spans of `other` before `start` end left of `s` or lie on earlier rows.
            let start = other.spans.partition_point(|o| (o.y, o.x1) < (s.y, s.x0));
            let mut x0 = s.x0;
            let mut swallowed = false;
            for o in other.spans[start..]
                .iter()
                .take_while(|o| o.y == s.y && o.x0 <= s.x1)
            {
                if o.x0 > x0 {
                    out.push(RowSpan {
                        y: s.y,
                        x0,
                        x1: o.x0 - 1,
                    });
                }
                if o.x1 >= s.x1 {
                    swallowed = true;
                    break;
                }
                x0 = x0.max(o.x1 + 1);
            }
            if !swallowed {
                out.push(RowSpan {
                    y: s.y,
                    x0,
                    x1: s.x1,
                });
            }
        }
        Region { spans: out }
    }
}

impl fmt::Debug for Region {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Region({} cells in {} spans)",
            self.cell_count(),
            self.spans.len()
        )
    }
}

impl FromIterator<Cell> for Region {
    fn from_iter<I: IntoIterator<Item = Cell>>(iter: I) -> Self {
        Region::from_cells(iter)
    }
}

impl Serialize for Region {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.spans.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Region {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        Vec::<RowSpan>::deserialize(deserializer).map(Region::from_spans)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    fn set(r: &Region) -> BTreeSet<Cell> {
        r.cells().collect()
    }

    #[test]
    fn from_cells_merges_runs_and_dedups() {
        let r = Region::from_cells([[3, 1], [1, 1], [2, 1], [2, 1], [7, 1], [0, 0]]);
        assert_eq!(
            r.spans(),
            &[
                RowSpan { y: 0, x0: 0, x1: 0 },
                RowSpan { y: 1, x0: 1, x1: 3 },
                RowSpan { y: 1, x0: 7, x1: 7 },
            ]
        );
        assert_eq!(r.cell_count(), 5);
        assert!(r.contains([2, 1]) && r.contains([7, 1]) && !r.contains([4, 1]));
        assert!(!r.contains([0, 2]));
    }

    #[test]
    fn cells_within_clips_spans_before_walking_them() {
        let r = Region::from_spans(vec![
            RowSpan {
                y: 0,
                x0: 2,
                x1: u32::MAX,
            },
            RowSpan {
                y: 1,
                x0: 9,
                x1: 12,
            },
            RowSpan { y: 2, x0: 0, x1: 3 },
            RowSpan {
                y: u32::MAX,
                x0: 0,
                x1: u32::MAX,
            },
        ]);
        let inside: Vec<Cell> = r.cells_within(5, 2).collect();
        assert_eq!(inside, vec![[2, 0], [3, 0], [4, 0]]);
        assert_eq!(r.cells_within(0, 3).count(), 0);
        // The same cells, in the same order, as filtering every cell of a small region.
        let small = Region::from_cells([[0, 0], [4, 0], [5, 0], [1, 1], [7, 3], [2, 2]]);
        let filtered: Vec<Cell> = small.cells().filter(|c| c[0] < 5 && c[1] < 3).collect();
        assert_eq!(small.cells_within(5, 3).collect::<Vec<_>>(), filtered);
    }

    #[test]
    fn from_spans_normalises_untrusted_spans() {
        let r = Region::from_spans(vec![
            RowSpan { y: 2, x0: 5, x1: 9 },
            RowSpan { y: 2, x0: 0, x1: 4 },
            RowSpan { y: 2, x0: 3, x1: 6 },
            RowSpan { y: 1, x0: 9, x1: 2 },
        ]);
        assert_eq!(r.spans(), &[RowSpan { y: 2, x0: 0, x1: 9 }]);
    }

    #[test]
    fn set_operations_match_brute_force() {
        // A small deterministic pseudo-random sweep (xorshift) against BTreeSet.
        let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for _ in 0..300 {
            let a: Vec<Cell> = (0..(next() % 40))
                .map(|_| [(next() % 12) as u32, (next() % 4) as u32])
                .collect();
            let b: Vec<Cell> = (0..(next() % 40))
                .map(|_| [(next() % 12) as u32, (next() % 4) as u32])
                .collect();
            let ra = Region::from_cells(a.clone());
            let rb = Region::from_cells(b.clone());
            let sa: BTreeSet<Cell> = a.into_iter().collect();
            let sb: BTreeSet<Cell> = b.into_iter().collect();
            assert_eq!(set(&ra.union(&rb)), sa.union(&sb).copied().collect());
            assert_eq!(
                set(&ra.difference(&rb)),
                sa.difference(&sb).copied().collect(),
                "{ra:?} minus {rb:?}"
            );
            for x in 0..13 {
                for y in 0..5 {
                    assert_eq!(ra.contains([x, y]), sa.contains(&[x, y]));
                }
            }
        }
    }
}
