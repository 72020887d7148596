//! `data-player`: replay a recording folder on iolite ports (yarpdataplayer).

use std::process::ExitCode;

use iolite_data_player::PlayerModule;
use iolite_ports::{ModuleArgs, ResourceFinder};

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let args = match ModuleArgs::from_env() {
        Ok(args) if args.help => {
            println!(
                "data-player [--name /yarpdataplayer] [--dir FOLDER] [--speed 1.0] [--loop true] [--from file.ron] [--key value ...]"
            );
            return ExitCode::SUCCESS;
        }
        Ok(args) => args,
        Err(e) => {
            eprintln!("data-player: {e}");
            return ExitCode::from(2);
        }
    };
    let finder = ResourceFinder::standard(|k| std::env::var(k).ok());
    match iolite_ports::run::<PlayerModule>(&args, &finder) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("data-player: {e}");
            ExitCode::FAILURE
        }
    }
}
