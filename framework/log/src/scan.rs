//! Reading a log's bytes: every record in file order, a cut tail told from damage, and
//! damage skipped. Nothing here indexes past a slice or trusts a length it read: each is
//! checked against the bytes that remain before anything is taken, so a byte string of
//! any content is read in one pass (plus a forward scan per damaged region), without a
//! panic and without an allocation larger than the file.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;

use serde_json::Value;

use crate::crc32;
use crate::format::{op, op_name, Channel, MetadataIndex, Schema, Stats, MAGIC, RECORD_HEAD};
use crate::{Damage, Logged};

/// The longest record a kill may have cut, 256 MiB: Fulcrum's largest (a schema, a
/// message) is a few kB.
const CUT_RECORD_MAX: u64 = 256 << 20;

/// What is wrong where a record should start.
#[derive(Clone, Debug, PartialEq)]
pub enum Problem {
    /// An opcode that is no record of the format (0x00, or past Data End's 0x0F).
    UnknownOpcode { opcode: u8 },
    /// Fewer bytes than a record's opcode and length (9) before the end of the file.
    HeadCut { left: u64 },
    /// A length running past the end of the file.
    PastEnd { opcode: u8, length: u64, left: u64 },
    /// A record whose fields do not fit its length, or do not parse (`field`).
    Malformed {
        opcode: u8,
        length: u64,
        field: &'static str,
    },
    /// A Message on a channel that no Channel record declared.
    UnknownChannel { channel: u16 },
    /// A Message whose data is not JSON.
    BadJson { topic: String, error: String },
    /// A Chunk record: Fulcrum's logs are unchunked, and its messages are not read.
    Chunk { length: u64 },
    /// A Footer not followed by the closing magic.
    NoClosingMagic,
    /// A Footer whose closing magic is cut: `left` of its 8 bytes.
    MagicCut { left: u64 },
    /// Bytes after the closing magic.
    TrailingBytes,
}

impl Problem {
    /// Whether this is how a kill ends a file: a record, or the closing magic, cut by the
    /// end of the file. (Only when nothing readable follows it; otherwise it is damage.)
    /// A length past the end is a cut only if a record that long is one a writer wrote:
    /// random bytes after the magic claim lengths of petabytes, and are damage.
    pub fn is_cut(&self) -> bool {
        match self {
            Problem::HeadCut { .. } | Problem::MagicCut { .. } => true,
            Problem::PastEnd { length, .. } => *length <= CUT_RECORD_MAX,
            _ => false,
        }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::UnknownOpcode { opcode } => {
                write!(f, "opcode 0x{opcode:02x}, which is no MCAP record")
            }
            Problem::HeadCut { left } => write!(
                f,
                "a record cut within its opcode and length ({left} of their 9 bytes)"
            ),
            Problem::PastEnd {
                opcode,
                length,
                left,
            } => write!(
                f,
                "a {} record of length {length}, with {left} bytes left in the file",
                op_name(*opcode)
            ),
            Problem::Malformed {
                opcode,
                length,
                field,
            } => write!(
                f,
                "a {} record of length {length} whose {field} does not fit it or does not parse",
                op_name(*opcode)
            ),
            Problem::UnknownChannel { channel } => write!(
                f,
                "a Message on channel {channel}, which no Channel record declares"
            ),
            Problem::BadJson { topic, error } => {
                write!(f, "a Message on {topic} whose JSON does not parse ({error})")
            }
            Problem::Chunk { length } => write!(
                f,
                "a Chunk record of length {length}: Fulcrum's logs are unchunked, its messages are not read"
            ),
            Problem::NoClosingMagic => write!(f, "a Footer not followed by the closing magic"),
            Problem::MagicCut { left } => write!(
                f,
                "a Footer whose closing magic is cut ({left} of its 8 bytes)"
            ),
            Problem::TrailingBytes => write!(f, "bytes after the closing magic"),
        }
    }
}

/// The fields of one record's body, taken in order.
struct Fields<'a> {
    b: &'a [u8],
    at: usize,
}

