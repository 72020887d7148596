//! The segmentation contract, tested once for both modules (`lbp-extract` and
//! `mask-segmentation`): blobs and labels stamped with the left image's envelope, blob list
//! and label image agreeing with each other and with the renderer's ground truth, the RPC
//! words, an empty scene publishing an empty list; the application file swapping one module
//! for the other by one line; `iolite eval-seg` meeting its targets.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use iolite_ports::{Blobs, Domain, Image, PixelFormat, PortName, Subscriber, SubscriberBuilder};
use iolite_segmentation::{LabelImage, score_frame};

use crate::util::{Proc, bin, domain, output_within, rpc, simulate_scene, wait_for_port};

const WATCHDOG: Duration = Duration::from_secs(30);

/// A segmentation module under test: its binary and the arguments that wire it to the
/// test's ports.
struct Method {
    binary: &'static str,
    args: &'static [&'static str],
    needs_sfm: bool,
}

const LBP: Method = Method {
    binary: "lbp-extract",
    args: &[],
    needs_sfm: false,
};

const MASK: Method = Method {
    binary: "mask-segmentation",
    args: &["--cloud", "/segsfm/cloud:o"],
    needs_sfm: true,
};

/// One run: player (paused), sfm if needed, the module, and readers of the left image and
/// of the module's two outputs (declared before the node they belong to, so they go first).
struct Pipeline {
    left: Subscriber<Image>,
    blobs: Subscriber<Blobs>,
    labels: Subscriber<Image>,
    _node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    _procs: Vec<Proc>,
}

fn start(d: &str, method: &Method, recording: &Path) -> Pipeline {
    let mut procs = Vec::new();
    if method.needs_sfm {
        procs.push(Proc::start(
            "sfm",
            d,
            &["--name", "/segsfm", "--stereo", "/segp/stereo:o"],
        ));
        wait_for_port(d, "/segsfm/cloud:o", WATCHDOG);
    }
    let mut args = vec!["--name", "/segt"];
    args.extend_from_slice(method.args);
    procs.push(Proc::start(method.binary, d, &args));
    procs.push(Proc::start(
        "data-player",
        d,
        &[
            "--name",
            "/segp",
            "--dir",
            recording.to_str().unwrap(),
            "--autoplay",
            "false",
        ],
    ));
    wait_for_port(d, "/segt/rpc", WATCHDOG);
    wait_for_port(d, "/segt/blobs:o", WATCHDOG);
    wait_for_port(d, "/segp/rpc:i", WATCHDOG);
    let node = Domain::named(d).unwrap().node("segtest").unwrap();
    Pipeline {
        left: reader::<Image>(&node, "/icub/camcalib/left/out"),
        blobs: reader::<Blobs>(&node, "/segt/blobs:o"),
        labels: reader::<Image>(&node, "/segt/labels:o"),
        _node: node,
        _procs: procs,
    }
}

fn reader<M: iolite_ports::Message>(
    node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    port: &str,
) -> Subscriber<M> {
    SubscriberBuilder::<M>::new(node, PortName::new(port).unwrap())
        .depth(8)
        .create()
        .unwrap()
}

/// Waits for the next message of `sub`.
fn next<M: iolite_ports::Message>(sub: &Subscriber<M>, what: &str) -> iolite_ports::Received<M> {
    let start = Instant::now();
    loop {
        assert!(start.elapsed() < WATCHDOG, "no {what} within {WATCHDOG:?}");
        if let Some(m) = sub.receive(Some(Duration::from_millis(500))).unwrap() {
            return m;
        }
    }
}

/// One step of the player, and what the module published for it.
struct Frame {
    seq: u64,
    stamp: f64,
    blobs: Vec<iolite_ports::Blob>,
    labels: LabelImage,
}

fn step(d: &str, p: &Pipeline) -> Frame {
    let (left, blobs, labels) = (&p.left, &p.blobs, &p.labels);
    assert_eq!(rpc(d, "/segp/rpc:i", &["step"]), "[ok]");
    let image = next(left, "left image");
    let (seq, stamp) = (image.envelope().seq, image.envelope().stamp);
    drop(image);
    let b = next(blobs, "blob list");
    assert_eq!(
        (b.envelope().seq, b.envelope().stamp),
        (seq, stamp),
        "blobs carry the image's envelope"
    );
    assert_eq!((b.header().width, b.header().height), (320, 240));
    let list = b.payload().to_vec();
    drop(b);
    let l = next(labels, "label image");
    assert_eq!(
        (l.envelope().seq, l.envelope().stamp),
        (seq, stamp),
        "labels carry the image's envelope"
    );
    let info = l.header().info();
    assert_eq!(info.pixel_format(), Some(PixelFormat::Mono8));
    let labels = LabelImage::from_raw(
        info.width,
        info.height,
        l.payload()[..info.byte_len()].to_vec(),
    )
    .unwrap();
    Frame {
        seq,
        stamp,
        blobs: list,
        labels,
    }
}

