use super::*;
use estop_core::Vehicle;
use estop_core::scenario::{LANE_CHANGE_WAYPOINTS, lane_change};
use estop_core::sim::{PlantParameters, SensorNoise};

/// The paper's heading and yaw-rate noise and the INS's 1 cm position noise.
pub(crate) const INS_NOISE: SensorNoise = SensorNoise {
    position: 0.01,
    ..SensorNoise::PAPER
};

pub(crate) fn gateway_loop(speed: f64, run: GatewayLoopSettings) -> GatewayLoop {
    GatewayLoop::new(
        Settings::default(),
        run,
        &lane_change(LANE_CHANGE_WAYPOINTS).unwrap(),
        speed,
        LoopSettings::default(),
    )
    .unwrap()
}

pub(crate) fn draw(speed: f64) -> TrialDraw {
    TrialDraw {
        plant: PlantParameters::dbw(Vehicle::mkz()),
        noise: INS_NOISE,
        speed,
        trigger: 0.0,
    }
}

fn run(g: &GatewayLoop, d: &TrialDraw, journal: Option<&mut Journal>) -> GatewayRun {
    let mut sensors = Sensors::seeded(d.noise, 1, 0).unwrap();
    g.run(d, &mut sensors, None, journal).unwrap()
}

#[test]
fn silence_on_the_lane_change_stops_along_the_path() {
    let g = gateway_loop(13.4, GatewayLoopSettings::default());
    let r = run(&g, &draw(13.4), None);
    let s = &r.summary;
    assert_eq!(r.cause, Cause::CommandTimeout);
    assert_eq!(r.source, PlanSource::SafePath);
    assert_eq!(r.state, State::Stopped);
    assert!(r.plans_ready >= 3, "{r:?}");
    // The autonomy's last command came up to one period (20 ms) before it died; the
    // watchdog's 50 ms count from there, then the first command at that instant.
    assert!(
        (0.03..0.051).contains(&s.reaction_time),
        "{}",
        s.reaction_time
    );
    assert!(!s.timed_out && s.stop_error < 0.5, "{s:?}");
    assert!(s.max_lateral_error < 0.3, "{s:?}");
    assert_eq!(r.dbw_faults.total(), 0, "{:?}", r.dbw_faults);
    assert_eq!(r.deadline_misses, 0);
}

#[test]
fn each_fault_triggers_what_it_should() {
    let cases = [
        (
            Fault::TriggerFrame,
            Cause::TriggerFrame,
            PlanSource::SafePath,
        ),
        (Fault::LocalTrigger, Cause::Gpio, PlanSource::SafePath),
        (
            Fault::NoPath,
            Cause::CommandTimeout,
            PlanSource::FallbackNoPath,
        ),
        (
            Fault::StalePath { age: 1.5 },
            Cause::CommandTimeout,
            PlanSource::FallbackStalePath,
        ),
        (
            Fault::Nonsense { duration: 0.1 },
            Cause::CommandTimeout,
            PlanSource::SafePath,
        ),
    ];
    for (fault, cause, source) in cases {
        let g = gateway_loop(
            10.0,
            GatewayLoopSettings {
                fault,
                ..GatewayLoopSettings::default()
            },
        );
        let r = run(&g, &draw(10.0), None);
        assert_eq!((r.cause, r.source), (cause, source), "{fault:?}: {r:?}");
        assert_eq!(r.state, State::Stopped, "{fault:?}");
        assert_eq!(r.dbw_faults.total(), 0, "{fault:?}: {:?}", r.dbw_faults);
        let s = &r.summary;
        match fault {
            // One frame's latency and the next tick.
            Fault::TriggerFrame => assert!(s.reaction_time < 0.003, "{}", s.reaction_time),
            Fault::LocalTrigger => assert!(s.reaction_time < 0.001, "{}", s.reaction_time),
            _ => assert!(s.reaction_time < 0.06, "{fault:?}: {}", s.reaction_time),
        }
        let kind = if source.is_fallback() {
            StopKind::Fallback
        } else {
            StopKind::Planned
        };
        assert_eq!(s.stop_kind, kind, "{fault:?}");
    }
}

