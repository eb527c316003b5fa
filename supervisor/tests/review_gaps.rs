//! `review` names the gaps of a recording (ticks missing from it that the supervisor did not
//! skip) instead of taking them for deadline misses or skipped ticks (issue #12, point 3). The
//! gaps are made by copying a real lock-step recording with some ticks' messages left out.

use serde_json::{json, Value};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::supervisor;

const TICK_NS: u64 = 1_000_000;

/// One real lock-step run of 1 s (ticks 0..=999, no misses, no skips), made once.
fn base() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = common::tmp("review-gaps", "base");
        let (code, out, err) = supervisor(&[
            "run",
            "joint-nominal",
            "--mode",
            "lockstep",
            "--duration",
            "1",
            "--no-plots",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{out}\n{err}");
        let s = common::summary(&dir);
        assert_eq!(s["timing"]["deadline_misses"], 0, "{s}");
        assert_eq!(s["timing"]["skipped_ticks"], 0, "{s}");
        dir
    })
}

/// What to do with one message of the source file.
enum Edit {
    Keep,
    Drop,
    Replace(Vec<u8>),
}

/// Copy `src` to `dst` with every schema, channel and metadata record, each message through
/// `edit(topic, tick, payload)`, and `extra` messages `(topic, tick, payload)` added.
fn copy(
    src: &Path,
    dst: &Path,
    mut edit: impl FnMut(&str, u64, &Value) -> Edit,
    extra: &[(&str, u64, Value)],
) {
    let bytes = std::fs::read(src).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a complete file");
    let file = std::fs::File::create(dst).unwrap();
    let mut w = mcap::Writer::new(BufWriter::new(file)).unwrap();
    let mut ids = BTreeMap::new();
    let mut by_topic = BTreeMap::new();
    let mut channels: Vec<_> = summary.channels.values().collect();
    channels.sort_by_key(|c| c.id);
    for c in channels {
        let schema = c.schema.as_ref().expect("every channel has a schema");
        let sid = w
            .add_schema(&schema.name, &schema.encoding, &schema.data)
            .unwrap();
        let id = w
            .add_channel(sid, &c.topic, &c.message_encoding, &c.metadata)
            .unwrap();
        ids.insert(c.id, id);
        by_topic.insert(c.topic.clone(), id);
    }
    let put = |w: &mut mcap::Writer<_>, channel_id, seq, log_time, publish_time, data: &[u8]| {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: seq,
            log_time,
            publish_time,
        };
        w.write_to_known_channel(&header, data).unwrap();
    };
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let tick = m.log_time / TICK_NS;
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        let data: Cow<[u8]> = match edit(&m.channel.topic, tick, &v) {
            Edit::Keep => m.data.clone(),
            Edit::Drop => continue,
            Edit::Replace(d) => Cow::Owned(d),
        };
        put(
            &mut w,
            ids[&m.channel.id],
            m.sequence,
            m.log_time,
            m.publish_time,
            &data,
        );
    }
    for (topic, tick, v) in extra {
        let data = serde_json::to_vec(v).unwrap();
        put(
            &mut w,
            by_topic[*topic],
            *tick as u32,
            tick * TICK_NS,
            0,
            &data,
        );
    }
    for r in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = r.unwrap() {
            w.write_metadata(&m).unwrap();
        }
    }
    w.finish().unwrap();
}

/// A `/log` message as the writer makes it.
fn log_line(tick: u64, level: u8, text: &str) -> Value {
    json!({
        "timestamp": {"sec": tick / 1000, "nsec": (tick % 1000) * TICK_NS},
        "level": level,
        "message": text,
        "name": "puma-supervisor",
        "file": "",
        "line": 0,
    })
}

