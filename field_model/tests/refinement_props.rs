//! `Refinement::update` against a full `refine` of the new G, bit for bit, after every
//! change of random sequences on random grids.

use field_model::morphology::{RefineParams, Refinement, refine};
use field_model::{Cell, Grid};
use proptest::prelude::*;

/// One edit of G.
#[derive(Clone, Debug)]
enum Change {
    /// A cell set (`true`) or cleared.
    Cell { x: u32, y: u32, obstacle: bool },
    /// A rectangle of `w x h` cells from `(x, y)`, set or cleared.
    Rect {
        x: u32,
        y: u32,
        w: u32,
        h: u32,
        obstacle: bool,
    },
    /// A cell on one of the four edges.
    Edge { side: u8, at: u32, obstacle: bool },
    /// A no-fly cell added (the update refines in full).
    NoFly { x: u32, y: u32 },
    /// A crop height written (layers only).
    Crop { x: u32, y: u32 },
}

fn change() -> impl Strategy<Value = Change> {
    let c = any::<u32>();
    prop_oneof![
        4 => (c, c, any::<bool>()).prop_map(|(x, y, obstacle)| Change::Cell { x, y, obstacle }),
        3 => (c, c, 1u32..9, 1u32..9, any::<bool>())
            .prop_map(|(x, y, w, h, obstacle)| Change::Rect { x, y, w, h, obstacle }),
        2 => (0u8..4, c, any::<bool>()).prop_map(|(side, at, obstacle)| Change::Edge {
            side,
            at,
            obstacle
        }),
        1 => (c, c).prop_map(|(x, y)| Change::NoFly { x, y }),
        1 => (c, c).prop_map(|(x, y)| Change::Crop { x, y }),
    ]
}

fn apply(g: &mut Grid, ch: &Change) {
    let (w, h) = (g.width(), g.height());
    let n = g.len();
    match *ch {
        Change::Cell { x, y, obstacle } => {
            g.set_obstacle(Cell::new(x % w, y % h), obstacle);
        }
        Change::Rect {
            x,
            y,
            w: rw,
            h: rh,
            obstacle,
        } => {
            let (x0, y0) = (x % w, y % h);
            for cy in y0..(y0 + rh).min(h) {
                for cx in x0..(x0 + rw).min(w) {
                    g.set_obstacle(Cell::new(cx, cy), obstacle);
                }
            }
        }
        Change::Edge { side, at, obstacle } => {
            let c = match side {
                0 => Cell::new(0, at % h),
                1 => Cell::new(w - 1, at % h),
                2 => Cell::new(at % w, 0),
                _ => Cell::new(at % w, h - 1),
            };
            g.set_obstacle(c, obstacle);
        }
        Change::NoFly { x, y } => {
            let i = g.index(Cell::new(x % w, y % h));
            g.layers.no_fly.set(i, true, n);
        }
        Change::Crop { x, y } => {
            let i = g.index(Cell::new(x % w, y % h));
            g.layers.crop_height_m.set(i, 0.5, n);
        }
    }
}

/// A random field: scattered obstacles, a few blocks, an optional boundary band (cells
/// outside a field polygon are obstacles) and a few no-fly cells.
fn field() -> impl Strategy<Value = Grid> {
    (
        1u32..48,
        1u32..48,
        prop_oneof![Just(1.0), Just(0.5), Just(2.0), Just(0.7)],
        0.0f64..0.25,
        0u32..4,
        any::<bool>(),
        proptest::collection::vec(any::<u32>(), 0..3),
        any::<u64>(),
    )
        .prop_map(|(w, h, s, density, blocks, band, no_fly, seed)| {
            let mut g = Grid::new(w, h, s).expect("grid");
            let mut r = seed | 1;
            let mut next = move || {
                r ^= r << 13;
                r ^= r >> 7;
                r ^= r << 17;
                r
            };
            for c in g.cells().collect::<Vec<_>>() {
                if (next() % 10_000) as f64 / 10_000.0 < density {
                    g.set_obstacle(c, true);
                }
            }
            for _ in 0..blocks {
                let (x0, y0) = ((next() % w as u64) as u32, (next() % h as u64) as u32);
                let (bw, bh) = (1 + (next() % 7) as u32, 1 + (next() % 7) as u32);
                for y in y0..(y0 + bh).min(h) {
                    for x in x0..(x0 + bw).min(w) {
                        g.set_obstacle(Cell::new(x, y), true);
                    }
                }
            }
            if band {
                for c in g.cells().collect::<Vec<_>>() {
                    if c.x == 0 || c.y == 0 || c.x + 1 == w || c.y + 1 == h {
                        g.set_obstacle(c, true);
                    }
                }
            }
            let n = g.len();
            for k in no_fly {
                g.layers.no_fly.set(k as usize % n, true, n);
            }
            g
        })
}

fn params() -> impl Strategy<Value = RefineParams> {
    // Radii in cells (times the cell size below), 0 included: each stage on and off.
    (
        prop_oneof![Just(0.0), 0.5f64..3.5],
        prop_oneof![Just(0.0), 0.5f64..3.5],
        prop_oneof![Just(0.0), 0.5f64..4.5],
    )
        .prop_map(|(speck, gap, margin)| RefineParams {
            speck_radius_m: speck,
            gap_radius_m: gap,
            safety_margin_m: margin,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn update_equals_full_refine_after_every_change(
        mut g in field(),
        cells in params(),
        changes in proptest::collection::vec(change(), 1..12),
    ) {
        let s = g.cell_size();
        let p = RefineParams {
            speck_radius_m: cells.speck_radius_m * s,
            gap_radius_m: cells.gap_radius_m * s,
            safety_margin_m: cells.safety_margin_m * s,
        };
        // The default share, and windows whatever their size (never the full refine
        // unless the no-fly layer changes), so that small grids exercise the windows.
        let mut r = Refinement::new(&g, &p).expect("refine");
        let mut windows = r.clone();
        windows.set_full_refine_share(1.0);
        prop_assert_eq!(r.grid(), &refine(&g, &p).expect("refine"));
        for (k, ch) in changes.iter().enumerate() {
            apply(&mut g, ch);
            let full = refine(&g, &p).expect("refine");
            for (r, windowed) in [(&mut r, false), (&mut windows, true)] {
                let stats = r.update(&g).expect("update");
                prop_assert!(
                    !(windowed && stats.full) || matches!(ch, Change::NoFly { .. }),
                    "change {k} {ch:?} refined in full: {stats:?}"
                );
                prop_assert!(
                    r.grid() == &full,
                    "change {k} {ch:?} ({stats:?}) {p:?}:\nG\n{}\nincremental\n{}\nfull\n{}",
                    g.to_ascii(),
                    r.grid().to_ascii(),
                    full.to_ascii()
                );
            }
        }
    }
}
