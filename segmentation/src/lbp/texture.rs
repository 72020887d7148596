//! Local binary patterns: the original 3x3 code (lbpExtract's `/lbp:o` image) and the
//! rotation-invariant local variance VAR(P, R) of P samples on a circle of radius R (Ojala,
//! Pietikäinen, Mäenpää, "Multiresolution gray-scale and rotation invariant texture
//! classification with local binary patterns", PAMI 24(7), 2002), the measure lbpExtract
//! thresholds into its texture map.

/// The grey level of every pixel: the mean of its three channels.
pub(crate) fn grey(rgb: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.extend(
        rgb.chunks_exact(3)
            .map(|c| ((u16::from(c[0]) + u16::from(c[1]) + u16::from(c[2]) + 1) / 3) as u8),
    );
}

/// The original LBP code of every pixel: bit k set when the k-th of the 8 neighbours
/// (clockwise from the top-left) is at least the centre. The one-pixel frame is 0.
pub(crate) fn lbp_3x3(g: &[u8], w: usize, h: usize, out: &mut Vec<u8>) {
    out.clear();
    out.resize(w * h, 0);
    if w < 3 || h < 3 {
        return;
    }
    const OFFSETS: [(isize, isize); 8] = [
        (-1, -1),
        (0, -1),
        (1, -1),
        (1, 0),
        (1, 1),
        (0, 1),
        (-1, 1),
        (-1, 0),
    ];
    for v in 1..h - 1 {
        for u in 1..w - 1 {
            let p = v * w + u;
            let c = g[p];
            let mut code = 0u8;
            for (k, (du, dv)) in OFFSETS.iter().enumerate() {
                let q = (p as isize + dv * w as isize + du) as usize;
                code |= u8::from(g[q] >= c) << k;
            }
            out[p] = code;
        }
    }
}

/// The local variance VAR(P, R) of every pixel, in grey levels squared; the image is
/// extended by repeating its edge pixels, so the border has a variance too. `scratch` holds
/// the extended image.
///
/// Samples are bilinear, as in Ojala et al.; the loops run along rows, one sample at a
/// time, so that they vectorise.
pub(crate) fn variance(
    g: &[u8],
    w: usize,
    h: usize,
    radius: u32,
    neighbours: u32,
    out: &mut Vec<f32>,
    scratch: &mut Vec<f32>,
) {
    out.clear();
    out.resize(w * h, 0.0);
    if w == 0 || h == 0 || neighbours == 0 {
        return;
    }
    // The image extended by `r` pixels on every side.
    let r = radius as usize + 1;
    let (pw, ph) = (w + 2 * r, h + 2 * r);
    scratch.clear();
    scratch.reserve(pw * ph);
    for pv in 0..ph {
        let v = pv.saturating_sub(r).min(h - 1);
        let row = &g[v * w..(v + 1) * w];
        scratch.extend(std::iter::repeat_n(f32::from(row[0]), r));
        scratch.extend(row.iter().map(|&x| f32::from(x)));
        scratch.extend(std::iter::repeat_n(f32::from(row[w - 1]), r));
    }
    // (row offset, column offset, bilinear weights) of every sample.
    let samples: Vec<(isize, isize, [f32; 4])> = (0..neighbours)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / f64::from(neighbours);
            let x = f64::from(radius) * a.cos();
            let y = -f64::from(radius) * a.sin();
            let (fx, fy) = (x.floor(), y.floor());
            let (tx, ty) = ((x - fx) as f32, (y - fy) as f32);
            (
                fy as isize,
                fx as isize,
                [
                    (1.0 - tx) * (1.0 - ty),
                    tx * (1.0 - ty),
                    (1.0 - tx) * ty,
                    tx * ty,
                ],
            )
        })
        .collect();
    let gf: &[f32] = scratch;
    let n = neighbours as f32;
    let mut s = vec![0f32; w];
    let mut s2 = vec![0f32; w];
    for v in 0..h {
        s.iter_mut().for_each(|x| *x = 0.0);
        s2.iter_mut().for_each(|x| *x = 0.0);
        for &(dy, dx, [w0, w1, w2, w3]) in &samples {
            // Pixel (u, v) is (u + r, v + r) in the extended image.
            let start = ((v + r) as isize + dy) as usize * pw + (r as isize + dx) as usize;
            let a = &gf[start..start + w + 1];
            let b = &gf[start + pw..start + pw + w + 1];
            for i in 0..w {
                let x = w0 * a[i] + w1 * a[i + 1] + w2 * b[i] + w3 * b[i + 1];
                s[i] += x;
                s2[i] += x * x;
            }
        }
        let row = &mut out[v * w..(v + 1) * w];
        for i in 0..w {
            let m = s[i] / n;
            row[i] = (s2[i] / n - m * m).max(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_and_variance_of_known_patches() {
        // A 5x5 ramp rising to the right: the right column of neighbours is above the centre.
        let (w, h) = (5, 5);
        let g: Vec<u8> = (0..w * h).map(|i| (i % w) as u8 * 10).collect();
        let mut code = Vec::new();
        lbp_3x3(&g, w, h, &mut code);
        // Neighbours 1 (top), 2, 3, 4, 5 (bottom) are >= the centre: bits 1..=5.
        assert_eq!(code[2 * w + 2], 0b0011_1110);
        assert_eq!(code[0], 0);
        let flat = vec![77u8; 64];
        let mut var = Vec::new();
        variance(&flat, 8, 8, 1, 8, &mut var, &mut Vec::new());
        assert!(var.iter().all(|&x| x.abs() < 1e-3));
        // A step between columns 3 and 4: the border pixels see it too.
        let step: Vec<u8> = (0..64).map(|i| if i % 8 < 4 { 0 } else { 100 }).collect();
        variance(&step, 8, 8, 2, 8, &mut var, &mut Vec::new());
        assert!(var[0] < 1e-3 && var[3] > 100.0 && var[4] > 100.0 && var[7] < 1e-3);
        assert!(
            (var[3] - var[8 * 7 + 3]).abs() < 1e-3,
            "the bottom row as the top one"
        );
        // Checkerboard: every circular sample of radius 1 at 90 degrees lands on the other
        // colour for the axis-aligned ones; variance is positive.
        let cb: Vec<u8> = (0..64)
            .map(|i| if (i % 8 + i / 8) % 2 == 0 { 0 } else { 200 })
            .collect();
        variance(&cb, 8, 8, 1, 4, &mut var, &mut Vec::new());
        // Four axis samples, all 200 or all 0: no variance around the centre itself.
        assert!(var[3 * 8 + 3].abs() < 1e-3);
        variance(&cb, 8, 8, 1, 8, &mut var, &mut Vec::new());
        assert!(var[3 * 8 + 3] > 1000.0);
    }
}
