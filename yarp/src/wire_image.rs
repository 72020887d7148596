//! `yarp::sig::Image` on the wire: a 60-byte header, then the pixels.
//!
//! The header is itself the start of a Bottle of four items:
//!
//! ```text
//! i32 256, i32 4                      list of 4 items
//! i32 9, "mat\0"                      vocab [mat]
//! i32 9, <pixel code>                 vocab, e.g. [rgb]
//! i32 257, i32 5, depth, imgSize,     homogeneous list of 5 int32
//!     quantum, width, height
//! i32 12, i32 imgSize                 blob tag and length; the blob's bytes are
//!                                     the pixels, sent as a block of their own
//! ```
//!
//! `depth` is bytes per pixel, `imgSize` the pixel bytes with padding: each row
//! is padded to a multiple of `quantum` (the padding bytes are garbage). YARP 4
//! writes the quantum slot as an `i32`; YARP 3 writes it as `u16 quantum`, `u16
//! topIsLow` (`08 00 01 00`). [`decode_image`] reads the slot as two `u16`, so
//! it accepts both; the `topIsLow` half is ignored (rows are taken top first,
//! as YARP sends them by default).
//!
//! Pixel codes (vocabs from YARP's `yarp/sig/Image.h`): `rgb`, `mono`, and
//! `dec` for `VOCAB_PIXEL_MONO_FLOAT` (one `f32` a pixel); `bgr`, `rgba` and
//! `bgra` are decoded too, into [`PixelFormat::Rgb8`].

use iolite_ports::PixelFormat;

use crate::wire_bottle::{WireError, YarpVersion, tags};

/// Length of the image header in bytes.
pub const IMAGE_HEADER_LEN: usize = 60;

/// The row quantum YARP uses by default (rows padded to multiples of 8 bytes).
pub const DEFAULT_QUANTUM: u32 = 8;

/// The largest row quantum accepted (YARP uses 1 to 64 in practice).
pub const MAX_QUANTUM: u32 = 4096;

/// Packs up to four ASCII characters into a vocab code (first in the lowest byte).
const fn vocab(s: &[u8]) -> u32 {
    let mut code = 0u32;
    let mut i = 0;
    while i < s.len() && i < 4 {
        code |= (s[i] as u32) << (8 * i);
        i += 1;
    }
    code
}

/// `[mat]`, the first item of an image header.
pub const VOCAB_MAT: u32 = vocab(b"mat");
/// `VOCAB_PIXEL_RGB`, `[rgb]`.
pub const VOCAB_PIXEL_RGB: u32 = vocab(b"rgb");
/// `VOCAB_PIXEL_BGR`, `[bgr]`.
pub const VOCAB_PIXEL_BGR: u32 = vocab(b"bgr");
/// `VOCAB_PIXEL_RGBA`, `[rgba]`.
pub const VOCAB_PIXEL_RGBA: u32 = vocab(b"rgba");
/// `VOCAB_PIXEL_BGRA`, `[bgra]`.
pub const VOCAB_PIXEL_BGRA: u32 = vocab(b"bgra");
/// `VOCAB_PIXEL_MONO`, `[mono]`.
pub const VOCAB_PIXEL_MONO: u32 = vocab(b"mono");
/// `VOCAB_PIXEL_MONO_FLOAT`, `[dec]` (YARP's `yarp/sig/Image.h`).
pub const VOCAB_PIXEL_MONO_FLOAT: u32 = vocab(b"dec");

/// The YARP pixel code (a vocab) that `format` is sent with.
pub fn pixel_code(format: PixelFormat) -> u32 {
    match format {
        PixelFormat::Rgb8 => VOCAB_PIXEL_RGB,
        PixelFormat::Mono8 => VOCAB_PIXEL_MONO,
        PixelFormat::Float32 => VOCAB_PIXEL_MONO_FLOAT,
    }
}

/// An image decoded from the wire: packed rows (no padding), as iolite stores them.
#[derive(Debug, Clone, PartialEq)]
pub struct WireImage {
    /// The pixel format (`bgr`, `rgba` and `bgra` images are converted to
    /// [`PixelFormat::Rgb8`]).
    pub format: PixelFormat,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `height` rows of `width * format.bytes_per_pixel()` bytes each, top row
    /// first; a [`PixelFormat::Float32`] pixel is a little-endian `f32`.
    pub pixels: Vec<u8>,
}

