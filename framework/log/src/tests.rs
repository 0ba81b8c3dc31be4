//! The writer against the spec's layout, and the reader against cut, damaged and
//! foreign files.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::crc32::crc32;
use crate::format::{op, MAGIC};
use crate::{read, read_bytes, repair, Layout, Problem, Repair, RunLog, TickLog, MAX_LOG_BYTES};

/// A test's own folder under the temp directory, removed when the test ends (passing or
/// not: a panic unwinds through the drop), so that no run leaves folders behind.
struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn temp(name: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("fulcrum-log-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Scratch(d)
}

fn layout(measured: bool) -> Layout {
    Layout {
        joints: vec!["d1".into(), "theta4".into()],
        outputs: vec!["suture.drift".into()],
        active_tasks: vec!["suture".into()],
        joint_units: vec!["m".into(), "rad".into()],
        measured,
        scene: "unit".into(),
        ticks: 0,
        dt: 0.01,
        suture: None,
        setup: Default::default(),
    }
}

fn tick(log: &mut RunLog, i: u64, measured: bool) {
    let t = i as f64 * 0.01;
    let q = [t, -t];
    log.tick(&TickLog {
        t,
        tick: i,
        commanded: &q,
        rates: &q,
        measured: measured.then_some(&q[..]),
        gripper: [t, 0.0, 1.0],
        drift: [1e-9 * t, 0.0, 0.0],
        rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        gripper_measured: measured.then_some(([t, 0.0, 1.0], [2e-9, 0.0, 0.0])),
        rotation_measured: measured.then_some([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
        status: "solved",
        active_rows: 3,
        task_active: &[3],
        solve_us: 12.5,
        levels_reached: 1,
        level_residuals: &[0.25],
        outputs: &[1e-9 * t],
        suture: None,
        suture_measured: None,
    })
    .unwrap();
}

/// A log of `ticks` ticks with every kind of message, finished.
fn write_log(path: &Path, ticks: u64, measured: bool) {
    let mut log = RunLog::create(path, layout(measured)).unwrap();
    log.state(0.0, "ENABLED", "").unwrap();
    for i in 0..ticks {
        tick(&mut log, i, measured);
        if i == 3 {
            log.event(0.03, 3, "suture", "weight", "2", true, "2")
                .unwrap();
        }
        if i % 7 == 0 {
            log.input(
                i as f64 * 0.01,
                i,
                &crate::Command {
                    twist: &[0.1, f64::NAN, 0.0, 0.0, 0.0, 1.0],
                    frame: "world",
                    clutch: false,
                    deadman: true,
                    tool: None,
                },
            )
            .unwrap();
        }
    }
    log.fault(ticks as f64 * 0.01, "a test fault").unwrap();
    log.finish().unwrap();
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes(b[at..at + 2].try_into().unwrap())
}
fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}
fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

/// A record found by walking the framing: where it starts, its opcode, where it ends.
#[derive(Clone, Copy, Debug)]
struct Rec {
    at: usize,
    op: u8,
    end: usize,
}

/// The whole records of `b`, walked by their lengths alone, up to the Footer.
fn records(b: &[u8]) -> Vec<Rec> {
    let mut v = Vec::new();
    let mut at = MAGIC.len();
    while at + 9 <= b.len() {
        let end = at + 9 + u64_at(b, at + 1) as usize;
        if end > b.len() {
            break;
        }
        v.push(Rec { at, op: b[at], end });
        if b[at] == op::FOOTER {
            break;
        }
        at = end;
    }
    v
}

/// Checks what the spec asks of a complete file; returns its statistics' message count per
/// channel id.
fn check_complete(b: &[u8]) -> BTreeMap<u16, u64> {
    assert!(b.starts_with(&MAGIC) && b.ends_with(&MAGIC));
    let recs = records(b);
    assert_eq!(recs[0].op, op::HEADER);
    let footer = *recs.last().unwrap();
    assert_eq!(footer.op, op::FOOTER);
    assert_eq!(footer.end + 8, b.len());
    let summary_start = u64_at(b, footer.at + 9) as usize;
    let offsets_start = u64_at(b, footer.at + 17) as usize;
    assert_eq!(
        u32_at(b, footer.at + 25),
        crc32(&b[summary_start..footer.at + 25]),
        "summary_crc"
    );
    let data_end = *recs.iter().find(|r| r.op == op::DATA_END).unwrap();
    assert_eq!(data_end.end, summary_start);
    assert_eq!(
        u32_at(b, data_end.at + 9),
        crc32(&b[..data_end.at]),
        "data_section_crc"
    );
    let data: Vec<Rec> = recs
        .iter()
        .copied()
        .filter(|r| r.end <= data_end.at)
        .collect();
    let summary: Vec<Rec> = recs
        .iter()
        .copied()
        .filter(|r| r.at >= summary_start && r.at < offsets_start)
        .collect();
    let offsets: Vec<Rec> = recs
        .iter()
        .copied()
        .filter(|r| r.at >= offsets_start && r.op == op::SUMMARY_OFFSET)
        .collect();
    // One group per opcode, each named by a Summary Offset.
    let mut groups: Vec<(u8, usize, usize)> = Vec::new();
    for r in &summary {
        match groups.last_mut() {
            Some(g) if g.0 == r.op => g.2 = r.end,
            _ => groups.push((r.op, r.at, r.end)),
        }
    }
    let ops: Vec<u8> = groups.iter().map(|g| g.0).collect();
    assert_eq!(
        ops,
        [op::SCHEMA, op::CHANNEL, op::STATISTICS, op::METADATA_INDEX]
    );
    assert_eq!(groups.len(), offsets.len());
    for (g, o) in groups.iter().zip(&offsets) {
        assert_eq!(b[o.at + 9], g.0);
        assert_eq!(u64_at(b, o.at + 10) as usize, g.1);
        assert_eq!(u64_at(b, o.at + 18) as usize, g.2 - g.1);
    }
    // The summary repeats the data section's schemas and channels, byte for byte.
    for kind in [op::SCHEMA, op::CHANNEL] {
        let bytes_of = |rs: &[Rec]| -> Vec<Vec<u8>> {
            rs.iter()
                .filter(|r| r.op == kind)
                .map(|r| b[r.at..r.end].to_vec())
                .collect()
        };
        assert_eq!(bytes_of(&data), bytes_of(&summary));
    }
    // The statistics count the data section's messages.
    let mut counted: BTreeMap<u16, u64> = BTreeMap::new();
    let mut times = Vec::new();
    for r in data.iter().filter(|r| r.op == op::MESSAGE) {
        *counted.entry(u16_at(b, r.at + 9)).or_default() += 1;
        times.push(u64_at(b, r.at + 15));
    }
    let st = summary.iter().find(|r| r.op == op::STATISTICS).unwrap();
    let body = st.at + 9;
    assert_eq!(u64_at(b, body), times.len() as u64);
    assert_eq!(
        u64_at(b, body + 26),
        times.iter().copied().min().unwrap_or(0)
    );
    assert_eq!(
        u64_at(b, body + 34),
        times.iter().copied().max().unwrap_or(0)
    );
    let n = u32_at(b, body + 42) as usize / 10;
    let mut stats = BTreeMap::new();
    for i in 0..n {
        let e = body + 46 + 10 * i;
        stats.insert(u16_at(b, e), u64_at(b, e + 2));
    }
    for (ch, c) in &counted {
        assert_eq!(stats.get(ch), Some(c), "channel {ch}");
    }
    assert_eq!(stats.values().sum::<u64>(), times.len() as u64);
    // The metadata index points at the metadata record.
    let mi = summary.iter().find(|r| r.op == op::METADATA_INDEX).unwrap();
    let (off, len) = (
        u64_at(b, mi.at + 9) as usize,
        u64_at(b, mi.at + 17) as usize,
    );
    assert_eq!(b[off], op::METADATA);
    assert_eq!(
        off + len,
        records(b).iter().find(|r| r.at == off).unwrap().end
    );
    stats
}

#[test]
fn a_log_reads_back_as_written() {
    let d = temp("roundtrip");
    let path = d.join("run.mcap");
    write_log(&path, 120, true);
    let bytes = std::fs::read(&path).unwrap();
    let stats = check_complete(&bytes);
    let r = read(&path).unwrap();
    assert!(!r.truncated);
    assert!(r.damage.is_empty(), "{:?}", r.damage);
    assert_eq!((r.tail_bytes, r.crc_mismatch), (0, None));
    let count = |topic: &str| r.messages.iter().filter(|m| m.topic == topic).count();
    for t in [
        "/joints/commanded",
        "/joints/measured",
        "/gripper/commanded",
        "/gripper/measured",
        "/tasks/outputs",
        "/solver",
    ] {
        assert_eq!(count(t), 120, "{t}");
    }
    assert_eq!(count("/operating_state"), 2);
    assert_eq!(count("/faults"), 1);
    assert_eq!(count("/events"), 1);
    assert_eq!(count("/input"), 18);
    assert_eq!(stats.values().sum::<u64>(), r.messages.len() as u64);
    let first = &r.messages[1];
    assert_eq!(first.topic, "/joints/commanded");
    assert_eq!(first.value["name"], serde_json::json!(["d1", "theta4"]));
    let m = r.messages.iter().rfind(|m| m.topic == "/solver").unwrap();
    assert_eq!(m.value["tick"], 119);
    assert!((m.t - 1.19).abs() < 1e-12);
    let input = r.messages.iter().find(|m| m.topic == "/input").unwrap();
    assert_eq!(input.value["linear"], serde_json::json!([0.1, null, 0.0]));
    assert_eq!(r.metadata["scene"], "unit");
    assert_eq!(r.metadata["joints"], "d1,theta4");
    assert_eq!(r.metadata["joint_units"], "m,rad");
    assert_eq!(r.metadata["measured"], "true");
    // The header names the profile and library; the schemas are JSON schemas, the
    // messages JSON; the JointState schema is shared by both joint channels.
    let recs = records(&bytes);
    let h = recs[0].at + 9;
    assert_eq!(u32_at(&bytes, h), 0);
    let lib = &bytes[h + 8..h + 8 + u32_at(&bytes, h + 4) as usize];
    assert_eq!(
        lib,
        concat!("fulcrum ", env!("CARGO_PKG_VERSION")).as_bytes()
    );
    let data_end = recs.iter().position(|r| r.op == op::DATA_END).unwrap();
    let schemas = recs[..data_end]
        .iter()
        .filter(|r| r.op == op::SCHEMA)
        .count();
    let channels = recs[..data_end]
        .iter()
        .filter(|r| r.op == op::CHANNEL)
        .count();
    assert_eq!((schemas, channels), (9, 11));
}

#[test]
fn dropping_an_unfinished_log_finishes_it() {
    let d = temp("drop");
    let path = d.join("run.mcap");
    {
        let mut log = RunLog::create(&path, layout(false)).unwrap();
        tick(&mut log, 0, false);
    }
    check_complete(&std::fs::read(&path).unwrap());
    let mut log = RunLog::create(&path, layout(false)).unwrap();
    log.finish().unwrap();
    log.finish().unwrap();
    drop(log);
    assert_eq!(read(&path).unwrap().messages.len(), 0);
}

/// The last whole records before `cut`, as the reader should see them: (messages,
/// records_end). A Footer is whole only with the closing magic after it.
fn whole_before(recs: &[Rec], cut: usize) -> (usize, usize) {
    let whole: Vec<&Rec> = recs
        .iter()
        .take_while(|r| r.end <= cut && (r.op != op::FOOTER || r.end + 8 <= cut))
        .collect();
    let end = whole.last().map_or(MAGIC.len(), |r| r.end);
    let messages = whole.iter().filter(|r| r.op == op::MESSAGE).count();
    (messages, end)
}

#[test]
fn a_cut_anywhere_in_the_last_records_reads_every_whole_one_before_it() {
    let d = temp("cut");
    let path = d.join("run.mcap");
    write_log(&path, 30, false);
    let bytes = std::fs::read(&path).unwrap();
    let full = read_bytes(&bytes).unwrap();
    let recs = records(&bytes);
    let data_end = recs.iter().position(|r| r.op == op::DATA_END).unwrap();
    // The last three records of the data section, then the summary, footer and magic.
    let from = recs[data_end - 3].at;
    let mut cuts = 0;
    for cut in from..bytes.len() {
        let r = read_bytes(&bytes[..cut]).unwrap();
        let (messages, end) = whole_before(&recs, cut);
        assert!(r.truncated, "cut at {cut}");
        assert!(r.damage.is_empty(), "cut at {cut}: {:?}", r.damage);
        assert_eq!(r.messages.len(), messages, "cut at {cut}");
        assert_eq!(r.tail_bytes as usize, cut - end, "cut at {cut}");
        for (a, b) in r.messages.iter().zip(&full.messages) {
            assert_eq!((&a.topic, &a.value), (&b.topic, &b.value));
        }
        cuts += 1;
    }
    assert!(cuts > 300, "{cuts} cuts");
    // And every cut before them too, more coarsely.
    for cut in (MAGIC.len()..from).step_by(7) {
        let r = read_bytes(&bytes[..cut]).unwrap();
        assert_eq!(r.messages.len(), whole_before(&recs, cut).0, "cut at {cut}");
        assert!(r.damage.is_empty() && r.truncated, "cut at {cut}");
    }
}

/// A complete log and its records, for corrupting.
fn sample(name: &str) -> (Vec<u8>, Vec<Rec>, usize) {
    let d = temp(name);
    let path = d.join("run.mcap");
    write_log(&path, 200, true);
    let bytes = std::fs::read(&path).unwrap();
    let recs = records(&bytes);
    let total = recs.iter().filter(|r| r.op == op::MESSAGE).count();
    (bytes, recs, total)
}

/// The index in `recs` of the `k`-th message record.
fn nth_message(recs: &[Rec], k: usize) -> usize {
    recs.iter()
        .enumerate()
        .filter(|(_, r)| r.op == op::MESSAGE)
        .nth(k)
        .unwrap()
        .0
}

/// Messages after record `i`.
fn messages_after(recs: &[Rec], i: usize) -> usize {
    recs[i + 1..].iter().filter(|r| r.op == op::MESSAGE).count()
}

#[test]
fn an_impossible_length_in_the_middle_is_damage_and_the_rest_is_read() {
    let (mut bytes, recs, total) = sample("len");
    let i = nth_message(&recs, 600);
    let r0 = recs[i];
    bytes[r0.at + 1..r0.at + 9].copy_from_slice(&(1u64 << 60).to_le_bytes());
    let r = read_bytes(&bytes).unwrap();
    assert!(!r.truncated, "the footer is whole");
    assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
    let d = &r.damage[0];
    assert_eq!(d.offset as usize, r0.at);
    assert_eq!(d.skipped as usize, r0.end - r0.at);
    assert_eq!(
        d.problem,
        Problem::PastEnd {
            opcode: op::MESSAGE,
            length: 1 << 60,
            left: (bytes.len() - r0.at - 9) as u64
        }
    );
    assert_eq!(d.messages_before, 600);
    assert_eq!(d.messages_after, messages_after(&recs, i));
    assert_eq!(r.messages.len(), total - 1);
    let text = d.to_string();
    assert!(
        text.starts_with(&format!(
            "damaged at byte {} (a Message record of length 1152921504606846976",
            crate::grouped(r0.at as u64)
        )),
        "{text}"
    );
    assert!(r.crc_mismatch.is_some());
}

#[test]
fn a_bad_opcode_in_the_middle_is_damage_and_the_rest_is_read() {
    let (mut bytes, recs, total) = sample("opcode");
    let i = nth_message(&recs, 300);
    bytes[recs[i].at] = 0x42;
    let r = read_bytes(&bytes).unwrap();
    assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
    let d = &r.damage[0];
    assert_eq!(
        (d.offset as usize, d.skipped as usize),
        (recs[i].at, recs[i].end - recs[i].at)
    );
    assert_eq!(d.problem, Problem::UnknownOpcode { opcode: 0x42 });
    assert_eq!(d.messages_after, messages_after(&recs, i));
    assert_eq!(r.messages.len(), total - 1);
}

#[test]
fn a_cut_json_in_the_middle_is_damage_and_the_rest_is_read() {
    let (mut bytes, recs, total) = sample("json");
    let i = nth_message(&recs, 900);
    let r0 = recs[i];
    // The record says it is 7 bytes shorter: its JSON is cut, and 7 bytes of it are left
    // where the next record should start.
    let len = u64_at(&bytes, r0.at + 1) - 7;
    bytes[r0.at + 1..r0.at + 9].copy_from_slice(&len.to_le_bytes());
    let r = read_bytes(&bytes).unwrap();
    assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
    let d = &r.damage[0];
    assert_eq!(
        (d.offset as usize, d.skipped as usize),
        (r0.at, r0.end - r0.at)
    );
    assert!(
        matches!(&d.problem, Problem::BadJson { topic, .. } if topic.starts_with('/')),
        "{:?}",
        d.problem
    );
    assert_eq!(d.messages_after, messages_after(&recs, i));
    assert_eq!(r.messages.len(), total - 1);
}

#[test]
fn garbage_over_several_records_is_one_region_and_the_rest_is_read() {
    let (mut bytes, recs, _) = sample("garbage");
    let i = nth_message(&recs, 50);
    let (start, end) = (recs[i].at + 20, recs[i].at + 20 + 500);
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    for b in &mut bytes[start..end] {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        *b = x as u8;
    }
    let r = read_bytes(&bytes).unwrap();
    assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
    let d = &r.damage[0];
    let next = recs.iter().position(|r| r.at >= end).unwrap();
    assert_eq!(d.offset as usize, recs[i].at);
    assert_eq!((d.offset + d.skipped) as usize, recs[next].at);
    assert_eq!(d.messages_after, messages_after(&recs, next - 1));
}

#[test]
fn a_damaged_first_record_loses_nothing_after_it() {
    let (mut bytes, recs, total) = sample("first");
    bytes[9..17].copy_from_slice(&(1u64 << 60).to_le_bytes());
    let r = read_bytes(&bytes).unwrap();
    assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
    assert_eq!(
        (r.damage[0].offset, r.damage[0].skipped as usize),
        (8, recs[0].end - 8)
    );
    assert_eq!(r.damage[0].messages_after, total);
    assert_eq!(r.messages.len(), total);
    assert_eq!(r.metadata["scene"], "unit");
}

#[test]
fn a_damaged_channel_record_in_a_complete_log_is_known_from_the_summary() {
    let (mut bytes, recs, total) = sample("channel");
    let c = recs.iter().find(|r| r.op == op::CHANNEL).unwrap();
    // Its topic's length runs past the record.
    bytes[c.at + 13..c.at + 17].copy_from_slice(&5000u32.to_le_bytes());
    let r = read_bytes(&bytes).unwrap();
    assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
    assert_eq!(r.damage[0].offset as usize, c.at);
    assert!(matches!(
        r.damage[0].problem,
        Problem::Malformed {
            opcode: op::CHANNEL,
            field: "topic",
            ..
        }
    ));
    assert_eq!(r.messages.len(), total);
    assert_eq!(
        r.messages
            .iter()
            .filter(|m| m.topic == "/joints/commanded")
            .count(),
        200
    );
}

#[test]
fn random_damage_never_panics_and_always_ends() {
    let (bytes, _, total) = sample("fuzz");
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    for round in 0..300 {
        let mut b = bytes.clone();
        for _ in 0..1 + next() % 12 {
            let at = 8 + (next() as usize) % (b.len() - 8);
            b[at] = next() as u8;
        }
        if round % 3 == 0 {
            b.truncate(8 + (next() as usize) % (b.len() - 8));
        }
        let r = read_bytes(&b).unwrap();
        assert!(r.messages.len() <= total, "round {round}");
        let mut at = 0;
        for d in &r.damage {
            assert!(
                d.offset >= at && d.offset + d.skipped <= b.len() as u64,
                "round {round}: {d}"
            );
            at = d.offset + d.skipped;
        }
    }
}

#[test]
fn what_is_not_a_log_is_refused_saying_what_it_is() {
    let d = temp("refused");
    let refused = |p: &Path| read(p).unwrap_err();
    let empty = d.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    assert!(
        refused(&empty).contains("empty (0 bytes): not an MCAP log"),
        "{}",
        refused(&empty)
    );
    let text = d.join("text.mcap");
    std::fs::write(&text, b"{\"a\": 1}\n").unwrap();
    let e = refused(&text);
    assert!(
        e.contains(
            "not an MCAP log: it starts with bytes 7b 22 61 22 3a 20 31 7d 0a (\"{\"a\": 1}.\")"
        ),
        "{e}"
    );
    let short = d.join("short.mcap");
    std::fs::write(&short, &MAGIC[..5]).unwrap();
    assert!(
        refused(&short).contains("the start of the MCAP magic"),
        "{}",
        refused(&short)
    );
    assert!(refused(&d).contains("a directory"), "{}", refused(&d));
    for dev in ["/dev/null", "/dev/zero"] {
        let e = refused(Path::new(dev));
        assert!(e.contains("a character device, not an MCAP log"), "{e}");
    }
    let fifo = d.join("fifo");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    let t0 = std::time::Instant::now();
    let e = refused(&fifo);
    assert!(e.contains("a FIFO (named pipe)"), "{e}");
    // A huge (sparse) file is refused from its size, without reading it.
    let huge = d.join("huge.mcap");
    let f = std::fs::File::create(&huge).unwrap();
    f.set_len(MAX_LOG_BYTES + 1).unwrap();
    let e = refused(&huge);
    assert!(
        e.contains("more than the 17,179,869,184 bytes (16 GiB"),
        "{e}"
    );
    assert!(t0.elapsed().as_secs() < 5);
    std::fs::remove_file(&huge).unwrap();
    assert!(refused(&d.join("none.mcap")).contains("No such file"));
}

/// A run killed mid-run: what reached the file when it stopped, then a record cut.
fn killed_log(path: &Path, ticks: u64) -> Vec<u8> {
    let mut log = RunLog::create(path, layout(true)).unwrap();
    log.state(0.0, "ENABLED", "").unwrap();
    for i in 0..ticks {
        tick(&mut log, i, true);
    }
    // No finish, no drop: the process is gone, its buffer with it.
    std::mem::forget(log);
    let mut bytes = std::fs::read(path).unwrap();
    bytes.truncate(bytes.len() - 5);
    std::fs::write(path, &bytes).unwrap();
    bytes
}

#[test]
fn repair_completes_a_killed_runs_log_keeping_its_records_byte_for_byte() {
    let d = temp("repair");
    let path = d.join("run.mcap");
    let before = killed_log(&path, 130);
    let cut = read(&path).unwrap();
    assert!(cut.truncated && cut.damage.is_empty() && cut.tail_bytes > 0);
    assert!(cut.messages.len() >= 100 * 6, "{}", cut.messages.len());
    let rep = repair(&path).unwrap();
    let Repair::Completed {
        kept,
        dropped,
        added,
        messages,
    } = rep.clone()
    else {
        panic!("{rep:?}")
    };
    assert_eq!(kept + dropped, before.len() as u64);
    assert_eq!(dropped, cut.tail_bytes);
    assert_eq!(messages as usize, cut.messages.len());
    let after = std::fs::read(&path).unwrap();
    assert_eq!(after.len() as u64, kept + added);
    assert_eq!(after[..kept as usize], before[..kept as usize]);
    let stats = check_complete(&after);
    assert_eq!(stats.values().sum::<u64>(), messages);
    let r = read(&path).unwrap();
    assert!(!r.truncated && r.damage.is_empty() && r.crc_mismatch.is_none());
    assert_eq!(r.messages.len(), cut.messages.len());
    for (a, b) in r.messages.iter().zip(&cut.messages) {
        assert_eq!((&a.topic, &a.value), (&b.topic, &b.value));
    }
    assert_eq!(r.metadata, cut.metadata);
    // A complete log is left as it is.
    assert_eq!(repair(&path).unwrap(), Repair::Complete { messages });
    assert_eq!(std::fs::read(&path).unwrap(), after);
    let names: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["run.mcap"], "no temporary file is left");
}

#[test]
fn repair_also_completes_a_log_cut_in_its_summary() {
    let d = temp("repair_summary");
    let path = d.join("run.mcap");
    write_log(&path, 40, false);
    let bytes = std::fs::read(&path).unwrap();
    let recs = records(&bytes);
    let de = recs.iter().find(|r| r.op == op::DATA_END).unwrap();
    std::fs::write(&path, &bytes[..de.end + 30]).unwrap();
    let Repair::Completed { kept, .. } = repair(&path).unwrap() else {
        panic!()
    };
    assert_eq!(kept as usize, de.at);
    assert_eq!(std::fs::read(&path).unwrap(), bytes, "the same file again");
}

#[test]
fn repair_refuses_a_damaged_or_headless_log_and_changes_nothing() {
    let d = temp("repair_refused");
    let path = d.join("run.mcap");
    let mut bytes = killed_log(&path, 80);
    let recs = records(&bytes);
    bytes[recs[nth_message(&recs, 20)].at] = 0;
    std::fs::write(&path, &bytes).unwrap();
    let e = repair(&path).unwrap_err();
    assert!(
        e.contains("not repaired, the file is unchanged: damaged at byte"),
        "{e}"
    );
    assert_eq!(std::fs::read(&path).unwrap(), bytes);
    std::fs::write(&path, &bytes[..12]).unwrap();
    let e = repair(&path).unwrap_err();
    assert!(e.contains("ends before its Header"), "{e}");
    std::fs::write(&path, b"").unwrap();
    assert!(repair(&path).unwrap_err().contains("empty"));
}

#[test]
fn bytes_that_are_no_record_at_the_end_are_damage_not_a_cut() {
    let d = temp("zero_tail");
    let path = d.join("run.mcap");
    let mut bytes = killed_log(&path, 60);
    let whole = read_bytes(&bytes).unwrap();
    let end = bytes.len() - whole.tail_bytes as usize;
    // Zeros where the cut record was (as a file system can leave after a power loss).
    bytes.truncate(end);
    bytes.extend_from_slice(&[0; 100]);
    std::fs::write(&path, &bytes).unwrap();
    let r = read(&path).unwrap();
    assert!(r.truncated);
    assert_eq!(r.tail_bytes, 0);
    assert_eq!(r.messages.len(), whole.messages.len());
    assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
    let dmg = &r.damage[0];
    assert_eq!((dmg.offset as usize, dmg.skipped), (end, 100));
    assert_eq!(dmg.problem, Problem::UnknownOpcode { opcode: 0 });
    assert_eq!(dmg.messages_after, 0);
    assert!(repair(&path).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), bytes);
}

