//! The evaluation cases through the binary (docs/results.md, "Evaluation cases" and "Case 5"):
//! `lolo-id evaluate --cases all` runs once (about 17 s), and every check of its rows reads
//! that one run.

use std::collections::HashMap;
use std::sync::OnceLock;

use crate::common::{bin, tmp};

/// A CSV row by column name.
type Row = HashMap<String, String>;

/// What the one run of `evaluate --cases all` gave.
struct Evaluated {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    cases: Vec<Row>,
    case5: Vec<Row>,
    dir: std::path::PathBuf,
}

fn csv_rows(path: &std::path::Path) -> Vec<Row> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|x| {
            header
                .iter()
                .cloned()
                .zip(x.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}

fn evaluated() -> &'static Evaluated {
    static RUN: OnceLock<Evaluated> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = tmp("evaluate-all");
        let out = bin()
            .args(["evaluate", "--cases", "all", "-o", dir.to_str().unwrap()])
            .output()
            .expect("the binary runs");
        Evaluated {
            code: out.status.code(),
            stdout: String::from_utf8_lossy(&out.stdout).into(),
            stderr: String::from_utf8_lossy(&out.stderr).into(),
            cases: csv_rows(&dir.join("evaluate.csv")),
            case5: csv_rows(&dir.join("case5.csv")),
            dir,
        }
    })
}

fn num(row: &Row, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|_| panic!("{key} = {:?} is not a number", row[key]))
}

/// The verdict of cases 1–4, computed here from the row's two nISE as docs/results.md states
/// it: the auto-tuned response at least as close to the reference as the nominal one (equal
/// within 5 %) and within nISE 0.05 of it.
fn met(nominal: f64, tuned: f64) -> bool {
    tuned <= nominal * 1.05 + 1e-6 && tuned <= 0.05
}

#[test]
fn cases_1_to_4_meet_the_target_in_every_row_as_documented() {
    let e = evaluated();
    assert!(e.code.is_some(), "{}", e.stderr);
    println!("{}", e.stdout);
    let rows: Vec<&Row> = e.cases.iter().filter(|r| r["case"] != "5").collect();
    for case in ["1", "2", "3", "4"] {
        let loops: Vec<&str> = rows
            .iter()
            .filter(|r| r["case"] == case)
            .map(|r| r["lp"].as_str())
            .collect();
        let mut expected = vec!["speed", "depth", "heading"];
        if case == "1" || case == "2" {
            expected.insert(1, "speed to the limit");
        }
        assert_eq!(loops, expected, "case {case}'s rows");
    }
    let mut n_met = 0;
    for r in &rows {
        let (nominal, tuned) = (num(r, "nominal_ise"), num(r, "tuned_ise"));
        let verdict = &r["verdict"];
        if r["lp"] == "speed to the limit" {
            assert!(verdict.starts_with("shown"), "{r:?}");
            continue;
        }
        let expected = if !met(nominal, tuned) {
            "MISSED"
        } else if nominal <= 0.05 {
            "met; the nominal gains are already adequate here"
        } else {
            "met: auto-tuned closer, within 0.05"
        };
        assert!(
            verdict.starts_with(expected),
            "case {} {}: nISE nominal {nominal:.4}, auto-tuned {tuned:.4}: the verdict should be `{expected}`, it is `{verdict}`",
            r["case"],
            r["lp"]
        );
        n_met += usize::from(met(nominal, tuned));
    }
    // docs/results.md: 12 of 12 met (the two steps to the limit are measurements).
    assert_eq!(n_met, 12, "rows met of 12");
    // Cases 3 and 4: the loop of the weakened fin needs its own gains.
    for (case, lp) in [("3", "depth"), ("4", "heading")] {
        let r = rows
            .iter()
            .find(|r| r["case"] == case && r["lp"] == lp)
            .unwrap();
        assert!(num(r, "nominal_ise") > 0.05, "{r:?}");
        assert!(r["verdict"].starts_with("met: auto-tuned closer"), "{r:?}");
    }
}

/// The adaptive and offline rows of `scenario`'s loop `lp` in case5.csv.
fn case5_pair<'a>(rows: &'a [Row], scenario: &str, lp: &str) -> (&'a Row, &'a Row) {
    let of = |strategy: &str| {
        rows.iter()
            .find(|r| r["scenario"] == scenario && r["lp"] == lp && r["strategy"] == strategy)
            .unwrap_or_else(|| panic!("no row {scenario} {lp} {strategy}"))
    };
    (of("adaptive"), of("offline, before the change"))
}

/// The printed verdict of the case-5 finding of `scenario` whose claim contains `claim`.
fn case5_verdict(stdout: &str, scenario: &str, claim: &str) -> Option<bool> {
    let line = stdout
        .lines()
        .find(|l| l.contains(&format!("case 5, {scenario} (")) && l.contains(claim))?;
    Some(line.starts_with("- **holds**"))
}

