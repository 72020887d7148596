//! `memory`: IOL's object database (objectsPropertiesCollector) on iolite ports.

use std::process::ExitCode;

const USAGE: &str = "memory [--name /memory] [--db memory.ron] [--no_load_db] [--no_save_db] \
[--from file.ron]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_memory::MemoryModule>("memory", USAGE)
}
