//! Messages between YARP's wire forms and iolite's port types.

use iolite_ports::{
    Blobs, Bottle, BottleHeader, BottleText, Cloud, Envelope, Image, ImageHeader, ImageInfo,
    Joints, JointsHeader, MessageKind, PixelFormat, Received, Value, blobs_bottle,
};
use iolite_yarp::{Item, WireImage, YarpVersion, encode_bottle, encode_image, items_from_bottle};

/// The iolite kind a YARP message is republished as: images as [`Image`], Bottles of
/// numbers only (a `yarp::sig::Vector`, a control board's `state:o`) as [`Joints`], any
/// other Bottle as [`BottleText`].
pub fn kind_of(content: &iolite_yarp::Content) -> MessageKind {
    match content {
        iolite_yarp::Content::Image(_) => MessageKind::Image,
        iolite_yarp::Content::Bottle(items)
            if !items.is_empty() && items.iter().all(|i| number(i).is_some()) =>
        {
            MessageKind::Joints
        }
        iolite_yarp::Content::Bottle(_) => MessageKind::Bottle,
    }
}

/// The value of a numeric item.
pub fn number(item: &Item) -> Option<f64> {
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

/// The iolite image header of a wire image.
pub fn image_header(image: &WireImage, envelope: Envelope) -> ImageHeader {
    ImageHeader::new(
        envelope,
        ImageInfo::packed(image.width, image.height, image.format, envelope.stamp),
    )
}

/// A message ready for a YARP output port: its payload blocks.
#[derive(Debug, Default)]
pub struct WireMessage {
    /// First block (the Bottle, or the image header).
    pub head: Vec<u8>,
    /// Second block (the image's pixels; empty for Bottles).
    pub body: Vec<u8>,
}

impl WireMessage {
    /// The blocks to send.
    pub fn blocks(&self) -> Vec<&[u8]> {
        if self.body.is_empty() {
            vec![&self.head]
        } else {
            vec![&self.head, &self.body]
        }
    }

    fn bottle(&mut self, bottle: &Bottle, version: YarpVersion) {
        self.head.clear();
        self.body.clear();
        encode_bottle(&items_from_bottle(bottle), version, &mut self.head);
    }
}

/// Encodes an iolite image for YARP (`yarp::sig::Image`, rows padded to 8 bytes).
///
/// # Errors
/// A message when the header and the payload disagree.
pub fn encode_iolite_image(
    m: &Received<Image>,
    version: YarpVersion,
    out: &mut WireMessage,
) -> Result<(), String> {
    let h = m.header();
    let format = PixelFormat::from_code(h.format)
        .ok_or_else(|| format!("unknown pixel format {}", h.format))?;
    encode_image(
        format,
        h.width,
        h.height,
        m.payload(),
        h.row_bytes as usize,
        iolite_yarp::wire_image::DEFAULT_QUANTUM,
        version,
        &mut out.head,
        &mut out.body,
    )
    .map_err(|e| e.to_string())
}

/// Encodes joints as a `yarp::sig::Vector` (a Bottle of float64).
pub fn encode_joints(m: &Received<Joints>, version: YarpVersion, out: &mut WireMessage) {
    let values = m.payload().iter().map(|&v| Value::Float(v));
    out.bottle(&values.fold(Bottle::new(), Bottle::with), version);
}

/// Encodes a Bottle text message.
///
/// # Errors
/// A message when the text is not a Bottle.
pub fn encode_text(
    m: &Received<BottleText>,
    version: YarpVersion,
    out: &mut WireMessage,
) -> Result<(), String> {
    let text =
        std::str::from_utf8(m.payload()).map_err(|_| "the Bottle text is not UTF-8".to_owned())?;
    let bottle = Bottle::parse(text).map_err(|e| format!("{text:?}: {e}"))?;
    out.bottle(&bottle, version);
    Ok(())
}

/// Encodes a blob list in lbpExtract's form `((tlx tly brx bry id) ...)`.
pub fn encode_blobs(m: &Received<Blobs>, version: YarpVersion, out: &mut WireMessage) {
    out.bottle(&blobs_bottle(m.payload()), version);
}

/// Encodes a cloud as a Bottle of `(x y z r g b)` points.
pub fn encode_cloud(m: &Received<Cloud>, version: YarpVersion, out: &mut WireMessage) {
    let points = m.payload().iter().map(|p| {
        Value::List(
            Bottle::new()
                .with(Value::Float(f64::from(p.x)))
                .with(Value::Float(f64::from(p.y)))
                .with(Value::Float(f64::from(p.z)))
                .with(Value::Int(i64::from(p.r)))
                .with(Value::Int(i64::from(p.g)))
                .with(Value::Int(i64::from(p.b))),
        )
    });
    out.bottle(&points.fold(Bottle::new(), Bottle::with), version);
}

/// The Bottle text and envelope header of a Bottle to republish.
pub fn bottle_text(items: &[Item], envelope: Envelope) -> (BottleHeader, String) {
    (
        BottleHeader { envelope },
        iolite_yarp::items_to_bottle(items).to_string(),
    )
}

/// The joints header and values of a numeric Bottle.
pub fn joints(items: &[Item], envelope: Envelope) -> (JointsHeader, Vec<f64>) {
    (
        JointsHeader { envelope },
        items.iter().filter_map(number).collect(),
    )
}
