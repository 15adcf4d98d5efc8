//! Recursive estimation (Andersson (2019) §2.4.4, Algorithm 1) against the batch estimates, on a noise-free
//! log recorded here and through the binary on the shipped log.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use lolo_id::ident::models::{Estimator, Models};
use lolo_id::ident::recursive::{
    recursive_estimates, run_structure, Forgetting, Method, RecursiveEstimator, RecursiveOptions,
    Trajectory,
};
use lolo_id::ident::Dataset;
use lolo_id::pipeline::{estimate_models, Input};
use lolo_id::record::{record, RecordOptions};

use crate::common::{run, shipped_log, tmp};

/// A noise-free recording of the autotune plan, estimated.
fn noise_free(name: &str) -> (Dataset, Models) {
    let dir = tmp(name);
    let out = dir.join("clean.mcap");
    let opts = RecordOptions {
        output: out.clone(),
        noise: "none".into(),
        force: true,
        ..RecordOptions::default()
    };
    record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
    let input = Input {
        logs: vec![out],
        ..Input::default()
    };
    let (ds, _, models) = estimate_models(&input, None).unwrap();
    (ds, models)
}

/// The models `estimate` fitted (no error), by name.
fn fitted(models: &Models) -> Vec<&str> {
    models
        .models
        .iter()
        .filter(|m| m.error.is_none())
        .map(|m| m.model.as_str())
        .collect()
}

/// The worst |final − batch|/σ_batch of a trajectory (its causal pass's end).
fn worst(t: &Trajectory) -> f64 {
    t.params
        .iter()
        .map(|p| p.off_by_batch_sigmas.unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max)
}

/// Whether the data chose the second-order form of a linear loop model.
fn second_order(models: &Models, model: &str) -> bool {
    models
        .get(model)
        .and_then(|me| me.chosen_result())
        .is_some_and(|r| r.value("T1").is_some())
}

/// The end of one causal pass of RIV over `model`'s rows, computed alone (`--passes 1`).
fn causal_end(ds: &Dataset, models: &Models, model: &str) -> Vec<f64> {
    let f = models.get(model).unwrap().fitted.as_ref().unwrap();
    let one = RecursiveOptions {
        passes: 1,
        ..RecursiveOptions::default()
    };
    let (_, e, second) =
        run_structure(f.structure.as_ref(), &f.pieces, &|p| ds.t(p.start), &one).unwrap();
    assert!(second.is_none());
    e.theta().to_vec()
}

