//! The MCAP records Fulcrum writes (<https://mcap.dev/spec>): every record is an opcode
//! (u8), the length of its body (u64) and that body; fields are little-endian, strings and
//! byte arrays are prefixed by their u32 length, maps by their u32 length in bytes. The
//! writer of the run ([`crate::RunLog`]) and [`crate::repair`] end a log the same way,
//! through [`write_end`].

use std::collections::BTreeMap;
use std::io::{self, Write};

use crate::crc32;

/// The bytes an MCAP file starts and ends with (`\x89MCAP0\r\n`: format version 0).
pub(crate) const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n'];

/// A record's opcode and length.
pub(crate) const RECORD_HEAD: usize = 9;

/// A Message's fields before its data: channel id (u16), sequence (u32), log time and
/// publish time (u64, ns).
pub(crate) const MESSAGE_HEAD: usize = 22;

/// The opcodes of the format's records.
pub(crate) mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// The record's name in the spec, for messages about it.
pub(crate) fn op_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "Message Index",
        op::CHUNK_INDEX => "Chunk Index",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "Attachment Index",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "Metadata Index",
        op::SUMMARY_OFFSET => "Summary Offset",
        op::DATA_END => "Data End",
        _ => "unknown",
    }
}

/// A Schema record.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Schema {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A Channel record.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Channel {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// Where a Metadata record is: a Metadata Index record.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct MetadataIndex {
    pub offset: u64,
    pub length: u64,
    pub name: String,
}

/// The message counts of a log, for its Statistics record: one counter per channel (in
/// the order of the channels), so it stays the same size however long the run.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Stats {
    pub counts: Vec<u64>,
    pub messages: u64,
    /// The earliest and latest log time (ns), once there is a message.
    pub span: Option<(u64, u64)>,
}

impl Stats {
    /// Counts a message of the channel at `index` logged at `t` ns.
    pub fn count(&mut self, index: usize, t: u64) {
        if let Some(c) = self.counts.get_mut(index) {
            *c += 1;
        }
        self.messages += 1;
        self.span = Some(match self.span {
            Some((a, b)) => (a.min(t), b.max(t)),
            None => (t, t),
        });
    }
}

/// Appends a record to `buf`: the opcode, then the length of what `body` appends.
pub(crate) fn record(buf: &mut Vec<u8>, opcode: u8, body: impl FnOnce(&mut Vec<u8>)) {
    buf.push(opcode);
    let at = buf.len();
    buf.extend_from_slice(&[0; 8]);
    body(buf);
    let length = (buf.len() - at - 8) as u64;
    buf[at..at + 8].copy_from_slice(&length.to_le_bytes());
}

fn put_bytes(buf: &mut Vec<u8>, b: &[u8]) {
    buf.extend_from_slice(&(b.len() as u32).to_le_bytes());
    buf.extend_from_slice(b);
}

fn put_str(buf: &mut Vec<u8>, s: &str) {
    put_bytes(buf, s.as_bytes());
}

fn put_map(buf: &mut Vec<u8>, m: &BTreeMap<String, String>) {
    let length: usize = m.iter().map(|(k, v)| 8 + k.len() + v.len()).sum();
    buf.extend_from_slice(&(length as u32).to_le_bytes());
    for (k, v) in m {
        put_str(buf, k);
        put_str(buf, v);
    }
}

/// A Header record.
pub(crate) fn header(buf: &mut Vec<u8>, profile: &str, library: &str) {
    record(buf, op::HEADER, |b| {
        put_str(b, profile);
        put_str(b, library);
    });
}

/// A Schema record.
pub(crate) fn schema(buf: &mut Vec<u8>, s: &Schema) {
    record(buf, op::SCHEMA, |b| {
        b.extend_from_slice(&s.id.to_le_bytes());
        put_str(b, &s.name);
        put_str(b, &s.encoding);
        put_bytes(b, &s.data);
    });
}

/// A Channel record.
pub(crate) fn channel(buf: &mut Vec<u8>, c: &Channel) {
    record(buf, op::CHANNEL, |b| {
        b.extend_from_slice(&c.id.to_le_bytes());
        b.extend_from_slice(&c.schema_id.to_le_bytes());
        put_str(b, &c.topic);
        put_str(b, &c.encoding);
        put_map(b, &c.metadata);
    });
}

/// A Metadata record.
pub(crate) fn metadata(buf: &mut Vec<u8>, name: &str, m: &BTreeMap<String, String>) {
    record(buf, op::METADATA, |b| {
        put_str(b, name);
        put_map(b, m);
    });
}

/// A Message record up to its data (which follows it, `data_len` bytes): written in two
/// pieces so that a message is not copied into a record buffer first.
pub(crate) fn message_head(
    channel: u16,
    sequence: u32,
    log_time: u64,
    publish_time: u64,
    data_len: usize,
) -> [u8; RECORD_HEAD + MESSAGE_HEAD] {
    let mut h = [0u8; RECORD_HEAD + MESSAGE_HEAD];
    h[0] = op::MESSAGE;
    h[1..9].copy_from_slice(&((MESSAGE_HEAD + data_len) as u64).to_le_bytes());
    h[9..11].copy_from_slice(&channel.to_le_bytes());
    h[11..15].copy_from_slice(&sequence.to_le_bytes());
    h[15..23].copy_from_slice(&log_time.to_le_bytes());
    h[23..31].copy_from_slice(&publish_time.to_le_bytes());
    h
}

