//! Message decoding without ROS: the two wire formats (ROS1 serialisation and ROS2's CDR)
//! behind one reader, and the messages lidarcal uses.
//!
//! ROS1 serialisation: little endian, packed (no alignment), strings and sequences prefixed
//! by a u32 length, strings without a terminator, `Header` = seq, stamp, frame_id.
//! CDR (XCDR1, as ROS2's rmw writes it): a 4-byte encapsulation header (byte 1 = 1 for little
//! endian), every primitive aligned to its size counted from the end of that header, strings
//! with a u32 length that includes their NUL, `Header` = stamp (i32 s, u32 ns), frame_id.

pub mod geometry;
pub mod livox;
pub mod pointcloud2;

use crate::error::DecodeError;

/// How a message's bytes are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// ROS1 serialisation (`.bag`).
    Ros1,
    /// ROS2 CDR (`.db3`, `.mcap` with `cdr` message encoding).
    Cdr,
}

/// A message's `std_msgs/Header`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// Stamp [ns] (may be negative in ROS2).
    pub stamp_ns: i64,
    /// The frame the data are in.
    pub frame_id: String,
}

/// Reads one message's fields in order.
#[derive(Clone, Debug)]
pub struct MsgReader<'a> {
    data: &'a [u8],
    pos: usize,
    /// Where CDR alignment counts from (after the encapsulation header).
    origin: usize,
    encoding: Encoding,
    big_endian: bool,
}

impl<'a> MsgReader<'a> {
    /// A reader of `data` in `encoding` (reads the CDR encapsulation header).
    pub fn new(data: &'a [u8], encoding: Encoding) -> Result<Self, DecodeError> {
        let mut r = Self {
            data,
            pos: 0,
            origin: 0,
            encoding,
            big_endian: false,
        };
        if encoding == Encoding::Cdr {
            let head = r.bytes(4, "the CDR encapsulation header")?;
            r.big_endian = match head[1] {
                0 | 2 => true,
                1 | 3 => false,
                k => {
                    return Err(DecodeError::new(
                        1,
                        format!("unknown CDR encapsulation kind {k} (expected 0-3)"),
                    ))
                }
            };
            r.origin = 4;
        }
        Ok(r)
    }

    /// The wire format.
    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    /// Byte position in the message.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// Skip CDR padding before a primitive of `size` bytes (nothing in ROS1).
    pub fn align(&mut self, size: usize) -> Result<(), DecodeError> {
        if self.encoding == Encoding::Cdr && size > 1 {
            let rel = self.pos - self.origin;
            let pad = (size - rel % size) % size;
            self.bytes(pad, "alignment padding")?;
        }
        Ok(())
    }

