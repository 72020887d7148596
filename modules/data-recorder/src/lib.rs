//! # data-recorder
//!
//! Records iolite ports into a yarpdataplayer folder, as `yarpdatadumper` does: one
//! sub-folder per port with `info.log`, `data.log` and, for images, one `.ppm`/`.pgm` (or
//! `.png`) file per frame. Joint states and blob lists are written as Bottle text. The
//! folder must not exist (nothing recorded is ever overwritten) and every message is
//! flushed as it is written, so a crash loses at most the message being written.
//!
//! Sequence numbers and stamps are the envelopes of the messages; gaps in the sequence are
//! counted as lost messages and reported.

pub mod module;

pub use module::{RecorderError, RecorderModule, RecorderSettings, part_name};
