//! Writers for a [`Table`]: Markdown (what docs quote), JSON (serde, everything), and
//! an SVG of the routes on one map (plain string building).

use crate::error::BaselineError;
use crate::problem::Problem;
use crate::table::{Row, Summary, Table};
use std::fmt::Write as _;

/// One row of the paper's Table 5.1 as printed, with the route-length claim of its
/// text ("PSO ... 51.73 % longer than EGA+ID*").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperRow {
    /// Algorithm.
    pub name: &'static str,
    /// Inflection count.
    pub inflections: u32,
    /// Time, seconds (MATLAB on an i7-9700K).
    pub time_s: f64,
    /// "Accuracy", undefined in the paper.
    pub accuracy: f64,
    /// Route length over EGA+ID*'s, minus one, percent, as the text claims.
    pub longer_than_ega_idstar_pct: Option<f64>,
}

/// The paper's Table 5.1 and the percentages of its section 5 text.
pub const PAPER_TABLE_5_1: [PaperRow; 12] = [
    PaperRow {
        name: "PSO",
        inflections: 16,
        time_s: 12.35,
        accuracy: 48.7,
        longer_than_ega_idstar_pct: Some(51.73),
    },
    PaperRow {
        name: "ACO",
        inflections: 15,
        time_s: 10.8,
        accuracy: 46.6,
        longer_than_ega_idstar_pct: Some(47.48),
    },
    PaperRow {
        name: "GA",
        inflections: 15,
        time_s: 11.63,
        accuracy: 48.3,
        longer_than_ega_idstar_pct: Some(46.59),
    },
    PaperRow {
        name: "DWA",
        inflections: 15,
        time_s: 10.46,
        accuracy: 45.5,
        longer_than_ega_idstar_pct: Some(31.57),
    },
    PaperRow {
        name: "D*",
        inflections: 17,
        time_s: 8.93,
        accuracy: 58.8,
        longer_than_ega_idstar_pct: Some(22.34),
    },
    PaperRow {
        name: "A*",
        inflections: 17,
        time_s: 9.02,
        accuracy: 56.4,
        longer_than_ega_idstar_pct: Some(20.39),
    },
    PaperRow {
        name: "EGA",
        inflections: 12,
        time_s: 8.83,
        accuracy: 74.1,
        longer_than_ega_idstar_pct: None,
    },
    PaperRow {
        name: "ID*",
        inflections: 11,
        time_s: 9.57,
        accuracy: 74.83,
        longer_than_ega_idstar_pct: None,
    },
    PaperRow {
        name: "IACO",
        inflections: 13,
        time_s: 7.96,
        accuracy: 73.36,
        longer_than_ega_idstar_pct: Some(7.80),
    },
    PaperRow {
        name: "Q Learning",
        inflections: 12,
        time_s: 7.07,
        accuracy: 81.23,
        longer_than_ega_idstar_pct: Some(9.20),
    },
    PaperRow {
        name: "A*+DWA",
        inflections: 10,
        time_s: 6.86,
        accuracy: 84.6,
        longer_than_ega_idstar_pct: Some(2.49),
    },
    PaperRow {
        name: "EGA+ID*",
        inflections: 9,
        time_s: 5.54,
        accuracy: 91.1,
        longer_than_ega_idstar_pct: Some(0.0),
    },
];

/// The paper's row for a planner name, if it has one. Both of this project's EGA rows
/// ([`crate::registry::EGA_PAPER_ROW`], [`crate::registry::EGA_SEEDED_ROW`]) stand
/// beside the paper's one "EGA" row.
pub fn paper_row(name: &str) -> Option<&'static PaperRow> {
    let name = if name == crate::registry::EGA_PAPER_ROW || name == crate::registry::EGA_SEEDED_ROW
    {
        "EGA"
    } else {
        name
    };
    PAPER_TABLE_5_1.iter().find(|r| r.name == name)
}

