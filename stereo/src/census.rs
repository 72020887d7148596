//! The census transform: each pixel becomes the bit string of "neighbour darker than me" over
//! a 9x7 window (62 neighbours), borders replicated.
//!
//! The 62 bits of a pixel are stored as [`PLANES`] 16-bit words in separate planes (bits 0..16,
//! 16..32, 32..48, 48..62 of the neighbour list), each row of the output holding its planes one
//! after the other: `row[p * width + x]` is word `p` of pixel `x`. The Hamming distance of two
//! pixels is the sum of the popcounts of their four word xors, and a row of words of one plane
//! is what the matching cost loads: 16-bit lanes, the same width as the aggregated costs.

use multiversion::multiversion;
use rayon::prelude::*;

use crate::GrayImage;

/// Census window width.
pub const WINDOW_W: usize = 9;
/// Census window height.
pub const WINDOW_H: usize = 7;
/// 16-bit words per pixel (62 bits).
pub const PLANES: usize = 4;
const RX: usize = WINDOW_W / 2;
const RY: usize = WINDOW_H / 2;
/// Pixels of a block: one 512-bit vector of bytes.
const BLOCK: usize = 64;
/// Bits per plane.
const BITS: usize = 16;

/// The window's neighbours (row, column in the window), row by row, centre left out.
const NEIGHBOURS: [(usize, usize); WINDOW_W * WINDOW_H - 1] = {
    let mut out = [(0, 0); WINDOW_W * WINDOW_H - 1];
    let mut n = 0;
    let mut k = 0;
    while k < WINDOW_H {
        let mut dx = 0;
        while dx < WINDOW_W {
            if !(k == RY && dx == RX) {
                out[n] = (k, dx);
                n += 1;
            }
            dx += 1;
        }
        k += 1;
    }
    out
};

/// Writes the census words of every pixel of `img` into `out` (`PLANES * width * height`
/// words, the layout of the module docs).
pub fn transform(img: &GrayImage<'_>, out: &mut [u16]) {
    let w = img.width();
    out.par_chunks_mut(PLANES * w).enumerate().for_each_init(
        || vec![0u8; WINDOW_H * padded_width(w)],
        |padded, (y, row)| census_row(img.data(), w, img.height(), y, row, padded),
    );
}

/// A window row with `RX` replicated pixels on both sides, rounded up to whole blocks.
fn padded_width(w: usize) -> usize {
    w.div_ceil(BLOCK) * BLOCK + 2 * RX
}

#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl", "x86_64+avx2+fma", "x86_64+sse4.2"))]
fn census_row(data: &[u8], w: usize, h: usize, y: usize, row: &mut [u16], padded: &mut [u8]) {
    let pw = padded_width(w);
    for (k, p) in padded.chunks_exact_mut(pw).enumerate() {
        let sy = (y + k).saturating_sub(RY).min(h - 1);
        let src = &data[sy * w..(sy + 1) * w];
        p[..RX].fill(src[0]);
        p[RX..RX + w].copy_from_slice(src);
        p[RX + w..].fill(src[w - 1]);
    }
    let padded = &*padded;
    for x0 in (0..w).step_by(BLOCK) {
        // Bytes of 8 neighbours each, one per pixel: a block's bytes stay in registers.
        let centre: &[u8; BLOCK] = padded[RY * pw + RX + x0..][..BLOCK].try_into().unwrap();
        let mut bytes = [[0u8; BLOCK]; 2 * PLANES];
        for (out, neighbours) in bytes.iter_mut().zip(NEIGHBOURS.chunks(BITS / 2)) {
            let mut acc = [0u8; BLOCK];
            for &(k, dx) in neighbours {
                let nb: &[u8; BLOCK] = padded[k * pw + dx + x0..][..BLOCK].try_into().unwrap();
                for ((a, &n), &c) in acc.iter_mut().zip(nb).zip(centre) {
                    *a = (*a << 1) | u8::from(n < c);
                }
            }
            *out = acc;
        }
        // A word: the bytes of its first 8 neighbours above those of the next 8.
        let n = BLOCK.min(w - x0);
        for (plane, pair) in row.chunks_exact_mut(w).zip(bytes.chunks_exact(2)) {
            for ((word, &hi), &lo) in plane[x0..x0 + n].iter_mut().zip(&pair[0]).zip(&pair[1]) {
                *word = (u16::from(hi) << 8) | u16::from(lo);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The census words of `img`, one `u64` per pixel (planes joined).
    fn words(img: &GrayImage<'_>) -> Vec<u64> {
        let (w, h) = (img.width(), img.height());
        let mut out = vec![0; PLANES * w * h];
        transform(img, &mut out);
        (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                (0..PLANES).fold(0, |acc, p| {
                    acc | u64::from(out[y * PLANES * w + p * w + x]) << (BITS * p)
                })
            })
            .collect()
    }

    #[test]
    fn bits_say_which_neighbours_are_darker() {
        // A 9x7 image, centre 100, one darker pixel at the top-left corner of the window.
        let mut data = vec![100u8; WINDOW_W * WINDOW_H];
        data[0] = 10;
        let img = GrayImage::new(WINDOW_W, WINDOW_H, &data).unwrap();
        let out = words(&img);
        let centre = out[RY * WINDOW_W + RX];
        // The first neighbour visited is the top-left one: the highest bit of the first plane.
        assert_eq!(centre, 1 << 15);
        // Brightness changes that keep the order keep the words (robust to exposure).
        let brighter: Vec<u8> = data.iter().map(|v| v / 2 + 60).collect();
        let out2 = words(&GrayImage::new(WINDOW_W, WINDOW_H, &brighter).unwrap());
        assert_eq!(out, out2);
    }

    #[test]
    fn every_neighbour_is_compared_once() {
        // Random images of awkward widths: each word has as many bits as darker neighbours.
        let mut seed = 1u32;
        for (w, h) in [(9, 7), (40, 9), (77, 12)] {
            let data: Vec<u8> = (0..w * h)
                .map(|_| {
                    seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
                    (seed >> 24) as u8
                })
                .collect();
            let img = GrayImage::new(w, h, &data).unwrap();
            let out = words(&img);
            for y in 0..h {
                for x in 0..w {
                    let at = |dx: usize, dy: usize| {
                        let sx = (x + dx).saturating_sub(RX).min(w - 1);
                        let sy = (y + dy).saturating_sub(RY).min(h - 1);
                        data[sy * w + sx]
                    };
                    let darker = NEIGHBOURS
                        .iter()
                        .filter(|&&(k, dx)| at(dx, k) < at(RX, RY))
                        .count();
                    assert_eq!(
                        out[y * w + x].count_ones() as usize,
                        darker,
                        "{w}x{h} {x},{y}"
                    );
                }
            }
        }
    }
}
