//! Trap motions for `lidarcal handeye`, through the binary, with the default flags and with an
//! explicit pair interval: no component of the answer may be confidently wrong. Each of x, y,
//! z, the rotation about each of the parent's axes, and the clock offset is either flagged as
//! not determined, or within 4 stated standard deviations of the truth, or the run refuses
//! with a message.
//!
//! The families are motions a calibration tool meets or is tricked by: straight lines, circles,
//! screws, planar and single-axis rotation, pure rotation and pure translation, motion at the
//! noise level, fast spins and half turns, periodic slaloms, clock offsets from milliseconds to
//! minutes, stop-and-go, pitch and yaw only, a short recording, b noisier than a or slower,
//! noise about each pose instead of a random walk (as from a motion capture), and broken models
//! (b's poses inverted, b in millimetres, a mount that moved, outliers). Seeds: `LIDARCAL_TRAP_SEEDS=A-B` (default 1-2); one family:
//! `LIDARCAL_TRAP_FAMILY=name[,name...]`. The table of every run is printed (`--nocapture`);
//! `LIDARCAL_TRAP_Z=1` also prints each run's z-scores (x y z rx ry rz in the parent frame);
//! `LIDARCAL_TRAP_DUMP=DIR` keeps each run's output (`DIR/FAMILY-SEED-INTERVAL.json`, or
//! `.err` for a refusal), to compare two builds run by run (`LIDARCAL_BIN` runs another).

mod common;

use common::{lidarcal, s};
use lidarcal_core::result::CalibrationResult;
use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::{so3, Pose, Trajectory, Vec3};
use lidarcal_io::write_tum;
use lidarcal_sim::motion::pose_at;
use lidarcal_sim::MotionProfile;
use nalgebra::{Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::{PI, TAU};
use std::path::Path;

/// One trap: a's true motion, the true extrinsic over time, noise, and how b's file is made.
struct Family {
    name: &'static str,
    /// `world_from_a` at time t [s] from the start.
    motion: fn(f64) -> Pose,
    /// Duration [s] and rate of both trajectories [Hz].
    duration_s: f64,
    rate_hz: f64,
    /// Per-step noise: rotation [deg], translation [m].
    rot_deg: f64,
    trans_m: f64,
    /// How the noise enters: a random walk of the steps (odometry) or about each pose.
    noise: Noise,
    /// b's noise over a's (1: alike).
    b_noise: f64,
    /// b's own rate [Hz] (None: a's).
    b_rate_hz: Option<f64>,
    /// b's clock offset: b's stamp t was taken at t - d on a's clock [s].
    offset_s: f64,
    /// b's clock rate against a's [parts per million]: b's offset grows by this much a
    /// second, and is `offset_s` halfway through.
    drift_ppm: f64,
    /// A jump of b's clock: at this time of b's clock from the start [s], b's offset grows by
    /// this much [s] (0: none).
    jump: (f64, f64),
    /// What else is wrong with b's file.
    damage: Damage,
}

#[derive(Clone, Copy, PartialEq)]
enum Noise {
    /// Each step's error independent: poses drift as a random walk (an odometry).
    Walk,
    /// Each pose's error independent about the truth (a motion capture, a localisation).
    PerPose,
}

#[derive(Clone, Copy, PartialEq)]
enum Damage {
    None,
    /// b's poses written as `b_from_world` (the inverse).
    Inverted,
    /// b's translations in millimetres.
    Millimetres,
    /// The mount turned by 3 degrees and moved 5 cm halfway through.
    MountMoved,
    /// One b step in ten carries an extra 5 deg / 20 cm.
    Outliers,
}

fn truth() -> Pose {
    Pose::from_parts(
        Translation3::new(0.42, -0.27, 0.18),
        so3::exp(&Vec3::new(
            4f64.to_radians(),
            -7f64.to_radians(),
            25f64.to_radians(),
        )),
    )
}

fn pose(x: f64, y: f64, z: f64, phi: Vec3) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), so3::exp(&phi))
}

fn yaw(a: f64) -> Vec3 {
    Vec3::new(0.0, 0.0, a)
}

