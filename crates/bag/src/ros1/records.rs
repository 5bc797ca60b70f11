//! The record layer of a ROS1 bag: `<u32 header_len><header><u32 data_len><data>`, a header
//! being fields `<u32 len>name=value`.

use crate::error::BagError;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Record op codes.
pub mod op {
    /// A message.
    pub const MESSAGE_DATA: u8 = 0x02;
    /// The bag header.
    pub const BAG_HEADER: u8 = 0x03;
    /// A chunk's index of one connection.
    pub const INDEX_DATA: u8 = 0x04;
    /// A chunk of records.
    pub const CHUNK: u8 = 0x05;
    /// What a chunk holds.
    pub const CHUNK_INFO: u8 = 0x06;
    /// A topic and its type.
    pub const CONNECTION: u8 = 0x07;
}

/// A record read from the file.
pub struct RawRecord {
    /// Its byte offset.
    pub at: u64,
    /// Its header bytes.
    pub header: Vec<u8>,
    /// Its data bytes.
    pub data: Vec<u8>,
    /// The file ended inside the data: `data` holds what there was.
    pub truncated: bool,
}

/// A record's header as read from the file, its data not yet read.
pub struct RecordHeader {
    /// The record's byte offset.
    pub at: u64,
    /// Its header bytes.
    pub header: Vec<u8>,
    /// Bytes of data that follow (clipped to the end of the file).
    pub data_len: u64,
    /// The file ends before the data does.
    pub truncated: bool,
}

/// A record inside a decompressed chunk.
pub struct InRecord {
    /// Header bytes.
    pub header: Range<usize>,
    /// Data bytes.
    pub data: Range<usize>,
    /// Where the next record starts.
    pub end: usize,
}

/// Reads records one after another from a file.
pub struct RecordReader {
    path: PathBuf,
    file: BufReader<std::fs::File>,
    pos: u64,
    len: u64,
}

/// A header longer than this is not a header (the largest, a connection's, is a few kB; the
/// data, a message definition, may be larger, but stays in the data part).
const MAX_HEADER: u64 = 1 << 20;

impl RecordReader {
    /// Open `path` and skip `start` bytes (the version line).
    pub fn open(path: &Path, start: u64) -> Result<Self, BagError> {
        let open = |e| BagError::Open {
            path: path.to_path_buf(),
            source: e,
        };
        let file = std::fs::File::open(path).map_err(open)?;
        let len = file.metadata().map_err(open)?.len();
        let mut r = Self {
            path: path.to_path_buf(),
            file: BufReader::with_capacity(1 << 16, file),
            pos: 0,
            len,
        };
        r.seek(start)?;
        Ok(r)
    }

    /// The file's length.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Where the next record starts.
    pub fn position(&self) -> u64 {
        self.pos
    }

    /// Go to `pos`.
    pub fn seek(&mut self, pos: u64) -> Result<(), BagError> {
        self.file
            .seek(SeekFrom::Start(pos))
            .map_err(|e| BagError::Open {
                path: self.path.clone(),
                source: e,
            })?;
        self.pos = pos;
        Ok(())
    }

    fn truncated(&self, at: u64, what: &str) -> BagError {
        BagError::format(
            &self.path,
            Some(at),
            format!(
                "the bag ends inside a record ({what}; file is {} bytes): truncated",
                self.len
            ),
        )
    }

    fn read_exact(&mut self, n: u64, at: u64, what: &str) -> Result<Vec<u8>, BagError> {
        if n > self.len - self.pos.min(self.len) {
            return Err(self.truncated(at, what));
        }
        // Filled by the read itself (no zeroing pass over a message of megabytes).
        let mut buf = Vec::with_capacity(n as usize);
        let got = (&mut self.file)
            .take(n)
            .read_to_end(&mut buf)
            .map_err(|_| self.truncated(at, what))?;
        if got as u64 != n {
            return Err(self.truncated(at, what));
        }
        self.pos += n;
        Ok(buf)
    }

    fn read_len(&mut self, at: u64, what: &str) -> Result<u64, BagError> {
        let mut b = [0u8; 4];
        if self.len - self.pos.min(self.len) < 4 {
            return Err(self.truncated(at, what));
        }
        self.file
            .read_exact(&mut b)
            .map_err(|_| self.truncated(at, what))?;
        self.pos += 4;
        Ok(u32::from_le_bytes(b) as u64)
    }

    /// The next record's header, `None` at the end of the file (zero bytes of padding at
    /// the end, a bag whose writer pre-allocated, are the end too): its offset, its header
    /// and its data length (clipped to the file, with `true` when clipped). Its data follows:
    /// [`RecordReader::read_data`] or [`RecordReader::skip_data`].
    pub fn next_header(&mut self) -> Result<Option<RecordHeader>, BagError> {
        let at = self.pos;
        if at >= self.len {
            return Ok(None);
        }
        let header_len = self.read_len(at, "a header length")?;
        if header_len == 0 {
            return Ok(None);
        }
        if header_len > MAX_HEADER {
            return Err(BagError::format(
                &self.path,
                Some(at),
                format!("a record header of {header_len} bytes: the file is damaged here"),
            ));
        }
        let header = self.read_exact(header_len, at, "a record header")?;
        let data_len = self.read_len(at, "a data length")?;
        let left = self.len - self.pos.min(self.len);
        Ok(Some(RecordHeader {
            at,
            header,
            data_len: data_len.min(left),
            truncated: data_len > left,
        }))
    }

