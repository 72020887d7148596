//! `yarp-bridge` against the real YARP programs (3.12 and 4.0 from `../shared/tools/yarp`):
//! `yarp write`/`yarp read` through imported and exported ports with every Bottle type,
//! `yarp rpc` to an exported RPC port, images both ways, the fake iCub's cameras and
//! encoders driving `sfm`, a grasp posture moving the fake arm, the name server restarted
//! mid-run and garbage sent to the bridge's ports.

use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use iolite_ports::{
    Bottle, BottleHeader, BottleText, Domain, Envelope, Image, ImageHeader, ImageInfo, Joints,
    PixelFormat, PortName, PublisherBuilder, Stereo, SubscriberBuilder, now_stamp,
};
use iolite_yarp::{Item, OutputPort, YarpVersion};

use crate::util::{Proc, domain, eventually, rpc};
use crate::yarp_network::{Release, YarpNet, YarpProc};

const WAIT: Duration = Duration::from_secs(20);

/// Starts the bridge called `name` with `settings` (RON fields, without the server).
fn bridge(net: &YarpNet, dom: &str, name: &str, release: Release, settings: &str) -> Proc {
    let file = net
        .scratch("bridge")
        .join(format!("{}.ron", name.trim_start_matches('/')));
    let text = format!(
        "(yarp_server: Some(\"{}\"), yarp_version: {}, {settings})",
        net.server_addr(),
        release.number()
    );
    std::fs::write(&file, text).expect("write the bridge's settings");
    Proc::start(
        "yarp-bridge",
        dom,
        &["--name", name, "--from", file.to_str().unwrap()],
    )
}

fn yarp(net: &YarpNet, args: &[&str]) -> YarpProc {
    let mut c = net.command("yarp");
    c.args(args);
    YarpProc::start(c)
}

/// Every type `yarp write` can type, as a line.
const ALL_TEXT_TYPES: &str =
    r#"42 -7 1099511627776 3.14 -0.5 "hello world" (1 2 (nested list)) [vocb] {1 2 255} ()"#;

fn same_bottle(printed: &str, expected: &str) {
    let a = Bottle::parse(printed).unwrap_or_else(|e| panic!("{printed:?} is not a Bottle: {e}"));
    let b = Bottle::parse(expected).unwrap();
    assert_eq!(a, b, "printed {printed:?}, expected {expected:?}");
}

fn write_and_read_through_the_bridge(release: Release) {
    let net = YarpNet::server(release);
    let d = domain(&format!("ywr{}", release.number()));
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("test").unwrap();
    let imported = SubscriberBuilder::<BottleText>::new(&node, PortName::new("/w").unwrap())
        .create()
        .unwrap();
    let out = PublisherBuilder::<BottleText>::new(&node, PortName::new("/t/out").unwrap())
        .create()
        .unwrap();
    let mut writer = yarp(&net, &["write", "/w"]);
    net.wait_registered("/w", WAIT);
    let _bridge = bridge(
        &net,
        &d,
        "/ybwr",
        release,
        r#"import: ["/w"], export: ["/t/out"]"#,
    );

    // yarp write -> imported iolite port
    let mut got = None;
    eventually("yarp write reaches the imported port", WAIT, || {
        writer.send_line(ALL_TEXT_TYPES);
        got = imported.receive(Some(Duration::from_millis(300))).unwrap();
        got.is_some()
    });
    let m = got.unwrap();
    same_bottle(std::str::from_utf8(m.payload()).unwrap(), ALL_TEXT_TYPES);
    assert!(
        (m.envelope().stamp - now_stamp()).abs() < 10.0,
        "the message is stamped on arrival"
    );

    // exported iolite port -> yarp read
    net.wait_registered("/t/out", WAIT);
    let reader = yarp(&net, &["read", "/r", "/t/out"]);
    let mut line = None;
    eventually("an exported message reaches yarp read", WAIT, || {
        let envelope = Envelope {
            seq: 5,
            stamp: now_stamp(),
        };
        out.publish(BottleHeader { envelope }, ALL_TEXT_TYPES.as_bytes())
            .unwrap();
        line = reader.next_data_line(Duration::from_millis(300));
        line.is_some()
    });
    same_bottle(&line.unwrap(), ALL_TEXT_TYPES);
}

