//! Ray casting against a [`World`] with obvhs' compressed wide BVH (measured in
//! `../shared/CONTEXT.md`: about 20 ms for a VLP-16 scan of a 400k-triangle tube on one core,
//! against 132 ms with parry3d's `TriMesh`).

use crate::world::World;
use glam::Vec3A;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::BvhBuildParams;
use std::time::Duration;

/// A world prepared for ray casting.
pub struct Caster {
    world: World,
    bvh: CwBvh,
}

impl Caster {
    /// Build the BVH over `world`.
    pub fn new(world: World) -> Self {
        let bvh = build_cwbvh_from_tris(
            &world.triangles,
            BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        Self { world, bvh }
    }

    /// Triangles in the world.
    pub fn triangles(&self) -> usize {
        self.world.triangles.len()
    }

    /// Distance to the first surface along the unit `direction` from `origin`, up to `max_m`.
    #[inline]
    pub fn cast(&self, origin: Vec3A, direction: Vec3A, max_m: f32) -> Option<f32> {
        let ray = Ray::new(origin, direction, 0.0, max_m);
        let mut hit = RayHit::none();
        let tris = &self.world.triangles;
        let idx = &self.bvh.primitive_indices;
        if self
            .bvh
            .ray_traverse(ray, &mut hit, |r, id| tris[idx[id] as usize].intersect(r))
        {
            Some(hit.t)
        } else {
            None
        }
    }
}
