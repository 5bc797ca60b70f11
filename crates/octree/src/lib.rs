//! An occupancy octree on OctoMap's model (Hornung et al., "OctoMap: an efficient
//! probabilistic 3D mapping framework based on octrees", Autonomous Robots 2013): a tree 16
//! levels deep over cells of one resolution, each leaf's log-odds of occupancy raised where
//! a ray ends and lowered along the way, clamped so that it can change; inner nodes hold
//! their largest child's value, so the tree answers at any depth; eight equal leaves are
//! pruned into one. Written and read as OctoMap's binary `.bt`, which OctoMap's own tools
//! load.
//!
//! Written here rather than bound from OctoMap (C++, no Rust crate): the evaluation inserts
//! thousands of scans, and OctoMap's insertion, a hash-set insertion per cell of every ray
//! and a walk from the root per cell, is what it would spend its time on. Here the cells of a
//! scan go into a bit set over the scan's box, rays cast side by side, and the tree is walked
//! once per cell from where the previous cell's path parts (`insert`).

mod bt;
mod insert;
pub mod key;
mod octree;
mod params;
pub mod ray;
mod tree;

pub use bt::BtError;
pub use insert::InsertStats;
pub use octree::Octree;
pub use params::{logit, LogOddsModel, OccupancyParams};
pub use tree::{LeafCounts, Occupancy};
