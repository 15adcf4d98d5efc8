//! Opening and reading whole logs: indexed and linear, damaged and cut short.

use super::*;
use crate::log::cdr::CdrWriter;
use crate::log::schemas::schema_text;

/// A small MCAP in memory: two topics, one of them with a foreign encoding.
fn sample(indexed: bool, crcs: bool) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    let opts = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(None)
        .calculate_chunk_crcs(crcs);
    let opts = if indexed {
        opts
    } else {
        opts.emit_summary_records(false).emit_statistics(false)
    };
    let mut w = opts.create(&mut buf).unwrap();
    let text = schema_text("smarc_msgs/msg/ThrusterRPM").unwrap();
    let sid = w
        .add_schema("smarc_msgs/msg/ThrusterRPM", "ros2msg", text.as_bytes())
        .unwrap();
    let rpm = w
        .add_channel(sid, "/rpm", "cdr", &Default::default())
        .unwrap();
    let json = w
        .add_channel(0, "/json", "json", &Default::default())
        .unwrap();
    for k in 0..3 {
        let mut c = CdrWriter::new();
        c.i32(100 * k);
        let header = mcap::records::MessageHeader {
            channel_id: rpm,
            sequence: k as u32,
            log_time: 10 + k as u64,
            publish_time: 10 + k as u64,
        };
        w.write_to_known_channel(&header, &c.into_bytes()).unwrap();
    }
    let header = mcap::records::MessageHeader {
        channel_id: json,
        sequence: 0,
        log_time: 20,
        publish_time: 20,
    };
    w.write_to_known_channel(&header, b"{}").unwrap();
    let map = BTreeMap::from([("k".to_string(), "v".to_string())]);
    w.write_metadata(&mcap::records::Metadata {
        name: "scenario".into(),
        metadata: map,
    })
    .unwrap();
    w.finish().unwrap();
    drop(w);
    buf.into_inner()
}

#[test]
fn topics_filters_and_encoding_errors() {
    for (indexed, ignore_summary) in [(true, false), (false, false), (true, true)] {
        let log = McapLog::from_bytes_with(
            "mem.mcap",
            sample(indexed, true),
            OpenOptions { ignore_summary },
        )
        .unwrap();
        let case = format!("indexed {indexed}, ignore_summary {ignore_summary}");
        assert_eq!(log.is_indexed(), indexed && !ignore_summary, "{case}");
        let topics: Vec<_> = log
            .topics()
            .iter()
            .map(|t| (t.name.as_str(), t.type_name.as_str(), t.count))
            .collect();
        assert_eq!(
            topics,
            [("/rpm", "smarc_msgs/msg/ThrusterRPM", 3), ("/json", "", 1)],
            "{case}"
        );
        assert_eq!(log.log_time_range(), Some((10, 20)), "{case}");

        let rpm: Vec<_> = log
            .messages(Some(&["/rpm"]))
            .map(|m| m.map(|m| (m.log_time, m.value.get("rpm").and_then(Value::as_i64))))
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(rpm, [(10, Some(0)), (11, Some(100)), (12, Some(200))]);
        let some: Vec<_> = log
            .raw_messages_in(Some(&["/rpm"]), Some((11, 12)))
            .map(|m| m.unwrap().log_time)
            .collect();
        assert_eq!(some, [11], "{case}");
        assert_eq!(log.raw_messages_in(None, Some((12, 12))).count(), 0);
        let e = log
            .raw_messages_in(None, Some((12, 11)))
            .next()
            .unwrap()
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "mem.mcap: the time range 12..11 ns ends before it starts"
        );

        let all: Vec<_> = log.messages(None).collect();
        assert_eq!(all.len(), 4);
        let e = all[3].as_ref().unwrap_err().to_string();
        assert_eq!(
            e,
            "mem.mcap: topic /json: message encoding is `json`, expected `cdr`"
        );
        let e = log
            .messages(Some(&["/rmp"]))
            .next()
            .unwrap()
            .unwrap_err()
            .to_string();
        assert_eq!(e, "mem.mcap: no topic /rmp; the log has /rpm, /json");
        assert!(log.schema("/rpm").is_ok());
        let meta = log.metadata().unwrap();
        assert_eq!(
            meta,
            [(
                "scenario".to_string(),
                BTreeMap::from([("k".to_string(), "v".to_string())])
            )]
        );
        let quiet: &[&str] = if indexed {
            &[]
        } else {
            &["no summary section (the writer wrote none): the file was read linearly"]
        };
        assert_eq!(log.warnings(), quiet, "{case}");
    }
}

