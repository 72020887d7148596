//! Streaming ports: typed zero-copy publishers and subscribers with event-driven reads.
//!
//! A port `/m/out:o` is two iceoryx2 services of that name: publish-subscribe for the data and
//! an event service through which the publisher wakes blocked readers after each send.

use std::cell::Cell;
use std::marker::PhantomData;
use std::mem::MaybeUninit;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::error::{PortError, PortErrorKind, transport};
use crate::message::{Envelope, Message};
use crate::name::PortName;

/// What happens when a reader's queue is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// The oldest queued message is replaced (YARP `BufferedPort`'s default): a slow reader
    /// sees the newest data and never slows the writer. Right for camera streams.
    LatestWins,
    /// The writer waits until every reader has room (YARP `writeStrict`): nothing is dropped,
    /// but a stuck reader stalls the writer.
    NeverDrop,
}

/// Quality of service of a streaming port. The process that creates the port fixes it;
/// later writers and readers adopt what the port has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Latest-wins or never-drop.
    pub delivery: Delivery,
    /// The deepest queue a reader may ask for.
    pub max_depth: usize,
    /// Most readers at once.
    pub max_readers: usize,
    /// Most writers at once.
    pub max_writers: usize,
}

impl Qos {
    /// Defaults for a message kind: camera-sized data keeps few, small messages keep more.
    pub fn for_kind(kind: crate::MessageKind) -> Self {
        Self {
            delivery: Delivery::LatestWins,
            max_depth: if kind.is_bulky() { 4 } else { 16 },
            max_readers: 8,
            max_writers: 2,
        }
    }
}

/// The reader's queue depth by default: one for camera data (the newest frame), more for
/// small messages.
fn default_depth(kind: crate::MessageKind) -> usize {
    if kind.is_bulky() { 1 } else { 8 }
}

type PubSub<M> = PubSubFactory<ipc::Service, [<M as Message>::Element], <M as Message>::Header>;

fn open_or_create<M: Message>(
    node: &Node<ipc::Service>,
    name: &PortName,
    qos: Qos,
) -> Result<PubSub<M>, PortError> {
    let err = |kind| PortError::new(name.as_str(), kind);
    let service_name: ServiceName = name
        .as_str()
        .try_into()
        .map_err(|e| err(PortErrorKind::Service(transport(e))))?;
    for _ in 0..3 {
        let opened = node
            .service_builder(&service_name)
            .publish_subscribe::<[M::Element]>()
            .user_header::<M::Header>()
            .open();
        match opened {
            Ok(s) => return Ok(s),
            Err(PublishSubscribeOpenError::DoesNotExist) => {}
            Err(PublishSubscribeOpenError::IncompatibleTypes) => {
                return Err(err(wrong_kind::<M>(node, name)));
            }
            Err(e) => return Err(err(PortErrorKind::Service(transport(e)))),
        }
        let created = node
            .service_builder(&service_name)
            .publish_subscribe::<[M::Element]>()
            .user_header::<M::Header>()
            .enable_safe_overflow(qos.delivery == Delivery::LatestWins)
            .subscriber_max_buffer_size(qos.max_depth)
            .subscriber_max_borrowed_samples(2)
            .max_subscribers(qos.max_readers)
            .max_publishers(qos.max_writers)
            .history_size(0)
            .create();
        match created {
            Ok(s) => return Ok(s),
            Err(iceoryx2::service::builder::publish_subscribe::PublishSubscribeCreateError::AlreadyExists) => continue,
            Err(e) => return Err(err(PortErrorKind::Service(transport(e)))),
        }
    }
    Err(err(PortErrorKind::Malformed(
        "the port was created and removed repeatedly while opening it".into(),
    )))
}

