//! The module runtime, modelled on YARP's `RFModule`: configure, periodic or event-driven
//! update, respond to RPC, interrupt, close.
//!
//! [`run`] owns the loop. It waits in one iceoryx2 wait set on the module's RPC port, its
//! period and the inputs it names, so a module never spins; SIGINT and SIGTERM end the wait
//! like any other event, and `interrupt` and `close` always run.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

use crate::bottle::{Bottle, Value, Vocab};
use crate::config::{ConfigError, ModuleArgs, ResourceFinder, load_settings};
use crate::domain::Domain;
use crate::error::{PortError, PortErrorKind, transport};
use crate::message::Message;
use crate::name::{ModuleName, PortName};
use crate::rpc::{RpcServer, nack};
use crate::stream::{
    Publisher, PublisherBuilder, Subscriber, SubscriberBuilder, drain, wake_listener,
};

/// The reply to an RPC command that a module parses with its own grammar: `parsed` is
/// `Ok(None)` for words that are not the module's (the runtime then answers the built-in
/// ones), and every error (of parsing or of `answer`) becomes `[nack] "reason"`.
pub fn reply_to<C>(
    parsed: Result<Option<C>, String>,
    answer: impl FnOnce(C) -> Result<Reply, String>,
) -> Reply {
    match parsed {
        Ok(Some(command)) => answer(command).unwrap_or_else(|reason| Reply::Send(nack(&reason))),
        Ok(None) => Reply::Unknown,
        Err(reason) => Reply::Send(nack(&reason)),
    }
}

/// A module's own failure, boxed with its typed source.
pub type ModuleError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Whether the loop goes on after an update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep running.
    Continue,
    /// Stop the module (as `updateModule` returning false).
    Stop,
}

/// A module's answer to an RPC command.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// Send this reply and keep running.
    Send(Bottle),
    /// Send this reply, then stop the module.
    SendAndStop(Bottle),
    /// The command is not the module's: the runtime answers the built-in words (`quit`,
    /// `exit`, `bye`, `help`) or refuses it.
    Unknown,
}

/// The environment a module runs in: its name, node and domain.
#[derive(Debug)]
pub struct Context {
    name: ModuleName,
    node: Node<ipc::Service>,
    domain: Domain,
}

impl Context {
    /// Creates the node of a module called `name` in `domain`, removing stale resources of
    /// dead processes first.
    ///
    /// # Errors
    /// [`PortError`] when the node cannot be created.
    pub fn new(name: ModuleName, domain: Domain) -> Result<Self, PortError> {
        let label = name.as_str().trim_start_matches('/').replace('/', ".");
        let node = domain.node(&label)?;
        Ok(Self { name, node, domain })
    }

    /// The module's name (its port prefix).
    pub fn name(&self) -> &ModuleName {
        &self.name
    }

    /// The iceoryx2 node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// The domain.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// The module's port `<name><suffix>`.
    ///
    /// # Errors
    /// [`PortError`] when the joined name is invalid.
    pub fn port(&self, suffix: &str) -> Result<PortName, PortError> {
        self.name
            .port(suffix)
            .map_err(|e| PortError::new(format!("{}{suffix}", self.name), e.into()))
    }

    /// A writer on any port (absolute name).
    ///
    /// # Errors
    /// As [`PublisherBuilder::create`].
    pub fn publisher<M: Message>(&self, name: &str) -> Result<PublisherBuilder<'_, M>, PortError> {
        let name = PortName::new(name).map_err(|e| PortError::new(name, e.into()))?;
        Ok(PublisherBuilder::new(&self.node, name))
    }

    /// A reader of any port (absolute name).
    ///
    /// # Errors
    /// As [`SubscriberBuilder::create`].
    pub fn subscriber<M: Message>(
        &self,
        name: &str,
    ) -> Result<SubscriberBuilder<'_, M>, PortError> {
        let name = PortName::new(name).map_err(|e| PortError::new(name, e.into()))?;
        Ok(SubscriberBuilder::new(&self.node, name))
    }

    /// Opens a writer on the port with the given name, with default settings.
    ///
    /// # Errors
    /// As [`PublisherBuilder::create`].
    pub fn open_publisher<M: Message>(&self, name: &str) -> Result<Publisher<M>, PortError> {
        self.publisher(name)?.create()
    }

    /// Opens a reader of the port with the given name, with default settings.
    ///
    /// # Errors
    /// As [`SubscriberBuilder::create`].
    pub fn open_subscriber<M: Message>(&self, name: &str) -> Result<Subscriber<M>, PortError> {
        self.subscriber(name)?.create()
    }
}

/// A long-running module, as YARP's `RFModule`.
///
/// Hooks run on one thread, in this order: [`Module::configure`] once, then
/// [`Module::update`] every [`Module::period`] and whenever an input of
/// [`Module::wake_on`] receives data, interleaved with [`Module::respond`] for each RPC
/// command; on `quit`, a signal or [`Flow::Stop`]: [`Module::interrupt`], then
/// [`Module::close`].
pub trait Module: Sized {
    /// The module's settings: a serde struct whose `Default` matches the C++ original.
    type Settings: Serialize + DeserializeOwned + Default + Debug;

