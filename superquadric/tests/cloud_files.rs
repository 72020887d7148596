//! Reading clouds back: the PLY that iolite-recording writes, and text files.

use iolite_recording::write_ply;
use iolite_superquadric::{read_cloud, read_ply};

#[test]
fn ply_written_by_recording_reads_back() {
    let points: Vec<([f32; 3], [u8; 3])> = (0..50)
        .map(|i| {
            (
                [-0.3 - 0.001 * i as f32, 0.02 * i as f32, -0.1],
                [i as u8, 255 - i as u8, 7],
            )
        })
        .collect();
    let mut bytes = Vec::new();
    write_ply(&mut bytes, points.clone().into_iter()).expect("write");
    let cloud = read_ply(bytes.as_slice()).expect("read");
    assert_eq!(cloud.points.len(), 50);
    for ((p, c), (q, d)) in points.iter().zip(
        cloud
            .points
            .iter()
            .zip(cloud.colours.as_ref().expect("colours")),
    ) {
        assert_eq!([q.x as f32, q.y as f32, q.z as f32], *p);
        assert_eq!(c, d);
    }
    assert_eq!(read_cloud(bytes.as_slice()).expect("sniffed"), cloud);
}