#[test]
fn damage_ends_only_at_a_record_whose_fields_fill_it_exactly() {
    let (mut bytes, recs, total) = sample("exact");
    let i = nth_message(&recs, 400);
    let r0 = recs[i];
    // The message's JSON is replaced by a Data End record 1 byte too long for its field
    // (and padding): a lenient reader would resume there, inside the message.
    let fake_at = r0.at + 9 + 22;
    let mut fake = vec![op::DATA_END];
    fake.extend_from_slice(&5u64.to_le_bytes());
    fake.extend_from_slice(&[0xAB; 5]);
    bytes[fake_at..fake_at + fake.len()].copy_from_slice(&fake);
    let r = read_bytes(&bytes).unwrap();
    assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
    assert_eq!(
        (r.damage[0].offset as usize, r.damage[0].skipped as usize),
        (r0.at, r0.end - r0.at)
    );
    assert_eq!(r.messages.len(), total - 1);
    assert!(!r.truncated);
}

/// `run.mcap` of `fulcrum run tasks/suture_slu.toml --duration 0.03s`, written by the
/// `mcap` crate 0.24 (this crate's writer before its own): logs of earlier runs still read.
const MCAP_CRATE_LOG: &[u8] = include_bytes!("../tests/data/mcap-crate-0.24.mcap");

