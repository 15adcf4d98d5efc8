//! Estimation with cross-validation (docs/method.md §4): every model structure by LS and by IV, its
//! Fit on the estimation data and on held-out data, standard errors and condition numbers.
//!
//! The files run one way: `data` (the pieces and splits) ← `fit` (one structure fitted and
//! scored) ← `selection` (structures chosen from the data) ← `actuators`, `linearise` (the
//! actuator and linear loop models) ← this file (all the models of a log).

mod actuators;
mod data;
mod fit;
mod linearise;
mod selection;
#[cfg(test)]
mod testdata;

use actuators::actuator_models;
use data::of_kinds;
pub use data::EstimateOptions;
use linearise::linear_models;
pub use linearise::loop_structures;
use selection::select_terms;
pub use selection::PARSIMONY_POINTS;

use crate::base::{propellers, ManeuverKind};
use crate::ident::dataset::{Dataset, Signal};
use crate::ident::models::{ModelEstimate, Models, Observed, MODELS_FORMAT_VERSION};
use crate::ident::segment::Segments;
use crate::ident::structures;
use crate::ident::truth::Truth;

/// All models of docs/method.md §3 from a dataset and its segments.
pub fn estimate(ds: &Dataset, segs: &Segments, log_sha256: &str, opts: &EstimateOptions) -> Models {
    let mut warnings = Vec::new();
    let truth = ds.truth_parameters().and_then(Truth::from_toml);
    let observed = observe(ds, segs);
    let one_propeller = observed.propellers == Some(1);
    let single;
    let ds = if one_propeller {
        warnings.push(
            "the log has one propeller (no n2/n2_cmd): the models use it as the only thruster, and the differential-thrust term drops out".into(),
        );
        single = with_one_propeller(ds);
        &single
    } else {
        ds
    };
    // The actuators and the nonlinear models are independent: one on each core.
    let (actuators, [surge, pitch, yaw, heave]) = std::thread::scope(|s| {
        let act = s.spawn(|| actuator_models(ds, segs, opts, truth.as_ref(), one_propeller));
        let nl = nonlinear_models(ds, segs, opts);
        (act.join().expect("the actuator models do not panic"), nl)
    });
    // Linear loop models (docs/method.md §3.3): ARX, and read off the nonlinear models.
    let linear = linear_models(ds, segs, opts, [&surge, &pitch, &yaw], truth.as_ref());
    let mut models = actuators;
    models.extend([surge, pitch, yaw, heave]);
    models.extend(linear);
    for m in &models {
        if let Some(e) = &m.error {
            warnings.push(format!("{}: {e}", m.model));
        }
    }
    warnings.extend(ds.warnings.iter().cloned());
    Models {
        format: "lolo-id models".into(),
        version: MODELS_FORMAT_VERSION,
        tool_version: env!("CARGO_PKG_VERSION").into(),
        source: ds.source.clone(),
        log_sha256: log_sha256.into(),
        rate_hz: ds.rate_hz,
        models,
        warnings,
        truth_parameters: ds.truth_parameters().map(|s| s.to_string()),
        declared_limits: ds.declared_limits(),
        observed,
    }
}

/// Nonlinear decoupled models (docs/method.md §3.2), their terms from the data: surge from the speed
/// maneuvers, pitch and heave from the pitch ones, yaw from the yaw and differential ones.
fn nonlinear_models(ds: &Dataset, segs: &Segments, opts: &EstimateOptions) -> [ModelEstimate; 4] {
    use ManeuverKind::*;
    let speed = of_kinds(segs, &[Speed]);
    let pitch = of_kinds(segs, &[Pitch]);
    let yaw = of_kinds(segs, &[Yaw, Differential]);
    [
        select_terms(ds, structures::surge(), &speed, opts),
        select_terms(ds, structures::pitch(), &pitch, opts),
        select_terms(ds, structures::yaw(), &yaw, opts),
        select_terms(ds, structures::heave(), &pitch, opts),
    ]
}

