//! The simulator's geometry: exact ranges in a known box room, determinism, and motion
//! distortion that deskewing with the true motion removes.

use glam::vec3a;
use lidarcal_core::{se3, PointCloud, Pose, Vec3, Vec6};
use lidarcal_sim::lidar::{scan, LidarModel};
use lidarcal_sim::raycast::Caster;
use lidarcal_sim::world::{push_box, TunnelParams, World};
use nalgebra::Point3;

fn box_room() -> Caster {
    let mut tris = Vec::new();
    push_box(&mut tris, vec3a(-5.0, -4.0, 0.0), vec3a(5.0, 4.0, 3.0));
    Caster::new(World { triangles: tris })
}

/// Exact distance from `o` along unit `d` to the inside of the box [-5,5]x[-4,4]x[0,3].
fn analytic(o: &Vec3, d: &Vec3) -> f64 {
    let (lo, hi) = (Vec3::new(-5.0, -4.0, 0.0), Vec3::new(5.0, 4.0, 3.0));
    (0..3)
        .filter(|&k| d[k].abs() > 1e-12)
        .map(|k| {
            if d[k] > 0.0 {
                (hi[k] - o[k]) / d[k]
            } else {
                (lo[k] - o[k]) / d[k]
            }
        })
        .fold(f64::INFINITY, f64::min)
}

fn noiseless() -> LidarModel {
    LidarModel {
        range_noise_m: 0.0,
        ..LidarModel::vlp16()
    }
}