fn wrong_kind<M: Message>(node: &Node<ipc::Service>, name: &PortName) -> PortErrorKind {
    let mut found = String::from("another type of");
    let service_name: Result<ServiceName, _> = name.as_str().try_into();
    if let Ok(sn) = service_name {
        let pattern = MessagingPattern::PublishSubscribe;
        if let Ok(Some(d)) = ipc::Service::details(&sn, node.config(), pattern) {
            found = d
                .static_details
                .publish_subscribe()
                .message_type_details()
                .user_header
                .type_name()
                .to_string();
        }
    }
    PortErrorKind::WrongKind {
        expected: M::KIND.header_type_name(),
        found,
    }
}

fn event_service(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, PortError> {
    let service_name: ServiceName = name
        .try_into()
        .map_err(|e| PortError::new(name, PortErrorKind::Service(transport(e))))?;
    node.service_builder(&service_name)
        .event()
        .max_listeners(32)
        .max_notifiers(16)
        .open_or_create()
        .map_err(|e| PortError::new(name, PortErrorKind::Service(transport(e))))
}

/// Makes a listener on the wake-up events of the port `name` (used by the runtime to wake a
/// module when one of its inputs receives data).
pub(crate) fn wake_listener(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Listener<ipc::Service>, PortError> {
    event_service(node, name)?
        .listener_builder()
        .create()
        .map_err(|e| PortError::new(name, PortErrorKind::Endpoint("listener", transport(e))))
}

/// Makes a notifier on the wake-up events of `name`.
pub(crate) fn wake_notifier(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Notifier<ipc::Service>, PortError> {
    event_service(node, name)?
        .notifier_builder()
        .create()
        .map_err(|e| PortError::new(name, PortErrorKind::Endpoint("notifier", transport(e))))
}

/// Empties a listener's pending wake-ups.
pub(crate) fn drain(listener: &Listener<ipc::Service>, port: &str) -> Result<(), PortError> {
    listener
        .try_wait(|_| {})
        .map(|_| ())
        .map_err(|e| PortError::new(port, PortErrorKind::Event(transport(e))))
}

/// Seconds since the Unix epoch, the stamp YARP's `Time::now()` gives.
pub fn now_stamp() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Builds a [`Publisher`]: `PublisherBuilder::new(&node, name).qos(..).create()`.
#[derive(Debug)]
pub struct PublisherBuilder<'n, M: Message> {
    node: &'n Node<ipc::Service>,
    name: PortName,
    qos: Qos,
    initial_len: usize,
    _m: PhantomData<M>,
}

impl<'n, M: Message> PublisherBuilder<'n, M> {
    /// A builder for a writer on the port `name`.
    pub fn new(node: &'n Node<ipc::Service>, name: PortName) -> Self {
        Self {
            node,
            name,
            qos: Qos::for_kind(M::KIND),
            initial_len: 1,
            _m: PhantomData,
        }
    }

    /// The quality of service used if this writer creates the port.
    pub fn qos(mut self, qos: Qos) -> Self {
        self.qos = qos;
        self
    }

    /// The expected payload length in elements (e.g. `320 * 240 * 3` for an RGB image), so
    /// the first loan does not have to grow the shared memory.
    pub fn initial_len(mut self, elements: usize) -> Self {
        self.initial_len = elements.max(1);
        self
    }

    /// Opens the port (creating it if needed) and the writer.
    ///
    /// # Errors
    /// [`PortError`] when the port carries another kind, its writer limit is reached, or
    /// iceoryx2 fails.
    pub fn create(self) -> Result<Publisher<M>, PortError> {
        let service = open_or_create::<M>(self.node, &self.name, self.qos)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(self.initial_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| {
                PortError::new(
                    self.name.as_str(),
                    PortErrorKind::Endpoint("publisher", transport(e)),
                )
            })?;
        let notifier = wake_notifier(self.node, self.name.as_str())?;
        Ok(Publisher {
            name: self.name,
            service,
            publisher,
            notifier,
            seq: Cell::new(0),
        })
    }
}

/// The writing end of a streaming port.
#[derive(Debug)]
pub struct Publisher<M: Message> {
    name: PortName,
    service: PubSub<M>,
    publisher: IoxPublisher<ipc::Service, [M::Element], M::Header>,
    notifier: Notifier<ipc::Service>,
    seq: Cell<u64>,
}

impl<M: Message> Publisher<M> {
    /// The port name.
    pub fn name(&self) -> &PortName {
        &self.name
    }

    /// How many readers are connected to the port now.
    pub fn readers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Loans a message of `len` elements in shared memory, zero-filled, to be written in place.
    ///
    /// # Errors
    /// [`PortErrorKind::Loan`] when no sample is free (too many held) or memory runs out.
    pub fn loan(&self, len: usize) -> Result<Loan<'_, M>, PortError> {
        let sample = self
            .publisher
            .loan_slice(len)
            .map_err(|e| self.err(PortErrorKind::Loan(len, transport(e))))?;
        Ok(Loan {
            sample,
            publisher: self,
            envelope_set: false,
        })
    }

    /// Loans an uninitialised message of `len` elements: the fastest way to write a frame,
    /// since no byte is written twice. Finish it with [`LoanUninit::write_from_slice`] or
    /// [`LoanUninit::write_with`].
    ///
    /// # Errors
    /// As [`Publisher::loan`].
    pub fn loan_uninit(&self, len: usize) -> Result<LoanUninit<'_, M>, PortError> {
        let sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| self.err(PortErrorKind::Loan(len, transport(e))))?;
        Ok(LoanUninit {
            sample,
            publisher: self,
        })
    }

    /// Writes `header` and a copy of `payload` into a loan and sends it; returns the number
    /// of readers reached. The envelope of `header` is kept when it is set (non-zero),
    /// otherwise the port's own sequence number and the current time are used.
    ///
    /// # Errors
    /// As [`Publisher::loan`] and [`Loan::send`].
    pub fn publish(&self, header: M::Header, payload: &[M::Element]) -> Result<usize, PortError> {
        let mut loan = self.loan_uninit(payload.len())?.write_from_slice(payload);
        let envelope = M::envelope(&header);
        *loan.header_mut() = header;
        loan.envelope_set = envelope != Envelope::default();
        loan.send()
    }

    fn err(&self, kind: PortErrorKind) -> PortError {
        PortError::new(self.name.as_str(), kind)
    }

    fn next_envelope(&self) -> Envelope {
        let seq = self.seq.get();
        self.seq.set(seq + 1);
        Envelope {
            seq,
            stamp: now_stamp(),
        }
    }
}

