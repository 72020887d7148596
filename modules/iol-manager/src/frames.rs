//! The recent inputs, paired into frames by their envelopes: the left image, the
//! segmentation's label image and `sfm`'s cloud of one capture.

use std::collections::VecDeque;

use iolite_ports::{CameraView, Envelope, PointXyzRgb};

/// One left image (RGB8, tightly packed).
#[derive(Debug, Clone)]
pub struct ImageIn {
    /// Its envelope.
    pub envelope: Envelope,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

/// One label image (one blob id a pixel, 0 background).
#[derive(Debug, Clone)]
pub struct LabelsIn {
    /// The envelope of the image it labels.
    pub envelope: Envelope,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height` ids.
    pub ids: Vec<u8>,
}

/// One root-frame cloud and the camera it was seen from.
#[derive(Debug, Clone)]
pub struct CloudIn {
    /// The envelope of the stereo frame it was computed from.
    pub envelope: Envelope,
    /// The left camera.
    pub view: CameraView,
    /// The points.
    pub points: Vec<PointXyzRgb>,
}

/// A frame whose three parts all arrived.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// The left image.
    pub image: &'a ImageIn,
    /// Its labels.
    pub labels: &'a LabelsIn,
    /// Its cloud.
    pub cloud: &'a CloudIn,
}

impl Frame<'_> {
    /// The capture's envelope.
    pub fn envelope(&self) -> Envelope {
        self.image.envelope
    }

    /// The blob id at pixel (u, v), 0 for the background, `None` outside the image.
    pub fn id_at(&self, u: u32, v: u32) -> Option<u8> {
        (u < self.labels.width && v < self.labels.height)
            .then(|| self.labels.ids[(v * self.labels.width + u) as usize])
    }

    /// The ids of the blobs in the label image, ascending.
    pub fn blob_ids(&self) -> Vec<u8> {
        let mut seen = [false; 256];
        for &l in &self.labels.ids {
            seen[usize::from(l)] = true;
        }
        (1..=255u8).filter(|&i| seen[usize::from(i)]).collect()
    }

    /// The cloud points that project into blob `id`.
    pub fn points_of(&self, id: u8) -> Vec<PointXyzRgb> {
        self.cloud
            .points
            .iter()
            .filter(|p| {
                self.cloud
                    .view
                    .pixel([p.x, p.y, p.z])
                    .and_then(|(u, v)| self.id_at(u, v))
                    == Some(id)
            })
            .copied()
            .collect()
    }
}

/// The newest inputs of each kind, at most `keep` each.
#[derive(Debug)]
pub struct Frames {
    keep: usize,
    images: VecDeque<ImageIn>,
    labels: VecDeque<LabelsIn>,
    clouds: VecDeque<CloudIn>,
}

fn push<T>(queue: &mut VecDeque<T>, keep: usize, item: T) {
    queue.push_back(item);
    while queue.len() > keep {
        queue.pop_front();
    }
}

fn same(a: Envelope, b: Envelope) -> bool {
    a.seq == b.seq && (a.stamp - b.stamp).abs() < 1e-6
}

impl Frames {
    /// Room for `keep` of each kind (at least 1).
    pub fn new(keep: usize) -> Self {
        Self {
            keep: keep.max(1),
            images: VecDeque::new(),
            labels: VecDeque::new(),
            clouds: VecDeque::new(),
        }
    }

    /// Adds a left image.
    pub fn add_image(&mut self, image: ImageIn) {
        push(&mut self.images, self.keep, image);
    }

    /// Adds a label image.
    pub fn add_labels(&mut self, labels: LabelsIn) {
        push(&mut self.labels, self.keep, labels);
    }

    /// Adds a cloud.
    pub fn add_cloud(&mut self, cloud: CloudIn) {
        push(&mut self.clouds, self.keep, cloud);
    }

    /// The newest frame whose image, labels and cloud all arrived, the sizes agreeing.
    pub fn newest(&self) -> Option<Frame<'_>> {
        self.labels.iter().rev().find_map(|labels| {
            let image = self
                .images
                .iter()
                .rev()
                .find(|i| same(i.envelope, labels.envelope))?;
            let cloud = self
                .clouds
                .iter()
                .rev()
                .find(|c| same(c.envelope, labels.envelope))?;
            ((image.width, image.height) == (labels.width, labels.height)).then_some(Frame {
                image,
                labels,
                cloud,
            })
        })
    }

    /// What has arrived, for error messages: (images, labels, clouds).
    pub fn counts(&self) -> (usize, usize, usize) {
        (self.images.len(), self.labels.len(), self.clouds.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(seq: u64) -> Envelope {
        Envelope {
            seq,
            stamp: 100.0 + seq as f64 / 30.0,
        }
    }

    #[test]
    fn the_newest_complete_frame_pairs_by_envelope() {
        let mut f = Frames::new(4);
        for seq in 0..6 {
            f.add_image(ImageIn {
                envelope: env(seq),
                width: 2,
                height: 1,
                rgb: vec![0; 6],
            });
        }
        for seq in [2, 3] {
            f.add_cloud(CloudIn {
                envelope: env(seq),
                view: CameraView::default(),
                points: Vec::new(),
            });
        }
        assert!(f.newest().is_none(), "no labels yet");
        for seq in [2, 3, 5] {
            f.add_labels(LabelsIn {
                envelope: env(seq),
                width: 2,
                height: 1,
                ids: vec![0, 1],
            });
        }
        let frame = f.newest().unwrap();
        assert_eq!(frame.envelope().seq, 3, "5 has no cloud");
        assert_eq!(frame.blob_ids(), [1]);
        assert_eq!(frame.id_at(1, 0), Some(1));
        assert_eq!(frame.id_at(2, 0), None);
        assert_eq!(f.counts(), (4, 3, 2));
    }
}
