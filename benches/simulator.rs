//! Simulator benchmark: RK4 steps per second of the truth model, and the wall time / real-time
//! factor of recording the default `autotune` plan to an MCAP file.
//!
//! Run with `cargo bench --bench simulator`. Targets on a 2-core machine: > 1e5 steps/s, and the
//! default plan (>= 15 simulated minutes) recorded in under 2 s.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use lolo_id::record::{record, RecordOptions};
use lolo_id::vehicle::dynamics::ix;
use lolo_id::vehicle::{Command, Params, State, Vehicle};

fn steps_per_second() -> f64 {
    let v = Vehicle::new(Params::nominal());
    let mut x = State::zeros();
    x[ix::U] = 1.5;
    x[ix::N1] = 750.0;
    x[ix::N2] = 750.0;
    let cmd = Command {
        n1_rpm: 750.0,
        n2_rpm: 700.0,
        rudder_rad: 0.1,
        elevator_rad: -0.05,
    };
    let n = 400_000;
    // Best of three, so that a busy second core does not decide the figure.
    let mut best = f64::MAX;
    for _ in 0..3 {
        let t0 = Instant::now();
        for _ in 0..n {
            v.step(&mut x, &cmd);
        }
        best = best.min(t0.elapsed().as_secs_f64());
    }
    std::hint::black_box(&x);
    n as f64 / best
}

fn main() {
    let sps = steps_per_second();
    println!("simulator: {sps:.3e} RK4 steps/s (target > 1e5)");

    let dir = std::env::temp_dir().join(format!("lolo-id-bench-{}", std::process::id()));
    let opts = RecordOptions {
        output: dir.join("run.mcap"),
        force: true,
        ..RecordOptions::default()
    };
    let mut best: Option<(f64, f64, u64)> = None;
    for _ in 0..3 {
        let s = record(&opts, &AtomicBool::new(false), |_| {}).expect("recording failed");
        if best.is_none_or(|b| s.wall_s < b.0) {
            best = Some((s.wall_s, s.run.simulated_s, s.written.bytes));
        }
    }
    let (wall, simulated, bytes) = best.unwrap_or_default();
    println!(
        "record (plan autotune, nominal, default noise): {simulated:.0} s simulated in {wall:.3} s wall \
         = {:.0}x real time, {:.2} MB (target < 2 s)",
        simulated / wall,
        bytes as f64 / 1e6
    );
    let _ = std::fs::remove_dir_all(dir);
}
