//! ROS1 bag v2.0, streamed: the records are read one after another from the file (a chunk at
//! a time in memory, decompressed with bz2 or lz4), so an unindexed bag (a recording that was
//! interrupted) and a truncated one read as far as their data go.
//!
//! Written here rather than with the `rosbag` crate: that crate maps the whole file into
//! memory (a 2 GB bag shows 2 GB resident once read) and slices it with the header's
//! `index_pos` unchecked, so an unindexed or truncated bag panics instead of reading what is
//! there. The format (wiki.ros.org/Bags/Format/2.0) is small: records of a header (fields
//! `name=value`, each prefixed by its u32 length) and data, both prefixed by u32 lengths.

pub mod records;

use crate::decode::Encoding;
use crate::error::BagError;
use crate::{Message, Messages, Topic};
use records::{field, field_u32, field_u64, fields, op, RecordReader};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The bag header's facts.
struct BagHeader {
    /// Where the index section starts (0 or past the end: not indexed).
    index_pos: u64,
}

fn open_reader(path: &Path) -> Result<(RecordReader, BagHeader), BagError> {
    let mut r = RecordReader::open(path, crate::ROS1_MAGIC.len() as u64)?;
    let rec = r
        .next_record()?
        .ok_or_else(|| BagError::format(path, Some(13), "the bag ends before its header record"))?;
    if rec.truncated {
        return Err(BagError::format(
            path,
            Some(rec.at),
            "the bag ends inside its header record: truncated before any message",
        ));
    }
    let f = fields(&rec.header).map_err(|m| BagError::format(path, Some(rec.at), m))?;
    if field(&f, "op").map(|v| v.first().copied()) != Some(Some(op::BAG_HEADER)) {
        return Err(BagError::format(
            path,
            Some(rec.at),
            "the first record is not a bag header",
        ));
    }
    let index_pos = field_u64(&f, "index_pos").unwrap_or(0);
    Ok((r, BagHeader { index_pos }))
}

/// The topics, from the index section when the bag has one, else by reading every chunk.
pub fn topics(path: &Path) -> Result<Vec<Topic>, BagError> {
    let (mut r, header) = open_reader(path)?;
    let indexed = header.index_pos > r.position() && header.index_pos < r.len();
    let mut conns: Vec<(u32, Topic)> = Vec::new();
    let mut add = |id: u32, t: Topic| {
        if !conns.iter().any(|(c, _)| *c == id) {
            conns.push((id, t));
        }
    };
    // A damaged index (or bytes appended after it) leaves every message intact: the
    // connections are then read from the chunks, as for an unindexed bag, and the damage is
    // reported by `trailing_damage`.
    let from_index = if indexed {
        index_connections(&mut r, path, header.index_pos).ok()
    } else {
        None
    };
    match from_index {
        Some(found) if !found.is_empty() => found.into_iter().for_each(|(id, t)| add(id, t)),
        _ => {
            for (id, t) in Ros1Stream::new(path, None)?.all_connections()? {
                add(id, t);
            }
        }
    }
    Ok(conns.into_iter().map(|(_, t)| t).collect())
}

/// The connection records of the index section.
fn index_connections(
    r: &mut RecordReader,
    path: &Path,
    index_pos: u64,
) -> Result<Vec<(u32, Topic)>, BagError> {
    r.seek(index_pos)?;
    let mut out = Vec::new();
    while let Some(rec) = r.next_record()? {
        if rec.truncated {
            return Err(BagError::format(
                path,
                Some(rec.at),
                "the index section ends inside this record",
            ));
        }
        let f = fields(&rec.header).map_err(|m| BagError::format(path, Some(rec.at), m))?;
        if field(&f, "op").and_then(|v| v.first().copied()) == Some(op::CONNECTION) {
            out.push(connection(path, rec.at, &f, &rec.data)?);
        }
    }
    Ok(out)
}

/// Damage after the last message: in the index section, or bytes after it. The messages
/// (which end where the index starts) are all readable; this says what is wrong past them.
pub fn trailing_damage(path: &Path) -> Option<String> {
    let (mut r, header) = open_reader(path).ok()?;
    let indexed = header.index_pos > r.position() && header.index_pos < r.len();
    if !indexed {
        return None;
    }
    index_connections(&mut r, path, header.index_pos)
        .err()
        .map(|e| e.to_string())
}

/// Stream the messages (of `filter`'s topics when given).
pub fn messages(path: &Path, filter: Option<Arc<Vec<String>>>) -> Result<Messages, BagError> {
    Ok(Box::new(Ros1Stream::new(path, filter)?))
}

