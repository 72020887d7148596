//! The census transform: each pixel becomes the bit string of "neighbour darker than me" over
//! a 9x7 window (62 neighbours), borders replicated.

use multiversion::multiversion;
use rayon::prelude::*;

use crate::GrayImage;

/// Census window width.
pub const WINDOW_W: usize = 9;
/// Census window height.
pub const WINDOW_H: usize = 7;
const RX: usize = WINDOW_W / 2;
const RY: usize = WINDOW_H / 2;

/// Writes the census word of every pixel of `img` into `out` (`width * height` words).
pub fn transform(img: &GrayImage<'_>, out: &mut [u64]) {
    let w = img.width();
    out.par_chunks_mut(w)
        .enumerate()
        .for_each(|(y, row)| census_row(img.data(), w, img.height(), y, row));
}

#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl", "x86_64+avx2+fma", "x86_64+sse4.2"))]
fn census_row(data: &[u8], w: usize, h: usize, y: usize, row: &mut [u64]) {
    let row = &mut row[..w];
    row.fill(0);
    // The window's rows with RX replicated pixels on each side.
    let padded: Vec<Vec<u8>> = (0..WINDOW_H)
        .map(|k| {
            let sy = (y + k).saturating_sub(RY).min(h - 1);
            let src = &data[sy * w..(sy + 1) * w];
            let mut p = Vec::with_capacity(w + 2 * RX);
            p.extend(std::iter::repeat_n(src[0], RX));
            p.extend_from_slice(src);
            p.extend(std::iter::repeat_n(src[w - 1], RX));
            p
        })
        .collect();
    let centre = &padded[RY][RX..RX + w];
    for (k, p) in padded.iter().enumerate() {
        for dx in 0..WINDOW_W {
            if k == RY && dx == RX {
                continue;
            }
            let nb = &p[dx..dx + w];
            for ((word, &n), &c) in row.iter_mut().zip(nb).zip(centre) {
                *word = (*word << 1) | u64::from(n < c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_say_which_neighbours_are_darker() {
        // A 9x7 image, centre 100, one darker pixel at the top-left corner of the window.
        let mut data = vec![100u8; WINDOW_W * WINDOW_H];
        data[0] = 10;
        let img = GrayImage::new(WINDOW_W, WINDOW_H, &data).unwrap();
        let mut out = vec![0; data.len()];
        transform(&img, &mut out);
        let centre = out[RY * WINDOW_W + RX];
        // The first neighbour visited is the top-left one: the highest of the 62 bits.
        assert_eq!(centre, 1 << 61);
        // Brightness changes that keep the order keep the words (robust to exposure).
        let brighter: Vec<u8> = data.iter().map(|v| v / 2 + 60).collect();
        let mut out2 = vec![0; data.len()];
        transform(
            &GrayImage::new(WINDOW_W, WINDOW_H, &brighter).unwrap(),
            &mut out2,
        );
        assert_eq!(out, out2);
    }
}
