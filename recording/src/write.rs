//! Writing recordings that yarpdataplayer (and [`crate::Recording`]) can play.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Component, Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use thiserror::Error;

use crate::data::{Entry, Payload};
use crate::frame::{Frame, FrameError};
use crate::info::{ImageFileFormat, Info, PartKind, StampKind, port_line};
use crate::read::{DATA_FILE, INFO_FILE};

/// An error writing a recording.
#[derive(Debug, Error)]
pub enum WriteError {
    /// The folder to create exists already; recordings are never written over.
    #[error("{} already exists", path.display())]
    AlreadyExists {
        /// The existing path.
        path: PathBuf,
    },
    /// A file or folder could not be created or written.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: io::Error,
    },
    /// The port name is empty or holds whitespace or control characters.
    #[error("invalid port name `{port}`: it must be non-empty, without whitespace")]
    InvalidPort {
        /// The name given.
        port: String,
    },
    /// A part name given to [`RecordingWriter::create_part`] is not a relative folder path.
    #[error("invalid part name `{name}`: it must be a relative folder path without `..`")]
    InvalidPartName {
        /// The name given.
        name: String,
    },
    /// Parts of this kind cannot be written.
    #[error("writing {kind} parts is not supported")]
    UnsupportedKind {
        /// The kind asked for.
        kind: PartKind,
    },
    /// The message does not fit the part's kind (an image to a Bottle part or the reverse).
    #[error("{}: cannot write {what} to a {kind} part", dir.display())]
    WrongKind {
        /// The part's folder.
        dir: PathBuf,
        /// The part's kind.
        kind: PartKind,
        /// What was offered (`a bottle`, `an image`).
        what: &'static str,
    },
    /// A Bottle text holds a line break, which would break `data.log`.
    #[error("{}: bottle text of message {seq} holds a line break", dir.display())]
    LineBreak {
        /// The part's folder.
        dir: PathBuf,
        /// The sequence number of the message.
        seq: i64,
    },
    /// A time stamp is infinite or NaN.
    #[error("{}: time stamp {stamp} of message {seq} is not finite", dir.display())]
    InvalidStamp {
        /// The part's folder.
        dir: PathBuf,
        /// The sequence number of the message.
        seq: i64,
        /// The stamp given.
        stamp: f64,
    },
    /// The frame is inconsistent or cannot be encoded.
    #[error("{}: bad frame for message {seq}: {source}", dir.display())]
    InvalidFrame {
        /// The part's folder.
        dir: PathBuf,
        /// The sequence number of the message.
        seq: i64,
        /// What is wrong with the frame.
        #[source]
        source: FrameError,
    },
    /// An earlier write to `data.log` failed part-way; nothing more is appended so that the
    /// file is not damaged further.
    #[error("{}: an earlier write failed, the part accepts no more messages", path.display())]
    Broken {
        /// The `data.log` path.
        path: PathBuf,
    },
}

fn io_error(path: &Path) -> impl FnOnce(io::Error) -> WriteError + '_ {
    move |source| WriteError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Creates `path` as a new folder (its parents as needed), refusing an existing one.
fn create_new_dir(path: &Path) -> Result<(), WriteError> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent).map_err(io_error(parent))?;
    }
    fs::create_dir(path).map_err(create_error(path))
}

/// Maps an error of creating `path` to [`WriteError::AlreadyExists`] or [`WriteError::Io`].
fn create_error(path: &Path) -> impl FnOnce(io::Error) -> WriteError + '_ {
    move |source| {
        if source.kind() == io::ErrorKind::AlreadyExists {
            WriteError::AlreadyExists {
                path: path.to_path_buf(),
            }
        } else {
            WriteError::Io {
                path: path.to_path_buf(),
                source,
            }
        }
    }
}

fn create_new_file(path: &Path) -> Result<File, WriteError> {
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(create_error(path))
}

