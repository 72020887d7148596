//! Reading and writing recordings on disk.

use std::fs;
use std::path::Path;

use iolite_recording::{
    Frame, ImageFileFormat, LoadError, OpenError, PartKind, PartWriter, Payload, PixelFormat,
    Recording, RecordingWriter, StampKind, WriteError, create_root, discover_parts,
};

const PPM: PartKind = PartKind::Image {
    format: ImageFileFormat::Ppm,
};
const PNG: PartKind = PartKind::Image {
    format: ImageFileFormat::Png,
};

fn write(path: &Path, text: &str) {
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    fs::write(path, text).unwrap();
}

fn rgb(width: u32, height: u32, seed: u8) -> Frame {
    let data = (0..width * height * 3)
        .map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed))
        .collect();
    Frame::new(width, height, PixelFormat::Rgb8, data).unwrap()
}

fn mono(width: u32, height: u32, seed: u8) -> Frame {
    let data = (0..width * height)
        .map(|i| (i as u8).wrapping_mul(17).wrapping_add(seed))
        .collect();
    Frame::new(width, height, PixelFormat::Mono8, data).unwrap()
}

/// A recording laid out the way yarpdatadumper writes one on the robot.
fn dumper_recording(root: &Path) {
    write(
        &root.join("head/info.log"),
        "Type: Bottle;\nStamp: tx+rx;\n\
         [1700000000.100000] /icub/head/state:o [connected]\n\
         [1700000010.100000] /icub/head/state:o [disconnected]\n",
    );
    write(
        &root.join("head/data.log"),
        "0 1700000000.200000 1700000000.201234 0.0 1.0 2.0 3.0 4.0 5.0\n\
         1 1700000000.210000 1700000000.211234 0.1 1.0 2.0 3.0 4.0 5.0  \n\
         2 1700000000.220000 1700000000.221234 0.2 1.0 2.0 3.0 4.0 5.0\n\
         \n",
    );
    write(
        &root.join("cam/left/info.log"),
        "Type: Image; Video:mkv(huffyuv);\nStamp: tx;  \n\
         [1700000000.100000]   /icub/cam/left   [connected]  \n",
    );
    let mut data = String::new();
    for i in 0..3u8 {
        let frame = rgb(4, 3, i);
        let name = format!("{:08}.ppm", i);
        fs::write(root.join("cam/left").join(&name), frame.to_pnm().unwrap()).unwrap();
        data.push_str(&format!(
            "{i} {:.6} {name} [rgb]\n",
            1700000000.2 + f64::from(i) / 30.0
        ));
    }
    write(&root.join("cam/left/data.log"), &data);
}

#[test]
fn reads_a_dumper_recording() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("session");
    dumper_recording(&root);

    let recording = Recording::open(&root).unwrap();
    assert_eq!(recording.names().collect::<Vec<_>>(), ["cam_left", "head"]);

    let head = recording.part("head").unwrap();
    assert_eq!(head.kind(), PartKind::Bottle);
    assert_eq!(head.info.stamp, StampKind::TxRx);
    assert_eq!(head.port(), Some("/icub/head/state:o"));
    assert_eq!(head.len(), 3);
    assert_eq!(head.entries[1].seq, 1);
    assert_eq!(head.entries[1].stamp, 1700000000.21);
    assert_eq!(head.entries[1].extra_stamp, Some(1700000000.211234));
    assert_eq!(head.entries[1].bottle(), Some("0.1 1.0 2.0 3.0 4.0 5.0  "));
    assert_eq!(head.time_range(), Some((1700000000.2, 1700000000.22)));

    let left = recording.find_by_port("/icub/cam/left").unwrap();
    assert_eq!(left.name, "cam_left");
    assert_eq!(left.kind(), PPM);
    assert_eq!(left.dir, root.join("cam").join("left"));
    for i in 0..3u8 {
        assert_eq!(left.load_image(usize::from(i)).unwrap(), rgb(4, 3, i));
    }
    assert!(matches!(
        left.load_image(3),
        Err(LoadError::NoSuchEntry {
            index: 3,
            len: 3,
            ..
        })
    ));
    assert!(matches!(
        head.load_image(0),
        Err(LoadError::NotAnImage { .. })
    ));
    assert!(recording.find_by_port("/nobody").is_none());
    assert!(recording.part("nobody").is_none());
    assert_eq!(
        recording.time_range(),
        Some((1700000000.2, 1700000000.266667))
    );
}

