//! The yarpdatadumper / yarpdataplayer folder format: reading, writing and stamp pairing.
//!
//! A recording is a root folder whose sub-folders (at any depth) are *parts*, one per
//! recorded port. A part folder holds:
//!
//! - `info.log`: `Type: Bottle;` (or `Image;`, `Image:png;`, `Image:jpg;`, `Depth;`,
//!   `DepthCompressed;`, or iolite's `PointCloud:ply;`), `Stamp: tx;` (or `rx;`, `tx+rx;`), then
//!   `[<time>] /source/port [connected]` / `[disconnected]` lines — see [`Info`];
//! - `data.log`: one line per message, `<seq> <stamp> <payload>` (two stamps for
//!   `tx+rx`), the payload being the Bottle in YARP text form or, for images, a file name
//!   and pixel code such as `00000042.ppm [rgb]` — see [`Entry`];
//! - for images, the frame files named in `data.log`: binary PPM (colour) and PGM (mono),
//!   or PNG — see [`Frame`]; for point clouds, binary PLY files ([`write_ply`]).
//!
//! A part is named by its folder's path relative to the root, components joined with `_`
//! (`session/cam/left` under root `session` is part `cam_left`).
//!
//! Reading: [`Recording::open`] finds and loads every part; [`Part::load_image`] decodes a
//! frame. Writing: [`RecordingWriter`] creates a new root and its parts; [`PartWriter`]
//! appends messages, each one flushed before the call returns. Pairing: [`nearest`] and
//! [`latest_at_or_before`] find messages by time stamp. Beside recordings, results are
//! written as [`FloatImage`] (PFM disparity maps) and [`write_ply`] (point clouds).
//!
//! ```
//! use iolite_recording::{
//!     Frame, ImageFileFormat, PartKind, PixelFormat, Recording, RecordingWriter, nearest,
//! };
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let tmp = tempfile::tempdir()?;
//! let root = tmp.path().join("session");
//!
//! // Write a recording with a Bottle part and an image part.
//! let recording = RecordingWriter::create(&root)?;
//! let mut head = recording.create_part("head", "/icub/head/state:o", PartKind::Bottle)?;
//! head.write_bottle(0, 1700000000.0, "0.0 1.5 -3.25")?;
//! head.write_bottle(1, 1700000000.01, "0.1 1.5 -3.25")?;
//! head.finish()?;
//!
//! let ppm = PartKind::Image { format: ImageFileFormat::Ppm };
//! let mut left = recording.create_part("cam/left", "/icub/cam/left", ppm)?;
//! let frame = Frame::new(2, 1, PixelFormat::Rgb8, vec![255, 0, 0, 0, 0, 255])?;
//! left.write_image(0, 1700000000.004, &frame)?;
//! left.finish()?;
//!
//! // Read it back.
//! let recording = Recording::open(&root)?;
//! let names: Vec<&str> = recording.names().collect();
//! assert_eq!(names, ["cam_left", "head"]);
//!
//! let head = recording.find_by_port("/icub/head/state:o").unwrap();
//! assert_eq!(head.entries[1].bottle(), Some("0.1 1.5 -3.25"));
//!
//! let left = recording.part("cam_left").unwrap();
//! assert_eq!(left.port(), Some("/icub/cam/left"));
//! assert_eq!(left.load_image(0)?, frame);
//!
//! // The head state nearest to the frame.
//! let i = nearest(&head.stamps(), left.entries[0].stamp);
//! assert_eq!(i, Some(0));
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]

mod data;
mod frame;
mod info;
mod pfm;
mod ply;
mod read;
mod sources;
mod stamps;
mod write;

pub use data::{Entry, Payload, parse_data};
pub use frame::{Frame, FrameError, LoadError, PixelFormat};
pub use info::{ImageFileFormat, Info, ParseError, PartKind, StampKind};
pub use pfm::FloatImage;
pub use ply::{write_ply, write_ply_with_comments};
pub use read::{DATA_FILE, INFO_FILE, OpenError, Part, Recording, discover_parts, is_part_dir};
pub use sources::{Found, Source, Sources};
pub use stamps::{latest_at_or_before, nearest};
pub use write::{Clock, PartWriter, RecordingWriter, WriteError, create_root};