fn connection(
    path: &Path,
    at: u64,
    header: &[(&str, &[u8])],
    data: &[u8],
) -> Result<(u32, Topic), BagError> {
    let id = field_u32(header, "conn")
        .ok_or_else(|| BagError::format(path, Some(at), "connection record without 'conn'"))?;
    let topic = field(header, "topic")
        .ok_or_else(|| BagError::format(path, Some(at), "connection record without 'topic'"))?;
    let d = fields(data).map_err(|m| BagError::format(path, Some(at), m))?;
    let msg_type = field(&d, "type").unwrap_or_default();
    Ok((
        id,
        Topic {
            name: String::from_utf8_lossy(topic).into_owned(),
            msg_type: String::from_utf8_lossy(msg_type).into_owned(),
            encoding: Encoding::Ros1,
        },
    ))
}

/// A chunk being read.
struct OpenChunk {
    data: Vec<u8>,
    pos: usize,
    at: u64,
    /// The file ended inside this chunk.
    truncated: bool,
}

/// The message stream of one bag.
struct Ros1Stream {
    path: PathBuf,
    reader: RecordReader,
    /// Where the chunk section ends.
    end: u64,
    conns: HashMap<u32, Arc<Topic>>,
    filter: Option<Arc<Vec<String>>>,
    chunk: Option<OpenChunk>,
    /// Inside an uncompressed chunk read straight from the file: where it ends.
    inline_end: Option<u64>,
    read: usize,
    done: bool,
}

impl Ros1Stream {
    fn new(path: &Path, filter: Option<Arc<Vec<String>>>) -> Result<Self, BagError> {
        let (reader, header) = open_reader(path)?;
        let end = if header.index_pos > reader.position() && header.index_pos <= reader.len() {
            header.index_pos
        } else {
            reader.len()
        };
        Ok(Self {
            path: path.to_path_buf(),
            reader,
            end,
            conns: HashMap::new(),
            filter,
            chunk: None,
            inline_end: None,
            read: 0,
            done: false,
        })
    }

    fn damaged(&self, e: BagError) -> BagError {
        match e {
            BagError::Format { path, at, message } => BagError::Format {
                path,
                at,
                message: format!(
                    "{message} ({} messages read before it; re-record, or use them as they are)",
                    self.read
                ),
            },
            other => other,
        }
    }

    /// Handle one record (top level or in a chunk); a message when it is one to yield.
    fn record(&mut self, at: u64, header: &[u8], data: &[u8]) -> Result<Option<Message>, BagError> {
        let path = self.path.as_path();
        let f = fields(header).map_err(|m| BagError::format(path, Some(at), m))?;
        match field(&f, "op").and_then(|v| v.first().copied()) {
            Some(op::CONNECTION) => {
                let (id, t) = connection(path, at, &f, data)?;
                self.conns.entry(id).or_insert_with(|| Arc::new(t));
                Ok(None)
            }
            Some(op::MESSAGE_DATA) => {
                let id = field_u32(&f, "conn").ok_or_else(|| {
                    BagError::format(path, Some(at), "message record without 'conn'")
                })?;
                let time = field_u64(&f, "time").ok_or_else(|| {
                    BagError::format(path, Some(at), "message record without 'time'")
                })?;
                let topic = self.conns.get(&id).cloned().ok_or_else(|| {
                    BagError::format(
                        path,
                        Some(at),
                        format!("message on connection {id}, which no connection record declared"),
                    )
                })?;
                if let Some(want) = &self.filter {
                    if !want.iter().any(|w| *w == topic.name) {
                        return Ok(None);
                    }
                }
                let sec = (time & 0xffff_ffff) as i64;
                let nsec = (time >> 32) as i64;
                Ok(Some(Message {
                    topic,
                    log_time_ns: sec * 1_000_000_000 + nsec,
                    data: data.to_vec(),
                }))
            }
            _ => Ok(None),
        }
    }