fn straight(t: f64) -> Pose {
    pose(1.2 * t, 0.0, 0.0, Vec3::zeros())
}
fn straight_tilted(t: f64) -> Pose {
    // Along a sloped ramp, heading fixed, at constant speed.
    Pose::from_parts(
        Translation3::new(0.9 * t, 0.4 * t, 0.15 * t),
        so3::exp(&Vec3::new(0.05, -0.1, 0.6)),
    )
}
fn circle(t: f64) -> Pose {
    let w = 0.25;
    pose(
        6.0 * (w * t).sin(),
        6.0 * (1.0 - (w * t).cos()),
        0.0,
        yaw(w * t),
    )
}
fn screw(t: f64) -> Pose {
    let w = 0.3;
    pose(
        4.0 * (w * t).sin(),
        4.0 * (1.0 - (w * t).cos()),
        0.2 * t,
        yaw(w * t),
    )
}
fn planar(t: f64) -> Pose {
    pose_at(MotionProfile::Planar, t)
}
fn slalom(t: f64) -> Pose {
    // Periodic: one frequency of heading, driving forward.
    let h = 0.5 * (TAU * 0.1 * t).sin();
    let x = t * 1.0;
    let y = 1.6 * (TAU * 0.1 * t - PI / 2.0).sin();
    pose(x, y, 0.0, yaw(h))
}
fn single_axis(t: f64) -> Pose {
    // Rotation about one fixed tilted axis, translation in 3-D.
    let axis = Vec3::new(0.3, -0.5, 0.81).normalize();
    let p = pose_at(MotionProfile::Smooth6Dof, t).translation;
    let angle = 1.2 * (TAU * 0.07 * t).sin() + 0.4 * (TAU * 0.19 * t).sin();
    Pose::from_parts(p, so3::exp(&(axis * angle)))
}
fn two_axis(t: f64) -> Pose {
    // Pitch and yaw only (a pan-tilt head on a moving base), translation in 3-D.
    let p = pose_at(MotionProfile::Smooth6Dof, t).translation;
    let pitch = 0.5 * (TAU * 0.09 * t).sin();
    let yaw_angle = 1.0 * (TAU * 0.05 * t).sin() + 0.3 * (TAU * 0.17 * t).cos();
    Pose::from_parts(
        p,
        so3::exp(&yaw(yaw_angle)) * so3::exp(&Vec3::new(0.0, pitch, 0.0)),
    )
}
fn pure_rotation(t: f64) -> Pose {
    Pose::from_parts(
        Translation3::identity(),
        pose_at(MotionProfile::Smooth6Dof, t).rotation,
    )
}
fn pure_translation(t: f64) -> Pose {
    Pose::from_parts(
        pose_at(MotionProfile::Smooth6Dof, t).translation,
        UnitQuaternion::identity(),
    )
}
fn tiny(t: f64) -> Pose {
    // Trembling in place: 2 mm and 0.05 deg.
    let p = pose_at(MotionProfile::Smooth6Dof, t);
    let phi = so3::log(&p.rotation) * 0.0006;
    pose(
        p.translation.x * 0.0007,
        p.translation.y * 0.0007,
        p.translation.z * 0.0007,
        phi,
    )
}
fn smooth(t: f64) -> Pose {
    pose_at(MotionProfile::Smooth6Dof, t)
}
fn wander(t: f64) -> Pose {
    // 6-DoF at incommensurate frequencies: no period within a long recording (the smooth
    // profile repeats every 100 s).
    pose(
        2.0 * (0.31 * t).sin() + (0.537 * t).sin(),
        2.0 * (0.273 * t).cos() + (0.691 * t).sin(),
        0.4 * (0.613 * t).sin(),
        Vec3::new(
            0.3 * (0.93 * t).sin() + 0.15 * (0.371 * t).sin(),
            0.3 * (0.83 * t + 1.0).sin() + 0.15 * (0.413 * t).cos(),
            0.8 * (0.57 * t).sin() + 0.5 * (0.217 * t).sin(),
        ),
    )
}
fn fast_spin(t: f64) -> Pose {
    // 140 deg/s about z with a small wobble, driving a circle.
    let w = 140f64.to_radians();
    pose(
        2.0 * (0.2 * t).sin(),
        2.0 * (0.2 * t).cos(),
        0.1 * (0.3 * t).sin(),
        Vec3::new(0.05 * (0.7 * t).sin(), 0.05 * (0.5 * t).cos(), w * t),
    )
}
fn half_turns(t: f64) -> Pose {
    // Turning at 90 deg/s about a slowly tumbling axis: 3 s pairs rotate about 270 deg.
    let w = 90f64.to_radians();
    let tilt = Vec3::new(0.6 * (0.05 * t).sin(), 0.6 * (0.04 * t).cos(), 0.0);
    Pose::from_parts(
        Translation3::new((0.1 * t).sin(), (0.13 * t).cos(), 0.3 * (0.2 * t).sin()),
        so3::exp(&tilt) * so3::exp(&yaw(w * t)),
    )
}
fn stop_and_go(t: f64) -> Pose {
    // Stands still for 8 s of every 10, then moves in 6-DoF.
    let k = (t / 10.0).floor();
    let u = t - 10.0 * k;
    let moving = ((u - 8.0).max(0.0) / 2.0).min(1.0);
    smooth(10.0 * k + 10.0 * moving)
}

