//! Messages between YARP's wire forms and iolite's port types.

use iolite_ports::{
    Bottle, BottleText, Cloud, Envelope, Image, ImageHeader, ImageInfo, Joints, MessageKind,
    PixelFormat, Received, Value,
};
use iolite_yarp::{
    Item, YarpVersion, encode_bottle, encode_image, encode_image_header, items_from_bottle,
};

/// The iolite kind a YARP message is republished as: images as [`Image`], Bottles of
/// numbers only (a `yarp::sig::Vector`, a control board's `state:o`) as [`Joints`], any
/// other Bottle as [`BottleText`].
pub fn kind_of(content: &iolite_yarp::Content) -> MessageKind {
    match content {
        iolite_yarp::Content::Image(_) => MessageKind::Image,
        iolite_yarp::Content::Bottle(items) if numbers(items).is_some() => MessageKind::Joints,
        iolite_yarp::Content::Bottle(_) => MessageKind::Bottle,
    }
}

/// The values of a Bottle of numbers only, `None` for an empty one or one holding anything
/// else.
pub fn numbers(items: &[Item]) -> Option<Vec<f64>> {
    let values: Option<Vec<f64>> = items.iter().map(number).collect();
    values.filter(|v| !v.is_empty())
}

/// The value of a numeric item.
fn number(item: &Item) -> Option<f64> {
    match *item {
        Item::Int8(v) => Some(f64::from(v)),
        Item::Int16(v) => Some(f64::from(v)),
        Item::Int32(v) => Some(f64::from(v)),
        Item::Int64(v) => Some(v as f64),
        Item::Float32(v) => Some(f64::from(v)),
        Item::Float64(v) => Some(v),
        _ => None,
    }
}

/// The iolite header of a packed `width` x `height` image of `format`.
pub fn image_header(
    width: u32,
    height: u32,
    format: PixelFormat,
    envelope: Envelope,
) -> ImageHeader {
    ImageHeader::new(
        envelope,
        ImageInfo::packed(width, height, format, envelope.stamp),
    )
}

/// The buffers a YARP output port's messages are encoded into, kept from one message to
/// the next.
#[derive(Debug, Default)]
pub struct WireMessage {
    head: Vec<u8>,
    body: Vec<u8>,
}

impl WireMessage {
    /// The blocks of an iolite image as `yarp::sig::Image` (rows padded to 8 bytes): the
    /// header, then the rows straight from shared memory when they already are padded as
    /// YARP pads them (no copy), else a padded copy.
    ///
    /// # Errors
    /// A message when the header and the payload disagree.
    pub fn image<'a>(
        &'a mut self,
        m: &'a Received<Image>,
        version: YarpVersion,
    ) -> Result<[&'a [u8]; 2], String> {
        let h = m.header();
        let format = PixelFormat::from_code(h.format)
            .ok_or_else(|| format!("unknown pixel format {}", h.format))?;
        let quantum = iolite_yarp::wire_image::DEFAULT_QUANTUM;
        let stride =
            encode_image_header(format, h.width, h.height, quantum, version, &mut self.head)
                .map_err(|e| e.to_string())?;
        let size = stride * h.height as usize;
        if h.row_bytes as usize == stride && m.payload().len() >= size {
            return Ok([&self.head, &m.payload()[..size]]);
        }
        encode_image(
            format,
            h.width,
            h.height,
            m.payload(),
            h.row_bytes as usize,
            quantum,
            version,
            &mut self.head,
            &mut self.body,
        )
        .map_err(|e| e.to_string())?;
        Ok([&self.head, &self.body])
    }

    /// The block of a Bottle.
    pub fn bottle(&mut self, bottle: &Bottle, version: YarpVersion) -> [&[u8]; 1] {
        self.head.clear();
        encode_bottle(&items_from_bottle(bottle), version, &mut self.head);
        [&self.head]
    }
}

/// Joints as a `yarp::sig::Vector` (a Bottle of floats).
pub fn joints_bottle(m: &Received<Joints>) -> Bottle {
    m.payload().iter().map(|&v| Value::Float(v)).collect()
}

/// A Bottle text message's Bottle.
///
/// # Errors
/// A message when the text is not a Bottle.
pub fn text_bottle(m: &Received<BottleText>) -> Result<Bottle, String> {
    let text =
        std::str::from_utf8(m.payload()).map_err(|_| "the Bottle text is not UTF-8".to_owned())?;
    Bottle::parse(text).map_err(|e| format!("{text:?}: {e}"))
}

/// A cloud as a Bottle of `(x y z r g b)` points.
pub fn cloud_bottle(m: &Received<Cloud>) -> Bottle {
    m.payload()
        .iter()
        .map(|p| {
            Value::List(
                [p.x, p.y, p.z]
                    .map(|v| Value::Float(f64::from(v)))
                    .into_iter()
                    .chain([p.r, p.g, p.b].map(|c| Value::Int(i64::from(c))))
                    .collect(),
            )
        })
        .collect()
}
