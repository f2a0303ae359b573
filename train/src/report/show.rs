//! One event as a traffic engineer reads it (`train show`): from a trace of the car's
//! runtime (`train eval --runtime controller --trace DIR`), a time-space diagram of the
//! joiner, its target, the leader of the platoon behind (`lf`) and the vehicles the
//! joiner lands between (`pp`, `fp`), with their speeds and the joiner's acceleration
//! over time, as SVG and PNG, and the series as CSV.
//!
//! What the trace holds is what the car received, so the picture is the car's view:
//! its own state every tick, what its sensors saw in the roles `pm`, `fm`, `pp`, `fp`
//! (within 200 m), and the V2V beacons of platoon members (within 200 m). The target is
//! the member that said it was last of the requested platoon when the join began (then
//! followed by its id, as the controller latches it); `lf` is, at each tick, the nearest
//! platoon leader behind the target. A beacon older than half a second is not drawn (the
//! vehicle left radio range). The landing is the first tick the joiner reports the
//! platoon lane.

use std::collections::HashMap;
use std::fmt::Write as _;

use controller::messages::SensorRole;
use controller::trace::{Record, TraceReader};
use controller::{JoinState, Message, PlatoonInfo, VehicleState};

/// A beacon older than this is not drawn, ms.
const BEACON_FRESH_MS: u64 = 500;

/// One tick of the event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time since the event's first tick, s.
    pub t_s: f64,
    /// The joiner's own state.
    pub joiner: VehicleState,
    /// The acceleration the controller commanded this tick, m/s².
    pub commanded: f32,
    /// The controller's state after the tick.
    pub state: JoinState,
    /// The target (tail of the requested platoon), when its beacon is fresh.
    pub target: Option<VehicleState>,
    /// The nearest platoon leader behind the target, when one is in range.
    pub following_leader: Option<VehicleState>,
    /// What the sensor saw directly ahead on the platoon lane.
    pub pp: Option<VehicleState>,
    /// What the sensor saw directly behind on the platoon lane.
    pub fp: Option<VehicleState>,
}

impl Sample {
    /// Whether a vehicle the sensors saw is the target or `lf` (the same place).
    fn is_platoon_role(&self, v: &VehicleState) -> bool {
        [self.target, self.following_leader]
            .iter()
            .flatten()
            .any(|p| (p.position - v.position).abs() < 0.01)
    }
}

/// One event of a trace.
#[derive(Debug, Clone, PartialEq)]
pub struct EventSeries {
    /// The policy the trace names.
    pub policy: String,
    /// The event's index in the trace (0 first).
    pub index: usize,
    /// Its ticks.
    pub samples: Vec<Sample>,
}

impl EventSeries {
    /// The first tick on the platoon lane, s; `None` when the joiner never got there.
    pub fn landing_s(&self, platoon_lane: u8) -> Option<f64> {
        self.samples
            .iter()
            .find(|s| s.joiner.lane == platoon_lane)
            .map(|s| s.t_s)
    }
}

/// Why a trace cannot be shown.
#[derive(Debug, thiserror::Error)]
pub enum ShowError {
    /// The trace does not read.
    #[error("the trace does not read: {0}")]
    Trace(controller::trace::TraceError),
    /// It holds fewer events.
    #[error("the trace holds {held} events; event {wanted} is not among them (0 is the first)")]
    NoSuchEvent {
        /// Events in the trace.
        held: usize,
        /// The one asked for.
        wanted: usize,
    },
    /// The event has no tick with the car's own state.
    #[error("event {0} has no tick with the joiner's state")]
    Empty(usize),
}

/// Where a sensor role is kept: its place in [`SensorRole::ALL`].
fn slot_of(role: SensorRole) -> Option<usize> {
    SensorRole::ALL.iter().position(|r| *r == role)
}

