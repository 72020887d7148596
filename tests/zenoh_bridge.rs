//! Two hosts on one machine: two iolite domains (separate iceoryx2 shared memory), each
//! with its own `zenoh-bridge`, joined by zenoh over loopback TCP with explicit endpoints
//! (no multicast). Streams cross with their envelope and bytes unchanged (PNG bit for bit,
//! JPEG close), RPC crosses as zenoh queries, and the bridges survive each other's death.

use std::net::TcpListener;
use std::path::Path;
use std::time::{Duration, Instant};

use iolite_ports::{
    Cloud, CloudHeader, Domain, Envelope, Image, ImageHeader, ImageInfo, Message, PixelFormat,
    PointXyzRgb, PortName, Publisher, PublisherBuilder, Stereo, StereoHeader, Subscriber,
    SubscriberBuilder,
};

use iceoryx2::prelude::{Node, ipc};

use crate::util::{Proc, domain, eventually, repo, rpc, simulate, wait_for_port};

const WATCHDOG: Duration = Duration::from_secs(60);

/// A loopback TCP port nobody listens on now.
fn free_port() -> u16 {
    let l = TcpListener::bind("127.0.0.1:0").expect("a free loopback port");
    l.local_addr().unwrap().port()
}

/// Starts `zenoh-bridge --name NAME` in `d` with the RON settings `settings`.
fn bridge(d: &str, dir: &Path, name: &str, settings: &str) -> Proc {
    let file = dir.join(format!("{}.ron", name.trim_start_matches('/')));
    std::fs::write(&file, settings).unwrap();
    let p = Proc::start(
        "zenoh-bridge",
        d,
        &["--name", name, "--from", file.to_str().unwrap()],
    );
    wait_for_port(d, &format!("{name}/rpc"), WATCHDOG);
    p
}

/// The memory module as `name` in `d` (host A's module with an RPC port), up and serving.
fn memory(d: &str, dir: &Path, name: &str) -> Proc {
    let db = dir.join(format!("{}.ron", name.trim_start_matches('/')));
    let p = Proc::start("memory", d, &["--name", name, "--db", db.to_str().unwrap()]);
    wait_for_port(d, &format!("{name}/rpc"), WATCHDOG);
    p
}

fn picture(w: u32, h: u32, seed: u32) -> Vec<u8> {
    (0..w * h * 3)
        .map(|i| {
            let (x, y) = ((i / 3) % w, (i / 3) / w);
            ((x * 3 + y * 2 + (i % 3) * 70 + seed * 11) % 256) as u8
        })
        .collect()
}

fn envelope(seq: u64) -> Envelope {
    Envelope {
        seq,
        stamp: 1000.0 + seq as f64 / 30.0,
    }
}

/// A message that crossed: its envelope, the payload sent, the payload received and the
/// header received.
type Crossed<M> = (
    Envelope,
    Vec<<M as Message>::Element>,
    Vec<<M as Message>::Element>,
    <M as Message>::Header,
);

/// Publishes `make(seq)` with growing `seq` every 20 ms until `sub` receives a message with
/// the envelope just sent; returns that envelope, the payload sent and the payload received.
fn send_until_received<M: Message>(
    publisher: &Publisher<M>,
    sub: &Subscriber<M>,
    first_seq: u64,
    make: impl Fn(u64) -> (M::Header, Vec<M::Element>),
) -> Crossed<M> {
    let start = Instant::now();
    let mut seq = first_seq;
    loop {
        assert!(
            start.elapsed() < WATCHDOG,
            "nothing crossed the bridge to {}",
            sub.name()
        );
        let (header, payload) = make(seq);
        publisher.publish(header, &payload).unwrap();
        let until = Instant::now() + Duration::from_millis(200);
        while Instant::now() < until {
            if let Some(m) = sub.receive(Some(Duration::from_millis(20))).unwrap()
                && m.envelope() == M::envelope(&header)
            {
                return (m.envelope(), payload, m.payload().to_vec(), *m.header());
            }
        }
        seq += 1;
    }
}

fn image_port(node: &Node<ipc::Service>, name: &str) -> Publisher<Image> {
    PublisherBuilder::<Image>::new(node, PortName::new(name).unwrap())
        .initial_len(64 * 48 * 3)
        .create()
        .unwrap()
}

fn image(seq: u64) -> (ImageHeader, Vec<u8>) {
    let env = envelope(seq);
    (
        ImageHeader::new(env, ImageInfo::packed(64, 48, PixelFormat::Rgb8, env.stamp)),
        picture(64, 48, seq as u32),
    )
}

