//! Mesh building blocks: quads, tubes and inside-out boxes as triangles, and the seeded
//! roughness of the walls.

use glam::{vec3a, Vec3A};
use obvhs::triangle::Triangle;

/// Deterministic roughness at (station, vertex).
pub(crate) fn rough(seed: u64, i: usize, j: usize) -> f64 {
    let mut x = seed
        ^ ((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
        ^ ((j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F));
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    (x as f64 / u64::MAX as f64) * 2.0 - 1.0
}

pub(crate) fn push_quad(tris: &mut Vec<Triangle>, a: Vec3A, b: Vec3A, c: Vec3A, d: Vec3A) {
    tris.push(Triangle {
        v0: a,
        v1: b,
        v2: c,
    });
    tris.push(Triangle {
        v0: a,
        v1: c,
        v2: d,
    });
}

/// An axis-aligned box (12 triangles).
pub fn push_box(tris: &mut Vec<Triangle>, lo: Vec3A, hi: Vec3A) {
    let c = |x: bool, y: bool, z: bool| {
        vec3a(
            if x { hi.x } else { lo.x },
            if y { hi.y } else { lo.y },
            if z { hi.z } else { lo.z },
        )
    };
    let faces = [
        [
            c(false, false, false),
            c(true, false, false),
            c(true, true, false),
            c(false, true, false),
        ],
        [
            c(false, false, true),
            c(false, true, true),
            c(true, true, true),
            c(true, false, true),
        ],
        [
            c(false, false, false),
            c(false, false, true),
            c(true, false, true),
            c(true, false, false),
        ],
        [
            c(false, true, false),
            c(true, true, false),
            c(true, true, true),
            c(false, true, true),
        ],
        [
            c(false, false, false),
            c(false, true, false),
            c(false, true, true),
            c(false, false, true),
        ],
        [
            c(true, false, false),
            c(true, false, true),
            c(true, true, true),
            c(true, true, false),
        ],
    ];
    for f in faces {
        push_quad(tris, f[0], f[1], f[2], f[3]);
    }
}
