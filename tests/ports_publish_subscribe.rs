//! publish/subscribe between two binaries, a killed publisher replaced, bad names.

use std::time::Duration;

use crate::util::{Proc, domain, iolite, wait_for_port};

const WATCHDOG: Duration = Duration::from_secs(15);

#[test]
fn bottles_flow_between_two_processes_in_order() {
    let d = domain("pubsub");
    let mut writer = Proc::start("iolite", &d, &["port", "write", "/t/chatter:o"]);
    wait_for_port(&d, "/t/chatter:o", WATCHDOG);
    let reader = Proc::start(
        "iolite",
        &d,
        &["port", "read", "/t/chatter:o", "--envelope"],
    );
    // Lines sent before the reader is connected are not delivered (as in YARP), so keep
    // sending until the reader has seen one, then check order and content of the rest.
    let mut first = None;
    for i in 0..200 {
        writer.send_line(&format!("Point {i} (1.5 \"two words\")"));
        if let Some(line) = reader.next_line(Duration::from_millis(50)) {
            first = Some(line);
            break;
        }
    }
    let first = first.expect("the reader received a message");
    let seq0: u64 = first.split_whitespace().next().unwrap().parse().unwrap();
    for k in 1..=5 {
        writer.send_line(&format!("Point {} (1.5 \"two words\")", 1000 + k));
        let line = reader.next_line(WATCHDOG).expect("a message");
        let mut words = line.splitn(3, ' ');
        let seq: u64 = words.next().unwrap().parse().unwrap();
        let stamp: f64 = words.next().unwrap().parse().unwrap();
        assert_eq!(seq, seq0 + k, "sequence numbers count every message");
        assert!(stamp > 1.0e9, "stamped with the time of sending");
        assert_eq!(
            words.next().unwrap(),
            format!("Point {} (1.5 \"two words\")", 1000 + k)
        );
    }
}

#[test]
fn a_restarted_publisher_reaches_the_same_subscriber_after_kill_9() {
    let d = domain("kill9");
    let reader = Proc::start("iolite", &d, &["port", "read", "/t/state:o"]);
    let sent = |writer: &mut Proc, text: &str| {
        for _ in 0..200 {
            writer.send_line(text);
            if let Some(line) = reader.next_line(Duration::from_millis(50)) {
                assert_eq!(line, text);
                return;
            }
        }
        panic!("{text} never arrived");
    };
    let mut first = Proc::start("iolite", &d, &["port", "write", "/t/state:o"]);
    sent(&mut first, "from the first writer");
    first.kill9();
    let mut second = Proc::start("iolite", &d, &["port", "write", "/t/state:o"]);
    sent(&mut second, "from the second writer");
    let mut third = Proc::start("iolite", &d, &["port", "write", "/t/state:o"]);
    second.kill9();
    sent(&mut third, "from the third writer");
}

#[test]
fn bad_port_names_are_refused_with_the_reason() {
    let d = domain("names");
    for (args, needle) in [
        (vec!["port", "read", "no-slash"], "must start with '/'"),
        (vec!["port", "write", "/a b"], "not allowed"),
        (vec!["port", "rpc", "/x//y", "help"], "empty path segment"),
    ] {
        let out = iolite(&d, &args);
        assert!(!out.status.success(), "{args:?} must fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("invalid port name") && err.contains(needle),
            "{args:?}: {err}"
        );
    }
    let out = std::process::Command::new(crate::util::bin("data-player"))
        .args(["--name", "player"])
        .env("IOLITE_DOMAIN", &*d)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid port name"));
}

#[test]
fn rpc_to_a_port_nobody_serves_fails_at_once() {
    let d = domain("noserver");
    let out = iolite(&d, &["port", "rpc", "/nobody/rpc", "help"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no such port"));
}
