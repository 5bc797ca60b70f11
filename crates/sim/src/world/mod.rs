//! Procedural worlds as triangle meshes, seeded and deterministic.
//!
//! The tunnel follows a smooth curved centreline with ramps (so that a robot on its floor
//! pitches and rolls); its cross-section is a rounded vault of varying width and height with
//! rough walls, a flat floor, steel ribs, dead-end cross-cuts, a ventilation duct and a pipe
//! along the walls, and boxes of rubble on the floor. The hall is a flat box room
//! with pillars, for planar-motion cases.

//!
//! * [`mesh`]: quads, tubes and boxes as triangles, and the deterministic roughness.
//! * [`tunnel`]: the mine tunnel and its centreline ([`TunnelShape`]).
//! * [`hall`]: the box room with pillars.

pub mod hall;
pub mod mesh;
pub mod tunnel;

pub use mesh::push_box;
pub use tunnel::{Station, TunnelParams, TunnelShape};

use obvhs::triangle::Triangle;

/// A triangle mesh.
#[derive(Clone, Debug, Default)]
pub struct World {
    /// The triangles (world frame, metres).
    pub triangles: Vec<Triangle>,
}
