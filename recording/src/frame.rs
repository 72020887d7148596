//! Image frames: our own pixel buffer, PPM/PGM reading and writing, conversion to and from
//! the `image` crate.

use std::fmt;
use std::io;
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageBuffer, ImageEncoder, ImageError};
use thiserror::Error;

/// How the pixels of a [`Frame`] are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// Three bytes per pixel: red, green, blue (YARP pixel code `rgb`).
    Rgb8,
    /// One byte per pixel (YARP pixel code `mono`).
    Mono8,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Mono8 => 1,
        }
    }

    /// The YARP pixel code written in `data.log` (`rgb` or `mono`).
    pub fn pixel_code(self) -> &'static str {
        match self {
            PixelFormat::Rgb8 => "rgb",
            PixelFormat::Mono8 => "mono",
        }
    }

    /// The format for a YARP pixel code (`rgb`, `mono`; case-insensitive).
    pub fn from_pixel_code(code: &str) -> Option<Self> {
        if code.eq_ignore_ascii_case("rgb") {
            Some(PixelFormat::Rgb8)
        } else if code.eq_ignore_ascii_case("mono") {
            Some(PixelFormat::Mono8)
        } else {
            None
        }
    }
}

impl fmt::Display for PixelFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.pixel_code())
    }
}

/// An error building or converting a [`Frame`].
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum FrameError {
    /// The pixel data does not match the dimensions.
    #[error("{len} bytes of pixel data do not make a {width}x{height} {format} image")]
    SizeMismatch {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// The pixel format.
        format: PixelFormat,
        /// The number of bytes given.
        len: usize,
    },
    /// The width or the height is zero.
    #[error("zero-sized image ({width}x{height})")]
    Empty {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// The image is not 8-bit RGB or 8-bit mono.
    #[error("unsupported pixel layout {0}: only 8-bit rgb and 8-bit mono are supported")]
    Unsupported(String),
}

/// One image: tightly packed rows, top row first.
#[derive(Clone, PartialEq, Eq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The pixel layout.
    pub format: PixelFormat,
    /// `width * height * format.channels()` bytes, rows without padding.
    pub data: Vec<u8>,
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Frame")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("format", &self.format)
            .field("data", &format_args!("[{} bytes]", self.data.len()))
            .finish()
    }
}

impl Frame {
    /// The number of bytes a frame of these dimensions holds; `None` on overflow.
    pub fn expected_len(width: u32, height: u32, format: PixelFormat) -> Option<usize> {
        usize::try_from(width)
            .ok()?
            .checked_mul(usize::try_from(height).ok()?)?
            .checked_mul(format.channels())
    }

    /// A frame, checking that `data` has exactly the right length and that it is not empty.
    pub fn new(
        width: u32,
        height: u32,
        format: PixelFormat,
        data: Vec<u8>,
    ) -> Result<Frame, FrameError> {
        let frame = Frame {
            width,
            height,
            format,
            data,
        };
        frame.check()?;
        Ok(frame)
    }

    /// Checks that the fields are consistent (as [`Frame::new`] does).
    pub fn check(&self) -> Result<(), FrameError> {
        if self.width == 0 || self.height == 0 {
            return Err(FrameError::Empty {
                width: self.width,
                height: self.height,
            });
        }
        if Frame::expected_len(self.width, self.height, self.format) != Some(self.data.len()) {
            return Err(FrameError::SizeMismatch {
                width: self.width,
                height: self.height,
                format: self.format,
                len: self.data.len(),
            });
        }
        Ok(())
    }

    /// Encodes as binary PPM (`P6`, for [`PixelFormat::Rgb8`]) or PGM (`P5`, for
    /// [`PixelFormat::Mono8`]) with maxval 255.
    pub fn to_pnm(&self) -> Result<Vec<u8>, FrameError> {
        self.check()?;
        let magic = match self.format {
            PixelFormat::Rgb8 => "P6",
            PixelFormat::Mono8 => "P5",
        };
        let header = format!("{magic}\n{} {}\n255\n", self.width, self.height);
        let mut out = Vec::with_capacity(header.len() + self.data.len());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(&self.data);
        Ok(out)
    }