    /// Read `n` bytes of data.
    pub fn read_data(&mut self, n: u64, at: u64) -> Result<Vec<u8>, BagError> {
        self.read_exact(n, at, "a record's data")
    }

    /// Skip `n` bytes of data without reading them.
    pub fn skip_data(&mut self, n: u64) -> Result<(), BagError> {
        let n = i64::try_from(n).map_err(|_| self.truncated(self.pos, "a record's data"))?;
        self.file.seek_relative(n).map_err(|e| BagError::Open {
            path: self.path.clone(),
            source: e,
        })?;
        self.pos += n as u64;
        Ok(())
    }

    /// The next record, `None` at the end of the file; a record cut short by the end of
    /// the file holds what there was (`truncated`).
    pub fn next_record(&mut self) -> Result<Option<RawRecord>, BagError> {
        let Some(RecordHeader {
            at,
            header,
            data_len: n,
            truncated,
        }) = self.next_header()?
        else {
            return Ok(None);
        };
        let data = self.read_data(n, at)?;
        Ok(Some(RawRecord {
            at,
            header,
            data,
            truncated,
        }))
    }
}

fn u32_at(b: &[u8], pos: usize) -> Option<usize> {
    let s = b.get(pos..pos.checked_add(4)?)?;
    Some(u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize)
}

/// The record at `pos` of a decompressed chunk.
pub fn record_in(chunk: &[u8], pos: usize) -> Result<InRecord, String> {
    let bad = || format!("a record at chunk byte {pos} runs past the chunk's end");
    let hl = u32_at(chunk, pos).ok_or_else(bad)?;
    let h0 = pos + 4;
    let h1 = h0
        .checked_add(hl)
        .filter(|&e| e <= chunk.len())
        .ok_or_else(bad)?;
    let dl = u32_at(chunk, h1).ok_or_else(bad)?;
    let d0 = h1 + 4;
    let d1 = d0
        .checked_add(dl)
        .filter(|&e| e <= chunk.len())
        .ok_or_else(bad)?;
    Ok(InRecord {
        header: h0..h1,
        data: d0..d1,
        end: d1,
    })
}

/// The fields of a record header (or of a connection's data).
pub fn fields(b: &[u8]) -> Result<Vec<(&str, &[u8])>, String> {
    let mut out = Vec::new();
    let mut pos = 0;
    while pos < b.len() {
        let n = u32_at(b, pos).ok_or("a header field length runs past the header")?;
        let s = b
            .get(pos + 4..(pos + 4).checked_add(n).ok_or("bad field length")?)
            .ok_or("a header field runs past the header")?;
        let eq = s
            .iter()
            .position(|&c| c == b'=')
            .ok_or("a header field without '='")?;
        let name = std::str::from_utf8(&s[..eq]).map_err(|_| "a header field name is not text")?;
        out.push((name, &s[eq + 1..]));
        pos += 4 + n;
    }
    Ok(out)
}

/// A field's value.
pub fn field<'a>(f: &[(&str, &'a [u8])], name: &str) -> Option<&'a [u8]> {
    f.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
}

/// A u32 field.
pub fn field_u32(f: &[(&str, &[u8])], name: &str) -> Option<u32> {
    let v = field(f, name)?;
    Some(u32::from_le_bytes(v.get(..4)?.try_into().ok()?))
}

/// A u64 field (also `time`: sec then nsec, as one little-endian u64).
pub fn field_u64(f: &[(&str, &[u8])], name: &str) -> Option<u64> {
    let v = field(f, name)?;
    Some(u64::from_le_bytes(v.get(..8)?.try_into().ok()?))
}

/// A chunk's data, decompressed to its stated `size` (at most: a damaged stream cannot make
/// it allocate more).
/// With `partial` (a chunk cut short by the end of the file) what decompresses is returned.
pub fn decompress(
    compression: &[u8],
    data: Vec<u8>,
    size: usize,
    partial: bool,
) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(size.min(1 << 28));
    let limit = size as u64 + 1;
    let result = match compression {
        b"none" => return Ok(data),
        b"bz2" => bzip2::read::BzDecoder::new(data.as_slice())
            .take(limit)
            .read_to_end(&mut out)
            .map_err(|e| format!("bz2 chunk does not decompress: {e}")),
        b"lz4" => lz4_flex::frame::FrameDecoder::new(data.as_slice())
            .take(limit)
            .read_to_end(&mut out)
            .map_err(|e| format!("lz4 chunk does not decompress: {e}")),
        other => {
            return Err(format!(
                "chunk compression '{}' is not one of none, bz2, lz4",
                String::from_utf8_lossy(other)
            ))
        }
    };
    if partial {
        return Ok(out);
    }
    result?;
    if out.len() != size {
        return Err(format!(
            "chunk decompresses to {} bytes, its header says {size}",
            out.len()
        ));
    }
    Ok(out)
}
