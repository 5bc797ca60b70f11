//! Procedural worlds as triangle meshes, seeded and deterministic.
//!
//! The tunnel follows a smooth curved centreline with ramps (so that a robot on its floor
//! pitches and rolls); its cross-section is a rounded vault of varying width and height with
//! rough walls, a flat floor, and boxes of rubble on the floor. The hall is a flat box room
//! with pillars, for planar-motion cases.

use glam::{vec3a, Vec3A};
use obvhs::triangle::Triangle;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A triangle mesh.
#[derive(Clone, Debug, Default)]
pub struct World {
    /// The triangles (world frame, metres).
    pub triangles: Vec<Triangle>,
}

/// Parameters of [`World::tunnel`].
#[derive(Clone, Debug, PartialEq)]
pub struct TunnelParams {
    /// Length along the centreline [m].
    pub length_m: f64,
    /// Station spacing along the centreline [m].
    pub station_m: f64,
    /// Vertices around each cross-section.
    pub ring_vertices: usize,
    /// Mean half-width [m].
    pub half_width_m: f64,
    /// Mean height [m].
    pub height_m: f64,
    /// Wall roughness (relative amplitude).
    pub roughness: f64,
    /// Boxes of rubble.
    pub boxes: usize,
    /// Amplitude of metre-scale bumps of the walls (relative): what gives a lidar a grip
    /// along the tunnel's axis.
    pub bumps: f64,
}

impl Default for TunnelParams {
    fn default() -> Self {
        Self {
            length_m: 200.0,
            station_m: 0.5,
            ring_vertices: 48,
            half_width_m: 3.0,
            height_m: 4.0,
            roughness: 0.06,
            boxes: 60,
            bumps: 0.0,
        }
    }
}

/// Smooth pseudo-random function of `s` from a seed: a sum of sinusoids with seeded phases.
struct Wiggle {
    terms: Vec<(f64, f64, f64)>,
}

impl Wiggle {
    fn new(rng: &mut ChaCha8Rng, amplitude: f64, wavelength_m: f64) -> Self {
        let terms = (0..3)
            .map(|k| {
                let w = wavelength_m / (1.0 + k as f64 * 0.7);
                (
                    std::f64::consts::TAU / w,
                    amplitude / (1.0 + k as f64),
                    rng.gen_range(0.0..std::f64::consts::TAU),
                )
            })
            .collect();
        Self { terms }
    }

    fn at(&self, s: f64) -> f64 {
        self.terms
            .iter()
            .map(|(f, a, p)| a * (f * s + p).sin())
            .sum()
    }
}

/// Centreline point, heading and the tunnel's size at arc length `s`.
pub struct Station {
    /// Centre of the floor [m].
    pub floor_centre: Vec3A,
    /// Unit direction along the tunnel (horizontal).
    pub forward: Vec3A,
    /// Unit horizontal direction to the left.
    pub left: Vec3A,
    /// Half-width [m].
    pub half_width: f64,
    /// Height [m].
    pub height: f64,
}

/// The tunnel's geometry as a function of arc length, shared by the mesh and by the robot's
/// trajectory (which drives on its floor).
pub struct TunnelShape {
    heading: Wiggle,
    grade: Wiggle,
    width: Wiggle,
    height: Wiggle,
    params: TunnelParams,
}

impl TunnelShape {
    /// The shape of the tunnel of `seed`.
    pub fn new(params: &TunnelParams, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Self {
            heading: Wiggle::new(&mut rng, 0.6, 80.0),
            grade: Wiggle::new(&mut rng, 0.08, 50.0),
            width: Wiggle::new(&mut rng, 0.25, 30.0),
            height: Wiggle::new(&mut rng, 0.2, 40.0),
            params: params.clone(),
        }
    }

    /// The station at arc length `s` (integrating heading and grade numerically).
    pub fn station(&self, s: f64) -> Station {
        let n = (s / 0.25).ceil().max(1.0) as usize;
        let ds = s / n as f64;
        let mut p = Vec3A::ZERO;
        for k in 0..n {
            let u = (k as f64 + 0.5) * ds;
            let (h, g) = (self.heading.at(u), self.grade.at(u));
            p += vec3a(
                (h.cos() * ds) as f32,
                (h.sin() * ds) as f32,
                (g * ds) as f32,
            );
        }
        let h = self.heading.at(s);
        let forward = vec3a(h.cos() as f32, h.sin() as f32, 0.0);
        let left = vec3a(-(h.sin() as f32), h.cos() as f32, 0.0);
        Station {
            floor_centre: p,
            forward,
            left,
            half_width: self.params.half_width_m * (1.0 + self.width.at(s)),
            height: self.params.height_m * (1.0 + self.height.at(s)),
        }
    }
}