    /// Encodes as PNG (8-bit RGB or 8-bit grey).
    pub fn to_png(&self) -> Result<Vec<u8>, FrameError> {
        self.encode_with(|out, color| {
            image::codecs::png::PngEncoder::new(out).write_image(
                &self.data,
                self.width,
                self.height,
                color,
            )
        })
    }

    /// Encodes as JPEG at quality 95 (what yarpdatadumper's OpenCV writes by default).
    pub fn to_jpeg(&self) -> Result<Vec<u8>, FrameError> {
        self.encode_with(|out, color| {
            image::codecs::jpeg::JpegEncoder::new_with_quality(out, 95).write_image(
                &self.data,
                self.width,
                self.height,
                color,
            )
        })
    }

    /// Checks the frame and runs `write` (an encoder writing into the buffer it is given, in
    /// the frame's colour type).
    fn encode_with(
        &self,
        write: impl FnOnce(&mut Vec<u8>, image::ExtendedColorType) -> image::ImageResult<()>,
    ) -> Result<Vec<u8>, FrameError> {
        self.check()?;
        let color = match self.format {
            PixelFormat::Rgb8 => image::ExtendedColorType::Rgb8,
            PixelFormat::Mono8 => image::ExtendedColorType::L8,
        };
        let mut out = Vec::new();
        write(&mut out, color).map_err(|e| FrameError::Unsupported(e.to_string()))?;
        Ok(out)
    }

    /// Decodes an image file's bytes: binary PPM/PGM with maxval 255, 8-bit RGB or grey PNG,
    /// or JPEG. The format is found from
    /// the content, not the name. `path` only names the file in errors.
    pub fn decode(bytes: &[u8], path: &Path) -> Result<Frame, LoadError> {
        let corrupt = |message: String| LoadError::Corrupt {
            path: path.to_path_buf(),
            message,
        };
        let unsupported = |message: String| LoadError::Unsupported {
            path: path.to_path_buf(),
            message,
        };
        if bytes.is_empty() {
            return Err(corrupt("empty file".into()));
        }
        if bytes[0] == b'P' && bytes.get(1).is_some_and(u8::is_ascii_digit) {
            return decode_pnm(bytes).map_err(|e| match e {
                PnmError::Corrupt(m) => corrupt(m),
                PnmError::Unsupported(m) => unsupported(m),
            });
        }
        let format = image::guess_format(bytes)
            .map_err(|_| corrupt("not a ppm, pgm, png or jpeg file".into()))?;
        let image = image::load_from_memory_with_format(bytes, format).map_err(|e| match e {
            ImageError::Unsupported(e) => unsupported(e.to_string()),
            ImageError::Limits(e) => unsupported(e.to_string()),
            other => corrupt(other.to_string()),
        })?;
        Frame::try_from(image).map_err(|e| match e {
            FrameError::Unsupported(_) => unsupported(e.to_string()),
            other => corrupt(other.to_string()),
        })
    }

    /// Reads and decodes an image file (see [`Frame::decode`]).
    pub fn read_file(path: impl AsRef<Path>) -> Result<Frame, LoadError> {
        let path = path.as_ref();
        Frame::decode(&read_bytes(path)?, path)
    }

    /// Converts to an `image` crate image (`ImageRgb8` or `ImageLuma8`).
    pub fn to_dynamic_image(&self) -> Result<DynamicImage, FrameError> {
        self.check()?;
        let mismatch = || FrameError::SizeMismatch {
            width: self.width,
            height: self.height,
            format: self.format,
            len: self.data.len(),
        };
        Ok(match self.format {
            PixelFormat::Rgb8 => DynamicImage::ImageRgb8(
                ImageBuffer::from_raw(self.width, self.height, self.data.clone())
                    .ok_or_else(mismatch)?,
            ),
            PixelFormat::Mono8 => DynamicImage::ImageLuma8(
                ImageBuffer::from_raw(self.width, self.height, self.data.clone())
                    .ok_or_else(mismatch)?,
            ),
        })
    }
}

impl TryFrom<DynamicImage> for Frame {
    type Error = FrameError;

