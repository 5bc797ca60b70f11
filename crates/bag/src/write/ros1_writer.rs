//! A ROS1 bag v2.0 writer: uncompressed chunks of about [`CHUNK_BYTES`], each followed by its
//! index data, then the connections and chunk infos, and the header rewritten with
//! `index_pos` (the layout `rosbag record` produces, so `rosbag info` and `rosbags` read it).

use super::schema::Schema;
use crate::error::BagError;
use crate::ros1::records::op;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// A chunk is closed once it holds this many bytes (rosbag's default is 768 kB).
pub const CHUNK_BYTES: usize = 768 * 1024;
/// The bag header record is padded to this many bytes, so it can be rewritten in place.
const HEADER_BYTES: usize = 4096;

struct Connection {
    topic: String,
    schema: Schema,
}

struct ChunkInfo {
    pos: u64,
    start: u64,
    end: u64,
    counts: Vec<(u32, u32)>,
}

/// Writes one bag.
pub struct Ros1Writer {
    path: PathBuf,
    file: BufWriter<std::fs::File>,
    pos: u64,
    connections: Vec<Connection>,
    chunk: Vec<u8>,
    /// Per connection in the open chunk: (time, offset in the chunk).
    index: Vec<Vec<(u64, u32)>>,
    written_connections: Vec<bool>,
    chunks: Vec<ChunkInfo>,
}

fn push_field(h: &mut Vec<u8>, name: &str, value: &[u8]) {
    h.extend_from_slice(&((name.len() + 1 + value.len()) as u32).to_le_bytes());
    h.extend_from_slice(name.as_bytes());
    h.push(b'=');
    h.extend_from_slice(value);
}

fn record(out: &mut Vec<u8>, header: &[u8], data: &[u8]) {
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

fn ros_time(ns: u64) -> [u8; 8] {
    let sec = (ns / 1_000_000_000) as u32;
    let nsec = (ns % 1_000_000_000) as u32;
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&sec.to_le_bytes());
    b[4..].copy_from_slice(&nsec.to_le_bytes());
    b
}

