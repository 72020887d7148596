//! PLY point clouds (binary little-endian, `x y z` float and `red green blue` uchar per
//! vertex), readable by MeshLab, CloudCompare, Open3D and PCL.

use std::io::Write;

/// Writes `points` (position in metres, colour) as a binary little-endian PLY.
///
/// # Errors
/// The writer's I/O error.
pub fn write_ply(
    out: impl Write,
    points: impl ExactSizeIterator<Item = ([f32; 3], [u8; 3])>,
) -> std::io::Result<()> {
    write_ply_with_comments(out, &[], points)
}

/// As [`write_ply`], with one `comment` header line per entry of `comments` (a line break
/// inside one is written as a space).
///
/// # Errors
/// The writer's I/O error.
pub fn write_ply_with_comments(
    mut out: impl Write,
    comments: &[String],
    points: impl ExactSizeIterator<Item = ([f32; 3], [u8; 3])>,
) -> std::io::Result<()> {
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment written by iolite\n"
    )?;
    for c in comments {
        writeln!(out, "comment {}", c.replace(['\n', '\r'], " "))?;
    }
    write!(
        out,
        "element vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
        points.len()
    )?;
    let mut bytes = Vec::with_capacity(points.len() * 15);
    for (p, c) in points {
        for v in p {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        bytes.extend_from_slice(&c);
    }
    out.write_all(&bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_vertices() {
        let mut out = Vec::new();
        let pts = vec![([1.0f32, -2.0, 0.5], [255u8, 0, 7]); 2];
        write_ply(&mut out, pts.into_iter()).unwrap();
        let text_end = out.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let header = std::str::from_utf8(&out[..text_end]).unwrap();
        assert!(header.contains("element vertex 2\n"));
        let body = &out[text_end..];
        assert_eq!(body.len(), 30);
        assert_eq!(f32::from_le_bytes(body[4..8].try_into().unwrap()), -2.0);
        assert_eq!(&body[12..15], &[255, 0, 7]);
    }
}
