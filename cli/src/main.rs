//! `iolite`: the user's entry point to the iolite modules.

mod cli;
mod command;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    match command::run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("iolite: {err:#}");
            ExitCode::FAILURE
        }
    }
}