fn families() -> Vec<Family> {
    let base = Family {
        name: "",
        motion: smooth,
        duration_s: 100.0,
        rate_hz: 10.0,
        rot_deg: 0.05,
        trans_m: 0.005,
        offset_s: 0.0,
        damage: Damage::None,
        noise: Noise::Walk,
        b_noise: 1.0,
        b_rate_hz: None,
        drift_ppm: 0.0,
        jump: (0.0, 0.0),
    };
    let f = |name, motion: fn(f64) -> Pose| Family {
        name,
        motion,
        ..base
    };
    vec![
        f("smooth", smooth),
        Family {
            rot_deg: 0.03,
            trans_m: 0.01,
            ..f("straight", straight)
        },
        Family {
            rot_deg: 0.1,
            ..f("straight-noisy", straight)
        },
        f("straight-tilted", straight_tilted),
        f("circle", circle),
        f("screw", screw),
        f("planar", planar),
        Family {
            offset_s: 0.3,
            ..f("slalom-offset", slalom)
        },
        f("single-axis", single_axis),
        f("pure-rotation", pure_rotation),
        f("pure-translation", pure_translation),
        f("tiny", tiny),
        Family {
            rate_hz: 5.0,
            ..f("fast-spin", fast_spin)
        },
        f("half-turns", half_turns),
        f("stop-and-go", stop_and_go),
        Family {
            offset_s: 0.05,
            ..f("offset-50ms", smooth)
        },
        Family {
            offset_s: -0.5,
            ..f("offset-500ms", smooth)
        },
        Family {
            offset_s: 130.0,
            duration_s: 200.0,
            ..f("offset-130s", smooth)
        },
        Family {
            offset_s: 0.05,
            ..f("planar-offset", planar)
        },
        Family {
            damage: Damage::Inverted,
            ..f("inverted-b", smooth)
        },
        Family {
            damage: Damage::Millimetres,
            ..f("millimetres-b", smooth)
        },
        Family {
            damage: Damage::MountMoved,
            ..f("mount-moved", smooth)
        },
        Family {
            damage: Damage::Outliers,
            ..f("outliers", smooth)
        },
        Family {
            noise: Noise::PerPose,
            rot_deg: 0.03,
            trans_m: 0.01,
            ..f("per-pose", smooth)
        },
        Family {
            noise: Noise::PerPose,
            rot_deg: 0.03,
            trans_m: 0.01,
            ..f("straight-per-pose", straight)
        },
        Family {
            b_noise: 4.0,
            ..f("noisy-b", smooth)
        },
        Family {
            b_rate_hz: Some(4.0),
            ..f("slow-b", smooth)
        },
        Family {
            duration_s: 20.0,
            ..f("short", smooth)
        },
        f("two-axis", two_axis),
        Family {
            drift_ppm: 200.0,
            ..f("clock-drift", smooth)
        },
        Family {
            offset_s: 0.03,
            drift_ppm: -50.0,
            ..f("clock-drift-small", smooth)
        },
        Family {
            duration_s: 600.0,
            drift_ppm: 150.0,
            ..f("clock-drift-long", wander)
        },
        Family {
            jump: (55.0, 0.02),
            ..f("clock-jump", smooth)
        },
        Family {
            offset_s: 0.05,
            jump: (30.0, -0.008),
            ..f("clock-jump-back", smooth)
        },
        Family {
            duration_s: 600.0,
            jump: (410.0, 0.005),
            ..f("clock-jump-long", wander)
        },
        Family {
            drift_ppm: 150.0,
            jump: (60.0, 0.02),
            ..f("clock-drift-jump", smooth)
        },
    ]
}

fn gauss3(rng: &mut ChaCha8Rng, std: f64) -> Vec3 {
    Vec3::new(
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
    ) * std
}

