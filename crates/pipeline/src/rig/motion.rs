//! Each lidar's motion: its odometry over its scans (the folders side by side), or its
//! trajectory as given.

use super::inputs::Lidar;
use super::LidarSource;
use crate::calibrate::Track;
use crate::config::Config;
use crate::diagnostics::{Diagnostics, Kind};
use crate::error::PipelineError;
use crate::odometry::{odometry_of_folder, odometry_of_recording, OdometryOutput};
use crate::progress::Progress;
use crate::recording::bag_trajectory;
use std::time::Instant;

/// Every lidar's track, in order; what each found goes to `diagnostics`, its time to
/// `timings`.
pub(crate) fn tracks(
    lidars: &[Lidar<'_>],
    config: &Config,
    progress: &mut dyn Progress,
    diagnostics: &mut Diagnostics,
    timings: &mut Vec<(String, f64)>,
) -> Result<Vec<Track>, PipelineError> {
    let mut tracks = Vec::new();
    for (l, (track, seconds, found)) in lidars.iter().zip(motions(lidars, config, progress)) {
        tracks.push(track?);
        diagnostics.append(found);
        timings.push((format!("motion of {}", l.name), seconds));
    }
    Ok(tracks)
}

/// A lidar's motion: its odometry, or its trajectory file.
fn track_of(
    lidar: &Lidar<'_>,
    config: &Config,
    progress: &mut dyn Progress,
    diagnostics: &mut Diagnostics,
) -> Result<Track, PipelineError> {
    let named = |e: PipelineError| PipelineError::Input(format!("lidar '{}': {e}", lidar.name));
    let from_odometry = |odo: OdometryOutput, origin: String, diagnostics: &mut Diagnostics| {
        // Only a narrow scene's fit is said: it ran with other lengths than the defaults.
        if let (Some(line), Some(false)) = (
            crate::odometry::describe_fit(&odo),
            odo.scene.map(|s| s.is_open()),
        ) {
            let scope = format!("lidar '{}'", lidar.name);
            diagnostics.push_in(scope, 1, Kind::SceneFit { line });
        }
        for w in odo.diagnostics.iter() {
            diagnostics.relay(w, format!("lidar '{}'", lidar.name));
        }
        Track {
            origin,
            trajectory: odo.trajectory,
            covariances: Some((
                format!("motion covariances of lidar '{}'", lidar.name),
                odo.covariances,
            )),
            assumed_times: false,
            odometry: Some(odo.params),
        }
    };
    match &lidar.source {
        LidarSource::Scans(dir) => {
            let odo = odometry_of_folder(dir, None, &config.odometry, progress).map_err(named)?;
            let origin = format!("odometry of lidar '{}' ({})", lidar.name, dir.display());
            Ok(from_odometry(odo, origin, diagnostics))
        }
        LidarSource::Recording {
            path,
            topic,
            stamps,
        } => {
            if lidar.scans {
                let odo = odometry_of_recording(path, topic, *stamps, &config.odometry, progress)
                    .map_err(named)?;
                let origin = format!(
                    "odometry of lidar '{}' ({}:{topic})",
                    lidar.name,
                    path.display()
                );
                Ok(from_odometry(odo, origin, diagnostics))
            } else {
                let mut here = Diagnostics::default();
                let trajectory = bag_trajectory(path, topic, *stamps, &mut here).map_err(named)?;
                for w in here.iter() {
                    diagnostics.relay(w, format!("lidar '{}'", lidar.name));
                }
                Ok(Track {
                    origin: format!("lidar '{}' ({}:{topic})", lidar.name, path.display()),
                    trajectory,
                    covariances: None,
                    assumed_times: false,
                    odometry: None,
                })
            }
        }
        LidarSource::Trajectory(files) => {
            let mut here = Diagnostics::default();
            let mut track = files.read(&mut here).map_err(named)?;
            for w in here.iter() {
                diagnostics.relay(w, format!("lidar '{}'", lidar.name));
            }
            track.origin = format!("lidar '{}' ({})", lidar.name, track.origin);
            Ok(track)
        }
    }
}

type Motion = (Result<Track, PipelineError>, f64, Diagnostics);

/// Every lidar's motion. Trajectory files are read in turn; scan folders run their odometry
/// side by side, one thread each (with fewer cores than lidars, each scan's sums serial),
/// reported as one stage: with one core per lidar or fewer, running them in turn would leave
/// the cores idle while a reader thread waits on the disk or a serial part of a scan runs.
/// Each odometry is the same to the last bit run alone or beside the others.
fn motions(lidars: &[Lidar<'_>], config: &Config, progress: &mut dyn Progress) -> Vec<Motion> {
    let timed = |l: &Lidar<'_>, progress: &mut dyn Progress| {
        let start = Instant::now();
        let mut found = Diagnostics::default();
        let track = track_of(l, config, progress, &mut found);
        (track, start.elapsed().as_secs_f64(), found)
    };
    let folders = lidars.iter().filter(|l| l.scans).count();
    if folders < 2 {
        return lidars.iter().map(|l| timed(l, progress)).collect();
    }
    let stage = format!("odometry of {folders} lidars side by side");
    progress.start(&stage, 0);
    let start = Instant::now();
    // A core per lidar or less: each odometry's threads (reading, two passes) fill the cores;
    // splitting a scan's sums across them as well only adds waits (see
    // `OdometryParams::parallel`; the result is the same to the bit).
    let mut side_by_side = config.clone();
    side_by_side.odometry.parallel = folders < rayon::current_num_threads();
    let timed = |l: &Lidar<'_>, progress: &mut dyn Progress| {
        let start = Instant::now();
        let mut found = Diagnostics::default();
        let track = track_of(l, &side_by_side, progress, &mut found);
        (track, start.elapsed().as_secs_f64(), found)
    };
    let out: Vec<Motion> = std::thread::scope(|scope| {
        let handles: Vec<_> = lidars
            .iter()
            .map(|l| scope.spawn(|| timed(l, &mut crate::progress::Silent)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("an odometry thread panicked"))
            .collect()
    });
    progress.finish(&stage, start.elapsed().as_secs_f64());
    out
}
