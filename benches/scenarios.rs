//! The table of docs/results.md, "Vehicles that differ in structure": every structural
//! scenario × seeds 1–3 recorded with the autotune plan, fitted with the default spec, and each
//! loop's structure, method, ω and reference step on the truth (overshoot, nISE against the
//! design's response).
//!
//! Run with `cargo bench --bench scenarios`; it prints the markdown table and how long the 21
//! records and fits took.

#[path = "../tests/it/scenario_sweep.rs"]
mod scenario_sweep;

fn main() {
    let dir = std::env::temp_dir().join(format!("lolo-id-bench-scenarios-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let s = scenario_sweep::sweep(&dir, threads);
    println!("{}", scenario_sweep::markdown(&s));
    println!(
        "{} logs recorded and fitted in {:.1} s on {threads} threads",
        scenario_sweep::SCENARIOS.len() * scenario_sweep::SEEDS.len(),
        s.seconds
    );
    for l in &s.logs {
        println!(
            "{} seed {}: held-out Fit heading_linear {:.1} %, yaw {:.1} %; surge T {:.2} s, propeller τ {:.2} s, yaw T {:.2} s",
            l.scenario, l.seed, l.heading_linear_fit, l.yaw_fit, l.surge_t_s, l.propeller_tau_s, l.yaw_t_s
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}