/// Case 5's verdicts compare the adaptive gains with the offline ones from before the change
/// (the nominal ones are beaten even by an adapter that never applies an update): computed
/// here from case5.csv, each must be the one evaluate prints, and its exit code must say
/// whether all held; and the adapter meets every claim of both scenarios. The figures are
/// printed and reported in docs/results.md.
#[test]
fn case_5_verdicts_compare_the_adaptive_gains_with_the_offline_ones() {
    let e = evaluated();
    assert!(e.code.is_some(), "{}", e.stderr);
    assert_eq!(
        e.case5.len(),
        18,
        "two scenarios × three loops × three strategies"
    );
    let mut all_hold = true;
    for scenario in ["case5-payload-release", "case5-fin-loss"] {
        let (mut near, mut closer, mut steady) = (true, true, true);
        let (mut changed, mut untouched) = (0, 0);
        for lp in ["speed", "depth", "heading"] {
            let (a, o) = case5_pair(&e.case5, scenario, lp);
            let (an, on) = (num(a, "nise"), num(o, "nise"));
            let (updates, drift) = (num(a, "updates_applied"), num(a, "gain_drift_pct"));
            println!(
                "{scenario} {lp}: nISE offline {on:.4}, adaptive {an:.4}, {updates} updates, gains {drift:.1} % from the offline ones (change acts on it: {})",
                a["changed"]
            );
            // Within 10 % or 0.0005 nISE of the offline gains, in every loop.
            near &= an <= on + (0.1 * on).max(0.0005);
            if a["changed"] == "true" {
                changed += 1;
                closer &= an < on && updates >= 1.0;
            } else {
                untouched += 1;
                steady &= drift <= 5.0;
            }
            let nominal = e.case5.iter().find(|r| {
                r["scenario"] == scenario && r["lp"] == lp && r["strategy"] == "fixed nominal"
            });
            assert!(
                num(nominal.unwrap(), "nise") > an,
                "{scenario} {lp}: nominal"
            );
        }
        assert!(changed > 0, "{scenario}: the change acts on some loop");
        let printed = |claim: &str| {
            case5_verdict(&e.stdout, scenario, claim)
                .unwrap_or_else(|| panic!("{scenario}: no finding `{claim}`:\n{}", e.stdout))
        };
        assert_eq!(
            printed("in every loop"),
            near,
            "{scenario}: near the offline gains"
        );
        assert_eq!(
            printed("the change acts on"),
            closer,
            "{scenario}: closer where it acts"
        );
        if untouched > 0 {
            assert_eq!(
                printed("does not touch"),
                steady,
                "{scenario}: no drift elsewhere"
            );
        } else {
            assert!(case5_verdict(&e.stdout, scenario, "does not touch").is_none());
        }
        all_hold &= near && closer && (untouched == 0 || steady);
        // The adapter meets them (docs/results.md): 1 of the 5 claims held before it adapted
        // around the design point.
        assert!(
            near && closer && (untouched == 0 || steady),
            "{scenario}: near {near}, closer {closer}, no drift {steady}"
        );
    }
    let laws_hold = !e
        .stdout
        .lines()
        .any(|l| l.starts_with("- **DOES NOT HOLD**") && !l.contains("case 5,"));
    let rows_met = e.cases.iter().all(|r| {
        !r["verdict"].starts_with("MISSED") && !r["verdict"].starts_with("no tuned gains")
    });
    let expected = if all_hold && laws_hold && rows_met {
        0
    } else {
        2
    };
    assert_eq!(e.code, Some(expected), "evaluate's exit code\n{}", e.stdout);
}

/// Case 5's adapter redesigns to the spec that designed the offline gains it starts from
/// (evaluate's, written beside the log), not the default one: each adaptive log's `adaptive`
/// metadata names that file and holds its TOML.
#[test]
fn case_5_adapts_to_the_spec_of_the_offline_design() {
    let e = evaluated();
    for scenario in ["case5-payload-release", "case5-fin-loss"] {
        let log = e.dir.join(format!("{scenario}.adaptive.mcap"));
        let meta = lolo_id::log::reader::McapLog::open(&log)
            .unwrap_or_else(|err| panic!("{}: {err}", log.display()))
            .metadata()
            .unwrap();
        let adaptive = &meta.iter().find(|(n, _)| n == "adaptive").unwrap().1;
        let file = e.dir.join(format!("{scenario}.spec.toml"));
        assert_eq!(adaptive["spec"], file.display().to_string(), "{scenario}");
        let flown: toml::Value = toml::from_str(&adaptive["spec_toml"]).unwrap();
        let written: toml::Value =
            toml::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        assert_eq!(flown, written, "{scenario}");
    }
}
