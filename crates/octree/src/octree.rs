//! The tree a user holds: the root and its eight children's subtrees, each a [`Part`] of its
//! own arena, so that one scan's cells are applied to the eight side by side (a lidar at the
//! origin of its map sees all eight).

use crate::key::{child_index, Key, DEPTH};
use crate::params::LogOddsModel;
use crate::tree::{Cursor, LeafCounts, Occupancy, Part};

/// An occupancy octree on OctoMap's model.
#[derive(Clone, Debug)]
pub struct Octree {
    resolution: f64,
    model: LogOddsModel,
    /// Part `i` holds the keys under the root's child `i`.
    parts: Vec<Part>,
}

impl Octree {
    /// An empty tree of finest cells `params.resolution_m` wide (validated by
    /// [`crate::OccupancyParams::validate`]).
    pub fn new(params: &crate::OccupancyParams) -> Self {
        Self {
            resolution: params.resolution_m,
            model: params.log_odds(),
            parts: (0..8).map(|_| Part::new(params)).collect(),
        }
    }

    /// The finest cell's edge [m].
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The model in log-odds.
    pub fn model(&self) -> LogOddsModel {
        self.model
    }

    /// No cell observed.
    pub fn is_empty(&self) -> bool {
        self.parts.iter().all(Part::is_empty)
    }

    pub(crate) fn parts(&self) -> &[Part] {
        &self.parts
    }

    pub(crate) fn parts_mut(&mut self) -> &mut [Part] {
        &mut self.parts
    }

    /// Which part holds `key`.
    pub(crate) fn part_of(key: Key) -> usize {
        child_index(key, 0)
    }

    /// The log-odds of the node at `depth` (16: a finest cell; 0: the root) holding `key`,
    /// or of the coarser leaf covering it; `None` where nothing was observed.
    pub fn search(&self, key: Key, depth: u8) -> Option<f32> {
        if depth == 0 {
            return self
                .parts
                .iter()
                .filter_map(|p| p.search(key, 0))
                .reduce(f32::max);
        }
        self.parts[Self::part_of(key)].search(key, depth)
    }

    /// The state of the finest cell holding `p`.
    pub fn occupancy_at(&self, p: [f64; 3]) -> Occupancy {
        match crate::key::key_of(p, 1.0 / self.resolution).and_then(|k| self.search(k, DEPTH)) {
            None => Occupancy::Unknown,
            Some(v) => self.classify(v),
        }
    }

    /// A log-odds value's state.
    pub fn classify(&self, log_odds: f32) -> Occupancy {
        if log_odds > self.model.occupied {
            Occupancy::Occupied
        } else {
            Occupancy::Free
        }
    }

    /// Visit every leaf: the lower corner key of the cube it covers, its depth (16: a finest
    /// cell) and its log-odds.
    pub fn for_each_leaf(&self, mut visit: impl FnMut(Key, u8, f32)) {
        for p in &self.parts {
            p.for_each_leaf(&mut visit);
        }
    }

    /// How many leaves of each kind.
    pub fn leaf_counts(&self) -> LeafCounts {
        let mut out = LeafCounts::default();
        for p in &self.parts {
            let c = p.leaf_counts();
            out.leaves += c.leaves;
            out.occupied += c.occupied;
            out.free += c.free;
            out.occupied_finest += c.occupied_finest;
        }
        out
    }

    /// Nodes in the tree, the root and every inner node and leaf.
    pub fn node_count(&self) -> u64 {
        let below: u64 = self
            .parts
            .iter()
            .filter(|p| !p.is_empty())
            .map(|p| p.node_count() - 1)
            .sum();
        if self.is_empty() {
            0
        } else {
            below + 1
        }
    }

    /// Add `delta` to a finest cell's log-odds (see [`Part::update_key`]); `cursors` one per
    /// part.
    pub(crate) fn update_key(&mut self, key: Key, delta: f32, cursors: &mut [Cursor]) {
        let i = Self::part_of(key);
        self.parts[i].update_key(key, delta, &mut cursors[i]);
    }

    /// Bring every part's inner values up to date.
    pub(crate) fn finish(&mut self) {
        for p in &mut self.parts {
            p.finish();
        }
    }

    /// Set the log-odds of the node at `depth` holding `key` (reading a `.bt`).
    pub(crate) fn set_leaf(&mut self, key: Key, value: f32, depth: u8) {
        self.parts[Self::part_of(key)].set_leaf(key, value, depth);
    }

    /// Bring inner values up to date after [`Self::set_leaf`] calls.
    pub(crate) fn finish_read(&mut self) {
        self.finish();
    }
}