/// Smooth metre-scale bumps of the wall at arc length `s` and vault angle `a`: a few seeded
/// 2-D sinusoids with wavelengths of 1.5-6 m along the tunnel.
fn bump(seed: u64, s: f64, a: f64) -> f64 {
    let mut acc = 0.0;
    for k in 0..4u64 {
        let h = rough(seed ^ 0xB11B, k as usize, 7) * 0.5 + 0.5;
        let wl = 1.5 + 4.5 * h;
        let phase = rough(seed ^ 0x5EED, k as usize, 3) * std::f64::consts::PI;
        acc += (std::f64::consts::TAU * s / wl + phase + (k as f64 + 1.0) * a).sin()
            / (k as f64 + 1.0);
    }
    acc / 2.08
}

/// Deterministic roughness at (station, vertex).
fn rough(seed: u64, i: usize, j: usize) -> f64 {
    let mut x = seed
        ^ ((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
        ^ ((j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F));
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    (x as f64 / u64::MAX as f64) * 2.0 - 1.0
}

fn push_quad(tris: &mut Vec<Triangle>, a: Vec3A, b: Vec3A, c: Vec3A, d: Vec3A) {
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

impl World {
    /// The tunnel of `seed` (see the module docs).
    pub fn tunnel(params: &TunnelParams, seed: u64) -> (Self, TunnelShape) {
        let shape = TunnelShape::new(params, seed);
        let stations = (params.length_m / params.station_m).ceil() as usize + 1;
        let m = params.ring_vertices;
        // Cross-section: floor from -w to w, then a vault over the top.
        let ring = |i: usize, st: &Station| -> Vec<Vec3A> {
            (0..=m)
                .map(|j| {
                    let a = std::f64::consts::PI * j as f64 / m as f64; // 0 (right) .. pi (left)
                    let r = 1.0
                        + params.roughness * rough(seed, i, j % m)
                        + params.bumps * bump(seed, i as f64 * params.station_m, a);
                    let y = -(a.cos()) * st.half_width * r;
                    let z = (a.sin() * st.height * r).max(0.0);
                    st.floor_centre + st.left * y as f32 + Vec3A::Z * z as f32
                })
                .collect()
        };
        let mut tris = Vec::new();
        let mut prev: Option<(Vec<Vec3A>, Station)> = None;
        for i in 0..stations {
            let st = shape.station(i as f64 * params.station_m);
            let cur = ring(i, &st);
            if let Some((p, pst)) = &prev {
                for j in 0..m {
                    push_quad(&mut tris, p[j], cur[j], cur[j + 1], p[j + 1]);
                }
                // Floor strip between the two rings' ends.
                let (pl, pr) = (
                    pst.floor_centre + pst.left * pst.half_width as f32,
                    pst.floor_centre - pst.left * pst.half_width as f32,
                );
                let (cl, cr) = (
                    st.floor_centre + st.left * st.half_width as f32,
                    st.floor_centre - st.left * st.half_width as f32,
                );
                push_quad(&mut tris, pr, pl, cl, cr);
            }
            prev = Some((cur, st));
        }
        // Rubble: boxes near the walls, never in the middle lane the robot drives.
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB0C5);
        for _ in 0..params.boxes {
            let s = rng.gen_range(5.0..params.length_m - 5.0);
            let st = shape.station(s);
            let side = if rng.gen::<bool>() { 1.0 } else { -1.0 };
            let off = side * (st.half_width * rng.gen_range(0.55..0.8));
            let size = vec3a(
                rng.gen_range(0.3..0.9),
                rng.gen_range(0.3..0.9),
                rng.gen_range(0.2..0.8),
            );
            let c = st.floor_centre + st.left * off as f32;
            push_box(
                &mut tris,
                c - vec3a(size.x / 2.0, size.y / 2.0, 0.0),
                c + vec3a(size.x / 2.0, size.y / 2.0, size.z),
            );
        }
        (Self { triangles: tris }, shape)
    }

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
                if rng.gen::<f32>() < 0.5 {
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