#[test]
fn bad_files_name_the_file() {
    let e = McapLog::open("/nonexistent/x.mcap")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("/nonexistent/x.mcap: "), "{e}");
    let e = McapLog::from_bytes("junk.mcap", b"not an mcap file".to_vec())
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "junk.mcap: not an MCAP file: it starts with `not an mcap file`, not the MCAP magic 89 4D 43 41 50 30 0D 0A"
    );
    let e = McapLog::from_bytes("e.mcap", Vec::new())
        .unwrap_err()
        .to_string();
    assert_eq!(e, "e.mcap: the file is empty (0 bytes): not an MCAP log");
    let e = McapLog::from_bytes("t.mcap", b"\x89MC".to_vec())
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("t.mcap: only 3 bytes: too short"), "{e}");
    let e = McapLog::from_bytes("b.bag", b"#ROSBAG V2.0\n....".to_vec())
        .unwrap_err()
        .to_string();
    assert!(e.contains("ROS 1 bag"), "{e}");
    // A payload that does not match its schema (in a chunk without CRC, so that it is
    // read): the error has file, topic, time, field.
    let mut data = sample(true, false);
    let at = data
        .windows(8)
        .position(|w| w == [0, 1, 0, 0, 100, 0, 0, 0])
        .unwrap();
    data[at] = 9;
    let log = McapLog::from_bytes("bad.mcap", data).unwrap();
    let e = log
        .messages(None)
        .find_map(Result::err)
        .unwrap()
        .to_string();
    assert_eq!(
        e,
        "bad.mcap: topic /rpm, message at log time 11 ns: decoding smarc_msgs/msg/ThrusterRPM: \
         field `(CDR header)` at byte 0: unsupported encapsulation 09 01: only plain CDR, 00 01 (little endian) or 00 00 (big endian)"
    );
}

#[test]
fn a_chunk_with_a_wrong_crc_is_skipped_with_a_warning() {
    let mut data = sample(true, true);
    let at = data
        .windows(8)
        .position(|w| w == [0, 1, 0, 0, 100, 0, 0, 0])
        .unwrap();
    data[at] = 9;
    for ignore_summary in [false, true] {
        let opts = OpenOptions { ignore_summary };
        match McapLog::from_bytes_with("crc.mcap", data.clone(), opts) {
            Ok(log) => {
                assert_eq!(log.raw_messages(None).count(), 0);
                let w = log.warnings();
                assert_eq!(w.len(), 1, "{w:?}");
                assert!(w[0].starts_with("the chunk at byte "), "{w:?}");
                assert!(w[0].contains("its CRC does not match"), "{w:?}");
            }
            // Read linearly, the only chunk is lost: nothing is left to read.
            Err(e) => {
                assert!(ignore_summary);
                let e = e.to_string();
                assert!(
                    e.starts_with("crc.mcap: the chunk at byte ")
                        && e.ends_with("; no message could be recovered"),
                    "{e}"
                );
            }
        }
    }
}