/// What the car held at a tick.
#[derive(Default)]
struct Held {
    ego: Option<VehicleState>,
    sensors: [Option<VehicleState>; 4],
    beacons: HashMap<u32, (u64, VehicleState, PlatoonInfo)>,
    requested: Option<u32>,
    target_id: Option<u32>,
}

impl Held {
    fn take(&mut self, m: &Message) {
        match *m {
            Message::EgoState { state, .. } => self.ego = Some(state),
            Message::Sensor { role, state, .. } => {
                if let Some(slot) = slot_of(role).and_then(|i| self.sensors.get_mut(i)) {
                    *slot = state;
                }
            }
            Message::V2v {
                time_ms,
                vehicle_id,
                state,
                platoon,
            } => {
                self.beacons.insert(vehicle_id, (time_ms, state, platoon));
            }
            Message::JoinRequest { platoon_id, .. } => self.requested = Some(platoon_id),
            Message::CancelJoin { .. } => {}
        }
    }

    fn sensor(&self, role: SensorRole) -> Option<VehicleState> {
        self.sensors.get(slot_of(role)?).copied().flatten()
    }

    /// The target and `lf` at `now_ms`.
    fn platoon_roles(&mut self, now_ms: u64) -> (Option<VehicleState>, Option<VehicleState>) {
        let fresh = |&(t, _, _): &(u64, VehicleState, PlatoonInfo)| {
            now_ms.saturating_sub(t) <= BEACON_FRESH_MS
        };
        if self.target_id.is_none() {
            self.target_id = self.requested.and_then(|p| {
                self.beacons
                    .iter()
                    .find(|(_, b)| fresh(b) && b.2.platoon_id == p && b.2.index + 1 == b.2.size)
                    .map(|(&id, _)| id)
            });
        }
        let target = self
            .target_id
            .and_then(|id| self.beacons.get(&id))
            .filter(|b| fresh(b))
            .map(|b| (b.1, b.2.platoon_id));
        let following_leader = target.and_then(|(t, platoon)| {
            self.beacons
                .values()
                .filter(|b| fresh(b) && b.2.index == 0 && b.2.platoon_id != platoon)
                .filter(|b| b.1.position < t.position)
                .max_by(|a, b| a.1.position.total_cmp(&b.1.position))
                .map(|b| b.1)
        });
        (target.map(|(t, _)| t), following_leader)
    }
}

/// Reads event `index` (0 first) of a trace.
pub fn read_event(bytes: &[u8], index: usize) -> Result<EventSeries, ShowError> {
    let reader = TraceReader::new(bytes).map_err(ShowError::Trace)?;
    let mut policy = String::new();
    let mut starts = 0;
    let mut held = Held::default();
    let mut samples = Vec::new();
    let mut first_ms = None;
    for record in reader {
        match record.map_err(ShowError::Trace)? {
            Record::Policy(name) => policy = name.to_string(),
            Record::Start(_) => {
                starts += 1;
                if starts > index + 1 {
                    break;
                }
            }
            _ if starts != index + 1 => {}
            Record::Message(m) => held.take(&m),
            Record::Tick { now_ms, command } => {
                let Some(joiner) = held.ego else {
                    continue;
                };
                let t0 = *first_ms.get_or_insert(now_ms);
                let (target, following_leader) = held.platoon_roles(now_ms);
                samples.push(Sample {
                    t_s: now_ms.saturating_sub(t0) as f64 / 1000.0,
                    joiner,
                    commanded: command.acceleration,
                    state: command.state,
                    target,
                    following_leader,
                    pp: held.sensor(SensorRole::PredecessorPlatoon),
                    fp: held.sensor(SensorRole::FollowerPlatoon),
                });
            }
        }
    }
    if starts <= index {
        return Err(ShowError::NoSuchEvent {
            held: starts,
            wanted: index,
        });
    }
    if samples.is_empty() {
        return Err(ShowError::Empty(index));
    }
    Ok(EventSeries {
        policy,
        index,
        samples,
    })
}