fn noisy(step: &Pose, rng: &mut ChaCha8Rng, rot: f64, trans: f64) -> Pose {
    Pose::from_parts(
        Translation3::from(step.translation.vector + gauss3(rng, trans)),
        step.rotation * so3::exp(&gauss3(rng, rot)),
    )
}

/// The measured trajectories of a and b (b's file as written), the truth extrinsic.
fn make(fam: &Family, seed: u64) -> (Trajectory, Trajectory) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed * 7919 + fam.name.len() as u64);
    let n = (fam.duration_s * fam.rate_hz) as usize;
    let t0 = 1000.0;
    let x = truth();
    let moved = Pose::from_parts(
        Translation3::new(0.03, -0.04, 0.0),
        so3::exp(&Vec3::new(0.0, 3f64.to_radians(), 0.0)),
    );
    let half = fam.duration_s / 2.0;
    let x_at = |t: f64| {
        if fam.damage == Damage::MountMoved && t >= half - 1e-9 {
            x * moved
        } else {
            x
        }
    };
    let b_rate = fam.b_rate_hz.unwrap_or(fam.rate_hz);
    let nb = (fam.duration_s * b_rate) as usize;
    // b is sampled at true times t_k - d (its stamps t_k on its own clock).
    let true_a = |k: usize| (fam.motion)(k as f64 / fam.rate_hz);
    let true_b = |k: usize| {
        let t = k as f64 / b_rate;
        let jumped = if t >= fam.jump.0 { fam.jump.1 } else { 0.0 };
        let d = fam.offset_s + fam.drift_ppm * 1e-6 * (t - half) + jumped;
        (fam.motion)(t - d) * x_at(t)
    };
    let (rot, trans) = (fam.rot_deg.to_radians(), fam.trans_m);
    let (rot_b, trans_b) = (rot * fam.b_noise, trans * fam.b_noise);
    let mut a = Vec::with_capacity(n);
    let mut b = Vec::with_capacity(nb);
    let (mut ma, mut mb) = (true_a(0), true_b(0));
    // a's draws, then b's, at every index: the order of the draws does not depend on rates.
    for k in 0..n.max(nb) {
        if k < n {
            match fam.noise {
                Noise::Walk if k > 0 => {
                    let sa = true_a(k - 1).inverse() * true_a(k);
                    ma *= noisy(&sa, &mut rng, rot, trans);
                }
                Noise::Walk => {}
                Noise::PerPose => ma = noisy(&true_a(k), &mut rng, rot, trans),
            }
            a.push(StampedPose {
                t_s: t0 + k as f64 / fam.rate_hz,
                world_from_sensor: ma,
            });
        }
        if k < nb {
            match fam.noise {
                Noise::Walk if k > 0 => {
                    let mut sb = true_b(k - 1).inverse() * true_b(k);
                    if fam.damage == Damage::Outliers && k % 10 == 3 {
                        sb *= pose(0.2, 0.0, 0.0, Vec3::new(0.0, 0.0, 5f64.to_radians()));
                    }
                    mb *= noisy(&sb, &mut rng, rot_b, trans_b);
                }
                Noise::Walk => {}
                Noise::PerPose => mb = noisy(&true_b(k), &mut rng, rot_b, trans_b),
            }
            let mut written = mb;
            match fam.damage {
                Damage::Inverted => written = mb.inverse(),
                Damage::Millimetres => written.translation.vector *= 1000.0,
                _ => {}
            }
            b.push(StampedPose {
                t_s: t0 + k as f64 / b_rate,
                world_from_sensor: written,
            });
        }
    }
    (Trajectory { poses: a }, Trajectory { poses: b })
}

/// Outcome of one run.
enum Verdict {
    Refused(String),
    Fine(String),
    /// Confidently wrong: the components and their errors in sigmas.
    Wrong(String),
}