/// A message being written in a writer's shared memory; [`Loan::send`] delivers it.
#[derive(Debug)]
pub struct Loan<'p, M: Message> {
    sample: SampleMut<ipc::Service, [M::Element], M::Header>,
    publisher: &'p Publisher<M>,
    envelope_set: bool,
}

impl<M: Message> Loan<'_, M> {
    /// The header, to fill in.
    pub fn header_mut(&mut self) -> &mut M::Header {
        self.sample.user_header_mut()
    }

    /// The payload, to write in place.
    pub fn payload_mut(&mut self) -> &mut [M::Element] {
        self.sample.payload_mut()
    }

    /// Sets the envelope (to pass an input's envelope through). Without it, `send` stamps
    /// the message with the port's sequence number and the current time.
    pub fn set_envelope(&mut self, envelope: Envelope) {
        M::set_envelope(self.sample.user_header_mut(), envelope);
        self.envelope_set = true;
    }

    /// Sends the message and wakes blocked readers; returns the number of readers reached.
    ///
    /// # Errors
    /// [`PortErrorKind::Send`] or [`PortErrorKind::Event`] when iceoryx2 fails.
    pub fn send(mut self) -> Result<usize, PortError> {
        if !self.envelope_set {
            let envelope = self.publisher.next_envelope();
            M::set_envelope(self.sample.user_header_mut(), envelope);
        }
        let publisher = self.publisher;
        let reached = self
            .sample
            .send()
            .map_err(|e| publisher.err(PortErrorKind::Send(transport(e))))?;
        publisher
            .notifier
            .notify()
            .map_err(|e| publisher.err(PortErrorKind::Event(transport(e))))?;
        Ok(reached)
    }
}