    /// The next `n` bytes, unaligned.
    pub fn bytes(&mut self, n: usize, what: &str) -> Result<&'a [u8], DecodeError> {
        if n > self.remaining() {
            return Err(DecodeError::new(
                self.pos,
                format!(
                    "message ends reading {what}: {n} bytes needed, {} left",
                    self.remaining()
                ),
            ));
        }
        let out = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], DecodeError> {
        self.align(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(self.bytes(N, what)?);
        if self.big_endian {
            a.reverse();
        }
        Ok(a)
    }

    /// A `uint8`.
    pub fn u8(&mut self, what: &str) -> Result<u8, DecodeError> {
        Ok(self.bytes(1, what)?[0])
    }

    /// A `bool` (any non-zero byte is true).
    pub fn bool(&mut self, what: &str) -> Result<bool, DecodeError> {
        Ok(self.u8(what)? != 0)
    }

    /// A `uint32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    /// An `int32`.
    pub fn i32(&mut self, what: &str) -> Result<i32, DecodeError> {
        Ok(i32::from_le_bytes(self.array(what)?))
    }

    /// A `uint64`.
    pub fn u64(&mut self, what: &str) -> Result<u64, DecodeError> {
        Ok(u64::from_le_bytes(self.array(what)?))
    }

    /// A `float32`.
    pub fn f32(&mut self, what: &str) -> Result<f32, DecodeError> {
        Ok(f32::from_le_bytes(self.array(what)?))
    }

    /// A `float64`.
    pub fn f64(&mut self, what: &str) -> Result<f64, DecodeError> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }

    /// A sequence length, checked against what is left assuming `min_element` bytes each.
    pub fn seq_len(&mut self, min_element: usize, what: &str) -> Result<usize, DecodeError> {
        let at = self.pos;
        let n = self.u32(what)? as usize;
        if n.saturating_mul(min_element) > self.remaining() {
            return Err(DecodeError::new(
                at,
                format!(
                    "{what}: length {n} does not fit in the {} bytes left",
                    self.remaining()
                ),
            ));
        }
        Ok(n)
    }

    /// A `string`.
    pub fn string(&mut self, what: &str) -> Result<String, DecodeError> {
        let n = self.seq_len(1, what)?;
        let mut s = self.bytes(n, what)?;
        if self.encoding == Encoding::Cdr {
            // The length counts a terminating NUL.
            if let Some((&0, head)) = s.split_last() {
                s = head;
            }
        }
        Ok(String::from_utf8_lossy(s).into_owned())
    }

    /// A `uint8[]` (no copy).
    pub fn byte_seq(&mut self, what: &str) -> Result<&'a [u8], DecodeError> {
        let n = self.seq_len(1, what)?;
        self.bytes(n, what)
    }

    /// A `builtin_interfaces/Time` (ROS2: i32 s, u32 ns) or ROS1 `time` (u32 s, u32 ns) [ns].
    pub fn time(&mut self, what: &str) -> Result<i64, DecodeError> {
        let sec = match self.encoding {
            Encoding::Ros1 => self.u32(what)? as i64,
            Encoding::Cdr => self.i32(what)? as i64,
        };
        let nsec = self.u32(what)? as i64;
        Ok(sec * 1_000_000_000 + nsec)
    }

    /// A `std_msgs/Header`.
    pub fn header(&mut self) -> Result<Header, DecodeError> {
        if self.encoding == Encoding::Ros1 {
            self.u32("header.seq")?;
        }
        let stamp_ns = self.time("header.stamp")?;
        let frame_id = self.string("header.frame_id")?;
        Ok(Header { stamp_ns, frame_id })
    }
}

/// Seconds of a stamp in nanoseconds. Exact division when the count fits a double's mantissa
/// (so `1.234567800` written as text and 1234567800 ns give the same double), seconds plus the
/// fraction otherwise.
pub fn seconds(ns: i64) -> f64 {
    const EXACT: i64 = 1 << 53;
    if ns.abs() < EXACT {
        ns as f64 / 1e9
    } else {
        let sec = ns.div_euclid(1_000_000_000);
        let frac = ns.rem_euclid(1_000_000_000);
        sec as f64 + frac as f64 / 1e9
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_from_the_end_of_the_encapsulation_header() {
        // header, u8 at 4 (offset 0), a u32 at 8 (offset 4), then an f64 at 12 (offset 8).
        let mut b = vec![0u8, 1, 0, 0, 7, 0, 0, 0];
        b.extend_from_slice(&42u32.to_le_bytes());
        b.extend_from_slice(&1.5f64.to_le_bytes());
        let mut r = MsgReader::new(&b, Encoding::Cdr).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.u32("b").unwrap(), 42);
        assert_eq!(r.f64("c").unwrap(), 1.5);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn big_endian_cdr_is_read() {
        let mut b = vec![0u8, 0, 0, 0];
        b.extend_from_slice(&42u32.to_be_bytes());
        let mut r = MsgReader::new(&b, Encoding::Cdr).unwrap();
        assert_eq!(r.u32("b").unwrap(), 42);
    }

    #[test]
    fn a_length_past_the_end_is_an_error_not_an_allocation() {
        let b = u32::MAX.to_le_bytes();
        let mut r = MsgReader::new(&b, Encoding::Ros1).unwrap();
        let e = r.string("frame_id").unwrap_err();
        assert!(e.to_string().contains("frame_id"), "{e}");
    }

    #[test]
    fn seconds_of_small_stamps_match_their_decimal_text() {
        for ns in [0i64, 1_234_567_800, 59_999_999_999, -120_000_000, 7] {
            let text = format!(
                "{}.{:09}",
                ns.div_euclid(1_000_000_000),
                ns.rem_euclid(1_000_000_000)
            );
            if ns >= 0 {
                assert_eq!(seconds(ns), text.parse::<f64>().unwrap(), "{ns}");
            }
        }
        let epoch = 1_700_000_000_123_456_789i64;
        assert!((seconds(epoch) - 1_700_000_000.123_456_8).abs() < 1e-6);
    }
}
