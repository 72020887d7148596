//! Prints the URDF of iolite's iCub model for a version (default v2), generated from the DH
//! tables: `cargo run -p iolite-robots --example write_urdf -- v2 > robots/icub/icub_v2.urdf`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let version = std::env::args().nth(1).unwrap_or_else(|| "v2".into());
    print!("{}", iolite_robots::icub_urdf(version.parse()?)?);
    Ok(())
}
