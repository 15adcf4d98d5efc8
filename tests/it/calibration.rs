//! The calibration targets of docs/vehicle.md §2, held by the nominal parameter set.

use lolo_id::vehicle::dynamics::ix;
use lolo_id::vehicle::{Command, Params, State, Vehicle};

const DEG: f64 = std::f64::consts::PI / 180.0;

fn nominal() -> Vehicle {
    Vehicle::new(Params::nominal())
}

/// Runs `seconds` with a constant command; calls `each` after every step with the time.
fn run(v: &Vehicle, x: &mut State, cmd: Command, seconds: f64, mut each: impl FnMut(f64, &State)) {
    let steps = (seconds / v.h).round() as usize;
    for k in 0..steps {
        v.step(x, &cmd);
        each((k + 1) as f64 * v.h, x);
    }
}

fn straight(rpm: f64) -> Command {
    Command {
        n1_rpm: rpm,
        n2_rpm: rpm,
        ..Command::default()
    }
}

/// A state cruising straight and level at the steady speed of `rpm`.
fn cruising(v: &Vehicle, rpm: f64) -> State {
    let mut x = State::zeros();
    x[ix::N1] = rpm;
    x[ix::N2] = rpm;
    run(v, &mut x, straight(rpm), 200.0, |_, _| {});
    x
}

