//! `iolite fit-superquadric`: find-superquadric on a cloud file.

use std::process::ExitCode;

use anyhow::Context as _;
use iolite_find_superquadric::{FindSettings, Model, find};
use iolite_superquadric::read_cloud_file;
use serde::Serialize;

use super::ron_file::read_ron;
use crate::cli::FitSuperquadricArgs;

/// The JSON line of `--json`.
#[derive(Serialize)]
struct FitJson {
    /// Centre, root frame (m).
    center: [f64; 3],
    /// Yaw about root z, degrees in [0, 360) (a posed one's heading of its local x).
    yaw_deg: f64,
    /// A posed superquadric's orientation, axis-angle `ax ay az theta` (rad); absent for
    /// an upright one.
    #[serde(skip_serializing_if = "Option::is_none")]
    orientation: Option<[f64; 4]>,
    /// Semi-axes (m).
    size: [f64; 3],
    /// Exponents e1 (vertical), e2 (horizontal).
    eps: [f64; 2],
    /// RMS radial distance of the points used from the surface (m).
    residual: f64,
    /// Points the fit used, after pre-processing.
    points_used: usize,
    /// Points in the file.
    points_read: usize,
    /// Dropped: not finite, at or below the table, outliers, sampled out.
    dropped: [usize; 4],
    /// The table height the fit kept the bottom above (m).
    table_z: Option<f64>,
    /// Milliseconds of the fit alone.
    time_ms: f64,
    /// find-superquadric's reply (12 numbers with the axis-angle for a posed one).
    reply: String,
}

/// Runs the command.
pub fn run(args: &FitSuperquadricArgs) -> anyhow::Result<ExitCode> {
    let mut settings: FindSettings = match &args.config {
        Some(path) => read_ron(path)?,
        None => FindSettings::default(),
    };
    if args.posed {
        settings.model = Model::Posed;
    }
    let cloud = read_cloud_file(&args.cloud)?;
    let found = find(&cloud.points, args.table, &settings)
        .with_context(|| format!("{}: no superquadric", args.cloud.display()))?;
    let sq = found.fit.superquadric;
    let r = found.report;
    let out = FitJson {
        center: sq.centre.into(),
        yaw_deg: sq.yaw.to_degrees().rem_euclid(360.0),
        orientation: sq.orientation.map(|q| {
            q.axis_angle()
                .map_or([0.0, 0.0, 1.0, 0.0], |(a, t)| [a.x, a.y, a.z, t])
        }),
        size: sq.axes,
        eps: [sq.e1, sq.e2],
        residual: found.fit.rms_radial_distance,
        points_used: found.fit.points_used,
        points_read: cloud.points.len(),
        dropped: [r.non_finite, r.below_table, r.outliers, r.sampled_out],
        table_z: found.fit.table_z,
        time_ms: found.fit.elapsed.as_secs_f64() * 1e3,
        reply: sq.reply(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!("{}", out.reply);
        println!(
            "centre ({:.4}, {:.4}, {:.4}) m, yaw {:.1} deg, semi-axes ({:.4}, {:.4}, {:.4}) m, \
             e1 {:.3} e2 {:.3}",
            out.center[0],
            out.center[1],
            out.center[2],
            out.yaw_deg,
            out.size[0],
            out.size[1],
            out.size[2],
            out.eps[0],
            out.eps[1]
        );
        println!(
            "{} of {} points used (dropped: {} not finite, {} table, {} outliers, {} sampled \
             out); residual {:.2} mm; fit {:.2} ms",
            out.points_used,
            out.points_read,
            out.dropped[0],
            out.dropped[1],
            out.dropped[2],
            out.dropped[3],
            out.residual * 1e3,
            out.time_ms
        );
    }
    Ok(ExitCode::SUCCESS)
}
