//! The short human summary printed after a calibration.

use lidarcal_core::{CalibrationResult, Vec3};
use lidarcal_handeye::noise::NoiseModel;
use lidarcal_handeye::HandEyeSolution;
use lidarcal_pipeline::calibrate::JUMP_Z;
use lidarcal_pipeline::clock::{ClockModel, TimeStatus};
use std::path::Path;

fn std_text(var: f64, unit_scale: f64, unit: &str, decimals: usize, undetermined: bool) -> String {
    if undetermined {
        "NOT DETERMINED".to_string()
    } else {
        format!("± {:.*} {unit}", decimals, var.max(0.0).sqrt() * unit_scale)
    }
}

/// Which parent-frame translation axes and child-frame rotation axes an unobservable
/// direction mostly points along.
fn undetermined_axes(sol: &HandEyeSolution) -> ([bool; 3], [bool; 3]) {
    let (mut t, mut r) = ([false; 3], [false; 3]);
    for d in &sol.observability.unobservable {
        let ut: Vec3 = d.direction.fixed_rows::<3>(0).into();
        let ur: Vec3 = d.direction.fixed_rows::<3>(3).into();
        let in_a = sol.a_from_b.rotation * ut;
        for i in 0..3 {
            t[i] |= in_a[i].abs() > 0.5;
            r[i] |= ur[i].abs() > 0.5;
        }
    }
    (t, r)
}