#[test]
fn a_log_written_by_the_mcap_crate_reads_and_repairs() {
    let r = read_bytes(MCAP_CRATE_LOG).unwrap();
    assert!(!r.truncated && r.damage.is_empty(), "{:?}", r.damage);
    assert_eq!((r.tail_bytes, r.crc_mismatch), (0, None));
    let count = |topic: &str| r.messages.iter().filter(|m| m.topic == topic).count();
    assert_eq!((count("/joints/commanded"), count("/solver")), (4, 4));
    assert_eq!(count("/operating_state"), 2);
    assert_eq!(r.messages.len(), 18);
    assert_eq!(r.metadata["scene"], "suture_slu");
    // Cut, it is completed as this crate's writer would have ended it.
    let d = temp("mcap_crate");
    let path = d.join("run.mcap");
    let recs = records(MCAP_CRATE_LOG);
    let de = recs.iter().find(|r| r.op == op::DATA_END).unwrap();
    std::fs::write(&path, &MCAP_CRATE_LOG[..de.at - 10]).unwrap();
    let Repair::Completed { messages, .. } = repair(&path).unwrap() else {
        panic!()
    };
    assert_eq!(messages, 17);
    check_complete(&std::fs::read(&path).unwrap());
    let again = read(&path).unwrap();
    assert!(!again.truncated && again.damage.is_empty());
    assert_eq!(again.messages.len(), 17);
}

#[test]
fn random_bytes_after_the_magic_are_damage_not_a_cut() {
    let mut x = 0x1234_5678_9ABC_DEF1u64;
    let mut bytes = MAGIC.to_vec();
    bytes.extend((0..100_000).map(|_| {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x as u8
    }));
    // Whatever the first byte, a cut record claims no petabytes.
    for first in [op::MESSAGE, op::SCHEMA, 0x00, 0x42] {
        bytes[8] = first;
        bytes[9..17].copy_from_slice(&(1u64 << 50).to_le_bytes());
        let r = read_bytes(&bytes).unwrap();
        assert!(r.truncated && r.messages.is_empty());
        assert_eq!(r.tail_bytes, 0, "opcode {first}");
        assert_eq!(r.damage.len(), 1, "opcode {first}: {:?}", r.damage);
        assert_eq!((r.damage[0].offset, r.damage[0].skipped), (8, 100_000));
    }
}