    fn step(&mut self) -> Result<Option<Message>, BagError> {
        loop {
            if let Some(mut chunk) = self.chunk.take() {
                let cut = || {
                    BagError::format(
                        &self.path,
                        Some(chunk.at),
                        "the bag ends inside this chunk: truncated",
                    )
                };
                if chunk.pos < chunk.data.len() {
                    let rec = match records::record_in(&chunk.data, chunk.pos) {
                        Ok(r) => r,
                        Err(_) if chunk.truncated => return Err(cut()),
                        Err(m) => {
                            return Err(BagError::format(
                                &self.path,
                                Some(chunk.at),
                                format!("in the chunk: {m}"),
                            ))
                        }
                    };
                    chunk.pos = rec.end;
                    let (h, d) = (
                        &chunk.data[rec.header.clone()],
                        &chunk.data[rec.data.clone()],
                    );
                    let out = self.record(chunk.at, h, d);
                    self.chunk = Some(chunk);
                    match out? {
                        Some(m) => return Ok(Some(m)),
                        None => continue,
                    }
                }
                if chunk.truncated {
                    return Err(cut());
                }
                continue;
            }
            if let Some(end) = self.inline_end {
                if self.reader.position() < end {
                    match self.inline_record()? {
                        Some(m) => return Ok(Some(m)),
                        None => continue,
                    }
                }
                self.inline_end = None;
                continue;
            }
            if self.reader.position() >= self.end {
                return Ok(None);
            }
            let Some(records::RecordHeader {
                at,
                header,
                data_len: n,
                truncated,
            }) = self.reader.next_header()?
            else {
                return Ok(None);
            };
            let f = fields(&header).map_err(|m| BagError::format(&self.path, Some(at), m))?;
            let is_chunk = field(&f, "op").and_then(|v| v.first().copied()) == Some(op::CHUNK);
            if is_chunk && field(&f, "compression") == Some(b"none") && !truncated {
                // Its records are in the file as they are: read them one by one, skipping
                // the data of messages not asked for.
                self.inline_end = Some(self.reader.position() + n);
                continue;
            }
            let rec = records::RawRecord {
                at,
                data: self.reader.read_data(n, at)?,
                header,
                truncated,
            };
            let f =
                fields(&rec.header).map_err(|m| BagError::format(&self.path, Some(rec.at), m))?;
            if field(&f, "op").and_then(|v| v.first().copied()) == Some(op::CHUNK) {
                let size = field_u32(&f, "size").unwrap_or(0) as usize;
                let compression = field(&f, "compression").unwrap_or(b"none");
                let data = records::decompress(compression, rec.data, size, rec.truncated)
                    .map_err(|m| BagError::format(&self.path, Some(rec.at), m))?;
                self.chunk = Some(OpenChunk {
                    data,
                    pos: 0,
                    at: rec.at,
                    truncated: rec.truncated,
                });
                continue;
            }
            if rec.truncated {
                return Err(BagError::format(
                    &self.path,
                    Some(rec.at),
                    "the bag ends inside this record: truncated",
                ));
            }
            let (h, d) = (rec.header, rec.data);
            if let Some(m) = self.record(rec.at, &h, &d)? {
                return Ok(Some(m));
            }
        }
    }

    /// The next record of an uncompressed chunk, read from the file; a message's data is
    /// read only when its topic is asked for.
    fn inline_record(&mut self) -> Result<Option<Message>, BagError> {
        let Some(records::RecordHeader {
            at,
            header,
            data_len: n,
            truncated,
        }) = self.reader.next_header()?
        else {
            return Ok(None);
        };
        if truncated {
            return Err(BagError::format(
                &self.path,
                Some(at),
                "the bag ends inside this record: truncated",
            ));
        }
        let f = fields(&header).map_err(|m| BagError::format(&self.path, Some(at), m))?;
        let is_message = field(&f, "op").and_then(|v| v.first().copied()) == Some(op::MESSAGE_DATA);
        if is_message {
            let wanted = match (
                &self.filter,
                field_u32(&f, "conn").and_then(|c| self.conns.get(&c)),
            ) {
                (Some(want), Some(t)) => want.iter().any(|w| *w == t.name),
                _ => true,
            };
            if !wanted {
                self.reader.skip_data(n)?;
                return Ok(None);
            }
        }
        let data = self.reader.read_data(n, at)?;
        self.record(at, &header, &data)
    }

    /// Every connection record, read to the end (for the topics of an unindexed bag);
    /// damage after some connections ends the search with those.
    fn all_connections(mut self) -> Result<Vec<(u32, Topic)>, BagError> {
        // A filter that matches nothing: messages are skipped without copying their data.
        self.filter = Some(Arc::new(Vec::new()));
        loop {
            match self.step() {
                Ok(Some(_)) => continue,
                Ok(None) => break,
                Err(e) if self.conns.is_empty() => return Err(e),
                Err(_) => break,
            }
        }
        let mut all: Vec<(u32, Topic)> = self
            .conns
            .iter()
            .map(|(id, t)| (*id, (**t).clone()))
            .collect();
        all.sort_by_key(|(id, _)| *id);
        Ok(all)
    }
}

impl Iterator for Ros1Stream {
    type Item = Result<Message, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.step() {
            Ok(Some(m)) => {
                self.read += 1;
                Some(Ok(m))
            }
            Ok(None) => {
                self.done = true;
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(self.damaged(e)))
            }
        }
    }
}