fn pct(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

fn med(s: &Option<Summary>, f: impl Fn(f64) -> String) -> String {
    s.as_ref().map_or("-".to_string(), |s| f(s.median))
}

fn spread(s: &Option<Summary>, digits: usize) -> String {
    s.as_ref().map_or("-".to_string(), |s| {
        if s.n == 1 {
            format!("{:.*}", digits, s.median)
        } else {
            format!(
                "{:.*} [{:.*}, {:.*}]",
                digits, s.median, digits, s.min, digits, s.max
            )
        }
    })
}

fn rows_table(out: &mut String, rows: &[Row]) {
    let ega_idstar = rows
        .iter()
        .find(|r| r.planner == "EGA+ID*")
        .and_then(|r| r.length_m.as_ref().map(|s| s.median));
    let _ = writeln!(
        out,
        "| Algorithm | Valid | Feasible | Length km | Ratio to any-angle: median [min, max] | Inflections | Max turn deg | Total turn deg | Min clearance m | Time s: median [p25, p75] | Iterations | vs EGA+ID* (paper) | Paper: inflections, time s, accuracy |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let time = r.time_s.as_ref().map_or("-".to_string(), |s| {
            format!("{:.3} [{:.3}, {:.3}]", s.median, s.p25, s.p75)
        });
        let paper = paper_row(&r.planner);
        let vs = match (ega_idstar, r.length_m.as_ref()) {
            (Some(e), Some(l)) if e > 0.0 => format!("{:+.1} %", 100.0 * (l.median / e - 1.0)),
            _ => "-".to_string(),
        };
        let vs_paper = paper
            .and_then(|p| p.longer_than_ega_idstar_pct)
            .map_or(String::new(), |x| format!(" ({x:+.2} %)"));
        let paper_cols = paper.map_or("-".to_string(), |p| {
            format!("{}, {:.2}, {:.2}", p.inflections, p.time_s, p.accuracy)
        });
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {}{} | {} |",
            r.planner,
            pct(r.success_rate),
            pct(r.feasible_rate),
            med(&r.length_m, |x| format!("{:.1}", x / 1000.0)),
            spread(&r.length_ratio, 3),
            med(&r.inflections, |x| format!("{x:.0}")),
            med(&r.max_turn_rad, |x| format!("{:.1}", x.to_degrees())),
            med(&r.total_turn_rad, |x| format!("{:.0}", x.to_degrees())),
            r.min_clearance_m
                .map_or("-".to_string(), |c| format!("{c:.0}")),
            time,
            med(&r.iterations, |x| format!("{x:.0}")),
            vs,
            vs_paper,
            paper_cols,
        );
    }
}

