//! The Python example `scripts/python/publish_mask.py` writes iolite `Image` messages with
//! the iceoryx2 Python bindings, and a Rust reader takes them: same service name, type names,
//! layouts, QoS and domain prefix on both sides. Also its toy detector (`--input`), which
//! answers each rgb8 image of a Rust writer with a label image carrying that image's envelope.
//!
//! The interpreter is `$IOLITE_PYTHON`, else `<repo>/.venv/bin/python`, which the first test
//! to need it makes with `scripts/python/setup-venv.sh` (python3 and PyPI); if that fails the
//! tests fail (they do not skip).

use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use iolite_ports::{
    Domain, Envelope, Image, ImageHeader, ImageInfo, PixelFormat, PortName, PublisherBuilder,
    SubscriberBuilder, now_stamp,
};

use crate::util::{domain, python, repo};

/// A watchdog, not a timing requirement.
const WATCHDOG: Duration = Duration::from_secs(30);

/// `publish_mask.py` running as a child; stopped (SIGTERM, then SIGKILL) when dropped, so its
/// node is gone before the test's domain is released.
struct PyScript {
    child: Option<Child>,
}

impl PyScript {
    /// Starts `publish_mask.py ARGS`, its output captured for [`PyScript::finish`].
    fn start(args: &[&str]) -> Self {
        let child = Command::new(python())
            .arg(repo().join("scripts/python/publish_mask.py"))
            .args(args)
            .env_remove("IOLITE_DOMAIN")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", python().display()));
        Self { child: Some(child) }
    }

    /// Whether the script is still running; panics with its output if it already ended in
    /// failure (so a Python error is shown instead of a reader timing out).
    fn check_alive(&mut self) {
        let child = self.child.as_mut().expect("not finished");
        if let Ok(Some(status)) = child.try_wait()
            && !status.success()
        {
            let (status, out) = self.finish();
            panic!("publish_mask.py failed early ({status}):\n{out}");
        }
    }