    /// Accepts 8-bit RGB and 8-bit grey images; anything else is
    /// [`FrameError::Unsupported`].
    fn try_from(image: DynamicImage) -> Result<Frame, FrameError> {
        let (width, height) = (image.width(), image.height());
        let (format, data) = match image {
            DynamicImage::ImageRgb8(buffer) => (PixelFormat::Rgb8, buffer.into_raw()),
            DynamicImage::ImageLuma8(buffer) => (PixelFormat::Mono8, buffer.into_raw()),
            other => return Err(FrameError::Unsupported(format!("{:?}", other.color()))),
        };
        Frame::new(width, height, format, data)
    }
}

/// An error loading a frame from a recording.
#[derive(Debug, Error)]
pub enum LoadError {
    /// There is no entry with that index.
    #[error("part `{part}` has {len} entries; there is no entry {index}")]
    NoSuchEntry {
        /// The part's name.
        part: String,
        /// The index asked for.
        index: usize,
        /// How many entries the part has.
        len: usize,
    },
    /// The part does not hold frames this crate decodes (Bottles or depth data).
    #[error("part `{part}` holds {kind} data, not images")]
    NotAnImage {
        /// The part's name.
        part: String,
        /// What the part holds.
        kind: crate::PartKind,
    },
    /// The image file does not exist.
    #[error("missing image file {}", path.display())]
    Missing {
        /// The full path of the file.
        path: PathBuf,
    },
    /// The image file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The full path of the file.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: io::Error,
    },
    /// The image file is damaged or is not an image.
    #[error("corrupt image file {}: {message}", path.display())]
    Corrupt {
        /// The full path of the file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The image file is valid but of a kind this crate does not read (16-bit, ASCII PNM,
    /// alpha channel, JPEG without decoder, ...).
    #[error("unsupported image file {}: {message}", path.display())]
    Unsupported {
        /// The full path of the file.
        path: PathBuf,
        /// What is not supported.
        message: String,
    },
}

enum PnmError {
    Corrupt(String),
    Unsupported(String),
}

/// Reads one header number of a PNM file, skipping whitespace and `#` comments before it.
fn pnm_number(bytes: &[u8], pos: &mut usize, what: &str) -> Result<u32, PnmError> {
    loop {
        match bytes.get(*pos) {
            Some(b) if b.is_ascii_whitespace() => *pos += 1,
            Some(b'#') => {
                while let Some(&b) = bytes.get(*pos) {
                    if b == b'\n' || b == b'\r' {
                        break;
                    }
                    *pos += 1;
                }
            }
            _ => break,
        }
    }
    let start = *pos;
    let mut value: u32 = 0;
    while let Some(&b) = bytes.get(*pos) {
        if !b.is_ascii_digit() {
            break;
        }
        value = value
            .checked_mul(10)
            .and_then(|v| v.checked_add(u32::from(b - b'0')))
            .ok_or_else(|| PnmError::Corrupt(format!("{what} is too large")))?;
        *pos += 1;
    }
    if *pos == start {
        return Err(PnmError::Corrupt(if *pos >= bytes.len() {
            format!("header ends before the {what}")
        } else {
            format!("expected the {what} in the header")
        }));
    }
    match bytes.get(*pos) {
        Some(b) if b.is_ascii_whitespace() => Ok(value),
        None => Err(PnmError::Corrupt(format!("header ends after the {what}"))),
        Some(_) => Err(PnmError::Corrupt(format!(
            "expected the {what} in the header"
        ))),
    }
}