/// The table as Markdown: one table per map, one for all maps pooled when there are
/// several, then each planner's failures, with a legend saying what each column means.
pub fn to_markdown(table: &Table) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Seeds per planner and map: {} ({:?}).\n",
        table.seeds.len(),
        table.seeds
    );
    for (mi, m) in table.maps.iter().enumerate() {
        let _ = writeln!(
            out,
            "### Map `{}`: {} x {} cells of {} m, obstacle density {:.1} %, margin {} m, turn limit {:.1} deg per cell\n",
            m.name,
            m.width_cells,
            m.height_cells,
            m.cell_size_m,
            100.0 * m.obstacle_density,
            m.safety_margin_m,
            m.max_turn_rad.to_degrees()
        );
        match (&m.reference_length_m, &m.reference_check) {
            (Some(l), Some(c)) => {
                let _ = writeln!(
                    out,
                    "Reference: the any-angle shortest path keeping the margin, {:.2} km, {} vertices, max turn {:.1} deg per cell (not turn-limited), computed in {:.3} s.\n",
                    l / 1000.0,
                    c.vertices,
                    c.max_turn_rad.to_degrees(),
                    m.reference_time_s
                );
            }
            _ => {
                let _ = writeln!(
                    out,
                    "Reference: no any-angle path keeps the margin on this map.\n"
                );
            }
        }
        if let Some(rows) = table.rows_by_map.get(mi) {
            rows_table(&mut out, rows);
        }
        out.push('\n');
    }
    if table.maps.len() > 1 {
        let _ = writeln!(out, "### All {} maps pooled\n", table.maps.len());
        rows_table(&mut out, &table.rows);
        out.push('\n');
    }
    let _ = writeln!(out, "### Failures (the planner's own verdict)\n");
    let mut any = false;
    for r in &table.rows {
        for f in &r.failures {
            any = true;
            let _ = writeln!(
                out,
                "- {}: {} x {} (e.g. {})",
                r.planner, f.count, f.kind, f.example
            );
        }
    }
    if !any {
        let _ = writeln!(out, "- none");
    }
    let has = |name: &str| table.rows.iter().any(|r| r.planner == name);
    if has(crate::registry::EGA_PAPER_ROW) || has(crate::registry::EGA_SEEDED_ROW) {
        let _ = writeln!(
            out,
            "\nThe two EGA rows: *{}* is the EGA as the paper describes it (random-walk initial population, no any-angle seed, no quality bound, stopped by eq. 3.9 or MaxGen); *{}* is the EGA as the fleet plans with it (the any-angle shortest path joins the population and the run stops once the best route reaches a bound computed from that same path), so it measures the any-angle search. EGA+ID* flies the seeded EGA's route.",
            crate::registry::EGA_PAPER_ROW,
            crate::registry::EGA_SEEDED_ROW
        );
    }
    let _ = writeln!(
        out,
        "\nColumns: *Valid* = route from S to D keeping the margin from every obstacle square of G and the turn limit (heading change per cell of travel); *Feasible* = the same without the turn limit. Length and ratio are medians over feasible runs; inflections, turns and clearance over the routes each planner claimed; time is wall time of the planning call alone. *vs EGA+ID\\** compares median lengths with the EGA+ID\\* row when it is present; the paper's claim follows in brackets. The paper's *accuracy* is not defined in its text and has no counterpart here."
    );
    out
}

/// The table as pretty-printed JSON (every run, every row, every map).
pub fn to_json(table: &Table) -> Result<String, BaselineError> {
    Ok(serde_json::to_string_pretty(table)?)
}

/// A table back from [`to_json`]'s output.
pub fn from_json(text: &str) -> Result<Table, BaselineError> {
    Ok(serde_json::from_str(text)?)
}

const PALETTE: [&str; 13] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf", "#000080", "#b8860b", "#00a0a0",
];