    /// The default `--name` (e.g. `/SFM`).
    const DEFAULT_NAME: &'static str;

    /// The default `--name` for these settings, when it depends on them (one instance per
    /// arm: `/cartesianSolver/right_arm`); [`Module::DEFAULT_NAME`] otherwise.
    fn default_name(_settings: &Self::Settings) -> String {
        Self::DEFAULT_NAME.to_owned()
    }

    /// The suffix of the RPC port (`/rpc`; yarpdataplayer uses `/rpc:i`).
    const RPC_SUFFIX: &'static str = "/rpc";

    /// Opens ports and builds the module's state. Runs once, before anything else.
    ///
    /// # Errors
    /// Any failure ends the program with a message; `close` is not called.
    fn configure(ctx: &Context, settings: Self::Settings) -> Result<Self, ModuleError>;

    /// How often [`Module::update`] runs; `None` for only on input (or never). Default 1 s,
    /// as `RFModule::getPeriod`.
    fn period(&self) -> Option<Duration> {
        Some(Duration::from_secs(1))
    }

    /// Input ports whose data wakes the module up (its readers are drained in `update`).
    fn wake_on(&self) -> Vec<PortName> {
        Vec::new()
    }

    /// Does one step of work: read inputs, compute, publish. A module that only answers RPC
    /// keeps the default, which does nothing.
    ///
    /// # Errors
    /// A failure stops the module (after `interrupt` and `close`) and is reported.
    fn update(&mut self, _ctx: &Context) -> Result<Flow, ModuleError> {
        Ok(Flow::Continue)
    }

    /// Answers an RPC command.
    fn respond(&mut self, _ctx: &Context, _command: &Bottle) -> Reply {
        Reply::Unknown
    }

    /// The commands `help` lists.
    fn help(&self) -> Vec<String> {
        Vec::new()
    }

    /// Unblocks whatever the module waits on; runs when the module is asked to stop.
    fn interrupt(&mut self, _ctx: &Context) {}

    /// Releases resources and flushes files; runs last.
    ///
    /// # Errors
    /// Reported after the module stopped.
    fn close(&mut self, _ctx: &Context) -> Result<(), ModuleError> {
        Ok(())
    }
}

