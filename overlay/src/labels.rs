//! Segmentations: label outlines and tinted labels over the image.

/// Colours of objects 1, 2, ... (label 0 is the background).
const PALETTE: [[u8; 3]; 8] = [
    [255, 60, 60],
    [60, 220, 60],
    [70, 120, 255],
    [255, 210, 0],
    [240, 70, 240],
    [0, 230, 230],
    [255, 140, 0],
    [255, 255, 255],
];

/// The palette colour of label `l` (not 0).
fn colour(l: u8) -> [u8; 3] {
    PALETTE[usize::from(l - 1) % PALETTE.len()]
}

/// Paints the pixels of each labelled region that touch another label in its palette colour.
pub fn draw_outlines(image: &mut image::RgbImage, labels: &image::GrayImage) {
    let (w, h) = labels.dimensions();
    for y in 0..h {
        for x in 0..w {
            let l = labels.get_pixel(x, y)[0];
            if l == 0 {
                continue;
            }
            let differs = |dx: i64, dy: i64| {
                let (nx, ny) = (i64::from(x) + dx, i64::from(y) + dy);
                nx < 0
                    || ny < 0
                    || nx >= i64::from(w)
                    || ny >= i64::from(h)
                    || labels.get_pixel(nx as u32, ny as u32)[0] != l
            };
            if differs(1, 0) || differs(-1, 0) || differs(0, 1) || differs(0, -1) {
                image.put_pixel(x, y, image::Rgb(colour(l)));
            }
        }
    }
}

/// The labels over the image: each labelled pixel half its palette colour, with the
/// outlines in full colour.
pub fn tinted_labels(image: &image::RgbImage, labels: &image::GrayImage) -> image::RgbImage {
    let mut out = image.clone();
    for (x, y, p) in out.enumerate_pixels_mut() {
        let l = labels.get_pixel(x, y)[0];
        if l != 0 {
            let c = colour(l);
            for k in 0..3 {
                p[k] = ((u16::from(p[k]) + u16::from(c[k])) / 2) as u8;
            }
        }
    }
    draw_outlines(&mut out, labels);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outlines_trace_the_border_of_a_labelled_square() {
        let mut labels = image::GrayImage::new(8, 8);
        for y in 2..6 {
            for x in 2..6 {
                labels.put_pixel(x, y, image::Luma([1]));
            }
        }
        let mut img = image::RgbImage::new(8, 8);
        draw_outlines(&mut img, &labels);
        let painted: Vec<(u32, u32)> = (0..8)
            .flat_map(|y| (0..8).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y)[0] != 0)
            .collect();
        // The 12 border pixels of the 4x4 square, not its 4 inner ones nor the background.
        assert_eq!(painted.len(), 12);
        assert!(painted.iter().all(|&(x, y)| {
            (2..6).contains(&x) && (2..6).contains(&y) && (x == 2 || x == 5 || y == 2 || y == 5)
        }));
    }

    #[test]
    fn tinting_mixes_the_palette_into_labelled_pixels_only() {
        let mut labels = image::GrayImage::new(5, 5);
        for y in 1..4 {
            for x in 1..4 {
                labels.put_pixel(x, y, image::Luma([2]));
            }
        }
        let img = image::RgbImage::from_pixel(5, 5, image::Rgb([100, 100, 100]));
        let out = tinted_labels(&img, &labels);
        assert_eq!(out.get_pixel(0, 0).0, [100, 100, 100]);
        assert_eq!(
            out.get_pixel(2, 2).0,
            [80, 160, 80],
            "half of green (60, 220, 60)"
        );
        assert_eq!(out.get_pixel(1, 1).0, PALETTE[1], "the outline");
    }
}