/// An uninitialised loan; see [`Publisher::loan_uninit`].
pub struct LoanUninit<'p, M: Message> {
    sample: SampleMutUninit<ipc::Service, [MaybeUninit<M::Element>], M::Header>,
    publisher: &'p Publisher<M>,
}

impl<M: Message> std::fmt::Debug for LoanUninit<'_, M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoanUninit")
            .field("port", &self.publisher.name)
            .field("len", &self.sample.payload().len())
            .finish()
    }
}

impl<'p, M: Message> LoanUninit<'p, M> {
    /// Copies `data` (exactly the loaned length) into the message.
    ///
    /// # Panics
    /// When `data.len()` differs from the loaned length (a caller bug).
    pub fn write_from_slice(self, data: &[M::Element]) -> Loan<'p, M> {
        Loan {
            sample: self.sample.write_from_slice(data),
            publisher: self.publisher,
            envelope_set: false,
        }
    }

    /// Writes element `i` as `f(i)` for every element, in order.
    pub fn write_with(self, f: impl FnMut(usize) -> M::Element) -> Loan<'p, M> {
        Loan {
            sample: self.sample.write_from_fn(f),
            publisher: self.publisher,
            envelope_set: false,
        }
    }

    /// Lets `fill` write the message in place (a socket read straight into shared memory);
    /// the loan is returned when it succeeds, and given back unsent when it fails.
    ///
    /// # Errors
    /// `fill`'s own.
    ///
    /// # Safety
    /// When `fill` returns `Ok`, it must have initialised every element of the slice it was
    /// given.
    pub unsafe fn fill<E>(
        mut self,
        fill: impl FnOnce(&mut [MaybeUninit<M::Element>]) -> Result<(), E>,
    ) -> Result<Loan<'p, M>, E> {
        fill(self.sample.payload_mut())?;
        Ok(Loan {
            // SAFETY: `fill` initialised every element, as the caller promises.
            sample: unsafe { self.sample.assume_init() },
            publisher: self.publisher,
            envelope_set: false,
        })
    }
}

/// Builds a [`Subscriber`]: `SubscriberBuilder::new(&node, name).depth(4).create()`.
#[derive(Debug)]
pub struct SubscriberBuilder<'n, M: Message> {
    node: &'n Node<ipc::Service>,
    name: PortName,
    qos: Qos,
    depth: Option<usize>,
    _m: PhantomData<M>,
}

impl<'n, M: Message> SubscriberBuilder<'n, M> {
    /// A builder for a reader of the port `name`.
    pub fn new(node: &'n Node<ipc::Service>, name: PortName) -> Self {
        Self {
            node,
            name,
            qos: Qos::for_kind(M::KIND),
            depth: None,
            _m: PhantomData,
        }
    }

    /// The quality of service used if this reader creates the port.
    pub fn qos(mut self, qos: Qos) -> Self {
        self.qos = qos;
        self
    }

    /// How many messages the reader queues (clamped to the port's maximum). Default: 1 for
    /// images, stereo frames and clouds (the newest), 8 for small messages.
    pub fn depth(mut self, depth: usize) -> Self {
        self.depth = Some(depth.max(1));
        self
    }

    /// Opens the port (creating it if needed, so a reader may start before its writer).
    ///
    /// # Errors
    /// [`PortError`] when the port carries another kind, its reader limit is reached, or
    /// iceoryx2 fails.
    pub fn create(self) -> Result<Subscriber<M>, PortError> {
        let service = open_or_create::<M>(self.node, &self.name, self.qos)?;
        let max_depth = service.static_config().subscriber_max_buffer_size();
        let depth = self
            .depth
            .unwrap_or_else(|| default_depth(M::KIND))
            .min(max_depth);
        let subscriber = service
            .subscriber_builder()
            .buffer_size(depth)
            .create()
            .map_err(|e| {
                PortError::new(
                    self.name.as_str(),
                    PortErrorKind::Endpoint("subscriber", transport(e)),
                )
            })?;
        let listener = wake_listener(self.node, self.name.as_str())?;
        let sub = Subscriber {
            name: self.name,
            _service: service,
            subscriber,
            listener,
            last_refresh: Cell::new(Instant::now()),
        };
        sub.refresh();
        Ok(sub)
    }
}

