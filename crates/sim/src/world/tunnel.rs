//! The procedural mine tunnel: a smooth curved centreline with ramps, a rounded vault of
//! varying width and height with rough walls, a flat floor, steel ribs, dead-end cross-cuts,
//! a ventilation duct and a pipe, and rubble.

use super::mesh::{push_box, push_quad, rough};
use super::World;
use glam::{vec3a, Vec3A};
use obvhs::triangle::Triangle;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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
    /// Amplitude of metre-scale bumps of the walls (relative).
    pub bumps: f64,
    /// Mean spacing of the support ribs (steel sets, 15 cm proud of the rock; 0: none) [m].
    pub rib_spacing_m: f64,
    /// Mean spacing of the cross-cuts (dead-end side drifts, 3-6 m deep, alternating sides;
    /// 0: none) [m]: the junctions, and with the ribs what gives a lidar a grip along the axis.
    pub crosscut_spacing_m: f64,
    /// Radius of the ventilation duct hung along the right of the vault (0: none) [m]. A
    /// tunnel's vault is nearly symmetric about its axis; the duct and the pipe are what tell
    /// a lidar its roll about it, as in a real mine drift.
    pub duct_radius_m: f64,
    /// Radius of the pipe along the left wall (0: none) [m].
    pub pipe_radius_m: f64,
}

/// The default tunnel's mean half-width [m].
const DEFAULT_HALF_WIDTH_M: f64 = 3.0;
/// The default tunnel's mean height [m].
const DEFAULT_HEIGHT_M: f64 = 4.0;

