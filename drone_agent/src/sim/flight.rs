//! Kinematic flight along a smoothed trajectory, advanced by an explicit
//! [`step`]`(&params, &reference, &mut state, dt)` in the manner of rapier's pipeline
//! step.
//!
//! The UAV flies at cruise ground speed, accelerating and braking within
//! `max_accel_mps2` where it must stop (at the end, and at a stop-and-turn corner,
//! where it yaws in place at the cruise turn rate); its heading rate is limited to
//! `v / R_min` (the turn limit of CONVENTIONS.md). A path-following law steers it:
//! the reference's own curvature as feed-forward, plus heading and cross-track
//! feedback (Stanley-like), saturated at the turn-rate limit. Each step integrates the
//! exact circular arc of the commanded rate. The battery is drawn by the field_model
//! [`EnergyModel`]: per-metre energy with the wind factor of the direction flown,
//! turn energy charged per cell length flown on the heading change over it (the
//! model's per-vertex turn cost, read per grid step as in CONVENTIONS.md), and the
//! rotors' induced power while hovering.

use crate::error::{AgentError, non_negative, positive};
use crate::trajectory::{Trajectory, wrap_angle};
use field_model::energy::EnergyModel;
use field_model::geometry::{Point, Vector};
use serde::{Deserialize, Serialize};

/// Flight model parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightParams {
    /// Cruise ground speed, m/s; 8.0 by default.
    pub cruise_speed_mps: f64,
    /// Minimum turn radius R_min, metres: the heading rate is at most
    /// `cruise_speed / R_min`. `cell_size / max_turn_rad`; 1.91 by default (1 m cells,
    /// pi/6).
    pub min_turn_radius_m: f64,
    /// Heading feedback gain, 1/s; 4.0 by default.
    pub heading_gain: f64,
    /// Cross-track feedback gain, 1/s (`atan(k e / v)` is added to the heading
    /// command); 2.0 by default.
    pub cross_track_gain: f64,
    /// The energy model the battery is drawn by.
    pub energy: EnergyModel,
    /// Battery capacity, joules; 360 000 (100 Wh) by default.
    pub battery_capacity_j: f64,
    /// Distance over which a heading change is charged as one turn, metres (one cell);
    /// 1.0 by default.
    pub turn_window_m: f64,
    /// Acceleration and braking limit along the path, m/s^2, used to stop at the end
    /// and at stop-and-turn corners; 3.0 by default.
    pub max_accel_mps2: f64,
    /// Longest integration step, seconds: longer `dt` are split; 0.02 by default.
    pub max_step_s: f64,
    /// Climb and descent rate toward [`UavState::target_altitude_m`], m/s; 3.0 by
    /// default.
    #[serde(default = "default_climb_rate")]
    pub climb_rate_mps: f64,
}

fn default_climb_rate() -> f64 {
    3.0
}

impl Default for FlightParams {
    fn default() -> Self {
        Self {
            cruise_speed_mps: 8.0,
            min_turn_radius_m: 1.0 / (std::f64::consts::PI / 6.0),
            heading_gain: 4.0,
            cross_track_gain: 2.0,
            energy: EnergyModel::default(),
            battery_capacity_j: 360_000.0,
            turn_window_m: 1.0,
            max_accel_mps2: 3.0,
            max_step_s: 0.02,
            climb_rate_mps: default_climb_rate(),
        }
    }
}

impl FlightParams {
    /// Speeds, radii and gains must be positive and finite.
    pub fn validate(&self) -> Result<(), AgentError> {
        positive("cruise_speed_mps", self.cruise_speed_mps)?;
        positive("min_turn_radius_m", self.min_turn_radius_m)?;
        non_negative("heading_gain", self.heading_gain)?;
        non_negative("cross_track_gain", self.cross_track_gain)?;
        non_negative("battery_capacity_j", self.battery_capacity_j)?;
        positive("turn_window_m", self.turn_window_m)?;
        positive("max_accel_mps2", self.max_accel_mps2)?;
        positive("max_step_s", self.max_step_s)?;
        positive("climb_rate_mps", self.climb_rate_mps)
    }

    /// The largest heading rate, rad/s, at cruise speed: `v / R_min` (also the yaw rate
    /// of a stop-and-turn).
    pub fn max_turn_rate(&self) -> f64 {
        self.cruise_speed_mps / self.min_turn_radius_m
    }

    /// Hover power, watts: the induced share of the cruise power, which does not
    /// depend on airspeed in the energy model.
    pub fn hover_power_w(&self) -> f64 {
        self.energy.induced_fraction * self.energy.cruise_j_per_m * self.energy.cruise_speed_mps
    }
}

