//! OctoMap's `.bt` reader on arbitrary bytes: an error or a tree, never a panic; a tree read
//! is written again and reads back to the same leaves.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lidarcal_octree::{OccupancyParams, Octree};

fuzz_target!(|data: &[u8]| {
    let params = OccupancyParams::default();
    if let Ok(tree) = Octree::read_bt(&mut &data[..], &params) {
        let mut out = Vec::new();
        tree.write_bt(&mut out).expect("writing to memory");
        let back = Octree::read_bt(&mut out.as_slice(), &params).expect("its own output reads");
        assert_eq!(back.leaf_counts().occupied_finest, tree.leaf_counts().occupied_finest);
    }
});
