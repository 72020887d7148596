//! `data-recorder`: record iolite ports into a recording folder (yarpdatadumper).

use std::process::ExitCode;

use iolite_data_recorder::RecorderModule;
use iolite_ports::{ModuleArgs, ResourceFinder};

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let args = match ModuleArgs::from_env() {
        Ok(args) if args.help => {
            println!(
                "data-recorder --dir NEW_FOLDER --port /a [--port /b ...] [--image_format ppm|png] [--name /yarpdatadumper] [--from file.ron]"
            );
            return ExitCode::SUCCESS;
        }
        Ok(args) => args,
        Err(e) => {
            eprintln!("data-recorder: {e}");
            return ExitCode::from(2);
        }
    };
    let finder = ResourceFinder::standard(|k| std::env::var(k).ok());
    match iolite_ports::run::<RecorderModule>(&args, &finder) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("data-recorder: {e}");
            ExitCode::FAILURE
        }
    }
}
