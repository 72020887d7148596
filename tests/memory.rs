//! The memory module (IOL's objectsPropertiesCollector): OPC's words over RPC, malformed
//! words refused, and the database written on `quit` and read back with the same ids.

use std::time::Duration;

use crate::util::{Proc, domain, rpc, wait_for_port};

const WATCHDOG: Duration = Duration::from_secs(20);

#[test]
fn memory_keeps_objects_across_restarts() {
    let d = domain("memory");
    let tmp = tempfile::tempdir().unwrap();
    let db = tmp.path().join("memory_iol.ron");
    let args = ["--name", "/memtest", "--db", db.to_str().unwrap()];
    let port = "/memtest/rpc";
    let call = |words: &str| rpc(&d, port, &[words]);

    let mut memory = Proc::start("memory", &d, &args);
    wait_for_port(&d, port, WATCHDOG);
    assert_eq!(
        call("[add] ((entity object) (name octopus) (position_3d (-0.3 0.1 0.05)))"),
        "[ack] (id 0)"
    );
    assert_eq!(
        call("add ((entity object) (name car) (class_score 0.4))"),
        "[ack] (id 1)"
    );
    assert_eq!(call("[add] ((entity table))"), "[ack] (id 2)");
    assert_eq!(
        call("[get] ((id 0))"),
        "[ack] ((id 0) (entity object) (name octopus) (position_3d (-0.3 0.1 0.05)))"
    );
    assert_eq!(
        call("[set] ((id 1) (class_score 0.9) (position_2d_left (10 20 50 60)))"),
        "[ack]"
    );
    assert_eq!(
        call("[get] ((id 1) (propSet (class_score position_2d_left)))"),
        "[ack] ((class_score 0.9) (position_2d_left (10 20 50 60)))"
    );
    assert_eq!(
        call("[ask] ((entity == object) && (class_score > 0.5))"),
        "[ack] (id (1))"
    );
    assert_eq!(
        call("[ask] ((name == octopus) || (entity == table))"),
        "[ack] (id (0 2))"
    );
    assert_eq!(call("[del] ((id 2))"), "[ack]");
    assert_eq!(call("[del] ((id 0) (propSet (position_3d)))"), "[ack]");
    assert_eq!(call("[ask] (all)"), "[ack] (id (0 1))");

    for bad in [
        "[add] (name octopus)",
        "[get] ((id 2))",
        "[set] ((id 0) (id 5))",
        "[ask] ((name ~= octopus))",
        "[ask] ((name == octopus) &&)",
        "[del]",
        "(unbalanced",
    ] {
        assert!(call(bad).starts_with("[nack]"), "{bad}");
    }
    assert!(call("help").starts_with("[help]"));
    assert_eq!(call("quit"), "[bye]");
    let status = memory.wait_exit(WATCHDOG).expect("quit ends the module");
    assert!(status.success());
    let text = std::fs::read_to_string(&db).expect("the database was written on quit");
    assert!(text.contains("iolite memory"), "{text}");

    // A second start reads the file back: same objects, same ids, and the next id goes on.
    let mut again = Proc::start("memory", &d, &args);
    wait_for_port(&d, port, WATCHDOG);
    assert_eq!(
        call("dump"),
        "[ack] ((id 0) (entity object) (name octopus)) \
         ((id 1) (entity object) (name car) (class_score 0.9) (position_2d_left (10 20 50 60)))"
    );
    assert_eq!(call("[add] ((name cup))"), "[ack] (id 3)");
    assert_eq!(call("quit"), "[bye]");
    assert!(again.wait_exit(WATCHDOG).expect("quit").success());
}
