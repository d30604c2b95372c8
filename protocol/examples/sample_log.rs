//! Writes a synthetic fleet log with the real recorder, for checking log tooling
//! (`protocol/ci/check_mcap.py`, `check_foxglove.py`, Foxglove) without flying.
//!
//! ```text
//! cargo run --release -p protocol --example sample_log -- OUT.mcap
//! ```
//!
//! Three UAVs sweep a 60 x 40 field on the in-process bus; every message type is
//! sent at least once. Prints what was published as JSON on stdout (the counts the
//! checks can expect).

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use protocol::log::{Recorder, RecorderOptions};
use protocol::msg::*;
use protocol::topic::{FleetId, sender};
use protocol::transport::Outbox;
use protocol::transport::inproc::InProcessHub;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .ok_or("usage: sample_log OUT.mcap")?;
    let fleet = FleetId::new("sample")?;
    let hub = InProcessHub::new();
    let recorder = Recorder::spawn(
        Arc::new(hub.transport()),
        &fleet,
        &out,
        RecorderOptions::default(),
    )?;

    let mut coord = Outbox::new(
        Arc::new(hub.transport()),
        Stamper::new(&fleet, sender::COORDINATOR)?,
    );
    let uav_ids = [1u32, 2, 3];
    let mut agents: Vec<Outbox> = uav_ids
        .iter()
        .map(|&u| {
            Ok(Outbox::new(
                Arc::new(hub.transport()),
                Stamper::new(&fleet, &sender::uav(u))?,
            ))
        })
        .collect::<protocol::Result<_>>()?;
    let mut per_topic: BTreeMap<String, u64> = BTreeMap::new();
    let mut count = |e: &Envelope| {
        if let Ok(t) = e.topic() {
            *per_topic.entry(t.as_str().to_owned()).or_insert(0) += 1;
        }
    };

    let (w, h, cell) = (60u32, 40u32, 0.5);
    let mut cells = vec![FieldMap::FREE; (w * h) as usize];
    for x in 25..30 {
        cells[(20 * w + x) as usize] = FieldMap::OBSTACLE;
    }
    count(&coord.send(
        0.0,
        MissionStatus {
            phase: MissionPhase::Planning,
            summary: None,
        },
    )?);
    for (a, &u) in agents.iter_mut().zip(&uav_ids) {
        count(&a.send(
            0.0,
            AgentHello {
                uav: u,
                pid: std::process::id(),
                host: "sample".into(),
                software_version: env!("CARGO_PKG_VERSION").into(),
                position: Some([0.5, f64::from(u) * 6.0]),
                nonce: u64::from(u) + 1,
            },
        )?);
    }
    count(&coord.send(
        0.0,
        FieldMap {
            width: w,
            height: h,
            cell_size_m: cell,
            field_version: 0,
            cells,
        },
    )?);
    for &u in &uav_ids {
        let y = f64::from(u) * 6.0;
        let route: Vec<Point> = (0..=60).map(|k| [f64::from(k) * 0.5, y]).collect();
        count(&coord.send(
            0.1,
            PlanningRecord {
                planner: "ega.coverage".into(),
                call_id: u64::from(u),
                uav: Some(u),
                inputs: protocol::codec::encode_value(&(u, 42u64))?,
                outputs: protocol::codec::encode_value(&route)?,
                duration_s: 0.002,
            },
        )?);
        count(&coord.send(
            0.1,
            Plan {
                plan_version: 1,
                uav: u,
                field_version: 0,
                reason: PlanReason::Initial,
                critical_nodes: vec![0, route.len() as u32 - 1],
                route,
                region: Region::from_cells((0..60).map(|x| [x, u * 12])),
                length_m: 30.0,
                energy_j: 900.0,
            },
        )?);
    }
    count(&coord.send(
        0.1,
        MissionStatus {
            phase: MissionPhase::Running,
            summary: None,
        },
    )?);
    for step in 0..=120u32 {
        let t = 0.2 + f64::from(step) * 0.1;
        if step % 10 == 0 {
            count(&coord.send(
                t,
                Clock {
                    sim_time_s: t,
                    time_factor: 10.0,
                    paused: false,
                    step: None,
                },
            )?);
            count(
                &coord.send(
                    t,
                    Coverage {
                        covered_cells: u64::from(step / 2) * 3,
                        total_cells: 180,
                        free_ground: FreeGround {
                            free_cells: 200,
                            covered_cells: u64::from(step / 2) * 3,
                        },
                        per_uav: uav_ids
                            .iter()
                            .map(|&u| UavCoverage {
                                uav: u,
                                covered_cells: u64::from(step / 2),
                                region_cells: 60,
                            })
                            .collect(),
                    },
                )?,
            );
        }
        for (a, &u) in agents.iter_mut().zip(&uav_ids) {
            let x = (f64::from(step) * 0.25).min(30.0);
            count(&a.send(
                t,
                Telemetry {
                    uav: u,
                    position: [x, f64::from(u) * 6.0],
                    altitude_m: 3.0,
                    velocity: [2.5, 0.0],
                    heading_rad: 0.0,
                    battery: 1.0 - f64::from(step) * 0.002,
                    plan_version: 1,
                    progress_m: x,
                    covered: Region::from_cells([[step / 2, u * 12]]),
                    state: if step == 120 {
                        FlightState::Done
                    } else {
                        FlightState::Flying
                    },
                    min_clearance_m: 1.8,
                    distance_m: x,
                    energy_j: x * 30.0,
                    step: None,
                },
            )?);
        }
        if step == 40 {
            let report = agents[1].send(
                t,
                ObstacleReport {
                    reporter: 2,
                    added: Region::from_cells((30..33).flat_map(|x| [[x, 24], [x, 25]])),
                    cleared: Region::new(),
                    sensed_sim_s: t - 0.05,
                    motion: ObstacleMotion::Static,
                },
            )?;
            count(&report);
            let merged = MessageRef::to(&report.header);
            count(&coord.send(
                t,
                FieldUpdate {
                    field_version: 1,
                    added: Region::from_cells((30..33).flat_map(|x| [[x, 24], [x, 25]])),
                    cleared: Region::new(),
                    merged: vec![merged.clone()],
                },
            )?);
            for (a, &u) in agents.iter_mut().zip(&uav_ids) {
                count(&a.send(
                    t,
                    ReportApplied {
                        uav: u,
                        report: merged.clone(),
                        via_field_version: Some(1),
                        replanned: u == 2,
                    },
                )?);
            }
        }
    }
    let published = coord.published() + agents.iter().map(Outbox::published).sum::<u64>();
    count(
        &coord.send(
            12.3,
            MissionStatus {
                phase: MissionPhase::Completed,
                summary: Some(MissionSummary {
                    coverage_fraction: 1.0,
                    coverage_fraction_of_free: 0.9,
                    collisions: 0,
                    min_clearance_m: 1.8,
                    max_turn_rad: 0.0,
                    per_uav: uav_ids
                        .iter()
                        .map(|&u| UavSummary {
                            uav: u,
                            distance_m: 30.0,
                            energy_j: 900.0,
                            replans: u64::from(u == 2),
                            covered_cells: 60,
                            final_state: FlightState::Done,
                        })
                        .collect(),
                    replans: 1,
                    obstacle_reports: 1,
                    messages_published: published + 1,
                    sim_duration_s: 12.3,
                    wall_s: 0.1,
                    dropped: Default::default(),
                }),
            },
        )?,
    );
    let total = published + 1;
    if !recorder.wait_logged(total, Duration::from_secs(20)) {
        return Err(format!("recorder logged {} of {total} messages", recorder.logged()).into());
    }
    let stats = recorder.stop()?;
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "file": out,
            "published": total,
            "logged": stats.messages_logged,
            "foxglove_messages": stats.foxglove_messages,
            "topics": per_topic,
        }))?
    );
    Ok(())
}