/// How the pixels of one wire pixel code become iolite pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Conversion {
    /// Copied as they are.
    Copy,
    /// 3 bytes, blue first: swapped to red first.
    Bgr,
    /// 4 bytes, red first: alpha dropped.
    Rgba,
    /// 4 bytes, blue first: swapped and alpha dropped.
    Bgra,
}

/// The iolite format, the wire depth and the conversion of a pixel code.
fn pixel_kind(code: u32) -> Option<(PixelFormat, usize, Conversion)> {
    match code {
        VOCAB_PIXEL_RGB => Some((PixelFormat::Rgb8, 3, Conversion::Copy)),
        VOCAB_PIXEL_MONO => Some((PixelFormat::Mono8, 1, Conversion::Copy)),
        VOCAB_PIXEL_MONO_FLOAT => Some((PixelFormat::Float32, 4, Conversion::Copy)),
        VOCAB_PIXEL_BGR => Some((PixelFormat::Rgb8, 3, Conversion::Bgr)),
        VOCAB_PIXEL_RGBA => Some((PixelFormat::Rgb8, 4, Conversion::Rgba)),
        VOCAB_PIXEL_BGRA => Some((PixelFormat::Rgb8, 4, Conversion::Bgra)),
        _ => None,
    }
}

/// The characters of a vocab code, for messages (non-printable bytes escaped).
fn vocab_text(code: u32) -> String {
    code.to_le_bytes()
        .into_iter()
        .take_while(|&b| b != 0)
        .flat_map(std::ascii::escape_default)
        .map(char::from)
        .collect()
}

/// True when the bytes start like an image header (a list of 4 items starting
/// with the vocab `[mat]`).
pub fn looks_like_image(bytes: &[u8]) -> bool {
    let mut r = Fields(bytes);
    [tags::LIST as u32, 4, tags::VOCAB32 as u32, VOCAB_MAT]
        .iter()
        .all(|&want| r.u32() == Some(want))
}

/// Reads consecutive little-endian `u32`s.
struct Fields<'a>(&'a [u8]);

impl Fields<'_> {
    fn u32(&mut self) -> Option<u32> {
        let (head, rest) = self.0.split_first_chunk::<4>()?;
        self.0 = rest;
        Some(u32::from_le_bytes(*head))
    }
}

/// `n` rounded up to a multiple of `quantum` (which is not 0), if it fits.
fn padded(n: usize, quantum: usize) -> Option<usize> {
    n.checked_next_multiple_of(quantum)
}

/// The 60-byte header of a `width` x `height` image of `format` whose rows are padded to a
/// multiple of `quantum`; returns the padded row length (the stride YARP reads rows at).
/// `version` chooses the form of the quantum slot (YARP 3: `quantum | 1 << 16`, i.e.
/// `topIsLow` set; YARP 4: `quantum`). `header` is cleared first.
///
/// # Errors
///
/// [`WireError::BadImage`] when `quantum` is 0 or above [`MAX_QUANTUM`], or the image is
/// too large for YARP's 32-bit sizes.
pub fn encode_image_header(
    format: PixelFormat,
    width: u32,
    height: u32,
    quantum: u32,
    version: YarpVersion,
    header: &mut Vec<u8>,
) -> Result<usize, WireError> {
    header.clear();
    if quantum == 0 || quantum > MAX_QUANTUM {
        return Err(WireError::BadImage(format!(
            "quantum {quantum} is not in 1..={MAX_QUANTUM}"
        )));
    }
    let too_large = || WireError::BadImage(format!("a {width}x{height} image is too large"));
    let depth = format.bytes_per_pixel();
    let width_i = i32::try_from(width).map_err(|_| too_large())?;
    let height_i = i32::try_from(height).map_err(|_| too_large())?;
    let h = usize::try_from(height).map_err(|_| too_large())?;
    let packed = usize::try_from(width)
        .ok()
        .and_then(|w| w.checked_mul(depth))
        .ok_or_else(too_large)?;
    let stride = padded(packed, quantum as usize).ok_or_else(too_large)?;
    let img_size = stride.checked_mul(h).ok_or_else(too_large)?;
    let img_size_i = i32::try_from(img_size).map_err(|_| too_large())?;
    let quantum_slot = match version {
        YarpVersion::V3 => quantum | (1 << 16),
        YarpVersion::V4 => quantum,
    };
    let fields: [u32; 15] = [
        tags::LIST as u32,
        4,
        tags::VOCAB32 as u32,
        VOCAB_MAT,
        tags::VOCAB32 as u32,
        pixel_code(format),
        (tags::LIST + tags::INT32) as u32,
        5,
        depth as u32,
        img_size_i as u32,
        quantum_slot,
        width_i as u32,
        height_i as u32,
        tags::BLOB as u32,
        img_size_i as u32,
    ];
    header.reserve(IMAGE_HEADER_LEN);
    for f in fields {
        header.extend_from_slice(&f.to_le_bytes());
    }
    Ok(stride)
}