/// Chunks that overlap in log time come out merged, ties in file order.
#[test]
fn overlapping_chunks_are_merged() {
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(&mut buf)
        .unwrap();
    let text = schema_text("std_msgs/msg/Float64").unwrap();
    let sid = w
        .add_schema("std_msgs/msg/Float64", "ros2msg", text.as_bytes())
        .unwrap();
    let a = w
        .add_channel(sid, "/a", "cdr", &Default::default())
        .unwrap();
    let b = w
        .add_channel(sid, "/b", "cdr", &Default::default())
        .unwrap();
    let chunks: [&[(u16, u64)]; 3] = [
        &[(a, 0), (a, 10), (a, 20), (a, 30)],
        &[(b, 5), (b, 10), (b, 25)],
        &[(a, 40), (b, 31), (a, 35)],
    ];
    for chunk in chunks {
        for &(ch, t) in chunk {
            let mut c = CdrWriter::new();
            c.f64(t as f64 + if ch == a { 0.0 } else { 0.5 });
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 0,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &c.into_bytes()).unwrap();
        }
        w.flush().unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let data = buf.into_inner();
    for ignore_summary in [false, true] {
        let log = McapLog::from_bytes_with("o.mcap", data.clone(), OpenOptions { ignore_summary })
            .unwrap();
        assert_eq!(log.is_indexed(), !ignore_summary);
        let got: Vec<f64> = log
            .messages(None)
            .map(|m| {
                m.unwrap()
                    .value
                    .get("data")
                    .and_then(Value::as_f64)
                    .unwrap()
            })
            .collect();
        assert_eq!(
            got,
            [0.0, 5.5, 10.0, 10.5, 20.0, 25.5, 30.0, 31.5, 35.0, 40.0],
            "ignore_summary {ignore_summary}"
        );
        let b_only: Vec<u64> = log
            .raw_messages_in(Some(&["/b"]), Some((10, 31)))
            .map(|m| m.unwrap().log_time)
            .collect();
        assert_eq!(b_only, [10, 25]);
        assert!(log.warnings().is_empty());
    }
}

/// Messages written outside chunks (allowed by MCAP) are read too, in log-time order.
#[test]
fn unchunked_files_are_read() {
    for summary in [true, false] {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .use_chunks(false)
            .emit_summary_records(summary)
            .create(&mut buf)
            .unwrap();
        let text = schema_text("std_msgs/msg/Float64").unwrap();
        let sid = w
            .add_schema("std_msgs/msg/Float64", "ros2msg", text.as_bytes())
            .unwrap();
        let a = w
            .add_channel(sid, "/a", "cdr", &Default::default())
            .unwrap();
        for t in [3u64, 1, 2] {
            let mut c = CdrWriter::new();
            c.f64(t as f64);
            let header = mcap::records::MessageHeader {
                channel_id: a,
                sequence: 0,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &c.into_bytes()).unwrap();
        }
        w.finish().unwrap();
        drop(w);
        let log = McapLog::from_bytes("u.mcap", buf.into_inner()).unwrap();
        assert!(!log.is_indexed());
        assert_eq!(log.topic("/a").unwrap().count, 3);
        let mut it = log.raw_messages(None);
        let times: Vec<u64> = it.by_ref().map(|m| m.unwrap().log_time).collect();
        assert_eq!(times, [1, 2, 3], "summary {summary}");
        assert_eq!(it.out_of_order(), [("/a".to_string(), 2)]);
    }
}

#[test]
fn truncation_keeps_the_complete_chunks() {
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(&mut buf)
        .unwrap();
    let text = schema_text("std_msgs/msg/Float64").unwrap();
    let sid = w
        .add_schema("std_msgs/msg/Float64", "ros2msg", text.as_bytes())
        .unwrap();
    let a = w
        .add_channel(sid, "/a", "cdr", &Default::default())
        .unwrap();
    for t in 0..30u64 {
        let mut c = CdrWriter::new();
        c.f64(t as f64);
        let header = mcap::records::MessageHeader {
            channel_id: a,
            sequence: 0,
            log_time: t * 1_000_000_000,
            publish_time: 0,
        };
        w.write_to_known_channel(&header, &c.into_bytes()).unwrap();
        if t % 10 == 9 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap();
    drop(w);
    let data = buf.into_inner();
    let full = McapLog::from_bytes("f.mcap", data.clone()).unwrap();
    let third = full.blocks.iter().map(|b| b.offset).max().unwrap();
    let cut = third + 30;
    let log = McapLog::from_bytes("cut.mcap", data[..cut].to_vec()).unwrap();
    assert!(!log.is_indexed());
    assert_eq!(log.raw_messages(None).count(), 20);
    assert_eq!(log.topic("/a").unwrap().count, 20);
    let w = log.warnings();
    assert_eq!(
        w,
        [
            "no summary section: the file was read linearly (was the recording interrupted?)"
                .to_string(),
            format!(
                "the file is truncated at byte {third} of {cut}: the last 30 bytes (an incomplete chunk) were dropped; \
                 messages up to log time 19.000000000 s (19.0 s after the first) were recovered"
            )
        ]
    );
}

/// An MCAP of `/rpm` messages at the log times `chunks` (one chunk each, in that order),
/// indexed, with or without the statistics record.
fn chunked(chunks: &[&[u64]], statistics: bool) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    let opts = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(None)
        .emit_statistics(statistics);
    let mut w = opts.create(&mut buf).unwrap();
    let text = schema_text("smarc_msgs/msg/ThrusterRPM").unwrap();
    let sid = w
        .add_schema("smarc_msgs/msg/ThrusterRPM", "ros2msg", text.as_bytes())
        .unwrap();
    let rpm = w
        .add_channel(sid, "/rpm", "cdr", &Default::default())
        .unwrap();
    for (k, times) in chunks.iter().enumerate() {
        for &t in times.iter() {
            let mut c = CdrWriter::new();
            c.i32(t as i32);
            let header = mcap::records::MessageHeader {
                channel_id: rpm,
                sequence: k as u32,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &c.into_bytes()).unwrap();
        }
        w.flush().unwrap();
    }
    w.finish().unwrap();
    drop(w);
    buf.into_inner()
}