#[test]
fn streams_and_rpc_cross_two_bridges_unchanged() {
    let (da, db) = (domain("zba"), domain("zbb"));
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let _memory = memory(&da, tmp.path(), "/ztmem");
    let _a = bridge(
        &da,
        tmp.path(),
        "/zta",
        &format!(
            r#"(listen: ["tcp/127.0.0.1:{port}"], key_prefix: "zt1",
                export: ["/zt/cam:o", (port: "/zt/stereo:o", compression: "png"),
                         (port: "/zt/jpeg:o", compression: "jpeg:95"), "/zt/cloud:o"],
                rpc_export: ["/ztmem/rpc"])"#
        ),
    );
    let _b = bridge(
        &db,
        tmp.path(),
        "/ztb",
        &format!(
            r#"(connect: ["tcp/127.0.0.1:{port}"], key_prefix: "zt1",
                import: ["/zt/cam:o", "/zt/stereo:o", (port: "/zt/jpeg:o", latest_only: true),
                         "/zt/cloud:o"],
                rpc_import: ["/ztmem/rpc"], rpc_timeout: 5)"#
        ),
    );
    let (dom_a, dom_b) = (Domain::named(&da).unwrap(), Domain::named(&db).unwrap());
    let (node_a, node_b) = (dom_a.node("zt-src").unwrap(), dom_b.node("zt-dst").unwrap());
    let sub = |name: &str| PortName::new(name).unwrap();

    // A raw image: the same bytes and envelope on the other host.
    let cam = image_port(&node_a, "/zt/cam:o");
    let cam_b = SubscriberBuilder::<Image>::new(&node_b, sub("/zt/cam:o"))
        .create()
        .unwrap();
    let (env, sent, got, header) = send_until_received(&cam, &cam_b, 1, image);
    assert_eq!(got, sent);
    assert_eq!(header, image(env.seq).0);
    // Once connected, every frame crosses in order.
    for seq in env.seq + 1..env.seq + 6 {
        let (h, p) = image(seq);
        cam.publish(h, &p).unwrap();
        let m = cam_b
            .receive(Some(Duration::from_secs(10)))
            .unwrap()
            .expect("the next frame");
        assert_eq!((m.envelope(), m.payload()), (envelope(seq), &p[..]));
    }

    // A stereo frame compressed with PNG: bit for bit, the encoders in its header too.
    let stereo = PublisherBuilder::<Stereo>::new(&node_a, sub("/zt/stereo:o"))
        .initial_len(2 * 64 * 48 * 3)
        .create()
        .unwrap();
    let stereo_b = SubscriberBuilder::<Stereo>::new(&node_b, sub("/zt/stereo:o"))
        .create()
        .unwrap();
    let make_stereo = |seq: u64| {
        let env = envelope(seq);
        let info = ImageInfo::packed(64, 48, PixelFormat::Rgb8, env.stamp);
        let header = StereoHeader {
            envelope: env,
            left: info,
            right: info,
            head: [-10.0, 0.0, 5.0, -20.0, 3.0, 7.5],
            torso: [1.0, 2.0, 3.0],
            head_stamp: env.stamp - 0.001,
            torso_stamp: env.stamp - 0.002,
        };
        let mut pixels = picture(64, 48, seq as u32);
        pixels.extend(picture(64, 48, seq as u32 + 1));
        (header, pixels)
    };
    let (env, sent, got, header) = send_until_received(&stereo, &stereo_b, 100, make_stereo);
    assert_eq!(got, sent, "PNG is lossless");
    assert_eq!(header, make_stereo(env.seq).0);

    // JPEG: the envelope exact, the pixels close.
    let jpeg = image_port(&node_a, "/zt/jpeg:o");
    let jpeg_b = SubscriberBuilder::<Image>::new(&node_b, sub("/zt/jpeg:o"))
        .create()
        .unwrap();
    let (_, sent, got, _) = send_until_received(&jpeg, &jpeg_b, 200, image);
    let error = sent
        .iter()
        .zip(&got)
        .map(|(a, b)| f64::from(a.abs_diff(*b)))
        .sum::<f64>()
        / sent.len() as f64;
    assert!(error < 6.0, "JPEG mean error {error}");

    // A cloud: elements of 16 bytes, the camera view of its header.
    let cloud = PublisherBuilder::<Cloud>::new(&node_a, sub("/zt/cloud:o"))
        .initial_len(100)
        .create()
        .unwrap();
    let cloud_b = SubscriberBuilder::<Cloud>::new(&node_b, sub("/zt/cloud:o"))
        .create()
        .unwrap();
    let make_cloud = |seq: u64| {
        let mut header = CloudHeader {
            envelope: envelope(seq),
            ..Default::default()
        };
        header.view.fx = 257.3;
        header.view.width = 320;
        let points = (0..100)
            .map(|i| PointXyzRgb {
                x: -0.3 + i as f32 * 1e-3,
                y: seq as f32 * 1e-3,
                z: 0.05,
                r: i as u8,
                g: 7,
                b: 200,
                pad: 0,
            })
            .collect();
        (header, points)
    };
    let (env, sent, got, header) = send_until_received(&cloud, &cloud_b, 300, make_cloud);
    assert_eq!(got, sent);
    assert_eq!(header, make_cloud(env.seq).0);

    // RPC: memory runs on host A, host B talks to it under its own name.
    assert_eq!(
        rpc(
            &db,
            "/ztmem/rpc",
            &["[add] ((entity object) (name octopus))"]
        ),
        "[ack] (id 0)"
    );
    assert_eq!(
        rpc(&da, "/ztmem/rpc", &["[get] ((id 0))"]),
        "[ack] ((id 0) (entity object) (name octopus))"
    );
    assert!(rpc(&db, "/ztmem/rpc", &["[get] ((id 5))"]).starts_with("[nack]"));
    let status = rpc(&db, "/ztb/rpc", &["status"]);
    assert!(
        status.contains("\"import /zt/cam:o\" connected"),
        "{status}"
    );
    assert!(
        status.contains("\"rpc_import /ztmem/rpc\" connected"),
        "{status}"
    );
    drop((cam, cam_b, stereo, stereo_b, jpeg, jpeg_b, cloud, cloud_b));
    drop((node_a, node_b));
}

