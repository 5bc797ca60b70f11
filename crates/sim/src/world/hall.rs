//! The hall: a flat box room with a jittered grid of pillars, for planar-motion cases.

use super::mesh::push_box;
use super::World;
use glam::vec3a;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

impl World {
    /// A flat hall `length x width x height` with a jittered grid of pillars (planar cases).
    pub fn hall(length_m: f32, width_m: f32, height_m: f32, seed: u64) -> Self {
        let mut tris = Vec::new();
        // Inside-out box: floor, ceiling, four walls.
        push_box(
            &mut tris,
            vec3a(-5.0, -width_m / 2.0, 0.0),
            vec3a(length_m, width_m / 2.0, height_m),
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x = 0.0f32;
        while x < length_m - 3.0 {
            let mut y = -width_m / 2.0 + 2.0;
            while y < width_m / 2.0 - 2.0 {
                // Pillars stand clear of the 5 m lane along the centreline the robot drives.
                if rng.gen::<f32>() < 0.5 && (y + 2.8 < -2.5 || y > 2.5) {
                    let (px, py, w) = (
                        x + rng.gen_range(0.0..2.0),
                        y + rng.gen_range(0.0..2.0),
                        rng.gen_range(0.3..0.8),
                    );
                    push_box(
                        &mut tris,
                        vec3a(px, py, 0.0),
                        vec3a(px + w, py + w, height_m),
                    );
                }
                y += 5.0;
            }
            x += 5.0;
        }
        Self { triangles: tris }
    }
}