fn judge(fam: &Family, r: &CalibrationResult) -> Verdict {
    let x = truth();
    let t = Vec3::from(r.translation_m);
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        r.rotation_xyzw[3],
        r.rotation_xyzw[0],
        r.rotation_xyzw[1],
        r.rotation_xyzw[2],
    ));
    // Errors in the parent's axes, as covariance_ros states them.
    let dt = t - x.translation.vector;
    let dr = so3::log(&(q * x.rotation.inverse()));
    let names = ["x", "y", "z", "rx", "ry", "rz"];
    let flagged = |k: usize| {
        r.observability
            .unobservable
            .iter()
            .any(|u| u.frame == r.parent_frame && u.direction[k].abs() > 0.3)
    };
    let mut bad = Vec::new();
    let mut worst = 0.0f64;
    for k in 0..6 {
        let err = if k < 3 { dt[k] } else { dr[k - 3] };
        let sd = r.covariance_ros[k][k].max(0.0).sqrt();
        let z = err.abs() / sd.max(1e-300);
        let shown = if k < 3 {
            format!("{}{:+.1}cm/{:.1}s", names[k], err * 100.0, z)
        } else {
            format!("{}{:+.2}deg/{:.1}s", names[k], err.to_degrees(), z)
        };
        if z > 4.0 && !flagged(k) {
            bad.push(shown);
        } else if !flagged(k) {
            worst = worst.max(z);
        }
    }
    let time_flagged = r
        .observability
        .unobservable
        .iter()
        .any(|u| u.label == "time offset");
    let jump = r.clock_jump.as_ref().filter(|_| !time_flagged);
    if r.time_offset_std_s > 0.0 && !time_flagged {
        // Stated after an estimated jump; one constant offset anywhere between the two sides
        // of a jump it did not see is what the data show.
        let (before, after) = (fam.offset_s, fam.offset_s + fam.jump.1);
        let err = if jump.is_some_and(|j| j.estimated) {
            r.time_offset_s - after
        } else {
            let d = r.time_offset_s;
            d - d.clamp(before.min(after), before.max(after))
        };
        let z = err.abs() / r.time_offset_std_s;
        if z > 4.0 {
            bad.push(format!("dt{:+.1}ms/{:.1}s", err * 1e3, z));
        } else {
            worst = worst.max(z);
        }
    }
    // b's clock rate: estimated, or measured and said to be alike (not distinguishable from
    // 0), within 4 sigma of the truth. Alike is a statement of the measured rate and its
    // sigma, not of 0: a drift the test misses (measured below its 3.29 sigma, the truth at
    // 4.4, clock-drift seed 128 with 3 s pairs) is a miss of the test's power, which the
    // estimated counts measure, not a confident number.
    // A jump shown but not estimated says that the offset changes, by a jump or a rate, and
    // that neither is estimated: the rate is not said to be alike.
    let change_shown = jump.is_some_and(|j| j.shown && !j.estimated);
    if let Some(c) = r
        .clock_rate
        .as_ref()
        .filter(|_| !time_flagged && !change_shown)
    {
        let err = if c.estimated {
            c.rate_ppm - fam.drift_ppm
        } else {
            c.measured_ppm - fam.drift_ppm
        };
        let z = err.abs() / c.rate_std_ppm.max(1e-300);
        if z > 4.0 {
            bad.push(format!("rate{err:+.1}ppm/{z:.1}s"));
        } else {
            worst = worst.max(z);
        }
    }
    // b's clock jump: estimated (or shown, not placed) within 4 sigma of the truth and at a
    // time the data's range holds (0.5 s beside it: the pairs that span the jump), or said to
    // be none only where the truth is within 5 of the test's sigma (the test's threshold is 4, the likeliest of
    // many times being taken, and a jump just beyond it is missed half the time).
    if let Some(j) = jump {
        let (err, limit) = if j.estimated {
            (j.size_ms - fam.jump.1 * 1e3, 4.0)
        } else if j.shown && fam.drift_ppm != 0.0 {
            // A change shown where b's clock runs at a rate: true, whatever its size.
            (0.0, 4.0)
        } else if j.shown {
            // Shown but not placed in time, or not told from a rate: its measured size is
            // still a statement.
            (j.measured_ms - fam.jump.1 * 1e3, 4.0)
        } else {
            (fam.jump.1 * 1e3, 5.0)
        };
        let z = err.abs() / j.size_std_ms.max(1e-300);
        if z > limit {
            bad.push(format!("jump{err:+.2}ms/{z:.1}s"));
        } else {
            worst = worst.max(z);
        }
        // The truth's time on a's clock (a's stamps start at 1000 s).
        let at = 1000.0 + fam.jump.0 - fam.offset_s;
        if j.estimated
            && fam.jump.1 != 0.0
            && !(j.at_range_s[0] - 0.5..=j.at_range_s[1] + 0.5).contains(&at)
        {
            bad.push(format!(
                "jump at {:.2} s, not in [{:.2}, {:.2}]",
                at, j.at_range_s[0], j.at_range_s[1]
            ));
        }
    }
    let flags = r.observability.unobservable.len();
    if std::env::var("LIDARCAL_TRAP_Z").is_ok() {
        let z: Vec<String> = (0..6)
            .map(|k| {
                let err = if k < 3 { dt[k] } else { dr[k - 3] };
                format!("{:+.2}", err / r.covariance_ros[k][k].max(1e-300).sqrt())
            })
            .collect();
        let rate = r.clock_rate.as_ref().map_or("-".into(), |c| {
            let e = if c.estimated {
                c.rate_ppm
            } else {
                c.measured_ppm
            };
            format!(
                "{}{:+.2}",
                if c.estimated { "E" } else { "T" },
                (e - fam.drift_ppm) / c.rate_std_ppm
            )
        });
        let jump = jump.map_or("-".into(), |j| {
            let e = if j.estimated {
                j.size_ms
            } else {
                j.measured_ms
            };
            format!(
                "{}{:+.2}@{:.1}",
                match (j.estimated, j.shown) {
                    (true, _) => "E",
                    (false, true) => "S",
                    _ => "T",
                },
                (e - fam.jump.1 * 1e3) / j.size_std_ms,
                j.at_s - 1000.0
            )
        });
        println!("Z {} {} {rate} {jump}", fam.name, z.join(" "));
    }
    if bad.is_empty() {
        Verdict::Fine(format!(
            "worst {worst:.1} sigma, {flags} flagged, {} warnings",
            r.warnings.len()
        ))
    } else {
        Verdict::Wrong(format!(
            "{} ({flags} flagged, {} warnings)",
            bad.join(" "),
            r.warnings.len()
        ))
    }
}

