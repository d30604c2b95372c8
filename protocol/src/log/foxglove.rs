//! Foxglove views of the fleet: JSON messages with Foxglove's well-known schemas,
//! derived from wire messages, so a log opens in Foxglove with the field, the UAVs,
//! their planned routes, flown paths and sensed obstacles in one 3D panel.
//!
//! | topic                  | schema                 | from                                  |
//! |------------------------|------------------------|---------------------------------------|
//! | `/foxglove/field`      | `foxglove.Grid`        | `FieldMap`, `FieldUpdate` (applied)   |
//! | `/foxglove/uav_poses`  | `foxglove.PosesInFrame`| `Telemetry` (latest pose of each UAV) |
//! | `/foxglove/routes`     | `foxglove.SceneUpdate` | `Plan` (route and critical nodes)     |
//! | `/foxglove/flown`      | `foxglove.SceneUpdate` | `Telemetry` (path, 32-point pieces)   |
//! | `/foxglove/obstacles`  | `foxglove.SceneUpdate` | `ObstacleReport` (one cube per span)  |
//!
//! The schema texts are Foxglove's published JSON schemas (npm `@foxglove/schemas`,
//! version in `schemas/foxglove/VERSION`), embedded from `protocol/schemas/foxglove/`
//! and written by `protocol/ci/export_foxglove_schemas.js`. Everything is in frame
//! [`FRAME`], the field frame in metres; the grid's cell values are the field map's
//! (1 free, 0 obstacle), field name `free`.

use std::collections::{BTreeMap, BTreeSet, HashMap};

use base64::Engine as _;
use serde_json::{Value, json};

use crate::msg::{Body, Envelope, FieldMap, ObstacleMotion, Point, Region, UavId};

/// Frame id of every Foxglove message: the field frame.
pub const FRAME: &str = "field";
/// Topic of the occupancy grid.
pub const TOPIC_FIELD: &str = "/foxglove/field";
/// Topic of the UAV poses.
pub const TOPIC_UAV_POSES: &str = "/foxglove/uav_poses";
/// Topic of the planned routes.
pub const TOPIC_ROUTES: &str = "/foxglove/routes";
/// Topic of the flown paths.
pub const TOPIC_FLOWN: &str = "/foxglove/flown";
/// Topic of the sensed obstacles.
pub const TOPIC_OBSTACLES: &str = "/foxglove/obstacles";

/// Points per flown-path piece: a new scene entity starts after this many, so no
/// message grows with the mission.
const FLOWN_PIECE: usize = 32;

/// A flown-path piece is re-sent after this many new points.
const FLOWN_EVERY: u32 = 4;

/// A Foxglove JSON schema embedded in the crate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FoxgloveSchema {
    /// Schema name, e.g. `foxglove.Grid`.
    pub name: &'static str,
    /// The JSON schema text, as published.
    pub text: &'static str,
}

/// `foxglove.Grid`.
pub const GRID: FoxgloveSchema = FoxgloveSchema {
    name: "foxglove.Grid",
    text: include_str!("../../schemas/foxglove/Grid.json"),
};
/// `foxglove.SceneUpdate`.
pub const SCENE_UPDATE: FoxgloveSchema = FoxgloveSchema {
    name: "foxglove.SceneUpdate",
    text: include_str!("../../schemas/foxglove/SceneUpdate.json"),
};
/// `foxglove.PosesInFrame`.
pub const POSES_IN_FRAME: FoxgloveSchema = FoxgloveSchema {
    name: "foxglove.PosesInFrame",
    text: include_str!("../../schemas/foxglove/PosesInFrame.json"),
};

/// Every Foxglove channel of the log: topic and schema.
pub const CHANNELS: [(&str, FoxgloveSchema); 5] = [
    (TOPIC_FIELD, GRID),
    (TOPIC_UAV_POSES, POSES_IN_FRAME),
    (TOPIC_ROUTES, SCENE_UPDATE),
    (TOPIC_FLOWN, SCENE_UPDATE),
    (TOPIC_OBSTACLES, SCENE_UPDATE),
];

/// MCAP schema encoding of the Foxglove channels.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// MCAP message encoding of the Foxglove channels.
pub const MESSAGE_ENCODING: &str = "json";

/// One derived Foxglove message.
#[derive(Clone, Debug, PartialEq)]
pub struct FoxgloveMessage {
    /// Foxglove topic (one of the `TOPIC_*` constants).
    pub topic: &'static str,
    /// Its schema.
    pub schema: FoxgloveSchema,
    /// The message.
    pub json: Value,
}

