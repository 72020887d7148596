//! `cardinal-points-grasp`: grasp poses from superquadrics on iolite ports.

use std::process::ExitCode;

const USAGE: &str = "cardinal-points-grasp [--name /graspProcessor] [--robot_version v2] [--urdf FILE|ROBOT] \
[--control_arms both|left|right] [--table_height -0.15] [--planner.w 0.5] [--from file.ron]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_cardinal_points_grasp::GraspModule>(
        "cardinal-points-grasp",
        USAGE,
    )
}
