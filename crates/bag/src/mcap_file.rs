//! MCAP, streamed with the `mcap` crate's reader (chunk CRCs and the data section's checked),
//! ROS2 CDR or ROS1 message encoding.

use crate::decode::Encoding;
use crate::error::BagError;
use crate::{Message, Messages, Topic};
use std::collections::HashMap;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn encoding_of(path: &Path, message_encoding: &str) -> Result<Encoding, BagError> {
    match message_encoding {
        "cdr" => Ok(Encoding::Cdr),
        "ros1" => Ok(Encoding::Ros1),
        other => Err(BagError::format(
            path,
            None,
            format!("message encoding '{other}' is neither ROS2 'cdr' nor 'ros1'"),
        )),
    }
}

fn open(path: &Path) -> Result<(std::fs::File, u64), BagError> {
    let err = |e| BagError::Open {
        path: path.to_path_buf(),
        source: e,
    };
    let f = std::fs::File::open(path).map_err(err)?;
    let len = f.metadata().map_err(err)?.len();
    Ok((f, len))
}

fn reader_options(len: u64) -> mcap::sans_io::LinearReaderOptions {
    mcap::sans_io::LinearReaderOptions::default()
        // A chunk is checked whole before any of its messages is given out: a flipped byte in
        // an uncompressed chunk would otherwise reach the caller before its CRC is compared.
        .with_prevalidate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        // A damaged length cannot make it allocate without bound: no record (a chunk once
        // decompressed included) is taken to be longer than 64 times the file, within
        // [16 MB, 1 GB] (point clouds compress 1.5-3x).
        .with_record_length_limit(record_limit(len))
}

/// The longest record accepted from a file of `len` bytes.
fn record_limit(len: u64) -> usize {
    const MIN: u64 = 16 << 20;
    const MAX: u64 = 1 << 30;
    usize::try_from(len.saturating_mul(64).clamp(MIN, MAX)).unwrap_or(usize::MAX)
}

/// Stream the messages (of `filter`'s topics when given).
pub fn messages(path: &Path, filter: Option<Arc<Vec<String>>>) -> Result<Messages, BagError> {
    let (f, len) = open(path)?;
    let reader = mcap::io::MessageReader::new_with_options(
        BufReader::with_capacity(1 << 16, f),
        reader_options(len),
    );
    let path: PathBuf = path.to_path_buf();
    let mut topics: HashMap<u16, Arc<Topic>> = HashMap::new();
    let mut reader = reader;
    let mut read = 0usize;
    let mut done = false;
    Ok(Box::new(std::iter::from_fn(move || loop {
        if done {
            return None;
        }
        // The `mcap` crate's reader can panic on damaged input (an overflow in its chunk
        // bookkeeping, found by fuzzing; release builds wrap instead): a damaged file is an
        // error here, never a crash.
        let next = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.next()));
        let Ok(next) = next else {
            done = true;
            return Some(Err(BagError::format(
                &path,
                None,
                format!("the MCAP reader failed on damaged data ({read} messages read before it)"),
            )));
        };
        let m = match next {
            None => {
                done = true;
                return None;
            }
            Some(Err(e)) => {
                done = true;
                return Some(Err(BagError::format(
                    &path,
                    None,
                    format!(
                        "{e} ({read} messages read before it; the MCAP is damaged or truncated)"
                    ),
                )));
            }
            Some(Ok(m)) => m,
        };
        if let Some(want) = &filter {
            if !want.iter().any(|w| *w == m.channel.topic) {
                continue;
            }
        }
        let topic = match topics.get(&m.channel.id) {
            Some(t) => t.clone(),
            None => {
                let encoding = match encoding_of(&path, &m.channel.message_encoding) {
                    Ok(e) => e,
                    Err(e) => {
                        done = true;
                        return Some(Err(e));
                    }
                };
                let t = Arc::new(Topic {
                    name: m.channel.topic.clone(),
                    msg_type: m
                        .channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default(),
                    encoding,
                });
                topics.insert(m.channel.id, t.clone());
                t
            }
        };
        read += 1;
        return Some(Ok(Message {
            topic,
            log_time_ns: m.log_time as i64,
            data: m.data.into_owned(),
        }));
    })))
}

/// Bytes of the footer record (opcode, length, two offsets, a CRC) and the closing magic.
const FOOTER_BYTES: u64 = 1 + 8 + 8 + 8 + 4;
const MAGIC_BYTES: u64 = 8;

/// The channels listed in the summary section, `None` when the file has no usable summary.
fn summary_topics(path: &Path) -> Result<Option<Vec<Topic>>, BagError> {
    let (mut f, len) = open(path)?;
    if len < FOOTER_BYTES + MAGIC_BYTES + 8 {
        return Ok(None);
    }
    let footer_at = len - FOOTER_BYTES - MAGIC_BYTES;
    let mut tail = vec![0u8; (FOOTER_BYTES + MAGIC_BYTES) as usize];
    let io = |e| BagError::Open {
        path: path.to_path_buf(),
        source: e,
    };
    f.seek(SeekFrom::Start(footer_at)).map_err(io)?;
    f.read_exact(&mut tail).map_err(io)?;
    if tail[0] != mcap::records::op::FOOTER || &tail[FOOTER_BYTES as usize..] != crate::MCAP_MAGIC {
        return Ok(None);
    }
    let summary_start = u64::from_le_bytes(tail[9..17].try_into().unwrap_or_default());
    if summary_start == 0 || summary_start >= footer_at {
        return Ok(None);
    }
    let mut summary = vec![0u8; (footer_at - summary_start) as usize];
    f.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    f.read_exact(&mut summary).map_err(io)?;
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels = Vec::new();
    let mut pos = 0usize;
    while pos + 9 <= summary.len() {
        let opcode = summary[pos];
        let n = u64::from_le_bytes(summary[pos + 1..pos + 9].try_into().unwrap_or_default());
        let Some(end) = usize::try_from(n)
            .ok()
            .and_then(|n| (pos + 9).checked_add(n))
            .filter(|&e| e <= summary.len())
        else {
            return Ok(None);
        };
        match mcap::parse_record(opcode, &summary[pos + 9..end]) {
            Ok(mcap::records::Record::Schema { header, .. }) => {
                schemas.insert(header.id, header.name);
            }
            Ok(mcap::records::Record::Channel(c)) => channels.push(c),
            Ok(_) => {}
            Err(_) => return Ok(None),
        }
        pos = end;
    }
    let mut out = Vec::new();
    for c in channels {
        out.push(Topic {
            msg_type: schemas.get(&c.schema_id).cloned().unwrap_or_default(),
            encoding: encoding_of(path, &c.message_encoding)?,
            name: c.topic,
        });
    }
    Ok(Some(out))
}

/// The topics: from the summary, or by reading the file when it has none.
pub fn topics(path: &Path) -> Result<Vec<Topic>, BagError> {
    if let Some(t) = summary_topics(path)? {
        if !t.is_empty() {
            return Ok(t);
        }
    }
    let mut out: Vec<Topic> = Vec::new();
    for m in messages(path, None)? {
        match m {
            Ok(m) => {
                if !out.iter().any(|t| t.name == m.topic.name) {
                    out.push((*m.topic).clone());
                }
            }
            Err(e) if out.is_empty() => return Err(e),
            Err(_) => break,
        }
    }
    Ok(out)
}
