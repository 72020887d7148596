//! One YARP connection: the tcp carrier (binary, with or without acknowledgements) and the
//! text carriers (`text`, `text_ack`) that `yarp connect` and telnet-style clients use.
//!
//! A binary connection opens with the 8-byte header `'Y' 'A' <i32 7777 + specifier> 'R' 'P'`
//! (tcp: specifier 3, plus 128 when each message is acknowledged) and the sender's name; the
//! receiver answers `YA <its port> RP`. Each message is `YA 10 RP`, a 10-byte index (block
//! count, reply-block count, eight `ff`), the block lengths, and the blocks: first the port
//! command (`~D`: data, `~d`: data expecting a reply, `~a`: administration, or `~` + 0 and
//! a text command: `D <seq> <time>` with the sender's envelope, `q` to close), then the
//! payload. A receiver acknowledges with `YA 0 RP`; a reply (to `d`) is written raw before the
//! acknowledgement. A text connection opens with `CONNECT <name>` or `CONNACK <name>` (with
//! acknowledgements), is welcomed, and then sends a command line (`d`, `a`, `q`) and, for data
//! and administration, one line of Bottle text.

use std::io::{BufRead, BufReader, Read, Write};
use std::mem::MaybeUninit;
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use iolite_ports::Envelope;

use crate::wire_image::{IMAGE_HEADER_LEN, PackedImage, packed_image};
use crate::{Item, WireError, YarpError, YarpVersion, decode_bottle, looks_like_image};

/// The largest message a connection accepts, all blocks together (a 1920x1080 float image
/// is 8.3 MB).
pub const MAX_MESSAGE_BYTES: usize = 32 << 20;

/// The largest text line (a text-carrier message or a sender name).
const MAX_LINE_BYTES: usize = 1 << 20;

/// The protocol number every binary carrier header starts from.
const CARRIER_BASE: i32 = 7777;

/// The tcp carrier's specifier.
const TCP_SPECIFIER: i32 = 3;

/// The specifier bit asking for acknowledgements.
const ACK_FLAG: i32 = 128;

/// What a message asks of its receiver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Data, with the sender's envelope when it set one; `reply`: the sender waits for one.
    Data {
        /// The sender waits for a reply Bottle.
        reply: bool,
        /// The sequence number and time the sender stamped the data with.
        envelope: Option<Envelope>,
    },
    /// A port administration command (`[add] "/x"`, `[del] "/x"`, `[list] [out]`...),
    /// answered with a Bottle.
    Admin,
    /// The sender closes the connection.
    Quit,
}

/// The payload of a message as it came.
#[derive(Debug, Clone, PartialEq)]
pub enum Payload {
    /// The payload blocks of a binary message (the port command left out): one Bottle, or
    /// an image's header and pixels.
    Binary(Vec<Vec<u8>>),
    /// The Bottle text of a text-carrier message.
    Text(String),
    /// An image whose pixels a [`PixelSink`] took from the socket.
    Taken,
}

/// Takes an image's pixels straight from the socket into memory of its own (an iolite
/// port's shared memory), so that they are not copied on the way. It runs on the
/// connection's thread, while the sender waits for the acknowledgement.
pub trait PixelSink {
    /// Offered each image whose pixels can be stored as they come ([`packed_image`]): reads
    /// them with [`PixelBlock::read_into`], or returns without reading, and the message then
    /// carries the image as usual. An error closes the connection.
    ///
    /// # Errors
    /// Whatever stops the sink; it is logged as the reason the connection closed.
    fn offer(
        &mut self,
        envelope: Option<Envelope>,
        image: &PackedImage,
        pixels: PixelBlock<'_>,
    ) -> Result<(), YarpError>;
}

/// The pixel block of an image on its way in; see [`PixelSink`].
#[derive(Debug)]
pub struct PixelBlock<'c> {
    reader: &'c mut BufReader<TcpStream>,
    peer: &'c str,
    len: usize,
    taken: &'c mut bool,
}

