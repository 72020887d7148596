//! Naming blobs: a colour and texture histogram per blob, nearest neighbour over the taught
//! examples (IOL's recogniser, without the network).
//!
//! The colour histogram bins chromaticity and brightness (4 x 4 x 4 bins of r/(r+g+b),
//! g/(r+g+b) and (r+g+b)/3), so a shadow moves a pixel one brightness bin, not across the
//! chromaticity ones; the texture histogram bins the gradient magnitude inside the blob
//! (8 bins). Both are normalised and compared with the Bhattacharyya distance,
//! `sqrt(1 - sum sqrt(p q))` (0 for equal histograms, 1 for disjoint), averaged with weights
//! 0.75 and 0.25.

use serde::{Deserialize, Serialize};

/// Colour bins per axis.
const COLOUR_BINS: usize = 4;
/// Texture (gradient-magnitude) bins.
const TEXTURE_BINS: usize = 8;
/// Gradient magnitude of the last texture bin (grey levels per pixel, central difference).
const TEXTURE_MAX: f64 = 64.0;
/// Weight of the colour distance (the texture's is the rest).
const COLOUR_WEIGHT: f64 = 0.75;

/// The histograms of one blob.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Features {
    colour: Vec<f64>,
    texture: Vec<f64>,
}

impl Features {
    /// The features of the pixels of `labels` equal to `id`, in the RGB image `rgb` of
    /// `width` x `height`; `None` when the blob has no pixel.
    pub fn of_blob(rgb: &[u8], labels: &[u8], width: usize, id: u8) -> Option<Self> {
        let mut colour = vec![0.0; COLOUR_BINS.pow(3)];
        let mut texture = vec![0.0; TEXTURE_BINS];
        let height = labels.len() / width.max(1);
        let grey = |i: usize| {
            f64::from(rgb[3 * i]) * 0.299
                + f64::from(rgb[3 * i + 1]) * 0.587
                + f64::from(rgb[3 * i + 2]) * 0.114
        };
        let mut n = 0usize;
        for (i, &l) in labels.iter().enumerate() {
            if l != id {
                continue;
            }
            n += 1;
            let [r, g, b] = [rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]].map(f64::from);
            let sum = (r + g + b).max(1.0);
            let bin = |v: f64| ((v * COLOUR_BINS as f64) as usize).min(COLOUR_BINS - 1);
            let k = bin(r / sum) * COLOUR_BINS * COLOUR_BINS
                + bin(g / sum) * COLOUR_BINS
                + bin(sum / 3.0 / 256.0);
            colour[k] += 1.0;
            let (u, v) = (i % width, i / width);
            if u > 0 && u + 1 < width && v > 0 && v + 1 < height {
                let gx = grey(i + 1) - grey(i - 1);
                let gy = grey(i + width) - grey(i - width);
                let m = (gx * gx + gy * gy).sqrt() / TEXTURE_MAX;
                texture[((m * TEXTURE_BINS as f64) as usize).min(TEXTURE_BINS - 1)] += 1.0;
            }
        }
        if n == 0 {
            return None;
        }
        normalise(&mut colour);
        normalise(&mut texture);
        Some(Self { colour, texture })
    }

    /// The distance to `other`, 0 (alike) to 1.
    pub fn distance(&self, other: &Features) -> f64 {
        COLOUR_WEIGHT * bhattacharyya(&self.colour, &other.colour)
            + (1.0 - COLOUR_WEIGHT) * bhattacharyya(&self.texture, &other.texture)
    }
}

fn normalise(h: &mut [f64]) {
    let s: f64 = h.iter().sum();
    if s > 0.0 {
        for v in h {
            *v /= s;
        }
    }
}

fn bhattacharyya(p: &[f64], q: &[f64]) -> f64 {
    let bc: f64 = p.iter().zip(q).map(|(a, b)| (a * b).sqrt()).sum();
    (1.0 - bc.min(1.0)).sqrt()
}

/// The taught examples: names and the features of the blobs they were taught on.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Classifier {
    examples: Vec<(String, Features)>,
}

impl Classifier {
    /// Learns that `features` belong to `name` (one more example).
    pub fn teach(&mut self, name: &str, features: Features) {
        self.examples.push((name.to_owned(), features));
    }

    /// Forgets every example of `name`; whether there was one.
    pub fn forget(&mut self, name: &str) -> bool {
        let before = self.examples.len();
        self.examples.retain(|(n, _)| n != name);
        self.examples.len() != before
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        self.examples.clear();
    }

    /// Whether `name` was taught.
    pub fn knows(&self, name: &str) -> bool {
        self.examples.iter().any(|(n, _)| n == name)
    }

    /// The names taught, each once, in teaching order.
    pub fn names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = Vec::new();
        for (n, _) in &self.examples {
            if !names.contains(&n.as_str()) {
                names.push(n);
            }
        }
        names
    }

    /// The nearest example's name and distance.
    pub fn classify(&self, features: &Features) -> Option<(&str, f64)> {
        self.examples
            .iter()
            .map(|(n, f)| (n.as_str(), f.distance(features)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// The distance of `features` to the nearest example of `name`.
    pub fn distance_to(&self, name: &str, features: &Features) -> Option<f64> {
        self.examples
            .iter()
            .filter(|(n, _)| n == name)
            .map(|(_, f)| f.distance(features))
            .min_by(f64::total_cmp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 x 10 image: a red striped blob 1 on the left, a plain green blob 2 on the right.
    fn scene() -> (Vec<u8>, Vec<u8>) {
        let (w, h) = (20, 10);
        let mut rgb = vec![0u8; w * h * 3];
        let mut labels = vec![0u8; w * h];
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                let c: [u8; 3] = if u < 10 {
                    labels[i] = 1;
                    if u % 2 == 0 {
                        [200, 30, 30]
                    } else {
                        [120, 20, 20]
                    }
                } else {
                    labels[i] = 2;
                    [30, 180, 40]
                };
                rgb[3 * i..3 * i + 3].copy_from_slice(&c);
            }
        }
        (rgb, labels)
    }

    #[test]
    fn blobs_are_named_after_the_nearest_example() {
        let (rgb, labels) = scene();
        let red = Features::of_blob(&rgb, &labels, 20, 1).unwrap();
        let green = Features::of_blob(&rgb, &labels, 20, 2).unwrap();
        assert!(red.distance(&red) < 1e-9);
        assert!(red.distance(&green) > 0.5);
        let mut c = Classifier::default();
        c.teach("apple", red.clone());
        c.teach("pear", green.clone());
        assert_eq!(c.classify(&green).unwrap().0, "pear");
        assert_eq!(c.classify(&red).unwrap().0, "apple");
        assert!(c.distance_to("apple", &green).unwrap() > 0.5);
        assert_eq!(c.names(), ["apple", "pear"]);
        assert!(c.forget("apple") && !c.knows("apple") && !c.forget("apple"));
        assert!(Features::of_blob(&rgb, &labels, 20, 3).is_none());
    }
}
