//! The bytes a message is sent as over zenoh: the iolite header as it lies in shared memory
//! (envelope included, so sequence and capture time cross unchanged) and the payload, raw or
//! with its images compressed.
//!
//! | offset | field |
//! |---|---|
//! | 0 | `IOLZ` |
//! | 4 | format version, 1 |
//! | 5 | message kind: 0 image, 1 stereo, 2 cloud, 3 joints, 4 blobs, 5 bottle |
//! | 6 | codec: 0 raw, 1 PNG, 2 JPEG |
//! | 7 | 0 |
//! | 8 | header length `h`, u32 little-endian |
//! | 12 | payload length once decoded, u32 little-endian |
//! | 16 | the header, `h` bytes (the `#[repr(C)]` layout of `iolite_ports::message`) |
//! | 16 + h | raw: the payload bytes; PNG or JPEG: per image (one, or left then right of a stereo frame) a u32 length and the encoded file |
//!
//! Only 8-bit images (rgb8, mono8) are compressed; a float image, a cloud or a Bottle is
//! always sent raw whatever the port's setting.

use std::borrow::Cow;

use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder, ImageFormat};
use iolite_ports::{
    ImageHeader, ImageInfo, Message, MessageKind, PixelFormat, Publisher, StereoHeader,
};

/// The first bytes of every frame.
pub const MAGIC: [u8; 4] = *b"IOLZ";
/// The frame format's version.
pub const VERSION: u8 = 1;
const PREFIX: usize = 16;

/// How a port's images are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// Raw bytes.
    None,
    /// PNG, lossless.
    Png,
    /// JPEG at this quality (1-100).
    Jpeg(u8),
}

impl Compression {
    /// Parses `none`, `png` (or `lossless`), `jpeg` (quality 90) or `jpeg:Q`.
    ///
    /// # Errors
    /// What is wrong with `text`.
    pub fn parse(text: &str) -> Result<Self, String> {
        match text {
            "" | "none" => Ok(Self::None),
            "png" | "lossless" => Ok(Self::Png),
            "jpeg" => Ok(Self::Jpeg(90)),
            _ => match text.strip_prefix("jpeg:").map(str::parse::<u8>) {
                Some(Ok(q)) if (1..=100).contains(&q) => Ok(Self::Jpeg(q)),
                _ => Err(format!(
                    "compression {text:?}: use none, png (lossless), jpeg or jpeg:QUALITY (1-100)"
                )),
            },
        }
    }

    fn code(self) -> u8 {
        match self {
            Self::None => 0,
            Self::Png => 1,
            Self::Jpeg(_) => 2,
        }
    }
}

/// A frame that cannot be encoded or decoded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WireError {
    /// Not an iolite frame, or one cut short.
    #[error("not an iolite zenoh frame: {0}")]
    Malformed(String),
    /// An image failed to encode or decode.
    #[error("image codec: {0}")]
    Codec(String),
    /// The local port refused the message.
    #[error(transparent)]
    Port(#[from] iolite_ports::PortError),
}

fn kind_code(kind: MessageKind) -> u8 {
    MessageKind::ALL
        .iter()
        .position(|k| *k == kind)
        .map_or(u8::MAX, |i| i as u8)
}

/// The images inside a message's payload that can be compressed, as (offset, info) pairs;
/// empty when any of them cannot.
fn images(kind: MessageKind, header: &[u8], payload_len: usize) -> Vec<(usize, ImageInfo)> {
    let infos = match kind {
        MessageKind::Image if header.len() == size_of::<ImageHeader>() => {
            vec![bytemuck::pod_read_unaligned::<ImageHeader>(header).info()]
        }
        MessageKind::Stereo if header.len() == size_of::<StereoHeader>() => {
            let h = bytemuck::pod_read_unaligned::<StereoHeader>(header);
            vec![h.left, h.right]
        }
        _ => return Vec::new(),
    };
    let mut offset = 0;
    let mut out = Vec::new();
    for info in infos {
        let packed = match info.pixel_format() {
            Some(f @ (PixelFormat::Rgb8 | PixelFormat::Mono8)) => {
                info.row_bytes as usize == info.width as usize * f.bytes_per_pixel()
            }
            _ => false,
        };
        if !packed || info.width == 0 || info.height == 0 {
            return Vec::new();
        }
        out.push((offset, info));
        offset += info.byte_len();
    }
    if offset == payload_len {
        out
    } else {
        Vec::new()
    }
}