#[test]
fn the_file_order_walk_gives_the_messages_as_stored_and_reads_sort_them() {
    // Chunks out of log-time order, and a message stored after a later one inside a chunk.
    let stored: [&[u64]; 3] = [&[50, 60], &[10, 30, 20], &[70]];
    for ignore_summary in [false, true] {
        let log = McapLog::from_bytes_with(
            "mem.mcap",
            chunked(&stored, true),
            OpenOptions { ignore_summary },
        )
        .unwrap();
        let mut walked = Vec::new();
        let skipped = log.walk_file_order(&mut |m| {
            assert_eq!((m.topic, m.log_time), ("/rpm", m.publish_time));
            walked.push(m.log_time);
        });
        assert_eq!(skipped, 0);
        assert_eq!(
            walked,
            [50, 60, 10, 30, 20, 70],
            "ignore_summary {ignore_summary}"
        );
        let read: Vec<u64> = log
            .raw_messages(None)
            .map(|m| m.unwrap().log_time)
            .collect();
        assert_eq!(read, [10, 20, 30, 50, 60, 70]);
    }
}

#[test]
fn blocks_of_the_same_channels_share_one_channel_list_and_counts_come_from_the_message_indexes() {
    // Without the statistics record the counts come from the message indexes that follow
    // each chunk; the chunks' channel lists and compression names are kept once.
    let chunks: Vec<Vec<u64>> = (0..50).map(|k| vec![10 * k, 10 * k + 1]).collect();
    let refs: Vec<&[u64]> = chunks.iter().map(|c| c.as_slice()).collect();
    for statistics in [true, false] {
        let log = McapLog::from_bytes("mem.mcap", chunked(&refs, statistics)).unwrap();
        assert!(log.is_indexed());
        assert_eq!(
            log.topic("/rpm").map(|t| t.count),
            Some(100),
            "statistics {statistics}"
        );
        assert_eq!(log.blocks.len(), 50);
        let first = log.blocks[0].channels.clone().unwrap();
        assert_eq!(first.len(), 1, "one channel");
        assert!(log
            .blocks
            .iter()
            .all(|b| b.channels.as_ref().is_some_and(|c| Arc::ptr_eq(c, &first))));
        let name = log.blocks[0].indexed.as_ref().unwrap().compression.clone();
        assert!(log
            .blocks
            .iter()
            .all(|b| Arc::ptr_eq(&b.indexed.as_ref().unwrap().compression, &name)));
    }
}

#[test]
fn a_block_is_a_fixed_size_entry() {
    // What the reader keeps of a chunk: its place, log times, sizes and the shared channel
    // list and compression name (two pointers), nothing on the heap of its own. 88 bytes on
    // 64-bit targets; 1.6 KB a chunk was measured before, with a list of its own.
    assert!(
        std::mem::size_of::<Block>() <= 88,
        "{}",
        std::mem::size_of::<Block>()
    );
}