/// Header + padded pixels of one image, ready to be sent as two blocks.
///
/// `rows` holds `height` rows, `row_bytes` apart, each starting with `width *
/// format.bytes_per_pixel()` pixel bytes (the last row may end right after
/// its pixels). `header` receives the 60-byte header ([`encode_image_header`]) and
/// `pixels` the rows, each padded with zeros to a multiple of `quantum`; both are cleared
/// first. Rows already `row_bytes` = the stride apart need no copy: send `rows` as the
/// pixel block after [`encode_image_header`] instead.
///
/// # Errors
///
/// As [`encode_image_header`], and [`WireError::BadImage`] when `row_bytes` is shorter
/// than a row of pixels or `rows` is too short.
#[allow(clippy::too_many_arguments)]
pub fn encode_image(
    format: PixelFormat,
    width: u32,
    height: u32,
    rows: &[u8],
    row_bytes: usize,
    quantum: u32,
    version: YarpVersion,
    header: &mut Vec<u8>,
    pixels: &mut Vec<u8>,
) -> Result<(), WireError> {
    pixels.clear();
    let stride = encode_image_header(format, width, height, quantum, version, header)?;
    let depth = format.bytes_per_pixel();
    // Both fit in usize: the header was encoded.
    let (packed, h) = (width as usize * depth, height as usize);
    if row_bytes < packed {
        return Err(WireError::BadImage(format!(
            "rows of {row_bytes} bytes are shorter than {width} pixels of {depth} bytes"
        )));
    }
    if h > 0 {
        let needed = (h - 1)
            .checked_mul(row_bytes)
            .and_then(|n| n.checked_add(packed))
            .ok_or_else(|| WireError::BadImage(format!("a {width}x{height} image is too large")))?;
        if rows.len() < needed {
            return Err(WireError::BadImage(format!(
                "{} bytes of rows given, {needed} needed",
                rows.len()
            )));
        }
    }
    pixels.reserve(stride * h);
    if packed > 0 {
        for row in rows.chunks(row_bytes.max(1)).take(h) {
            pixels.extend_from_slice(&row[..packed]);
            pixels.resize(pixels.len() + (stride - packed), 0);
        }
    }
    Ok(())
}

/// Decodes header + pixels given as one contiguous byte slice (header first).
///
/// Bytes after the `imgSize` pixel bytes are ignored.
///
/// # Errors
///
/// [`WireError::Truncated`] when there are fewer than 60 bytes, or fewer pixel
/// bytes than `imgSize`; [`WireError::NotAnImage`] when the fixed fields of the
/// header are wrong; [`WireError::UnsupportedPixel`] for a pixel code other
/// than those listed in the module documentation; [`WireError::BadImage`]
/// when the depth does not match the code, the quantum is 0 or absurd, the
/// sizes are negative, or `imgSize` is smaller than the padded rows.
pub fn decode_image(bytes: &[u8]) -> Result<WireImage, WireError> {
    let layout = parse_header(bytes)?;
    let data = &bytes[IMAGE_HEADER_LEN..];
    layout.check_len(data.len())?;
    Ok(layout.convert(data))
}