#[test]
fn bridges_killed_and_restarted_reconnect_and_a_lost_peer_is_reported() {
    let (da, db) = (domain("zka"), domain("zkb"));
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let _memory = memory(&da, tmp.path(), "/zkmem");
    let settings_a = format!(
        r#"(listen: ["tcp/127.0.0.1:{port}"], key_prefix: "zt2", export: ["/zk/cam:o"],
            rpc_export: ["/zkmem/rpc"])"#
    );
    let settings_b = format!(
        r#"(connect: ["tcp/127.0.0.1:{port}"], key_prefix: "zt2", import: ["/zk/cam:o"],
            rpc_import: ["/zkmem/rpc"], rpc_timeout: 2)"#
    );
    let mut a = bridge(&da, tmp.path(), "/zka", &settings_a);
    let mut b = bridge(&db, tmp.path(), "/zkb", &settings_b);
    let (dom_a, dom_b) = (Domain::named(&da).unwrap(), Domain::named(&db).unwrap());
    let (node_a, node_b) = (dom_a.node("zk-src").unwrap(), dom_b.node("zk-dst").unwrap());
    let cam = image_port(&node_a, "/zk/cam:o");
    let cam_b = SubscriberBuilder::<Image>::new(&node_b, PortName::new("/zk/cam:o").unwrap())
        .create()
        .unwrap();
    let (env, ..) = send_until_received(&cam, &cam_b, 1, image);
    assert!(rpc(&db, "/zkmem/rpc", &["[ask] (all)"]).starts_with("[ack]"));

    // Host A's bridge dies: B says so, and an RPC through B fails fast with a reason.
    a.kill9();
    eventually("B reports the lost exporter", WATCHDOG, || {
        rpc(&db, "/zkb/rpc", &["status"]).contains("no bridge exports /zk/cam:o now")
    });
    let start = Instant::now();
    let reply = rpc(&db, "/zkmem/rpc", &["[ask] (all)"]);
    assert!(reply.starts_with("[nack]"), "{reply}");
    assert!(reply.contains("no host answered /zkmem/rpc"), "{reply}");
    assert!(
        start.elapsed() < Duration::from_secs(20),
        "{:?}",
        start.elapsed()
    );

    // It comes back: streaming and RPC resume, B was never restarted.
    a = bridge(&da, tmp.path(), "/zka", &settings_a);
    let (env, ..) = send_until_received(&cam, &cam_b, env.seq + 1000, image);
    eventually("RPC through the restarted bridge", WATCHDOG, || {
        rpc(&db, "/zkmem/rpc", &["[ask] (all)"]).starts_with("[ack]")
    });

    // Host B's bridge dies and comes back: it connects to A again by itself.
    b.kill9();
    b = bridge(&db, tmp.path(), "/zkb", &settings_b);
    send_until_received(&cam, &cam_b, env.seq + 1000, image);
    assert!(rpc(&db, "/zkmem/rpc", &["[ask] (all)"]).starts_with("[ack]"));
    drop((cam, cam_b, node_a, node_b, a, b));
}