impl PixelBlock<'_> {
    /// The block's length in bytes.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True for an empty block.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Reads the whole block into `buf`. On success every byte of `buf` is initialised:
    /// what was buffered is copied, the rest is received from the socket into place.
    ///
    /// # Errors
    /// [`YarpError::Protocol`] when `buf` is not the block's length (nothing is read);
    /// [`YarpError::Closed`]/[`YarpError::Io`] when the peer goes away mid-block.
    pub fn read_into(self, buf: &mut [MaybeUninit<u8>]) -> Result<(), YarpError> {
        if buf.len() != self.len {
            return Err(YarpError::Protocol(format!(
                "a buffer of {} bytes for a block of {}",
                buf.len(),
                self.len
            )));
        }
        *self.taken = true;
        let buffered = self.reader.buffer();
        let first = buffered.len().min(buf.len());
        for (to, &from) in buf.iter_mut().zip(&buffered[..first]) {
            to.write(from);
        }
        self.reader.consume(first);
        let socket = socket2::SockRef::from(self.reader.get_ref());
        let mut filled = first;
        while filled < buf.len() {
            match socket.recv(&mut buf[filled..]) {
                Ok(0) => return Err(YarpError::Closed),
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io_err("read", self.peer)(e)),
            }
        }
        Ok(())
    }
}

/// One message received on a connection.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// What the message asks.
    pub command: Command,
    /// Its payload.
    pub payload: Payload,
}

/// How a connection frames its messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Framing {
    /// The tcp carrier's binary frames; `acks`: each message is acknowledged.
    Binary {
        /// Each message is acknowledged (`tcp`; `fast_tcp` is not).
        acks: bool,
    },
    /// The text carrier; `acks`: `text_ack`.
    Text {
        /// Each message is acknowledged with `<ACK>` (`text_ack`).
        acks: bool,
    },
}

/// A YARP connection, either side.
#[derive(Debug)]
pub struct Connection {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
    framing: Framing,
    peer_name: String,
    scratch: Vec<u8>,
}

fn io_err(what: &str, peer: &str) -> impl FnOnce(std::io::Error) -> YarpError + use<> {
    let context = format!("{what} ({peer})");
    move |e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            YarpError::Closed
        } else {
            YarpError::io(context, e)
        }
    }
}

/// Connects to `addr` with `timeout` for the connection and every read and write.
fn dial(addr: SocketAddr, timeout: Duration) -> Result<(TcpStream, String), YarpError> {
    let peer = addr.to_string();
    let stream = TcpStream::connect_timeout(&addr, timeout)
        .map_err(|e| YarpError::io(format!("cannot connect to {addr}"), e))?;
    stream
        .set_read_timeout(Some(timeout))
        .and_then(|()| stream.set_write_timeout(Some(timeout)))
        .map_err(io_err("socket", &peer))?;
    Ok((stream, peer))
}

fn control(number: i32) -> [u8; 8] {
    let n = number.to_le_bytes();
    [b'Y', b'A', n[0], n[1], n[2], n[3], b'R', b'P']
}

fn parse_control(bytes: &[u8; 8]) -> Result<i32, YarpError> {
    if &bytes[..2] != b"YA" || &bytes[6..] != b"RP" {
        return Err(YarpError::Protocol(format!(
            "expected a YA..RP control header, got {bytes:02x?}"
        )));
    }
    Ok(i32::from_le_bytes([bytes[2], bytes[3], bytes[4], bytes[5]]))
}

/// Parses the text form of a port command: `D <seq> <time>`, `d ...`, `q`, `a`.
fn parse_text_command(text: &str) -> Result<Command, YarpError> {
    let mut words = text.split_whitespace();
    let head = words.next().unwrap_or("");
    let envelope = |words: &mut std::str::SplitWhitespace<'_>| -> Option<Envelope> {
        let seq: i64 = words.next()?.parse().ok()?;
        let stamp: f64 = words.next()?.parse().ok()?;
        stamp.is_finite().then_some(Envelope {
            seq: seq.max(0) as u64,
            stamp,
        })
    };
    match head {
        "D" | "d" => Ok(Command::Data {
            reply: head == "d",
            envelope: envelope(&mut words),
        }),
        "a" => Ok(Command::Admin),
        "q" => Ok(Command::Quit),
        other => Err(YarpError::Protocol(format!(
            "unknown port command {other:?}"
        ))),
    }
}

impl Connection {
    fn new(stream: TcpStream, framing: Framing, peer_name: String) -> Result<Self, YarpError> {
        let _ = stream.set_nodelay(true);
        let writer = stream
            .try_clone()
            .map_err(io_err("cannot clone a socket", &peer_name))?;
        Ok(Self {
            reader: BufReader::with_capacity(64 << 10, stream),
            writer,
            framing,
            peer_name,
            scratch: Vec::new(),
        })
    }