    /// Waits for the script to exit by itself (killing it after the watchdog) and returns its
    /// status and output.
    fn finish(&mut self) -> (ExitStatus, String) {
        let mut child = self.child.take().expect("finished once");
        let start = Instant::now();
        while child.try_wait().ok().flatten().is_none() && start.elapsed() < WATCHDOG {
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = child.kill(); // a no-op when it exited
        let out = child
            .wait_with_output()
            .expect("collect the script's output");
        let text = format!(
            "stdout:\n{}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status, text)
    }
}

impl Drop for PyScript {
    fn drop(&mut self) {
        let Some(mut child) = self.child.take() else {
            return;
        };
        // SAFETY: kill(2) on the pid of our own child, which has not been waited for yet.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let start = Instant::now();
        while child.try_wait().ok().flatten().is_none() {
            if start.elapsed() > Duration::from_secs(3) {
                let _ = child.kill();
                let _ = child.wait();
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// The label the script's synthetic mode draws at pixel (x, y) of frame `seq` (the rule in
/// `draw_shapes`): `objects` strips, odd ids filled squares, even ids discs, bobbing with seq.
fn synthetic_label(width: i64, height: i64, objects: i64, seq: u64, x: i64, y: i64) -> u8 {
    let sw = width / objects;
    let r = sw.min(height) * 3 / 8;
    let cy = height / 2 + (seq % 8) as i64 - 4;
    let k = x / sw + 1;
    if k > objects {
        return 0;
    }
    let (dx, dy) = (x - ((k - 1) * sw + sw / 2), y - cy);
    let inside = if k % 2 == 1 {
        dx.abs() <= r && dy.abs() <= r
    } else {
        dx * dx + dy * dy <= r * r
    };
    if inside { k as u8 } else { 0 }
}

#[test]
fn python_mask_frames_reach_a_rust_reader_with_their_envelopes_and_ids() {
    let (width, height, objects, count) = (320u32, 240u32, 4u32, 6u64);
    let d = domain("pymask");
    let dom = Domain::named(&d).expect("a valid test domain");
    let node = dom.node("pymask-test").expect("a node");
    // The reader exists first, so the script's `--wait-readers 1` lets it send frame 0 only
    // once someone listens; depth 4 (the image ports' maximum) keeps every frame.
    let port = PortName::new("/detector/masks:o").unwrap();
    let reader = SubscriberBuilder::<Image>::new(&node, port)
        .depth(4)
        .create()
        .expect("a reader of the mask port");
    let started = now_stamp();
    let mut script = PyScript::start(&[
        "--domain",
        &d,
        "--width",
        &width.to_string(),
        "--height",
        &height.to_string(),
        "--objects",
        &objects.to_string(),
        "--count",
        &count.to_string(),
        "--period",
        "0.05",
        "--wait-readers",
        "1",
    ]);

    let mut last_stamp = started - 1.0;
    for seq in 0..count {
        let deadline = Instant::now() + WATCHDOG;
        let frame = loop {
            script.check_alive();
            if let Some(f) = reader.receive(Some(Duration::from_millis(200))).unwrap() {
                break f;
            }
            assert!(Instant::now() < deadline, "mask {seq} never arrived");
        };
        let h: &ImageHeader = frame.header();
        assert_eq!(
            (h.width, h.height, h.format, h.row_bytes),
            (width, height, PixelFormat::Mono8 as u32, width),
            "frame {seq}: geometry"
        );
        assert_eq!(frame.envelope().seq, seq, "every frame, in order");
        let stamp = frame.envelope().stamp;
        assert!(
            stamp > last_stamp && stamp >= started - 1.0 && stamp <= now_stamp() + 1.0,
            "frame {seq}: stamp {stamp} is the time of sending (test began at {started})"
        );
        last_stamp = stamp;
        let pixels = frame.payload();
        assert_eq!(pixels.len(), (width * height) as usize);
        let mut areas = vec![0usize; objects as usize + 1];
        for y in 0..height as i64 {
            for x in 0..width as i64 {
                let got = pixels[(y * width as i64 + x) as usize];
                let want = synthetic_label(width.into(), height.into(), objects.into(), seq, x, y);
                assert_eq!(got, want, "frame {seq}, pixel ({x}, {y})");
                areas[got as usize] += 1;
            }
        }
        assert!(
            areas[1..].iter().all(|&a| a > 100),
            "every object is drawn: {areas:?}"
        );
    }
    let (status, out) = script.finish();
    assert!(status.success(), "publish_mask.py exits cleanly:\n{out}");
    assert_eq!(
        out.matches("sent seq").count(),
        count as usize,
        "exactly --count frames:\n{out}"
    );
}

#[test]
fn python_toy_detector_answers_each_rust_image_with_a_mask_of_its_envelope() {
    // A 64x48 rgb8 image, rows padded to 200 bytes, on a dull grey-blue background (the
    // dominant colour): a red box (id 1, first in row order), a green box below-right of it
    // (id 2), a grey box (the background's chromaticity within --min-contrast: background)
    // and a red 2x2 speck (smaller than --min-area: background).
    let (w, h, row_bytes) = (64u32, 48u32, 200u32);
    // (x0, y0, x1, y1), ends exclusive; colour; the id the detector must give it.
    type Rect = (u32, u32, u32, u32);
    let boxes: [(Rect, [u8; 3], u8); 4] = [
        ((5, 4, 20, 15), [220, 30, 30], 1),
        ((30, 10, 50, 30), [20, 200, 40], 2), // starts on a later row than the red one
        ((5, 30, 20, 44), [128, 128, 128], 0),
        ((58, 40, 60, 42), [250, 0, 0], 0),
    ];
    let inside = |(x0, y0, x1, y1): Rect, x: u32, y: u32| x >= x0 && x < x1 && y >= y0 && y < y1;
    let mut rgb = vec![0u8; (row_bytes * h) as usize];
    let mut want = vec![0u8; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let mut px = [40u8, 45, 50]; // dull background
            for &(b, colour, id) in &boxes {
                if inside(b, x, y) {
                    px = colour;
                    want[(y * w + x) as usize] = id;
                }
            }
            let at = (y * row_bytes + 3 * x) as usize;
            rgb[at..at + 3].copy_from_slice(&px);
        }
    }

    let d = domain("pydetect");
    let dom = Domain::named(&d).expect("a valid test domain");
    let node = dom.node("pydetect-test").expect("a node");
    let camera = PublisherBuilder::<Image>::new(&node, PortName::new("/t/cam/left:o").unwrap())
        .initial_len(rgb.len())
        .create()
        .expect("a camera writer");
    let masks = SubscriberBuilder::<Image>::new(&node, PortName::new("/t/masks:o").unwrap())
        .depth(4)
        .create()
        .expect("a mask reader");
    let mut script = PyScript::start(&[
        "--domain",
        &d,
        "--input",
        "/t/cam/left:o",
        "--port",
        "/t/masks:o",
        "--count",
        "2",
        "--min-area",
        "20",
    ]);

    // The script connects lazily: keep sending frames (seq 100, 101, ...) until two masks
    // came back, and check each against the envelope of the frame it answers.
    let stamp_of = |seq: u64| 5000.25 + seq as f64 * 0.5;
    let deadline = Instant::now() + WATCHDOG;
    let mut answered = Vec::new();
    let mut seq = 100u64;
    while answered.len() < 2 {
        assert!(
            Instant::now() < deadline,
            "the detector sent {answered:?} only"
        );
        script.check_alive();
        let info = ImageInfo {
            row_bytes,
            ..ImageInfo::packed(w, h, PixelFormat::Rgb8, stamp_of(seq))
        };
        let envelope = Envelope {
            seq,
            stamp: stamp_of(seq),
        };
        camera
            .publish(ImageHeader::new(envelope, info), &rgb)
            .expect("send a camera frame");
        seq += 1;
        while let Some(mask) = masks.receive(Some(Duration::from_millis(50))).unwrap() {
            let e = mask.envelope();
            assert!(e.seq >= 100 && e.seq < seq, "a seq that was sent: {e:?}");
            assert_eq!(e.stamp, stamp_of(e.seq), "the image's own stamp");
            let mh = mask.header();
            assert_eq!(
                (mh.width, mh.height, mh.format, mh.row_bytes),
                (w, h, PixelFormat::Mono8 as u32, w)
            );
            assert!(
                mask.payload() == want.as_slice(),
                "seq {}: label image differs from the boxes drawn",
                e.seq
            );
            answered.push(e.seq);
        }
    }
    assert!(
        answered[0] < answered[1],
        "masks in frame order: {answered:?}"
    );
    let (status, out) = script.finish();
    assert!(
        status.success(),
        "the detector exits after --count masks:\n{out}"
    );
}

#[test]
fn mask_segmentation_republishes_python_masks_under_the_segmentation_contract() {
    let d = crate::util::domain("pyseg");
    let _module = crate::util::Proc::start(
        "mask-segmentation",
        &d,
        &[
            "--name",
            "/segx",
            "--source",
            "external",
            "--external_port",
            "/pyx/masks:o",
        ],
    );
    crate::util::wait_for_port(&d, "/segx/blobs:o", WATCHDOG);
    let domain = iolite_ports::Domain::named(&d).unwrap();
    let node = domain.node("pysegtest").unwrap();
    let blobs = iolite_ports::SubscriberBuilder::<iolite_ports::Blobs>::new(
        &node,
        iolite_ports::PortName::new("/segx/blobs:o").unwrap(),
    )
    .depth(8)
    .create()
    .unwrap();
    let mut script = PyScript::start(&[
        "--domain",
        &d,
        "--port",
        "/pyx/masks:o",
        "--objects",
        "3",
        "--count",
        "4",
        "--period",
        "0.1",
        "--wait-readers",
        "1",
    ]);
    let start = Instant::now();
    let mut seen = 0;
    while seen < 2 {
        assert!(
            start.elapsed() < WATCHDOG,
            "no blobs from mask-segmentation"
        );
        script.check_alive();
        let Some(m) = blobs.receive(Some(Duration::from_millis(200))).unwrap() else {
            continue;
        };
        let seq = m.envelope().seq;
        let list = m.payload();
        assert_eq!(list.len(), 3, "frame {seq}: {list:?}");
        for (k, b) in list.iter().enumerate() {
            assert_eq!(
                b.id as usize,
                k + 1,
                "ids left to right, as the script draws them"
            );
            let expected = (0..240i64)
                .flat_map(|y| (0..320i64).map(move |x| (x, y)))
                .filter(|&(x, y)| synthetic_label(320, 240, 3, seq, x, y) as u32 == b.id)
                .count();
            assert_eq!(b.area as usize, expected, "blob {} of frame {seq}", b.id);
        }
        seen += 1;
    }
    drop((blobs, node));
}