/// Review `file` into `dir`: stdout, review.json, report.md.
fn review(file: &Path, dir: &Path) -> (String, Value, String) {
    let (code, out, err) = supervisor(&[
        "review",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    let j =
        serde_json::from_str(&std::fs::read_to_string(dir.join("review.json")).unwrap()).unwrap();
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    (out, j, report)
}

fn gaps(review: &Value) -> Vec<(u64, u64)> {
    review["recording_gaps"]
        .as_array()
        .expect("review.json lists recording_gaps")
        .iter()
        .map(|g| {
            (
                g["first_tick"].as_u64().unwrap(),
                g["ticks"].as_u64().unwrap(),
            )
        })
        .collect()
}

fn counts(review: &Value) -> (u64, u64) {
    let t = &review["timing"];
    (
        t["deadline_misses"].as_u64().unwrap(),
        t["skipped_ticks"].as_u64().unwrap(),
    )
}

#[test]
fn a_complete_recording_reviews_with_no_gaps() {
    let dir = base();
    let (out, r, report) = review(&dir.join("run.mcap"), &dir.join("review-complete"));
    assert_eq!(gaps(&r), []);
    assert_eq!(counts(&r), (0, 0));
    assert_eq!(r["timing"]["undecided_ticks"], 0);
    assert_eq!(r["ticks"], 1000);
    assert!(!out.contains("recording gap"), "{out}");
    assert!(report.contains("## Recording gaps\n\nNone"), "{report}");
}

#[test]
fn ticks_missing_from_the_recording_are_named_as_gaps_not_misses_or_skips() {
    let dir = base();
    let cut = dir.join("cut.mcap");
    let warning = "recording incomplete: 68 record(s) dropped because the writer fell behind, between ticks 300 and 500 (t = 0.300 s to 0.500 s)";
    copy(
        &dir.join("run.mcap"),
        &cut,
        |topic, tick, _| match (topic, tick) {
            // Every message of ticks 300..=310, the state only of tick 500, and the last ten
            // ticks of the (completed) run.
            (_, 300..=310) if topic != "/log" => Edit::Drop,
            ("/joint_states", 500) => Edit::Drop,
            (_, 990..=999) if topic != "/log" => Edit::Drop,
            _ => Edit::Keep,
        },
        &[("/log", 500, log_line(500, 3, warning))],
    );
    let (out, r, report) = review(&cut, &dir.join("review-cut"));
    assert_eq!(gaps(&r), [(300, 11), (500, 1), (990, 10)], "{out}");
    assert_eq!(r["recording_gaps"][0]["t_s"], 0.3);
    assert_eq!(counts(&r), (0, 0), "the run had no misses and no skips");
    assert_eq!(r["ticks"], 1000 - 22);
    for line in [
        "recording gap: 11 ticks from tick 300 (t = 0.300 s)",
        "recording gap: 1 tick from tick 500 (t = 0.500 s)",
        "recording gap: 10 ticks from tick 990 (t = 0.990 s)",
    ] {
        assert!(out.contains(line), "{line} not in:\n{out}");
        assert!(report.contains(line), "{line} not in:\n{report}");
    }
    assert!(out.contains(warning), "{out}");
    assert!(out.contains("0 deadline misses, 0 skipped ticks"), "{out}");
    assert!(report.contains(warning), "{report}");
}

#[test]
fn supervisor_skips_and_unanswered_ticks_are_told_apart_from_gaps() {
    let dir = base();
    let cut = dir.join("skips.mcap");
    // - 600..=602: skipped by the supervisor (its /log line and the /timing row after them).
    // - 700..=704: the row of 705 says 2 skipped and 3 lost on the way, with no /log line for
    //   the skip (cut out): the skipped ones are right before 705. Records of ticks 690..=702
    //   were dropped, so 701's logged miss does not make it an unanswered tick: still a gap.
    // - 800, 801: logged deadline misses, no record of theirs dropped: the plant never
    //   answered them (no state ever existed), not a gap, although the row of 802 counts them
    //   as lost (its writer had seen records dropped before).
    // - 900: the row of 901 says the plant never answered 1 tick (the writer saw no loss).
    let miss = |k: u64| {
        (
            "/log",
            k,
            log_line(
                k,
                3,
                &format!("deadline miss: voltage {k} did not reach the plant before the next release (1 in a row); the last voltage is held"),
            ),
        )
    };
    copy(
        &dir.join("run.mcap"),
        &cut,
        |topic, tick, v| match (topic, tick) {
            (_, 600..=602 | 700..=704 | 800..=801 | 900) if topic != "/log" => Edit::Drop,
            ("/timing", 603 | 705 | 802 | 901) => {
                let mut v = v.clone();
                let (skipped, gap, unanswered) = match tick {
                    603 => (3, 0, 0),
                    705 => (2, 3, 0),
                    802 => (0, 2, 0),
                    _ => (0, 0, 1),
                };
                v["skipped_ticks"] = json!(skipped);
                v["recording_gap_ticks"] = json!(gap);
                v["unanswered_ticks"] = json!(unanswered);
                Edit::Replace(serde_json::to_vec(&v).unwrap())
            }
            _ => Edit::Keep,
        },
        &[
            (
                "/log",
                600,
                log_line(
                    600,
                    3,
                    "release more than a period late: 3 tick(s) skipped from tick 600",
                ),
            ),
            miss(701),
            miss(800),
            miss(801),
            (
                "/log",
                702,
                log_line(702, 3, "recording incomplete: 40 record(s) dropped because the writer fell behind, between ticks 690 and 702 (t = 0.690 s to 0.702 s)"),
            ),
        ],
    );
    let (out, r, report) = review(&cut, &dir.join("review-skips"));
    assert_eq!(gaps(&r), [(700, 3)], "{out}");
    assert_eq!(
        counts(&r),
        (3, 5),
        "misses 701, 800, 801; skips 600..=602, 703, 704: {out}"
    );
    assert_eq!(r["timing"]["unanswered_ticks"], 3, "800, 801, 900: {out}");
    assert!(
        out.contains("3 released tick(s) the plant never answered"),
        "{out}"
    );
    assert!(
        report.contains("Not gaps: 3 released tick(s) the plant never answered"),
        "{report}"
    );
}

#[test]
fn an_older_recording_with_gaps_is_not_reviewed_as_misses_and_skips() {
    // What the writer did before `recording_gap_ticks`: `skipped_ticks` was the distance to
    // the tick written before, and the tick before a gap was decided with the state after it
    // (a miss). The review of such a file had "1 deadline miss, 11 skipped ticks".
    let dir = base();
    let cut = dir.join("older.mcap");
    copy(
        &dir.join("run.mcap"),
        &cut,
        |topic, tick, v| match (topic, tick) {
            (_, 300..=310) if topic != "/log" => Edit::Drop,
            ("/timing", _) => {
                let mut v = v.clone();
                let o = v.as_object_mut().unwrap();
                o.remove("recording_gap_ticks");
                o.remove("unanswered_ticks");
                o.remove("miss_undecided");
                if tick == 299 {
                    o.insert("miss".into(), json!(true));
                }
                if tick == 311 {
                    o.insert("skipped_ticks".into(), json!(11));
                }
                Edit::Replace(serde_json::to_vec(&v).unwrap())
            }
            _ => Edit::Keep,
        },
        &[],
    );
    let (out, r, _) = review(&cut, &dir.join("review-older"));
    assert_eq!(gaps(&r), [(300, 11)], "{out}");
    assert_eq!(counts(&r), (0, 0), "{out}");
}