/// A second host's network: a network namespace joined to this one by a veth pair, this
/// side `10.<a>.<b>.1`, the other `10.<a>.<b>.2`. Removed when dropped (deleting the
/// namespace deletes the pair).
struct OtherHost {
    ns: String,
    here: String,
}

impl OtherHost {
    /// Makes the namespace and the link, or says why it cannot (not root, no `ip`).
    fn create(tag: u8) -> Result<Self, String> {
        let pid = std::process::id();
        let ns = format!("iolz{pid}{tag}");
        let host_if = format!("vz{}{tag}", pid % 100_000);
        let (a, b) = ((pid % 250) as u8 + 1, tag);
        let here = format!("10.{a}.{b}.1");
        let there = format!("10.{a}.{b}.2");
        let ip = |args: &[&str]| -> Result<(), String> {
            let out = std::process::Command::new("ip")
                .args(args)
                .output()
                .map_err(|e| format!("cannot run ip: {e}"))?;
            out.status.success().then_some(()).ok_or_else(|| {
                format!(
                    "ip {}: {}",
                    args.join(" "),
                    String::from_utf8_lossy(&out.stderr)
                )
            })
        };
        ip(&["netns", "add", &ns])?;
        let host = Self {
            ns: ns.clone(),
            here: here.clone(),
        };
        let peer_if = format!("{host_if}p");
        ip(&[
            "link", "add", &host_if, "type", "veth", "peer", "name", &peer_if,
        ])?;
        ip(&["link", "set", &peer_if, "netns", &ns])?;
        ip(&["addr", "add", &format!("{here}/30"), "dev", &host_if])?;
        ip(&["link", "set", &host_if, "up"])?;
        let inside = |args: &[&str]| {
            let mut all = vec!["netns", "exec", &ns, "ip"];
            all.extend_from_slice(args);
            ip(&all)
        };
        inside(&["addr", "add", &format!("{there}/30"), "dev", &peer_if])?;
        inside(&["link", "set", &peer_if, "up"])?;
        inside(&["link", "set", "lo", "up"])?;
        Ok(host)
    }

    /// `zenoh-bridge` started inside the namespace, in iolite domain `d`.
    fn bridge(&self, d: &str, dir: &Path, name: &str, settings: &str) -> Proc {
        let file = dir.join(format!("{}.ron", name.trim_start_matches('/')));
        std::fs::write(&file, settings).unwrap();
        let mut command = std::process::Command::new("ip");
        command
            .args(["netns", "exec", &self.ns])
            .arg(crate::util::bin("zenoh-bridge"))
            .args(["--name", name, "--from", file.to_str().unwrap()])
            .env("IOLITE_DOMAIN", d)
            .env("RUST_LOG", "info");
        let p = Proc::spawn(command);
        wait_for_port(d, &format!("{name}/rpc"), WATCHDOG);
        p
    }
}

impl Drop for OtherHost {
    fn drop(&mut self) {
        // Deleting the namespace deletes its end of the veth pair, and with it this end.
        let _ = std::process::Command::new("ip")
            .args(["netns", "del", &self.ns])
            .status();
    }
}

#[test]
fn a_bridge_on_another_network_namespace_carries_streams_and_rpc_over_veth() {
    let host = match OtherHost::create(1) {
        Ok(h) => h,
        Err(why) => {
            eprintln!(
                "SKIPPED: cannot make a second network namespace here ({why}); the loopback \
                 tests above cover the bridge between two iolite domains"
            );
            return;
        }
    };
    let (da, db) = (domain("zna"), domain("znb"));
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let _memory = memory(&da, tmp.path(), "/znmem");
    // Host A listens on its veth address only: host B reaches it across the link.
    let _a = bridge(
        &da,
        tmp.path(),
        "/zna",
        &format!(
            r#"(listen: ["tcp/{}:{port}"], key_prefix: "zt3",
                export: [(port: "/zn/cam:o", compression: "png")], rpc_export: ["/znmem/rpc"])"#,
            host.here
        ),
    );
    let _b = host.bridge(
        &db,
        tmp.path(),
        "/znb",
        &format!(
            r#"(connect: ["tcp/{}:{port}"], key_prefix: "zt3", import: ["/zn/cam:o"],
                rpc_import: ["/znmem/rpc"], rpc_timeout: 5)"#,
            host.here
        ),
    );
    let (dom_a, dom_b) = (Domain::named(&da).unwrap(), Domain::named(&db).unwrap());
    let (node_a, node_b) = (dom_a.node("zn-src").unwrap(), dom_b.node("zn-dst").unwrap());
    let cam = image_port(&node_a, "/zn/cam:o");
    let cam_b = SubscriberBuilder::<Image>::new(&node_b, PortName::new("/zn/cam:o").unwrap())
        .create()
        .unwrap();
    let (env, sent, got, _) = send_until_received(&cam, &cam_b, 1, image);
    assert_eq!(got, sent);
    assert_eq!(env, envelope(env.seq));
    assert_eq!(
        rpc(&db, "/znmem/rpc", &["[add] ((name ball))"]),
        "[ack] (id 0)"
    );
    assert!(rpc(&da, "/znmem/rpc", &["[get] ((id 0))"]).contains("ball"));
    drop((cam, cam_b, node_a, node_b));
}