type Field<T> = Result<T, &'static str>;

impl<'a> Fields<'a> {
    fn take(&mut self, n: usize, field: &'static str) -> Field<&'a [u8]> {
        let end = self.at.checked_add(n).ok_or(field)?;
        let s = self.b.get(self.at..end).ok_or(field)?;
        self.at = end;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Field<[u8; N]> {
        self.take(N, field)?.try_into().map_err(|_| field)
    }

    fn u16(&mut self, field: &'static str) -> Field<u16> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }

    fn u32(&mut self, field: &'static str) -> Field<u32> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    fn u64(&mut self, field: &'static str) -> Field<u64> {
        Ok(u64::from_le_bytes(self.array(field)?))
    }

    /// A u32-prefixed byte array: its length is checked against the record's bytes left.
    fn bytes(&mut self, field: &'static str) -> Field<&'a [u8]> {
        let n = self.u32(field)?;
        self.take(usize::try_from(n).map_err(|_| field)?, field)
    }

    fn string(&mut self, field: &'static str) -> Field<String> {
        let b = self.bytes(field)?;
        std::str::from_utf8(b).map(str::to_owned).map_err(|_| field)
    }

    fn map(&mut self, field: &'static str) -> Field<BTreeMap<String, String>> {
        let mut inner = Fields {
            b: self.bytes(field)?,
            at: 0,
        };
        let mut m = BTreeMap::new();
        // Each pair takes at least its two 4-byte lengths, or fails: the loop ends.
        while !inner.done() {
            let k = inner.string(field)?;
            let v = inner.string(field)?;
            m.insert(k, v);
        }
        Ok(m)
    }

    fn rest(&mut self) -> &'a [u8] {
        let r = self.b.get(self.at..).unwrap_or_default();
        self.at = self.b.len();
        r
    }

    fn done(&self) -> bool {
        self.at >= self.b.len()
    }
}

/// A record read.
enum Rec {
    Header,
    Schema(Schema),
    Channel(Channel),
    Metadata(String, BTreeMap<String, String>),
    Message {
        index: usize,
        log_time: u64,
        value: Value,
    },
    DataEnd {
        crc: u32,
    },
    Footer {
        trailing: usize,
    },
    Chunk,
    /// A record this reader skips (the summary's statistics, indexes and offsets,
    /// attachments).
    Other,
}

/// The opcodes a damaged region may end at: those of the records Fulcrum writes after the
/// Header (which is only ever at the start). A Chunk, an index or an attachment is not
/// taken as the end of damage.
const RESYNC_OPCODES: [u8; 9] = [
    op::SCHEMA,
    op::CHANNEL,
    op::METADATA,
    op::MESSAGE,
    op::DATA_END,
    op::STATISTICS,
    op::METADATA_INDEX,
    op::SUMMARY_OFFSET,
    op::FOOTER,
];

/// Everything read from a log.
#[derive(Default)]
pub(crate) struct Scan {
    pub messages: Vec<Logged>,
    /// The `fulcrum.run` metadata.
    pub metadata: BTreeMap<String, String>,
    pub schemas: Vec<Schema>,
    pub channels: Vec<Channel>,
    /// Channel id → index in `channels`.
    by_id: BTreeMap<u16, usize>,
    /// The ids in `schemas`.
    schema_ids: BTreeSet<u16>,
    pub metadata_index: Vec<MetadataIndex>,
    /// The messages counted per channel (the data section's, for a repaired summary).
    pub stats: Stats,
    pub damage: Vec<Damage>,
    /// Whether the file ends with a Footer and the closing magic.
    pub complete: bool,
    /// Whether it starts with a whole Header record.
    pub header: bool,
    /// Where the data section ends: at its DataEnd record, or without one at the end of
    /// the last whole record (where a repair ends it).
    pub data_end: usize,
    data_end_seen: bool,
    /// Where the last whole record (or the closing magic) ends.
    pub records_end: usize,
    /// The bytes of a record (or closing magic) cut by the end of the file.
    pub tail: usize,
    /// A DataEnd's CRC that does not match the data section: (stored, computed).
    pub crc_mismatch: Option<(u32, u32)>,
}

impl Scan {
    /// Reads `bytes`, which start with the magic; keeps the messages when `keep` (a repair
    /// only counts them).
    pub fn run(bytes: &[u8], keep: bool) -> Scan {
        let mut s = Scan::default();
        s.preload_channels(bytes);
        let mut pos = MAGIC.len();
        s.records_end = pos;
        s.data_end = pos;
        while pos < bytes.len() {
            match s.record_at(bytes, pos, false) {
                Ok((Rec::Footer { trailing }, end)) => {
                    s.end_at_footer(bytes, end, trailing);
                    return s.finish();
                }
                Ok((rec, end)) => {
                    s.apply(bytes, rec, pos, end, keep);
                    pos = end;
                }
                Err(problem) => match s.resync(bytes, pos + 1) {
                    Some(next) => {
                        s.damaged(pos, next, problem);
                        pos = next;
                    }
                    None => {
                        // Nothing readable after it: a kill's cut, or damage to the end.
                        if problem.is_cut() {
                            s.tail = bytes.len() - pos;
                        } else {
                            s.damaged(pos, bytes.len(), problem);
                        }
                        return s.finish();
                    }
                },
            }
        }
        s.finish()
    }

    fn finish(mut self) -> Scan {
        if !self.data_end_seen {
            self.data_end = self.records_end;
        }
        let total = self.stats.messages as usize;
        for d in &mut self.damage {
            d.messages_after = total.saturating_sub(d.messages_before);
        }
        self
    }

    fn damaged(&mut self, offset: usize, next: usize, problem: Problem) {
        self.damage.push(Damage {
            offset: offset as u64,
            skipped: next.saturating_sub(offset) as u64,
            problem,
            messages_before: self.stats.messages as usize,
            messages_after: 0,
        });
    }

    fn end_at_footer(&mut self, bytes: &[u8], end: usize, trailing: usize) {
        self.complete = true;
        self.records_end = end + MAGIC.len();
        if trailing > 0 {
            self.damaged(self.records_end, bytes.len(), Problem::TrailingBytes);
        }
    }

    fn apply(&mut self, bytes: &[u8], rec: Rec, pos: usize, end: usize, keep: bool) {
        self.records_end = end;
        match rec {
            Rec::Header => self.header |= pos == MAGIC.len(),
            Rec::Schema(s) => {
                if self.schema_ids.insert(s.id) {
                    self.schemas.push(s);
                }
            }
            Rec::Channel(c) => self.add_channel(c),
            Rec::Metadata(name, map) => {
                if !self.data_end_seen {
                    self.metadata_index.push(MetadataIndex {
                        offset: pos as u64,
                        length: (end - pos) as u64,
                        name: name.clone(),
                    });
                }
                if name == "fulcrum.run" {
                    self.metadata = map;
                }
            }
            Rec::Message {
                index,
                log_time,
                value,
            } => {
                self.stats.count(index, log_time);
                if let (true, Some(c)) = (keep, self.channels.get(index)) {
                    self.messages.push(Logged {
                        topic: c.topic.clone(),
                        t: log_time as f64 * 1e-9,
                        value,
                    });
                }
            }
            Rec::DataEnd { crc } => self.data_end_at(bytes, pos, crc),
            Rec::Chunk => {
                let p = Problem::Chunk {
                    length: (end - pos - RECORD_HEAD) as u64,
                };
                self.damaged(pos, end, p);
            }
            Rec::Footer { .. } | Rec::Other => {}
        }
    }

    fn add_channel(&mut self, c: Channel) {
        if !self.by_id.contains_key(&c.id) {
            self.by_id.insert(c.id, self.channels.len());
            self.channels.push(c);
            self.stats.counts.push(0);
        }
    }

    /// The data section ends at `pos`; its CRC (`stored`, 0 if not computed) is checked
    /// against the bytes before it.
    fn data_end_at(&mut self, bytes: &[u8], pos: usize, stored: u32) {
        if self.data_end_seen {
            return;
        }
        self.data_end_seen = true;
        self.data_end = pos;
        let computed = crc32::crc32(bytes.get(..pos).unwrap_or_default());
        if stored != 0 && computed != stored {
            self.crc_mismatch = Some((stored, computed));
        }
    }

    /// Learns the channels from a complete log's summary section first, so that the
    /// messages of a channel whose record in the data section is damaged are still read.
    fn preload_channels(&mut self, bytes: &[u8]) {
        let footer_len = RECORD_HEAD + 20;
        let Some(at) = bytes.len().checked_sub(footer_len + MAGIC.len()) else {
            return;
        };
        let Ok((Rec::Footer { .. }, _)) = self.record_at(bytes, at, true) else {
            return;
        };
        let start = bytes
            .get(at + RECORD_HEAD..at + RECORD_HEAD + 8)
            .and_then(|b| b.try_into().ok())
            .map_or(0, u64::from_le_bytes);
        let Ok(mut pos) = usize::try_from(start) else {
            return;
        };
        if pos < MAGIC.len() {
            return;
        }
        while pos < at {
            match self.record_at(bytes, pos, false) {
                Ok((Rec::Channel(c), end)) => {
                    self.add_channel(c);
                    pos = end;
                }
                Ok((_, end)) => pos = end,
                Err(_) => return,
            }
        }
    }

    /// The first offset at or after `from` where a plausible record starts: a record
    /// Fulcrum writes, whose length fits the file and whose fields fill it exactly (a
    /// Message: on a known channel, with data that parses as JSON).
    fn resync(&self, bytes: &[u8], from: usize) -> Option<usize> {
        let last = bytes.len().checked_sub(RECORD_HEAD)?;
        (from..=last).find(|&q| {
            bytes.get(q).is_some_and(|o| RESYNC_OPCODES.contains(o))
                && self.record_at(bytes, q, true).is_ok()
        })
    }

    /// The record at `pos` and where it ends. `strict` (a candidate while resynchronising):
    /// only the records Fulcrum writes, their fields filling the record exactly.
    fn record_at(&self, bytes: &[u8], pos: usize, strict: bool) -> Result<(Rec, usize), Problem> {
        let rest = bytes.get(pos..).unwrap_or_default();
        let Some((&opcode, after)) = rest.split_first() else {
            return Err(Problem::HeadCut { left: 0 });
        };
        if opcode == 0 || opcode > op::DATA_END {
            return Err(Problem::UnknownOpcode { opcode });
        }
        let Some(length) = after
            .get(..8)
            .and_then(|b| b.try_into().ok())
            .map(u64::from_le_bytes)
        else {
            return Err(Problem::HeadCut {
                left: rest.len() as u64,
            });
        };
        let body = after.get(8..).unwrap_or_default();
        let left = body.len() as u64;
        if length > left {
            return Err(Problem::PastEnd {
                opcode,
                length,
                left,
            });
        }
        // length <= the bytes left, which fit in memory: a usize.
        let n = length as usize;
        let end = pos + RECORD_HEAD + n;
        let mut f = Fields {
            b: body.get(..n).unwrap_or_default(),
            at: 0,
        };
        let malformed = |field| Problem::Malformed {
            opcode,
            length,
            field,
        };
        let rec = self.parse(opcode, &mut f, strict).map_err(|e| match e {
            Bad::Field(field) => malformed(field),
            Bad::Problem(p) => p,
        })?;
        if strict && !f.done() {
            return Err(malformed("length (longer than its fields)"));
        }
        let rec = match rec {
            Rec::Footer { .. } => Rec::Footer {
                trailing: closing_magic(bytes.get(end..).unwrap_or_default())?,
            },
            Rec::Header if strict => return Err(malformed("place (a Header is first)")),
            r => r,
        };
        Ok((rec, end))
    }

    fn parse(&self, opcode: u8, f: &mut Fields<'_>, strict: bool) -> Result<Rec, Bad> {
        Ok(match opcode {
            op::HEADER => {
                f.string("profile")?;
                f.string("library")?;
                Rec::Header
            }
            op::SCHEMA => Rec::Schema(schema(f)?),
            op::CHANNEL => Rec::Channel(channel(f)?),
            op::METADATA => {
                let name = f.string("name")?;
                Rec::Metadata(name, f.map("metadata")?)
            }
            op::MESSAGE => self.message(f)?,
            op::DATA_END => Rec::DataEnd {
                crc: f.u32("data_section_crc")?,
            },
            op::FOOTER => {
                f.u64("summary_start")?;
                f.u64("summary_offset_start")?;
                f.u32("summary_crc")?;
                Rec::Footer { trailing: 0 }
            }
            op::CHUNK => Rec::Chunk,
            op::STATISTICS if strict => {
                statistics(f)?;
                Rec::Other
            }
            op::METADATA_INDEX if strict => {
                f.u64("offset")?;
                f.u64("length")?;
                f.string("name")?;
                Rec::Other
            }
            op::SUMMARY_OFFSET if strict => {
                let group = f.array::<1>("group_opcode")?[0];
                if group == 0 || group > op::DATA_END {
                    return Err(Bad::Field("group_opcode"));
                }
                f.u64("group_start")?;
                f.u64("group_length")?;
                Rec::Other
            }
            _ => Rec::Other,
        })
    }

    fn message(&self, f: &mut Fields<'_>) -> Result<Rec, Bad> {
        let channel = f.u16("channel_id")?;
        f.u32("sequence")?;
        let log_time = f.u64("log_time")?;
        f.u64("publish_time")?;
        let data = f.rest();
        let Some(&index) = self.by_id.get(&channel) else {
            return Err(Bad::Problem(Problem::UnknownChannel { channel }));
        };
        let value = serde_json::from_slice(data).map_err(|e| {
            Bad::Problem(Problem::BadJson {
                topic: self
                    .channels
                    .get(index)
                    .map_or_else(String::new, |c| c.topic.clone()),
                error: e.to_string(),
            })
        })?;
        Ok(Rec::Message {
            index,
            log_time,
            value,
        })
    }
}

/// Why a record's body did not parse.
enum Bad {
    Field(&'static str),
    Problem(Problem),
}

impl From<&'static str> for Bad {
    fn from(field: &'static str) -> Self {
        Bad::Field(field)
    }
}

fn schema(f: &mut Fields<'_>) -> Field<Schema> {
    let id = f.u16("id")?;
    if id == 0 {
        // Schema id 0 means "no schema"; no record has it.
        return Err("id");
    }
    Ok(Schema {
        id,
        name: f.string("name")?,
        encoding: f.string("encoding")?,
        data: f.bytes("data")?.to_vec(),
    })
}

fn channel(f: &mut Fields<'_>) -> Field<Channel> {
    Ok(Channel {
        id: f.u16("id")?,
        schema_id: f.u16("schema_id")?,
        topic: f.string("topic")?,
        encoding: f.string("message_encoding")?,
        metadata: f.map("metadata")?,
    })
}

fn statistics(f: &mut Fields<'_>) -> Field<()> {
    f.u64("message_count")?;
    f.u16("schema_count")?;
    for field in [
        "channel_count",
        "attachment_count",
        "metadata_count",
        "chunk_count",
    ] {
        f.u32(field)?;
    }
    f.u64("message_start_time")?;
    f.u64("message_end_time")?;
    let counts = f.bytes("channel_message_counts")?;
    if !counts.len().is_multiple_of(10) {
        return Err("channel_message_counts");
    }
    Ok(())
}

/// What follows a Footer: the closing magic, then `trailing` bytes.
fn closing_magic(after: &[u8]) -> Result<usize, Problem> {
    match after.get(..MAGIC.len()) {
        Some(m) if m == MAGIC => Ok(after.len() - MAGIC.len()),
        None if MAGIC.starts_with(after) => Err(Problem::MagicCut {
            left: after.len() as u64,
        }),
        _ => Err(Problem::NoClosingMagic),
    }
}