/// Decodes a binary PPM (`P6`) or PGM (`P5`) file with maxval 255.
fn decode_pnm(bytes: &[u8]) -> Result<Frame, PnmError> {
    let format = match &bytes[..2.min(bytes.len())] {
        b"P6" => PixelFormat::Rgb8,
        b"P5" => PixelFormat::Mono8,
        b"P1" | b"P2" | b"P3" => {
            return Err(PnmError::Unsupported(
                "ascii pnm; only binary ppm (P6) and pgm (P5) are supported".into(),
            ));
        }
        b"P4" => {
            return Err(PnmError::Unsupported(
                "bitmap pnm (P4); only binary ppm (P6) and pgm (P5) are supported".into(),
            ));
        }
        b"P7" => {
            return Err(PnmError::Unsupported(
                "pam (P7); only binary ppm (P6) and pgm (P5) are supported".into(),
            ));
        }
        _ => return Err(PnmError::Corrupt("not a ppm or pgm file".into())),
    };
    if !bytes.get(2).is_some_and(u8::is_ascii_whitespace) {
        return Err(PnmError::Corrupt("not a ppm or pgm file".into()));
    }
    let mut pos = 2;
    let width = pnm_number(bytes, &mut pos, "width")?;
    let height = pnm_number(bytes, &mut pos, "height")?;
    let maxval = pnm_number(bytes, &mut pos, "maxval")?;
    // Exactly one whitespace byte separates the header from the pixels.
    pos += 1;
    match maxval {
        0 => return Err(PnmError::Corrupt("maxval is 0".into())),
        255 => {}
        1..=254 => {
            return Err(PnmError::Unsupported(format!(
                "maxval {maxval}; only 8-bit images (maxval 255) are supported"
            )));
        }
        _ => {
            return Err(PnmError::Unsupported(format!(
                "16-bit image (maxval {maxval}); only 8-bit images (maxval 255) are supported"
            )));
        }
    }
    if width == 0 || height == 0 {
        return Err(PnmError::Corrupt(format!(
            "zero-sized image ({width}x{height})"
        )));
    }
    let need = Frame::expected_len(width, height, format)
        .ok_or_else(|| PnmError::Corrupt(format!("image too large ({width}x{height})")))?;
    let have = bytes.len() - pos.min(bytes.len());
    if have < need {
        return Err(PnmError::Corrupt(format!(
            "truncated pixel data: a {width}x{height} {format} image needs {need} bytes, \
             the file has {have}"
        )));
    }
    Ok(Frame {
        width,
        height,
        format,
        data: bytes[pos..pos + need].to_vec(),
    })
}

