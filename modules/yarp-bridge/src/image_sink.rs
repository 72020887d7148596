//! Camera images from YARP straight into an iolite port's shared memory: the pixel block is
//! received from the socket into a loaned message on the connection's own thread, so a frame
//! is neither copied nor handed to another thread on its way to the readers.

use iolite_ports::{Context, Envelope, Image, Publisher};
use iolite_yarp::{PackedImage, PixelBlock, PixelSink, YarpError};

use crate::convert;
use iolite_ports::link::LinkHandle;

use crate::links::{LinkEnv, context, image_publisher};

/// Where the sink stands with its iolite writer.
enum Writer {
    /// Opened at the first image (its size sets the port's initial message size).
    Unopened,
    /// The port's writer.
    Open(Box<OpenWriter>),
    /// It could not be opened: images take the import thread's way.
    Declined,
}

/// An iolite writer and the node it belongs to, kept as long as the writer.
struct OpenWriter {
    publisher: Publisher<Image>,
    _context: Context,
}

/// The [`PixelSink`] of one YARP connection to an imported image port.
pub struct SharedMemorySink {
    env: LinkEnv,
    port: String,
    link: LinkHandle,
    writer: Writer,
}

impl SharedMemorySink {
    /// A sink publishing the images of one connection as the iolite port `port`.
    pub fn new(env: LinkEnv, port: String, link: LinkHandle) -> Self {
        Self {
            env,
            port,
            link,
            writer: Writer::Unopened,
        }
    }

    fn open(&mut self, len: usize) -> Result<(Context, Publisher<Image>), String> {
        let ctx = context(&self.env, "import")?;
        let publisher = image_publisher(&ctx, &self.port, len)?;
        Ok((ctx, publisher))
    }
}

impl PixelSink for SharedMemorySink {
    fn offer(
        &mut self,
        envelope: Option<Envelope>,
        image: &PackedImage,
        pixels: PixelBlock<'_>,
    ) -> Result<(), YarpError> {
        if matches!(self.writer, Writer::Unopened) {
            self.writer = match self.open(pixels.len()) {
                Ok((_context, publisher)) => Writer::Open(Box::new(OpenWriter {
                    publisher,
                    _context,
                })),
                Err(e) => {
                    log::info!("{}: images take the copying path: {e}", self.port);
                    Writer::Declined
                }
            };
        }
        let Writer::Open(open) = &self.writer else {
            return Ok(());
        };
        let publisher = &open.publisher;
        let loan = match publisher.loan_uninit(pixels.len()) {
            Ok(loan) => loan,
            // Left to the import thread, which reports the failure.
            Err(_) => return Ok(()),
        };
        // SAFETY: `read_into` initialises every byte of the buffer when it returns Ok.
        let mut loan = unsafe { loan.fill(|buf| pixels.read_into(buf)) }?;
        let stamped = envelope.unwrap_or_default();
        *loan.header_mut() =
            convert::image_header(image.width, image.height, image.format, stamped);
        if let Some(e) = envelope {
            loan.set_envelope(e);
        }
        // A frame the iolite port fails to take is lost, as a frame a slow reader misses;
        // the connection goes on.
        match loan.send() {
            Ok(_) => self.link.passed(),
            Err(e) => log::warn!("{}: a frame is lost: {e}", self.port),
        }
        Ok(())
    }
}