/// The blob list describes the label image: one blob per id, in id order, its area the
/// id's pixel count, its box the id's (clamped to lbpExtract's 3-pixel border).
fn check_agreement(f: &Frame) {
    let from_labels = f.labels.blobs();
    assert_eq!(
        f.blobs.len(),
        from_labels.len(),
        "frame {}: {:?}",
        f.seq,
        f.blobs
    );
    for (b, l) in f.blobs.iter().zip(&from_labels) {
        assert_eq!((b.id, b.area), (l.id, l.area));
        let clamp = |x: f64, hi: f64| x.clamp(3.0, hi - 3.0);
        assert_eq!(b.tlx, clamp(l.tlx, 320.0));
        assert_eq!(b.bry, clamp(l.bry, 240.0));
    }
    assert!(f.blobs.windows(2).all(|w| w[0].id < w[1].id));
}

fn truth(recording: &Path, seq: u64) -> LabelImage {
    let img = image::open(recording.join(format!("ground_truth/{seq:05}_labels.png")))
        .unwrap()
        .into_luma8();
    LabelImage::from_raw(img.width(), img.height(), img.into_raw()).unwrap()
}

fn contract_holds(method: &Method, tag: &str) {
    let d = domain(tag);
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    simulate_scene(&rec, "isolated", 2);
    let pipeline = start(&d, method, &rec);
    for _ in 0..2 {
        let f = step(&d, &pipeline);
        check_agreement(&f);
        let score = score_frame(&f.labels, &truth(&rec, f.seq), 50).unwrap();
        let miou = score.objects.iter().map(|o| o.iou).sum::<f64>() / score.objects.len() as f64;
        assert!(
            miou >= 0.7 && score.merged == 0,
            "{}: frame {} at {}: {score:?}",
            method.binary,
            f.seq,
            f.stamp
        );
        // get_component_around gives the pixels of the blob under a pixel of it.
        let b = f.blobs[0];
        let (u, v) = f.labels.pixels_of(b.id as u8)[0];
        let reply = rpc(
            &d,
            "/segt/rpc",
            &["get_component_around", &u.to_string(), &v.to_string()],
        );
        assert_eq!(
            reply.matches('(').count() - 1,
            b.area as usize,
            "{}",
            &reply[..80.min(reply.len())]
        );
        let blob = rpc(
            &d,
            "/segt/rpc",
            &["get_blob", &u.to_string(), &v.to_string()],
        );
        assert!(blob.starts_with(&format!("{} ", b.id)), "{blob}");
    }
    assert_eq!(
        rpc(&d, "/segt/rpc", &["get_component_around", "0", "0"]),
        "()"
    );
    assert!(rpc(&d, "/segt/rpc", &["get_component_around", "x", "1"]).starts_with("[nack]"));
    assert!(rpc(&d, "/segt/rpc", &["get_mask", "999"]).starts_with("[nack]"));
    // lbpExtract's setting words, in both forms.
    assert_eq!(rpc(&d, "/segt/rpc", &["setMinArea", "250"]), "[ok]");
    assert_eq!(rpc(&d, "/segt/rpc", &["get", "MinArea"]), "250");
    assert!(rpc(&d, "/segt/rpc", &["set", "min_area", "-4"]).starts_with("[nack]"));
    assert!(rpc(&d, "/segt/rpc", &["set", "no_such_setting", "1"]).starts_with("[nack]"));
    assert_eq!(rpc(&d, "/segt/rpc", &["reset"]), "[ok]");
}

#[test]
fn lbp_extract_meets_the_segmentation_contract() {
    contract_holds(&LBP, "seglbp");
}

#[test]
fn mask_segmentation_meets_the_segmentation_contract() {
    contract_holds(&MASK, "segmask");
}

/// A scene with the shipped `isolated` table and robot but no object.
fn empty_scene(dir: &Path) -> std::path::PathBuf {
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/scenes/isolated.ron"),
    )
    .unwrap();
    let start = shipped.find("objects: [").unwrap();
    let end = start + shipped[start..].find("\n    ],").unwrap() + "\n    ],".len();
    let text = format!("{}objects: [],{}", &shipped[..start], &shipped[end..]);
    let path = dir.join("empty.ron");
    std::fs::write(&path, text).unwrap();
    path
}

fn empty_scene_gives_an_empty_list(method: &Method, tag: &str) {
    let d = domain(tag);
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    simulate_scene(&rec, empty_scene(tmp.path()).to_str().unwrap(), 1);
    let pipeline = start(&d, method, &rec);
    let f = step(&d, &pipeline);
    assert!(f.blobs.is_empty(), "{}: {:?}", method.binary, f.blobs);
    assert!(f.labels.data().iter().all(|&l| l == 0));
    assert_eq!(rpc(&d, "/segt/rpc", &["get_blobs"]), "empty");
}