fn color_type(info: &ImageInfo) -> ExtendedColorType {
    if info.pixel_format() == Some(PixelFormat::Rgb8) {
        ExtendedColorType::Rgb8
    } else {
        ExtendedColorType::L8
    }
}

/// Writes the frame of one message into `out` (cleared first); returns the codec used,
/// which is [`Compression::None`] for what cannot be compressed.
///
/// # Errors
/// [`WireError::Codec`] when an image fails to encode.
pub fn encode<M: Message>(
    header: &M::Header,
    payload: &[M::Element],
    compression: Compression,
    out: &mut Vec<u8>,
) -> Result<Compression, WireError> {
    let header_bytes = bytemuck::bytes_of(header);
    let payload_bytes: &[u8] = bytemuck::cast_slice(payload);
    let parts = match compression {
        Compression::None => Vec::new(),
        _ => images(M::KIND, header_bytes, payload_bytes.len()),
    };
    let codec = if parts.is_empty() {
        Compression::None
    } else {
        compression
    };
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&[VERSION, kind_code(M::KIND), codec.code(), 0]);
    out.extend_from_slice(&(header_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(&(payload_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(header_bytes);
    if codec == Compression::None {
        out.extend_from_slice(payload_bytes);
        return Ok(codec);
    }
    let mut file = Vec::new();
    for (offset, info) in parts {
        let pixels = &payload_bytes[offset..offset + info.byte_len()];
        file.clear();
        let written = match codec {
            Compression::Png => {
                PngEncoder::new_with_quality(&mut file, CompressionType::Fast, FilterType::Sub)
                    .write_image(pixels, info.width, info.height, color_type(&info))
            }
            Compression::Jpeg(q) => JpegEncoder::new_with_quality(&mut file, q).write_image(
                pixels,
                info.width,
                info.height,
                color_type(&info),
            ),
            Compression::None => Ok(()),
        };
        written.map_err(|e| WireError::Codec(e.to_string()))?;
        out.extend_from_slice(&(file.len() as u32).to_le_bytes());
        out.extend_from_slice(&file);
    }
    Ok(codec)
}

/// A frame read back: the message kind, its header bytes and its payload bytes.
#[derive(Debug)]
pub struct Decoded<'a> {
    /// The message kind.
    pub kind: MessageKind,
    /// The header, as it lies in shared memory.
    pub header: &'a [u8],
    /// The payload (borrowed from the frame when it was sent raw).
    pub payload: Cow<'a, [u8]>,
}

fn u32_at(bytes: &[u8], at: usize) -> Result<usize, WireError> {
    bytes
        .get(at..at + 4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
        .ok_or_else(|| WireError::Malformed(format!("cut short at byte {at}")))
}

/// The message kind of a frame and the length of its decoded payload in bytes, from its
/// prefix alone (nothing is decompressed).
///
/// # Errors
/// [`WireError::Malformed`] for bytes that are not a frame of this version or of a known
/// kind.
pub fn peek(bytes: &[u8]) -> Result<(MessageKind, usize), WireError> {
    if bytes.len() < PREFIX || bytes[..4] != MAGIC {
        return Err(WireError::Malformed("no IOLZ prefix".into()));
    }
    if bytes[4] != VERSION {
        return Err(WireError::Malformed(format!(
            "format version {} (this bridge reads {VERSION})",
            bytes[4]
        )));
    }
    let kind = MessageKind::ALL
        .get(bytes[5] as usize)
        .copied()
        .ok_or_else(|| WireError::Malformed(format!("unknown message kind {}", bytes[5])))?;
    Ok((kind, u32_at(bytes, 12)?))
}

/// Reads a frame, decompressing its images.
///
/// # Errors
/// [`WireError::Malformed`] for bytes that are not a frame of this version, or whose
/// lengths do not add up; [`WireError::Codec`] for an image that does not decode to the size
/// its header gives.
pub fn decode(bytes: &[u8]) -> Result<Decoded<'_>, WireError> {
    let (kind, payload_len) = peek(bytes)?;
    let header_len = u32_at(bytes, 8)?;
    let header = bytes
        .get(PREFIX..PREFIX + header_len)
        .ok_or_else(|| WireError::Malformed("header cut short".into()))?;
    let body = &bytes[PREFIX + header_len..];
    let payload = match bytes[6] {
        0 if body.len() == payload_len => Cow::Borrowed(body),
        0 => {
            return Err(WireError::Malformed(format!(
                "{} payload bytes, the header says {payload_len}",
                body.len()
            )));
        }
        code @ (1 | 2) => {
            let format = if code == 1 {
                ImageFormat::Png
            } else {
                ImageFormat::Jpeg
            };
            let mut pixels = Vec::with_capacity(payload_len);
            let mut at = 0;
            for (_, info) in images(kind, header, payload_len) {
                let len = u32_at(body, at)?;
                let file = body
                    .get(at + 4..at + 4 + len)
                    .ok_or_else(|| WireError::Malformed("image cut short".into()))?;
                at += 4 + len;
                let image = image::load_from_memory_with_format(file, format)
                    .map_err(|e| WireError::Codec(e.to_string()))?;
                let (w, h) = (image.width(), image.height());
                let bytes = if info.pixel_format() == Some(PixelFormat::Rgb8) {
                    image.into_rgb8().into_raw()
                } else {
                    image.into_luma8().into_raw()
                };
                if (w, h) != (info.width, info.height) || bytes.len() != info.byte_len() {
                    return Err(WireError::Codec(format!(
                        "a {w}x{h} image where the header gives {}x{}",
                        info.width, info.height
                    )));
                }
                pixels.extend_from_slice(&bytes);
            }
            if pixels.len() != payload_len {
                return Err(WireError::Malformed(format!(
                    "{} decoded bytes, the header says {payload_len}",
                    pixels.len()
                )));
            }
            Cow::Owned(pixels)
        }
        other => return Err(WireError::Malformed(format!("unknown codec {other}"))),
    };
    Ok(Decoded {
        kind,
        header,
        payload,
    })
}

/// Publishes a decoded frame on `publisher`, its envelope unchanged.
///
/// # Errors
/// [`WireError::Malformed`] when the frame is of another kind or its sizes do not fit the
/// kind's header and elements; the port's error when it refuses the message.
pub fn publish<M: Message>(publisher: &Publisher<M>, frame: &Decoded<'_>) -> Result<(), WireError> {
    if frame.kind != M::KIND {
        return Err(WireError::Malformed(format!(
            "a {} message on a {} port",
            frame.kind.name(),
            M::KIND.name()
        )));
    }
    if frame.header.len() != size_of::<M::Header>()
        || !frame.payload.len().is_multiple_of(size_of::<M::Element>())
    {
        return Err(WireError::Malformed(format!(
            "{} header bytes and {} payload bytes do not fit a {} message",
            frame.header.len(),
            frame.payload.len(),
            M::KIND.name()
        )));
    }
    let header: M::Header = bytemuck::pod_read_unaligned(frame.header);
    let elements: Cow<'_, [M::Element]> = match bytemuck::try_cast_slice(&frame.payload) {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(bytemuck::pod_collect_to_vec(&frame.payload)),
    };
    let mut loan = publisher
        .loan_uninit(elements.len())?
        .write_from_slice(&elements);
    *loan.header_mut() = header;
    loan.set_envelope(M::envelope(&header));
    loan.send()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use iolite_ports::{BottleHeader, BottleText, Envelope, Image, Stereo};

    fn picture(w: u32, h: u32) -> Vec<u8> {
        (0..w * h * 3)
            .map(|i| {
                let (x, y) = ((i / 3) % w, (i / 3) / w);
                ((x * 4 + y * 2 + (i % 3) * 60) % 256) as u8
            })
            .collect()
    }

    fn image_header(w: u32, h: u32) -> ImageHeader {
        let env = Envelope {
            seq: 41,
            stamp: 1234.5,
        };
        ImageHeader::new(env, ImageInfo::packed(w, h, PixelFormat::Rgb8, env.stamp))
    }

    #[test]
    fn raw_and_png_frames_come_back_bit_for_bit() {
        let header = image_header(64, 48);
        let pixels = picture(64, 48);
        for compression in [Compression::None, Compression::Png] {
            let mut out = Vec::new();
            let used = encode::<Image>(&header, &pixels, compression, &mut out).unwrap();
            assert_eq!(used, compression);
            let back = decode(&out).unwrap();
            assert_eq!(back.kind, MessageKind::Image);
            assert_eq!(back.header, bytemuck::bytes_of(&header));
            assert_eq!(&*back.payload, &pixels[..]);
        }
    }

    #[test]
    fn jpeg_frames_keep_the_envelope_and_stay_close() {
        let env = Envelope {
            seq: 7,
            stamp: 3.25,
        };
        let (w, h) = (80, 60);
        let info = ImageInfo::packed(w, h, PixelFormat::Rgb8, env.stamp);
        let header = StereoHeader {
            envelope: env,
            left: info,
            right: info,
            head: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            ..Default::default()
        };
        let mut pixels = picture(w, h);
        pixels.extend(picture(w, h).iter().map(|p| p / 2));
        let mut out = Vec::new();
        assert_eq!(
            encode::<Stereo>(&header, &pixels, Compression::Jpeg(95), &mut out).unwrap(),
            Compression::Jpeg(95)
        );
        assert!(out.len() < pixels.len() / 2, "{} bytes", out.len());
        let back = decode(&out).unwrap();
        let h2: StereoHeader = bytemuck::pod_read_unaligned(back.header);
        assert_eq!(h2, header);
        let mean_error = back
            .payload
            .iter()
            .zip(&pixels)
            .map(|(a, b)| f64::from(a.abs_diff(*b)))
            .sum::<f64>()
            / pixels.len() as f64;
        assert!(mean_error < 4.0, "mean error {mean_error}");
    }

    #[test]
    fn what_cannot_be_compressed_goes_raw() {
        let header = BottleHeader {
            envelope: Envelope { seq: 1, stamp: 2.0 },
        };
        let mut out = Vec::new();
        let used = encode::<BottleText>(&header, b"(a b)", Compression::Png, &mut out).unwrap();
        assert_eq!(used, Compression::None);
        assert_eq!(&*decode(&out).unwrap().payload, b"(a b)");
    }

    #[test]
    fn bad_frames_are_refused_with_a_reason() {
        let header = image_header(4, 4);
        let mut out = Vec::new();
        encode::<Image>(&header, &picture(4, 4), Compression::None, &mut out).unwrap();
        assert!(decode(b"hello").is_err());
        assert!(decode(&out[..out.len() - 1]).is_err());
        let mut version = out.clone();
        version[4] = 9;
        assert!(
            decode(&version)
                .unwrap_err()
                .to_string()
                .contains("version 9")
        );
        let mut kind = out.clone();
        kind[5] = 200;
        assert!(decode(&kind).is_err());
        assert_eq!(Compression::parse("jpeg:80"), Ok(Compression::Jpeg(80)));
        assert!(Compression::parse("jpeg:0").is_err());
        assert!(Compression::parse("zip").is_err());
    }
}