/// The range of the vehicle the log shows: commands, speeds, propellers.
fn observe(ds: &Dataset, segs: &Segments) -> Observed {
    let finite = |s: Signal| -> Vec<f64> {
        ds.get(s)
            .map(|v| v.iter().copied().filter(|x| x.is_finite()).collect())
            .unwrap_or_default()
    };
    let mut rpm = finite(Signal::N1Cmd);
    rpm.extend(finite(Signal::N2Cmd));
    let mut fins = finite(Signal::RudderCmd);
    fins.extend(finite(Signal::ElevatorCmd));
    let mut speeds: Vec<f64> = Vec::new();
    if let Some(u) = ds.get(Signal::U) {
        for s in of_kinds(segs, &[ManeuverKind::Speed]) {
            let (a, b) = (ds.index(s.start_s), ds.index(s.end_s));
            speeds.extend(u[a..=b].iter().copied().filter(|x| x.is_finite()));
        }
    }
    speeds.sort_by(|a, b| a.total_cmp(b));
    let pct = |q: f64| speeds[((speeds.len() - 1) as f64 * q) as usize];
    let has = |s: Signal| ds.get(s).is_some_and(|v| v.iter().any(|x| x.is_finite()));
    Observed {
        rpm_command_range: (!rpm.is_empty()).then(|| {
            [
                rpm.iter().copied().fold(f64::INFINITY, f64::min),
                rpm.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            ]
        }),
        fin_command_max_deg: (!fins.is_empty())
            .then(|| fins.iter().fold(0.0f64, |m, v| m.max(v.abs())).to_degrees()),
        speed_range_m_s: (speeds.len() > 10).then(|| [pct(0.01), pct(0.99)]),
        propellers: match (
            has(Signal::N1) || has(Signal::N1Cmd),
            has(Signal::N2) || has(Signal::N2Cmd),
        ) {
            (true, true) => Some(2),
            (true, false) => Some(1),
            _ => None,
        },
    }
}

/// A one-propeller log as the models read it: the one thruster stands for both, so the mean
/// thrust term is its own and the differential one is zero.
fn with_one_propeller(ds: &Dataset) -> Dataset {
    let mut d = ds.clone();
    for (from, to) in [(Signal::N1, Signal::N2), (Signal::N1Cmd, Signal::N2Cmd)] {
        if let Some(v) = ds.get(from) {
            let n2 = v.iter().map(|&n1| propellers::second(n1, None)).collect();
            d.signals.insert(to, n2);
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::testdata::{dataset, maneuvers};
    use super::*;

    #[test]
    fn observe_reports_the_commands_the_speeds_and_the_propellers() {
        // u from 1 to 2 m/s in 1001 samples: its 1st and 99th percentiles are samples 10 and 990.
        let u: Vec<f64> = (0..1001).map(|k| 1.0 + k as f64 / 1000.0).collect();
        let rpm: Vec<f64> = (0..1001).map(|k| 500.0 + k as f64).collect();
        let rudder: Vec<f64> = (0..1001).map(|k| 0.2 * (k as f64 * 0.1).sin()).collect();
        let ds = dataset(vec![
            (Signal::U, u),
            (Signal::N1Cmd, rpm),
            (Signal::RudderCmd, rudder.clone()),
        ]);
        let segs = maneuvers(ManeuverKind::Speed, 1, 50.05, 100.0, 1.5);
        let o = observe(&ds, &segs);
        assert_eq!(o.rpm_command_range, Some([500.0, 1500.0]));
        let max_deg = rudder
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .to_degrees();
        assert_eq!(o.fin_command_max_deg, Some(max_deg));
        let [lo, hi] = o.speed_range_m_s.unwrap();
        assert!(
            (lo - 1.01).abs() < 1e-12 && (hi - 1.99).abs() < 1e-12,
            "{lo} {hi}"
        );
        assert_eq!(o.propellers, Some(1), "n1 only");
    }

    #[test]
    fn a_one_propeller_log_stands_its_thruster_for_both() {
        let ds = dataset(vec![
            (Signal::N1, vec![900.0; 10]),
            (Signal::N1Cmd, vec![1000.0; 10]),
        ]);
        let d = with_one_propeller(&ds);
        assert_eq!(d.get(Signal::N2), ds.get(Signal::N1));
        assert_eq!(d.get(Signal::N2Cmd), ds.get(Signal::N1Cmd));
        let both = observe(&d, &maneuvers(ManeuverKind::Speed, 1, 0.5, 100.0, 1.0));
        assert_eq!(both.propellers, Some(2));
    }
}