/// The state of one simulated UAV.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UavState {
    /// Position, field frame, metres.
    pub position: Point,
    /// Heading, radians counter-clockwise from +x.
    pub heading_rad: f64,
    /// Ground speed, m/s (0 while hovering).
    pub speed_mps: f64,
    /// Remaining battery, joules.
    pub battery_j: f64,
    /// Distance flown, metres.
    pub distance_m: f64,
    /// Energy used, joules.
    pub energy_j: f64,
    /// Arc length reached along the reference trajectory, metres.
    pub progress_m: f64,
    /// Simulated time, seconds.
    pub time_s: f64,
    /// Altitude above the ground, metres.
    #[serde(default)]
    pub altitude_m: f64,
    /// The altitude it climbs or descends to at `climb_rate_mps`, metres.
    #[serde(default)]
    pub target_altitude_m: f64,
    /// Heading at the start of the current turn window, radians (unwrapped).
    turn_ref_heading: f64,
    /// Heading, unwrapped, radians.
    unwrapped_heading: f64,
    /// Distance flown in the current turn window, metres.
    turn_window_flown_m: f64,
    /// Stop-and-turn corners of the reference already done.
    stops_done: usize,
}

impl UavState {
    /// A UAV hovering at `position` facing `heading_rad` with a full battery.
    pub fn new(position: Point, heading_rad: f64, params: &FlightParams) -> Self {
        Self {
            position,
            heading_rad,
            speed_mps: 0.0,
            battery_j: params.battery_capacity_j,
            distance_m: 0.0,
            energy_j: 0.0,
            progress_m: 0.0,
            time_s: 0.0,
            altitude_m: 0.0,
            target_altitude_m: 0.0,
            turn_ref_heading: heading_rad,
            unwrapped_heading: heading_rad,
            turn_window_flown_m: 0.0,
            stops_done: 0,
        }
    }

    /// Velocity, m/s.
    pub fn velocity(&self) -> Vector {
        Vector::new(self.heading_rad.cos(), self.heading_rad.sin()) * self.speed_mps
    }

    /// Restarts progress on a new reference that starts where the UAV is (after a
    /// replan spliced a detour in).
    pub fn restart_progress(&mut self) {
        self.progress_m = 0.0;
        self.stops_done = 0;
    }

    /// Where the UAV is along its reference: arc length and stop-and-turn corners done,
    /// to come back to with [`UavState::restore_progress`] after flying another one.
    pub fn progress(&self) -> (f64, usize) {
        (self.progress_m, self.stops_done)
    }

    /// Restores a [`UavState::progress`] taken on the reference flown again now.
    pub fn restore_progress(&mut self, progress: (f64, usize)) {
        self.progress_m = progress.0;
        self.stops_done = progress.1;
    }

    /// Sets the heading without flying (a hovering multirotor yawing in place).
    pub fn yaw_to(&mut self, heading_rad: f64) {
        self.unwrapped_heading += wrap_angle(heading_rad - self.heading_rad);
        self.heading_rad = wrap_angle(heading_rad);
        self.turn_ref_heading = self.unwrapped_heading;
        self.turn_window_flown_m = 0.0;
    }
}

/// What a step did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StepOutcome {
    /// Still following the reference.
    Flying,
    /// Reached the end of the reference and stopped there.
    Arrived,
    /// No reference: hovered in place.
    Hovering,
}

/// Advances `state` by `dt` seconds (split into steps of at most `max_step_s`) along
/// `reference`, or hovering in place when `reference` is `None`.
///
/// `dt`: seconds, `>= 0`; the runtime's tick (0.05 by default).
pub fn step(
    params: &FlightParams,
    reference: Option<&Trajectory>,
    state: &mut UavState,
    dt: f64,
) -> StepOutcome {
    let dt = if dt.is_finite() { dt.max(0.0) } else { 0.0 };
    let n = (dt / params.max_step_s).ceil().max(1.0) as usize;
    let h = dt / n as f64;
    let mut outcome = StepOutcome::Hovering;
    for _ in 0..n {
        match reference {
            Some(r) if !r.is_empty() && outcome != StepOutcome::Arrived => {
                outcome = substep(params, r, state, h);
            }
            _ => hover(params, state, h),
        }
        climb(params, state, h);
    }
    outcome
}