/// `text` with `from` replaced by `to`; panics when `from` is not there (the shipped file
/// changed under the test).
fn edited(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "{from:?} is not in the shipped file");
    text.replace(from, to)
}

#[test]
fn the_two_host_application_files_run_sfm_on_the_laptop_from_the_robot_pcs_frames() {
    let (da, db) = (domain("zapa"), domain("zapb"));
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    simulate(&dir.join("session"), 4);
    let repo = repo();
    let read = |p: &str| std::fs::read_to_string(repo.join(p)).unwrap();
    let port = free_port();
    // The shipped settings and applications, with loopback endpoints and a key prefix of
    // the test's own.
    let robot = edited(
        &read("scripts/settings/zenoh-bridge-robot.ron"),
        r#"listen: ["tcp/0.0.0.0:7447"],"#,
        &format!(r#"listen: ["tcp/127.0.0.1:{port}"], key_prefix: "zt4","#),
    );
    let laptop = edited(
        &read("scripts/settings/zenoh-bridge-laptop.ron"),
        r#"connect: ["tcp/10.0.0.1:7447"],"#,
        &format!(r#"connect: ["tcp/127.0.0.1:{port}"], key_prefix: "zt4","#),
    );
    std::fs::write(dir.join("robot.ron"), robot).unwrap();
    std::fs::write(dir.join("laptop.ron"), laptop).unwrap();
    let apps = [
        ("robot-pc", "zenoh-bridge-robot.ron", "robot.ron", &da),
        ("laptop", "zenoh-bridge-laptop.ron", "laptop.ron", &db),
    ];
    let mut running = Vec::new();
    for (side, shipped, ours, d) in apps {
        let app = edited(
            &read(&format!("scripts/apps/iol-grasping-{side}.ron")),
            &format!("scripts/settings/{shipped}"),
            ours,
        );
        let file = format!("{side}.app.ron");
        std::fs::write(dir.join(&file), app).unwrap();
        let mut command = std::process::Command::new(crate::util::bin("iolite"));
        command
            .current_dir(dir)
            .args(["run", &file, "--startup-timeout", "60"])
            .env("IOLITE_DOMAIN", &**d)
            .stderr(std::process::Stdio::null());
        running.push(Proc::spawn(command));
    }
    // The laptop's sfm turns the robot PC's replayed frames into clouds: the recorded
    // envelope of the left image, unchanged.
    let dom_b = Domain::named(&db).unwrap();
    let node = dom_b.node("two-host-test").unwrap();
    let clouds = SubscriberBuilder::<Cloud>::new(&node, PortName::new("/SFM/cloud:o").unwrap())
        .create()
        .unwrap();
    let cloud = clouds
        .receive(Some(Duration::from_secs(120)))
        .unwrap()
        .expect("a cloud from the laptop's sfm");
    let rec = iolite_recording::Recording::open(dir.join("session")).unwrap();
    let left = rec.part("left").expect("the recording's left part");
    let env = cloud.envelope();
    let entry = left
        .entries
        .iter()
        .find(|e| e.seq == env.seq as i64)
        .expect("the cloud's seq is a recorded frame's");
    assert!(
        (entry.stamp - env.stamp).abs() < 1e-6,
        "{env:?} vs {}",
        entry.stamp
    );
    assert!(
        cloud.payload().len() > 1000,
        "{} points",
        cloud.payload().len()
    );
    // The robot PC's gaze controller and arm solver answer on the laptop under their names.
    eventually(
        "the laptop reaches the robot PC's RPC ports",
        WATCHDOG,
        || {
            rpc(&db, "/iKinGazeCtrl/rpc", &["help"]).starts_with("[help]")
                && rpc(&db, "/cartesianSolver/right_arm/rpc", &["help"]).starts_with("[help]")
        },
    );
    assert!(rpc(&db, "/iolStateMachineHandler/human:rpc", &["help"]).starts_with("[help]"));
    drop((cloud, clouds, node));
    drop(running);
}