/// A log's data section as it is written: its length so far (the offset of the next
/// record) and the CRC-32 of its bytes so far (the DataEnd record's `data_section_crc`),
/// both kept as the bytes go by, so that nothing is read back or held.
pub(crate) struct Out<W> {
    pub w: W,
    pub pos: u64,
    pub crc: u32,
}

impl<W: Write> Out<W> {
    pub fn new(w: W) -> Self {
        Out { w, pos: 0, crc: 0 }
    }

    pub fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.w.write_all(bytes)?;
        self.pos += bytes.len() as u64;
        self.crc = crc32::update(self.crc, bytes);
        Ok(())
    }
}

/// What the summary section repeats of a log.
pub(crate) struct Summary<'a> {
    pub schemas: &'a [Schema],
    pub channels: &'a [Channel],
    pub stats: &'a Stats,
    pub metadata: &'a [MetadataIndex],
}

fn statistics(buf: &mut Vec<u8>, s: &Summary<'_>) {
    let (start, end) = s.stats.span.unwrap_or((0, 0));
    record(buf, op::STATISTICS, |b| {
        b.extend_from_slice(&s.stats.messages.to_le_bytes());
        b.extend_from_slice(&(s.schemas.len() as u16).to_le_bytes());
        b.extend_from_slice(&(s.channels.len() as u32).to_le_bytes());
        b.extend_from_slice(&0u32.to_le_bytes()); // attachments
        b.extend_from_slice(&(s.metadata.len() as u32).to_le_bytes());
        b.extend_from_slice(&0u32.to_le_bytes()); // chunks
        b.extend_from_slice(&start.to_le_bytes());
        b.extend_from_slice(&end.to_le_bytes());
        // One entry per channel, those without messages too (a count of 0 is a count).
        b.extend_from_slice(&((s.channels.len() * 10) as u32).to_le_bytes());
        for (c, n) in s.channels.iter().zip(&s.stats.counts) {
            b.extend_from_slice(&c.id.to_le_bytes());
            b.extend_from_slice(&n.to_le_bytes());
        }
    });
}

/// Ends a log whose data section is `out` so far: the DataEnd record (with the CRC of
/// every byte before it, the opening magic included, as the `mcap` writers compute it),
/// the summary section (the schemas, the channels, the statistics, the metadata index:
/// one group per opcode), a Summary Offset record per group, the Footer and the closing
/// magic; then flushes.
pub(crate) fn write_end<W: Write>(out: &mut Out<W>, s: &Summary<'_>) -> io::Result<()> {
    let mut buf = Vec::with_capacity(4096);
    record(&mut buf, op::DATA_END, |b| {
        b.extend_from_slice(&out.crc.to_le_bytes())
    });
    let summary_at = buf.len();
    let summary_start = out.pos + summary_at as u64;
    // (opcode, start, end) of each group, as offsets in `buf`.
    let mut groups: Vec<(u8, usize, usize)> = Vec::with_capacity(4);
    let mut group = |buf: &mut Vec<u8>, opcode: u8, write: &dyn Fn(&mut Vec<u8>)| {
        let start = buf.len();
        write(buf);
        if buf.len() > start {
            groups.push((opcode, start, buf.len()));
        }
    };
    group(&mut buf, op::SCHEMA, &|b| {
        s.schemas.iter().for_each(|x| schema(b, x))
    });
    group(&mut buf, op::CHANNEL, &|b| {
        s.channels.iter().for_each(|x| channel(b, x))
    });
    group(&mut buf, op::STATISTICS, &|b| statistics(b, s));
    group(&mut buf, op::METADATA_INDEX, &|b| {
        for m in s.metadata {
            record(b, op::METADATA_INDEX, |b| {
                b.extend_from_slice(&m.offset.to_le_bytes());
                b.extend_from_slice(&m.length.to_le_bytes());
                put_str(b, &m.name);
            });
        }
    });
    let offsets_start = out.pos + buf.len() as u64;
    for (opcode, start, end) in groups {
        record(&mut buf, op::SUMMARY_OFFSET, |b| {
            b.push(opcode);
            b.extend_from_slice(&(out.pos + start as u64).to_le_bytes());
            b.extend_from_slice(&((end - start) as u64).to_le_bytes());
        });
    }
    // The Footer's CRC covers the summary section, the summary offsets and the Footer's
    // own fields before it (opcode, length, summary_start, summary_offset_start).
    buf.push(op::FOOTER);
    buf.extend_from_slice(&20u64.to_le_bytes());
    buf.extend_from_slice(&summary_start.to_le_bytes());
    buf.extend_from_slice(&offsets_start.to_le_bytes());
    let summary_crc = crc32::crc32(&buf[summary_at..]);
    buf.extend_from_slice(&summary_crc.to_le_bytes());
    buf.extend_from_slice(&MAGIC);
    out.w.write_all(&buf)?;
    out.pos += buf.len() as u64;
    out.w.flush()
}
