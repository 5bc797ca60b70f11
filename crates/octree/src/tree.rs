//! The tree: nodes in one arena, eight children to a block, each node's log-odds; a leaf at
//! a coarser depth stands for eight equal children (pruned). Leaves are updated as OctoMap's
//! `updateNode` updates them; the inner nodes' values (the largest of their children's, as
//! OctoMap keeps them) and the pruning are brought up to date once per scan, only along the
//! paths that scan touched, so that no leaf's value depends on when the tree was pruned.

use crate::key::{child_index, shared_levels, Key, DEPTH};
use crate::params::LogOddsModel;

/// No children block.
const NONE: u32 = u32::MAX;

/// One node of the arena.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Node {
    /// Log-odds of occupancy (of a leaf: its own; of an inner node: its largest child's).
    pub(crate) value: f32,
    /// Index of the first of its eight children's slots, or `NONE`.
    pub(crate) children: u32,
    /// Bit `i`: child `i` exists.
    pub(crate) mask: u8,
    /// Touched since the inner values were last brought up to date.
    dirty: bool,
}

impl Node {
    fn new(value: f32) -> Self {
        Self {
            value,
            children: NONE,
            mask: 0,
            dirty: false,
        }
    }
}

/// A cell's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Occupancy {
    /// Above the occupancy threshold.
    Occupied,
    /// Observed, at or below the threshold.
    Free,
    /// Never observed.
    Unknown,
}

/// How many leaves the tree holds, of each kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LeafCounts {
    /// Leaves at any depth.
    pub leaves: u64,
    /// Occupied leaves at any depth.
    pub occupied: u64,
    /// Free leaves at any depth.
    pub free: u64,
    /// Finest cells under occupied leaves (a pruned leaf `d` levels up counts `8^d`).
    pub occupied_finest: u64,
}

/// For each child (at the level below a brick's node) of a brick, the brick's bit of each
/// of its eight children: bit `x | y << 2 | z << 4` of the cell `x y z` (each 0..4) within
/// the brick, whose child indices are built from the coordinates' high and low bits.
const BRICK_BITS: [[u8; 8]; 8] = {
    let mut t = [[0u8; 8]; 8];
    let mut c15 = 0;
    while c15 < 8 {
        let mut c16 = 0;
        while c16 < 8 {
            let x = ((c15 & 1) << 1) | (c16 & 1);
            let y = (((c15 >> 1) & 1) << 1) | ((c16 >> 1) & 1);
            let z = (((c15 >> 2) & 1) << 1) | ((c16 >> 2) & 1);
            t[c15][c16] = (x | (y << 2) | (z << 4)) as u8;
            c16 += 1;
        }
        c15 += 1;
    }
    t
};

/// The last descent's nodes, so that the next key, which shares the top of its path in the
/// order keys are applied, starts where the two part.
#[derive(Clone, Debug)]
pub(crate) struct Cursor {
    path: [u32; DEPTH as usize + 1],
    key: Key,
    valid: bool,
}

impl Cursor {
    pub(crate) fn new() -> Self {
        Self {
            path: [0; DEPTH as usize + 1],
            key: [0; 3],
            valid: false,
        }
    }
}

/// One of the eight parts of an [`crate::Octree`]: a whole 16-level tree of its own arena
/// whose keys all lie under one of the root's children, so that the parts are updated side
/// by side. Its root is never pruned or expanded.
#[derive(Clone, Debug)]
pub(crate) struct Part {
    model: LogOddsModel,
    nodes: Vec<Node>,
    free_blocks: Vec<u32>,
}

impl Part {
    /// An empty part with the model of `params`.
    pub(crate) fn new(params: &crate::OccupancyParams) -> Self {
        Self {
            model: params.log_odds(),
            nodes: Vec::new(),
            free_blocks: Vec::new(),
        }
    }

    /// The model in log-odds.
    #[cfg(test)]
    pub(crate) fn model(&self) -> LogOddsModel {
        self.model
    }

    /// No cell observed.
    pub(crate) fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    pub(crate) fn arena_size(&self) -> usize {
        self.nodes.len()
    }

    pub(crate) fn node(&self, i: u32) -> &Node {
        &self.nodes[i as usize]
    }

    /// Index of child `c` of a node whose children block starts at `block`.
    fn slot(block: u32, c: usize) -> u32 {
        block + c as u32
    }

    fn allocate_block(&mut self, value: f32) -> u32 {
        if let Some(b) = self.free_blocks.pop() {
            for c in 0..8 {
                self.nodes[(b as usize) + c] = Node::new(value);
            }
            return b;
        }
        let b = self.nodes.len() as u32;
        self.nodes.extend(std::iter::repeat_n(Node::new(value), 8));
        b
    }