/// Why a module ended with an error.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The configuration was invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A port could not be opened or failed.
    #[error(transparent)]
    Port(#[from] PortError),
    /// `configure` failed.
    #[error("configure failed: {0}")]
    Configure(#[source] ModuleError),
    /// `update` failed.
    #[error("update failed: {0}")]
    Update(#[source] ModuleError),
    /// `close` failed.
    #[error("close failed: {0}")]
    Close(#[source] ModuleError),
}

/// How a module ended without error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// `quit` over RPC or [`Flow::Stop`].
    Stopped,
    /// SIGINT or SIGTERM.
    Signal,
}

/// Resolves the settings of module `M` from its arguments: defaults, `--from` file (found by
/// `finder`), then overrides.
///
/// # Errors
/// [`ConfigError`] for a missing or invalid file or a bad override.
pub fn resolve_settings<M: Module>(
    args: &ModuleArgs,
    finder: &ResourceFinder,
) -> Result<M::Settings, ConfigError> {
    let file = match &args.from {
        Some(f) => Some(finder.find(f, args.context.as_deref())?),
        None => None,
    };
    let settings = load_settings::<M::Settings>(file.as_deref(), &args.overrides)?;
    log::debug!("settings: {settings:?}");
    Ok(settings)
}

/// Runs module `M` to the end: resolve settings, configure, loop, interrupt, close.
///
/// # Errors
/// [`RuntimeError`] for bad configuration, port failures and module failures.
pub fn run<M: Module>(args: &ModuleArgs, finder: &ResourceFinder) -> Result<Ending, RuntimeError> {
    let settings = resolve_settings::<M>(args, finder)?;
    let name_text = args
        .name
        .clone()
        .unwrap_or_else(|| M::default_name(&settings));
    let name =
        ModuleName::new(&name_text).map_err(|e| PortError::new(name_text.as_str(), e.into()))?;
    let domain = Domain::from_option(args.domain.as_deref())?;
    let ctx = Context::new(name, domain)?;
    let module = M::configure(&ctx, settings).map_err(RuntimeError::Configure)?;
    run_configured(&ctx, module)
}

/// The `main` of a module binary, once its logger is installed: reads the arguments and
/// `$IOLITE_DOMAIN` ([`ModuleArgs::from_env`]), prints `usage` for `--help`, finds the
/// configuration on the standard search path, runs the module and maps the outcome to an
/// exit code (0 on a clean stop or a signal, 1 on failure, 2 on a bad command line), with
/// the error printed as `program: message`.
pub fn module_main<M: Module>(program: &str, usage: &str) -> std::process::ExitCode {
    use std::process::ExitCode;
    let args = match ModuleArgs::from_env() {
        Ok(args) if args.help => {
            println!("{usage}");
            return ExitCode::SUCCESS;
        }
        Ok(args) => args,
        Err(e) => {
            eprintln!("{program}: {e}");
            return ExitCode::from(2);
        }
    };
    let finder = ResourceFinder::standard(|k| std::env::var(k).ok());
    match run::<M>(&args, &finder) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{program}: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Runs an already configured module (for callers that build it themselves, such as tests).
///
/// # Errors
/// As [`run`], minus configuration.
pub fn run_configured<M: Module>(ctx: &Context, mut module: M) -> Result<Ending, RuntimeError> {
    let rpc = RpcServer::create(ctx.node(), ctx.port(M::RPC_SUFFIX)?)?;
    let inputs: Vec<Listener<ipc::Service>> = module
        .wake_on()
        .iter()
        .map(|p| wake_listener(ctx.node(), p.as_str()))
        .collect::<Result<_, _>>()?;
    log::info!("{} running", ctx.name());
    let outcome = event_loop(ctx, &mut module, &rpc, &inputs);
    module.interrupt(ctx);
    let closed = module.close(ctx).map_err(RuntimeError::Close);
    log::info!("{} closed", ctx.name());
    let ending = outcome?;
    closed?;
    Ok(ending)
}

fn event_loop<M: Module>(
    ctx: &Context,
    module: &mut M,
    rpc: &RpcServer,
    inputs: &[Listener<ipc::Service>],
) -> Result<Ending, RuntimeError> {
    let waitset_err = |e: &dyn std::fmt::Debug| {
        RuntimeError::Port(PortError::new(
            ctx.name().as_str(),
            PortErrorKind::Event(format!("wait set: {e:?}").into()),
        ))
    };
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| {
            RuntimeError::Port(PortError::new(
                ctx.name().as_str(),
                PortErrorKind::Event(transport(e)),
            ))
        })?;
    let rpc_guard = waitset
        .attach_notification(rpc.listener())
        .map_err(|e| waitset_err(&e))?;
    let tick_guard = match module.period() {
        Some(p) => Some(
            waitset
                .attach_interval(p.max(Duration::from_micros(100)))
                .map_err(|e| waitset_err(&e))?,
        ),
        None => None,
    };
    let input_guards = inputs
        .iter()
        .map(|l| waitset.attach_notification(l))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| waitset_err(&e))?;

    // A first update right away, as RFModule runs updateModule immediately after configure.
    if module.update(ctx).map_err(RuntimeError::Update)? == Flow::Stop {
        return Ok(Ending::Stopped);
    }
    let mut stop = false;
    loop {
        let mut want_update = false;
        let mut want_rpc = false;
        let result = waitset
            .wait_and_process_once(|id| {
                if id.has_event_from(&rpc_guard) {
                    want_rpc = true;
                }
                if tick_guard.as_ref().is_some_and(|g| id.has_event_from(g)) {
                    want_update = true;
                }
                if input_guards.iter().any(|g| id.has_event_from(g)) {
                    want_update = true;
                }
                CallbackProgression::Continue
            })
            .map_err(|e| waitset_err(&e))?;
        match result {
            WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest => {
                return Ok(Ending::Signal);
            }
            WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled => {}
        }
        for input in inputs {
            drain(input, ctx.name().as_str())?;
        }
        if want_rpc {
            rpc.serve(|command| {
                let (reply, stops) = answer(ctx, module, command);
                stop |= stops;
                reply
            })?;
        }
        if stop {
            // The reply to `quit` sits in this process's shared memory: keep serving a moment
            // so the client can take it before the memory goes away with the process.
            let until = std::time::Instant::now() + QUIT_LINGER;
            while let Some(left) = until.checked_duration_since(std::time::Instant::now()) {
                rpc.serve_for(left, |_| nack("shutting down"))?;
            }
            return Ok(Ending::Stopped);
        }
        if want_update && module.update(ctx).map_err(RuntimeError::Update)? == Flow::Stop {
            return Ok(Ending::Stopped);
        }
    }
}

/// How long a module that was told to quit over RPC keeps its RPC port, so the reply
/// reaches the client.
const QUIT_LINGER: std::time::Duration = std::time::Duration::from_millis(150);

/// A module's reply to `command`, with the built-in words; the flag says "stop afterwards".
fn answer<M: Module>(ctx: &Context, module: &mut M, command: &Bottle) -> (Bottle, bool) {
    match module.respond(ctx, command) {
        Reply::Send(b) => (b, false),
        Reply::SendAndStop(b) => (b, true),
        Reply::Unknown => match command.command().as_deref() {
            Some("quit" | "exit" | "bye") => (
                Bottle::new().with(Value::Vocab(Vocab::new_const("bye"))),
                true,
            ),
            Some("help") => {
                let mut reply = Bottle::new().with(Value::Vocab(Vocab::HELP));
                for word in module.help() {
                    reply.push(word);
                }
                reply.push("quit");
                (reply, false)
            }
            _ => (nack(&format!("command not recognized: {command}")), false),
        },
    }
}
