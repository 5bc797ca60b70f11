//! OctoMap's binary format, `.bt`: a text header (`# Octomap OcTree binary file`, `id
//! OcTree`, `size`, `res`, `data`), then the tree depth first from the root, two bytes a
//! node with children: two bits for each of its eight children (OctoMap's bit pairs `01`
//! occupied leaf and `10` free leaf, each read high bit first, `11` a node with children, `00` unknown), child 0 in the lowest bits, then each
//! child with children in turn. It keeps only each leaf's maximum-likelihood state, so nodes
//! whose eight children are leaves of one state are written as one leaf, as OctoMap's
//! `writeBinary` prunes them.

use crate::key::{Key, DEPTH};
use crate::tree::Part;
use crate::Octree;
use std::io::{BufRead, Write};

/// The first line OctoMap's readers check.
const HEADER: &str = "# Octomap OcTree binary file";

/// A node's state in the written tree.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Label {
    Occupied = 0b10,
    Free = 0b01,
    Inner = 0b11,
}

/// A `.bt` that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum BtError {
    /// The reader failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The bytes are not OctoMap's binary tree.
    #[error("not an OctoMap binary tree: {0}")]
    Format(String),
}

impl Octree {
    /// Write the tree as OctoMap's `.bt`.
    pub fn write_bt(&self, out: &mut impl Write) -> std::io::Result<()> {
        let labels: Vec<Vec<Label>> = self.parts().iter().map(Part::labels).collect();
        let mut size = 0;
        let mut root_bits = 0u16;
        for (part, labels) in self.parts().iter().zip(&labels) {
            if !part.is_empty() {
                // Each part's root is the tree's root, holding that part's child alone.
                size += part.written_nodes(0, labels) - 1;
                root_bits |= part.child_bits(0, labels);
            }
        }
        if !self.is_empty() {
            size += 1;
        }
        write!(
            out,
            "{HEADER}\n# (feel free to add / change comments, but leave the first line as it is!)\n#\nid OcTree\nsize {size}\nres {}\ndata\n",
            self.resolution()
        )?;
        if !self.is_empty() {
            let mut bytes = vec![(root_bits & 0xFF) as u8, (root_bits >> 8) as u8];
            for (part, labels) in self.parts().iter().zip(&labels) {
                if !part.is_empty() {
                    part.write_children(0, labels, &mut bytes);
                }
            }
            out.write_all(&bytes)?;
        }
        Ok(())
    }

    /// Read OctoMap's `.bt`: leaves take the clamping values of `params`' model (the file
    /// keeps only their state), inner nodes their largest child's.
    pub fn read_bt(
        input: &mut impl BufRead,
        params: &crate::OccupancyParams,
    ) -> Result<Self, BtError> {
        let mut line = String::new();
        input.read_line(&mut line)?;
        if !line.starts_with(HEADER) {
            return Err(BtError::Format(format!(
                "the first line is not \"{HEADER}\""
            )));
        }
        let (mut size, mut res) = (None::<u64>, None::<f64>);
        loop {
            line.clear();
            if input.read_line(&mut line)? == 0 {
                return Err(BtError::Format("the header ends before \"data\"".into()));
            }
            let mut words = line.split_whitespace();
            match words.next() {
                Some("data") => break,
                Some("id") => {
                    let id = words.next().unwrap_or("");
                    if id != "OcTree" {
                        return Err(BtError::Format(format!("tree type \"{id}\", not OcTree")));
                    }
                }
                Some("size") => size = words.next().and_then(|w| w.parse().ok()),
                Some("res") => res = words.next().and_then(|w| w.parse().ok()),
                _ => {}
            }
        }
        let res = res
            .filter(|r| *r > 0.0 && r.is_finite())
            .ok_or_else(|| BtError::Format("no positive \"res\" in the header".into()))?;
        let size = size.ok_or_else(|| BtError::Format("no \"size\" in the header".into()))?;
        let mut tree = Octree::new(&crate::OccupancyParams {
            resolution_m: res,
            ..params.clone()
        });
        if size == 0 {
            return Ok(tree);
        }
        let mut bytes = Vec::new();
        input.read_to_end(&mut bytes)?;
        let mut at = 0usize;
        tree.read_node(&bytes, &mut at, [0; 3], 0)?;
        tree.finish_read();
        Ok(tree)
    }

    fn read_node(
        &mut self,
        bytes: &[u8],
        at: &mut usize,
        key: Key,
        level: u8,
    ) -> Result<(), BtError> {
        if *at + 2 > bytes.len() {
            return Err(BtError::Format(format!(
                "the data end at byte {} inside a node",
                *at
            )));
        }
        let bits = u16::from(bytes[*at]) | (u16::from(bytes[*at + 1]) << 8);
        *at += 2;
        if level >= DEPTH && bits != 0 {
            return Err(BtError::Format(format!(
                "children below the finest depth at byte {}",
                *at - 2
            )));
        }
        let model = self.model();
        let bit = DEPTH - 1 - level;
        for c in 0..8u16 {
            let k = [
                key[0] | ((c & 1) << bit),
                key[1] | (((c >> 1) & 1) << bit),
                key[2] | (((c >> 2) & 1) << bit),
            ];
            match (bits >> (2 * c)) & 0b11 {
                0b10 => self.set_leaf(k, model.clamp_max, level + 1),
                0b01 => self.set_leaf(k, model.clamp_min, level + 1),
                0b11 => self.read_node(bytes, at, k, level + 1)?,
                _ => {}
            }
        }
        Ok(())
    }
}

