//! Cell keys: OctoMap's addressing of a tree 16 levels deep, three 16-bit integers whose
//! bits, from the top, choose the child at each level.

/// Levels below the root; a key at this depth is a leaf of the finest resolution.
pub const DEPTH: u8 = 16;

/// The key of the cell whose lower corner is at the origin (OctoMap's `tree_max_val`).
pub const CENTER: i32 = 1 << (DEPTH - 1);

/// A cell at the finest depth: x, y and z indices, `CENTER` at the origin.
pub type Key = [u16; 3];

/// The key of the finest cell holding coordinate `c` on one axis, or `None` outside the
/// tree (OctoMap's `coordToKeyChecked`).
pub fn axis_key(c: f64, inverse_resolution: f64) -> Option<u16> {
    let k = (c * inverse_resolution).floor();
    if !(k >= -(CENTER as f64) && k < CENTER as f64) {
        return None;
    }
    Some((k as i32 + CENTER) as u16)
}

/// The key of the finest cell holding `p`, or `None` outside the tree (or for NaN).
pub fn key_of(p: [f64; 3], inverse_resolution: f64) -> Option<Key> {
    Some([
        axis_key(p[0], inverse_resolution)?,
        axis_key(p[1], inverse_resolution)?,
        axis_key(p[2], inverse_resolution)?,
    ])
}

/// The centre of the finest cell `k` on one axis.
pub fn axis_center(k: u16, resolution: f64) -> f64 {
    (f64::from(k) - f64::from(CENTER as u16) + 0.5) * resolution
}

/// The centre of the finest cell `key`.
pub fn center_of(key: Key, resolution: f64) -> [f64; 3] {
    [
        axis_center(key[0], resolution),
        axis_center(key[1], resolution),
        axis_center(key[2], resolution),
    ]
}

/// Which of a node's eight children at `level` (0: the root's) holds `key`: bit 0 from x,
/// bit 1 from y, bit 2 from z (OctoMap's `computeChildIdx`).
pub fn child_index(key: Key, level: u8) -> usize {
    let bit = DEPTH - 1 - level;
    (((key[0] >> bit) & 1) | (((key[1] >> bit) & 1) << 1) | (((key[2] >> bit) & 1) << 2)) as usize
}

/// How many levels below the root two keys share a node: 16 for the same key, 0 when they
/// part at the root's children.
pub fn shared_levels(a: Key, b: Key) -> u8 {
    let diff = (a[0] ^ b[0]) | (a[1] ^ b[1]) | (a[2] ^ b[2]);
    diff.leading_zeros() as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_octomaps_floor_and_offset() {
        let inv = 10.0;
        assert_eq!(axis_key(0.0, inv), Some(32768));
        assert_eq!(axis_key(0.09999, inv), Some(32768));
        assert_eq!(axis_key(-0.00001, inv), Some(32767));
        assert_eq!(axis_key(f64::NAN, inv), None);
        assert_eq!(axis_key(4000.0, inv), None);
        assert!((axis_center(32768, 0.1) - 0.05).abs() < 1e-12);
        let k = key_of([1.23, -4.56, 7.89], inv).unwrap();
        let c = center_of(k, 0.1);
        assert!((c[0] - 1.25).abs() < 1e-9 && (c[1] + 4.55).abs() < 1e-9);
    }

    #[test]
    fn children_are_chosen_from_the_top_bit_down() {
        let k: Key = [0x8000, 0x0000, 0x8000];
        assert_eq!(child_index(k, 0), 0b101);
        assert_eq!(child_index(k, 1), 0);
        assert_eq!(shared_levels(k, k), 16);
        assert_eq!(shared_levels(k, [0x8000, 0x0001, 0x8000]), 15);
        assert_eq!(shared_levels(k, [0x0000, 0x0000, 0x8000]), 0);
    }
}