    /// Add `delta` to the log-odds of the finest cell `key` (clamped), creating the path to
    /// it, expanding a pruned leaf on the way. The inner values wait for [`Self::finish`].
    pub(crate) fn update_key(&mut self, key: Key, delta: f32, cursor: &mut Cursor) {
        let (leaf, _) = self.descend(key, DEPTH, cursor);
        let leaf = &mut self.nodes[leaf as usize];
        leaf.value = (leaf.value + delta).clamp(self.model.clamp_min, self.model.clamp_max);
    }

    /// The node at level `until` holding `key`, the path to it created (new nodes at log-odds
    /// 0, as OctoMap creates them) or expanded (a pruned leaf's eight children take its
    /// value), every node above it marked for [`Self::finish`]; and whether it was created
    /// now. `cursor` holds the previous descent to the same level.
    fn descend(&mut self, key: Key, until: u8, cursor: &mut Cursor) -> (u32, bool) {
        if self.nodes.is_empty() {
            self.nodes.push(Node::new(0.0));
            cursor.valid = false;
        }
        let mut level = if cursor.valid {
            shared_levels(cursor.key, key).min(until)
        } else {
            cursor.path[0] = 0;
            0
        };
        // Every ancestor of a touched node is touched (`finish` walks only those).
        for l in (0..level).rev() {
            let a = &mut self.nodes[cursor.path[l as usize] as usize];
            if a.dirty {
                break;
            }
            a.dirty = true;
        }
        let mut node = cursor.path[level as usize];
        let mut created = false;
        while level < until {
            let c = child_index(key, level);
            let (child, now) = self.child_for_update(node, c, created);
            created = now;
            self.nodes[node as usize].dirty = true;
            level += 1;
            node = child;
            cursor.path[level as usize] = node;
        }
        cursor.key = key;
        cursor.valid = true;
        (node, created)
    }

    /// Child `c` of `node`, made to exist: an existing one; one of the eight a pruned leaf
    /// (no children, not `just_created`) expands into; or a new one. And whether it is new.
    fn child_for_update(&mut self, node: u32, c: usize, just_created: bool) -> (u32, bool) {
        let n = self.nodes[node as usize];
        if n.mask & (1 << c) != 0 {
            return (Self::slot(n.children, c), false);
        }
        if n.mask == 0 && !just_created && node != 0 {
            let b = self.allocate_block(n.value);
            let m = &mut self.nodes[node as usize];
            m.children = b;
            m.mask = 0xFF;
            return (Self::slot(b, c), false);
        }
        let b = if n.children == NONE {
            let b = self.allocate_block(0.0);
            self.nodes[node as usize].children = b;
            b
        } else {
            n.children
        };
        self.nodes[node as usize].mask |= 1 << c;
        let s = Self::slot(b, c);
        self.nodes[s as usize] = Node::new(0.0);
        (s, true)
    }

    /// Apply one brick of a scan's cells: the 4x4x4 finest cells under the node two levels
    /// above the leaves whose lowest key is `lo` (a multiple of 4), bit `x | y << 2 | z << 4`
    /// of `missed` and `hit` marking the cells missed and hit (none both). The brick's node
    /// and the two levels below it are brought up to date at once, the nodes above marked for
    /// [`Self::finish`]: the same tree as updating each cell by `update_key`, with one
    /// descent from the root per brick instead of per cell.
    pub(crate) fn update_brick(&mut self, lo: Key, missed: u64, hit: u64, cursor: &mut Cursor) {
        let cells = missed | hit;
        if cells == 0 {
            return;
        }
        let (brick, created) = self.descend(lo, DEPTH - 2, cursor);
        let (clamp_min, clamp_max) = (self.model.clamp_min, self.model.clamp_max);
        let (miss, hit_delta) = (self.model.miss, self.model.hit);
        for (c15, bits) in BRICK_BITS.iter().enumerate() {
            if bits.iter().all(|&b| cells & (1 << b) == 0) {
                continue;
            }
            let (mid, mid_created) = self.child_for_update(brick, c15, created);
            for (c16, &b) in bits.iter().enumerate() {
                let delta = if hit & (1 << b) != 0 {
                    hit_delta
                } else if missed & (1 << b) != 0 {
                    miss
                } else {
                    continue;
                };
                let (leaf, _) = self.child_for_update(mid, c16, mid_created);
                let v = &mut self.nodes[leaf as usize].value;
                *v = (*v + delta).clamp(clamp_min, clamp_max);
            }
            self.settle(mid);
        }
        self.settle(brick);
    }