/// The bytes of the file at `path`; a missing file is [`LoadError::Missing`].
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, LoadError> {
    std::fs::read(path).map_err(|source| {
        if source.kind() == io::ErrorKind::NotFound {
            LoadError::Missing {
                path: path.to_path_buf(),
            }
        } else {
            LoadError::Io {
                path: path.to_path_buf(),
                source,
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: &[u8]) -> Result<Frame, LoadError> {
        Frame::decode(bytes, Path::new("x/00000000.ppm"))
    }

    #[test]
    fn pnm_round_trip() {
        let rgb = Frame::new(3, 2, PixelFormat::Rgb8, (0..18).collect()).unwrap();
        let bytes = rgb.to_pnm().unwrap();
        assert!(bytes.starts_with(b"P6\n3 2\n255\n"));
        assert_eq!(decode(&bytes).unwrap(), rgb);
        let mono = Frame::new(2, 2, PixelFormat::Mono8, vec![0, 10, 255, 7]).unwrap();
        let bytes = mono.to_pnm().unwrap();
        assert!(bytes.starts_with(b"P5\n2 2\n255\n"));
        assert_eq!(decode(&bytes).unwrap(), mono);
    }

    #[test]
    fn pnm_header_with_comments() {
        let mut bytes = b"P5 # made by hand\n# another\n 2\t1 \n255 ".to_vec();
        bytes.extend_from_slice(&[1, 2, 99]);
        let frame = decode(&bytes).unwrap();
        assert_eq!((frame.width, frame.height), (2, 1));
        assert_eq!(frame.data, vec![1, 2]);
        // A pixel value that looks like whitespace right after the header is data.
        let bytes = b"P5\n1 1\n255\n\n";
        assert_eq!(decode(bytes).unwrap().data, vec![b'\n']);
    }

    #[test]
    fn png_round_trip() {
        for frame in [
            Frame::new(3, 2, PixelFormat::Rgb8, (0..18).collect()).unwrap(),
            Frame::new(2, 3, PixelFormat::Mono8, (100..106).collect()).unwrap(),
        ] {
            let bytes = frame.to_png().unwrap();
            assert_eq!(decode(&bytes).unwrap(), frame);
        }
    }

    #[test]
    fn dynamic_image_round_trip() {
        let frame = Frame::new(2, 1, PixelFormat::Rgb8, vec![1, 2, 3, 4, 5, 6]).unwrap();
        let image = frame.to_dynamic_image().unwrap();
        assert_eq!(Frame::try_from(image).unwrap(), frame);
        let rgba = DynamicImage::new_rgba8(2, 2);
        assert!(matches!(
            Frame::try_from(rgba),
            Err(FrameError::Unsupported(_))
        ));
    }

    #[test]
    fn frame_checks() {
        assert!(matches!(
            Frame::new(2, 2, PixelFormat::Rgb8, vec![0; 11]),
            Err(FrameError::SizeMismatch { len: 11, .. })
        ));
        assert!(matches!(
            Frame::new(0, 2, PixelFormat::Mono8, vec![]),
            Err(FrameError::Empty { .. })
        ));
        assert_eq!(
            Frame::expected_len(u32::MAX, u32::MAX, PixelFormat::Rgb8),
            usize::try_from(u32::MAX)
                .unwrap()
                .checked_mul(usize::try_from(u32::MAX).unwrap())
                .and_then(|n| n.checked_mul(3))
        );
    }

    #[test]
    fn bad_pnm_files() {
        let corrupt = |bytes: &[u8]| match decode(bytes) {
            Err(LoadError::Corrupt { path, message }) => {
                assert_eq!(path, Path::new("x/00000000.ppm"));
                message
            }
            other => panic!("expected corrupt, got {other:?}"),
        };
        let unsupported = |bytes: &[u8]| match decode(bytes) {
            Err(LoadError::Unsupported { message, .. }) => message,
            other => panic!("expected unsupported, got {other:?}"),
        };
        assert_eq!(corrupt(b""), "empty file");
        assert!(corrupt(b"P6\n4 4\n255\n\x01\x02").starts_with("truncated pixel data"));
        assert_eq!(corrupt(b"P6\n4"), "header ends after the width");
        assert_eq!(corrupt(b"P6\n4 "), "header ends before the height");
        assert_eq!(
            corrupt(b"P6\n4 x 255\n"),
            "expected the height in the header"
        );
        assert_eq!(corrupt(b"P6\n0 4 255\n"), "zero-sized image (0x4)");
        assert_eq!(corrupt(b"P6\n99999999999 4 255\n"), "width is too large");
        assert_eq!(corrupt(b"P6\n1 1 0\n..."), "maxval is 0");
        assert_eq!(corrupt(b"P9\n1 1 255\n..."), "not a ppm or pgm file");
        assert_eq!(corrupt(b"hello world"), "not a ppm, pgm, png or jpeg file");
        assert!(unsupported(b"P6\n1 1\n65535\n......").contains("16-bit"));
        assert!(unsupported(b"P5\n1 1\n15\n.").contains("maxval 15"));
        assert!(unsupported(b"P3\n1 1\n255\n1 2 3\n").contains("ascii"));
        // A damaged PNG (valid signature, garbage after).
        let mut png = Frame::new(2, 2, PixelFormat::Mono8, vec![1; 4])
            .unwrap()
            .to_png()
            .unwrap();
        png.truncate(20);
        let _ = corrupt(&png);
    }

    #[test]
    fn sixteen_bit_png_is_unsupported() {
        let image = DynamicImage::new_luma16(2, 2);
        let mut bytes = Vec::new();
        image
            .write_to(&mut io::Cursor::new(&mut bytes), image::ImageFormat::Png)
            .unwrap();
        let err = decode(&bytes).unwrap_err();
        assert!(matches!(err, LoadError::Unsupported { .. }), "{err}");
        assert!(
            err.to_string()
                .starts_with("unsupported image file x/00000000.ppm: ")
        );
    }

    #[test]
    fn jpeg_without_decoder_is_reported() {
        // A JPEG signature: either decoded (if the image crate has a JPEG decoder) or a clear
        // error, never a panic.
        let err = decode(b"\xFF\xD8\xFF\xE0\x00\x10JFIF\x00").unwrap_err();
        assert!(matches!(
            err,
            LoadError::Unsupported { .. } | LoadError::Corrupt { .. }
        ));
    }
}
