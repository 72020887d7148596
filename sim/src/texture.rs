//! Procedural solid textures, evaluated at a point of the object (or table) frame, so that
//! they stick to the surface and look the same from both eyes: what stereo matching and LBP
//! need. Everything is a pure function of the point and a per-object salt (no global state,
//! no random generator), hence deterministic and thread-safe.

use iolite_robots::math::{Point3, Vector3};

use crate::scene::Texture;

/// A 64-bit mix of the integer lattice point `(x, y, z)` and `salt` (splitmix64 finaliser).
#[inline]
pub(crate) fn hash(x: i64, y: i64, z: i64, salt: u64) -> u64 {
    let mut h = salt
        ^ (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 30;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

/// `h` as a number in [0, 1).
#[inline]
pub(crate) fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Smooth value noise in [0, 1] with features of size 1.
pub fn value_noise(p: &Vector3, salt: u64) -> f64 {
    let (fx, fy, fz) = (p.x.floor(), p.y.floor(), p.z.floor());
    let (ix, iy, iz) = (fx as i64, fy as i64, fz as i64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (tx, ty, tz) = (s(p.x - fx), s(p.y - fy), s(p.z - fz));
    let c = |dx: i64, dy: i64, dz: i64| unit(hash(ix + dx, iy + dy, iz + dz, salt));
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let x00 = lerp(c(0, 0, 0), c(1, 0, 0), tx);
    let x10 = lerp(c(0, 1, 0), c(1, 1, 0), tx);
    let x01 = lerp(c(0, 0, 1), c(1, 0, 1), tx);
    let x11 = lerp(c(0, 1, 1), c(1, 1, 1), tx);
    lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz)
}

/// Two octaves of value noise, in [0, 1].
fn fbm(p: &Vector3, salt: u64) -> f64 {
    (2.0 * value_noise(p, salt) + value_noise(&(p * 2.03), salt ^ 0x55)) / 3.0
}

fn scale(c: &[f64; 3], k: f64) -> [f64; 3] {
    [c[0] * k, c[1] * k, c[2] * k]
}

/// The colour (linear RGB in [0, 1]) of `texture` at `p` (object frame, m); `salt` makes two
/// objects with the same texture look different.
pub fn color_at(texture: &Texture, p: &Point3, salt: u64) -> [f64; 3] {
    let v = p.coords;
    match texture {
        Texture::Wood { color, ring } => {
            let q = v / *ring;
            let warp = 3.0 * fbm(&(q / 6.0), salt);
            let r = ((q.y + 37.0).powi(2) + (0.4 * q.z + 11.0).powi(2)).sqrt() + warp;
            let band = 0.5 + 0.5 * (std::f64::consts::TAU * r).sin();
            let grain = value_noise(&Vector3::new(q.x / 3.0, q.y * 3.0, q.z * 3.0), salt ^ 1);
            scale(color, 0.55 + 0.3 * band + 0.3 * grain)
        }
        Texture::Fabric { color, thread } => {
            let u = (v.x + 0.7 * v.y + 0.3 * v.z) / *thread;
            let w = (v.z + 0.7 * (v.y - v.x)) / *thread;
            let (iu, iw) = (u.floor(), w.floor());
            let warp_on_top = (iu as i64 + iw as i64).rem_euclid(2) == 0;
            let (across, id) = if warp_on_top {
                (u - iu, iu as i64)
            } else {
                (w - iw, iw as i64 + 1_000_003)
            };
            let profile = (std::f64::consts::PI * across).sin();
            let tint = 0.75 + 0.35 * unit(hash(id, 0, 0, salt));
            let base = if warp_on_top {
                *color
            } else {
                scale(color, 0.6)
            };
            let fuzz = value_noise(&(v / (0.4 * *thread)), salt ^ 2);
            scale(&base, tint * (0.45 + 0.45 * profile + 0.2 * fuzz))
        }
        Texture::Printed { color, ink, cell } => {
            let q = v / *cell;
            let c = q.map(f64::floor);
            let (cx, cy, cz) = (c.x as i64, c.y as i64, c.z as i64);
            let h = hash(cx, cy, cz, salt);
            let f = (q - c) * 4.0;
            let sub = f.map(f64::floor);
            let glyph = hash(
                cx * 4 + sub.x as i64,
                cy * 4 + sub.y as i64,
                cz * 4 + sub.z as i64,
                salt ^ 3,
            );
            let paper = 0.92 + 0.08 * value_noise(&(q * 3.0), salt ^ 4);
            let on = match h % 5 {
                0 => false,
                1 => true,
                _ => glyph & 3 != 0,
            };
            if on {
                let k = if h % 5 == 1 { 0.6 } else { 1.0 };
                let mix = |a: f64, b: f64| a * (1.0 - k) + b * k;
                [
                    mix(color[0], ink[0]) * paper,
                    mix(color[1], ink[1]) * paper,
                    mix(color[2], ink[2]) * paper,
                ]
            } else {
                scale(color, paper)
            }
        }
        Texture::Plain { color } => {
            let n = value_noise(&(v / 0.003), salt);
            scale(color, 0.88 + 0.24 * n)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textures_are_deterministic_varied_and_in_range() {
        let textures = [
            Texture::Wood {
                color: [0.6, 0.4, 0.2],
                ring: 0.01,
            },
            Texture::Fabric {
                color: [0.2, 0.5, 0.8],
                thread: 0.004,
            },
            Texture::default(),
            Texture::Plain {
                color: [0.8, 0.1, 0.1],
            },
        ];
        for t in &textures {
            let mut values = Vec::new();
            for i in 0..400 {
                let p = Point3::new(i as f64 * 0.0011, (i % 17) as f64 * 0.0023, 0.01);
                let c = color_at(t, &p, 7);
                assert_eq!(c, color_at(t, &p, 7));
                assert!(c.iter().all(|v| (0.0..=1.5).contains(v)), "{t:?} {c:?}");
                values.push(c[0] + c[1] + c[2]);
            }
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len() as f64;
            assert!(var.sqrt() > 0.02, "{t:?} is too flat: {}", var.sqrt());
        }
    }
}