impl Ros1Writer {
    /// Create `path`.
    pub fn create(path: &Path) -> Result<Self, BagError> {
        let file = std::fs::File::create(path).map_err(|e| BagError::Write {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut w = Self {
            path: path.to_path_buf(),
            file: BufWriter::with_capacity(1 << 20, file),
            pos: 0,
            connections: Vec::new(),
            chunk: Vec::new(),
            index: Vec::new(),
            written_connections: Vec::new(),
            chunks: Vec::new(),
        };
        w.put(crate::ROS1_MAGIC)?;
        let header = w.bag_header(0, 0, 0);
        w.put(&header)?;
        Ok(w)
    }

    fn io(&self, e: std::io::Error) -> BagError {
        BagError::Write {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    fn put(&mut self, b: &[u8]) -> Result<(), BagError> {
        self.file.write_all(b).map_err(|e| self.io(e))?;
        self.pos += b.len() as u64;
        Ok(())
    }

    fn bag_header(&self, index_pos: u64, conns: u32, chunks: u32) -> Vec<u8> {
        let mut h = Vec::new();
        push_field(&mut h, "index_pos", &index_pos.to_le_bytes());
        push_field(&mut h, "conn_count", &conns.to_le_bytes());
        push_field(&mut h, "chunk_count", &chunks.to_le_bytes());
        push_field(&mut h, "op", &[op::BAG_HEADER]);
        let pad = HEADER_BYTES - 8 - h.len();
        let mut out = Vec::new();
        record(&mut out, &h, &vec![b' '; pad]);
        out
    }

    fn connection_record(&self, id: u32, out: &mut Vec<u8>) {
        let c = &self.connections[id as usize];
        let mut h = Vec::new();
        push_field(&mut h, "topic", c.topic.as_bytes());
        push_field(&mut h, "conn", &id.to_le_bytes());
        push_field(&mut h, "op", &[op::CONNECTION]);
        let mut d = Vec::new();
        push_field(&mut d, "topic", c.topic.as_bytes());
        push_field(&mut d, "type", c.schema.ros1_name.as_bytes());
        push_field(&mut d, "md5sum", c.schema.md5.as_bytes());
        push_field(
            &mut d,
            "message_definition",
            c.schema.ros1_definition.as_bytes(),
        );
        if c.topic == "/tf_static" {
            push_field(&mut d, "latching", b"1");
        }
        record(out, &h, &d);
    }

    /// Declare a topic; its connection id.
    pub fn add_topic(&mut self, topic: &str, schema: Schema) -> u32 {
        self.connections.push(Connection {
            topic: topic.to_string(),
            schema,
        });
        self.index.push(Vec::new());
        self.written_connections.push(false);
        (self.connections.len() - 1) as u32
    }

    /// Write one message recorded at `time_ns` (not negative: ROS1 time is unsigned).
    pub fn write(&mut self, conn: u32, time_ns: i64, data: &[u8]) -> Result<(), BagError> {
        let time = u64::try_from(time_ns).map_err(|_| BagError::Write {
            path: self.path.clone(),
            message: format!("a record time of {time_ns} ns: ROS1 times cannot be negative"),
        })?;
        if !self.written_connections[conn as usize] {
            self.written_connections[conn as usize] = true;
            let mut rec = Vec::new();
            self.connection_record(conn, &mut rec);
            self.chunk.extend_from_slice(&rec);
        }
        let offset = self.chunk.len() as u32;
        let mut h = Vec::new();
        push_field(&mut h, "op", &[op::MESSAGE_DATA]);
        push_field(&mut h, "conn", &conn.to_le_bytes());
        push_field(&mut h, "time", &ros_time(time));
        record(&mut self.chunk, &h, data);
        self.index[conn as usize].push((time, offset));
        if self.chunk.len() >= CHUNK_BYTES {
            self.flush_chunk()?;
        }
        Ok(())
    }

    fn flush_chunk(&mut self) -> Result<(), BagError> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let pos = self.pos;
        let mut h = Vec::new();
        push_field(&mut h, "compression", b"none");
        push_field(&mut h, "size", &(self.chunk.len() as u32).to_le_bytes());
        push_field(&mut h, "op", &[op::CHUNK]);
        let chunk = std::mem::take(&mut self.chunk);
        let mut out = Vec::with_capacity(chunk.len() + 64);
        record(&mut out, &h, &chunk);
        let (mut start, mut end) = (u64::MAX, 0);
        let mut counts = Vec::new();
        for (conn, entries) in self.index.iter_mut().enumerate() {
            if entries.is_empty() {
                continue;
            }
            let mut ih = Vec::new();
            push_field(&mut ih, "op", &[op::INDEX_DATA]);
            push_field(&mut ih, "ver", &1u32.to_le_bytes());
            push_field(&mut ih, "conn", &(conn as u32).to_le_bytes());
            push_field(&mut ih, "count", &(entries.len() as u32).to_le_bytes());
            let mut d = Vec::with_capacity(entries.len() * 12);
            for (t, o) in entries.iter() {
                d.extend_from_slice(&ros_time(*t));
                d.extend_from_slice(&o.to_le_bytes());
                start = start.min(*t);
                end = end.max(*t);
            }
            record(&mut out, &ih, &d);
            counts.push((conn as u32, entries.len() as u32));
            entries.clear();
        }
        self.put(&out)?;
        self.chunks.push(ChunkInfo {
            pos,
            start,
            end,
            counts,
        });
        Ok(())
    }

    /// Close the last chunk, write the index section and the final header.
    pub fn finish(mut self) -> Result<(), BagError> {
        self.flush_chunk()?;
        let index_pos = self.pos;
        let mut out = Vec::new();
        for id in 0..self.connections.len() as u32 {
            self.connection_record(id, &mut out);
        }
        for c in &self.chunks {
            let mut h = Vec::new();
            push_field(&mut h, "op", &[op::CHUNK_INFO]);
            push_field(&mut h, "ver", &1u32.to_le_bytes());
            push_field(&mut h, "chunk_pos", &c.pos.to_le_bytes());
            push_field(&mut h, "start_time", &ros_time(c.start));
            push_field(&mut h, "end_time", &ros_time(c.end));
            push_field(&mut h, "count", &(c.counts.len() as u32).to_le_bytes());
            let mut d = Vec::new();
            for (conn, n) in &c.counts {
                d.extend_from_slice(&conn.to_le_bytes());
                d.extend_from_slice(&n.to_le_bytes());
            }
            record(&mut out, &h, &d);
        }
        self.put(&out)?;
        let header = self.bag_header(
            index_pos,
            self.connections.len() as u32,
            self.chunks.len() as u32,
        );
        self.file
            .seek(SeekFrom::Start(crate::ROS1_MAGIC.len() as u64))
            .map_err(|e| self.io(e))?;
        self.file.write_all(&header).map_err(|e| self.io(e))?;
        self.file.flush().map_err(|e| self.io(e))?;
        Ok(())
    }
}