#[test]
fn recursive_iv_reports_its_causal_pass_within_one_batch_sigma_on_a_noise_free_log() {
    // The recursive figure is the first, causal pass's (the auxiliary model on the RLS
    // estimate of the moment, as online), with λ = 1 and the default two passes of
    // `estimate --recursive`: its end is the end of a one-pass run, exactly. It ends within
    // one batch σ of the batch IV for every model but yaw, whose structure misses the truth's
    // sway coupling: each maneuver alone gives parameters 40 σ apart, batch LS and batch IV
    // are 14 σ apart, and instruments from an estimate still learning the differential-drive
    // maneuvers settle at their own compromise, about 3 σ from the batch IV. The causal yaw
    // is held to 4 σ and to 0.3 of the LS–IV distance (in batch σ, over all its parameters;
    // 0.21 measured). The second pass (the first's final RLS model, i.e. the batch LS, as the
    // instruments' model: the batch IV's own instruments) is an extra that ends near the batch
    // IV by construction (0.12 σ at most measured, heave); it is printed, and held to 1 σ.
    let (ds, models) = noise_free("recursive-clean");
    let ts = recursive_estimates(&ds, &models, &RecursiveOptions::default()).unwrap();
    assert_eq!(
        ts.iter().map(|t| t.model.as_str()).collect::<Vec<_>>(),
        fitted(&models),
        "a trajectory for every model"
    );
    let (mut causal, mut second): (f64, f64) = (0.0, 0.0);
    for t in &ts {
        let alone = causal_end(&ds, &models, &t.model);
        for (p, a) in t.params.iter().zip(&alone) {
            assert!(
                p.last == *a,
                "{} {}: the reported end {} is not the causal pass's {a}",
                t.model,
                p.name,
                p.last
            );
        }
        let c = worst(t);
        let s = t
            .params
            .iter()
            .map(|p| p.second_pass_off_by_batch_sigmas.unwrap_or(f64::INFINITY))
            .fold(0.0, f64::max);
        second = second.max(s);
        println!(
            "{}: the causal RIV ends within {c:.2} σ of the batch IV (2nd pass {s:.3} σ)",
            t.model
        );
        assert!(s <= 1.0, "{}: 2nd pass {s:.3} σ", t.model);
        if t.model == "yaw" {
            let me = models.get("yaw").unwrap();
            let (ls, iv) = (
                me.result(Estimator::LS).unwrap(),
                me.result(Estimator::IV).unwrap(),
            );
            let norm = |d: &dyn Fn(usize) -> f64| {
                (0..iv.params.len())
                    .map(|j| (d(j) / iv.params[j].std_err).powi(2))
                    .sum::<f64>()
                    .sqrt()
            };
            let share = norm(&|j| t.params[j].last - iv.params[j].value)
                / norm(&|j| ls.params[j].value - iv.params[j].value);
            println!("yaw: causal RIV − IV is {share:.2} of LS − IV");
            assert!(share < 0.3, "yaw: causal RIV − IV is {share:.2} of LS − IV");
            assert!(c <= 4.0, "yaw: causal {c:.2} σ");
            continue;
        }
        causal = causal.max(c);
        // The speed model from the propeller command takes its second order on this log (the
        // propeller's lag inside, chosen by held-out Fit): four correlated ARX coefficients whose
        // causal pass, its instruments from a model still learning, ends 1.64 σ away (the
        // two-pass RIV 0.76 σ). Held to 2 σ; every first-order model to 1 σ.
        let bound = if second_order(&models, &t.model) {
            2.0
        } else {
            1.0
        };
        for p in &t.params {
            assert!(
                p.off_by_batch_sigmas.is_some_and(|v| v <= bound),
                "{} {}: causal RIV {} batch IV {:?} ± {:?} (held to {bound} σ)",
                t.model,
                p.name,
                p.last,
                p.batch,
                p.batch_std_err
            );
        }
    }
    println!(
        "noise-free log: the causal RIV within {causal:.2} σ of the batch IV (yaw aside); the 2nd pass within {second:.3} σ"
    );
}

#[test]
fn rls_ends_at_the_batch_least_squares_and_riv_at_the_batch_iv_with_the_batch_instruments() {
    // RLS with λ = 1 and the vague prior minimises the batch LS cost: it ends within 5 % of a
    // σ of the batch LS on every model (the σ of a noise-free log are small: 1e-4 relative). And the instrument walker builds the batch IV's own
    // rows: driven by the batch LS model instead of the running RLS one, RIV reproduces the
    // batch IV (within 5 % of a σ) — the recursive and batch estimators share one definition.
    let (ds, models) = noise_free("recursive-rls");
    let rls = RecursiveOptions {
        method: Method::Rls,
        ..RecursiveOptions::default()
    };
    for t in recursive_estimates(&ds, &models, &rls).unwrap() {
        let w = worst(&t);
        println!("{}: RLS ends {w:.4} σ from the batch LS", t.model);
        assert!(w < 0.05, "{}: RLS {w} σ from the batch LS", t.model);
    }
    for me in models.models.iter().filter(|m| m.error.is_none()) {
        let (Some(ls), Some(iv), Some(f)) = (
            me.result(Estimator::LS),
            me.result(Estimator::IV),
            me.fitted.as_ref(),
        ) else {
            continue;
        };
        let theta_ls: Vec<f64> = ls.params.iter().map(|p| p.value).collect();
        let np = theta_ls.len();
        // P0 from the regressors' scale, as the driver sets it.
        let mut ms = vec![0.0; np];
        let mut n = 0.0;
        for p in f.pieces.iter() {
            for r in f.structure.rows(p, None).0 {
                for (m, v) in ms.iter_mut().zip(&r) {
                    *m += v * v;
                }
                n += 1.0;
            }
        }
        let p0: Vec<f64> = ms.iter().map(|m| 1e8 * n / m.max(1e-300)).collect();
        let mut e =
            RecursiveEstimator::new(&vec![0.0; np], &p0, 1.0, Forgetting::Exponential).unwrap();
        for p in f.pieces.iter() {
            f.structure
                .walk_instrumented(p, &mut |_, phi, zeta, y, aux| {
                    e.update_iv(phi, zeta, y);
                    aux.copy_from_slice(&theta_ls);
                });
        }
        for (j, b) in iv.params.iter().enumerate() {
            let off = (e.theta()[j] - b.value).abs() / b.std_err;
            assert!(
                off < 0.05,
                "{} {}: RIV(batch instruments) {} batch IV {} ({off} σ)",
                me.model,
                b.name,
                e.theta()[j],
                b.value
            );
        }
    }
}

fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let j = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(j).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn estimate_recursive_writes_each_models_trajectory_ending_near_models_json() {
    let dir = tmp("recursive-cli");
    let out = dir.join("models.json");
    let (ok, stdout, stderr) = run(&[
        "estimate",
        shipped_log().to_str().unwrap(),
        "--recursive",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("recursive RIV"), "{stdout}");
    let models: Models = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let rdir = dir.join("recursive");
    for me in models.models.iter().filter(|m| m.error.is_none()) {
        let csv = std::fs::read_to_string(rdir.join(format!("{}.csv", me.model)))
            .unwrap_or_else(|e| panic!("{}: {e}", me.model));
        let iv = me.result(Estimator::IV).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let mut expected = vec!["time_s".to_string(), "segment".to_string()];
        expected.extend(iv.params.iter().map(|p| p.name.clone()));
        expected.extend(iv.params.iter().map(|p| format!("{}_sigma", p.name)));
        expected.push("trace_p".into());
        assert_eq!(header, expected, "{}", me.model);
        let t = column(&csv, "time_s");
        assert!(
            t.windows(2).all(|w| w[1] > w[0]),
            "{}: time increases",
            me.model
        );
        // The last row against models.json's IV: within 1 σ on this (noisy) log.
        for p in &iv.params {
            let last = *column(&csv, &p.name).last().unwrap();
            let off = (last - p.value).abs() / p.std_err;
            assert!(
                off <= 1.0,
                "{} {}: {last} vs {} ({off:.2} σ)",
                me.model,
                p.name,
                p.value
            );
            let sigma = *column(&csv, &format!("{}_sigma", p.name)).last().unwrap();
            assert!(
                (sigma / p.std_err - 1.0).abs() < 0.2,
                "{} {}: σ {sigma} vs {}",
                me.model,
                p.name,
                p.std_err
            );
        }
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(rdir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["options"]["lambda"], 1.0);
    assert_eq!(summary["models"][0]["params"][0]["unit"], "1");
    assert!(Path::new(&dir.join("report.rrd")).exists());
}

#[test]
fn estimate_recursive_refuses_a_forgetting_factor_outside_0_1() {
    let dir = tmp("recursive-bad");
    let out = dir.join("models.json");
    let (ok, _, stderr) = run(&[
        "estimate",
        shipped_log().to_str().unwrap(),
        "--recursive",
        "--forgetting",
        "1.5",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("forgetting factor must be in (0, 1]"),
        "{stderr}"
    );
    let (ok, _, stderr) = run(&[
        "estimate",
        shipped_log().to_str().unwrap(),
        "--recursive",
        "--passes",
        "3",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(stderr.contains("1 or 2 passes"), "{stderr}");
    // The options need --recursive.
    let (ok, _, stderr) = run(&["estimate", "x.mcap", "--method", "rls"]);
    assert!(!ok);
    assert!(stderr.contains("--recursive"), "{stderr}");
}