impl Part {
    /// Every node's written state, children first (the root always inner).
    fn labels(&self) -> Vec<Label> {
        let mut labels = vec![Label::Free; self.arena_size()];
        if !self.is_empty() {
            self.label_node(0, 0, &mut labels);
        }
        labels
    }

    fn label_node(&self, i: u32, level: u8, labels: &mut [Label]) -> Label {
        let n = *self.node(i);
        let label = if n.mask == 0 {
            if self.classify(n.value) == crate::Occupancy::Occupied {
                Label::Occupied
            } else {
                Label::Free
            }
        } else {
            let mut same: Option<Label> = None;
            let mut collapsible = n.mask == 0xFF && level > 0;
            for c in 0..8 {
                if n.mask & (1 << c) != 0 {
                    let l = self.label_node(n.children + c, level + 1, labels);
                    collapsible &= l != Label::Inner && same.is_none_or(|s| s == l);
                    same = Some(l);
                }
            }
            match (collapsible, same) {
                (true, Some(l)) => l,
                _ => Label::Inner,
            }
        };
        labels[i as usize] = label;
        label
    }

    fn written_nodes(&self, i: u32, labels: &[Label]) -> u64 {
        let n = *self.node(i);
        let mut count = 1;
        if labels[i as usize] == Label::Inner {
            for c in 0..8 {
                if n.mask & (1 << c) != 0 {
                    count += self.written_nodes(n.children + c, labels);
                }
            }
        }
        count
    }

    /// A node's two bytes: each child's label in two bits, child 0 lowest.
    fn child_bits(&self, i: u32, labels: &[Label]) -> u16 {
        let n = *self.node(i);
        let mut bits = 0u16;
        for c in 0..8u32 {
            if n.mask & (1 << c) != 0 {
                bits |= (labels[(n.children + c) as usize] as u16) << (2 * c);
            }
        }
        bits
    }

    /// Each child with children of node `i`, depth first.
    fn write_children(&self, i: u32, labels: &[Label], out: &mut Vec<u8>) {
        let n = *self.node(i);
        for c in 0..8 {
            let child = n.children + c;
            if n.mask & (1 << c) != 0 && labels[child as usize] == Label::Inner {
                let bits = self.child_bits(child, labels);
                out.extend_from_slice(&[(bits & 0xFF) as u8, (bits >> 8) as u8]);
                self.write_children(child, labels, out);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::OccupancyParams;

    #[test]
    fn a_written_tree_reads_back_with_every_leafs_state() {
        let mut t = Octree::new(&OccupancyParams::default());
        let pts: Vec<[f64; 3]> = (0..400)
            .map(|i| {
                let a = f64::from(i) * 0.0157;
                [4.0 * a.cos(), 4.0 * a.sin(), 0.3 * (3.0 * a).sin()]
            })
            .collect();
        t.insert_scan([0.0, 0.0, 0.2], &pts, Some(30.0));
        let mut bytes = Vec::new();
        t.write_bt(&mut bytes).unwrap();
        assert!(bytes.starts_with(HEADER.as_bytes()));
        let back = Octree::read_bt(&mut bytes.as_slice(), &OccupancyParams::default()).unwrap();
        let (a, b) = (t.leaf_counts(), back.leaf_counts());
        assert_eq!(a.occupied_finest, b.occupied_finest);
        assert!(b.leaves <= a.leaves);
        let m = t.model();
        t.for_each_leaf(|k, d, v| {
            let w = back.search(k, d).expect("every leaf read back");
            assert_eq!(v > m.occupied, w > m.occupied);
        });
        // Written again, the same bytes.
        let mut again = Vec::new();
        back.write_bt(&mut again).unwrap();
        assert_eq!(bytes, again);
    }

    #[test]
    fn truncated_or_foreign_files_are_refused_in_words() {
        let mut t = Octree::new(&OccupancyParams::default());
        t.insert_scan([0.0; 3], &[[3.0, 1.0, 0.5]], None);
        let mut bytes = Vec::new();
        t.write_bt(&mut bytes).unwrap();
        let cut = &bytes[..bytes.len() - 3];
        let e = Octree::read_bt(&mut &cut[..], &OccupancyParams::default()).unwrap_err();
        assert!(e.to_string().contains("inside a node"), "{e}");
        let e = Octree::read_bt(&mut &b"ply\n"[..], &OccupancyParams::default()).unwrap_err();
        assert!(e.to_string().contains("first line"), "{e}");
        let empty = Octree::new(&OccupancyParams::default());
        let mut bytes = Vec::new();
        empty.write_bt(&mut bytes).unwrap();
        assert!(
            Octree::read_bt(&mut bytes.as_slice(), &OccupancyParams::default())
                .unwrap()
                .is_empty()
        );
    }
}
