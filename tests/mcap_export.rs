//! `iolite export-mcap`: a demo's output folder as an MCAP file, read back with the mcap
//! crate and decoded with Foxglove's schemas.

use std::collections::BTreeMap;
use std::process::Command;
use std::time::Duration;

use foxglove::Decode;
use foxglove::messages::{FrameTransforms, JointStates, PointCloud, RawImage, SceneUpdate};

use crate::util::{bin, domain, last_json, output_within, text};

#[test]
fn export_mcap_writes_the_demo_images_clouds_superquadrics_and_grasp_frames() {
    let d = domain("mcapdemo");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let mut demo = Command::new(bin("iolite"));
    demo.args(["demo", "--json", "--out", out.to_str().unwrap()])
        .env("IOLITE_DOMAIN", &*d);
    let run = output_within(demo, b"", Duration::from_secs(240));
    let objects = last_json(&run)["objects"].as_array().unwrap().len();
    let grasped = last_json(&run)["objects"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|o| o["ok"] == true)
        .count();
    assert!(objects >= 3 && grasped >= 3, "{}", text(&run).0);

    let file = tmp.path().join("demo.mcap");
    let export = Command::new(bin("iolite"))
        .args(["export-mcap", out.to_str().unwrap(), "--out"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(export.status.success(), "{}", text(&export).1);

    let bytes = std::fs::read(&file).unwrap();
    let mut per_topic: BTreeMap<String, (String, String, usize)> = BTreeMap::new();
    let mut first_left = None;
    let mut first_cloud = None;
    let mut grasp_frames = Vec::new();
    let mut meshes = 0;
    let mut head_joints = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        let entry = per_topic.entry(m.channel.topic.clone()).or_insert((
            schema.name.clone(),
            schema.encoding.clone(),
            0,
        ));
        entry.2 += 1;
        match schema.name.as_str() {
            "foxglove.RawImage" if m.channel.topic == "/icub/camcalib/left/out" => {
                first_left.get_or_insert(RawImage::decode(&m.data[..]).unwrap());
            }
            "foxglove.PointCloud" => {
                first_cloud.get_or_insert(PointCloud::decode(&m.data[..]).unwrap());
            }
            "foxglove.FrameTransforms" => {
                grasp_frames.extend(FrameTransforms::decode(&m.data[..]).unwrap().transforms);
            }
            "foxglove.SceneUpdate" => {
                let u = SceneUpdate::decode(&m.data[..]).unwrap();
                meshes += u.entities.iter().map(|e| e.triangles.len()).sum::<usize>();
            }
            "foxglove.JointStates" if m.channel.topic == "/icub/head/state:o" => {
                head_joints = JointStates::decode(&m.data[..]).unwrap().joints.len();
            }
            _ => {}
        }
    }
    let (schema, encoding, left) = &per_topic["/icub/camcalib/left/out"];
    assert_eq!(
        (schema.as_str(), encoding.as_str()),
        ("foxglove.RawImage", "protobuf")
    );
    assert_eq!(*left, 10, "{per_topic:?}");
    assert_eq!(per_topic["/icub/camcalib/right/out"].2, 10);
    assert_eq!(per_topic["/icub/head/state:o"].0, "foxglove.JointStates");
    assert_eq!(head_joints, 6);
    let img = first_left.unwrap();
    assert_eq!(
        (img.width, img.height, img.encoding.as_str()),
        (320, 240, "rgb8")
    );
    assert_eq!(img.data.len(), 320 * 240 * 3);
    let cloud = first_cloud.unwrap();
    assert_eq!(cloud.point_stride, 15);
    assert!(cloud.data.len() >= 15 * 50, "{} bytes", cloud.data.len());
    let clouds = per_topic
        .iter()
        .filter(|(t, v)| t.starts_with("/iolite/objects/") && v.0 == "foxglove.PointCloud")
        .count();
    assert_eq!(clouds, objects, "{per_topic:?}");
    assert_eq!(meshes, grasped);
    assert_eq!(grasp_frames.len(), grasped);
    assert!(
        grasp_frames
            .iter()
            .all(|t| t.parent_frame_id == "root" && t.child_frame_id.starts_with("grasp/"))
    );

    // Never over an existing file.
    let again = Command::new(bin("iolite"))
        .args(["export-mcap", out.to_str().unwrap(), "--out"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(text(&again).1.contains("exists"), "{}", text(&again).1);
    assert_eq!(std::fs::read(&file).unwrap(), bytes);
}

#[test]
fn export_mcap_of_a_folder_that_is_not_a_recording_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let o = Command::new(bin("iolite"))
        .args(["export-mcap", tmp.path().to_str().unwrap(), "--out"])
        .arg(tmp.path().join("x.mcap"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let (_, err) = text(&o);
    assert!(err.contains("not a recording"), "{err}");
    assert!(!tmp.path().join("x.mcap").exists());
}