#[test]
fn yarp_write_and_yarp_read_through_the_bridge_with_yarp_3() {
    write_and_read_through_the_bridge(Release::V3);
}

#[test]
fn yarp_write_and_yarp_read_through_the_bridge_with_yarp_4() {
    write_and_read_through_the_bridge(Release::V4);
}

/// Every wire type, written by iolite's own output port, as `yarp read` prints it.
fn every_wire_type_reaches_yarp_read(release: Release) {
    let net = YarpNet::server(release);
    let version = if release == Release::V3 {
        YarpVersion::V3
    } else {
        YarpVersion::V4
    };
    let port = OutputPort::open(&net.ns(), "/t/types", version).unwrap();
    let reader = yarp(&net, &["read", "/r", "/t/types"]);
    let items = vec![
        Item::Int8(-5),
        Item::Int16(300),
        Item::Int32(42),
        Item::Int64(1 << 40),
        Item::Float32(1.5),
        Item::Float64(3.25),
        Item::Vocab32(u32::from_le_bytes(*b"ok\0\0")),
        Item::String("hello world".into()),
        Item::Blob(vec![1, 2, 255]),
        Item::List(vec![
            Item::Int32(1),
            Item::List(vec![Item::String("nested".into())]),
        ]),
        Item::List(vec![Item::Float64(0.5), Item::Float64(0.25)]),
    ];
    let mut bytes = Vec::new();
    iolite_yarp::encode_bottle(&items, version, &mut bytes);
    let mut line = None;
    eventually("yarp read prints every type", WAIT, || {
        port.write(&[&bytes], None);
        line = reader.next_data_line(Duration::from_millis(300));
        line.is_some()
    });
    same_bottle(
        &line.unwrap(),
        r#"-5 300 42 1099511627776 1.5 3.25 [ok] "hello world" {1 2 255} (1 (nested)) (0.5 0.25)"#,
    );
}

#[test]
fn every_bottle_type_reaches_yarp_read_with_yarp_3() {
    every_wire_type_reaches_yarp_read(Release::V3);
}

#[test]
fn every_bottle_type_reaches_yarp_read_with_yarp_4() {
    every_wire_type_reaches_yarp_read(Release::V4);
}

