//! `survey`: logs of the same vehicle are told apart from a changed one.

use crate::common::{run, tmp};

#[test]
fn survey_tells_a_changed_vehicle_from_the_same_one() {
    let dir = tmp("survey");
    let mut logs = Vec::new();
    for (name, scenario, seed) in [
        ("a-nominal", "nominal", "1"),
        ("b-nominal", "nominal", "2"),
        ("c-elevator", "case3-elevator", "1"),
    ] {
        let log = dir.join(format!("{name}.mcap"));
        let (ok, _, err) = run(&[
            "record",
            "--scenario",
            scenario,
            "--seed",
            seed,
            "-o",
            log.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        logs.push(log.display().to_string());
    }
    let out = dir.join("survey");
    let mut args = vec!["survey"];
    args.extend(logs.iter().map(|s| s.as_str()));
    args.extend(["-o", out.to_str().unwrap()]);
    let (ok, stdout, err) = run(&args);
    assert!(ok, "{err}\n{stdout}");
    let changes: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("the vehicle changed"))
        .collect();
    // Two nominal logs with different noise are the same vehicle.
    assert!(
        !changes.iter().any(|l| l.contains("missions 1 and 2")),
        "{stdout}"
    );
    // Halving the elevator's lift halves the pitch authority.
    let authority = changes
        .iter()
        .find(|l| l.contains("missions 2 and 3") && l.contains("pitch authority"))
        .unwrap_or_else(|| panic!("no change of the pitch authority found:\n{stdout}"));
    let pct: f64 = authority
        .split("pitch authority ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.trim_end_matches('%').parse().ok())
        .unwrap();
    assert!((-60.0..-40.0).contains(&pct), "{authority}");
    let csv = std::fs::read_to_string(out.join("survey.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(csv.lines().next().unwrap().contains("pitch.th4.sigma"));
    assert!(out.join("report.rrd").exists() && out.join("survey.md").exists());
    assert!(out.join("03-c-elevator.fit/gains.toml").exists());
    // A mission that is not a log is a clear error, not a panic.
    let (ok, _, err) = run(&["survey", "/nonexistent.mcap"]);
    assert!(!ok && err.contains("no such file"), "{err}");
}