#[test]
fn round_trip_bottles_and_images() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("out");
    let writer = create_root(&root).unwrap();
    assert_eq!(writer.root(), root);

    let stamps = [1700000000.123456, 1700000000.133457, 1700000000.999999];
    let mut head = writer
        .create_part("head", "/icub/head/state:o", PartKind::Bottle)
        .unwrap();
    let texts = ["1 2 3", "(a b) \"c d\" 4.5", ""];
    for (i, (stamp, text)) in stamps.iter().zip(texts).enumerate() {
        head.write_bottle(i as i64 + 10, *stamp, text).unwrap();
    }
    assert_eq!(head.messages_written(), 3);
    head.finish().unwrap();

    let mut left = writer
        .create_part("cam/left", "/icub/cam/left", PPM)
        .unwrap();
    let mut grey_part = writer
        .create_part("cam/mono", "/icub/cam/mono", PPM)
        .unwrap();
    let mut png = writer.create_part("png", "/icub/cam/png", PNG).unwrap();
    let colour = [rgb(5, 4, 0), rgb(5, 4, 99), rgb(640, 480, 7)];
    let grey = [mono(3, 7, 1), mono(320, 240, 2)];
    for (i, frame) in colour.iter().enumerate() {
        left.write_image(i as i64, stamps[i], frame).unwrap();
        png.write_image(i as i64, stamps[i], frame).unwrap();
    }
    for (i, frame) in grey.iter().enumerate() {
        grey_part.write_image(i as i64, stamps[i], frame).unwrap();
        png.write_image(i as i64 + 3, stamps[i], frame).unwrap();
    }
    assert_eq!(left.images_written(), 3);
    left.finish().unwrap();
    grey_part.finish().unwrap();
    png.finish().unwrap();

    let recording = Recording::open(&root).unwrap();
    assert_eq!(
        recording.names().collect::<Vec<_>>(),
        ["cam_left", "cam_mono", "head", "png"]
    );

    let head = recording.part("head").unwrap();
    assert_eq!(head.info.stamp, StampKind::Tx);
    assert_eq!(head.info.ports, ["/icub/head/state:o"]);
    for (i, entry) in head.entries.iter().enumerate() {
        assert_eq!(entry.seq, i as i64 + 10);
        assert_eq!(format!("{:.6}", entry.stamp), format!("{:.6}", stamps[i]));
        assert_eq!(entry.extra_stamp, None);
        assert_eq!(entry.bottle(), Some(texts[i]));
    }

    let left = recording.part("cam_left").unwrap();
    for (i, frame) in colour.iter().enumerate() {
        assert_eq!(
            left.entries[i].payload,
            Payload::Image {
                file: format!("{i:08}.ppm"),
                pixel_code: Some("rgb".into())
            }
        );
        assert_eq!(
            format!("{:.6}", left.entries[i].stamp),
            format!("{:.6}", stamps[i])
        );
        assert_eq!(&left.load_image(i).unwrap(), frame);
    }
    let mono_part = recording.part("cam_mono").unwrap();
    for (i, frame) in grey.iter().enumerate() {
        assert_eq!(
            mono_part.entries[i].payload,
            Payload::Image {
                file: format!("{i:08}.pgm"),
                pixel_code: Some("mono".into())
            }
        );
        assert_eq!(&mono_part.load_image(i).unwrap(), frame);
    }
    let png = recording.part("png").unwrap();
    assert_eq!(png.kind(), PNG);
    for (i, frame) in colour.iter().chain(&grey).enumerate() {
        assert_eq!(png.image_file_name(i), format!("{i:08}.png"));
        assert_eq!(&png.load_image(i).unwrap(), frame);
    }

    // The files themselves, as yarpdataplayer reads them.
    let info = fs::read_to_string(root.join("cam/left/info.log")).unwrap();
    let lines: Vec<&str> = info.lines().collect();
    assert_eq!(lines.len(), 4, "{info}");
    assert_eq!(lines[0], "Type: Image;");
    assert_eq!(lines[1], "Stamp: tx;");
    assert!(lines[2].starts_with('[') && lines[2].ends_with("] /icub/cam/left [connected]"));
    assert!(lines[3].ends_with("] /icub/cam/left [disconnected]"));
    let data = fs::read_to_string(root.join("head/data.log")).unwrap();
    assert_eq!(
        data,
        "10 1700000000.123456 1 2 3\n\
         11 1700000000.133457 (a b) \"c d\" 4.5\n\
         12 1700000000.999999 \n"
    );
    let ppm = fs::read(root.join("cam/left/00000000.ppm")).unwrap();
    assert!(ppm.starts_with(b"P6\n5 4\n255\n"));
    assert_eq!(&ppm[11..], &colour[0].data[..]);
}

trait FileName {
    fn image_file_name(&self, index: usize) -> String;
}

impl FileName for iolite_recording::Part {
    fn image_file_name(&self, index: usize) -> String {
        self.entries[index].image_file().unwrap().to_owned()
    }
}

