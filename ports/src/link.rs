//! A bridge's links: one thread each, with a state others can read (connected, messages
//! passed, the last problem) and a stop flag. `yarp-bridge` and `zenoh-bridge` run every
//! port they carry as one link, which keeps retrying what failed while the bridge runs.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::{Bottle, Context, Domain, ModuleName, Value, ack};

/// How often a link retries what failed (connecting, registering).
pub const RETRY: Duration = Duration::from_secs(1);

/// What a link reports about itself.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LinkState {
    /// The link is connected at both ends.
    pub connected: bool,
    /// Messages (or calls) passed.
    pub messages: u64,
    /// The last failure, if the link is not connected.
    pub problem: Option<String>,
}

/// One running link.
#[derive(Debug)]
pub struct Link {
    /// `import /icub/cam/left`, `export /SFM/disp:o`, ...
    pub label: String,
    state: Arc<Mutex<LinkState>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

/// A link's view of its own state and stop flag.
#[derive(Debug, Clone)]
pub struct LinkHandle {
    label: String,
    state: Arc<Mutex<LinkState>>,
    stop: Arc<AtomicBool>,
}

impl LinkHandle {
    /// True once the bridge asked the link to stop.
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    /// Records a failure (logged when it differs from the last one).
    pub fn problem(&self, why: impl std::fmt::Display) {
        let why = why.to_string();
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if s.problem.as_deref() != Some(&why) {
            log::warn!("{}: {why}", self.label);
        }
        s.connected = false;
        s.problem = Some(why);
    }

    /// Records that the link is connected.
    pub fn connected(&self) {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if !s.connected {
            log::info!("{}: connected", self.label);
        }
        s.connected = true;
        s.problem = None;
    }

    /// Counts one message passed.
    pub fn passed(&self) {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .messages += 1;
    }

    /// Sleeps up to `d`, returning early when the link is stopping.
    pub fn pause(&self, d: Duration) {
        let end = Instant::now() + d;
        while !self.stopping() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Retries `open` every [`RETRY`] until it succeeds or the link stops.
    pub fn retry<T>(&self, mut open: impl FnMut() -> Result<T, String>) -> Option<T> {
        while !self.stopping() {
            match open() {
                Ok(t) => return Some(t),
                Err(e) => self.problem(e),
            }
            self.pause(RETRY);
        }
        None
    }
}

impl Link {
    /// Starts `run` on a thread of its own.
    pub fn spawn(
        label: String,
        run: impl FnOnce(LinkHandle) + Send + 'static,
    ) -> std::io::Result<Self> {
        let handle = LinkHandle {
            label: label.clone(),
            state: Arc::default(),
            stop: Arc::default(),
        };
        let (state, stop) = (handle.state.clone(), handle.stop.clone());
        let thread = std::thread::Builder::new()
            .name(label.clone())
            .spawn(move || run(handle))?;
        Ok(Self {
            label,
            state,
            stop,
            thread: Some(thread),
        })
    }

    /// The link's state now.
    pub fn state(&self) -> LinkState {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// True when the link's thread ended on its own (it gave up).
    pub fn finished(&self) -> bool {
        self.thread.as_ref().is_none_or(JoinHandle::is_finished)
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The text of a link's state for the bridge's `status` reply.
pub fn describe(link: &Link) -> Value {
    let s = link.state();
    let mut b = Bottle::new()
        .with(Value::String(link.label.clone()))
        .with(Value::String(
            if s.connected { "connected" } else { "waiting" }.into(),
        ))
        .with(Value::Int(s.messages as i64));
    if let Some(p) = s.problem {
        b.push(Value::String(p));
    }
    Value::List(b)
}

/// A context (iceoryx2 node) of a link's own, named `<module>/<label>`.
///
/// # Errors
/// Why the name or the node is refused.
pub fn context(domain: &Domain, module: &str, label: &str) -> Result<Context, String> {
    let name = ModuleName::new(&format!("{module}/{label}")).map_err(|e| e.to_string())?;
    Context::new(name, domain.clone()).map_err(|e| e.to_string())
}

/// A bridge's `status` reply: `[ack] ((link state messages [problem]) ...)`.
pub fn status_reply(links: &[Link]) -> Bottle {
    ack([Value::List(links.iter().map(describe).collect())])
}

/// Why a bridge must stop: the first of its links whose thread ended (it gave up).
pub fn stopped(links: &[Link]) -> Option<String> {
    links
        .iter()
        .find(|l| l.finished())
        .map(|l| format!("{} stopped", l.label))
}