/// RPM that gives 1.5 m/s (bisection on the steady speed).
fn rpm_for(v: &Vehicle, speed: f64) -> f64 {
    let (mut lo, mut hi) = (100.0, 1000.0);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if cruising(v, mid)[ix::U] < speed {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn target1_steady_speed_at_1000_and_500_rpm() {
    let v = nominal();
    let u1000 = cruising(&v, 1000.0)[ix::U];
    let u500 = cruising(&v, 500.0)[ix::U];
    println!("target 1: 1000 RPM -> {u1000:.3} m/s, 500 RPM -> {u500:.3} m/s");
    assert!((u1000 - 2.0).abs() <= 0.15, "1000 RPM gives {u1000} m/s");
    // "About 1 m/s": within 15 %.
    assert!((u500 - 1.0).abs() <= 0.15, "500 RPM gives {u500} m/s");
}

#[test]
fn target2_speed_step_time_constant() {
    let v = nominal();
    let mut x = cruising(&v, 500.0);
    let u0 = x[ix::U];
    let u_end = cruising(&v, 1000.0)[ix::U];
    let target = u0 + 0.632 * (u_end - u0);
    let mut t63 = None;
    run(&v, &mut x, straight(1000.0), 60.0, |t, x| {
        if t63.is_none() && x[ix::U] >= target {
            t63 = Some(t);
        }
    });
    let t63 = t63.expect("never reached 63 %");
    println!("target 2: 63 % of the 500 -> 1000 RPM speed change after {t63:.2} s");
    assert!((1.5..=10.0).contains(&t63), "t63 = {t63} s");
}

#[test]
fn target3_pitch_disturbance_decays() {
    let v = nominal();
    let rpm = rpm_for(&v, 1.5);
    let mut x = cruising(&v, rpm);
    let trim = x[ix::THETA];
    x[ix::THETA] += 10.0 * DEG;
    let mut max_after_60 = 0.0f64;
    run(&v, &mut x, straight(rpm), 120.0, |t, x| {
        if t >= 60.0 {
            max_after_60 = max_after_60.max((x[ix::THETA] - trim).abs());
        }
    });
    println!(
        "target 3: |θ − θ_trim| after 60 s at most {:.3}°",
        max_after_60 / DEG
    );
    // Settled: within 0.5° (5 % of the disturbance) from 60 s on.
    assert!(max_after_60 < 0.5 * DEG, "{}°", max_after_60 / DEG);
}

#[test]
fn target4_elevator_step_pitch() {
    let v = nominal();
    let rpm = rpm_for(&v, 1.5);
    let mut x = cruising(&v, rpm);
    let cmd = Command {
        elevator_rad: 10.0 * DEG,
        ..straight(rpm)
    };
    let mut at20 = 0.0;
    let mut spread_after_20 = (f64::MAX, f64::MIN);
    run(&v, &mut x, cmd, 40.0, |t, x| {
        if (t - 20.0).abs() < 1e-9 {
            at20 = x[ix::THETA];
        }
        if t >= 20.0 {
            spread_after_20.0 = spread_after_20.0.min(x[ix::THETA]);
            spread_after_20.1 = spread_after_20.1.max(x[ix::THETA]);
        }
    });
    let theta = x[ix::THETA] / DEG;
    let spread = (spread_after_20.1 - spread_after_20.0) / DEG;
    println!("target 4: +10° elevator -> θ = {theta:.2}° (moves {spread:.2}° after 20 s)");
    assert!((5.0..=30.0).contains(&theta.abs()), "θ = {theta}°");
    assert!(theta < 0.0, "+δe pitches the nose down");
    // Settled within 20 s: it moves by less than 5 % of the final value afterwards.
    assert!(
        spread < 0.05 * theta.abs(),
        "still moving by {spread}° after 20 s"
    );
    let _ = at20;
}

#[test]
fn target5_rudder_step_yaw_rate_roll_and_directional_stability() {
    let v = nominal();
    let rpm = rpm_for(&v, 1.5);
    let mut x = cruising(&v, rpm);
    let cmd = Command {
        rudder_rad: 20.0 * DEG,
        ..straight(rpm)
    };
    let mut max_roll = 0.0f64;
    run(&v, &mut x, cmd, 60.0, |_, x| {
        max_roll = max_roll.max(x[ix::PHI].abs())
    });
    let r = x[ix::R] / DEG;
    println!(
        "target 5: +20° rudder -> r = {r:.2} °/s, |φ| up to {:.2}°",
        max_roll / DEG
    );
    assert!((3.0..=10.0).contains(&r), "r = {r} °/s");
    assert!(max_roll < 12.0 * DEG, "roll {}°", max_roll / DEG);
    run(&v, &mut x, straight(rpm), 60.0, |_, _| {});
    let r_after = x[ix::R] / DEG;
    println!("target 5: 60 s after the rudder returns to 0°: r = {r_after:.4} °/s");
    assert!(
        r_after.abs() < 0.05,
        "yaw rate does not decay: {r_after} °/s"
    );
}

#[test]
fn target6_differential_drive_at_standstill() {
    let v = nominal();
    let mut x = State::zeros();
    let cmd = Command {
        n1_rpm: 500.0,
        n2_rpm: -500.0,
        ..Command::default()
    };
    run(&v, &mut x, cmd, 60.0, |_, _| {});
    let r = x[ix::R] / DEG;
    println!("target 6: n1 = +500, n2 = −500 RPM at standstill -> r = {r:.2} °/s");
    assert!((0.5..=5.0).contains(&r), "r = {r} °/s");
}

// Scenarios that differ from LoLo in structure (docs/vehicle.md#scenarios): each is recorded with
// the default plan as `lolo-id record --scenario NAME` flies it, and its log is checked for the
// topics, the declared limits, the absence of guard trips, and maneuvers that excite the
// vehicle; the structural change itself is measured on the truth simulator.

mod scenarios {
    use super::*;
    use std::collections::BTreeMap;
    use std::sync::atomic::AtomicBool;

    use lolo_id::ident::truth::{servo_t63_s, Truth};
    use lolo_id::log::lolo::{topics, TOPICS};
    use lolo_id::log::reader::McapLog;
    use lolo_id::record::{record, RecordOptions};
    use lolo_id::scenario::Scenario;
    use lolo_id::sim::steps::{Plant, TruthPlant};

    fn vehicle(name: &str) -> Vehicle {
        Vehicle::new(Scenario::resolve(name).unwrap().1)
    }

    /// What a recording of `scenario` with the default plan and noise says about itself.
    struct Recorded {
        log: McapLog,
        meta: BTreeMap<String, BTreeMap<String, String>>,
    }

    fn recorded(scenario: &str) -> Recorded {
        static RUN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = RUN.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = crate::common::tmp(&format!("scenario-{scenario}-{n}"));
        let opts = RecordOptions {
            output: dir.join("run.mcap"),
            scenario: scenario.into(),
            force: true,
            ..RecordOptions::default()
        };
        let summary = record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
        assert_eq!(summary.plan, "autotune");
        let log = McapLog::open(&opts.output).unwrap();
        let meta = log.metadata().unwrap().into_iter().collect();
        let _ = std::fs::remove_dir_all(&dir);
        Recorded { log, meta }
    }

    impl Recorded {
        fn series(&self, topic: &str, field: &str) -> Vec<(f64, f64)> {
            let t0 = self.log.log_time_range().unwrap().0;
            self.log
                .messages(Some(&[topic]))
                .map(|m| {
                    let m = m.unwrap();
                    let v = m.value.get(field).and_then(|v| v.as_f64()).unwrap();
                    ((m.log_time - t0) as f64 * 1e-9, v)
                })
                .collect()
        }

        /// (kind, start s, end s) of each annotated maneuver.
        fn maneuvers(&self) -> Vec<(String, f64, f64)> {
            let t0 = self.log.log_time_range().unwrap().0;
            let mut out: Vec<(String, f64, f64)> = vec![];
            for m in self.log.messages(Some(&[topics::MANEUVER])) {
                let m = m.unwrap();
                let t = (m.log_time - t0) as f64 * 1e-9;
                let kind = m.value.get("kind").and_then(|v| v.as_str()).unwrap();
                match m.value.get("event").and_then(|v| v.as_u64()) {
                    Some(0) => out.push((kind.to_string(), t, f64::NAN)),
                    Some(1) => out.last_mut().unwrap().2 = t,
                    _ => {}
                }
            }
            out
        }

        /// Standard deviation and range of a series within a maneuver of `kind`.
        fn spread(&self, kind: &str, topic: &str, field: &str) -> (f64, f64) {
            let (_, a, b) = self
                .maneuvers()
                .into_iter()
                .find(|m| m.0 == kind)
                .unwrap_or_else(|| panic!("no {kind} maneuver"));
            let v: Vec<f64> = self
                .series(topic, field)
                .into_iter()
                .filter(|(t, _)| *t >= a && *t <= b)
                .map(|(_, v)| v)
                .collect();
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
            let range = v.iter().cloned().fold(f64::MIN, f64::max)
                - v.iter().cloned().fold(f64::MAX, f64::min);
            (sd, range)
        }

        /// The checks every scenario's default recording must pass; returns the figures.
        fn check_sane(&self, name: &str, propellers: u32, max_rpm: f64) -> [f64; 3] {
            let id = &self.meta["lolo_id"];
            assert_eq!(id["scenario"], name);
            assert_eq!(id["interrupted"], "false");
            assert_eq!(id["guard_trips"], "0", "{name}: guards tripped");
            let limits = &self.meta["limits"];
            assert_eq!(limits["propellers"], propellers.to_string());
            assert_eq!(limits["max_rpm"], max_rpm.to_string());
            assert_eq!(limits["min_rpm"], (-max_rpm).to_string());
            assert_eq!(limits["fin_limit_deg"], "20");
            assert_eq!(limits["fin_rate_deg_s"], "30");
            let truth = "/lolo/sim/truth/odom";
            // Every maneuver excites what it is for (noise-free truth; the plan's amplitudes
            // move the nominal vehicle by about 0.4 m/s, 7° and 2.6 °/s of σ).
            let (u_sd, u_range) = self.spread("speed", truth, "twist.twist.linear.x");
            let (theta_sd, _) = self.spread("pitch", topics::PITCH, "data");
            let (r_sd, _) = self.spread("yaw", truth, "twist.twist.angular.z");
            println!(
                "{name}: speed σ {u_sd:.2} m/s (range {u_range:.2}), pitch σ {:.1}°, yaw rate σ {:.2} °/s",
                theta_sd / DEG,
                r_sd / DEG
            );
            assert!(u_range > 0.8 && u_sd > 0.2, "{name}: speed barely moves");
            assert!(
                theta_sd > 1.0 * DEG,
                "{name}: the elevator barely moves pitch"
            );
            assert!(r_sd > 0.4 * DEG, "{name}: the rudder barely moves yaw");
            // The holds hold: during trim the depth stays at the plan's 15 m.
            let (_, z_range) = self.spread("hold", topics::DEPTH, "data");
            assert!(
                z_range < 0.2,
                "{name}: depth wanders by {z_range} m while held"
            );
            [u_sd, theta_sd, r_sd]
        }

        fn topic_names(&self) -> Vec<String> {
            self.log.topics().iter().map(|t| t.name.clone()).collect()
        }
    }

    /// 63 % time of a speed step on the truth: from the steady speed at `rpm0` to `rpm1`.
    fn surge_t63(v: &Vehicle, rpm0: f64, rpm1: f64) -> f64 {
        let mut x = v.cruise_state(0.0, rpm0);
        let cmd = |n| Command {
            n1_rpm: n,
            n2_rpm: n,
            ..Command::default()
        };
        run(v, &mut x, cmd(rpm0), 300.0, |_, _| {});
        let u0 = x[ix::U];
        let mut end = x;
        run(v, &mut end, cmd(rpm1), 300.0, |_, _| {});
        let target = u0 + (1.0 - (-1.0f64).exp()) * (end[ix::U] - u0);
        let mut t63 = f64::NAN;
        run(v, &mut x, cmd(rpm1), 60.0, |t, x| {
            if t63.is_nan() && x[ix::U] >= target {
                t63 = t;
            }
        });
        t63
    }

    /// (dead time, 63 % time after it) of the elevator's response to a 2° step command given
    /// through the plant, in steps of the integration period: what the servo does, as the
    /// recording and the closed-loop checks see it.
    fn fin_step(name: &str) -> (f64, f64) {
        let v = vehicle(name);
        let h = v.h;
        let mut plant = TruthPlant::trimmed(v, 1.5, 20.0);
        let step = 2.0 * DEG; // 2° in 0.1 s stays below the 30°/s rate limit
        let cmd = Command {
            elevator_rad: step,
            ..Command::default()
        };
        let mut de = vec![plant.x[ix::DE]];
        for _ in 0..400 {
            plant.advance(&cmd, h);
            de.push(plant.x[ix::DE]);
        }
        // The servo's reference changes at the start of the step before the first movement.
        let first = de.iter().position(|d| d.abs() > 1e-12).unwrap();
        let delay = (first - 1) as f64 * h;
        let level = (1.0 - (-1.0f64).exp()) * step;
        let k = de.iter().position(|d| *d >= level).unwrap();
        let crossing = (k - 1) as f64 * h + h * (level - de[k - 1]) / (de[k] - de[k - 1]);
        (delay, crossing - delay)
    }

    #[test]
    fn one_propeller_log_has_no_thruster2_and_flies_the_plan_without_differential_drive() {
        let rec = recorded("one-propeller");
        let names = rec.topic_names();
        for (t, _) in TOPICS {
            let thruster2 = *t == topics::THRUSTER2_CMD || *t == topics::THRUSTER2_FB;
            assert_eq!(names.iter().any(|n| n == t), !thruster2, "{t}");
        }
        assert!(rec.maneuvers().iter().all(|m| m.0 != "differential"));
        rec.check_sane("one-propeller", 1, 1000.0);
        // Its torque is not compensated: the vehicle cruises rolled, in the log and on the
        // truth (roll restoring W·z_G = 294 N m/rad against about 24 N m at 750 RPM).
        let (_, a, b) = rec.maneuvers()[0].clone();
        let roll: Vec<f64> = rec
            .series(topics::ROLL, "data")
            .into_iter()
            .filter(|(t, _)| *t > a + 10.0 && *t < b)
            .map(|p| p.1)
            .collect();
        let logged = roll.iter().sum::<f64>() / roll.len() as f64;
        let v = vehicle("one-propeller");
        let mut x = v.cruise_state(1.5, 750.0);
        run(&v, &mut x, straight(750.0), 120.0, |_, _| {});
        println!(
            "one-propeller: steady roll {:.2}° at 750 RPM (log, trim hold: {:.2}°)",
            x[ix::PHI] / DEG,
            logged / DEG
        );
        assert!(
            (3.0 * DEG..8.0 * DEG).contains(&x[ix::PHI]),
            "roll {}°",
            x[ix::PHI] / DEG
        );
        assert!(
            (logged - x[ix::PHI]).abs() < 1.0 * DEG,
            "logged roll {}°",
            logged / DEG
        );
        // Differential commands turn nothing: thruster 2 does not exist.
        let mut x = v.cruise_state(0.0, 0.0);
        let diff = Command {
            n1_rpm: 500.0,
            n2_rpm: -500.0,
            ..Command::default()
        };
        run(&v, &mut x, diff, 60.0, |_, _| {});
        assert!(x[ix::R].abs() < 1e-3 * DEG, "r = {}", x[ix::R]);
        assert!(x[ix::N2].abs() < 1e-9);
    }

    #[test]
    fn first_order_fins_respond_after_40_ms_with_a_100_ms_time_constant() {
        let (delay, t63) = fin_step("first-order-fins");
        println!("first-order-fins: dead time {delay:.4} s, then 63 % after {t63:.4} s");
        // The delay line works in integration steps (5 ms): exact. The 63 % time is read by
        // linear interpolation between 5 ms samples of e^(−t/τ): within 1 ms.
        assert!((delay - 0.04).abs() < 1e-9, "delay {delay}");
        assert!((t63 - 0.1).abs() < 1e-3, "t63 {t63}");
        let truth = Truth::from_toml(&vehicle("first-order-fins").params.to_toml()).unwrap();
        assert_eq!((truth.fin_order(), truth.fin_delay_s()), (1, 0.04));
        assert!((truth.fin_time_constant_s() - t63).abs() < 1e-3);
        // The nominal servo, as a control: no dead time, second order (Truth's 63 % time).
        let (delay, t63) = fin_step("nominal");
        let expected = servo_t63_s(10.0, 0.8);
        println!("nominal: dead time {delay:.4} s, 63 % after {t63:.4} s (truth {expected:.4} s)");
        assert_eq!(delay, 0.0);
        assert!((t63 - expected).abs() < 1e-3, "{t63} vs {expected}");
    }

    #[test]
    fn first_order_fins_recording_is_sane_and_shows_the_dead_time() {
        let rec = recorded("first-order-fins");
        rec.check_sane("first-order-fins", 2, 1000.0);
        // The largest elevator command jump of the log (a pitch RTS switch, rate-limited at
        // 30°/s): the fin feedback, sampled with the commands at 20 Hz, has moved 50 ms later
        // by 30°/s × 10 ms after 40 ms of dead time, against 30°/s × 50 ms without it.
        let cmd = rec.series(topics::ELEVATOR_CMD, "data");
        let fb = rec.series(topics::ELEVATOR_FB, "data");
        let k = (0..cmd.len() - 1)
            .max_by(|a, b| {
                let d = |k: usize| (cmd[k + 1].1 - cmd[k].1).abs();
                d(*a).total_cmp(&d(*b))
            })
            .unwrap();
        assert!(
            (cmd[k + 1].1 - cmd[k].1).abs() > 10.0 * DEG,
            "no large jump"
        );
        let t_jump = cmd[k + 1].0;
        let at = |t: f64| fb.iter().find(|(tf, _)| (*tf - t).abs() < 1e-6).unwrap().1;
        let moved = (at(t_jump + 0.05) - at(t_jump)).abs();
        let share = moved / (30.0 * DEG * 0.05);
        println!(
            "first-order-fins: 50 ms after a command jump the fin moved {:.2}° ({:.0} % of the rate limit's 50 ms)",
            moved / DEG,
            share * 100.0
        );
        // 20 % expected; the feedback noise (σ 0.05° per sample) moves it by a few per cent.
        assert!((0.1..0.35).contains(&share), "{share}");
    }

    #[test]
    fn half_scale_keeps_the_speed_range_at_twice_the_rpm_and_runs_twice_as_fast() {
        let (nom, half) = (nominal(), vehicle("half-scale"));
        let u_nom = cruising(&nom, 1000.0)[ix::U];
        let u_half = {
            let mut x = half.cruise_state(0.0, 2000.0);
            run(&half, &mut x, straight(2000.0), 200.0, |_, _| {});
            x[ix::U]
        };
        println!("half-scale: 2000 RPM -> {u_half:.3} m/s (nominal 1000 RPM -> {u_nom:.3})");
        // Thrust and drag both ×1/4 at the same advance ratio: the same speed.
        assert!((u_half - u_nom).abs() < 0.01 * u_nom);
        let (t_nom, t_half) = (
            surge_t63(&nom, 500.0, 1000.0),
            surge_t63(&half, 1000.0, 2000.0),
        );
        println!("half-scale: surge 63 % time {t_half:.3} s (nominal {t_nom:.3} s)");
        // Mass ×1/8 against drag and thrust slopes ×1/4, τ_n ×1/2: the whole surge response is
        // the nominal one at half the time; only the z_G coupling with pitch (gravity does not
        // scale) is off the scaling, by well under 3 %.
        assert!(
            (t_half / t_nom - 0.5).abs() < 0.015,
            "ratio {}",
            t_half / t_nom
        );
        rec_half_scale();
    }

    fn rec_half_scale() {
        let rec = recorded("half-scale");
        rec.check_sane("half-scale", 2, 2000.0);
        assert!(rec.meta["gains"]["gains_toml"].contains("half-scale"));
        assert!(
            rec.meta["plan"]["plan_toml"].contains("2000.0"),
            "the plan's RPM ×2"
        );
    }

    #[test]
    fn slow_heavy_surges_about_twice_as_slowly() {
        let (nom, heavy) = (nominal(), vehicle("slow-heavy"));
        let (t_nom, t_heavy) = (
            surge_t63(&nom, 500.0, 1000.0),
            surge_t63(&heavy, 500.0, 1000.0),
        );
        let tn = Truth::from_toml(&nom.params.to_toml())
            .unwrap()
            .speed(1.5)
            .unwrap()
            .1;
        let th = Truth::from_toml(&heavy.params.to_toml())
            .unwrap()
            .speed(1.5)
            .unwrap()
            .1;
        println!(
            "slow-heavy: surge 63 % time {t_heavy:.3} s (nominal {t_nom:.3} s), linearised T_u {th:.3} s (nominal {tn:.3} s)"
        );
        // T_u = (m − X_u̇)/(−∂X/∂u): m − X_u̇ doubles; of the surge damping slope only the
        // fins' share halves (their profile drag ½ρΣA·C_D0·u², ΣA = 0.46 m², about 2 % of the
        // slope at 1.5 m/s): T_u × 2.0 to 2.1.
        assert!((2.0..2.1).contains(&(th / tn)), "T_u ratio {}", th / tn);
        // The 63 % time of the 1 → 2 m/s step also holds the propellers' 0.5 s lag, which does
        // not double: its ratio is smaller, 1.6 to 2.0.
        assert!(
            (1.6..2.0).contains(&(t_heavy / t_nom)),
            "ratio {}",
            t_heavy / t_nom
        );
        let rec = recorded("slow-heavy");
        rec.check_sane("slow-heavy", 2, 1000.0);
        assert!(rec.meta["gains"]["gains_toml"].contains("slow-heavy"));
    }
}
