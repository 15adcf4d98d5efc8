//! A log that declares no limits: `fit` finds them from the data (the largest commands, the
//! fin rate identified from the fin feedback) and says they are guesses, on the terminal and
//! in gains.json.

use std::collections::BTreeMap;
use std::path::Path;

use lolo_id::log::reader::McapLog;

use crate::common::{run, shipped_log, tmp};

/// Copies the log `src` to `dst` without its metadata record `name`: every message, on
/// channels of the same topics and schemas, and the other metadata records.
fn without_metadata(src: &Path, dst: &Path, name: &str) {
    let data = std::fs::read(src).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(dst).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(file)
        .unwrap();
    let (mut channels, mut schemas) = (BTreeMap::new(), BTreeMap::new());
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        let ch = &m.channel;
        let cid = *channels.entry(ch.id).or_insert_with(|| {
            let sid = ch.schema.as_ref().map_or(0, |s| {
                *schemas
                    .entry(s.id)
                    .or_insert_with(|| w.add_schema(&s.name, &s.encoding, &s.data).unwrap())
            });
            w.add_channel(sid, &ch.topic, &ch.message_encoding, &ch.metadata)
                .unwrap()
        });
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    for (n, metadata) in McapLog::open(src).unwrap().metadata().unwrap() {
        if n != name {
            w.write_metadata(&mcap::records::Metadata { name: n, metadata })
                .unwrap();
        }
    }
    w.finish().unwrap();
}

/// The value of `key = V unit` in `text`, after the first occurrence of `key = `.
fn value_after(text: &str, key: &str) -> f64 {
    let at = text
        .find(&format!("{key} = "))
        .unwrap_or_else(|| panic!("no {key} in {text}"));
    text[at + key.len() + 3..]
        .split_whitespace()
        .next()
        .and_then(|v| v.trim_end_matches([',', ':']).parse().ok())
        .unwrap_or_else(|| panic!("no number after {key} in {text}"))
}

#[test]
fn limits_not_declared_are_found_from_the_data_and_labelled_as_guesses() {
    let dir = tmp("undeclared-limits");
    let log = dir.join("run.mcap");
    without_metadata(&shipped_log(), &log, "limits");
    // The truth: what the simulator declared in the shipped log.
    let shipped = McapLog::open(shipped_log()).unwrap().metadata().unwrap();
    let truth = &shipped.iter().find(|(n, _)| n == "limits").unwrap().1;
    let truth_of = |k: &str| -> f64 { truth[k].parse().unwrap() };
    let meta = McapLog::open(&log).unwrap().metadata().unwrap();
    assert!(meta.iter().all(|(n, _)| n != "limits"), "{meta:?}");

    let out = dir.join("run.fit");
    let (ok, stdout, stderr) = run(&[
        "fit",
        log.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(ok, "{stdout}\n{stderr}");
    let limits_line = stdout
        .lines()
        .find(|l| l.starts_with("limits: "))
        .unwrap_or_else(|| panic!("no limits line:\n{stdout}"));
    println!("{limits_line}");
    let warnings: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("warning: limit "))
        .collect();
    println!("{}", warnings.join("\n"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("gains.json")).unwrap()).unwrap();
    let guessed: Vec<String> = json["plants"]["limits"]["guessed"]
        .as_array()
        .unwrap_or_else(|| panic!("no plants.limits.guessed in gains.json"))
        .iter()
        .map(|g| g.as_str().unwrap().to_string())
        .collect();
    for (key, how) in [
        ("max_rpm", "the largest propeller command in the log"),
        ("fin_limit_deg", "the largest fin command in the log"),
        ("fin_rate_deg_s", "identified from the fin feedback"),
    ] {
        let printed = warnings
            .iter()
            .find(|w| w.contains(&format!("limit {key} = ")));
        let printed =
            printed.unwrap_or_else(|| panic!("{key} is not said to be a guess:\n{stdout}"));
        assert!(
            printed.contains(how) && printed.contains("no limit declared"),
            "{printed}"
        );
        assert!(
            guessed
                .iter()
                .any(|g| g.starts_with(&format!("{key} = ")) && g.contains(how)),
            "{key} is not among gains.json's guesses: {guessed:?}"
        );
    }
    // Against the truth (the limits the simulator flew with). The propeller: the largest
    // command the plan gives, at most the limit (the speed loop clamps at it) and within 5 %
    // of it (961 of 1000 RPM measured). The fins: the largest fin command, within 1 % of the
    // limit (the maneuvers' steps reach it; 19.996 of 20° measured). The fin rate: identified
    // from the feedback's rate-limited slopes, within 5 % (30.0 of 30 °/s measured).
    let max_rpm = value_after(limits_line, "max_rpm");
    let fin_deg = value_after(limits_line, "fin_limit_deg");
    let rate = value_after(limits_line, "fin_rate_deg_s");
    println!(
        "found: max_rpm {max_rpm} (truth {}), fin_limit_deg {fin_deg} (truth {}), fin_rate_deg_s {rate} (truth {})",
        truth_of("max_rpm"),
        truth_of("fin_limit_deg"),
        truth_of("fin_rate_deg_s")
    );
    let within = |v: f64, truth: f64, share: f64| v <= truth + 1e-9 && v >= (1.0 - share) * truth;
    assert!(
        within(max_rpm, truth_of("max_rpm"), 0.05),
        "max_rpm {max_rpm}"
    );
    assert!(
        within(fin_deg, truth_of("fin_limit_deg"), 0.01),
        "fin_limit_deg {fin_deg}"
    );
    assert!(
        (rate / truth_of("fin_rate_deg_s") - 1.0).abs() < 0.05,
        "fin rate {rate}"
    );
    // gains.json's limits are the ones found (its max_rpm printed to the RPM above).
    let g = &json["plants"]["limits"];
    let json_rpm = g["max_rpm"].as_f64().unwrap_or(f64::NAN);
    assert!((json_rpm - max_rpm).abs() <= 0.5, "{g}");
    let _ = std::fs::remove_dir_all(&dir);
}