/// Moves the altitude toward the target at the climb rate; a climb costs its
/// potential energy ([`EnergyModel::climb_j`]), a descent recovers nothing.
fn climb(params: &FlightParams, state: &mut UavState, h: f64) {
    let gap = state.target_altitude_m - state.altitude_m;
    if gap == 0.0 {
        return;
    }
    let dz = gap.clamp(-params.climb_rate_mps * h, params.climb_rate_mps * h);
    state.altitude_m = if dz == gap {
        state.target_altitude_m
    } else {
        state.altitude_m + dz
    };
    draw(state, params.energy.climb_j(dz));
}

fn hover(params: &FlightParams, state: &mut UavState, h: f64) {
    state.speed_mps = 0.0;
    let e = params.hover_power_w() * h;
    draw(state, e);
    state.time_s += h;
}

fn draw(state: &mut UavState, e: f64) {
    state.energy_j += e;
    state.battery_j = (state.battery_j - e).max(0.0);
}

/// The arc length of the reference point nearest to `p`, searched around `guess`.
fn project(reference: &Trajectory, p: Point, guess: f64, span: f64) -> f64 {
    let len = reference.length();
    let (lo, hi) = ((guess - span).max(0.0), (guess + span).min(len));
    let n = 24;
    let mut best = (f64::INFINITY, guess.clamp(0.0, len));
    for i in 0..=n {
        let s = lo + (hi - lo) * i as f64 / n as f64;
        let d = (reference.point_at(s) - p).norm_squared();
        if d < best.0 {
            best = (d, s);
        }
    }
    let step = (hi - lo) / n as f64;
    let (mut a, mut b) = ((best.1 - step).max(lo), (best.1 + step).min(hi));
    for _ in 0..24 {
        let m1 = a + (b - a) / 3.0;
        let m2 = b - (b - a) / 3.0;
        if (reference.point_at(m1) - p).norm_squared()
            <= (reference.point_at(m2) - p).norm_squared()
        {
            b = m2;
        } else {
            a = m1;
        }
    }
    0.5 * (a + b)
}

fn substep(
    params: &FlightParams,
    reference: &Trajectory,
    state: &mut UavState,
    h: f64,
) -> StepOutcome {
    let cruise = params.cruise_speed_mps;
    let accel = params.max_accel_mps2;
    let len = reference.length();
    let next_stop = reference.stops().get(state.stops_done).copied();
    // Where the UAV must be stopped next: a stop-and-turn corner or the end.
    let stop_s = next_stop.map_or(len, |(s, _)| s);
    let span = (3.0 * cruise * h).max(params.min_turn_radius_m);
    let s = project(reference, state.position, state.progress_m, span)
        .max(state.progress_m - cruise * h)
        .min(stop_s);
    let to_stop = (stop_s - s).max(0.0);
    // Stopped at the stop point (the projection may land a hair before it, at a
    // corner of the reference): turn there, do not creep toward it forever.
    if (to_stop <= 1e-6 || state.progress_m >= stop_s - 1e-9) && state.speed_mps <= 1e-9 {
        let Some((_, heading_after)) = next_stop else {
            state.progress_m = len;
            hover(params, state, h);
            return StepOutcome::Arrived;
        };
        // Stopped at a stop-and-turn corner: yaw in place within the turn rate.
        let err = wrap_angle(heading_after - state.heading_rad);
        let max = params.max_turn_rate() * h;
        let turn = err.clamp(-max, max);
        state.heading_rad = wrap_angle(state.heading_rad + turn);
        state.unwrapped_heading += turn;
        if (err - turn).abs() <= 1e-12 {
            state.stops_done += 1;
            state.turn_ref_heading = state.unwrapped_heading;
            state.turn_window_flown_m = 0.0;
        }
        state.progress_m = stop_s;
        hover(params, state, h);
        return StepOutcome::Flying;
    }
    // Speed: accelerate toward cruise, brake to stop where needed.
    let brake = (2.0 * accel * to_stop).sqrt();
    let v = cruise.min(brake).min(state.speed_mps + accel * h).max(0.0);
    if to_stop <= v * h + 1e-9 {
        // Reach the stop point this step and stop there.
        let target = reference.point_at(stop_s);
        let d = (target - state.position).norm();
        let e = params.energy.segment_j(state.position, target, 0.0);
        draw(state, e);
        if d > 1e-9 {
            let dir = target - state.position;
            let new_heading = dir.y.atan2(dir.x);
            turn_energy(params, state, new_heading, d);
        }
        state.position = target;
        state.distance_m += d;
        state.progress_m = stop_s;
        state.speed_mps = 0.0;
        state.time_s += h;
        return if next_stop.is_none() {
            StepOutcome::Arrived
        } else {
            StepOutcome::Flying
        };
    }
    let r = reference.sample(s);
    let tangent = Vector::new(r.heading.cos(), r.heading.sin());
    let off = state.position - r.point;
    let cross_track = tangent.x * off.y - tangent.y * off.x; // positive: left of the path
    // Feed-forward from the middle of the step: the turn the reference makes over it.
    let mid = reference.sample(s + 0.5 * v * h);
    let ahead = reference.sample(s + v * h);
    let ff = if ahead.s > r.s {
        wrap_angle(ahead.heading - r.heading) / h
    } else {
        v * mid.curvature
    };
    let command = mid.heading - (params.cross_track_gain * cross_track / v.max(0.5)).atan();
    // The turn rate limit scales with speed: a minimum turn radius.
    let max_rate = v / params.min_turn_radius_m;
    let rate = (ff
        + params.heading_gain * wrap_angle(command - (state.heading_rad + 0.5 * ff * h)))
    .clamp(-max_rate, max_rate);
    // Exact arc at constant rate.
    let psi0 = state.heading_rad;
    let psi1 = psi0 + rate * h;
    let delta = if rate.abs() < 1e-9 {
        Vector::new(psi0.cos(), psi0.sin()) * (v * h)
    } else {
        Vector::new(psi1.sin() - psi0.sin(), psi0.cos() - psi1.cos()) * (v / rate)
    };
    let from = state.position;
    state.position = from + delta;
    state.heading_rad = wrap_angle(psi1);
    state.speed_mps = v;
    state.distance_m += v * h;
    state.progress_m = (s + v * h * (psi0 - r.heading).cos().max(0.0)).min(stop_s);
    // Per-metre energy, plus the induced power not yet covered at low speed.
    let e = params.energy.segment_j(from, state.position, 0.0)
        + params.hover_power_w() * h * (1.0 - v / cruise).max(0.0);
    draw(state, e);
    state.unwrapped_heading += rate * h;
    turn_energy(params, state, f64::NAN, v * h);
    state.time_s += h;
    StepOutcome::Flying
}

