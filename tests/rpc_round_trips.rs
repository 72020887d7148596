//! RPC round trips with yarpdataplayer's words, malformed Bottles answered NACK.

use std::time::Duration;

use crate::record_and_replay::write_session;
use crate::util::{Proc, domain, eventually, rpc, wait_for_port};

#[test]
fn player_answers_yarpdataplayer_words() {
    let d = domain("rpcwords");
    let tmp = tempfile::tempdir().unwrap();
    let session = write_session(tmp.path(), 6);
    let dir = session.to_str().unwrap();
    let mut player = Proc::start(
        "data-player",
        &d,
        &["--name", "/p", "--dir", dir, "--autoplay", "false"],
    );
    wait_for_port(&d, "/p/rpc:i", Duration::from_secs(15));
    assert_eq!(rpc(&d, "/p/rpc:i", &["getStatus"]), "stopped");
    assert_eq!(rpc(&d, "/p/rpc:i", &["getFrame", "left"]), "0");
    assert_eq!(rpc(&d, "/p/rpc:i", &["step"]), "[ok]");
    assert_eq!(rpc(&d, "/p/rpc:i", &["getStatus"]), "paused");
    assert_eq!(
        rpc(&d, "/p/rpc:i", &["getFrame", "/icub/camcalib/left/out"]),
        "1"
    );
    assert_eq!(rpc(&d, "/p/rpc:i", &["setFrame", "4"]), "[ok]");
    assert_eq!(rpc(&d, "/p/rpc:i", &["getFrame", "left"]), "4");
    assert_eq!(rpc(&d, "/p/rpc:i", &["setFrame", "99"]), "[fail]");
    assert_eq!(rpc(&d, "/p/rpc:i", &["getFrame", "nosuchpart"]), "-1");
    assert_eq!(rpc(&d, "/p/rpc:i", &["play"]), "[ok]");
    eventually("the playback to end", Duration::from_secs(15), || {
        rpc(&d, "/p/rpc:i", &["getStatus"]) == "stopped"
    });
    assert_eq!(rpc(&d, "/p/rpc:i", &["getSliderPercentage"]), "100");
    assert!(rpc(&d, "/p/rpc:i", &["help"]).starts_with("[help]"));
    assert_eq!(rpc(&d, "/p/rpc:i", &["quit"]), "[ok]");
    let status = player
        .wait_exit(Duration::from_secs(10))
        .expect("quit ends the player");
    assert!(status.success());
}

#[test]
fn malformed_bottles_get_nack_and_the_server_keeps_serving() {
    let d = domain("rpcbad");
    let tmp = tempfile::tempdir().unwrap();
    let session = write_session(tmp.path(), 2);
    let _player = Proc::start(
        "data-player",
        &d,
        &[
            "--name",
            "/q",
            "--dir",
            session.to_str().unwrap(),
            "--autoplay",
            "false",
        ],
    );
    wait_for_port(&d, "/q/rpc:i", Duration::from_secs(15));
    for bad in [
        "(unbalanced",
        "\"open string",
        "[toolongvocab]",
        "{1 2 300}",
        ")",
    ] {
        let reply = rpc(&d, "/q/rpc:i", &[bad]);
        assert!(
            reply.starts_with("[nack] \"malformed bottle"),
            "{bad:?} -> {reply}"
        );
    }
    let reply = rpc(&d, "/q/rpc:i", &["frobnicate", "1", "2"]);
    assert!(
        reply.starts_with("[nack]") && reply.contains("frobnicate"),
        "{reply}"
    );
    assert_eq!(rpc(&d, "/q/rpc:i", &["setFrame", "notanumber"]), "[fail]");
    assert_eq!(rpc(&d, "/q/rpc:i", &["getStatus"]), "stopped");
}
