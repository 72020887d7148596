//! One file per verb; [`run`] dispatches.

pub mod bench_bridge;
pub mod bench_grasp;
mod bench_graspa;
pub mod bench_ik;
pub mod bench_ports;
pub mod bench_superquadric;
pub mod bench_yarp;
pub mod demo;
mod eval_seg;
mod export_mcap;
mod fit_superquadric;
mod graspa_score;
mod graspa_virtual;
mod ik;
mod plan_grasp;
mod port;
mod process;
mod quantile;
mod reachability;
mod recorded_stereo;
mod ron_file;
mod run_app;
mod sim;
mod stereo;

use std::process::ExitCode;

use crate::cli::{BenchCommand, Cli, Command, GraspaCommand};

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let domain = cli.domain.as_deref();
    match cli.command {
        Command::Demo(args) => demo::run(domain, &args),
        Command::Port(cmd) => port::run(domain, cmd),
        Command::Run(args) => run_app::run(domain, &args),
        Command::Ik(args) => ik::run(&args),
        Command::Disparity(args) => stereo::disparity(&args),
        Command::EvalStereo(args) => stereo::eval(&args),
        Command::EvalSeg(args) => eval_seg::run(&args),
        Command::Sim(args) => sim::run(&args),
        Command::FitSuperquadric(args) => fit_superquadric::run(&args),
        Command::PlanGrasp(args) => plan_grasp::run(&args),
        Command::Reachability(args) => reachability::run(&args),
        Command::Graspa(GraspaCommand::Score(args)) => graspa_score::run(&args),
        Command::ExportMcap(args) => export_mcap::run(&args),
        Command::Graspa(GraspaCommand::Virtual(args)) => graspa_virtual::run(&args),
        Command::Bench(BenchCommand::Ports(args)) => bench_ports::run(domain, &args),
        Command::Bench(BenchCommand::Ik(args)) => bench_ik::run(&args),
        Command::Bench(BenchCommand::Superquadric(args)) => bench_superquadric::run(&args),
        Command::Bench(BenchCommand::Grasp(args)) => bench_grasp::run(&args),
        Command::Bench(BenchCommand::Yarp(args)) => bench_yarp::run(&args),
        Command::Bench(BenchCommand::Graspa(args)) => bench_graspa::run(&args),
        Command::Bench(BenchCommand::Bridge(args)) => bench_bridge::run(&args),
    }
}