#[test]
fn a_run_depends_only_on_its_draw_and_its_sensor_stream() {
    let g = gateway_loop(15.0, GatewayLoopSettings::default());
    let d = draw(15.0);
    let (a, b) = (run(&g, &d, None), run(&g, &d, None));
    assert_eq!(a, b);
    let mut other = Sensors::seeded(d.noise, 2, 0).unwrap();
    let c = g.run(&d, &mut other, None, None).unwrap();
    assert_ne!(a.summary, c.summary);
}

/// The journal is the supervisor's whole life: a fresh supervisor fed its inputs at their
/// times sends exactly the frames the run's did, at the same microseconds.
#[test]
fn the_journal_replays_bit_for_bit() {
    let g = gateway_loop(13.4, GatewayLoopSettings::default());
    let mut journal = Journal::default();
    let d = draw(13.4);
    run(&g, &d, Some(&mut journal));
    let mut sup = g.supervisor().unwrap();
    let mut plans: std::collections::HashMap<u64, PlanRequest> = Default::default();
    let mut sent = Vec::new();
    let mut drain =
        |sup: &mut Supervisor, t: u64, plans: &mut std::collections::HashMap<u64, PlanRequest>| {
            while let Some(o) = sup.poll_output() {
                match o {
                    Output::Forward { to, frame } | Output::Transmit { bus: to, frame } => {
                        sent.push(JournalEntry::Sent { t, bus: to, frame });
                    }
                    Output::Plan(request) => {
                        plans.insert(request.id, *request);
                    }
                    Output::Event(_) => {}
                }
            }
        };
    for e in &journal.entries {
        match *e {
            JournalEntry::Received { t, bus, frame } => {
                sup.handle_frame(duration(t), bus, frame);
                drain(&mut sup, t, &mut plans);
            }
            JournalEntry::Tick { t } => {
                sup.handle_tick(duration(t));
                drain(&mut sup, t, &mut plans);
            }
            JournalEntry::Plan { t, id } => {
                let outcome = plans.remove(&id).unwrap().execute();
                sup.handle_plan(duration(t), outcome);
                drain(&mut sup, t, &mut plans);
            }
            JournalEntry::Local { t } => {
                sup.handle_local_trigger(duration(t), LocalTrigger::Gpio);
                drain(&mut sup, t, &mut plans);
            }
            JournalEntry::Sent { .. } => {}
        }
    }
    let logged: Vec<JournalEntry> = journal
        .entries
        .iter()
        .filter(|e| matches!(e, JournalEntry::Sent { .. }))
        .cloned()
        .collect();
    assert!(logged.len() > 1000);
    assert_eq!(sent, logged);
}

#[test]
fn the_supervisor_learns_the_road_from_the_dbw_reports() {
    // A road of μ 0.3 at 15 m/s: the Accel and BrakeInfo reports the loop now sends let the
    // supervisor bound μ within the first second, and the bound holds; on a dry road it never
    // bounds it (the tyres stay far from their limit).
    let g = gateway_loop(15.0, GatewayLoopSettings::default());
    let icy = TrialDraw {
        plant: PlantParameters {
            mu: 0.3,
            ..PlantParameters::dbw(Vehicle::mkz())
        },
        ..draw(15.0)
    };
    let mut trace = Trace::default();
    let mut sensors = Sensors::seeded(icy.noise, 1, 0).unwrap();
    g.run(&icy, &mut sensors, Some(&mut trace), None).unwrap();
    let first = trace
        .samples
        .iter()
        .find(|s| s.friction.upper.is_some())
        .expect("an upper bound");
    assert!(
        (0.0..1.0).contains(&first.time),
        "first bounded at {}",
        first.time
    );
    for s in &trace.samples {
        assert!(s.friction.lower <= 0.3 * 1.02, "{:?}", s.friction);
        assert!(
            s.friction.upper.is_none_or(|u| u >= 0.3 - 0.01),
            "{:?}",
            s.friction
        );
    }
    let mut dry = Trace::default();
    let mut sensors = Sensors::seeded(INS_NOISE, 1, 0).unwrap();
    g.run(&draw(15.0), &mut sensors, Some(&mut dry), None)
        .unwrap();
    assert!(dry.samples.iter().all(|s| s.friction.upper.is_none()));
    assert!(dry.samples.iter().any(|s| s.friction.lower > 0.2));
}
