//! The shipped sweep: the shipped orchard (02) with 3 to 10 UAVs and seeds 2 to 4,
//! starts left to the coordinator, edited line by line exactly as
//! `scripts/orchard-sweep.sh` edits it, so both fly the same 24 missions.

use std::ops::RangeInclusive;

/// The scenario seeds it flies.
pub const SEEDS: RangeInclusive<u64> = 2..=4;

/// The fleet sizes it flies.
pub const COUNTS: RangeInclusive<usize> = 3..=10;

/// Every (seed, UAV count) of the sweep, in the script's order: by seed, then count.
pub fn fleets() -> Vec<(u64, usize)> {
    SEEDS
        .flat_map(|seed| COUNTS.map(move |count| (seed, count)))
        .collect()
}

/// The orchard's text with `count` UAVs, scenario seed `seed`, no `starts` and the
/// name `orchard_s<seed>_n<count>`. `None` when a line the script edits is no longer
/// in the shipped file.
pub fn orchard_text(seed: u64, count: usize) -> Option<String> {
    let text = &scenarios::find_shipped("02_small_orchard")?.text;
    let (mut count_line, mut seed_line, mut name_line) = (false, false, false);
    let mut out = Vec::new();
    for line in text.lines() {
        if line.starts_with("starts = ") {
            continue;
        }
        out.push(if line == "count = 3" {
            count_line = true;
            format!("count = {count}")
        } else if line == "seed = 2" {
            seed_line = true;
            format!("seed = {seed}")
        } else if let Some(rest) = line.strip_prefix("name = \"small_orchard\"") {
            name_line = true;
            format!("name = \"orchard_s{seed}_n{count}\"{rest}")
        } else {
            line.to_string()
        });
    }
    (count_line && seed_line && name_line).then(|| out.join("\n") + "\n")
}