    /// Opens a tcp connection (with acknowledgements) to the port at `addr`, introducing
    /// this side as `from` (a port name, or any label for an anonymous client).
    ///
    /// # Errors
    /// [`YarpError::Io`] when the port cannot be reached within `timeout`;
    /// [`YarpError::Protocol`] when it does not answer as a YARP port.
    pub fn open(addr: SocketAddr, from: &str, timeout: Duration) -> Result<Self, YarpError> {
        let (stream, peer) = dial(addr, timeout)?;
        let mut c = Self::new(stream, Framing::Binary { acks: true }, peer.clone())?;
        let mut hello = Vec::with_capacity(16 + from.len());
        hello.extend_from_slice(&control(CARRIER_BASE + TCP_SPECIFIER + ACK_FLAG));
        hello.extend_from_slice(&((from.len() + 1) as i32).to_le_bytes());
        hello.extend_from_slice(from.as_bytes());
        hello.push(0);
        c.writer
            .write_all(&hello)
            .map_err(io_err("handshake", &peer))?;
        let mut answer = [0u8; 8];
        c.reader
            .read_exact(&mut answer)
            .map_err(io_err("handshake", &peer))?;
        parse_control(&answer)?;
        Ok(c)
    }

    /// Takes a connection a peer opened to one of this side's ports: reads its greeting
    /// (binary carrier header or `CONNECT`/`CONNACK` line) and answers it, giving
    /// `own_port` as binary carriers expect.
    ///
    /// # Errors
    /// [`YarpError::Protocol`] for a carrier this side does not speak or a malformed
    /// greeting; [`YarpError::Io`] when the peer is silent for `timeout`.
    pub fn accept(stream: TcpStream, own_port: u16, timeout: Duration) -> Result<Self, YarpError> {
        let peer = stream
            .peer_addr()
            .map(|a| a.to_string())
            .unwrap_or_else(|_| "?".into());
        stream
            .set_read_timeout(Some(timeout))
            .map_err(io_err("socket", &peer))?;
        stream
            .set_write_timeout(Some(timeout))
            .map_err(io_err("socket", &peer))?;
        let mut c = Self::new(stream, Framing::Binary { acks: true }, peer.clone())?;
        let mut head = [0u8; 8];
        c.reader
            .read_exact(&mut head)
            .map_err(io_err("greeting", &peer))?;
        if &head == b"CONNECT " || &head == b"CONNACK " {
            let name = c.read_line()?;
            c.framing = Framing::Text {
                acks: &head == b"CONNACK ",
            };
            c.peer_name = name.trim().to_owned();
            c.write_raw(format!("Welcome {}\r\n", c.peer_name).as_bytes())?;
            return Ok(c);
        }
        let protocol = parse_control(&head).map_err(|_| {
            YarpError::Protocol(format!(
                "unknown carrier greeting {:?}",
                String::from_utf8_lossy(&head)
            ))
        })?;
        let specifier = protocol - CARRIER_BASE;
        if specifier & !ACK_FLAG != TCP_SPECIFIER {
            return Err(YarpError::Protocol(format!(
                "carrier specifier {specifier} is not tcp or fast_tcp"
            )));
        }
        let mut len = [0u8; 4];
        c.reader
            .read_exact(&mut len)
            .map_err(io_err("greeting", &peer))?;
        let len = i32::from_le_bytes(len);
        if !(0..=1024).contains(&len) {
            return Err(YarpError::Protocol(format!("sender name of {len} bytes")));
        }
        let mut name = vec![0u8; len as usize];
        c.reader
            .read_exact(&mut name)
            .map_err(io_err("greeting", &peer))?;
        let name = String::from_utf8_lossy(&name);
        c.peer_name = name.trim_end_matches('\0').to_owned();
        c.framing = Framing::Binary {
            acks: specifier & ACK_FLAG != 0,
        };
        c.write_raw(&control(i32::from(own_port)))?;
        Ok(c)
    }

    /// The name the peer gave (its port name, `anon_rpc`, `admin`...).
    pub fn peer_name(&self) -> &str {
        &self.peer_name
    }

    /// How this connection frames messages.
    pub fn framing(&self) -> Framing {
        self.framing
    }

