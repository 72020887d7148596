//! Portable Float Map (PFM) images: one `f32` channel (`Pf`), as Middlebury and iolite store
//! disparity maps. Invalid pixels are `+inf`.
//!
//! Layout: the text header `Pf\n<width> <height>\n<scale>\n`, a negative scale meaning
//! little-endian, then the rows bottom to top.

use std::io::Write;
use std::path::Path;

use crate::LoadError;

/// A single-channel float image, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct FloatImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` values, row-major, top row first.
    pub data: Vec<f32>,
}

impl FloatImage {
    /// Writes the image as a little-endian PFM.
    ///
    /// # Errors
    /// The writer's I/O error.
    pub fn write_pfm(&self, mut out: impl Write) -> std::io::Result<()> {
        write!(out, "Pf\n{} {}\n-1.0\n", self.width, self.height)?;
        let w = self.width as usize;
        let mut bytes = Vec::with_capacity(self.data.len() * 4);
        for row in self.data.chunks(w.max(1)).rev() {
            for v in row {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        out.write_all(&bytes)
    }

    /// Writes the image as a PFM into the new file `path`; an existing file is never
    /// overwritten (`ErrorKind::AlreadyExists`).
    ///
    /// # Errors
    /// The I/O error of creating or writing the file.
    pub fn save_pfm(&self, path: &Path) -> std::io::Result<()> {
        let mut out = std::io::BufWriter::new(std::fs::File::create_new(path)?);
        self.write_pfm(&mut out)?;
        out.flush()
    }

    /// Reads a PFM (`Pf`, either byte order) from `bytes`; `path` names it in errors.
    ///
    /// # Errors
    /// [`LoadError::Corrupt`] for a bad header or a short file, [`LoadError::Unsupported`]
    /// for a colour (`PF`) map.
    pub fn decode_pfm(bytes: &[u8], path: &Path) -> Result<Self, LoadError> {
        let corrupt = |message: &str| LoadError::Corrupt {
            path: path.to_owned(),
            message: message.to_owned(),
        };
        let mut fields = Vec::new();
        let mut pos = 0;
        while fields.len() < 4 && pos < bytes.len() {
            while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            let start = pos;
            while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            fields.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
        }
        pos += 1; // the single whitespace byte after the scale
        match fields.first().map(String::as_str) {
            Some("Pf") => {}
            Some("PF") => {
                return Err(LoadError::Unsupported {
                    path: path.to_owned(),
                    message: "colour PFM (PF)".into(),
                });
            }
            _ => return Err(corrupt("not a PFM file (expected Pf)")),
        }
        let parse = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok());
        let (Some(w), Some(h), Some(scale)) = (parse(1), parse(2), parse(3)) else {
            return Err(corrupt("bad PFM header"));
        };
        if w < 1.0 || h < 1.0 || w.fract() != 0.0 || h.fract() != 0.0 || w * h > 1e9 || scale == 0.0
        {
            return Err(corrupt("bad PFM size or scale"));
        }
        let (w, h) = (w as usize, h as usize);
        let body = bytes.get(pos..).unwrap_or_default();
        if body.len() < w * h * 4 {
            return Err(corrupt(&format!(
                "PFM data too short: {} of {} bytes",
                body.len(),
                w * h * 4
            )));
        }
        let little = scale < 0.0;
        let mut data = vec![0f32; w * h];
        for (i, chunk) in body.chunks_exact(4).take(w * h).enumerate() {
            let b = [chunk[0], chunk[1], chunk[2], chunk[3]];
            let v = if little {
                f32::from_le_bytes(b)
            } else {
                f32::from_be_bytes(b)
            };
            let (row, col) = (i / w, i % w);
            data[(h - 1 - row) * w + col] = v;
        }
        Ok(Self {
            width: w as u32,
            height: h as u32,
            data,
        })
    }

    /// Reads a PFM file.
    ///
    /// # Errors
    /// [`LoadError::Missing`] or [`LoadError::Io`] naming the file, or as [`FloatImage::decode_pfm`].
    pub fn read_pfm(path: &Path) -> Result<Self, LoadError> {
        Self::decode_pfm(&crate::frame::read_bytes(path)?, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_rows_and_infinities() {
        let img = FloatImage {
            width: 3,
            height: 2,
            data: vec![1.0, 2.5, f32::INFINITY, -4.0, 0.0, 7.25],
        };
        let mut bytes = Vec::new();
        img.write_pfm(&mut bytes).unwrap();
        assert!(bytes.starts_with(b"Pf\n3 2\n-1.0\n"));
        let back = FloatImage::decode_pfm(&bytes, Path::new("x.pfm")).unwrap();
        assert_eq!(back, img);
        // The first stored row is the bottom one.
        assert_eq!(&bytes[12..16], &(-4.0f32).to_le_bytes());
    }

    #[test]
    fn bad_files_say_why() {
        let p = Path::new("bad.pfm");
        assert!(matches!(
            FloatImage::decode_pfm(b"P6\n1 1\n255\n", p),
            Err(LoadError::Corrupt { .. })
        ));
        assert!(matches!(
            FloatImage::decode_pfm(b"PF\n1 1\n-1\n", p),
            Err(LoadError::Unsupported { .. })
        ));
        assert!(matches!(
            FloatImage::decode_pfm(b"Pf\n2 2\n-1.0\n\0\0\0\0", p),
            Err(LoadError::Corrupt { .. })
        ));
        assert!(matches!(
            FloatImage::read_pfm(Path::new("/no/such.pfm")),
            Err(LoadError::Missing { .. })
        ));
    }
}
