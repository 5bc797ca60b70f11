//! LZF decompression (Marc Lehmann's format), used by PCD's `binary_compressed`.
//!
//! Written here because the `lzf` crate is deprecated; the format is two opcodes and every
//! read and back-reference is bounds-checked, so corrupt input is an error, never a panic.

/// Decompress `input` into exactly `expected_len` bytes; `None` on corrupt input.
pub fn decompress(input: &[u8], expected_len: usize) -> Option<Vec<u8>> {
    // LZF expands at most ~88x (a 3-byte back-reference yields 264 bytes): never trust a
    // header for the allocation.
    let mut out = Vec::with_capacity(expected_len.min(input.len().saturating_mul(90) + 64));
    let mut i = 0;
    while i < input.len() {
        let ctrl = input[i] as usize;
        i += 1;
        if ctrl < 32 {
            // Literal run of ctrl + 1 bytes.
            let n = ctrl + 1;
            let lit = input.get(i..i + n)?;
            if out.len() + n > expected_len {
                return None;
            }
            out.extend_from_slice(lit);
            i += n;
        } else {
            // Back-reference: length (ctrl >> 5) + 2, extended by one byte when 7.
            let mut len = ctrl >> 5;
            if len == 7 {
                len += *input.get(i)? as usize;
                i += 1;
            }
            len += 2;
            let offset = ((ctrl & 0x1f) << 8) + *input.get(i)? as usize + 1;
            i += 1;
            if offset > out.len() || out.len() + len > expected_len {
                return None;
            }
            let start = out.len() - offset;
            for k in 0..len {
                let b = out[start + k];
                out.push(b);
            }
        }
    }
    (out.len() == expected_len).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::decompress;

    #[test]
    fn literals_and_back_references() {
        // "abcabcabc": literal "abc" then a back-reference of 6 at offset 3.
        let data = [2, b'a', b'b', b'c', (4 << 5), 2];
        assert_eq!(decompress(&data, 9).unwrap(), b"abcabcabc");
        assert!(decompress(&data, 10).is_none());
        assert!(
            decompress(&[0x20, 50], 5).is_none(),
            "offset before the start"
        );
        assert!(decompress(&[5, 1], 6).is_none(), "truncated literal");
    }
}