    /// Sets how long a read may wait (`None`: forever).
    ///
    /// # Errors
    /// [`YarpError::Io`] from the socket.
    pub fn set_read_timeout(&self, timeout: Option<Duration>) -> Result<(), YarpError> {
        self.writer
            .set_read_timeout(timeout)
            .map_err(io_err("socket", &self.peer_name))
    }

    /// A handle to shut the socket down from another thread.
    ///
    /// # Errors
    /// [`YarpError::Io`] from the socket.
    pub fn shutdown_handle(&self) -> Result<TcpStream, YarpError> {
        self.writer
            .try_clone()
            .map_err(io_err("cannot clone a socket", &self.peer_name))
    }

    fn write_raw(&mut self, bytes: &[u8]) -> Result<(), YarpError> {
        self.writer
            .write_all(bytes)
            .map_err(io_err("write", &self.peer_name))
    }

    fn read_line(&mut self) -> Result<String, YarpError> {
        let mut line = Vec::new();
        let n = (&mut self.reader)
            .take(MAX_LINE_BYTES as u64)
            .read_until(b'\n', &mut line)
            .map_err(io_err("read", &self.peer_name))?;
        if n == 0 {
            return Err(YarpError::Closed);
        }
        if line.last() != Some(&b'\n') {
            return Err(YarpError::Protocol(format!(
                "text line over {MAX_LINE_BYTES} bytes"
            )));
        }
        let text = String::from_utf8(line)
            .map_err(|_| YarpError::Protocol("text line is not UTF-8".into()))?;
        Ok(text.trim_end_matches(['\r', '\n']).to_owned())
    }

    /// Sends one binary message: the port command for `command` and the payload `blocks`;
    /// waits for the acknowledgement when the connection has them. A [`Command::Data`] with
    /// `reply` set reads no reply here: use [`Connection::request`].
    ///
    /// # Errors
    /// [`YarpError::Io`]/[`YarpError::Closed`] when the peer is gone.
    pub fn send(&mut self, command: Command, blocks: &[&[u8]]) -> Result<(), YarpError> {
        self.write_message(command, blocks)?;
        if matches!(self.framing, Framing::Binary { acks: true }) {
            self.read_ack()?;
        }
        Ok(())
    }

    /// Sends a Bottle expecting a reply (`~d`, as `yarp rpc`) and returns the reply, decoded
    /// with `version`'s tags (decoding is also how its end is found: the reply has no length).
    ///
    /// # Errors
    /// As [`Connection::send`]; [`YarpError::Wire`] when the reply is not a Bottle.
    pub fn request(&mut self, bottle: &[u8], version: YarpVersion) -> Result<Vec<Item>, YarpError> {
        let command = Command::Data {
            reply: true,
            envelope: None,
        };
        self.write_message(command, &[bottle])?;
        let reply = self.read_reply(version)?;
        if matches!(self.framing, Framing::Binary { acks: true }) {
            self.read_ack()?;
        }
        Ok(reply)
    }

    /// Reads one raw Bottle, growing the bytes until they decode.
    fn read_reply(&mut self, version: YarpVersion) -> Result<Vec<Item>, YarpError> {
        let mut bytes = Vec::new();
        loop {
            let available = self
                .reader
                .fill_buf()
                .map_err(io_err("read", &self.peer_name))?;
            if available.is_empty() {
                return Err(YarpError::Closed);
            }
            let start = bytes.len();
            bytes.extend_from_slice(available);
            match decode_bottle(&bytes, version) {
                Ok((items, used)) => {
                    self.reader.consume(used - start);
                    return Ok(items);
                }
                Err(WireError::Truncated { .. }) if bytes.len() < MAX_MESSAGE_BYTES => {
                    let n = bytes.len() - start;
                    self.reader.consume(n);
                }
                Err(e) => return Err(e.into()),
            }
        }
    }

