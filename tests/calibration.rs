//! The calibration targets of VEHICLE.md §2, held by the nominal parameter set.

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