/// The series as CSV: one row per tick, empty cells where a vehicle was not seen.
pub fn series_csv(series: &EventSeries) -> String {
    let mut out = String::from(
        "t_s,state,joiner_lane,joiner_x_m,joiner_v_mps,joiner_a_mps2,commanded_a_mps2,\
         target_x_m,target_v_mps,lf_x_m,lf_v_mps,pp_x_m,pp_v_mps,fp_x_m,fp_v_mps\n",
    );
    let cell = |v: Option<VehicleState>| {
        v.map_or_else(
            || ",".to_string(),
            |v| format!("{:.2},{:.3}", v.position, v.speed),
        )
    };
    for s in &series.samples {
        let _ = writeln!(
            out,
            "{:.1},{},{},{:.2},{:.3},{:.3},{:.3},{},{},{},{}",
            s.t_s,
            s.state.name(),
            s.joiner.lane,
            s.joiner.position,
            s.joiner.speed,
            s.joiner.acceleration,
            s.commanded,
            cell(s.target),
            cell(s.following_leader),
            cell(s.pp),
            cell(s.fp),
        );
    }
    out
}

/// The figure: positions over time (the time-space diagram), speeds, and the joiner's
/// measured and commanded acceleration, one above the other, the landing marked.
pub fn event_svg(series: &EventSeries, platoon_lane: u8) -> Result<String, String> {
    use plotters::prelude::*;

    type Pick = fn(&Sample) -> Option<VehicleState>;
    // A sensor role that is the target or lf is drawn as that vehicle only.
    const ROLES: [(&str, RGBColor, Pick); 5] = [
        ("joiner", RGBColor(213, 44, 44), |s| Some(s.joiner)),
        ("target", RGBColor(46, 139, 87), |s| s.target),
        ("lf (next platoon's leader)", RGBColor(120, 120, 200), |s| {
            s.following_leader
        }),
        ("pp (ahead, platoon lane)", RGBColor(230, 159, 0), |s| {
            s.pp.filter(|v| !s.is_platoon_role(v))
        }),
        ("fp (behind, platoon lane)", RGBColor(90, 90, 90), |s| {
            s.fp.filter(|v| !s.is_platoon_role(v))
        }),
    ];
    let samples = &series.samples;
    let t_max = samples.last().map_or(1.0, |s| s.t_s).max(0.1);
    let landing = series.landing_s(platoon_lane);
    let range = |values: &mut dyn Iterator<Item = f32>| {
        let (lo, hi) = values.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        if lo.is_finite() && hi > lo {
            let pad = 0.05 * (hi - lo);
            (f64::from(lo - pad), f64::from(hi + pad))
        } else if lo.is_finite() {
            (f64::from(lo) - 1.0, f64::from(lo) + 1.0)
        } else {
            (-1.0, 1.0)
        }
    };
    let seen =
        |s: &Sample| -> Vec<VehicleState> { ROLES.iter().filter_map(|r| (r.2)(s)).collect() };
    let x_range = range(&mut samples.iter().flat_map(seen).map(|v| v.position));
    let v_range = range(&mut samples.iter().flat_map(seen).map(|v| v.speed));
    let a_range = range(
        &mut samples
            .iter()
            .flat_map(|s| [s.joiner.acceleration, s.commanded]),
    );
    let title = format!(
        "{}, event {}: the joiner and its neighbours (the car's view)",
        series.policy, series.index
    );

    let mut svg = String::new();
    {
        const WIDTH: u32 = 900;
        const LEGEND_WIDTH: u32 = 210;
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 900)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let root = root
            .titled(&title, ("sans-serif", 18))
            .map_err(|e| e.to_string())?;
        let (plots, legend) = root.split_horizontally(WIDTH - LEGEND_WIDTH);
        let panels = plots.split_evenly((3, 1));
        let specs: [(&str, (f64, f64)); 3] = [
            ("position (m)", x_range),
            ("speed (m/s)", v_range),
            ("joiner acceleration (m/s²)", a_range),
        ];
        for (k, (panel, (label, (lo, hi)))) in panels.iter().zip(specs).enumerate() {
            let mut chart = ChartBuilder::on(panel)
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..t_max, lo..hi)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .light_line_style(WHITE)
                .x_desc("time since the joiner was chosen (s)")
                .y_desc(label)
                .draw()
                .map_err(|e| e.to_string())?;
            if let Some(t) = landing {
                chart
                    .draw_series(LineSeries::new(
                        [(t, lo), (t, hi)],
                        BLACK.mix(0.4).stroke_width(1),
                    ))
                    .map_err(|e| e.to_string())?;
            }
            if k == 2 {
                let measured = samples
                    .iter()
                    .map(|s| (s.t_s, f64::from(s.joiner.acceleration)));
                chart
                    .draw_series(LineSeries::new(measured, ROLES[0].1.stroke_width(2)))
                    .map_err(|e| e.to_string())?;
                let commanded = samples.iter().map(|s| (s.t_s, f64::from(s.commanded)));
                chart
                    .draw_series(LineSeries::new(
                        commanded,
                        ROLES[0].1.mix(0.4).stroke_width(1),
                    ))
                    .map_err(|e| e.to_string())?;
                continue;
            }
            for (_, colour, pick) in ROLES {
                // Gaps where the vehicle was not seen: one line per run of ticks.
                let mut run: Vec<(f64, f64)> = Vec::new();
                let value = |v: VehicleState| f64::from(if k == 0 { v.position } else { v.speed });
                for s in samples {
                    match pick(s) {
                        Some(v) => run.push((s.t_s, value(v))),
                        None if !run.is_empty() => {
                            chart
                                .draw_series(LineSeries::new(
                                    std::mem::take(&mut run),
                                    colour.stroke_width(2),
                                ))
                                .map_err(|e| e.to_string())?;
                        }
                        None => {}
                    }
                }
                chart
                    .draw_series(LineSeries::new(run, colour.stroke_width(2)))
                    .map_err(|e| e.to_string())?;
            }
        }
        for (row, (name, colour, _)) in ROLES.iter().enumerate() {
            crate::report::figure::legend_entry(
                &legend,
                row,
                crate::report::figure::LegendMark::Line,
                *colour,
                name,
            )?;
        }
        let notes = [
            "acceleration: measured (thick),",
            "commanded (thin)",
            "vertical line: the landing",
        ];
        for (i, note) in notes.iter().enumerate() {
            let y = 50 + 22 * (ROLES.len() as i32 + 1 + i as i32);
            legend
                .draw(&Text::new(*note, (8, y), ("sans-serif", 12).into_font()))
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::trace::{encode_record, file_header, MAX_FRAME_LEN};
    use controller::{Command, ControllerConfig, Reason};

    fn car(x: f32, v: f32, lane: u8) -> VehicleState {
        VehicleState::car(x, v, lane)
    }

    /// A hand-made trace: two events; in the second the joiner lands at 0.2 s behind the
    /// target of platoon 7, with the leader of platoon 8 behind it.
    fn trace() -> Vec<u8> {
        let mut bytes = file_header().to_vec();
        let mut push = |r: Record| {
            let mut frame = [0u8; MAX_FRAME_LEN];
            let n = encode_record(&r, &mut frame).unwrap_or(0);
            bytes.extend_from_slice(&frame[..n]);
        };
        let name = heapless::String::try_from("scripted").unwrap_or_default();
        push(Record::Policy(name));
        let tick = |now_ms, state| Record::Tick {
            now_ms,
            command: Command {
                state,
                acceleration: 0.5,
                lane_change: None,
                reason: Reason::GapClosing,
            },
        };
        push(Record::Start(ControllerConfig::DEFAULT));
        push(Record::Message(Message::EgoState {
            time_ms: 0,
            state: car(100.0, 25.0, 0),
        }));
        push(tick(0, JoinState::Joining));
        push(Record::Start(ControllerConfig::DEFAULT));
        let beacon = |time_ms, id, x, platoon_id, index, size| {
            Record::Message(Message::V2v {
                time_ms,
                vehicle_id: id,
                state: car(x, 30.0, 1),
                platoon: PlatoonInfo {
                    platoon_id,
                    index,
                    size,
                },
            })
        };
        for (k, (lane, now)) in [(0u8, 1000u64), (0, 1100), (1, 1200), (1, 1300), (1, 1800)]
            .into_iter()
            .enumerate()
        {
            push(Record::Message(Message::EgoState {
                time_ms: now,
                state: car(500.0 + k as f32, 20.0, lane),
            }));
            if k == 0 {
                push(Record::Message(Message::JoinRequest {
                    time_ms: now,
                    platoon_id: 7,
                }));
            }
            if k < 3 {
                push(beacon(now, 70, 530.0, 7, 0, 2));
                push(beacon(now, 71, 520.0, 7, 1, 2));
                push(beacon(now, 80, 400.0, 8, 0, 3));
                push(beacon(now, 81, 390.0, 8, 1, 3));
            }
            push(Record::Message(Message::Sensor {
                time_ms: now,
                role: SensorRole::FollowerPlatoon,
                state: Some(car(480.0, 31.0, 1)),
            }));
            push(tick(now, JoinState::GapClosing));
        }
        bytes
    }

    #[test]
    fn an_event_is_read_with_its_target_lf_and_landing() {
        let bytes = trace();
        let first = read_event(&bytes, 0).unwrap();
        assert_eq!(
            (first.policy.as_str(), first.samples.len()),
            ("scripted", 1)
        );
        let e = read_event(&bytes, 1).unwrap();
        assert_eq!(e.samples.len(), 5);
        assert_eq!(e.samples[1].t_s, 0.1);
        assert_eq!(e.landing_s(1), Some(0.2));
        let s = e.samples[0];
        assert_eq!(
            s.target.map(|t| t.position),
            Some(520.0),
            "the tail of platoon 7"
        );
        assert_eq!(s.following_leader.map(|v| v.position), Some(400.0));
        assert_eq!(s.fp.map(|v| v.speed), Some(31.0));
        assert!(s.pp.is_none());
        // The last beacons came at 1.2 s: 100 ms old they are drawn, 600 ms old not.
        assert!(e.samples[3].target.is_some());
        assert!(e.samples[4].target.is_none() && e.samples[4].following_leader.is_none());
        assert!(matches!(
            read_event(&bytes, 2),
            Err(ShowError::NoSuchEvent { held: 2, wanted: 2 })
        ));
        assert!(matches!(read_event(b"nope", 0), Err(ShowError::Trace(_))));
    }

    #[test]
    fn the_series_and_the_figure_hold_every_tick() {
        let e = read_event(&trace(), 1).unwrap();
        let csv = series_csv(&e);
        assert_eq!(csv.lines().count(), 6);
        assert!(
            csv.lines()
                .nth(1)
                .unwrap()
                .starts_with("0.0,GapClosing,0,500.00,20.000,"),
            "{csv}"
        );
        assert!(
            csv.lines()
                .nth(5)
                .unwrap()
                .starts_with("0.8,GapClosing,1,504.00,20.000,0.000,0.500,,,,,,,480.00,"),
            "{csv}"
        );
        assert!(
            csv.lines()
                .nth(1)
                .unwrap()
                .contains(",520.00,30.000,400.00,30.000,,,480.00,31.000"),
            "{csv}"
        );
        let svg = event_svg(&e, 1).unwrap();
        assert!(svg.contains("event 1") && svg.contains("fp (behind, platoon lane)"));
        assert!(svg.matches("<polyline").count() >= 8, "lines drawn");
    }
}