/// As [`decode_image`], for a header and a pixel block that arrived apart (as YARP sends
/// them): packed rows of a format iolite stores as is are taken without a copy.
///
/// # Errors
/// As [`decode_image`].
pub fn decode_image_parts(header: &[u8], mut pixels: Vec<u8>) -> Result<WireImage, WireError> {
    let layout = parse_header(header)?;
    layout.check_len(pixels.len())?;
    if matches!(layout.conversion, Conversion::Copy) && layout.stride == layout.row {
        pixels.truncate(layout.needed);
        return Ok(WireImage {
            format: layout.format,
            width: layout.width,
            height: layout.height,
            pixels,
        });
    }
    Ok(layout.convert(&pixels))
}

/// An image whose pixel block can be taken as it comes: a format iolite stores as is, rows
/// without padding, and a block of exactly the pixels (see [`packed_image`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PackedImage {
    /// The pixel format.
    pub format: PixelFormat,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl PackedImage {
    /// The bytes of its pixels.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize * self.format.bytes_per_pixel()
    }

    /// True for an image of no pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What `header` describes when a pixel block of `pixel_len` bytes is the image exactly as
/// iolite stores it (no conversion, no row padding, nothing after the last row); `None`
/// otherwise, or when the header is invalid ([`decode_image_parts`] then says why).
pub fn packed_image(header: &[u8], pixel_len: usize) -> Option<PackedImage> {
    let layout = parse_header(header).ok()?;
    let packed = matches!(layout.conversion, Conversion::Copy)
        && layout.stride == layout.row
        && layout.size == layout.needed
        && pixel_len == layout.needed;
    packed.then_some(PackedImage {
        format: layout.format,
        width: layout.width,
        height: layout.height,
    })
}

/// What a valid image header says.
struct Layout {
    format: PixelFormat,
    conversion: Conversion,
    width: u32,
    height: u32,
    /// Bytes of one row on the wire, without padding.
    row: usize,
    /// Bytes of one row on the wire, with padding.
    stride: usize,
    /// `stride * height`.
    needed: usize,
    /// `imgSize`.
    size: usize,
}

impl Layout {
    fn check_len(&self, len: usize) -> Result<(), WireError> {
        if len < self.size {
            return Err(WireError::Truncated {
                needed: self.size,
                at: IMAGE_HEADER_LEN,
            });
        }
        Ok(())
    }

    fn convert(&self, data: &[u8]) -> WireImage {
        let (row, stride, needed, conversion, format) = (
            self.row,
            self.stride,
            self.needed,
            self.conversion,
            self.format,
        );
        let (w, h) = (self.width as usize, self.height as usize);
        // Bounded by `size`, which the input holds.
        let out_row = w * format.bytes_per_pixel();
        let mut pixels = Vec::with_capacity(out_row * h);
        if row > 0 {
            for src in data[..needed].chunks_exact(stride) {
                let src = &src[..row];
                match conversion {
                    Conversion::Copy => pixels.extend_from_slice(src),
                    Conversion::Bgr => {
                        for p in src.chunks_exact(3) {
                            pixels.extend_from_slice(&[p[2], p[1], p[0]]);
                        }
                    }
                    Conversion::Rgba => {
                        for p in src.chunks_exact(4) {
                            pixels.extend_from_slice(&p[..3]);
                        }
                    }
                    Conversion::Bgra => {
                        for p in src.chunks_exact(4) {
                            pixels.extend_from_slice(&[p[2], p[1], p[0]]);
                        }
                    }
                }
            }
        }
        WireImage {
            format,
            width: self.width,
            height: self.height,
            pixels,
        }
    }
}