impl Default for TunnelParams {
    fn default() -> Self {
        Self {
            length_m: 200.0,
            station_m: 0.5,
            ring_vertices: 48,
            half_width_m: DEFAULT_HALF_WIDTH_M,
            height_m: DEFAULT_HEIGHT_M,
            roughness: 0.015,
            boxes: 60,
            bumps: 0.0,
            rib_spacing_m: 3.0,
            crosscut_spacing_m: 20.0,
            duct_radius_m: 0.3,
            pipe_radius_m: 0.1,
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
    /// Floor centre at every multiple of [`CENTRELINE_STEP_M`] (heading and grade integrated
    /// by the midpoint rule), so that a station costs O(1).
    centreline: Vec<[f64; 3]>,
}

/// Integration step of the centreline [m].
const CENTRELINE_STEP_M: f64 = 0.25;

impl TunnelShape {
    /// The shape of the tunnel of `seed`.
    pub fn new(params: &TunnelParams, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // A drift narrower or lower than the default (6 m x 4 m) varies less, relatively: its
        // pinches (the wiggles reach 1.8x their amplitude) would otherwise close on the robot
        // (a 3.2 m x 3 m drift pinched to 1.7 m x 1.9 m put the lidars 0.2 m from the rock).
        let narrower = (params.half_width_m / DEFAULT_HALF_WIDTH_M).min(1.0);
        let lower = (params.height_m / DEFAULT_HEIGHT_M).min(1.0);
        let mut shape = Self {
            heading: Wiggle::new(&mut rng, 0.6, 80.0),
            grade: Wiggle::new(&mut rng, 0.08, 50.0),
            width: Wiggle::new(&mut rng, 0.25 * narrower, 30.0),
            height: Wiggle::new(&mut rng, 0.2 * lower, 40.0),
            params: params.clone(),
            centreline: vec![[0.0; 3]],
        };
        let n = ((params.length_m + 20.0) / CENTRELINE_STEP_M).ceil() as usize;
        for k in 0..n {
            let p = shape.advance(
                shape.centreline[k],
                k as f64 * CENTRELINE_STEP_M,
                CENTRELINE_STEP_M,
            );
            shape.centreline.push(p);
        }
        shape
    }

    fn advance(&self, p: [f64; 3], s: f64, ds: f64) -> [f64; 3] {
        let u = s + 0.5 * ds;
        let (h, g) = (self.heading.at(u), self.grade.at(u));
        [p[0] + h.cos() * ds, p[1] + h.sin() * ds, p[2] + g * ds]
    }

    /// The station at arc length `s` (clamped to the integrated range).
    pub fn station(&self, s: f64) -> Station {
        let max = (self.centreline.len() - 1) as f64 * CENTRELINE_STEP_M;
        let s = s.clamp(0.0, max);
        let k = ((s / CENTRELINE_STEP_M).floor() as usize).min(self.centreline.len() - 1);
        let s0 = k as f64 * CENTRELINE_STEP_M;
        let p = self.advance(self.centreline[k], s0, s - s0);
        let h = self.heading.at(s);
        let forward = vec3a(h.cos() as f32, h.sin() as f32, 0.0);
        let left = vec3a(-(h.sin() as f32), h.cos() as f32, 0.0);
        Station {
            floor_centre: vec3a(p[0] as f32, p[1] as f32, p[2] as f32),
            forward,
            left,
            half_width: self.params.half_width_m * (1.0 + self.width.at(s)),
            height: self.params.height_m * (1.0 + self.height.at(s)),
        }
    }

    /// The tunnel's length [m].
    pub fn length_m(&self) -> f64 {
        self.params.length_m
    }

    /// How far from the centreline the robot may stray without touching walls or rubble [m].
    pub fn free_half_width_m(&self) -> f64 {
        0.3 * self.params.half_width_m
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

/// Where the tunnel's ribs and cross-cuts are, from the seed.
struct Features {
    /// Arc lengths of the ribs [m].
    ribs: Vec<f64>,
    /// Cross-cuts: (start, end) arc length [m], side (+1 left, -1 right), depth [m].
    crosscuts: Vec<(f64, f64, f64, f64)>,
}

impl Features {
    fn new(params: &TunnelParams, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x51B5);
        let mut ribs = Vec::new();
        if params.rib_spacing_m > 0.0 {
            let mut s = rng.gen_range(0.5..1.5) * params.rib_spacing_m;
            while s < params.length_m {
                ribs.push(s);
                s += rng.gen_range(0.5..1.5) * params.rib_spacing_m;
            }
        }
        let mut crosscuts = Vec::new();
        if params.crosscut_spacing_m > 0.0 {
            let mut s = rng.gen_range(0.4..1.0) * params.crosscut_spacing_m;
            let mut side = if rng.gen::<bool>() { 1.0 } else { -1.0 };
            while s + 6.0 < params.length_m {
                let width = rng.gen_range(3.0..4.5);
                crosscuts.push((s, s + width, side, rng.gen_range(3.0..6.0)));
                side = -side;
                s += width + rng.gen_range(0.6..1.4) * params.crosscut_spacing_m;
            }
        }
        Self { ribs, crosscuts }
    }
}

impl World {
    /// The tunnel of `seed` (see the module docs).
    pub fn tunnel(params: &TunnelParams, seed: u64) -> (Self, TunnelShape) {
        let shape = TunnelShape::new(params, seed);
        let stations = (params.length_m / params.station_m).ceil() as usize + 1;
        let m = params.ring_vertices;
        // Cross-section: floor from -w to w, then a vault over the top.
        let features = Features::new(params, seed);
        let ring = |i: usize, st: &Station, rib: bool| -> Vec<Vec3A> {
            (0..=m)
                .map(|j| {
                    let a = std::f64::consts::PI * j as f64 / m as f64; // 0 (right) .. pi (left)
                    let r = if rib {
                        1.0 - 0.15 / st.half_width.min(st.height)
                    } else {
                        1.0
                    } + params.roughness * rough(seed, i, j % m)
                        + params.bumps * bump(seed, i as f64 * params.station_m, a);
                    let y = -(a.cos()) * st.half_width * r;
                    let z = (a.sin() * st.height * r).max(0.0);
                    st.floor_centre + st.left * y as f32 + Vec3A::Z * z as f32
                })
                .collect()
        };
        let mut tris = Vec::new();
        let mut prev: Option<Vec<Vec3A>> = None;
        for i in 0..stations {
            let st = shape.station(i as f64 * params.station_m);
            let s_i = i as f64 * params.station_m;
            let rib = features
                .ribs
                .iter()
                .any(|r| (r - s_i).abs() < 0.5 * params.station_m);
            let cut = features.crosscuts.iter().find(|c| c.0 <= s_i && s_i <= c.1);
            let mut cur = ring(i, &st, rib);
            if let Some(&(_, _, side, depth)) = cut {
                // Push the wall of that side out horizontally: a side drift `depth` deep.
                let sector = 56f64.to_radians();
                for (j, v) in cur.iter_mut().enumerate() {
                    let a = std::f64::consts::PI * j as f64 / m as f64;
                    let on_side = if side > 0.0 {
                        a >= std::f64::consts::PI - sector
                    } else {
                        a <= sector
                    };
                    if on_side {
                        *v += st.left * (side * depth) as f32;
                    }
                }
            }
            if let Some(p) = &prev {
                for j in 0..m {
                    push_quad(&mut tris, p[j], cur[j], cur[j + 1], p[j + 1]);
                }
                // Floor strip between the two rings' ends (right end j = 0, left end j = m).
                push_quad(&mut tris, p[0], p[m], cur[m], cur[0]);
            }
            prev = Some(cur);
        }
        // Services along the tunnel: a duct high on the right, a pipe on the left wall, each a
        // tube following the centreline at a fixed place in the cross-section.
        for (radius, side, height) in [
            (params.duct_radius_m, -0.62, 0.62),
            (params.pipe_radius_m, 0.9, 0.3),
        ] {
            if radius > 0.0 {
                push_tube(&mut tris, &shape, params, radius, side, height);
            }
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
}

/// A tube of `radius` along the tunnel, its centre at `side` x half-width to the left and
/// `height` x height above the floor of every station (12 sides).
fn push_tube(
    tris: &mut Vec<Triangle>,
    shape: &TunnelShape,
    params: &TunnelParams,
    radius: f64,
    side: f64,
    height: f64,
) {
    const SIDES: usize = 12;
    let stations = (params.length_m / params.station_m).ceil() as usize + 1;
    let mut prev: Option<Vec<Vec3A>> = None;
    for i in 0..stations {
        let st = shape.station(i as f64 * params.station_m);
        let c = st.floor_centre
            + st.left * (side * st.half_width) as f32
            + Vec3A::Z * (height * st.height) as f32;
        let ring: Vec<Vec3A> = (0..=SIDES)
            .map(|k| {
                let (sa, ca) = (std::f64::consts::TAU * k as f64 / SIDES as f64).sin_cos();
                c + st.left * (radius * ca) as f32 + Vec3A::Z * (radius * sa) as f32
            })
            .collect();
        if let Some(p) = &prev {
            for k in 0..SIDES {
                push_quad(tris, p[k], ring[k], ring[k + 1], p[k + 1]);
            }
        }
        prev = Some(ring);
    }
}
