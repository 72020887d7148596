//! The Python package `iolite_ports` (scripts/python), installed in the test venv, against
//! running Rust modules: a stereo frame of data-player as numpy arrays (checked against the
//! recorded pixels and encoders), a Bottle RPC to memory, a cloud, a blob list and a Bottle
//! written from Python and read by Rust, and an RPC port served by Python and called with
//! `iolite port rpc`. The script is `scripts/python/examples/talk_to_rust_modules.py`.

use std::process::{Command, Stdio};
use std::time::Duration;

use iolite_ports::{Blobs, BottleText, Cloud, Domain, PortName, SubscriberBuilder};

use crate::record_and_replay::{frame, head, write_session};
use crate::util::{Proc, domain, python, repo, rpc, wait_for_port};

const WATCHDOG: Duration = Duration::from_secs(30);

/// The next stdout line of `script` that is a JSON object with `key`.
fn json_line(script: &Proc, key: &str) -> serde_json::Value {
    loop {
        let line = script
            .next_line(WATCHDOG)
            .unwrap_or_else(|| panic!("the Python script printed no {key:?} line"));
        eprintln!("python: {line}");
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line)
            && v.get(key).is_some()
        {
            return v[key].clone();
        }
    }
}

#[test]
fn the_python_package_reads_writes_and_calls_rust_modules() {
    let d = domain("pyports");
    let tmp = tempfile::tempdir().unwrap();
    let session = write_session(tmp.path(), 4);
    let db = tmp.path().join("memory.ron");
    let _memory = Proc::start(
        "memory",
        &d,
        &["--name", "/pymem", "--db", db.to_str().unwrap()],
    );
    let _player = Proc::start(
        "data-player",
        &d,
        &[
            "--name",
            "/pyp",
            "--dir",
            session.to_str().unwrap(),
            "--loop",
            "true",
        ],
    );
    wait_for_port(&d, "/pymem/rpc", WATCHDOG);
    wait_for_port(&d, "/pyp/rpc:i", WATCHDOG);
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("python-ports-test").unwrap();
    let name = |n: &str| PortName::new(n).unwrap();
    let clouds = SubscriberBuilder::<Cloud>::new(&node, name("/py/cloud:o"))
        .create()
        .unwrap();
    let blobs = SubscriberBuilder::<Blobs>::new(&node, name("/py/blobs:o"))
        .create()
        .unwrap();
    let notes = SubscriberBuilder::<BottleText>::new(&node, name("/py/notes:o"))
        .create()
        .unwrap();

    let mut command = Command::new(python());
    command
        .arg(repo().join("scripts/python/examples/talk_to_rust_modules.py"))
        .args(["--stereo", "/pyp/stereo:o", "--rpc", "/pymem/rpc"])
        .args([
            "--request",
            "[add] ((name ball) (class_score 0.5))",
            "--out",
            "/py",
        ])
        .env("IOLITE_DOMAIN", &*d)
        .stderr(Stdio::inherit());
    let script = Proc::spawn(command);

    // A stereo frame as numpy arrays: the recorded frame of that sequence number.
    let stereo = json_line(&script, "stereo");
    let i = stereo["seq"].as_u64().unwrap() as usize;
    let t = 1_700_000_000.0 + i as f64 / 30.0;
    assert!((stereo["left_stamp"].as_f64().unwrap() - (t + 0.001)).abs() < 1e-6);
    assert!((stereo["right_stamp"].as_f64().unwrap() - (t + 0.003)).abs() < 1e-6);
    let got_head: Vec<f64> = serde_json::from_value(stereo["head"].clone()).unwrap();
    assert_eq!(got_head, head(i));
    assert_eq!(stereo["left_shape"], serde_json::json!([24, 32, 3]));
    let sum = |eye: u8| {
        frame(i, eye)
            .data
            .iter()
            .map(|&b| u64::from(b))
            .sum::<u64>()
    };
    assert_eq!(stereo["left_sum"].as_u64(), Some(sum(0)));
    assert_eq!(stereo["right_sum"].as_u64(), Some(sum(1)));

    // A Bottle RPC to memory, checked from Rust.
    let called = json_line(&script, "rpc");
    assert_eq!(called, "[ack] (id 0)");
    assert!(rpc(&d, "/pymem/rpc", &["[get] ((id 0))"]).contains("(name ball)"));

    // What Python wrote, read by Rust with the envelope of the frame it came from.
    json_line(&script, "written");
    let seq = i as u64;
    let c = clouds.receive(Some(WATCHDOG)).unwrap().expect("a cloud");
    assert_eq!(c.envelope().seq, seq);
    assert_eq!(c.payload().len(), 40);
    assert!((c.payload()[5].x - (-0.295)).abs() < 1e-6 && (c.payload()[5].z - 0.05).abs() < 1e-6);
    let b = blobs.receive(Some(WATCHDOG)).unwrap().expect("blobs");
    assert_eq!(
        (b.envelope().seq, b.header().width, b.header().height),
        (seq, 320, 240)
    );
    let blob = b.payload()[0];
    assert_eq!(
        (blob.tlx, blob.bry, blob.id, blob.area),
        (10.0, 60.0, 1, 900)
    );
    let n = notes.receive(Some(WATCHDOG)).unwrap().expect("a Bottle");
    assert_eq!(
        String::from_utf8_lossy(n.payload()),
        "detected [ok] (score 0.75) \"two words\""
    );

    // An RPC port served by Python.
    json_line(&script, "serving");
    assert_eq!(rpc(&d, "/py/rpc", &["sum", "1", "2", "3.5"]), "[ack] 6.5");
    json_line(&script, "served");
    drop((clouds, blobs, notes, node));
}