#[test]
fn refuses_existing_folders() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("rec");
    fs::create_dir(&root).unwrap();
    fs::write(root.join("keep.txt"), "precious").unwrap();

    let err = RecordingWriter::create(&root).unwrap_err();
    assert!(matches!(&err, WriteError::AlreadyExists { path } if *path == root));
    assert_eq!(
        err.to_string(),
        format!("{} already exists", root.display())
    );

    let err = PartWriter::create(&root, "/p", PartKind::Bottle).unwrap_err();
    assert!(matches!(err, WriteError::AlreadyExists { .. }));
    assert_eq!(
        fs::read_to_string(root.join("keep.txt")).unwrap(),
        "precious"
    );
    assert!(!root.join("info.log").exists());

    let other = tmp.path().join("other");
    let writer = RecordingWriter::create(&other).unwrap();
    writer
        .create_part("a", "/a", PartKind::Bottle)
        .unwrap()
        .finish()
        .unwrap();
    let err = writer.create_part("a", "/a", PartKind::Bottle).unwrap_err();
    assert!(matches!(&err, WriteError::AlreadyExists { path } if *path == other.join("a")));
}

#[test]
fn writer_rejects_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let writer = RecordingWriter::create(tmp.path().join("rec")).unwrap();
    for name in ["", "../up", "/abs", "a/../b", "./a"] {
        assert!(
            matches!(
                writer.create_part(name, "/p", PartKind::Bottle),
                Err(WriteError::InvalidPartName { .. })
            ),
            "{name}"
        );
    }
    for port in ["", "/with space", "/new\nline"] {
        assert!(matches!(
            writer.create_part("x", port, PartKind::Bottle),
            Err(WriteError::InvalidPort { .. })
        ));
    }
    for kind in [PartKind::Depth, PartKind::DepthCompressed] {
        assert!(matches!(
            writer.create_part("x", "/p", kind),
            Err(WriteError::UnsupportedKind { .. })
        ));
    }
    // None of the refused parts left a folder behind.
    assert_eq!(fs::read_dir(writer.root()).unwrap().count(), 0);

    let mut bottles = writer.create_part("b", "/b", PartKind::Bottle).unwrap();
    assert!(matches!(
        bottles.write_image(0, 1.0, &rgb(1, 1, 0)),
        Err(WriteError::WrongKind { .. })
    ));
    assert!(matches!(
        bottles.write_bottle(0, 1.0, "a\nb"),
        Err(WriteError::LineBreak { seq: 0, .. })
    ));
    assert!(matches!(
        bottles.write_bottle(0, f64::NAN, "a"),
        Err(WriteError::InvalidStamp { .. })
    ));
    bottles.write_bottle(1, 2.0, "ok").unwrap();
    bottles.finish().unwrap();

    let mut images = writer.create_part("i", "/i", PPM).unwrap();
    assert!(matches!(
        images.write_bottle(0, 1.0, "a"),
        Err(WriteError::WrongKind { .. })
    ));
    let bad = Frame {
        width: 2,
        height: 2,
        format: PixelFormat::Rgb8,
        data: vec![0; 5],
    };
    assert!(matches!(
        images.write_image(0, 1.0, &bad),
        Err(WriteError::InvalidFrame { .. })
    ));
    assert_eq!(images.images_written(), 0);
    images.write_image(1, 2.0, &rgb(2, 2, 0)).unwrap();
    images.finish().unwrap();

    let recording = Recording::open(writer.root()).unwrap();
    assert_eq!(recording.part("b").unwrap().len(), 1);
    let images = recording.part("i").unwrap();
    assert_eq!(images.len(), 1);
    assert_eq!(images.entries[0].image_file(), Some("00000000.ppm"));
}

#[test]
fn every_message_is_on_disk_before_finish() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("part");
    let mut part = PartWriter::create(&dir, "/p", PPM).unwrap();
    part.write_image(0, 1.5, &mono(2, 2, 0)).unwrap();
    assert_eq!(
        fs::read_to_string(dir.join("data.log")).unwrap(),
        "0 1.500000 00000000.pgm [mono]\n"
    );
    assert!(dir.join("00000000.pgm").is_file());
    // A crashed recorder never calls finish: the part still reads.
    let recording = Recording::open(&dir).unwrap();
    assert_eq!(recording.parts[0].name, "part");
    assert_eq!(recording.parts[0].len(), 1);

    // Dropping appends the disconnected line.
    drop(part);
    let info = fs::read_to_string(dir.join("info.log")).unwrap();
    assert!(info.trim_end().ends_with("] /p [disconnected]"), "{info}");
    assert_eq!(info.matches("[disconnected]").count(), 1);
}

