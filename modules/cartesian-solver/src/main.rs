//! `cartesian-solver`: iKinCartesianSolver for one iCub arm on iolite ports.

use std::process::ExitCode;

const USAGE: &str = "cartesian-solver [--part right_arm|left_arm] [--robot_version v2] [--urdf FILE|ROBOT] \
[--name /cartesianSolver/<part>] [--dof \"[0,0,0,1,1,1,1,1,1,1]\"] [--pos_tol 1e-4] [--from file.ron]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_cartesian_solver::SolverModule>("cartesian-solver", USAGE)
}