#[derive(Clone, Copy, Debug)]
struct Pose {
    position: Point,
    altitude_m: f64,
    heading_rad: f64,
}

#[derive(Default)]
struct Track {
    piece: u32,
    points: Vec<Point>,
    added: u32,
}

/// Turns wire messages into Foxglove messages, keeping what it needs across
/// messages (the current field map, the last pose of each UAV, the flown paths).
#[derive(Default)]
pub struct FoxgloveState {
    map: Option<FieldMap>,
    poses: BTreeMap<UavId, Pose>,
    /// The UAVs that reported at `round_time`, and whether their poses are written.
    round: BTreeSet<UavId>,
    round_time: f64,
    round_written: bool,
    tracks: HashMap<UavId, Track>,
}

impl std::fmt::Debug for FoxgloveState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FoxgloveState")
            .field("has_map", &self.map.is_some())
            .field("uavs", &self.poses.len())
            .finish()
    }
}

fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn duration(s: f64) -> Value {
    let s = s.max(0.0);
    json!({ "sec": s.trunc() as i64, "nsec": ((s.fract()) * 1e9) as u32 })
}

fn position(x: f64, y: f64, z: f64) -> Value {
    json!({ "x": x, "y": y, "z": z })
}

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Value {
    json!({
        "position": position(x, y, z),
        "orientation": { "x": 0.0, "y": 0.0, "z": (yaw / 2.0).sin(), "w": (yaw / 2.0).cos() },
    })
}

