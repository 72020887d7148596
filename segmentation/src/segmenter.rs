//! What a segmenter takes and gives: the left camera image (and, for the geometric method,
//! the `sfm` cloud seen from it) in, a [`LabelImage`] of that image out.

use iolite_ports::{CameraView, PointXyzRgb};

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
        if data.len() != 3 * width as usize * height as usize {
            return Err(SegmentationError::Size {
                width,
                height,
                len: data.len(),
            });
        }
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
