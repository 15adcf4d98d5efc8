//! Issue 18's targets on vehicles that differ in structure (docs/vehicle.md §2.4): every
//! scenario × seeds 1–3, recorded with the autotune plan and fitted with the default spec and only
//! the vehicle's limits, gets gains for all four loops; each loop's reference step flown on the
//! truth is stable, overshoots at most 5 % and stays within nISE 0.05 of the design's response;
//! each loop's ω stays within 25 % across the seeds. The 21 logs are recorded and fitted once
//! (`scenario_sweep`), shared by the tests here; every failing row is reported with its numbers
//! in one message.

use std::sync::OnceLock;

use crate::common::tmp;
use crate::scenario_sweep::{sweep, Row, Sweep, SCENARIOS, SEEDS};

/// The targets (issue 18, "What to build" 4 and 5).
const MAX_OVERSHOOT_PCT: f64 = 5.0;
const MAX_NISE: f64 = 0.05;
/// ω's largest over its smallest across the seeds, for each loop.
const MAX_OMEGA_RATIO: f64 = 1.25;
/// The Fit gate of the default spec, %.
const FIT_GATE_PCT: f64 = 70.0;

fn measured() -> &'static Sweep {
    static SWEEP: OnceLock<Sweep> = OnceLock::new();
    SWEEP.get_or_init(|| {
        let s = sweep(&tmp("scenarios"), 2);
        eprintln!(
            "{} logs recorded and fitted in {:.1} s",
            SCENARIOS.len() * SEEDS.len(),
            s.seconds
        );
        s
    })
}

/// What is wrong with one loop of one log, if anything.
fn row_fault(r: &Row) -> Option<String> {
    if let Some(why) = &r.refused {
        return Some(format!("no gains: {why}"));
    }
    let mut bad = vec![];
    if !r.settling_s.is_finite() {
        bad.push("the truth step does not settle".to_string());
    }
    if r.overshoot_pct.is_nan() || r.overshoot_pct > MAX_OVERSHOOT_PCT {
        bad.push(format!(
            "overshoot {:.1} % > {MAX_OVERSHOOT_PCT} %",
            r.overshoot_pct
        ));
    }
    if r.nise.is_nan() || r.nise > MAX_NISE {
        bad.push(format!("nISE {:.4} > {MAX_NISE}", r.nise));
    }
    (!bad.is_empty()).then(|| {
        format!(
            "{} {} by {} at ω {:.3} rad/s: {}",
            r.structure,
            r.lp,
            r.method,
            r.omega,
            bad.join(", ")
        )
    })
}

#[test]
fn every_scenario_and_seed_gets_all_four_loops_and_their_truth_steps_meet_the_targets() {
    let s = measured();
    let mut faults: Vec<String> = s
        .failed
        .iter()
        .map(|f| format!("{} seed {}: {}", f.scenario, f.seed, f.why))
        .collect();
    for scenario in SCENARIOS {
        for seed in SEEDS {
            let rows: Vec<&Row> = s
                .rows
                .iter()
                .filter(|r| r.scenario == *scenario && r.seed == *seed)
                .collect();
            if rows.len() != 4 && !s.failed.iter().any(|f| f.scenario == *scenario) {
                faults.push(format!("{scenario} seed {seed}: {} loops", rows.len()));
            }
            for r in rows {
                if let Some(f) = row_fault(r) {
                    faults.push(format!("{scenario} seed {seed} {}: {f}", r.lp));
                }
            }
        }
    }
    assert!(
        faults.is_empty(),
        "{} of {} loop-rows miss issue 18's targets:\n{}",
        faults.len(),
        SCENARIOS.len() * SEEDS.len() * 4,
        faults.join("\n")
    );
}

#[test]
fn each_loop_of_each_vehicle_keeps_its_design_and_its_omega_within_25_percent_across_the_seeds() {
    let s = measured();
    let mut faults = vec![];
    for scenario in SCENARIOS {
        for lp in ["speed", "pitch", "depth", "heading"] {
            let rows: Vec<&Row> = s
                .rows
                .iter()
                .filter(|r| r.scenario == *scenario && r.lp == lp)
                .collect();
            let got: Vec<&Row> = rows
                .iter()
                .copied()
                .filter(|r| r.refused.is_none())
                .collect();
            let omegas: Vec<String> = rows
                .iter()
                .map(|r| match r.refused {
                    None => format!("{:.3}", r.omega),
                    Some(_) => "none".into(),
                })
                .collect();
            if got.len() != rows.len() {
                if !got.is_empty() {
                    faults.push(format!(
                        "{scenario} {lp}: gains on {} of {} seeds (ω {})",
                        got.len(),
                        rows.len(),
                        omegas.join(", ")
                    ));
                }
                continue;
            }
            let laws: Vec<String> = got
                .iter()
                .map(|r| format!("{} by {}", r.structure, r.method))
                .collect();
            if laws.iter().any(|l| *l != laws[0]) {
                faults.push(format!(
                    "{scenario} {lp}: not the same design on every seed: {}",
                    laws.join(", ")
                ));
            }
            let lo = got.iter().map(|r| r.omega).fold(f64::INFINITY, f64::min);
            let hi = got.iter().map(|r| r.omega).fold(0.0, f64::max);
            if hi.is_nan() || lo.is_nan() || hi > MAX_OMEGA_RATIO * lo {
                faults.push(format!(
                    "{scenario} {lp}: ω {} rad/s, max/min {:.2} > {MAX_OMEGA_RATIO}",
                    omegas.join(", "),
                    hi / lo
                ));
            }
        }
    }
    assert!(faults.is_empty(), "{}", faults.join("\n"));
}

/// The two new vehicles are what they are for: `agile`'s surge is faster than its propeller
/// and its yaw rate's time constant a few tenths of a second; on `nonlinear-yaw` no
/// first-order linear heading model passes the Fit gate, and the nonlinear yaw model does.
#[test]
fn agile_and_nonlinear_yaw_show_in_their_identified_models_what_they_are_built_for() {
    let s = measured();
    let logs = |name: &'static str| s.logs.iter().filter(move |l| l.scenario == name);
    assert_eq!(logs("agile").count(), 3, "{:?}", s.failed);
    for l in logs("agile") {
        eprintln!(
            "agile seed {}: surge T {:.2} s, propeller τ {:.2} s, yaw T {:.2} s",
            l.seed, l.surge_t_s, l.propeller_tau_s, l.yaw_t_s
        );
        assert!(
            l.surge_t_s < l.propeller_tau_s && (0.85..1.15).contains(&l.propeller_tau_s),
            "seed {}: surge T {} s, propeller τ {} s",
            l.seed,
            l.surge_t_s,
            l.propeller_tau_s
        );
        assert!(
            (0.2..0.6).contains(&l.yaw_t_s),
            "seed {}: yaw T {} s",
            l.seed,
            l.yaw_t_s
        );
    }
    assert_eq!(logs("nonlinear-yaw").count(), 3, "{:?}", s.failed);
    for l in logs("nonlinear-yaw") {
        eprintln!(
            "nonlinear-yaw seed {}: heading_linear {:.1} %, yaw {:.1} %",
            l.seed, l.heading_linear_fit, l.yaw_fit
        );
        assert!(
            l.heading_linear_fit < FIT_GATE_PCT && l.yaw_fit >= FIT_GATE_PCT,
            "seed {}: heading_linear {:.1} %, yaw {:.1} %",
            l.seed,
            l.heading_linear_fit,
            l.yaw_fit
        );
    }
}