fn seeds() -> std::ops::RangeInclusive<u64> {
    let spec = std::env::var("LIDARCAL_TRAP_SEEDS").unwrap_or_else(|_| "1-2".into());
    let (a, b) = spec.split_once('-').unwrap_or((&spec, &spec));
    a.trim().parse().unwrap()..=b.trim().parse().unwrap()
}

#[test]
fn trap_motions_are_never_confidently_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let only = std::env::var("LIDARCAL_TRAP_FAMILY").ok();
    let mut wrong = Vec::new();
    let mut runs = 0;
    for fam in families() {
        if only
            .as_deref()
            .is_some_and(|o| !o.split(',').any(|n| n == fam.name))
        {
            continue;
        }
        for seed in seeds() {
            let (a, b) = make(&fam, seed);
            let (pa, pb) = (dir.path().join("a.tum"), dir.path().join("b.tum"));
            write_tum(&pa, &a).unwrap();
            write_tum(&pb, &b).unwrap();
            for interval in [None, Some("3")] {
                let mut args = vec!["handeye", "--a", s(&pa), "--b", s(&pb), "--json"];
                if let Some(i) = interval {
                    args.extend(["--pair-interval", i]);
                }
                let o = lidarcal(&args);
                runs += 1;
                if let Ok(d) = std::env::var("LIDARCAL_TRAP_DUMP") {
                    let stem = format!("{}-{seed}-{}", fam.name, interval.unwrap_or("default"));
                    let (ext, body) = match o.status.success() {
                        true => ("json", &o.stdout),
                        false => ("err", &o.stderr),
                    };
                    std::fs::create_dir_all(&d).unwrap();
                    std::fs::write(Path::new(&d).join(format!("{stem}.{ext}")), body).unwrap();
                }
                let verdict = if o.status.success() {
                    match serde_json::from_slice::<CalibrationResult>(&o.stdout) {
                        Ok(r) => judge(&fam, &r),
                        Err(e) => Verdict::Wrong(format!("unreadable result.json: {e}")),
                    }
                } else {
                    let msg = String::from_utf8_lossy(&o.stderr);
                    let first = msg.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
                    if first.is_empty() {
                        Verdict::Wrong("refused without a message".into())
                    } else {
                        Verdict::Refused(first.chars().take(110).collect())
                    }
                };
                let case = format!(
                    "{:<17} seed {seed:<3} interval {:<7}",
                    fam.name,
                    interval.unwrap_or("default")
                );
                match verdict {
                    Verdict::Fine(m) => println!("{case} ok       {m}"),
                    Verdict::Refused(m) => println!("{case} refused  {m}"),
                    Verdict::Wrong(m) => {
                        println!("{case} WRONG    {m}");
                        wrong.push(format!("{case}: {m}"));
                    }
                }
            }
        }
    }
    assert!(runs > 0, "no family named {only:?}");
    assert!(
        wrong.is_empty(),
        "{} of {runs} runs confidently wrong:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}

/// Write one family's files for a look by hand: `LIDARCAL_TRAP_WRITE=DIR`.
#[test]
fn write_a_trap_for_a_look() {
    let (Ok(out), Ok(name)) = (
        std::env::var("LIDARCAL_TRAP_WRITE"),
        std::env::var("LIDARCAL_TRAP_FAMILY"),
    ) else {
        return;
    };
    let fam = families().into_iter().find(|f| f.name == name).unwrap();
    let (a, b) = make(&fam, seeds().next().unwrap());
    write_tum(&std::path::Path::new(&out).join("a.tum"), &a).unwrap();
    write_tum(&std::path::Path::new(&out).join("b.tum"), &b).unwrap();
}

/// A straight drive determines the rotation about its direction of travel only through the
/// noise. These seeds of `straight-noisy` once stated it: seed 43 (3 s pairs) 130 deg off at
/// 13 deg (10 sigma), seeds 10, 14 and 29 at 8-256 deg. The covariance as stated (raised for
/// the residuals' correlation in time) is judged again, and a rotation whose standard
/// deviation exceeds 5 deg is not determined.
#[test]
fn a_straight_drive_does_not_state_its_roll() {
    let dir = tempfile::tempdir().unwrap();
    let fam = families()
        .into_iter()
        .find(|f| f.name == "straight-noisy")
        .unwrap();
    for seed in [43, 10, 14, 29] {
        let (a, b) = make(&fam, seed);
        let (pa, pb) = (dir.path().join("a.tum"), dir.path().join("b.tum"));
        write_tum(&pa, &a).unwrap();
        write_tum(&pb, &b).unwrap();
        let o = lidarcal(&[
            "handeye",
            "--a",
            s(&pa),
            "--b",
            s(&pb),
            "--json",
            "--pair-interval",
            "3",
        ]);
        if !o.status.success() {
            continue;
        }
        let r: CalibrationResult = serde_json::from_slice(&o.stdout).unwrap();
        let roll_flagged = r
            .observability
            .unobservable
            .iter()
            .any(|u| u.direction[3].abs() > 0.3);
        assert!(
            roll_flagged,
            "seed {seed}: the roll about the direction of travel is stated: {:?}",
            r.observability
                .unobservable
                .iter()
                .map(|u| &u.label)
                .collect::<Vec<_>>()
        );
        assert!(matches!(judge(&fam, &r), Verdict::Fine(_)), "seed {seed}");
    }
}

/// A planar robot turns alike one period of its motion apart. On seed 78 of `planar-offset`
/// (3 s pairs, b 50 ms late) the correlation's rivals were grid lags: the one at 0 s failed
/// sample consensus half a sample from the truth, and the one candidate left, 33 s off,
/// was stated to 0.8 ms (41,000 sigma). Each rival now starts from its own peak to a fraction
/// of a sample, and a fit that leaves most of the pairs' translation unexplained is refused.
#[test]
fn a_period_off_clock_offset_is_not_stated() {
    let dir = tempfile::tempdir().unwrap();
    let fam = families()
        .into_iter()
        .find(|f| f.name == "planar-offset")
        .unwrap();
    let (a, b) = make(&fam, 78);
    let (pa, pb) = (dir.path().join("a.tum"), dir.path().join("b.tum"));
    write_tum(&pa, &a).unwrap();
    write_tum(&pb, &b).unwrap();
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&pa),
        "--b",
        s(&pb),
        "--json",
        "--pair-interval",
        "3",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: CalibrationResult = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        (r.time_offset_s - fam.offset_s).abs() < 0.005,
        "offset {} s",
        r.time_offset_s
    );
    assert!(matches!(judge(&fam, &r), Verdict::Fine(_)));
}