/// The current time in seconds since the Unix epoch (0 if the clock is before it).
fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Writes one recorded port: a new folder with `info.log`, `data.log` and frame files.
///
/// Every message is written and flushed before the call returns (a frame's file before its
/// `data.log` line), so a crash loses at most the message being written. The `Stamp:` of
/// parts written here is always `tx`. Dropping the writer without [`PartWriter::finish`]
/// still appends the `[disconnected]` line, ignoring errors.
#[derive(Debug)]
pub struct PartWriter {
    dir: PathBuf,
    port: String,
    kind: PartKind,
    info_path: PathBuf,
    info_file: File,
    data_path: PathBuf,
    data_file: File,
    messages: u64,
    images: u64,
    broken: bool,
    finished: bool,
    clock: Clock,
    last_stamp: Option<f64>,
}

/// The times a part's `info.log` gives for its connection and disconnection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    /// The wall clock when the part is created and finished (a live recording).
    Wall,
    /// A synthetic recording: connected at the given time, disconnected at the newest
    /// message stamp written (or the connection time if none), so the same messages always
    /// give the same files.
    Synthetic(f64),
}

impl PartWriter {
    /// Creates the part folder `dir` (its parents as needed) for messages from `port`, and
    /// writes `info.log` (`Type:`, `Stamp: tx;`, `[<now>] <port> [connected]`) and an empty
    /// `data.log`.
    ///
    /// Refuses a folder that exists already ([`WriteError::AlreadyExists`]). Bottle, PPM/PGM
    /// image (`Type: Image;`), PNG image and point-cloud parts can be written; other kinds are
    /// [`WriteError::UnsupportedKind`].
    pub fn create(
        dir: impl AsRef<Path>,
        port: &str,
        kind: PartKind,
    ) -> Result<PartWriter, WriteError> {
        Self::create_with_clock(dir, port, kind, Clock::Wall)
    }

    /// As [`PartWriter::create`], with the connection times of `clock`.
    pub fn create_with_clock(
        dir: impl AsRef<Path>,
        port: &str,
        kind: PartKind,
        clock: Clock,
    ) -> Result<PartWriter, WriteError> {
        let dir = dir.as_ref();
        if port.is_empty() || port.chars().any(|c| c.is_whitespace() || c.is_control()) {
            return Err(WriteError::InvalidPort {
                port: port.to_owned(),
            });
        }
        match kind {
            PartKind::Bottle | PartKind::Image { .. } | PartKind::Cloud => {}
            PartKind::Depth | PartKind::DepthCompressed => {
                return Err(WriteError::UnsupportedKind { kind });
            }
        }
        create_new_dir(dir)?;

        let info_path = dir.join(INFO_FILE);
        let mut info_file = create_new_file(&info_path)?;
        let info = Info {
            kind,
            stamp: StampKind::Tx,
            ports: vec![port.to_owned()],
        };
        let connected_at = match clock {
            Clock::Wall => now(),
            Clock::Synthetic(t) => t,
        };
        info.write(&mut info_file, connected_at)
            .map_err(io_error(&info_path))?;
        let data_path = dir.join(DATA_FILE);
        let data_file = create_new_file(&data_path)?;
        log::debug!("recording {port} into {}", dir.display());
        Ok(PartWriter {
            dir: dir.to_path_buf(),
            port: port.to_owned(),
            kind,
            info_path,
            info_file,
            data_path,
            data_file,
            messages: 0,
            images: 0,
            broken: false,
            finished: false,
            clock,
            last_stamp: None,
        })
    }

    /// The part's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The port recorded.
    pub fn port(&self) -> &str {
        &self.port
    }

    /// What the part holds.
    pub fn kind(&self) -> PartKind {
        self.kind
    }

    /// How many messages were written.
    pub fn messages_written(&self) -> u64 {
        self.messages
    }

    /// How many frames were written (the index the next frame file gets).
    pub fn images_written(&self) -> u64 {
        self.images
    }