fn parse_header(header: &[u8]) -> Result<Layout, WireError> {
    if header.len() < IMAGE_HEADER_LEN {
        return Err(WireError::Truncated {
            needed: IMAGE_HEADER_LEN,
            at: 0,
        });
    }
    let mut f = Fields(&header[..IMAGE_HEADER_LEN]);
    let mut next = || f.u32().unwrap_or(0);
    let fixed = |what: &str, got: u32, want: u32| {
        if got == want {
            Ok(())
        } else {
            Err(WireError::NotAnImage(format!(
                "{what} is {got}, expected {want}"
            )))
        }
    };
    fixed("the list tag", next(), tags::LIST as u32)?;
    fixed("the item count", next(), 4)?;
    fixed("the first item's tag", next(), tags::VOCAB32 as u32)?;
    let mat = next();
    if mat != VOCAB_MAT {
        return Err(WireError::NotAnImage(format!(
            "the first item is [{}], not [mat]",
            vocab_text(mat)
        )));
    }
    fixed("the pixel code's tag", next(), tags::VOCAB32 as u32)?;
    let code = next();
    fixed(
        "the geometry list's tag",
        next(),
        (tags::LIST + tags::INT32) as u32,
    )?;
    fixed("the geometry list's count", next(), 5)?;
    let depth = next();
    let img_size = next();
    let quantum_slot = next();
    let width = next();
    let height = next();
    fixed("the pixel blob's tag", next(), tags::BLOB as u32)?;
    let blob_len = next();

    let (format, wire_depth, conversion) =
        pixel_kind(code).ok_or_else(|| WireError::UnsupportedPixel(vocab_text(code)))?;
    if depth as usize != wire_depth {
        return Err(WireError::BadImage(format!(
            "depth {depth} does not match pixel code [{}] ({wire_depth} bytes)",
            vocab_text(code)
        )));
    }
    // YARP 3: u16 quantum, u16 topIsLow; YARP 4: i32 quantum (< 2^16 here).
    let quantum = quantum_slot & 0xffff;
    if quantum == 0 || quantum > MAX_QUANTUM {
        return Err(WireError::BadImage(format!(
            "quantum {quantum} is not in 1..={MAX_QUANTUM}"
        )));
    }
    for (what, v) in [
        ("image size", img_size),
        ("width", width),
        ("height", height),
    ] {
        if i32::try_from(v).is_err() {
            return Err(WireError::BadImage(format!("negative {what} {}", v as i32)));
        }
    }
    if blob_len != img_size {
        return Err(WireError::BadImage(format!(
            "pixel blob of {blob_len} bytes, image size {img_size}"
        )));
    }
    let bad_size = || {
        WireError::BadImage(format!(
            "image size {img_size} is smaller than {height} rows of {width} pixels of {depth} \
             bytes padded to {quantum}"
        ))
    };
    let (w, h, size) = (width as usize, height as usize, img_size as usize);
    let row = w.checked_mul(wire_depth).ok_or_else(bad_size)?;
    let stride = padded(row, quantum as usize).ok_or_else(bad_size)?;
    let needed = stride.checked_mul(h).ok_or_else(bad_size)?;
    if size < needed {
        return Err(bad_size());
    }
    Ok(Layout {
        format,
        conversion,
        width,
        height,
        row,
        stride,
        needed,
        size,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire_bottle::{Item, decode_bottle};

    /// Header and pixels of the 3x2 rgb image of `traces/data_img_to_r.log`
    /// (YARP 4.0): rows of 9 bytes padded to 16 (quantum 8, garbage padding).
    const TRACE_IMAGE: [u8; 92] = [
        0x00, 0x01, 0x00, 0x00, 0x04, 0x00, 0x00, 0x00, 0x09, 0x00, 0x00, 0x00, 0x6d, 0x61, 0x74,
        0x00, 0x09, 0x00, 0x00, 0x00, 0x72, 0x67, 0x62, 0x00, 0x01, 0x01, 0x00, 0x00, 0x05, 0x00,
        0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x20, 0x00, 0x00, 0x00, 0x08, 0x00, 0x00, 0x00, 0x03,
        0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x0c, 0x00, 0x00, 0x00, 0x20, 0x00, 0x00, 0x00,
        0x00, 0x80, 0xf0, 0x01, 0x81, 0xf0, 0x02, 0x82, 0xf0, 0x2a, 0xcf, 0xda, 0x8b, 0x7f, 0x00,
        0x00, 0x10, 0x80, 0xf1, 0x11, 0x81, 0xf1, 0x12, 0x82, 0xf1, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00,
    ];

    /// The trace image's pixels, packed: pixel (x, y) = (16y + x, 0x80 + x, 0xf0 + y).
    const TRACE_PIXELS: [u8; 18] = [
        0x00, 0x80, 0xf0, 0x01, 0x81, 0xf0, 0x02, 0x82, 0xf0, 0x10, 0x80, 0xf1, 0x11, 0x81, 0xf1,
        0x12, 0x82, 0xf1,
    ];

    fn encode(
        format: PixelFormat,
        width: u32,
        height: u32,
        rows: &[u8],
        quantum: u32,
        version: YarpVersion,
    ) -> Vec<u8> {
        let mut header = Vec::new();
        let mut pixels = Vec::new();
        let row_bytes = width as usize * format.bytes_per_pixel();
        encode_image(
            format,
            width,
            height,
            rows,
            row_bytes,
            quantum,
            version,
            &mut header,
            &mut pixels,
        )
        .unwrap();
        assert_eq!(header.len(), IMAGE_HEADER_LEN);
        header.extend_from_slice(&pixels);
        header
    }

    #[test]
    fn only_packed_images_stored_as_is_can_be_taken_whole() {
        let mut header = Vec::new();
        encode_image_header(PixelFormat::Rgb8, 64, 4, 8, YarpVersion::V3, &mut header).unwrap();
        let packed = packed_image(&header, 64 * 4 * 3).unwrap();
        assert_eq!((packed.width, packed.height, packed.len()), (64, 4, 768));
        assert_eq!(
            packed_image(&header, 64 * 4 * 3 + 1),
            None,
            "a longer block"
        );
        encode_image_header(PixelFormat::Float32, 5, 2, 8, YarpVersion::V4, &mut header).unwrap();
        assert!(
            packed_image(&header, 5 * 2 * 4).is_none(),
            "rows of 20 bytes padded to 24"
        );
        assert!(
            packed_image(&TRACE_IMAGE[..IMAGE_HEADER_LEN], 32).is_none(),
            "padded rows"
        );
        let mut bgr = Vec::new();
        encode_image_header(PixelFormat::Rgb8, 64, 4, 8, YarpVersion::V3, &mut bgr).unwrap();
        bgr[20..24].copy_from_slice(&VOCAB_PIXEL_BGR.to_le_bytes());
        assert!(packed_image(&bgr, 768).is_none(), "BGR is converted");
        assert!(packed_image(b"not an image", 768).is_none());
    }

    #[test]
    fn trace_image_decodes() {
        assert!(looks_like_image(&TRACE_IMAGE));
        let img = decode_image(&TRACE_IMAGE).unwrap();
        assert_eq!(
            img,
            WireImage {
                format: PixelFormat::Rgb8,
                width: 3,
                height: 2,
                pixels: TRACE_PIXELS.to_vec(),
            }
        );
        // The header is a Bottle: [mat] [rgb] (3 32 8 3 2) {pixels}.
        let (items, used) = decode_bottle(&TRACE_IMAGE, YarpVersion::V4).unwrap();
        assert_eq!(used, TRACE_IMAGE.len());
        assert_eq!(items[0], Item::Vocab32(VOCAB_MAT));
        assert_eq!(items[1], Item::Vocab32(VOCAB_PIXEL_RGB));
        assert_eq!(
            items[2],
            Item::List([3, 32, 8, 3, 2].map(Item::Int32).to_vec())
        );
        // Re-encoding gives the same header and the pixels with zero padding.
        let bytes = encode(PixelFormat::Rgb8, 3, 2, &TRACE_PIXELS, 8, YarpVersion::V4);
        assert_eq!(bytes[..IMAGE_HEADER_LEN], TRACE_IMAGE[..IMAGE_HEADER_LEN]);
        assert_eq!(bytes[60..69], TRACE_IMAGE[60..69]);
        assert_eq!(bytes[69..76], [0; 7]);
        assert_eq!(bytes[76..85], TRACE_IMAGE[76..85]);
        assert_eq!(bytes.len(), TRACE_IMAGE.len());
    }

    #[test]
    fn rgb_5x3_padded_both_versions() {
        let rows: Vec<u8> = (0..45).collect();
        for version in [YarpVersion::V3, YarpVersion::V4] {
            let bytes = encode(PixelFormat::Rgb8, 5, 3, &rows, 8, version);
            // 15 bytes a row, padded to 16.
            assert_eq!(bytes.len(), IMAGE_HEADER_LEN + 48);
            let slot = &bytes[40..44];
            match version {
                YarpVersion::V3 => assert_eq!(slot, [8, 0, 1, 0]),
                YarpVersion::V4 => assert_eq!(slot, [8, 0, 0, 0]),
            }
            let img = decode_image(&bytes).unwrap();
            assert_eq!((img.width, img.height), (5, 3));
            assert_eq!(img.pixels, rows);
        }
    }

    #[test]
    fn row_bytes_longer_than_pixels() {
        // 2x2 mono with 4-byte source rows.
        let rows = [1, 2, 99, 99, 3, 4];
        let (mut header, mut pixels) = (Vec::new(), Vec::new());
        encode_image(
            PixelFormat::Mono8,
            2,
            2,
            &rows,
            4,
            1,
            YarpVersion::V4,
            &mut header,
            &mut pixels,
        )
        .unwrap();
        assert_eq!(pixels, [1, 2, 3, 4]);
        header.extend_from_slice(&pixels);
        assert_eq!(decode_image(&header).unwrap().pixels, [1, 2, 3, 4]);
    }

    #[test]
    fn mono_and_mono_float() {
        let mono: Vec<u8> = (0..12).collect();
        let bytes = encode(PixelFormat::Mono8, 3, 4, &mono, 8, YarpVersion::V3);
        assert_eq!(&bytes[20..24], b"mono");
        let img = decode_image(&bytes).unwrap();
        assert_eq!(img.format, PixelFormat::Mono8);
        assert_eq!(img.pixels, mono);

        let floats: Vec<u8> = [0.5f32, -1.0, 2.25, 1e6, 0.0, 3.5]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        for version in [YarpVersion::V3, YarpVersion::V4] {
            let bytes = encode(PixelFormat::Float32, 3, 2, &floats, 8, version);
            assert_eq!(&bytes[20..24], b"dec\0");
            assert_eq!(&bytes[32..36], &4i32.to_le_bytes());
            // 12 bytes a row, padded to 16.
            assert_eq!(&bytes[36..40], &32i32.to_le_bytes());
            let img = decode_image(&bytes).unwrap();
            assert_eq!(img.format, PixelFormat::Float32);
            assert_eq!(img.pixels, floats);
        }
    }

    #[test]
    fn bgr_and_rgba_convert_to_rgb() {
        let mut bgr = TRACE_IMAGE;
        bgr[20..24].copy_from_slice(b"bgr\0");
        let img = decode_image(&bgr).unwrap();
        let swapped: Vec<u8> = TRACE_PIXELS
            .chunks(3)
            .flat_map(|p| [p[2], p[1], p[0]])
            .collect();
        assert_eq!(img.pixels, swapped);

        // 2x1 rgba, quantum 8: 8 bytes a row, no padding.
        let mut rgba = encode(
            PixelFormat::Mono8,
            8,
            1,
            &[1, 2, 3, 255, 4, 5, 6, 255],
            8,
            YarpVersion::V4,
        );
        rgba[20..24].copy_from_slice(b"rgba");
        rgba[32..36].copy_from_slice(&4i32.to_le_bytes());
        rgba[44..48].copy_from_slice(&2i32.to_le_bytes());
        let img = decode_image(&rgba).unwrap();
        assert_eq!((img.format, img.width), (PixelFormat::Rgb8, 2));
        assert_eq!(img.pixels, [1, 2, 3, 4, 5, 6]);
        rgba[20..24].copy_from_slice(b"bgra");
        assert_eq!(decode_image(&rgba).unwrap().pixels, [3, 2, 1, 6, 5, 4]);
    }

    /// The trace with the `i32` header field `index` (0..15) replaced.
    fn with_field(index: usize, value: u32) -> Vec<u8> {
        let mut b = TRACE_IMAGE.to_vec();
        b[4 * index..4 * index + 4].copy_from_slice(&value.to_le_bytes());
        b
    }

    #[test]
    fn inconsistent_headers_are_errors() {
        let not_image = [
            with_field(0, 257),
            with_field(1, 5),
            with_field(3, vocab(b"mad")),
            with_field(6, 256),
            with_field(13, 4),
        ];
        for b in &not_image {
            assert!(decode_image(b).is_err());
        }
        assert!(matches!(
            decode_image(&with_field(3, vocab(b"mad"))),
            Err(WireError::NotAnImage(_))
        ));
        assert!(!looks_like_image(&with_field(3, vocab(b"mad"))));
        assert_eq!(
            decode_image(&with_field(5, vocab(b"yuva"))),
            Err(WireError::UnsupportedPixel("yuva".into()))
        );
        for (index, value) in [
            (8, 1),            // depth does not match rgb
            (8, 0xffff_ffff),  // depth -1
            (9, 16),           // image size smaller than 2 padded rows
            (14, 16),          // blob length differs from the image size
            (10, 0),           // quantum 0
            (10, 5000),        // absurd quantum
            (10, 0x0001_0000), // YARP 3 form with quantum 0
            (11, 6),           // width 6: rows of 18 bytes padded to 24
            (12, 0x8000_0000), // negative height
            (11, 0x7fff_ffff), // huge width
        ] {
            let r = decode_image(&with_field(index, value));
            assert!(
                matches!(r, Err(WireError::BadImage(_))),
                "field {index} = {value:#x}: {r:?}"
            );
        }
        // A larger image size than the pixels sent.
        let mut b = with_field(9, 48);
        b[56..60].copy_from_slice(&48u32.to_le_bytes());
        assert!(matches!(decode_image(&b), Err(WireError::Truncated { .. })));
        // The YARP 3 quantum slot decodes like the YARP 4 one.
        assert_eq!(
            decode_image(&with_field(10, 8 | 1 << 16)).unwrap().pixels,
            TRACE_PIXELS
        );
    }

    #[test]
    fn encode_errors() {
        let (mut h, mut p) = (Vec::new(), Vec::new());
        let mut enc = |w, ht, rows: &[u8], row_bytes, q| {
            encode_image(
                PixelFormat::Rgb8,
                w,
                ht,
                rows,
                row_bytes,
                q,
                YarpVersion::V3,
                &mut h,
                &mut p,
            )
        };
        assert!(enc(2, 2, &[0; 12], 6, 0).is_err());
        assert!(enc(2, 2, &[0; 12], 6, MAX_QUANTUM + 1).is_err());
        assert!(enc(2, 2, &[0; 11], 6, 8).is_err());
        assert!(enc(2, 2, &[0; 12], 5, 8).is_err());
        assert!(enc(u32::MAX, 2, &[0; 12], 6, 8).is_err());
        assert!(enc(40_000, 40_000, &[0; 12], 120_000, 8).is_err());
        assert!(enc(0, 0, &[], 0, 8).is_ok());
    }

    #[test]
    fn every_truncation_is_an_error() {
        for n in 0..TRACE_IMAGE.len() {
            assert!(decode_image(&TRACE_IMAGE[..n]).is_err(), "{n} bytes");
        }
    }

    #[test]
    fn random_headers_never_panic() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        for _ in 0..50_000 {
            let mut b = TRACE_IMAGE.to_vec();
            for _ in 0..1 + next() % 3 {
                let field = (next() % 15) as usize;
                let value = match next() % 4 {
                    0 => next(),
                    1 => next() % 64,
                    2 => u32::MAX - next() % 4,
                    _ => 1 << (next() % 32),
                };
                b[4 * field..4 * field + 4].copy_from_slice(&value.to_le_bytes());
            }
            let cut = (next() as usize) % (b.len() + 1);
            let _ = decode_image(&b[..cut]);
            let _ = decode_image(&b);
            let _ = looks_like_image(&b[..cut]);
        }
    }
}