#[test]
fn ranges_in_a_box_room_are_exact_to_a_millimetre() {
    let caster = box_room();
    let pose = se3::exp(&Vec6::new(1.0, -0.5, 1.2, 0.05, -0.03, 0.7));
    let cloud = scan(&caster, &noiseless(), 0.0, |_| pose, 1);
    assert!(
        cloud.len() > 28_000,
        "every ray hits a closed room: {}",
        cloud.len()
    );
    let o = pose.translation.vector;
    let worst = cloud
        .points
        .iter()
        .map(|p| {
            let d = pose.rotation * p.normalize();
            (p.norm() - analytic(&o, &d)).abs()
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "worst range error {worst} m");
}

fn deskew_with(cloud: &PointCloud, start_from: impl Fn(f64) -> Pose) -> Vec<Vec3> {
    let t = cloud.time_s.as_ref().unwrap();
    cloud
        .points
        .iter()
        .zip(t)
        .map(|(p, t)| (start_from(*t) * Point3::from(*p)).coords)
        .collect()
}

#[test]
fn motion_distorts_the_sweep_and_the_true_motion_undoes_it() {
    let caster = box_room();
    let start = se3::exp(&Vec6::new(0.0, 0.0, 1.2, 0.0, 0.0, 0.0));
    // 2 m/s forward and 90 deg/s of yaw: a fast robot.
    let velocity = Vec6::new(2.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let at = |t: f64| start * se3::exp(&(velocity * t));
    let moving = scan(&caster, &noiseless(), 0.0, at, 1);
    let still = scan(&caster, &noiseless(), 0.0, |_| start, 1);
    let to_world = |c: &[Vec3]| -> Vec<Vec3> {
        c.iter()
            .map(|p| (start * Point3::from(*p)).coords)
            .collect()
    };
    // Distorted: the raw points, placed at the start pose, are off the walls by centimetres.
    let off = |pts: &[Vec3]| pts.iter().map(wall_distance).fold(0.0, f64::max);
    assert!(off(&to_world(&moving.points)) > 0.05);
    // Deskewed with the true motion (points into the start frame), they lie on the walls again.
    let fixed = deskew_with(&moving, |t| se3::exp(&(velocity * t)));
    assert!(off(&to_world(&fixed)) < 1e-3, "{}", off(&to_world(&fixed)));
    assert!(off(&to_world(&still.points)) < 1e-3);
}

/// Distance of a world point from the nearest face of the box room.
fn wall_distance(p: &Vec3) -> f64 {
    let (lo, hi) = (Vec3::new(-5.0, -4.0, 0.0), Vec3::new(5.0, 4.0, 3.0));
    (0..3)
        .map(|k| (p[k] - lo[k]).abs().min((hi[k] - p[k]).abs()))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn same_seed_same_world_and_scan_different_seed_different_world() {
    let params = TunnelParams {
        length_m: 60.0,
        ..Default::default()
    };
    let (w1, shape) = World::tunnel(&params, 3);
    let (w2, _) = World::tunnel(&params, 3);
    let (w3, _) = World::tunnel(&params, 4);
    assert_eq!(w1.triangles.len(), w2.triangles.len());
    assert!(w1
        .triangles
        .iter()
        .zip(&w2.triangles)
        .all(|(a, b)| a.v0 == b.v0 && a.v1 == b.v1 && a.v2 == b.v2));
    assert!(w1
        .triangles
        .iter()
        .zip(&w3.triangles)
        .any(|(a, b)| a.v0 != b.v0));
    let st = shape.station(20.0);
    let c = st.floor_centre;
    let pose = Pose::from_parts(
        nalgebra::Translation3::new(c.x as f64, c.y as f64, c.z as f64 + 1.0),
        nalgebra::UnitQuaternion::identity(),
    );
    let caster = Caster::new(w1);
    let a = scan(&caster, &LidarModel::vlp16(), 0.0, |_| pose, 9);
    let b = scan(&Caster::new(w2), &LidarModel::vlp16(), 0.0, |_| pose, 9);
    assert_eq!(a, b);
    assert!(
        a.len() > 20_000,
        "inside the tunnel most rays hit: {}",
        a.len()
    );
}

#[test]
fn a_rig_in_the_tunnel_sees_walls_and_keeps_its_extrinsic() {
    use lidarcal_sim::rig::{simulate, Motion, Profile, RigLidar};
    let (world, shape) = World::tunnel(
        &TunnelParams {
            length_m: 30.0,
            ..Default::default()
        },
        2,
    );
    let caster = Caster::new(world);
    let motion = Motion {
        ground: &shape,
        speed_mps: 1.0,
        profile: Profile::Legged,
        base_height_m: 0.6,
    };
    let a = RigLidar {
        name: "lidar_a".into(),
        robot_from_lidar: se3::exp(&Vec6::new(0.1, 0.0, 0.4, 0.0, 0.0, 0.0)),
        mount: Default::default(),
        model: LidarModel::vlp16(),
    };
    let b = RigLidar {
        name: "lidar_b".into(),
        robot_from_lidar: se3::exp(&Vec6::new(-0.3, 0.25, 0.2, 0.35, 0.1, 1.6)),
        mount: Default::default(),
        model: LidarModel::vlp16(),
    };
    let runs = simulate(
        &caster,
        &motion,
        &[a.clone(), b.clone()],
        &Default::default(),
        0.5,
        1,
    );
    let x = a.robot_from_lidar.inverse() * b.robot_from_lidar;
    for (pa, pb) in runs[0].truth.poses.iter().zip(&runs[1].truth.poses) {
        let e = se3::log(&(x.inverse() * pa.world_from_sensor.inverse() * pb.world_from_sensor));
        assert!(e.norm() < 1e-6, "{}", e.norm());
    }
    assert_eq!(runs[0].scans.len(), 5);
    assert!(
        runs.iter()
            .all(|r| r.scans.iter().all(|(_, c)| c.len() > 15_000)),
        "both lidars see the tunnel"
    );
    // The legged profile rolls and pitches.
    let tilt: f64 = (0..50)
        .map(|k| motion.pose(k as f64 * 0.1).rotation.euler_angles().0.abs())
        .fold(0.0, f64::max);
    assert!(tilt > 0.03, "{tilt}");
}

#[test]
fn the_robot_body_blocks_rays_and_returns_its_own_surface() {
    use lidarcal_sim::lidar::{scan_mounted, Body, Mount};
    let caster = box_room();
    // A 1 m wall of the body 0.5 m in front of the lidar, covering +-45 deg of azimuth.
    let body = Body {
        boxes: vec![(Vec3::new(0.5, -0.5, -1.0), Vec3::new(0.6, 0.5, 1.0))],
    };
    let mount = Mount {
        body: &body,
        robot_from_sensor: Pose::identity(),
    };
    let model = noiseless();
    let blocked = mount.blocked_fraction(&model);
    assert!(
        (blocked - 0.25).abs() < 0.01,
        "a quarter of the azimuths: {blocked}"
    );
    let pose = se3::exp(&Vec6::new(0.0, 0.0, 1.5, 0.0, 0.0, 0.0));
    let cloud = scan_mounted(&caster, &model, 0.0, |_| pose, Some(mount), 1);
    let on_body = cloud
        .points
        .iter()
        .filter(|p| p.x > 0.0 && p.y.abs() < 0.5 * p.x)
        .map(|p| (p.x - 0.5).abs())
        .fold(0.0, f64::max);
    assert!(
        on_body < 1e-3,
        "blocked rays end on the body's face: {on_body}"
    );
    let far = cloud.points.iter().filter(|p| p.norm() > 2.0).count();
    assert!((far as f64 / cloud.len() as f64 - 0.75).abs() < 0.01);
}

#[test]
fn a_livox_rosette_never_repeats_and_stays_in_its_cone() {
    let caster = box_room();
    let model = LidarModel {
        range_noise_m: 0.0,
        ..LidarModel::livox()
    };
    assert_eq!(model.rays(), 10_000);
    let pose = se3::exp(&Vec6::new(0.0, 0.0, 1.5, 0.0, 0.0, 0.0));
    let a = scan(&caster, &model, 0.0, |_| pose, 1);
    let b = scan(&caster, &model, 0.1, |_| pose, 1);
    assert_eq!(a.len(), 10_000, "a closed room returns every ray");
    let cone = 35.2f64.to_radians().cos();
    assert!(a.points.iter().all(|p| p.x / p.norm() >= cone - 1e-6));
    let same = a
        .points
        .iter()
        .zip(&b.points)
        .filter(|(p, q)| (p.normalize() - q.normalize()).norm() < 1e-4)
        .count();
    assert!(same < 100, "the next scan looks elsewhere: {same} repeats");
    // The rosette fills its cone: every 10 deg ring of off-axis angle is visited.
    let mut rings = [0usize; 4];
    for p in &a.points {
        let off = (p.x / p.norm()).clamp(-1.0, 1.0).acos().to_degrees();
        rings[((off / 10.0) as usize).min(3)] += 1;
    }
    assert!(rings.iter().all(|&n| n > 500), "{rings:?}");
}

#[test]
fn the_models_fire_as_their_data_sheets_say() {
    assert_eq!(LidarModel::vlp16().rays(), 16 * 1800);
    assert_eq!(LidarModel::hdl32().rays(), 32 * 2170);
    assert_eq!(LidarModel::os1_64().rays(), 64 * 1024);
    assert_eq!(LidarModel::os1_128().rays(), 128 * 1024);
    for name in ["vlp16", "hdl32", "os1-64", "os1-128", "livox"] {
        assert!(LidarModel::from_name(name).is_some(), "{name}");
    }
    assert!(LidarModel::from_name("hdl-64").is_none());
}

#[test]
fn profiles_are_smooth_and_excite_what_they_promise() {
    use lidarcal_sim::rig::{HallGround, Motion, Profile};
    let (_, shape) = World::tunnel(
        &TunnelParams {
            length_m: 80.0,
            ..Default::default()
        },
        3,
    );
    let hall = HallGround {
        free_half_width_m: 2.0,
    };
    for (profile, ground) in [
        (Profile::Legged, &shape as &dyn lidarcal_sim::rig::Ground),
        (Profile::Handheld, &shape),
        (Profile::Figure8Ramp, &shape),
        (Profile::Wheeled, &hall),
    ] {
        let m = Motion {
            ground,
            speed_mps: 1.0,
            profile,
            base_height_m: 0.6,
        };
        let dt = 0.01;
        let (mut max_acc, mut max_ang_acc) = (0.0f64, 0.0f64);
        let (mut roll, mut pitch, mut yaw) = ((0.0f64, 0.0f64), (0.0f64, 0.0f64), (0.0f64, 0.0f64));
        for k in 1..3000 {
            let t = k as f64 * dt;
            let (a, b, c) = (m.pose(t - dt), m.pose(t), m.pose(t + dt));
            let acc = (a.translation.vector - 2.0 * b.translation.vector + c.translation.vector)
                / (dt * dt);
            let w0 = lidarcal_core::so3::log(&(a.rotation.inverse() * b.rotation)) / dt;
            let w1 = lidarcal_core::so3::log(&(b.rotation.inverse() * c.rotation)) / dt;
            max_acc = max_acc.max(acc.norm());
            max_ang_acc = max_ang_acc.max(((w1 - w0) / dt).norm());
            let (r, p, y) = b.rotation.euler_angles();
            roll = (roll.0.min(r), roll.1.max(r));
            pitch = (pitch.0.min(p), pitch.1.max(p));
            yaw = (yaw.0.min(y), yaw.1.max(y));
        }
        // Continuous velocity and acceleration: bounded second differences at 100 Hz.
        assert!(
            max_acc < 5.0 && max_ang_acc < 10.0,
            "{profile:?}: {max_acc} {max_ang_acc}"
        );
        let span = |r: (f64, f64)| (r.1 - r.0).to_degrees();
        match profile {
            Profile::Wheeled => {
                assert!(
                    span(roll) < 1e-6 && span(pitch) < 1e-6,
                    "planar in the hall"
                );
                assert!(span(yaw) > 15.0, "the slalom turns: {}", span(yaw));
                let z0 = m.pose(0.0).translation.z;
                assert!((0..300).all(|k| (m.pose(k as f64 * 0.1).translation.z - z0).abs() < 1e-9));
            }
            Profile::Figure8Ramp => {
                assert!(span(yaw) > 40.0, "yaw swings: {}", span(yaw));
                assert!(
                    span(roll) > 10.0 && span(pitch) > 10.0,
                    "{} {}",
                    span(roll),
                    span(pitch)
                );
            }
            _ => assert!(
                span(roll) > 5.0 && span(pitch) > 5.0,
                "{profile:?} rolls and pitches"
            ),
        }
    }
}