    fn check_stamp(&self, seq: i64, stamp: f64) -> Result<(), WriteError> {
        if self.broken {
            return Err(WriteError::Broken {
                path: self.data_path.clone(),
            });
        }
        if !stamp.is_finite() {
            return Err(WriteError::InvalidStamp {
                dir: self.dir.clone(),
                seq,
                stamp,
            });
        }
        Ok(())
    }

    fn append_line(&mut self, entry: &Entry) -> Result<(), WriteError> {
        let mut line = entry.to_line();
        line.push('\n');
        let result = self
            .data_file
            .write_all(line.as_bytes())
            .and_then(|()| self.data_file.flush());
        if let Err(source) = result {
            self.broken = true;
            return Err(WriteError::Io {
                path: self.data_path.clone(),
                source,
            });
        }
        self.messages += 1;
        self.last_stamp = Some(self.last_stamp.map_or(entry.stamp, |t| t.max(entry.stamp)));
        Ok(())
    }

    /// [`WriteError::WrongKind`] unless the part is of `kind`.
    fn check_kind(&self, kind: PartKind, what: &'static str) -> Result<(), WriteError> {
        if self.kind == kind {
            return Ok(());
        }
        Err(WriteError::WrongKind {
            dir: self.dir.clone(),
            kind: self.kind,
            what,
        })
    }

    /// Appends a Bottle message, `text` being the Bottle in YARP text form (a line break in
    /// it is an error). The stamp is written with 6 decimals.
    pub fn write_bottle(&mut self, seq: i64, stamp: f64, text: &str) -> Result<(), WriteError> {
        self.check_kind(PartKind::Bottle, "a bottle")?;
        self.check_stamp(seq, stamp)?;
        if text.contains(['\n', '\r']) {
            return Err(WriteError::LineBreak {
                dir: self.dir.clone(),
                seq,
            });
        }
        self.append_line(&Entry {
            seq,
            stamp,
            extra_stamp: None,
            payload: Payload::Bottle(text.to_owned()),
        })
    }

    /// Appends an image message: writes the frame to `{index:08}.ppm` (RGB) or `.pgm`
    /// (mono) — `.png` for PNG parts —, `index` counting the frames written from 0, then
    /// the `data.log` line `<seq> <stamp> <file> [rgb]` (or `[mono]`).
    pub fn write_image(&mut self, seq: i64, stamp: f64, frame: &Frame) -> Result<(), WriteError> {
        let PartKind::Image { format } = self.kind else {
            return Err(WriteError::WrongKind {
                dir: self.dir.clone(),
                kind: self.kind,
                what: "an image",
            });
        };
        self.check_stamp(seq, stamp)?;
        let invalid = |source| WriteError::InvalidFrame {
            dir: self.dir.clone(),
            seq,
            source,
        };
        let bytes = match format {
            ImageFileFormat::Png => frame.to_png(),
            ImageFileFormat::Ppm => frame.to_pnm(),
            ImageFileFormat::Jpg => frame.to_jpeg(),
        }
        .map_err(invalid)?;
        self.append_file(
            seq,
            stamp,
            format.extension(frame.format),
            Some(frame.format.pixel_code().to_owned()),
            |f| f.write_all(&bytes),
        )
    }

    /// Writes the next message file, `{index:08}.{extension}` with `write`, then its
    /// `data.log` line.
    fn append_file(
        &mut self,
        seq: i64,
        stamp: f64,
        extension: &str,
        pixel_code: Option<String>,
        write: impl FnOnce(&mut std::io::BufWriter<File>) -> std::io::Result<()>,
    ) -> Result<(), WriteError> {
        let file = format!("{:08}.{extension}", self.images);
        let path = self.dir.join(&file);
        // Overwriting is right here: the folder is ours, and a file of this index can only
        // be left over from a write that failed before its data.log line.
        File::create(&path)
            .map(std::io::BufWriter::new)
            .and_then(|mut f| {
                write(&mut f)?;
                f.flush()
            })
            .map_err(io_error(&path))?;
        self.append_line(&Entry {
            seq,
            stamp,
            extra_stamp: None,
            payload: Payload::Image { file, pixel_code },
        })?;
        self.images += 1;
        Ok(())
    }