/// How often a blocked reader refreshes its connections, so a writer that started after it
/// is connected even when no message has woken it yet.
const REFRESH: Duration = Duration::from_millis(50);

/// The reading end of a streaming port.
#[derive(Debug)]
pub struct Subscriber<M: Message> {
    name: PortName,
    _service: PubSub<M>,
    subscriber: IoxSubscriber<ipc::Service, [M::Element], M::Header>,
    listener: Listener<ipc::Service>,
    last_refresh: Cell<Instant>,
}

impl<M: Message> Subscriber<M> {
    /// The port name.
    pub fn name(&self) -> &PortName {
        &self.name
    }

    /// The next queued message, without waiting.
    ///
    /// # Errors
    /// [`PortErrorKind::Receive`] when iceoryx2 fails.
    pub fn try_receive(&self) -> Result<Option<Received<M>>, PortError> {
        self.subscriber
            .receive()
            .map(|s| s.map(|sample| Received { sample }))
            .map_err(|e| PortError::new(self.name.as_str(), PortErrorKind::Receive(transport(e))))
    }

    /// The newest queued message, dropping older ones, without waiting.
    ///
    /// # Errors
    /// As [`Subscriber::try_receive`].
    pub fn try_receive_latest(&self) -> Result<Option<Received<M>>, PortError> {
        let mut latest = None;
        while let Some(m) = self.try_receive()? {
            latest = Some(m);
        }
        Ok(latest)
    }

    /// Waits for the next message, sleeping until the writer signals one (no busy spin).
    /// `None` waits forever; a timeout returns `Ok(None)`.
    ///
    /// # Errors
    /// [`PortErrorKind::Interrupted`] on SIGINT or SIGTERM; [`PortErrorKind::Receive`] or
    /// [`PortErrorKind::Event`] when iceoryx2 fails.
    pub fn receive(&self, timeout: Option<Duration>) -> Result<Option<Received<M>>, PortError> {
        let deadline = timeout.map(|t| Instant::now() + t);
        loop {
            if let Some(m) = self.try_receive()? {
                return Ok(Some(m));
            }
            let now = Instant::now();
            let slice = match deadline {
                Some(d) if d <= now => return Ok(None),
                Some(d) => (d - now).min(REFRESH),
                None => REFRESH,
            };
            self.wait_for_signal(slice)?;
        }
    }

    /// Blocks until the writer signals new data or `slice` passes.
    fn wait_for_signal(&self, slice: Duration) -> Result<(), PortError> {
        let woke = self
            .listener
            .timed_wait(|_| {}, slice)
            .map_err(|e| match e {
                iceoryx2::port::listener::ListenerWaitError::InterruptSignal => {
                    PortError::new(self.name.as_str(), PortErrorKind::Interrupted)
                }
                e => PortError::new(self.name.as_str(), PortErrorKind::Event(transport(e))),
            })?;
        if woke == 0 || self.last_refresh.get().elapsed() >= REFRESH {
            self.refresh();
        }
        Ok(())
    }

    fn refresh(&self) {
        if let Err(e) = self.subscriber.update_connections() {
            log::debug!("port {}: cannot update connections: {e:?}", self.name);
        }
        self.last_refresh.set(Instant::now());
    }
}

/// A received message; the shared memory returns to the writer when it is dropped.
#[derive(Debug)]
pub struct Received<M: Message> {
    sample: Sample<ipc::Service, [M::Element], M::Header>,
}

impl<M: Message> Received<M> {
    /// The header.
    pub fn header(&self) -> &M::Header {
        self.sample.user_header()
    }

    /// The envelope.
    pub fn envelope(&self) -> Envelope {
        M::envelope(self.sample.user_header())
    }

    /// The payload, read in place in shared memory.
    pub fn payload(&self) -> &[M::Element] {
        self.sample.payload()
    }
}