/// Print the summary to stdout.
pub fn print_summary(
    res: &CalibrationResult,
    sol: &HandEyeSolution,
    pairs: usize,
    out: Option<&Path>,
    prior_given: bool,
    time: &ClockModel,
) {
    let p = &res.pairs;
    println!("{} in {} (method {}): {} of {pairs} motion pairs used, {} rejected by covariance, {} outliers, {} uninformative", res.child_frame, res.parent_frame, res.method, p.used, p.rejected_by_covariance, p.rejected_as_outliers, p.uninformative);
    let (ut, ur) = undetermined_axes(sol);
    // Per-axis uncertainty in the parent's axes (where translation_m lives), from the full
    // covariance: what a held direction leaks into an axis is part of that axis's uncertainty.
    let extrinsic = sol.extrinsic();
    let ct = extrinsic.covariance_in_parent();
    let crpy = extrinsic.rpy_covariance();
    let observable = lidarcal_core::Extrinsic {
        covariance: sol.observable_covariance,
        ..extrinsic.clone()
    };
    let (ot, orpy) = (
        observable.covariance_in_parent(),
        observable.rpy_covariance(),
    );
    // An axis whose variance is mostly the held direction's is marked: its ± is the prior's
    // (or the "unknown" marker's) leak, not something the motion measured.
    let mut leaked = false;
    let mut mark = |full: f64, determined: f64| {
        let m = full > 2.0 * determined.max(0.0) && full > 1e-12;
        leaked |= m;
        if m {
            "*"
        } else {
            ""
        }
    };
    let tm: Vec<&str> = (0..3).map(|i| mark(ct[(i, i)], ot[(i, i)])).collect();
    let rm: Vec<&str> = (0..3).map(|i| mark(crpy[(i, i)], orpy[(i, i)])).collect();
    let t = res.translation_m;
    let cell = |v: f64, d: usize, unit: &str, scale: f64, und: bool, m: &str| {
        let m = if und { "" } else { m };
        format!("{}{m}", std_text(v, scale, unit, d, und))
    };
    println!(
        "  translation [m]   x {:>9.4} {:<16} y {:>9.4} {:<16} z {:>9.4} {}",
        t[0],
        cell(ct[(0, 0)], 4, "m", 1.0, ut[0], tm[0]),
        t[1],
        cell(ct[(1, 1)], 4, "m", 1.0, ut[1], tm[1]),
        t[2],
        cell(ct[(2, 2)], 4, "m", 1.0, ut[2], tm[2])
    );
    let e = res.rotation_rpy_deg;
    let deg = 180.0 / std::f64::consts::PI;
    println!(
        "  rotation [deg]    roll {:>8.3} {:<14} pitch {:>8.3} {:<14} yaw {:>8.3} {}",
        e[0],
        cell(crpy[(0, 0)], 3, "deg", deg, ur[0], rm[0]),
        e[1],
        cell(crpy[(1, 1)], 3, "deg", deg, ur[1], rm[1]),
        e[2],
        cell(crpy[(2, 2)], 3, "deg", deg, ur[2], rm[2])
    );
    if leaked {
        println!("                    * mostly what the undetermined direction leaks into this axis (the prior's uncertainty, or \"unknown\" without one)");
    }
    let q = res.rotation_xyzw;
    println!(
        "  quaternion xyzw   [{:.6}, {:.6}, {:.6}, {:.6}]",
        q[0], q[1], q[2], q[3]
    );
    println!("  clock offset      {}", time_text(time));
    if let Some(rate) = rate_text(time) {
        println!("  clock rate        {rate}");
    }
    if let Some(jump) = jump_text(time) {
        println!("  clock jump        {jump}");
    }
    if let Some(c) = &res.clock_cost {
        println!("  clock cost        {}", cost_text(c));
    }
    match sol.noise {
        NoiseModel::Given {
            variance_factor,
            drift_factor,
            extra_rot_std_rad,
            extra_trans_std_m,
        } => {
            println!("  noise             given covariances x {variance_factor:.2} (1 = as given), plus {:.3} deg, {:.1} mm per motion they do not model", extra_rot_std_rad.to_degrees(), extra_trans_std_m * 1e3);
            if drift_factor > 0.0 {
                println!("  drift             x {drift_factor:.3} the steps' covariances compounded over each pair (the random walk of the odometry's map)");
            }
        }
        NoiseModel::Isotropic {
            rot_std_rad,
            trans_std_m,
        } => println!(
            "  noise             estimated per motion: {:.3} deg, {:.1} mm (no covariances given)",
            rot_std_rad.to_degrees(),
            trans_std_m * 1e3
        ),
    }
    if sol.correlation_inflation > 1.05 {
        println!("  uncertainty       x{:.1} the noise model's: the residuals of overlapping pairs are correlated in time", sol.correlation_inflation);
    }
    let (i, f) = (&res.loop_consistency.initial, &res.loop_consistency.r#final);
    println!("  loop consistency  rmse {:.3} deg / {:.1} mm initial -> {:.3} deg / {:.1} mm final (weighted {:.3} deg / {:.1} mm)", i.rmse_rot_rad.to_degrees(), i.rmse_trans_m * 1e3, f.rmse_rot_rad.to_degrees(), f.rmse_trans_m * 1e3, f.weighted_rmse_rot.to_degrees(), f.weighted_rmse_trans * 1e3);
    if res.observability.unobservable.is_empty() {
        println!("  observability     all 6 directions determined by the motion");
    } else {
        println!("  observability     WARNING: {} direction(s) NOT determined by the motion; held at the {}:", res.observability.unobservable.len(), if res.method == "mle" { if prior_given { "prior" } else { "initial guess" } } else { "closed form's value (not meaningful)" });
        for (d, u) in res
            .observability
            .unobservable
            .iter()
            .zip(&sol.observability.unobservable)
        {
            println!("    - {}: {}", d.label, d.reason);
            let ut: Vec3 = u.direction.fixed_rows::<3>(0).into();
            if ut.norm() > 0.5 && res.method == "mle" {
                let n_a = (sol.a_from_b.rotation * ut).normalize();
                let held = n_a.dot(&sol.a_from_b.translation.vector);
                if prior_given {
                    println!("      held at {held:.4} m along it, the prior's value");
                } else if u.direction.fixed_rows::<3>(3).norm() < 0.05 {
                    println!("      held at {held:.4} m along it (no prior: zero); give --prior result.json with a measured value");
                } else {
                    println!("      held at {held:.4} m along it (no prior: the initial estimate's value, meaningless; it turns with the rotation it is coupled to); give --prior result.json with a measured value");
                }
            }
        }
    }
    if let Some(path) = out {
        println!("  written           {}", path.display());
    }
}

/// b's clock rate as the summary states it, when it was tested.
pub fn rate_text(time: &ClockModel) -> Option<String> {
    let r = time.rate.as_ref()?;
    let raised = r
        .scatter
        .filter(|w| w.factor > 1.2)
        .map_or(String::new(), |w| format!("; the offset's and the rate's uncertainties raised x{:.1} to the scatter of the offset in {} windows", w.ratio.sqrt(), w.windows));
    let jump_unplaced = time.unresolved_jump();
    let std_ppm = time.rate_variance().unwrap_or(0.0).max(0.0).sqrt() * 1e6;
    Some(if r.finding.estimated() {
        format!("b's clock runs {:+.1} ± {:.1} ppm against a's (estimated with the offset, which holds at {:.3} s on a's clock){raised}", r.rate * 1e6, std_ppm, r.reference_s)
    } else if jump_unplaced {
        format!("not estimated: {:+.1} ± {:.1} ppm measured, but the data do not tell it from a jump (see the clock jump){raised}", r.measured * 1e6, std_ppm)
    } else if time.estimated_jump().is_some() {
        format!("alike: {:+.1} ± {:.1} ppm, not distinguishable from 0 (no rate; the offset holds after the jump){raised}", r.measured * 1e6, std_ppm)
    } else {
        format!(
            "alike: {:+.1} ± {:.1} ppm, not distinguishable from 0 (one constant offset){raised}",
            r.measured * 1e6,
            std_ppm
        )
    })
}

/// A jump of b's clock as the summary states it, when one was tested.
pub fn jump_text(time: &ClockModel) -> Option<String> {
    let j = time.jump.as_ref()?;
    let std_s = time.jump_variance_s2().unwrap_or(0.0).max(0.0).sqrt();
    Some(if j.finding.estimated() {
        format!("b's clock jumped {:+.2} ± {:.2} ms at {:.2} s on a's clock (between {:.2} and {:.2} s); the offset holds after it", j.size_s * 1e3, std_s * 1e3, j.at_s, j.at_range_s.0, j.at_range_s.1)
    } else if j.finding.shown() {
        format!("shown, not estimated: {:+.2} ± {:.2} ms at the likeliest time, {:.2} s (between {:.2} and {:.2} s on a's clock), but the data do not say when, or whether a clock rate explains it as well; neither is estimated (one constant offset, its uncertainty raised)", j.measured_s * 1e3, std_s * 1e3, j.at_s, j.at_range_s.0, j.at_range_s.1)
    } else {
        let why = if j.measured_s.abs() > JUMP_Z * std_s {
            "a clock rate explains the change better"
        } else {
            "below the test's 4 sigma"
        };
        format!(
            "none shown: {:+.2} ± {:.2} ms at the likeliest time, {:.2} s, {why} (one constant offset)",
            j.measured_s * 1e3,
            std_s * 1e3,
            j.at_s
        )
    })
}

/// What estimating the clock cost the extrinsic, as the summary states it.
fn cost_text(c: &lidarcal_core::result::ClockCostJson) -> String {
    let pct = |r: f64| (r - 1.0).max(0.0) * 100.0;
    let mut text = format!(
        "estimating the clock widened the extrinsic's uncertainty by {:.1}% in rotation, {:.1}% in translation (against the clock known)",
        pct(c.rotation_ratio),
        pct(c.translation_ratio)
    );
    if c.most_widened_ratio > lidarcal_pipeline::result::CLOCK_COST_NOTED {
        text.push_str(&format!("; most the {} (x{:.2}): motion whose speed changes (turns and drives that start, speed up and stop) separates the clock offset from it", c.most_widened_label, c.most_widened_ratio));
    }
    text
}

/// The clock offset as the summary states it.
pub fn time_text(time: &ClockModel) -> String {
    let d = time.offset_s;
    let value = if d.abs() >= 1.0 {
        format!("{d:+.4} s")
    } else {
        format!("{:+.3} ms", d * 1e3)
    };
    match &time.status {
        TimeStatus::Given => format!("{value} (given, not estimated)"),
        TimeStatus::Estimated { .. } => format!(
            "{value} ± {:.3} ms (b's stamp t was taken at t - offset on a's clock; estimated with the extrinsic)",
            time.std_s() * 1e3
        ),
        TimeStatus::Unobservable { reason } => format!("{value}: NOT determined: {reason}"),
    }
}