fn color(rgba: [f64; 4]) -> Value {
    json!({ "r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3] })
}

/// A distinct colour per UAV.
fn uav_color(uav: UavId, alpha: f64) -> Value {
    const PALETTE: [[f64; 3]; 8] = [
        [0.12, 0.47, 0.71],
        [1.00, 0.50, 0.05],
        [0.17, 0.63, 0.17],
        [0.84, 0.15, 0.16],
        [0.58, 0.40, 0.74],
        [0.55, 0.34, 0.29],
        [0.89, 0.47, 0.76],
        [0.09, 0.75, 0.81],
    ];
    let c = PALETTE[uav as usize % PALETTE.len()];
    color([c[0], c[1], c[2], alpha])
}

fn line_strip(points: &[Point], z: f64, thickness: f64, c: Value) -> Value {
    json!({
        "type": 0,
        "pose": pose(0.0, 0.0, 0.0, 0.0),
        "thickness": thickness,
        "scale_invariant": true,
        "points": points.iter().map(|p| position(p[0], p[1], z)).collect::<Vec<_>>(),
        "color": c,
        "colors": [],
        "indices": [],
    })
}

struct Entity {
    id: String,
    lifetime_s: f64,
    lines: Vec<Value>,
    cubes: Vec<Value>,
    spheres: Vec<Value>,
    texts: Vec<Value>,
    metadata: Vec<(String, String)>,
}

impl Entity {
    fn new(id: String) -> Self {
        Entity {
            id,
            lifetime_s: 0.0,
            lines: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            texts: Vec::new(),
            metadata: Vec::new(),
        }
    }

    fn json(self, ts: &Value) -> Value {
        json!({
            "timestamp": ts,
            "frame_id": FRAME,
            "id": self.id,
            "lifetime": duration(self.lifetime_s),
            "frame_locked": false,
            "metadata": self.metadata.into_iter()
                .map(|(k, v)| json!({ "key": k, "value": v }))
                .collect::<Vec<_>>(),
            "arrows": [],
            "cubes": self.cubes,
            "spheres": self.spheres,
            "cylinders": [],
            "lines": self.lines,
            "triangles": [],
            "texts": self.texts,
            "models": [],
        })
    }
}

fn scene_update(ts: &Value, entities: Vec<Entity>) -> Value {
    json!({
        "deletions": [],
        "entities": entities.into_iter().map(|e| e.json(ts)).collect::<Vec<_>>(),
    })
}

impl FoxgloveState {
    /// A state with nothing seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Every UAV's latest pose.
    fn poses_message(&self, ts: &Value) -> FoxgloveMessage {
        FoxgloveMessage {
            topic: TOPIC_UAV_POSES,
            schema: POSES_IN_FRAME,
            json: json!({
                "timestamp": ts,
                "frame_id": FRAME,
                "poses": self.poses.values()
                    .map(|p| pose(p.position[0], p.position[1], p.altitude_m, p.heading_rad))
                    .collect::<Vec<_>>(),
            }),
        }
    }

    fn cell_size(&self) -> f64 {
        self.map.as_ref().map(|m| m.cell_size_m).unwrap_or(1.0)
    }

    fn grid(&self, ts: &Value) -> Option<FoxgloveMessage> {
        let m = self.map.as_ref()?;
        Some(FoxgloveMessage {
            topic: TOPIC_FIELD,
            schema: GRID,
            json: json!({
                "timestamp": ts,
                "frame_id": FRAME,
                "pose": pose(0.0, 0.0, 0.0, 0.0),
                "column_count": m.width,
                "cell_size": { "x": m.cell_size_m, "y": m.cell_size_m },
                "row_stride": m.width,
                "cell_stride": 1,
                "fields": [{ "name": "free", "offset": 0, "type": 1 }],
                "data": base64::engine::general_purpose::STANDARD.encode(&m.cells),
            }),
        })
    }

    fn cubes(&self, region: &Region, z: f64, c: &Value) -> Vec<Value> {
        let cs = self.cell_size();
        region
            .spans()
            .iter()
            .map(|s| {
                let n = f64::from(s.x1 - s.x0 + 1);
                let cx = (f64::from(s.x0) + n / 2.0) * cs;
                let cy = (f64::from(s.y) + 0.5) * cs;
                json!({
                    "pose": pose(cx, cy, z, 0.0),
                    "size": position(n * cs, cs, 2.0 * z),
                    "color": c,
                })
            })
            .collect()
    }

    /// The Foxglove messages `envelope` gives rise to (often none).
    pub fn on_envelope(&mut self, envelope: &Envelope) -> Vec<FoxgloveMessage> {
        let ts = time(envelope.header.wall_time_ns);
        match &envelope.body {
            Body::FieldMap(m) => {
                if m.validate().is_err() {
                    return Vec::new();
                }
                self.map = Some(m.clone());
                self.grid(&ts).into_iter().collect()
            }
            Body::FieldUpdate(u) => {
                let Some(map) = self.map.as_mut() else {
                    return Vec::new();
                };
                map.apply(u);
                self.grid(&ts).into_iter().collect()
            }
            Body::Telemetry(t) => {
                // All poses go out once per tick, when every UAV has reported at that
                // instant (with each telemetry message the log grew with the square of
                // the fleet). A round still unwritten when the next instant begins
                // (a UAV fell silent) goes out then; a UAV's last telemetry at once.
                let mut out = Vec::new();
                let at = envelope.header.sim_time_s;
                if at != self.round_time {
                    if !self.round.is_empty() && !self.round_written {
                        out.push(self.poses_message(&ts));
                    }
                    self.round.clear();
                    self.round_time = at;
                    self.round_written = false;
                }
                let pose = Pose {
                    position: t.position,
                    altitude_m: t.altitude_m,
                    heading_rad: t.heading_rad,
                };
                if self.poses.insert(t.uav, pose).is_none() {
                    self.round_written = false;
                }
                self.round.insert(t.uav);
                let last = t.step.as_ref().is_some_and(|s| s.last);
                if last || (!self.round_written && self.round.len() >= self.poses.len()) {
                    self.round_written = true;
                    out.push(self.poses_message(&ts));
                }
                let track = self.tracks.entry(t.uav).or_default();
                if track.points.last() != Some(&t.position) {
                    track.points.push(t.position);
                    track.added += 1;
                }
                let full = track.points.len() >= FLOWN_PIECE;
                // The piece is re-sent every few points (and when complete), not on
                // every telemetry message: the path lags by at most FLOWN_EVERY points.
                if track.added >= FLOWN_EVERY || full {
                    track.added = 0;
                    let mut entity = Entity::new(format!("flown/uav-{}/{}", t.uav, track.piece));
                    entity
                        .lines
                        .push(line_strip(&track.points, 0.2, 3.0, uav_color(t.uav, 1.0)));
                    out.push(FoxgloveMessage {
                        topic: TOPIC_FLOWN,
                        schema: SCENE_UPDATE,
                        json: scene_update(&ts, vec![entity]),
                    });
                }
                if full {
                    track.piece += 1;
                    track.points = vec![t.position];
                }
                out
            }
            Body::Plan(p) => {
                let mut entity = Entity::new(format!("route/uav-{}", p.uav));
                entity
                    .lines
                    .push(line_strip(&p.route, 0.1, 2.0, uav_color(p.uav, 0.6)));
                let r = 0.6 * self.cell_size();
                entity.spheres = p
                    .critical_points()
                    .map(|q| {
                        json!({
                            "pose": pose(q[0], q[1], 0.1, 0.0),
                            "size": position(r, r, r),
                            "color": uav_color(p.uav, 1.0),
                        })
                    })
                    .collect();
                if let Some(first) = p.route.first() {
                    entity.texts.push(json!({
                        "pose": pose(first[0], first[1], 1.0, 0.0),
                        "billboard": true,
                        "font_size": 14.0,
                        "scale_invariant": true,
                        "color": uav_color(p.uav, 1.0),
                        "text": format!("uav-{} plan {}", p.uav, p.plan_version),
                    }));
                }
                entity.metadata = vec![
                    ("plan_version".into(), p.plan_version.to_string()),
                    ("field_version".into(), p.field_version.to_string()),
                    ("length_m".into(), format!("{:.1}", p.length_m)),
                    ("energy_j".into(), format!("{:.0}", p.energy_j)),
                ];
                vec![FoxgloveMessage {
                    topic: TOPIC_ROUTES,
                    schema: SCENE_UPDATE,
                    json: scene_update(&ts, vec![entity]),
                }]
            }
            Body::ObstacleReport(r) => {
                let (c, lifetime) = match r.motion {
                    ObstacleMotion::Static => (color([0.85, 0.1, 0.1, 0.8]), 0.0),
                    // Moving equipment: show where it was, briefly.
                    ObstacleMotion::Moving { .. } => (color([1.0, 0.6, 0.0, 0.8]), 5.0),
                };
                let mut entity = Entity::new(format!(
                    "report/{}/{}",
                    envelope.header.sender, envelope.header.seq
                ));
                entity.lifetime_s = lifetime;
                entity.cubes = self.cubes(&r.added, 0.5, &c);
                entity.metadata = vec![
                    ("reporter".into(), format!("uav-{}", r.reporter)),
                    ("sensed_sim_s".into(), format!("{:.3}", r.sensed_sim_s)),
                ];
                if entity.cubes.is_empty() {
                    return Vec::new();
                }
                vec![FoxgloveMessage {
                    topic: TOPIC_OBSTACLES,
                    schema: SCENE_UPDATE,
                    json: scene_update(&ts, vec![entity]),
                }]
            }
            _ => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn telemetry(stamper: &mut crate::msg::Stamper, uav: UavId, t: f64) -> Envelope {
        stamper.stamp_at(
            t,
            1,
            crate::msg::Telemetry {
                uav,
                position: [t, uav as f64],
                altitude_m: 3.0,
                velocity: [1.0, 0.0],
                heading_rad: 0.0,
                battery: 1.0,
                plan_version: 1,
                progress_m: t,
                covered: Region::new(),
                state: crate::msg::FlightState::Flying,
                min_clearance_m: 5.0,
                distance_m: t,
                energy_j: 0.0,
                step: None,
            },
        )
    }

    /// Poses written for each telemetry message received: how many poses each holds.
    fn poses_written(state: &mut FoxgloveState, envelopes: &[Envelope]) -> Vec<usize> {
        envelopes
            .iter()
            .flat_map(|e| state.on_envelope(e))
            .filter(|m| m.topic == TOPIC_UAV_POSES)
            .map(|m| m.json["poses"].as_array().map_or(0, Vec::len))
            .collect()
    }

    #[test]
    fn poses_go_out_once_per_round_and_keep_going_when_a_uav_falls_silent() {
        let fleet = crate::topic::FleetId::new("fox").expect("fleet id");
        let mut stamper = crate::msg::Stamper::new(&fleet, "uav-0").expect("stamper");
        let mut state = FoxgloveState::new();
        // The first tick introduces the UAVs one by one.
        let first: Vec<Envelope> = (0..3).map(|u| telemetry(&mut stamper, u, 0.25)).collect();
        assert_eq!(poses_written(&mut state, &first), vec![1, 2, 3]);
        // Then one message per tick with all three.
        let second: Vec<Envelope> = (0..3).map(|u| telemetry(&mut stamper, u, 0.5)).collect();
        assert_eq!(poses_written(&mut state, &second), vec![3]);
        // uav-2 falls silent: the round never completes, and poses still go out once
        // per tick, when uav-0 reports again.
        let rest: Vec<Envelope> = [0.75, 1.0, 1.25]
            .iter()
            .flat_map(|&t| [telemetry(&mut stamper, 0, t), telemetry(&mut stamper, 1, t)])
            .collect();
        assert_eq!(poses_written(&mut state, &rest), vec![3, 3]);
    }

    #[test]
    fn embedded_schemas_are_the_published_json() {
        for s in [GRID, SCENE_UPDATE, POSES_IN_FRAME] {
            let v: Value = serde_json::from_str(s.text).expect("schema is JSON");
            assert_eq!(v["title"], s.name);
        }
    }
}