#[test]
fn lbp_extract_publishes_an_empty_list_for_an_empty_table() {
    empty_scene_gives_an_empty_list(&LBP, "segelbp");
}

#[test]
fn mask_segmentation_publishes_an_empty_list_for_an_empty_table() {
    empty_scene_gives_an_empty_list(&MASK, "segemask");
}

#[test]
fn the_application_file_swaps_the_segmentation_by_one_line() {
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/apps/segmentation.ron"),
    )
    .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("session");
    simulate_scene(&rec, "clutter", 2);
    for binary in ["mask-segmentation", "lbp-extract"] {
        let d = domain(&format!("segapp{}", &binary[..3]));
        let swapped = shipped.replace(
            "binary: \"mask-segmentation\",",
            &format!("binary: \"{binary}\","),
        );
        let changed: Vec<(&str, &str)> = shipped
            .lines()
            .zip(swapped.lines())
            .filter(|(a, b)| a != b)
            .collect();
        assert_eq!(
            changed.len(),
            usize::from(binary != "mask-segmentation"),
            "{changed:?}"
        );
        let app = tmp.path().join(format!("{binary}.ron"));
        std::fs::write(
            &app,
            swapped.replace("\"session\"", &format!("{:?}", rec.display().to_string())),
        )
        .unwrap();
        let _run = Proc::start("iolite", &d, &["run", app.to_str().unwrap()]);
        wait_for_port(&d, "/segmentation/blobs:o", WATCHDOG);
        let domain = Domain::named(&d).unwrap();
        let node = domain.node("segapp").unwrap();
        let blobs = reader::<Blobs>(&node, "/segmentation/blobs:o");
        let start = Instant::now();
        loop {
            assert!(
                start.elapsed() < WATCHDOG,
                "{binary}: no blobs on /segmentation/blobs:o"
            );
            if let Some(m) = blobs.receive(Some(Duration::from_millis(500))).unwrap()
                && !m.payload().is_empty()
            {
                break;
            }
        }
        drop((blobs, node));
    }
}

/// Runs `iolite eval-seg` and returns its last line (JSON).
fn eval_seg(dataset: &Path, method: &str) -> serde_json::Value {
    let mut command = Command::new(bin("iolite"));
    command
        .args(["eval-seg", "--segmentation", method, "--dataset"])
        .arg(dataset);
    let out = output_within(command, b"", Duration::from_secs(300));
    assert!(
        out.status.success(),
        "eval-seg: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap()).unwrap()
}

#[test]
fn eval_seg_meets_its_targets_on_isolated_and_clutter_scenes() {
    let tmp = tempfile::tempdir().unwrap();
    let isolated = tmp.path().join("isolated");
    let clutter = tmp.path().join("clutter");
    std::fs::create_dir(&isolated).unwrap();
    std::fs::create_dir(&clutter).unwrap();
    simulate_scene(&isolated.join("isolated"), "isolated", 4);
    simulate_scene(&clutter.join("clutter"), "clutter", 4);
    for method in ["lbp", "mask"] {
        let r = eval_seg(&isolated, method);
        assert_eq!(r["frames"], 4, "{r}");
        assert!(
            r["miou"].as_f64().unwrap() >= 0.8,
            "{method} on isolated: {r}"
        );
        assert!(r["ms_per_frame"].as_f64().unwrap() > 0.0);
        for key in ["missed", "merged"] {
            assert!(r[key].is_u64(), "{r}");
        }
    }
    let r = eval_seg(&clutter, "mask");
    assert!(r["miou"].as_f64().unwrap() >= 0.8, "mask on clutter: {r}");
    assert_eq!(r["merged"], 0, "mask on clutter: {r}");
}

/// The scenes the segmentation was not tuned on: `tools` (a thin flat clamp stereo breaks into
/// fragments) and `fruit-clutter` (an orange whose fine weave stereo cannot match, beside
/// touching fruit) need the texture completion of the geometric source.
#[test]
fn mask_segmentation_meets_its_targets_on_held_out_scenes() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/scenes");
    for scene in ["tools", "fruit-clutter"] {
        let dataset = tmp.path().join(scene);
        std::fs::create_dir(&dataset).unwrap();
        let file = scenes.join(format!("{scene}.ron"));
        simulate_scene(&dataset.join(scene), file.to_str().unwrap(), 2);
        let r = eval_seg(&dataset, "mask");
        assert!(r["miou"].as_f64().unwrap() >= 0.8, "mask on {scene}: {r}");
        assert_eq!(r["merged"], 0, "mask on {scene}: {r}");
    }
}