    fn write_message(&mut self, command: Command, blocks: &[&[u8]]) -> Result<(), YarpError> {
        let mut cmd = Vec::with_capacity(40);
        match command {
            Command::Data {
                reply,
                envelope: Some(e),
            } => {
                let text = format!("{} {} {}\0", if reply { 'd' } else { 'D' }, e.seq, e.stamp);
                cmd.extend_from_slice(&(text.len() as i32).to_le_bytes());
                cmd.extend_from_slice(&[b'~', 0, 0, 1]);
                cmd.extend_from_slice(text.as_bytes());
            }
            Command::Data {
                reply,
                envelope: None,
            } => {
                cmd.extend_from_slice(&0i32.to_le_bytes());
                cmd.extend_from_slice(&[b'~', if reply { b'd' } else { b'D' }, 0, 1]);
            }
            Command::Admin => {
                cmd.extend_from_slice(&0i32.to_le_bytes());
                cmd.extend_from_slice(&[b'~', b'a', 0, 1]);
            }
            Command::Quit => {
                cmd.extend_from_slice(&2i32.to_le_bytes());
                cmd.extend_from_slice(&[b'~', 0, 0, 1, b'q', 0]);
            }
        }
        let n = blocks.len() + 1;
        let header = &mut self.scratch;
        header.clear();
        header.extend_from_slice(&control(10));
        header.extend_from_slice(&[n as u8, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        header.extend_from_slice(&(cmd.len() as i32).to_le_bytes());
        for b in blocks {
            header.extend_from_slice(&(b.len() as i32).to_le_bytes());
        }
        header.extend_from_slice(&0i32.to_le_bytes());
        header.extend_from_slice(&cmd);
        // Small payloads go out with the header in one write; large ones are written from
        // where they are, without a copy.
        let small = blocks.iter().map(|b| b.len()).sum::<usize>() <= 4096;
        if small {
            for b in blocks {
                header.extend_from_slice(b);
            }
        }
        let write = io_err("write", &self.peer_name);
        self.writer.write_all(&self.scratch).map_err(write)?;
        if !small {
            for b in blocks {
                self.writer
                    .write_all(b)
                    .map_err(io_err("write", &self.peer_name))?;
            }
        }
        Ok(())
    }

    fn read_ack(&mut self) -> Result<(), YarpError> {
        let mut ack = [0u8; 8];
        self.reader
            .read_exact(&mut ack)
            .map_err(io_err("acknowledgement", &self.peer_name))?;
        let extra = parse_control(&ack)?;
        if !(0..=1024).contains(&extra) {
            return Err(YarpError::Protocol(format!(
                "acknowledgement of {extra} bytes"
            )));
        }
        let mut skip = vec![0u8; extra as usize];
        self.reader
            .read_exact(&mut skip)
            .map_err(io_err("acknowledgement", &self.peer_name))
    }

    /// Reads the next message. The caller then acknowledges it ([`Connection::acknowledge`])
    /// or, for data expecting a reply and for administration, replies
    /// ([`Connection::reply`]).
    ///
    /// # Errors
    /// [`YarpError::Closed`] when the peer closed the connection; [`YarpError::Protocol`]
    /// for bytes that break the protocol (the connection must then be dropped).
    pub fn receive(&mut self) -> Result<Message, YarpError> {
        self.receive_with(None)
    }

    /// As [`Connection::receive`], offering an image's pixels to `sink` first: when it takes
    /// them, the message's payload is [`Payload::Taken`].
    ///
    /// # Errors
    /// As [`Connection::receive`], and the sink's own.
    pub fn receive_with(&mut self, sink: Option<&mut dyn PixelSink>) -> Result<Message, YarpError> {
        match self.framing {
            Framing::Binary { .. } => self.receive_binary(sink),
            Framing::Text { .. } => self.receive_text(),
        }
    }

    fn receive_text(&mut self) -> Result<Message, YarpError> {
        let line = self.read_line()?;
        let command = match line.trim() {
            "d" | "D" => Command::Data {
                reply: line.trim() == "d",
                envelope: None,
            },
            "a" => Command::Admin,
            "q" => {
                return Ok(Message {
                    command: Command::Quit,
                    payload: Payload::Text(String::new()),
                });
            }
            // A bare line is data (telnet-style use).
            _ => {
                return Ok(Message {
                    command: Command::Data {
                        reply: false,
                        envelope: None,
                    },
                    payload: Payload::Text(line),
                });
            }
        };
        let text = self.read_line()?;
        Ok(Message {
            command,
            payload: Payload::Text(text),
        })
    }

    fn receive_binary(
        &mut self,
        mut sink: Option<&mut dyn PixelSink>,
    ) -> Result<Message, YarpError> {
        let mut head = [0u8; 8];
        self.reader
            .read_exact(&mut head)
            .map_err(io_err("read", &self.peer_name))?;
        let index_len = parse_control(&head)?;
        if !(2..=64).contains(&index_len) {
            return Err(YarpError::Protocol(format!(
                "message index of {index_len} bytes"
            )));
        }
        let mut index = [0u8; 64];
        let index = &mut index[..index_len as usize];
        self.reader
            .read_exact(index)
            .map_err(io_err("read", &self.peer_name))?;
        let (blocks, replies) = (usize::from(index[0]), usize::from(index[1]));
        if blocks == 0 {
            return Err(YarpError::Protocol("message without a port command".into()));
        }
        let mut lengths = vec![0u8; 4 * (blocks + replies)];
        self.reader
            .read_exact(&mut lengths)
            .map_err(io_err("read", &self.peer_name))?;
        let lengths: Vec<i32> = lengths
            .chunks_exact(4)
            .take(blocks)
            .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let mut total = 0usize;
        for &l in &lengths {
            if l < 0 {
                return Err(YarpError::Protocol(format!("block of {l} bytes")));
            }
            total += l as usize;
        }
        if total > MAX_MESSAGE_BYTES {
            return Err(YarpError::Protocol(format!(
                "message of {total} bytes, over the {MAX_MESSAGE_BYTES} limit"
            )));
        }
        let first = lengths[0] as usize;
        if first < 8 {
            return Err(YarpError::Protocol(format!(
                "port command of {first} bytes"
            )));
        }
        let mut cmd = vec![0u8; first];
        self.reader
            .read_exact(&mut cmd)
            .map_err(io_err("read", &self.peer_name))?;
        let command = if cmd[4] != b'~' {
            return Err(YarpError::Protocol(format!(
                "port command {:02x?}",
                &cmd[..8]
            )));
        } else if cmd[5] != 0 {
            match cmd[5] {
                b'D' | b'd' => Command::Data {
                    reply: cmd[5] == b'd',
                    envelope: None,
                },
                b'a' => Command::Admin,
                b'q' => Command::Quit,
                other => {
                    return Err(YarpError::Protocol(format!(
                        "unknown port command {:?}",
                        char::from(other)
                    )));
                }
            }
        } else {
            let len = i32::from_le_bytes([cmd[0], cmd[1], cmd[2], cmd[3]]).max(0) as usize;
            let text = &cmd[8..(8 + len).min(cmd.len())];
            let text = String::from_utf8_lossy(text);
            parse_text_command(text.trim_end_matches('\0'))?
        };
        let mut payload: Vec<Vec<u8>> = Vec::with_capacity(lengths.len() - 1);
        for (i, &len) in lengths.iter().enumerate().skip(1) {
            let len = len as usize;
            let image = (i == 2 && lengths.len() == 3)
                .then(|| {
                    let header = payload.first()?;
                    (header.len() == IMAGE_HEADER_LEN && looks_like_image(header))
                        .then(|| packed_image(header, len))
                        .flatten()
                })
                .flatten();
            if let Some(image) = image
                && let Command::Data { envelope, .. } = command
                && let Some(sink) = sink.as_deref_mut()
            {
                let mut taken = false;
                let block = PixelBlock {
                    reader: &mut self.reader,
                    peer: &self.peer_name,
                    len,
                    taken: &mut taken,
                };
                sink.offer(envelope, &image, block)?;
                if taken {
                    return Ok(Message {
                        command,
                        payload: Payload::Taken,
                    });
                }
            }
            payload.push(self.read_block(len)?);
        }
        Ok(Message {
            command,
            payload: Payload::Binary(payload),
        })
    }

    /// Reads a block of `len` bytes, without zero-filling it first (a camera frame is a
    /// megabyte).
    fn read_block(&mut self, len: usize) -> Result<Vec<u8>, YarpError> {
        let mut block = Vec::with_capacity(len);
        let got = (&mut self.reader)
            .take(len as u64)
            .read_to_end(&mut block)
            .map_err(io_err("read", &self.peer_name))?;
        if got < len {
            return Err(YarpError::Closed);
        }
        Ok(block)
    }

    /// Acknowledges the last message, when the connection acknowledges.
    ///
    /// # Errors
    /// [`YarpError::Io`] when the peer is gone.
    pub fn acknowledge(&mut self) -> Result<(), YarpError> {
        match self.framing {
            Framing::Binary { acks: true } => self.write_raw(&control(0)),
            Framing::Text { acks: true } => self.write_raw(b"<ACK>\r\n"),
            _ => Ok(()),
        }
    }

    /// Replies to the last message: a binary Bottle (`bytes`) or, on a text connection, its
    /// text form (`text`); then acknowledges.
    ///
    /// # Errors
    /// [`YarpError::Io`] when the peer is gone.
    pub fn reply(&mut self, bytes: &[u8], text: &str) -> Result<(), YarpError> {
        match self.framing {
            Framing::Binary { .. } => self.write_raw(bytes)?,
            Framing::Text { .. } => self.write_raw(format!("{text}\r\n").as_bytes())?,
        }
        self.acknowledge()
    }

    /// Sends a text administration command (`[add] "/x"`) on a text connection and returns
    /// the reply line; used on connections opened with [`Connection::open_admin`].
    ///
    /// # Errors
    /// As [`Connection::send`].
    pub fn admin_text(&mut self, command: &str) -> Result<String, YarpError> {
        self.write_raw(format!("a\r\n{command}\r\n").as_bytes())?;
        let mut reply = String::new();
        loop {
            let line = self.read_line()?;
            if line == "<ACK>" {
                return Ok(reply);
            }
            if !line.is_empty() {
                reply = line;
            }
        }
    }

    /// Opens a text administration connection to a port (`CONNACK`), as `yarp connect` does.
    ///
    /// # Errors
    /// [`YarpError::Io`] when the port cannot be reached; [`YarpError::Protocol`] when it
    /// does not welcome the connection.
    pub fn open_admin(addr: SocketAddr, timeout: Duration) -> Result<Self, YarpError> {
        let (stream, peer) = dial(addr, timeout)?;
        let mut c = Self::new(stream, Framing::Text { acks: true }, peer)?;
        c.write_raw(b"CONNACK admin\r\n")?;
        let welcome = c.read_line()?;
        if !welcome.starts_with("Welcome") {
            return Err(YarpError::Protocol(format!(
                "the port answered {welcome:?} to CONNACK"
            )));
        }
        Ok(c)
    }

    /// Closes the connection politely (`~q` on binary connections, `q` on text ones).
    pub fn close(mut self) {
        let _ = match self.framing {
            Framing::Binary { .. } => self.send(Command::Quit, &[]),
            Framing::Text { .. } => self.write_raw(b"q\r\n"),
        };
        let _ = self.writer.shutdown(std::net::Shutdown::Both);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelopes_parse_from_the_port_command_text() {
        let c = parse_text_command("D 327 1797501294.94037").unwrap();
        assert_eq!(
            c,
            Command::Data {
                reply: false,
                envelope: Some(Envelope {
                    seq: 327,
                    stamp: 1797501294.94037
                })
            }
        );
        assert_eq!(parse_text_command("q").unwrap(), Command::Quit);
        assert!(parse_text_command("Z 1 2").is_err());
    }

    use crate::wire_image::{DEFAULT_QUANTUM, encode_image_header};
    use iolite_ports::PixelFormat;
    use std::net::TcpListener;

    /// A sink that copies the pixels it takes (or declines them), recording each offer.
    #[derive(Default)]
    struct CopySink {
        take: bool,
        offers: Vec<(Option<Envelope>, PackedImage)>,
        pixels: Vec<u8>,
    }

    impl CopySink {
        fn taking() -> Self {
            Self {
                take: true,
                ..Self::default()
            }
        }
    }

    impl PixelSink for CopySink {
        fn offer(
            &mut self,
            envelope: Option<Envelope>,
            image: &PackedImage,
            pixels: PixelBlock<'_>,
        ) -> Result<(), YarpError> {
            self.offers.push((envelope, *image));
            if self.take {
                let mut buf = vec![MaybeUninit::<u8>::uninit(); pixels.len()];
                pixels.read_into(&mut buf)?;
                self.pixels = buf.iter().map(|b| unsafe { b.assume_init() }).collect();
            }
            Ok(())
        }
    }

    /// A connected pair: the client's side (as a YARP writer opens it) and the served side.
    fn pair() -> (Connection, Connection) {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let client = std::thread::spawn(move || {
            Connection::open(addr, "/writer", Duration::from_secs(5)).unwrap()
        });
        let (stream, _) = listener.accept().unwrap();
        let served = Connection::accept(stream, addr.port(), Duration::from_secs(5)).unwrap();
        (client.join().unwrap(), served)
    }

    /// Header and pixels of a `width` x 4 RGB image with YARP's default padding.
    fn image(width: u32) -> (Vec<u8>, Vec<u8>) {
        let mut header = Vec::new();
        let stride = encode_image_header(
            PixelFormat::Rgb8,
            width,
            4,
            DEFAULT_QUANTUM,
            YarpVersion::V3,
            &mut header,
        )
        .unwrap();
        let pixels = (0..stride * 4).map(|i| (i * 13 % 251) as u8).collect();
        (header, pixels)
    }

    /// Sends one image from a thread (the send waits for the acknowledgement) and receives
    /// it with `sink`.
    fn send_image(width: u32, sink: &mut CopySink) -> (Message, Vec<u8>) {
        let (mut client, mut served) = pair();
        let (header, pixels) = image(width);
        let sent = pixels.clone();
        let envelope = Envelope {
            seq: 9,
            stamp: 1797501294.5,
        };
        let writer = std::thread::spawn(move || {
            let command = Command::Data {
                reply: false,
                envelope: Some(envelope),
            };
            client.send(command, &[&header, &pixels]).unwrap();
        });
        let message = served.receive_with(Some(sink)).unwrap();
        served.acknowledge().unwrap();
        writer.join().unwrap();
        (message, sent)
    }

    #[test]
    fn a_sink_takes_packed_pixels_straight_from_the_socket() {
        let mut sink = CopySink::taking();
        let (message, sent) = send_image(64, &mut sink);
        assert_eq!(message.payload, Payload::Taken);
        assert_eq!(sink.pixels, sent, "every byte arrives");
        let (envelope, image) = sink.offers[0];
        assert_eq!(envelope.map(|e| e.seq), Some(9), "the sender's envelope");
        assert_eq!(
            (image.width, image.height, image.len()),
            (64, 4, 64 * 4 * 3)
        );
    }

    #[test]
    fn pixels_a_sink_declines_arrive_in_the_message() {
        let mut sink = CopySink::default();
        let (message, sent) = send_image(64, &mut sink);
        assert_eq!(sink.offers.len(), 1);
        match message.payload {
            Payload::Binary(blocks) => assert_eq!(blocks[1], sent),
            other => panic!("expected the blocks, got {other:?}"),
        }
    }

    #[test]
    fn padded_rows_are_not_offered() {
        let mut sink = CopySink::taking();
        // 3 pixels of 3 bytes: rows of 9 bytes padded to 16.
        let (message, sent) = send_image(3, &mut sink);
        assert!(sink.offers.is_empty());
        assert!(matches!(message.payload, Payload::Binary(ref b) if b[1] == sent));
    }

    #[test]
    fn a_sender_gone_mid_block_is_a_closed_connection() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let (header, pixels) = image(64);
        let mut raw = TcpStream::connect(addr).unwrap();
        let mut bytes = control(CARRIER_BASE + TCP_SPECIFIER + ACK_FLAG).to_vec();
        bytes.extend_from_slice(&3i32.to_le_bytes());
        bytes.extend_from_slice(b"/w\0");
        bytes.extend_from_slice(&control(10));
        bytes.extend_from_slice(&[3, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        for len in [8, header.len(), pixels.len(), 0] {
            bytes.extend_from_slice(&(len as i32).to_le_bytes());
        }
        bytes.extend_from_slice(&[0, 0, 0, 0, b'~', b'D', 0, 1]);
        bytes.extend_from_slice(&header);
        // The whole block announced, half of it sent, then the sender is gone.
        bytes.extend_from_slice(&pixels[..pixels.len() / 2]);
        raw.write_all(&bytes).unwrap();
        raw.shutdown(std::net::Shutdown::Write).unwrap();
        let (stream, _) = listener.accept().unwrap();
        let mut served = Connection::accept(stream, addr.port(), Duration::from_secs(5)).unwrap();
        let mut sink = CopySink::taking();
        let got = served.receive_with(Some(&mut sink));
        assert!(matches!(got, Err(YarpError::Closed)), "{got:?}");
        assert_eq!(sink.offers.len(), 1, "offered, then cut short");
    }

    #[test]
    fn control_headers_round_trip_and_reject_garbage() {
        assert_eq!(parse_control(&control(7908)).unwrap(), 7908);
        assert_eq!(control(7908), [0x59, 0x41, 0xe4, 0x1e, 0, 0, 0x52, 0x50]);
        assert!(parse_control(b"GET / HT").is_err());
    }
}
