//! What a segmenter takes and gives: the left camera image (and, for the geometric method,
//! the `sfm` cloud seen from it) in, a [`LabelImage`] of that image out.

use iolite_ports::{CameraView, ImageInfo, PixelFormat, PointXyzRgb};

use crate::labels::{LabelImage, SegmentationError};

/// A packed RGB8 image (3 bytes a pixel, rows without padding), borrowed.
#[derive(Debug, Clone, Copy)]
pub struct RgbImage<'a> {
    width: u32,
    height: u32,
    data: &'a [u8],
}

impl<'a> RgbImage<'a> {
    /// Wraps `data`.
    ///
    /// # Errors
    /// [`SegmentationError::Size`] unless `data` holds exactly `3 * width * height` bytes.
    pub fn new(width: u32, height: u32, data: &'a [u8]) -> Result<Self, SegmentationError> {
        crate::labels::check_size(width, height, 3, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The bytes, row-major, red first.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// The colour at pixel (u, v); `u < width`, `v < height`.
    pub fn rgb(&self, u: u32, v: u32) -> [u8; 3] {
        let i = 3 * (v as usize * self.width as usize + u as usize);
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
}

/// A point cloud and the camera it was seen from (`sfm`'s cloud: root frame, left camera).
#[derive(Debug, Clone, Copy)]
pub struct CloudInput<'a> {
    /// The points.
    pub points: &'a [PointXyzRgb],
    /// The camera whose image the labels are drawn in.
    pub view: CameraView,
}

/// One frame to segment.
#[derive(Debug, Clone, Copy)]
pub struct SegmentationInput<'a> {
    /// The left camera image; the label image has its size.
    pub image: RgbImage<'a>,
    /// The 3D points of the frame, for segmenters that use them.
    pub cloud: Option<CloudInput<'a>>,
}

/// A segmentation method: one frame in, its label image out.
pub trait Segmenter {
    /// Segments one frame.
    ///
    /// # Errors
    /// [`SegmentationError::Input`] for input the method cannot use (e.g. no cloud for the
    /// geometric method, or a cloud seen by another camera than the image's).
    fn segment(&mut self, input: &SegmentationInput<'_>) -> Result<LabelImage, SegmentationError>;
}

/// Copies the image of a message (`info` and its `payload`) into `out` as packed RGB, as
/// [`RgbImage`] wants it: padded rows are packed, mono is expanded.
///
/// # Errors
/// The reason, for a header that does not match the payload or a float image.
pub fn packed_rgb(info: &ImageInfo, payload: &[u8], out: &mut Vec<u8>) -> Result<(), String> {
    if !info.is_consistent(payload.len()) {
        return Err("image layout does not match the payload".into());
    }
    let (w, h, row) = (
        info.width as usize,
        info.height as usize,
        (info.row_bytes as usize).max(1),
    );
    out.clear();
    match info.pixel_format() {
        Some(PixelFormat::Rgb8) => {
            for r in payload.chunks(row).take(h) {
                out.extend_from_slice(&r[..3 * w]);
            }
        }
        Some(PixelFormat::Mono8) => {
            for r in payload.chunks(row).take(h) {
                out.extend(r[..w].iter().flat_map(|&g| [g, g, g]));
            }
        }
        _ => return Err("images must be rgb or mono".into()),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padded_and_mono_rows_are_packed() {
        let info = ImageInfo {
            stamp: 0.0,
            width: 2,
            height: 2,
            format: PixelFormat::Mono8 as u32,
            row_bytes: 4,
        };
        let mut out = Vec::new();
        packed_rgb(&info, &[1, 2, 0, 0, 3, 4, 0, 0], &mut out).unwrap();
        assert_eq!(out, [1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4]);
        assert!(packed_rgb(&info, &[1, 2, 3], &mut out).is_err());
        let float = ImageInfo {
            format: PixelFormat::Float32 as u32,
            row_bytes: 8,
            ..info
        };
        assert!(packed_rgb(&float, &[0; 16], &mut out).is_err());
    }
}