/// An SVG picture of map `map` of the table: G's obstacles (dark), G's margin band as
/// G' sees it (light), the any-angle reference (black dashes), and the route of each
/// planner's first-seed run (solid when valid, dashed when feasible but over the turn
/// limit, dotted when infeasible or failed). `problem` must be that map's problem.
pub fn to_svg(table: &Table, map: usize, problem: &Problem) -> String {
    let g = problem.grid();
    let gp = problem.refined();
    let (w_m, h_m) = g.extent_m();
    let px = 900.0;
    let scale = px / w_m.max(h_m);
    let (w_px, h_px) = (w_m * scale, h_m * scale);
    let legend_w = 380.0;
    let tx = |x: f64| x * scale;
    let ty = |y: f64| h_px - y * scale;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" viewBox="0 0 {:.0} {:.0}" font-family="sans-serif" font-size="13">"#,
        w_px + legend_w,
        h_px,
        w_px + legend_w,
        h_px
    );
    let _ = writeln!(
        s,
        r##"<rect x="0" y="0" width="{w_px:.1}" height="{h_px:.1}" fill="#ffffff" stroke="#000000"/>"##
    );
    let cs = g.cell_size() * scale;
    // Row runs of cells, light band first so obstacles paint over it.
    for (grid, fill) in [(gp, "#d9d9d9"), (g, "#555555")] {
        let _ = write!(
            s,
            r#"<g fill="{fill}" stroke="none" shape-rendering="crispEdges">"#
        );
        for y in 0..grid.height() {
            let mut x = 0;
            while x < grid.width() {
                if grid.is_free(field_model::Cell::new(x, y)) {
                    x += 1;
                    continue;
                }
                let x0 = x;
                while x < grid.width() && !grid.is_free(field_model::Cell::new(x, y)) {
                    x += 1;
                }
                let _ = write!(
                    s,
                    r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}"/>"#,
                    x0 as f64 * cs,
                    h_px - (y + 1) as f64 * cs,
                    (x - x0) as f64 * cs,
                    cs
                );
            }
        }
        let _ = writeln!(s, "</g>");
    }
    let polyline = |pts: &[[f64; 2]], stroke: &str, dash: &str, width: f64| {
        let mut p = String::new();
        for q in pts {
            let _ = write!(p, "{:.2},{:.2} ", tx(q[0]), ty(q[1]));
        }
        format!(
            r#"<polyline points="{}" fill="none" stroke="{stroke}" stroke-width="{width}" stroke-dasharray="{dash}" stroke-linejoin="round"/>"#,
            p.trim_end()
        )
    };
    let mut legend: Vec<(String, String, String)> = Vec::new();
    if let Some(info) = table.maps.get(map)
        && !info.reference_path.is_empty()
    {
        let _ = writeln!(
            s,
            "{}",
            polyline(&info.reference_path, "#000000", "8 5", 2.0)
        );
        legend.push((
            format!(
                "any-angle reference {:.1} km",
                info.reference_length_m.unwrap_or(0.0) / 1000.0
            ),
            "#000000".into(),
            "8 5".into(),
        ));
    }
    let mut colour = 0;
    let mut seen: Vec<&str> = Vec::new();
    for r in table
        .runs
        .iter()
        .filter(|r| r.map == map && !r.path.is_empty())
    {
        if seen.contains(&r.planner.as_str()) {
            continue;
        }
        seen.push(&r.planner);
        let c = PALETTE[colour % PALETTE.len()];
        colour += 1;
        let (dash, note) = if r.success() {
            ("none", format!("{:.1} km", r.check.length_m / 1000.0))
        } else if r.feasible() {
            (
                "6 3",
                format!("{:.1} km, turns over limit", r.check.length_m / 1000.0),
            )
        } else {
            ("2 3", "failed".to_string())
        };
        let _ = writeln!(s, "{}", polyline(&r.path, c, dash, 1.6));
        legend.push((format!("{} ({note})", r.planner), c.into(), dash.into()));
    }
    let marker = |p: field_model::Point, fill: &str| {
        format!(
            r##"<circle cx="{:.2}" cy="{:.2}" r="6" fill="{fill}" stroke="#000000"/>"##,
            tx(p.x),
            ty(p.y)
        )
    };
    let _ = writeln!(s, "{}", marker(problem.start(), "#00c000"));
    let _ = writeln!(s, "{}", marker(problem.goal(), "#e00000"));
    let lx = w_px + 12.0;
    let _ = writeln!(
        s,
        r#"<text x="{lx:.1}" y="20" font-weight="bold">{}</text>"#,
        table.maps.get(map).map_or("", |m| m.name.as_str())
    );
    for (i, (label, colour, dash)) in legend.iter().enumerate() {
        let y = 44.0 + 20.0 * i as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{lx:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="2.5" stroke-dasharray="{dash}"/><text x="{:.1}" y="{:.1}">{}</text>"#,
            y - 4.0,
            lx + 28.0,
            y - 4.0,
            lx + 34.0,
            y,
            escape(label)
        );
    }
    let _ = writeln!(s, "</svg>");
    s
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
