//! Fuzz targets (proptest) for the three places untrusted bytes enter: the CDR decoder (and the
//! field picker), the ros2msg schema parser, and the MCAP reading path. Each must return an
//! error, never panic, loop or allocate without bound. CI runs a few hundred cases each
//! (seconds); run longer by hand with `PROPTEST_CASES=100000 cargo test --release --test fuzz`.
//! Whatever they find is fixed and kept as a regression case below.

use lolo_id::log::cdr::{decode, CdrWriter, FieldPicker};
use lolo_id::log::msgdef::Schema;
use lolo_id::log::reader::McapLog;
use lolo_id::log::schemas::{names, schema_text};
use proptest::prelude::*;

fn schemas() -> Vec<(String, Schema)> {
    names()
        .filter_map(|n| schema_text(n).map(|t| (n.to_string(), t)))
        .map(|(n, t)| {
            let s = Schema::parse(&n, &t).unwrap();
            (n, s)
        })
        .collect()
}

/// A valid Odometry payload, to mutate.
fn odometry() -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.i32(1).u32(2).string("world_ned").string("base_link_frd");
    for i in 0..85 {
        w.f64(i as f64 * 0.5);
    }
    w.into_bytes()
}

/// A small valid MCAP log in memory, to mutate.
fn small_log() -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .create(&mut buf)
            .unwrap();
        let text = schema_text("nav_msgs/msg/Odometry").unwrap();
        let sid = w
            .add_schema("nav_msgs/msg/Odometry", "ros2msg", text.as_bytes())
            .unwrap();
        let ch = w
            .add_channel(sid, "/lolo/dr/odom", "cdr", &Default::default())
            .unwrap();
        let payload = odometry();
        for k in 0..50u64 {
            let h = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k as u32,
                log_time: k * 20_000_000,
                publish_time: k * 20_000_000,
            };
            w.write_to_known_channel(&h, &payload).unwrap();
        }
        w.finish().unwrap();
    }
    buf.into_inner()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn cdr_decoder_never_panics_on_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..600), which in 0usize..64) {
        let all = schemas();
        let (_, s) = &all[which % all.len()];
        let _ = decode(s, &bytes);
    }

    #[test]
    fn cdr_decoder_and_picker_never_panic_on_mutated_payloads(
        flips in proptest::collection::vec((0usize..800, any::<u8>()), 1..12),
        cut in 0usize..800,
    ) {
        let all = schemas();
        let odom = all.iter().find(|(n, _)| n == "nav_msgs/msg/Odometry").map(|(_, s)| s.clone()).unwrap();
        let mut p = odometry();
        for (at, b) in flips {
            let n = p.len();
            p[at % n] = b;
        }
        p.truncate(cut.min(p.len()));
        let _ = decode(&odom, &p);
        let picker = FieldPicker::new(&odom, &["twist.twist.linear.x", "pose.covariance[35]", "header.stamp.sec"]).unwrap();
        let mut out = [0.0; 3];
        let _ = picker.pick(&p, &mut out);
    }

    #[test]
    fn schema_parser_never_panics_on_mutated_text(
        which in 0usize..64,
        edits in proptest::collection::vec((0usize..4000, any::<char>()), 0..8),
        cut in 0usize..4000,
    ) {
        let all: Vec<&'static str> = names().collect();
        let name = all[which % all.len()];
        let mut text: Vec<char> = schema_text(name).unwrap().chars().collect();
        for (at, c) in edits {
            let n = text.len().max(1);
            if at % 3 == 0 {
                text.insert(at % n, c);
            } else if !text.is_empty() {
                text[at % n] = c;
            }
        }
        text.truncate(cut.min(text.len()));
        let s: String = text.into_iter().collect();
        let _ = Schema::parse(name, &s);
    }

    #[test]
    fn mcap_reading_never_panics_on_damaged_files(
        flips in proptest::collection::vec((0usize..100_000, any::<u8>()), 0..16),
        cut in 0usize..100_000,
    ) {
        let mut data = small_log();
        for (at, b) in flips {
            let n = data.len();
            data[at % n] = b;
        }
        data.truncate(cut.min(data.len()));
        // A message record is at least 31 bytes (opcode, length, channel, sequence, two times).
        let bound = data.len() / 31 + 1;
        if let Ok(log) = McapLog::from_bytes("fuzz.mcap", data) {
            let _ = log.metadata();
            for t in log.topics().to_vec() {
                let _ = log.schema(&t.name);
            }
            // Bounded: at most the messages the file's bytes can hold (one more is a defect).
            let n = log.messages(None).take(bound + 1).count();
            prop_assert!(n <= bound, "{} messages from a file that holds at most {}", n, bound);
        }
    }
}

#[test]
fn regression_cases_stay_fixed() {
    // Empty payload, a lone encapsulation header, a huge sequence length.
    let all = schemas();
    let odom = &all
        .iter()
        .find(|(n, _)| n == "nav_msgs/msg/Odometry")
        .unwrap()
        .1;
    assert!(decode(odom, &[]).is_err());
    assert!(decode(odom, &[0, 1, 0, 0]).is_err());
    let mut huge = vec![0u8, 1, 0, 0];
    huge.extend_from_slice(&u32::MAX.to_le_bytes());
    assert!(decode(odom, &huge).is_err());
    assert!(McapLog::from_bytes("empty.mcap", vec![]).is_err());
}