#[test]
fn missing_image_is_reported_by_path() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("session");
    dumper_recording(&root);
    let missing = root.join("cam/left/00000001.ppm");
    fs::remove_file(&missing).unwrap();
    let recording = Recording::open(&root).unwrap();
    let left = recording.part("cam_left").unwrap();
    assert!(left.load_image(0).is_ok());
    let err = left.load_image(1).unwrap_err();
    assert!(matches!(&err, LoadError::Missing { path } if *path == left.dir.join("00000001.ppm")));
    assert!(err.to_string().contains("00000001.ppm"), "{err}");
    assert!(
        err.to_string().contains(&left.dir.display().to_string()),
        "{err}"
    );
}

#[test]
fn corrupt_images_are_reported_by_path() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("session");
    dumper_recording(&root);
    let dir = root.join("cam/left");
    fs::write(dir.join("00000000.ppm"), b"P6\n4 3\n255\nshort").unwrap();
    fs::write(dir.join("00000001.ppm"), b"garbage").unwrap();
    fs::write(dir.join("00000002.ppm"), b"P6\n4 3\n65535\n").unwrap();
    let recording = Recording::open(&root).unwrap();
    let left = recording.part("cam_left").unwrap();
    for i in 0..2 {
        let err = left.load_image(i).unwrap_err();
        let path = dir.join(format!("{i:08}.ppm"));
        assert!(
            matches!(&err, LoadError::Corrupt { path: p, .. } if *p == path),
            "{err}"
        );
        assert!(
            err.to_string()
                .starts_with(&format!("corrupt image file {}", path.display()))
        );
    }
    let err = left.load_image(2).unwrap_err();
    assert!(matches!(err, LoadError::Unsupported { .. }), "{err}");
}

#[test]
fn parse_errors_name_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("session");
    dumper_recording(&root);
    let data = root.join("head/data.log");
    let mut text = fs::read_to_string(&data).unwrap();
    text.insert_str(0, "oops 1.0 2.0 x\n");
    fs::write(&data, text).unwrap();
    let err = Recording::open(&root).unwrap_err();
    assert!(matches!(err, OpenError::Parse(_)));
    assert_eq!(
        err.to_string(),
        format!(
            "{}:1: expected a sequence number, found `oops`",
            data.display()
        )
    );

    let info = root.join("cam/left/info.log");
    fs::write(&info, "Type: Sound;\n").unwrap();
    let err = Recording::open(root.join("cam")).unwrap_err();
    assert!(
        err.to_string()
            .starts_with(&format!("{}:1: unknown type `Sound`", info.display())),
        "{err}"
    );
}

#[test]
fn nested_and_root_part_naming() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("session");
    let part = |rel: &str| {
        write(
            &root.join(rel).join("info.log"),
            &format!("Type: Bottle;\nStamp: tx;\n[1.0] /{rel} [connected]\n"),
        );
        write(&root.join(rel).join("data.log"), "0 1.000000 1\n");
    };
    part("cam/left");
    part("cam/right");
    part("deep/er/still");
    part("head");
    // Folders with only one of the two files are not parts.
    write(&root.join("notes/info.log"), "Type: Bottle;\n");
    write(&root.join("empty/readme.txt"), "");

    let found = discover_parts(&root).unwrap();
    let names: Vec<&str> = found.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["cam_left", "cam_right", "deep_er_still", "head"]);
    assert_eq!(found[2].1, root.join("deep/er/still"));

    let recording = Recording::open(&root).unwrap();
    assert_eq!(recording.root, root);
    assert_eq!(
        recording.find_by_port("/deep/er/still").unwrap().name,
        "deep_er_still"
    );

    // A part folder opened as the root is a single part named after the folder.
    let single = Recording::open(root.join("cam/left")).unwrap();
    assert_eq!(single.names().collect::<Vec<_>>(), ["left"]);
    let single = Recording::open(root.join("cam/left/.")).unwrap();
    assert_eq!(single.names().collect::<Vec<_>>(), ["left"]);

    // `a_b` and `a/b` would share a name.
    part("cam_left");
    let err = Recording::open(&root).unwrap_err();
    assert!(matches!(err, OpenError::DuplicateName { ref name, .. } if name == "cam_left"));
}

#[test]
fn opening_nothing_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("empty");
    fs::create_dir_all(root.join("sub")).unwrap();
    let err = Recording::open(&root).unwrap_err();
    assert!(matches!(&err, OpenError::NoParts { root: r } if *r == root));
    assert!(err.to_string().contains(&root.display().to_string()));

    let err = Recording::open(tmp.path().join("absent")).unwrap_err();
    assert!(matches!(err, OpenError::Io { .. }));
    assert!(err.to_string().contains("absent"));

    let file = tmp.path().join("file");
    fs::write(&file, "").unwrap();
    assert!(matches!(
        Recording::open(&file),
        Err(OpenError::NotAFolder { .. })
    ));
}