/// Charges the turn energy of the heading change over each completed turn window.
/// `new_heading` (when finite) replaces the heading first (a straight final hop).
fn turn_energy(params: &FlightParams, state: &mut UavState, new_heading: f64, flown: f64) {
    if new_heading.is_finite() {
        state.unwrapped_heading += wrap_angle(new_heading - state.heading_rad);
        state.heading_rad = wrap_angle(new_heading);
    }
    state.turn_window_flown_m += flown;
    if state.turn_window_flown_m >= params.turn_window_m {
        let turned = (state.unwrapped_heading - state.turn_ref_heading).abs();
        let e = params.energy.turn_cost_j(turned);
        draw(state, e);
        state.turn_ref_heading = state.unwrapped_heading;
        state.turn_window_flown_m = 0.0;
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::idstar::smoothing::{Smoother, SmoothingParams};

    #[test]
    fn follows_a_smoothed_corner_within_the_turn_rate() {
        let params = FlightParams::default();
        let mut sm = Smoother::new(SmoothingParams::for_turn_limit(
            1.0,
            std::f64::consts::PI / 6.0,
        ));
        let r = sm.smooth(
            &[
                Point::new(0.0, 0.0),
                Point::new(30.0, 0.0),
                Point::new(30.0, 30.0),
            ],
            &[],
            &mut |_, _| true,
        );
        let traj = r.trajectory;
        let mut st = UavState::new(Point::new(0.0, 0.0), 0.0, &params);
        let mut worst: f64 = 0.0;
        let mut last_heading = st.heading_rad;
        for _ in 0..400 {
            let out = step(&params, Some(&traj), &mut st, 0.05);
            let rate = wrap_angle(st.heading_rad - last_heading).abs() / 0.05;
            assert!(
                rate <= params.max_turn_rate() * (1.0 + 1e-9) + 1e-9,
                "{rate}"
            );
            last_heading = st.heading_rad;
            let s = project(&traj, st.position, st.progress_m, 5.0);
            let e = (traj.sample(s).point - st.position).norm();
            worst = worst.max(e);
            if out == StepOutcome::Arrived {
                break;
            }
        }
        assert!((st.position - Point::new(30.0, 30.0)).norm() < 1e-9);
        assert!(worst < 0.01, "tracking error {worst}");
        assert!(st.energy_j > 60.0 * 25.0 * 0.9);
        assert!((st.battery_j + st.energy_j - params.battery_capacity_j).abs() < 1e-6);
    }
}