    /// Appends a point-cloud message: writes `points` (metres, colour) to `{index:08}.ply`,
    /// `index` counting the files written from 0, with `comments` in its header, then the
    /// `data.log` line `<seq> <stamp> <file>`.
    pub fn write_cloud(
        &mut self,
        seq: i64,
        stamp: f64,
        comments: &[String],
        points: impl ExactSizeIterator<Item = ([f32; 3], [u8; 3])>,
    ) -> Result<(), WriteError> {
        self.check_kind(PartKind::Cloud, "a point cloud")?;
        self.check_stamp(seq, stamp)?;
        self.append_file(seq, stamp, "ply", None, |f| {
            crate::ply::write_ply_with_comments(f, comments, points)
        })
    }

    fn disconnect(&mut self) -> Result<(), WriteError> {
        self.finished = true;
        let at = match self.clock {
            Clock::Wall => now(),
            Clock::Synthetic(t) => self.last_stamp.unwrap_or(t),
        };
        let mut line = port_line(at, &self.port, false);
        line.push('\n');
        self.info_file
            .write_all(line.as_bytes())
            .and_then(|()| self.info_file.flush())
            .map_err(io_error(&self.info_path))?;
        self.data_file.flush().map_err(io_error(&self.data_path))
    }

    /// Appends `[<time>] <port> [disconnected]` (see [`Clock`]) to `info.log` and flushes both files.
    pub fn finish(mut self) -> Result<(), WriteError> {
        self.disconnect()
    }
}

impl Drop for PartWriter {
    fn drop(&mut self) {
        if !self.finished
            && let Err(e) = self.disconnect()
        {
            log::warn!("{e}");
        }
    }
}

/// Writes a recording: a new root folder whose sub-folders are parts.
#[derive(Debug, Clone)]
pub struct RecordingWriter {
    root: PathBuf,
    clock: Clock,
}

impl RecordingWriter {
    /// Creates the root folder (its parents as needed), refusing an existing one
    /// ([`WriteError::AlreadyExists`]).
    pub fn create(root: impl AsRef<Path>) -> Result<RecordingWriter, WriteError> {
        let root = root.as_ref();
        Self::create_with_clock(root, Clock::Wall)
    }

    /// As [`RecordingWriter::create`], its parts giving the connection times of `clock`.
    pub fn create_with_clock(
        root: impl AsRef<Path>,
        clock: Clock,
    ) -> Result<RecordingWriter, WriteError> {
        let root = root.as_ref();
        create_new_dir(root)?;
        Ok(RecordingWriter {
            root: root.to_path_buf(),
            clock,
        })
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Creates a part in the sub-folder `name` of the root (see [`PartWriter::create`]).
    /// `name` may hold `/` for nested folders (`cam/left`, read back as part `cam_left`);
    /// it must be relative, without `..`.
    pub fn create_part(
        &self,
        name: &str,
        port: &str,
        kind: PartKind,
    ) -> Result<PartWriter, WriteError> {
        let relative = Path::new(name);
        let plain = !name.is_empty()
            && relative
                .components()
                .all(|c| matches!(c, Component::Normal(_)));
        if !plain {
            return Err(WriteError::InvalidPartName {
                name: name.to_owned(),
            });
        }
        PartWriter::create_with_clock(self.root.join(relative), port, kind, self.clock)
    }
}

/// Creates a new recording root folder (see [`RecordingWriter::create`]).
pub fn create_root(root: impl AsRef<Path>) -> Result<RecordingWriter, WriteError> {
    RecordingWriter::create(root)
}