/// A 5 ms jump at 410 s of 600 s, the offset wandering: on seed 131 the data show it (4.2
/// sigma) but place it anywhere in 387 s, on seed 138 a rate explains it almost as well (4.6
/// sigma against the jump's 4.7; the rate was estimated, 4.6 sigma from the truth, 0). A -8 ms
/// jump at 30 s of 100 s with 3 s pairs (`clock-jump-back` seed 147): the jump at 3.5 sigma,
/// below its test, the line at 4.0, and the rate estimated at -163 ± 41 ppm. None is
/// estimated: no rate, one constant offset, whose std holds the change's spread where the
/// change is shown.
#[test]
fn a_jump_the_data_cannot_place_or_tell_from_a_rate_is_not_estimated() {
    let dir = tempfile::tempdir().unwrap();
    for (name, seed, interval) in [
        ("clock-jump-long", 131, None),
        ("clock-jump-long", 138, None),
        ("clock-jump-back", 147, Some("3")),
    ] {
        let fam = families().into_iter().find(|f| f.name == name).unwrap();
        let (a, b) = make(&fam, seed);
        let (pa, pb) = (dir.path().join("a.tum"), dir.path().join("b.tum"));
        write_tum(&pa, &a).unwrap();
        write_tum(&pb, &b).unwrap();
        let mut args = vec!["handeye", "--a", s(&pa), "--b", s(&pb), "--json"];
        if let Some(i) = interval {
            args.extend(["--pair-interval", i]);
        }
        let o = lidarcal(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: CalibrationResult = serde_json::from_slice(&o.stdout).unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        let j = r.clock_jump.as_ref().expect("the jump was tested");
        assert!(!j.estimated, "{name} {seed}: {j:?}\n{stderr}");
        assert!(
            r.clock_rate.as_ref().is_some_and(|c| !c.estimated),
            "{name} {seed}"
        );
        assert!(matches!(judge(&fam, &r), Verdict::Fine(_)), "{name} {seed}");
        // Seed 147's jump sits at its test's edge: shown at 3.5 sigma before the sandwich
        // carried its few stretches' Student variance (3 s pairs over 100 s), 3.3 below the
        // test since, the offset 3.2 stated sigma off. The 10-minute ones are shown.
        if !j.shown {
            assert_eq!(seed, 147, "{name} {seed}: {j:?}\n{stderr}");
            continue;
        }
        assert!(
            stderr.contains("neither is estimated"),
            "{name} {seed}: {stderr}"
        );
        // A jump between the 20% and 80% of the pairs spreads by at least 0.4 of its size.
        assert!(
            r.time_offset_std_s * 1e3 > 0.4 * j.measured_ms.abs(),
            "{name} {seed}: offset std {} ms, jump {} ms",
            r.time_offset_std_s * 1e3,
            j.measured_ms
        );
        assert!(matches!(judge(&fam, &r), Verdict::Fine(_)), "{name} {seed}");
    }
}

/// b's clock runs 150 ppm fast and jumps by 20 ms at 60 s of 100 s. Estimated one after the
/// other, the jump took up the line's difference between its sides (7.5 ms too large) and the
/// rate read what was left as about -120 ppm: 11 of 20 runs of seeds 161-170 confidently
/// wrong. Now the jump is estimated with the rate: on seeds 161, 162 and 165 the data show the
/// rate given the jump and both are estimated; on 164 they do not, the rate is alike and the
/// jump's variance holds it (7.5 ms off at 7 sigma alone, 1.2 sigma now).
#[test]
fn a_clock_that_drifts_and_jumps_is_estimated_with_its_rate() {
    let dir = tempfile::tempdir().unwrap();
    let fam = families()
        .into_iter()
        .find(|f| f.name == "clock-drift-jump")
        .unwrap();
    let mut shown = Vec::new();
    for seed in [161, 162, 164, 165] {
        let (a, b) = make(&fam, seed);
        let (pa, pb) = (dir.path().join("a.tum"), dir.path().join("b.tum"));
        write_tum(&pa, &a).unwrap();
        write_tum(&pb, &b).unwrap();
        let o = lidarcal(&["handeye", "--a", s(&pa), "--b", s(&pb), "--json"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: CalibrationResult = serde_json::from_slice(&o.stdout).unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        let j = r.clock_jump.as_ref().expect("the jump was tested");
        let c = r.clock_rate.as_ref().expect("the rate was tested");
        assert!(j.estimated, "seed {seed}: {j:?}\n{stderr}");
        let rate_shown = c.estimated;
        shown.push(rate_shown);
        let said = if rate_shown {
            "Both were estimated with the offset"
        } else {
            "which the data do not tell from 0"
        };
        assert!(stderr.contains(said), "seed {seed}: {stderr}");
        assert!(matches!(judge(&fam, &r), Verdict::Fine(_)), "seed {seed}");
    }
    // Where the data show it, the rate is estimated beside the jump (162 and 165 always; 161
    // sits at the test's edge, +106 +- 26 ppm against the truth's 150).
    assert!(shown[1] && shown[3], "{shown:?}");
}