/// `yarp rpc PORT` with `lines` typed on its stdin, and what it printed (its stdout is
/// buffered when it is not a terminal, so it is read once the program has exited).
fn yarp_rpc(net: &YarpNet, port: &str, lines: &str) -> String {
    let mut c = net.command("yarp");
    c.args(["rpc", port])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null());
    let mut child = c.spawn().expect("start yarp rpc");
    let mut stdin = child.stdin.take().expect("piped");
    stdin
        .write_all(lines.as_bytes())
        .expect("type the requests");
    drop(stdin);
    let start = Instant::now();
    while child.try_wait().ok().flatten().is_none() {
        if start.elapsed() > WAIT {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().expect("yarp rpc's output");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn yarp_rpc_calls_an_exported_rpc_port() {
    let net = YarpNet::server(Release::V3);
    let d = domain("yrpc");
    let _bridge = bridge(
        &net,
        &d,
        "/ybrpc",
        Release::V3,
        r#"rpc_export: ["/ybrpc/rpc"]"#,
    );
    net.wait_registered("/ybrpc/rpc", WAIT);
    let mut printed = String::new();
    eventually("yarp rpc gets an answer", WAIT, || {
        printed = yarp_rpc(&net, "/ybrpc/rpc", "status\nno_such_word 1 2\n");
        printed.matches("Response:").count() == 2
    });
    let replies: Vec<&str> = printed
        .lines()
        .filter(|l| l.starts_with("Response:"))
        .collect();
    assert!(
        replies[0].starts_with("Response: [ack]") && replies[0].contains("rpc_export /ybrpc/rpc"),
        "{printed}"
    );
    assert!(
        replies[1].contains("nack") || replies[1].contains("fail"),
        "{printed}"
    );
}

fn test_image(w: u32, h: u32) -> Vec<u8> {
    (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect()
}

/// The pixels `yarp read` printed for an image: `[mat] [rgb] (...) {b0 b1 ...}`.
fn printed_pixels(line: &str) -> (Vec<i64>, Vec<u8>) {
    let b = Bottle::parse(line).unwrap_or_else(|e| panic!("not an image line: {e}"));
    let header: Vec<i64> = b
        .get(2)
        .and_then(|v| v.as_list())
        .unwrap()
        .iter()
        .filter_map(|v| v.as_int())
        .collect();
    let pixels = b.get(3).and_then(|v| v.as_blob()).unwrap().to_vec();
    (header, pixels)
}

fn images_both_ways(release: Release) {
    for (w, h) in [(320u32, 240u32), (640, 480)] {
        let size = format!("{w}x{h}");
        let net = YarpNet::robot(
            release,
            &[
                "--size", &size, "--cams", "left", "--parts", "", "--mode", "grid",
            ],
        );
        let d = domain(&format!("yim{}{w}", release.number()));
        let dom = Domain::named(&d).unwrap();
        let node = dom.node("test").unwrap();
        let camera =
            SubscriberBuilder::<Image>::new(&node, PortName::new("/icub/cam/left").unwrap())
                .create()
                .unwrap();
        let out = PublisherBuilder::<Image>::new(&node, PortName::new("/t/img:o").unwrap())
            .initial_len((w * h * 3) as usize)
            .create()
            .unwrap();
        let _bridge = bridge(
            &net,
            &d,
            "/ybim",
            release,
            r#"import: ["/icub/cam/left"], export: ["/t/img:o"]"#,
        );

        // YARP camera -> iolite image, with the camera's envelope
        let mut frames = Vec::new();
        eventually("camera frames arrive", WAIT, || {
            if let Some(m) = camera.receive(Some(Duration::from_millis(200))).unwrap() {
                frames.push((
                    m.header().width,
                    m.header().height,
                    m.header().format,
                    m.envelope(),
                    m.payload().len(),
                ));
            }
            frames.len() >= 3
        });
        for (fw, fh, format, envelope, len) in &frames {
            assert_eq!(
                (*fw, *fh, *format),
                (w, h, PixelFormat::Rgb8 as u32),
                "{release:?} {size}"
            );
            assert_eq!(*len, (w * h * 3) as usize);
            assert!(
                (envelope.stamp - now_stamp()).abs() < 5.0,
                "the camera's stamp is kept"
            );
        }
        assert!(
            frames.windows(2).all(|f| f[1].3.seq > f[0].3.seq),
            "the camera's sequence numbers are kept"
        );

        // iolite image -> yarp read
        net.wait_registered("/t/img:o", WAIT);
        let reader = yarp(&net, &["read", "/r", "/t/img:o"]);
        let pixels = test_image(w, h);
        let mut line = None;
        // yarp read prints a 640x480 image as a 3.5 MB line: slow on a loaded machine.
        eventually(
            "an exported image reaches yarp read",
            Duration::from_secs(60),
            || {
                let info = ImageInfo::packed(w, h, PixelFormat::Rgb8, now_stamp());
                out.publish(
                    ImageHeader::new(
                        Envelope {
                            seq: 1,
                            stamp: info.stamp,
                        },
                        info,
                    ),
                    &pixels,
                )
                .unwrap();
                line = reader.next_data_line(Duration::from_secs(3));
                line.is_some()
            },
        );
        let (header, printed) = printed_pixels(&line.unwrap());
        assert_eq!(header[0], 3, "depth");
        assert_eq!((header[3], header[4]), (i64::from(w), i64::from(h)));
        assert_eq!(
            printed, pixels,
            "{release:?} {size}: every pixel arrives unchanged"
        );
    }
}

#[test]
fn images_cross_the_bridge_both_ways_with_yarp_3() {
    images_both_ways(Release::V3);
}

#[test]
fn images_cross_the_bridge_both_ways_with_yarp_4() {
    images_both_ways(Release::V4);
}

#[test]
fn the_fake_robots_cameras_and_encoders_drive_sfm() {
    let net = YarpNet::robot(
        Release::V3,
        &["--parts", "head:6 torso:3", "--mode", "rand"],
    );
    let d = domain("ysfm");
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("test").unwrap();
    let stereo =
        SubscriberBuilder::<Stereo>::new(&node, PortName::new("/yarpdataplayer/stereo:o").unwrap())
            .create()
            .unwrap();
    let disparity = SubscriberBuilder::<Image>::new(&node, PortName::new("/SFM/disp:o").unwrap())
        .create()
        .unwrap();
    let _bridge = bridge(
        &net,
        &d,
        "/ybsfm",
        Release::V3,
        r#"stereo: Some((left: "/icub/cam/left", right: "/icub/cam/right", max_pair_dt: 0.05))"#,
    );
    // The fake cameras are not synchronised (a real iCub's are): pairs up to 50 ms apart.
    let _sfm = Proc::start("sfm", &d, &["--max_pair_dt", "0.05"]);
    let mut c = net.command("yarp");
    c.args(["rpc", "/icub/head/rpc:i"]);
    let mut head = YarpProc::start(c);
    head.send_line("set pos 0 12");
    let mut seen_head = 0.0;
    eventually("stereo frames carry the head encoders", WAIT, || {
        if let Some(m) = stereo.receive(Some(Duration::from_millis(200))).unwrap() {
            let h = m.header();
            assert_eq!(
                (h.left.width, h.left.height, h.right.width),
                (320, 240, 320)
            );
            assert!(
                (h.left.stamp - h.right.stamp).abs() <= 0.05,
                "left and right are paired by stamp"
            );
            seen_head = h.head[0];
        }
        (seen_head - 12.0).abs() < 1e-9
    });
    let mut disp = None;
    eventually(
        "sfm publishes a disparity map of a robot frame",
        Duration::from_secs(40),
        || {
            disp = disparity
                .receive(Some(Duration::from_millis(300)))
                .unwrap()
                .map(|m| (m.header().width, m.envelope()));
            disp.is_some()
        },
    );
    let (width, envelope) = disp.unwrap();
    assert_eq!(width, 320);
    assert!(
        (envelope.stamp - now_stamp()).abs() < 10.0,
        "the disparity carries the camera's stamp"
    );
}

#[test]
fn a_grasp_posture_moves_the_fake_arm_within_its_limits() {
    let net = YarpNet::robot(
        Release::V3,
        &["--cams", "", "--parts", "torso:3 right_arm:16"],
    );
    let d = domain("yarm");
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("test").unwrap();
    let arm =
        SubscriberBuilder::<Joints>::new(&node, PortName::new("/icub/right_arm/state:o").unwrap())
            .create()
            .unwrap();
    let torso =
        SubscriberBuilder::<Joints>::new(&node, PortName::new("/icub/torso/state:o").unwrap())
            .create()
            .unwrap();
    let _bridge = bridge(
        &net,
        &d,
        "/ybarm",
        Release::V3,
        r#"import: ["/icub/right_arm/state:o", "/icub/torso/state:o"], motion: (max_speed_deg_s: 25.0)"#,
    );
    crate::util::wait_for_port(&d, "/ybarm/rpc", WAIT);
    // The newest state (the boards stream at 100 Hz: drain, don't wait for silence).
    let latest = |s: &iolite_ports::Subscriber<Joints>| {
        let mut last = s
            .receive(Some(Duration::from_millis(300)))
            .unwrap()
            .map(|m| m.payload().to_vec());
        while let Some(m) = s.try_receive().unwrap() {
            last = Some(m.payload().to_vec());
        }
        last
    };
    eventually("the encoders are imported", WAIT, || {
        latest(&arm).is_some() && latest(&torso).is_some()
    });

    // Refused before anything moves: the elbow past the model's limit, a speed over the limit.
    let elbow = rpc(
        &d,
        "/ybarm/rpc",
        &["move_arm", "right", "(10 5 8 5 30 20 150 10 10 10)"],
    );
    assert!(
        elbow.contains("nack") && elbow.contains("joint 3"),
        "{elbow}"
    );
    let fast = rpc(
        &d,
        "/ybarm/rpc",
        &["move_arm", "right", "(10 5 8 5 30 20 50 10 10 10)", "90"],
    );
    assert!(fast.contains("nack") && fast.contains("speed"), "{fast}");
    assert!(
        latest(&arm).unwrap().iter().all(|&q| q == 0.0),
        "a refused move moves nothing"
    );

    // iKin's arm chain: torso pitch roll yaw, then the 7 arm joints.
    let ok = rpc(
        &d,
        "/ybarm/rpc",
        &["move_arm", "right", "(10 5 8 5 30 20 50 10 10 10)", "20"],
    );
    assert!(ok.contains("ack") && !ok.contains("nack"), "{ok}");
    eventually("the arm's state reaches the target", WAIT, || {
        latest(&arm).is_some_and(|q| q[..7] == [5.0, 30.0, 20.0, 50.0, 10.0, 10.0, 10.0])
    });
    eventually(
        "the torso's state reaches the target in board order (yaw roll pitch)",
        WAIT,
        || latest(&torso).is_some_and(|q| q == [8.0, 5.0, 10.0]),
    );
}

#[test]
fn the_bridge_outlives_a_name_server_restart_and_a_writer_restart() {
    let mut net = YarpNet::server(Release::V3);
    let d = domain("yrst");
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("test").unwrap();
    let imported = SubscriberBuilder::<BottleText>::new(&node, PortName::new("/w").unwrap())
        .create()
        .unwrap();
    let out = PublisherBuilder::<BottleText>::new(&node, PortName::new("/t/out").unwrap())
        .create()
        .unwrap();
    let mut writer = yarp(&net, &["write", "/w"]);
    net.wait_registered("/w", WAIT);
    let _bridge = bridge(
        &net,
        &d,
        "/ybrst",
        Release::V3,
        r#"import: ["/w"], export: ["/t/out"]"#,
    );
    let read_one = |net: &YarpNet, reader_name: &str| {
        let reader = yarp(net, &["read", reader_name, "/t/out"]);
        let mut line = None;
        eventually("yarp read gets an exported message", WAIT, || {
            out.publish(
                BottleHeader {
                    envelope: Envelope {
                        seq: 1,
                        stamp: now_stamp(),
                    },
                },
                b"hello 1",
            )
            .unwrap();
            line = reader.next_data_line(Duration::from_millis(300));
            line.is_some()
        });
        assert_eq!(line.unwrap(), "hello 1");
    };
    net.wait_registered("/t/out", WAIT);
    read_one(&net, "/r1");
    eventually("the import works", WAIT, || {
        writer.send_line("before");
        imported
            .receive(Some(Duration::from_millis(300)))
            .unwrap()
            .is_some()
    });

    // The writer goes away (a new name server would hand its port to the next program, as
    // YARP's own ports are numbered by the server), then the name server dies and comes back.
    drop(writer);
    net.kill_server();
    std::thread::sleep(Duration::from_millis(500));
    net.start_server();
    // The bridge registers its ports again by itself.
    net.wait_registered("/t/out", WAIT);
    net.wait_registered("/ybrst/w", WAIT);
    read_one(&net, "/r2");

    // A new writer comes (on the new server): the import reconnects.
    let mut writer = yarp(&net, &["write", "/w"]);
    net.wait_registered("/w", WAIT);
    let mut got = None;
    eventually("the import reconnects to the new writer", WAIT, || {
        writer.send_line("after restart");
        got = imported.receive(Some(Duration::from_millis(300))).unwrap();
        got.as_ref()
            .is_some_and(|m| m.payload() == b"after restart")
    });
}

/// Sends `bytes` to the port `name` and waits for the bridge to close the connection.
fn send_garbage(net: &YarpNet, name: &str, bytes: &[u8]) {
    let contact = net.ns().resolve(name).unwrap();
    let mut s = TcpStream::connect(contact.socket_addr().unwrap()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let _ = s.write_all(bytes);
    let start = Instant::now();
    let mut buf = [0u8; 256];
    loop {
        match std::io::Read::read(&mut s, &mut buf) {
            Ok(0) | Err(_) => break,
            Ok(_) => assert!(
                start.elapsed() < Duration::from_secs(10),
                "{name} kept a garbage connection open"
            ),
        }
    }
}

#[test]
fn garbage_closes_only_its_own_connection() {
    let net = YarpNet::server(Release::V3);
    let d = domain("ygbg");
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("test").unwrap();
    let out = PublisherBuilder::<BottleText>::new(&node, PortName::new("/t/out").unwrap())
        .create()
        .unwrap();
    let imported = SubscriberBuilder::<BottleText>::new(&node, PortName::new("/w").unwrap())
        .create()
        .unwrap();
    let mut writer = yarp(&net, &["write", "/w"]);
    net.wait_registered("/w", WAIT);
    let mut bridge = bridge(
        &net,
        &d,
        "/ybgbg",
        Release::V3,
        r#"import: ["/w"], export: ["/t/out"], rpc_export: ["/ybgbg/rpc"]"#,
    );
    for name in ["/t/out", "/ybgbg/w", "/ybgbg/rpc"] {
        net.wait_registered(name, WAIT);
    }
    let mut hello = vec![
        0x59, 0x41, 0xe4, 0x1e, 0, 0, 0x52, 0x50, 3, 0, 0, 0, b'/', b'x', 0,
    ];
    let huge = {
        let mut m = hello.clone();
        m.extend_from_slice(&[
            0x59, 0x41, 10, 0, 0, 0, 0x52, 0x50, 2, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
            0xff,
        ]);
        m.extend_from_slice(&8i32.to_le_bytes());
        m.extend_from_slice(&i32::MAX.to_le_bytes());
        m.extend_from_slice(&0i32.to_le_bytes());
        m
    };
    let bad_bottle = {
        let mut m = hello.clone();
        m.extend_from_slice(&[
            0x59, 0x41, 10, 0, 0, 0, 0x52, 0x50, 2, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
            0xff,
        ]);
        m.extend_from_slice(&8i32.to_le_bytes());
        m.extend_from_slice(&8i32.to_le_bytes());
        m.extend_from_slice(&0i32.to_le_bytes());
        m.extend_from_slice(&[0, 0, 0, 0, b'~', b'D', 0, 1]);
        m.extend_from_slice(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f]);
        m
    };
    let mut noise = Vec::new();
    let mut x: u32 = 12345;
    for _ in 0..4096 {
        x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
        noise.push((x >> 16) as u8);
    }
    hello.extend_from_slice(&noise);
    for name in ["/t/out", "/ybgbg/w", "/ybgbg/rpc"] {
        for garbage in [
            &noise[..],
            &hello[..],
            &huge[..],
            &bad_bottle[..],
            b"CONNACK x\r\na\r\n[add] \"/nowhere\"\r\nq\r\n",
            b"GET / HTTP/1.1\r\n\r\n",
        ] {
            send_garbage(&net, name, garbage);
        }
    }
    assert!(
        bridge.wait_exit(Duration::from_millis(200)).is_none(),
        "the bridge is still running"
    );
    // Every link still works.
    let reader = yarp(&net, &["read", "/r", "/t/out"]);
    eventually("the export still works", WAIT, || {
        out.publish(
            BottleHeader {
                envelope: Envelope {
                    seq: 1,
                    stamp: now_stamp(),
                },
            },
            b"still here",
        )
        .unwrap();
        reader.next_data_line(Duration::from_millis(300)).is_some()
    });
    eventually("the import still works", WAIT, || {
        writer.send_line("still here");
        imported
            .receive(Some(Duration::from_millis(300)))
            .unwrap()
            .is_some()
    });
    let status = rpc(&d, "/ybgbg/rpc", &["status"]);
    assert!(status.contains("import /w"), "{status}");
}

/// `scripts/apps/iol-grasping-yarp.ron` on the fake iCub: the application as shipped, with
/// only the bridge's settings pointed at the fake robot (its cameras are not calibrated:
/// `/icub/cam/*` instead of `/icub/camcalib/*/out`). YARP's tools then reach the pipeline:
/// `yarp rpc` the manager, `yarp read` the disparity.
#[test]
fn the_live_robot_application_runs_on_the_fake_icub() {
    let net = YarpNet::robot(Release::V3, &["--mode", "rand"]);
    let d = domain("yapp");
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let run = net.scratch("app");
    let settings = std::fs::read_to_string(repo.join("scripts/apps/yarp-bridge-icub.ron")).unwrap();
    let settings = settings
        .replace(
            "yarp_server: None",
            &format!("yarp_server: Some(\"{}\")", net.server_addr()),
        )
        .replace("/icub/camcalib/left/out", "/icub/cam/left")
        .replace("/icub/camcalib/right/out", "/icub/cam/right")
        .replace("max_pair_dt: 0.02", "max_pair_dt: 0.05");
    std::fs::write(run.join("yarp-bridge-fake-icub.ron"), settings).unwrap();
    let app = std::fs::read_to_string(repo.join("scripts/apps/iol-grasping-yarp.ron")).unwrap();
    assert!(
        app.contains("scripts/apps/yarp-bridge-icub.ron"),
        "the application names the bridge's settings"
    );
    let app = app.replace(
        "scripts/apps/yarp-bridge-icub.ron",
        "yarp-bridge-fake-icub.ron",
    );
    std::fs::write(run.join("app.ron"), app).unwrap();
    let mut c = std::process::Command::new(crate::util::bin("iolite"));
    c.current_dir(&run)
        .args([
            "run",
            "app.ron",
            "--duration",
            "150",
            "--startup-timeout",
            "60",
        ])
        .env("IOLITE_DOMAIN", &*d)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    let _app = YarpProc::start(c);
    net.wait_registered("/iolStateMachineHandler/human:rpc", Duration::from_secs(60));
    net.wait_registered("/SFM/disp:o", Duration::from_secs(60));
    let mut printed = String::new();
    eventually(
        "yarp rpc reaches the manager through the bridge",
        Duration::from_secs(40),
        || {
            printed = yarp_rpc(&net, "/iolStateMachineHandler/human:rpc", "help\n");
            printed.contains("Response:")
        },
    );
    assert!(!printed.contains("unavailable"), "{printed}");
    let reader = yarp(&net, &["read", "/r", "/SFM/disp:o"]);
    let line = reader
        .next_data_line(Duration::from_secs(80))
        .expect("sfm's disparity reaches yarp read");
    assert!(
        line.starts_with("[mat] [dec]"),
        "a float image: {}",
        &line[..line.len().min(80)]
    );
}
