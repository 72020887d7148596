//! `yarp-bridge` against the real YARP programs (3.12 and 4.0 from `../shared/tools/yarp`):
//! `yarp write`/`yarp read` through imported and exported ports with every Bottle type,
//! `yarp rpc` to an exported RPC port, images both ways, the fake iCub's cameras and
//! encoders driving `sfm`, a grasp posture moving the fake arm, the name server restarted
//! mid-run, garbage sent to the bridge's ports, and the live-robot application.

use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use iolite_ports::{
    Bottle, BottleHeader, BottleText, Context, Domain, Envelope, Image, ImageHeader, ImageInfo,
    Joints, ModuleName, PixelFormat, Publisher, Stereo, Subscriber, now_stamp,
};
use iolite_yarp::{Item, OutputPort, YarpVersion};

use crate::util::{Proc, TestDomain, bin, domain, eventually, output_within, rpc, wait_for_port};
use crate::yarp_network::{Release, YarpNet, next_data_line};

const WAIT: Duration = Duration::from_secs(20);

/// The test's own node in the domain `d`.
fn test_ports(d: &str) -> Context {
    Context::new(ModuleName::new("/test").unwrap(), Domain::named(d).unwrap()).unwrap()
}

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

/// `yarp write /w` imported as the iolite port `/w`, and the iolite port `/t/out` exported,
/// through a bridge called `name` (plus `extra` settings). Processes stop before the ports
/// close and the domain is released (field order).
struct BottleRig {
    bridge: Proc,
    writer: Proc,
    imported: Subscriber<BottleText>,
    out: Publisher<BottleText>,
    _ports: Context,
    d: TestDomain,
}