    /// A node whose children are up to date: pruned when they are eight leaves of one value,
    /// else given the largest child's value.
    fn settle(&mut self, node: u32) {
        let n = self.nodes[node as usize];
        if n.mask == 0 {
            return;
        }
        let first = self.nodes[n.children as usize].value;
        let mut max = f32::NEG_INFINITY;
        let mut collapsible = n.mask == 0xFF && node != 0;
        for c in 0..8 {
            if n.mask & (1 << c) != 0 {
                let child = self.nodes[Self::slot(n.children, c) as usize];
                max = max.max(child.value);
                collapsible &= child.mask == 0 && child.value == first;
            }
        }
        let m = &mut self.nodes[node as usize];
        if collapsible {
            m.value = first;
            self.free_blocks.push(m.children);
            m.children = NONE;
            m.mask = 0;
        } else {
            m.value = max;
        }
    }

    /// Bring every inner value touched since the last call up to date (the largest child's)
    /// and prune nodes whose eight children are leaves of one value (never the root).
    pub(crate) fn finish(&mut self) {
        if !self.nodes.is_empty() {
            self.finish_node(0);
        }
    }

    fn finish_node(&mut self, node: u32) {
        let n = self.nodes[node as usize];
        if !n.dirty {
            return;
        }
        self.nodes[node as usize].dirty = false;
        for c in 0..8 {
            if n.mask & (1 << c) != 0 {
                self.finish_node(Self::slot(n.children, c));
            }
        }
        self.settle(node);
    }

