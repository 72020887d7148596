//! PLY reading: ASCII and binary little-endian, any scalar property types, list properties
//! and other elements skipped; positions from the `vertex` element's `x y z`, colours from
//! `red green blue` (or `r g b`) when present.

use std::io::BufRead;

use nalgebra::Point3;

use super::{Cloud, CloudError};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    /// Decodes a little-endian value from the start of `b` (at least `size` bytes).
    fn decode(self, b: &[u8]) -> f64 {
        match self {
            Scalar::I8 => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum Property {
    Scalar { name: String, kind: Scalar },
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Ascii,
    BinaryLittleEndian,
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    lines: usize,
}

fn header_error(line: usize, reason: impl Into<String>) -> CloudError {
    CloudError::PlyHeader {
        line,
        reason: reason.into(),
    }
}

fn read_header(reader: &mut impl BufRead) -> Result<Header, CloudError> {
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut line = String::new();
    let mut number = 0;
    loop {
        line.clear();
        number += 1;
        if reader.read_line(&mut line)? == 0 {
            return Err(header_error(number, "the file ends before end_header"));
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["ply"] if number == 1 => {}
            _ if number == 1 => return Err(header_error(1, "not a PLY file")),
            ["format", "ascii", _] => format = Some(Format::Ascii),
            ["format", "binary_little_endian", _] => format = Some(Format::BinaryLittleEndian),
            ["format", other, ..] => {
                return Err(header_error(number, format!("unsupported format {other}")));
            }
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["element", name, count] => {
                let count = count
                    .parse()
                    .map_err(|_| header_error(number, "bad element count"))?;
                elements.push(Element {
                    name: (*name).to_owned(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", "list", count, item, _] => {
                let (Some(count), Some(item)) = (Scalar::parse(count), Scalar::parse(item)) else {
                    return Err(header_error(number, "unknown list property type"));
                };
                let element = elements
                    .last_mut()
                    .ok_or_else(|| header_error(number, "property before element"))?;
                element.properties.push(Property::List { count, item });
            }
            ["property", kind, name] => {
                let kind = Scalar::parse(kind)
                    .ok_or_else(|| header_error(number, format!("unknown property type {kind}")))?;
                let element = elements
                    .last_mut()
                    .ok_or_else(|| header_error(number, "property before element"))?;
                element.properties.push(Property::Scalar {
                    name: (*name).to_owned(),
                    kind,
                });
            }
            ["end_header"] => break,
            _ => {
                return Err(header_error(
                    number,
                    format!("unexpected '{}'", line.trim()),
                ));
            }
        }
    }
    let format = format.ok_or_else(|| header_error(number, "no format line"))?;
    Ok(Header {
        format,
        elements,
        lines: number,
    })
}

/// Where the vertex element keeps the values read out.
struct VertexLayout {
    xyz: [usize; 3],
    rgb: Option<[usize; 3]>,
}

fn vertex_layout(element: &Element, line: usize) -> Result<VertexLayout, CloudError> {
    let find = |names: &[&str]| {
        element.properties.iter().position(
            |p| matches!(p, Property::Scalar { name, .. } if names.contains(&name.as_str())),
        )
    };
    let (Some(x), Some(y), Some(z)) = (find(&["x"]), find(&["y"]), find(&["z"])) else {
        return Err(header_error(line, "the vertex element has no x y z"));
    };
    let rgb = match (
        find(&["red", "r"]),
        find(&["green", "g"]),
        find(&["blue", "b"]),
    ) {
        (Some(r), Some(g), Some(b)) => Some([r, g, b]),
        _ => None,
    };
    Ok(VertexLayout {
        xyz: [x, y, z],
        rgb,
    })
}

/// A source of property values, row by row.
trait Values {
    /// The next value of type `kind`; `None` at the end of the data.
    fn next(&mut self, kind: Scalar) -> Result<Option<f64>, String>;
}

struct Binary<'a> {
    bytes: &'a [u8],
}

impl Values for Binary<'_> {
    fn next(&mut self, kind: Scalar) -> Result<Option<f64>, String> {
        if self.bytes.len() < kind.size() {
            return Ok(None);
        }
        let v = kind.decode(self.bytes);
        self.bytes = &self.bytes[kind.size()..];
        Ok(Some(v))
    }
}

struct Ascii<'a> {
    tokens: std::str::SplitWhitespace<'a>,
}

impl Values for Ascii<'_> {
    fn next(&mut self, _kind: Scalar) -> Result<Option<f64>, String> {
        match self.tokens.next() {
            None => Ok(None),
            Some(t) => t
                .parse()
                .map(Some)
                .map_err(|_| format!("'{t}' is not a number")),
        }
    }
}

fn read_elements(header: &Header, values: &mut impl Values) -> Result<Cloud, CloudError> {
    let line = header.lines + 1;
    let vertex = header
        .elements
        .iter()
        .find(|e| e.name == "vertex")
        .ok_or_else(|| header_error(line, "no vertex element"))?;
    let layout = vertex_layout(vertex, line)?;
    let mut cloud = Cloud {
        points: Vec::with_capacity(vertex.count),
        colours: layout.rgb.map(|_| Vec::with_capacity(vertex.count)),
    };
    let mut row_values = Vec::new();
    for element in &header.elements {
        let is_vertex = element.name == "vertex";
        for row in 0..element.count {
            let fail = |reason: String| CloudError::PlyData {
                element: element.name.clone(),
                row,
                reason,
            };
            let mut take = |kind| {
                values
                    .next(kind)
                    .map_err(fail)?
                    .ok_or_else(|| fail("the data ends early".into()))
            };
            row_values.clear();
            for property in &element.properties {
                match property {
                    Property::Scalar { kind, .. } => row_values.push(take(*kind)?),
                    Property::List { count, item } => {
                        let n = take(*count)?;
                        for _ in 0..n as usize {
                            take(*item)?;
                        }
                        row_values.push(n);
                    }
                }
            }
            if is_vertex {
                let [x, y, z] = layout.xyz.map(|i| row_values[i]);
                cloud.points.push(Point3::new(x, y, z));
                if let (Some(rgb), Some(colours)) = (layout.rgb, cloud.colours.as_mut()) {
                    colours.push(rgb.map(|i| row_values[i].clamp(0.0, 255.0).round() as u8));
                }
            }
        }
    }
    Ok(cloud)
}

/// Reads a PLY cloud (ASCII or binary little-endian) from its `vertex` element.
///
/// # Errors
/// [`CloudError::PlyHeader`] for a malformed or unsupported header (big-endian data
/// included), [`CloudError::PlyData`] for data that ends early or is not numeric, or the
/// reader's I/O error.
pub fn read_ply(mut reader: impl BufRead) -> Result<Cloud, CloudError> {
    let header = read_header(&mut reader)?;
    match header.format {
        Format::BinaryLittleEndian => {
            let mut bytes = Vec::new();
            reader.read_to_end(&mut bytes)?;
            read_elements(&header, &mut Binary { bytes: &bytes })
        }
        Format::Ascii => {
            let mut text = String::new();
            reader.read_to_string(&mut text)?;
            read_elements(
                &header,
                &mut Ascii {
                    tokens: text.split_whitespace(),
                },
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_with_faces_and_double_coordinates() {
        let text = "ply\nformat ascii 1.0\ncomment x\nelement vertex 2\nproperty double x\n\
                    property double y\nproperty double z\nproperty uchar red\nproperty uchar green\n\
                    property uchar blue\nelement face 1\nproperty list uchar int vertex_indices\n\
                    end_header\n0.5 -1 2 10 20 30\n1 2 3 4 5 6\n3 0 1 1\n";
        let cloud = read_ply(text.as_bytes()).unwrap();
        assert_eq!(
            cloud.points,
            vec![Point3::new(0.5, -1.0, 2.0), Point3::new(1.0, 2.0, 3.0)]
        );
        assert_eq!(cloud.colours, Some(vec![[10, 20, 30], [4, 5, 6]]));
    }

    #[test]
    fn binary_after_a_list_element() {
        let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement face 1\n\
            property list uchar int vertex_indices\nelement vertex 1\nproperty float x\n\
            property float y\nproperty float z\nend_header\n"
            .to_vec();
        bytes.push(2);
        bytes.extend_from_slice(&7i32.to_le_bytes());
        bytes.extend_from_slice(&8i32.to_le_bytes());
        for v in [1.5f32, -2.0, 0.25] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let cloud = read_ply(bytes.as_slice()).unwrap();
        assert_eq!(cloud.points, vec![Point3::new(1.5, -2.0, 0.25)]);
        assert_eq!(cloud.colours, None);
    }

    #[test]
    fn errors() {
        let big = "ply\nformat binary_big_endian 1.0\nend_header\n";
        assert!(matches!(
            read_ply(big.as_bytes()),
            Err(CloudError::PlyHeader { line: 2, .. })
        ));
        let no_xyz = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n";
        assert!(matches!(
            read_ply(no_xyz.as_bytes()),
            Err(CloudError::PlyHeader { line: 6, .. })
        ));
        let short = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
                     property float z\nend_header\n1 2 3\n4 5\n";
        let e = read_ply(short.as_bytes()).unwrap_err();
        assert!(matches!(e, CloudError::PlyData { row: 1, .. }), "{e}");
        let bad = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
                   property float z\nend_header\n1 2 zz\n";
        assert!(matches!(
            read_ply(bad.as_bytes()),
            Err(CloudError::PlyData { row: 0, .. })
        ));
    }
}