impl BottleRig {
    fn new(net: &YarpNet, tag: &str, name: &str, release: Release, extra: &str) -> Self {
        let d = domain(tag);
        let ports = test_ports(&d);
        let imported = ports.open_subscriber("/w").unwrap();
        let out = ports.open_publisher("/t/out").unwrap();
        let writer = net.yarp(&["write", "/w"]);
        net.wait_registered("/w", WAIT);
        let settings = format!(r#"import: ["/w"], export: ["/t/out"], {extra}"#);
        let bridge = bridge(net, &d, name, release, &settings);
        Self {
            bridge,
            writer,
            imported,
            out,
            _ports: ports,
            d,
        }
    }

    /// Types `line` into `yarp write` until the imported port gets it; its envelope and text.
    fn write_until_imported(&mut self, line: &str) -> (Envelope, String) {
        let expected = Bottle::parse(line).unwrap();
        let mut got = None;
        eventually("yarp write reaches the imported port", WAIT, || {
            self.writer.send_line(line);
            got = self
                .imported
                .receive(Some(Duration::from_millis(300)))
                .unwrap()
                .map(|m| {
                    (
                        m.envelope(),
                        String::from_utf8_lossy(m.payload()).into_owned(),
                    )
                });
            got.as_ref()
                .is_some_and(|(_, text)| Bottle::parse(text).as_ref() == Ok(&expected))
        });
        got.unwrap()
    }

    /// Publishes `text` on the exported port until `yarp read READER /t/out` prints a line.
    fn read_exported(&self, net: &YarpNet, reader: &str, text: &str) -> String {
        let reader = net.yarp(&["read", reader, "/t/out"]);
        let mut line = None;
        eventually("an exported message reaches yarp read", WAIT, || {
            let envelope = Envelope {
                seq: 5,
                stamp: now_stamp(),
            };
            self.out
                .publish(BottleHeader { envelope }, text.as_bytes())
                .unwrap();
            line = next_data_line(&reader, Duration::from_millis(300));
            line.is_some()
        });
        line.unwrap()
    }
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
    let tag = format!("ywr{}", release.number());
    let mut rig = BottleRig::new(&net, &tag, "/ybwr", release, "");
    let (envelope, text) = rig.write_until_imported(ALL_TEXT_TYPES);
    same_bottle(&text, ALL_TEXT_TYPES);
    assert!(
        (envelope.stamp - now_stamp()).abs() < 10.0,
        "the message is stamped on arrival"
    );
    net.wait_registered("/t/out", WAIT);
    same_bottle(
        &rig.read_exported(&net, "/r", ALL_TEXT_TYPES),
        ALL_TEXT_TYPES,
    );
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
    let reader = net.yarp(&["read", "/r", "/t/types"]);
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
        line = next_data_line(&reader, Duration::from_millis(300));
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
    let mut command = net.command("yarp");
    command.args(["rpc", port]);
    let out = output_within(command, lines.as_bytes(), WAIT);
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
        let ports = test_ports(&d);
        let camera = ports.open_subscriber::<Image>("/icub/cam/left").unwrap();
        let out = ports
            .publisher::<Image>("/t/img:o")
            .unwrap()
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
                let h = m.header();
                frames.push((h.width, h.height, h.format, m.envelope(), m.payload().len()));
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
        let reader = net.yarp(&["read", "/r", "/t/img:o"]);
        let pixels = test_image(w, h);
        let mut line = None;
        // yarp read prints a 640x480 image as a 3.5 MB line: slow on a loaded machine.
        eventually(
            "an exported image reaches yarp read",
            Duration::from_secs(60),
            || {
                let info = ImageInfo::packed(w, h, PixelFormat::Rgb8, now_stamp());
                let envelope = Envelope {
                    seq: 1,
                    stamp: info.stamp,
                };
                out.publish(ImageHeader::new(envelope, info), &pixels)
                    .unwrap();
                line = next_data_line(&reader, Duration::from_secs(3));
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

/// Images from a YARP writer (iolite-yarp's own, checked byte for byte against YARP's
/// traces) reach the iolite port with every pixel and the writer's envelope: packed rows
/// straight into shared memory on the connection's thread, padded rows unpadded on the
/// import thread.
#[test]
fn imported_images_keep_every_pixel_packed_or_padded() {
    let net = YarpNet::server(Release::V3);
    let d = domain("yimpx");
    let ports = test_ports(&d);
    let imported = ports.open_subscriber::<Image>("/t/cam").unwrap();
    let camera = OutputPort::open(&net.ns(), "/t/cam", YarpVersion::V3).unwrap();
    let _bridge = bridge(&net, &d, "/ybpx", Release::V3, r#"import: ["/t/cam"]"#);
    // 320 wide: rows of 960 bytes, already multiples of 8; 213 wide: 639 padded to 640.
    for (seq, (w, h)) in [(320usize, 240usize), (213, 5)].into_iter().enumerate() {
        let mut head = Vec::new();
        let stride = iolite_yarp::encode_image_header(
            PixelFormat::Rgb8,
            w as u32,
            h as u32,
            iolite_yarp::wire_image::DEFAULT_QUANTUM,
            YarpVersion::V3,
            &mut head,
        )
        .unwrap();
        let padded: Vec<u8> = (0..stride * h).map(|i| (i * 7 % 251) as u8).collect();
        let expected: Vec<u8> = padded
            .chunks_exact(stride)
            .flat_map(|row| &row[..w * 3])
            .copied()
            .collect();
        let sent = Envelope {
            seq: seq as u64 + 100,
            stamp: now_stamp(),
        };
        let mut got = None;
        eventually(&format!("a {w}x{h} image is imported"), WAIT, || {
            camera.write(&[&head, &padded], Some(sent));
            while let Some(m) = imported.receive(Some(Duration::from_millis(200))).unwrap() {
                if m.header().width as usize == w {
                    got = Some((m.payload().to_vec(), m.envelope(), m.header().height));
                }
            }
            got.is_some()
        });
        let (pixels, envelope, height) = got.unwrap();
        assert_eq!(height as usize, h);
        assert_eq!(envelope.seq, sent.seq, "the writer's envelope");
        assert!((envelope.stamp - sent.stamp).abs() < 1e-3);
        assert!(pixels == expected, "{w}x{h}: every pixel arrives unchanged");
    }
}

#[test]
fn the_fake_robots_cameras_and_encoders_drive_sfm() {
    let net = YarpNet::robot(
        Release::V3,
        &["--parts", "head:6 torso:3", "--mode", "rand"],
    );
    let d = domain("ysfm");
    let ports = test_ports(&d);
    let stereo = ports
        .open_subscriber::<Stereo>("/yarpdataplayer/stereo:o")
        .unwrap();
    let disparity = ports.open_subscriber::<Image>("/SFM/disp:o").unwrap();
    let _bridge = bridge(
        &net,
        &d,
        "/ybsfm",
        Release::V3,
        r#"stereo: Some((left: "/icub/cam/left", right: "/icub/cam/right", max_pair_dt: 0.05))"#,
    );
    // The fake cameras are not synchronised (a real iCub's are): pairs up to 50 ms apart.
    let _sfm = Proc::start("sfm", &d, &["--max_pair_dt", "0.05"]);
    let mut head = net.yarp(&["rpc", "/icub/head/rpc:i"]);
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
    let ports = test_ports(&d);
    let arm = ports
        .open_subscriber::<Joints>("/icub/right_arm/state:o")
        .unwrap();
    let torso = ports
        .open_subscriber::<Joints>("/icub/torso/state:o")
        .unwrap();
    let _bridge = bridge(
        &net,
        &d,
        "/ybarm",
        Release::V3,
        r#"import: ["/icub/right_arm/state:o", "/icub/torso/state:o"], motion: (max_speed_deg_s: 25.0)"#,
    );
    wait_for_port(&d, "/ybarm/rpc", WAIT);
    // The newest state (the boards stream at 100 Hz: drain, don't wait for silence).
    let latest = |s: &Subscriber<Joints>| {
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
    let mut rig = BottleRig::new(&net, "yrst", "/ybrst", Release::V3, "");
    net.wait_registered("/t/out", WAIT);
    assert_eq!(rig.read_exported(&net, "/r1", "hello 1"), "hello 1");
    rig.write_until_imported("before");

    // The writer goes away (a new name server would hand its port to the next program, as
    // YARP's own ports are numbered by the server), then the name server dies and comes back.
    rig.writer.terminate(Duration::from_secs(3));
    net.kill_server();
    std::thread::sleep(Duration::from_millis(500));
    net.start_server();
    // The bridge registers its ports again by itself.
    net.wait_registered("/t/out", WAIT);
    net.wait_registered("/ybrst/w", WAIT);
    assert_eq!(rig.read_exported(&net, "/r2", "hello 1"), "hello 1");

    // A new writer comes (on the new server): the import reconnects.
    rig.writer = net.yarp(&["write", "/w"]);
    net.wait_registered("/w", WAIT);
    let (_, text) = rig.write_until_imported("after restart");
    assert_eq!(text, "after restart");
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

/// A binary message header with two blocks: the port command (8 bytes) and `len` bytes.
fn message_head(len: i32) -> Vec<u8> {
    let mut m = vec![
        0x59, 0x41, 10, 0, 0, 0, 0x52, 0x50, 2, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
    ];
    for l in [8, len, 0] {
        m.extend_from_slice(&l.to_le_bytes());
    }
    m
}

#[test]
fn garbage_closes_only_its_own_connection() {
    let net = YarpNet::server(Release::V3);
    let extra = r#"rpc_export: ["/ybgbg/rpc"]"#;
    let mut rig = BottleRig::new(&net, "ygbg", "/ybgbg", Release::V3, extra);
    for name in ["/t/out", "/ybgbg/w", "/ybgbg/rpc"] {
        net.wait_registered(name, WAIT);
    }
    let hello = [
        0x59, 0x41, 0xe4, 0x1e, 0, 0, 0x52, 0x50, 3, 0, 0, 0, b'/', b'x', 0,
    ];
    let huge = [&hello[..], &message_head(i32::MAX)].concat();
    let bad_bottle = [
        &hello[..],
        &message_head(8),
        &[0, 0, 0, 0, b'~', b'D', 0, 1],
        &[0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f],
    ]
    .concat();
    let mut noise = Vec::new();
    let mut x: u32 = 12345;
    for _ in 0..4096 {
        x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
        noise.push((x >> 16) as u8);
    }
    let hello_then_noise = [&hello[..], &noise].concat();
    for name in ["/t/out", "/ybgbg/w", "/ybgbg/rpc"] {
        for garbage in [
            &noise[..],
            &hello_then_noise[..],
            &huge[..],
            &bad_bottle[..],
            b"CONNACK x\r\na\r\n[add] \"/nowhere\"\r\nq\r\n",
            b"GET / HTTP/1.1\r\n\r\n",
        ] {
            send_garbage(&net, name, garbage);
        }
    }
    assert!(
        rig.bridge.wait_exit(Duration::from_millis(200)).is_none(),
        "the bridge is still running"
    );
    // Every link still works.
    assert_eq!(rig.read_exported(&net, "/r", "still here"), "still here");
    rig.write_until_imported("still here");
    let status = rpc(&rig.d, "/ybgbg/rpc", &["status"]);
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
    let settings =
        std::fs::read_to_string(repo.join("scripts/settings/yarp-bridge-icub.ron")).unwrap();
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
        app.contains("scripts/settings/yarp-bridge-icub.ron"),
        "the application names the bridge's settings"
    );
    // The fake cameras are not synchronised (a real iCub's are): pairs up to 50 ms apart.
    let app = app
        .replace(
            "scripts/settings/yarp-bridge-icub.ron",
            "yarp-bridge-fake-icub.ron",
        )
        .replace(
            r#"args: ["--stereo", "/yarpdataplayer/stereo:o"]"#,
            r#"args: ["--stereo", "/yarpdataplayer/stereo:o", "--max_pair_dt", "0.05"]"#,
        );
    std::fs::write(run.join("app.ron"), app).unwrap();
    let mut command = std::process::Command::new(bin("iolite"));
    command
        .current_dir(&run)
        .args([
            "run",
            "app.ron",
            "--duration",
            "150",
            "--startup-timeout",
            "60",
        ])
        .env("IOLITE_DOMAIN", &*d)
        .stderr(std::process::Stdio::null());
    let _app = Proc::spawn(command);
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
    let reader = net.yarp(&["read", "/r", "/SFM/disp:o"]);
    let line = next_data_line(&reader, Duration::from_secs(80))
        .expect("sfm's disparity reaches yarp read");
    assert!(
        line.starts_with("[mat] [dec]"),
        "a float image: {}",
        &line[..line.len().min(80)]
    );
}