    /// The log-odds of the node at `depth` (16: a finest cell) holding `key`, or of the
    /// coarser leaf covering it; `None` where nothing was observed.
    pub(crate) fn search(&self, key: Key, depth: u8) -> Option<f32> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut node = 0u32;
        for level in 0..depth.min(DEPTH) {
            let n = self.nodes[node as usize];
            if n.mask == 0 {
                return (level > 0).then_some(n.value);
            }
            let c = child_index(key, level);
            if n.mask & (1 << c) == 0 {
                return None;
            }
            node = Self::slot(n.children, c);
        }
        Some(self.nodes[node as usize].value)
    }

    /// A log-odds value's state.
    pub(crate) fn classify(&self, log_odds: f32) -> Occupancy {
        if log_odds > self.model.occupied {
            Occupancy::Occupied
        } else {
            Occupancy::Free
        }
    }

    /// Visit every leaf: the lower corner key of the cube it covers, its depth (16: a finest
    /// cell) and its log-odds.
    pub(crate) fn for_each_leaf(&self, mut visit: impl FnMut(Key, u8, f32)) {
        if !self.nodes.is_empty() {
            self.leaves_below(0, 0, [0; 3], &mut visit);
        }
    }

    fn leaves_below(&self, node: u32, level: u8, key: Key, visit: &mut impl FnMut(Key, u8, f32)) {
        let n = self.nodes[node as usize];
        if n.mask == 0 {
            if level > 0 {
                visit(key, level, n.value);
            }
            return;
        }
        let bit = DEPTH - 1 - level;
        for c in 0..8u16 {
            if n.mask & (1 << c) == 0 {
                continue;
            }
            let k = [
                key[0] | ((c & 1) << bit),
                key[1] | (((c >> 1) & 1) << bit),
                key[2] | (((c >> 2) & 1) << bit),
            ];
            self.leaves_below(Self::slot(n.children, c as usize), level + 1, k, visit);
        }
    }

    /// How many leaves of each kind.
    pub(crate) fn leaf_counts(&self) -> LeafCounts {
        let mut out = LeafCounts::default();
        let occupied = self.model.occupied;
        self.for_each_leaf(|_, depth, v| {
            out.leaves += 1;
            if v > occupied {
                out.occupied += 1;
                out.occupied_finest += 1u64 << (3 * u32::from(DEPTH - depth));
            } else {
                out.free += 1;
            }
        });
        out
    }

    /// Nodes in the tree, the root and every inner node and leaf.
    pub(crate) fn node_count(&self) -> u64 {
        fn below(t: &Part, node: u32) -> u64 {
            let n = t.nodes[node as usize];
            1 + (0..8)
                .filter(|c| n.mask & (1 << c) != 0)
                .map(|c| below(t, Part::slot(n.children, c)))
                .sum::<u64>()
        }
        if self.nodes.is_empty() {
            0
        } else {
            below(self, 0)
        }
    }

    /// Set a finest cell's log-odds directly (reading a `.bt`, tests).
    pub(crate) fn set_leaf(&mut self, key: Key, value: f32, depth: u8) {
        // Descend to `depth` creating nodes; a node at `depth` < 16 becomes a coarse leaf.
        if self.nodes.is_empty() {
            self.nodes.push(Node::new(0.0));
        }
        let mut node = 0u32;
        for level in 0..depth {
            let c = child_index(key, level);
            let n = self.nodes[node as usize];
            let b = if n.children == NONE {
                let b = self.allocate_block(0.0);
                self.nodes[node as usize].children = b;
                b
            } else {
                n.children
            };
            if n.mask & (1 << c) == 0 {
                self.nodes[node as usize].mask |= 1 << c;
                self.nodes[(b as usize) + c] = Node::new(0.0);
            }
            self.nodes[node as usize].dirty = true;
            node = Self::slot(b, c);
        }
        self.nodes[node as usize].value = value;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::OccupancyParams;

    fn tree() -> Part {
        Part::new(&OccupancyParams::default())
    }

    #[test]
    fn hits_and_misses_add_log_odds_and_clamp() {
        let mut t = tree();
        let m = t.model();
        let mut cur = Cursor::new();
        let k = [32768, 32770, 32768];
        t.update_key(k, m.hit, &mut cur);
        t.finish();
        assert!((t.search(k, 16).unwrap() - m.hit).abs() < 1e-6);
        for _ in 0..20 {
            t.update_key(k, m.hit, &mut cur);
        }
        t.finish();
        assert_eq!(t.search(k, 16), Some(m.clamp_max));
        assert_eq!(t.search([1, 1, 1], 16), None);
        // The inner nodes hold the largest child's value, at every depth.
        t.update_key([32769, 32770, 32768], m.miss, &mut cur);
        t.finish();
        for d in 1..16 {
            assert_eq!(t.search(k, d), Some(m.clamp_max), "depth {d}");
        }
    }

    #[test]
    fn eight_equal_children_are_pruned_and_expanded_again_when_one_changes() {
        let mut t = tree();
        let m = t.model();
        let mut cur = Cursor::new();
        let base = [32768u16, 32768, 32768];
        for _ in 0..10 {
            for c in 0..8u16 {
                t.update_key(
                    [
                        base[0] + (c & 1),
                        base[1] + ((c >> 1) & 1),
                        base[2] + (c >> 2),
                    ],
                    m.miss,
                    &mut cur,
                );
            }
        }
        t.finish();
        let counts = t.leaf_counts();
        assert_eq!(counts.leaves, 1, "{counts:?}");
        assert_eq!(
            t.node_count(),
            16,
            "a root, 14 inner nodes, one pruned leaf"
        );
        assert_eq!(t.search(base, 16), Some(m.clamp_min));
        // One child hit: expanded, the others keep the pruned value.
        t.update_key(base, m.hit, &mut cur);
        t.finish();
        let counts = t.leaf_counts();
        assert_eq!(counts.leaves, 8);
        assert_eq!(
            t.search([base[0] + 1, base[1], base[2]], 16),
            Some(m.clamp_min)
        );
        assert!((t.search(base, 16).unwrap() - (m.clamp_min + m.hit)).abs() < 1e-6);
    }

    #[test]
    fn keys_in_any_order_give_the_same_leaves() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let updates: Vec<(Key, bool)> = (0..3000)
            .map(|_| {
                (
                    [
                        32760 + rng.gen_range(0..16u16),
                        32760 + rng.gen_range(0..16u16),
                        32768 + rng.gen_range(0..4u16),
                    ],
                    rng.gen_bool(0.4),
                )
            })
            .collect();
        let leaves = |order: &[(Key, bool)], finish_every: usize| {
            let mut t = tree();
            let m = t.model();
            let mut cur = Cursor::new();
            for (i, (k, hit)) in order.iter().enumerate() {
                t.update_key(*k, if *hit { m.hit } else { m.miss }, &mut cur);
                if (i + 1) % finish_every == 0 {
                    t.finish();
                }
            }
            t.finish();
            let mut out = Vec::new();
            for x in 32760..32776u16 {
                for y in 32760..32776u16 {
                    for z in 32768..32772u16 {
                        out.push(t.search([x, y, z], 16));
                    }
                }
            }
            out
        };
        let a = leaves(&updates, usize::MAX);
        let b = leaves(&updates, 7);
        assert_eq!(a, b, "pruning between updates changes no leaf");
        assert!(a.iter().filter(|v| v.is_some()).count() > 500);
    }
}
