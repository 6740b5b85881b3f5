//! The iceoryx2 shared-memory backend.
//!
//! Every logical service `NAME` is two iceoryx2 services opened by one helper with one set of QoS values
//! per type ([`super::WireType::QOS`]):
//! - `NAME`: publish-subscribe of the wire type; subscriber buffer [`Qos::buffer`](super::Qos::buffer)
//!   (iceoryx2's default of 2 would lose bursts), history 0, **safe overflow off**, so a full subscriber
//!   buffer is never a silent overwrite: iceoryx2 skips that subscriber, the publisher sees fewer
//!   receivers than subscribers and counts the difference, or with [`OnFull::Wait`] sends again after a
//!   pause while no subscriber at all got it (so nobody gets a sample twice). The
//!   count is by difference rather than iceoryx2's backpressure handler, which 0.10 did not call for a
//!   full subscriber here (a test showed it);
//! - `NAME/event`: the event service whose notifications wake subscribers. Event ids: [`EV_DATA`] after
//!   every sample, [`EV_WAKE`] from [`Transport::wake`], and iceoryx2's own [`EV_NOTIFIER_DROPPED`] /
//!   [`EV_NOTIFIER_DEAD`] when a publisher leaves cleanly / is found dead.
//!
//! Each endpoint owns its node (iceoryx2 ports of `ipc::Service` are not `Send`, so each thread opens its
//! own), created with signal handling disabled: the daemon handles its signals itself.
//!
//! **Configuration is explicit.** iceoryx2's own lookup (`./config/iceoryx2.toml` in the working
//! directory, then the home directory, then `/etc`) is never used: every node, and the node listing, get
//! a [`Config`] built here from iceoryx2's defaults with `root-path` = robodiag's runtime directory
//! ([`crate::runtime::runtime_dir`], checked by [`crate::runtime::prepare_runtime_dir`] before each node
//! is made: this user's, not writable by others) and the file prefix [`SHM_PREFIX`]. iceoryx2 makes
//! its directories there `0750` and its shared memory in `/dev/shm` `0600`, except its global node
//! counter, which it makes world-writable and robodiag then makes `0600`.
//! [`ShmTransport::cleanup_stale`] removes what crashed processes left behind; subscribers clean up dead
//! nodes on every [`Subscriber::maintain`] tick.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;

use super::{
    MaintenanceReport, OnFull, Publisher, Subscriber, Transport, TransportError, WakeReport,
    WireType,
};

/// Event id sent after every sample.
pub const EV_DATA: usize = 0;
/// Event id of [`Transport::wake`].
pub const EV_WAKE: usize = 252;
/// Event id iceoryx2 sends when a notifier is dropped (its publisher left cleanly).
pub const EV_NOTIFIER_DROPPED: usize = 253;
/// Event id iceoryx2 sends when a dead notifier is cleaned up (its publisher's process died).
pub const EV_NOTIFIER_DEAD: usize = 254;

/// The prefix of every file robodiag's iceoryx2 nodes create (in `/dev/shm` and the runtime directory).
pub const SHM_PREFIX: &str = "robodiag_";

/// The shared-memory transport. Holds a node-name stem and the iceoryx2 config; endpoints open their
/// own nodes.
#[derive(Debug, Clone)]
pub struct ShmTransport {
    node_name: String,
    runtime_dir: PathBuf,
    config: Result<Arc<Config>, String>,
}

/// A stale-resource report from [`ShmTransport::cleanup_stale`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StaleReport {
    /// Dead nodes found, with their name and pid as iceoryx2 recorded them.
    pub dead: Vec<String>,
    /// Of those, how many were removed.
    pub removed: usize,
    /// Nodes this process may not inspect (another user's).
    pub inaccessible: usize,
}

impl ShmTransport {
    /// A transport whose nodes are named `<node_name>-<role>`, with its files in robodiag's runtime
    /// directory ([`crate::runtime::runtime_dir`]). Sets iceoryx2's log level to `Error` unless
    /// `IOX2_LOG_LEVEL` says otherwise.
    pub fn new(node_name: &str) -> Self {
        Self::with_runtime_dir(node_name, &crate::runtime::runtime_dir())
    }

    /// A transport with its files in `dir` (made or checked when the first endpoint opens).
    pub fn with_runtime_dir(node_name: &str, dir: &std::path::Path) -> Self {
        set_log_level_from_env_or(LogLevel::Error);
        Self {
            node_name: node_name.to_owned(),
            runtime_dir: dir.to_owned(),
            config: iceoryx2_config(dir).map(Arc::new),
        }
    }

    /// The runtime directory (iceoryx2's `root-path`).
    pub fn runtime_dir(&self) -> &std::path::Path {
        &self.runtime_dir
    }

    /// Checks (or makes) the runtime directory and returns the config.
    ///
    /// # Errors
    ///
    /// [`TransportError::RuntimeDir`] naming the directory (and its owner when it is another
    /// user's), [`TransportError::Config`] when iceoryx2 refuses the path.
    pub fn prepare(&self) -> Result<&Config, TransportError> {
        let config = self
            .config
            .as_deref()
            .map_err(|detail| TransportError::Config {
                path: self.runtime_dir.clone(),
                detail: detail.clone(),
            })?;
        crate::runtime::prepare_runtime_dir(&self.runtime_dir)?;
        Ok(config)
    }

    fn node(&self, role: &str) -> Result<Node<ipc::Service>, TransportError> {
        let config = self.prepare()?;
        let name = format!("{}-{role}", self.node_name);
        let node_name =
            NodeName::new(&name).map_err(|_| TransportError::Name { name: name.clone() })?;
        NodeBuilder::new()
            .config(config)
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| TransportError::Open {
                what: "node",
                name,
                detail: e.to_string(),
            })
            .inspect(|_| tighten_global_mgmt())
    }

    /// Finds nodes whose process died without cleaning up (a crash, SIGKILL) and removes their shared
    /// memory and files. Run it at start; the report says what was found.
    ///
    /// # Errors
    ///
    /// [`TransportError::Io`] when the node list cannot be read, [`TransportError::RuntimeDir`] when
    /// the runtime directory is unusable.
    pub fn cleanup_stale(&self) -> Result<StaleReport, TransportError> {
        let config = self.prepare()?;
        let mut report = StaleReport::default();
        let mut dead_views = Vec::new();
        Node::<ipc::Service>::list(config, |state| {
            match state {
                NodeState::Dead(view) => dead_views.push(view),
                NodeState::Inaccessible(_) => report.inaccessible += 1,
                NodeState::Alive(_) | NodeState::Undefined(_) => {}
            }
            CallbackProgression::Continue
        })
        .map_err(|e| TransportError::Io {
            op: "list nodes",
            name: String::new(),
            detail: e.to_string(),
        })?;
        for view in dead_views {
            let who = match view.details() {
                Some(d) => format!(
                    "node {:?} (pid {})",
                    d.name().as_str(),
                    d.process_id().value()
                ),
                None => format!("node {:?}", view.id()),
            };
            if view.try_remove_stale_resources().is_ok() {
                report.removed += 1;
            }
            report.dead.push(who);
        }
        Ok(report)
    }
}

/// iceoryx2 creates its global node counter (`/dev/shm/<prefix>…_node.….global_mgmt`, 16 bytes)
/// world-writable, so that any user's nodes can share it; robodiag runs as one user, so the file is
/// made `0600` when this user owns it (another user could otherwise corrupt the node ids).
fn tighten_global_mgmt() {
    use std::os::unix::fs::{MetadataExt as _, PermissionsExt as _};
    let Ok(uid) = crate::runtime::current_uid() else {
        return;
    };
    let Ok(dir) = std::fs::read_dir(SHM_DIR) else {
        return;
    };
    for entry in dir.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else {
            continue;
        };
        if !(name.starts_with(SHM_PREFIX) && name.ends_with(".global_mgmt")) {
            continue;
        }
        if let Ok(m) = entry.metadata()
            && m.uid() == uid
            && m.mode() & 0o077 != 0
        {
            let _ = std::fs::set_permissions(entry.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";

/// iceoryx2's defaults with `root-path` = `dir` and the prefix [`SHM_PREFIX`]; no file is read.
fn iceoryx2_config(dir: &std::path::Path) -> Result<Config, String> {
    use std::os::unix::ffi::OsStrExt as _;
    let mut bytes = dir.as_os_str().as_bytes().to_vec();
    if bytes.last() != Some(&b'/') {
        bytes.push(b'/');
    }
    let root = Path::new(&bytes).map_err(|e| format!("not an iceoryx2 path: {e:?}"))?;
    let prefix = FileName::new(SHM_PREFIX.as_bytes()).map_err(|e| format!("{e:?}"))?;
    let mut config = Config::default();
    config.global.set_root_path(&root);
    config.global.prefix = prefix;
    Ok(config)
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|_| TransportError::Name {
        name: name.to_owned(),
    })
}

type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type EventSvc = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// Opens (or creates) both services of `name` with `T`'s QoS. Both sides use this, so they agree.
fn open_services<T: WireType>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<(PubSub<T>, EventSvc), TransportError> {
    let q = T::QOS;
    let pubsub = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(q.buffer)
        .history_size(0)
        .enable_safe_overflow(false)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_publishers + q.max_subscribers + 4)
        .open_or_create()
        .map_err(|e| TransportError::Open {
            what: "service",
            name: name.to_owned(),
            detail: e.to_string(),
        })?;
    let ev_name = format!("{name}/event");
    let event = node
        .service_builder(&service_name(&ev_name)?)
        .event()
        .max_notifiers(q.max_publishers + 2)
        .max_listeners(q.max_subscribers + 2)
        .max_nodes(q.max_publishers + q.max_subscribers + 4)
        .notifier_dropped_event(EventId::new(EV_NOTIFIER_DROPPED))
        .notifier_dead_event(EventId::new(EV_NOTIFIER_DEAD))
        .open_or_create()
        .map_err(|e| TransportError::Open {
            what: "service",
            name: ev_name,
            detail: e.to_string(),
        })?;
    Ok((pubsub, event))
}

/// A shared-memory publisher with its notifier.
pub struct ShmPublisher<T: WireType> {
    // Field order is drop order: ports before their services and node.
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    pubsub: PubSub<T>,
    _event: EventSvc,
    _node: Node<ipc::Service>,
    undelivered: Arc<AtomicU64>,
    on_full: OnFull,
    name: String,
}

impl<T: WireType> ShmPublisher<T> {
    /// Removes the resources of dead peers (a daemon killed with SIGKILL: its subscriber stays
    /// connected, and takes samples nobody will read, until some node cleans it up). Call it on a tick;
    /// `cleaned > 0` means a peer died since the last call.
    pub fn maintain(&self) -> MaintenanceReport {
        let s = self._node.try_cleanup_dead_nodes();
        MaintenanceReport {
            cleaned: s.cleanups,
            failed: s.failed_cleanups,
        }
    }
}

impl<T: WireType> Publisher<T> for ShmPublisher<T> {
    fn publish(&mut self, fill: &mut dyn FnMut(&mut T)) -> Result<usize, TransportError> {
        let subscribers = self.subscribers();
        let started = std::time::Instant::now();
        loop {
            let mut sample = self.publisher.loan().map_err(|e| TransportError::Io {
                op: "loan",
                name: self.name.clone(),
                detail: e.to_string(),
            })?;
            fill(sample.payload_mut());
            let reached = sample.send().map_err(|e| TransportError::Io {
                op: "send",
                name: self.name.clone(),
                detail: e.to_string(),
            })?;
            if reached > 0 {
                self.notifier
                    .notify_with_custom_event_id(EventId::new(EV_DATA))
                    .map_err(|e| TransportError::Io {
                        op: "notify",
                        name: self.name.clone(),
                        detail: e.to_string(),
                    })?;
            }
            let missed = subscribers.saturating_sub(reached);
            // A full subscriber buffer: iceoryx2 skips that subscriber. With `Wait`, try again (the
            // daemon drains its buffer quickly); otherwise, or after the limit, count the miss.
            let retry = match self.on_full {
                OnFull::Wait(limit) => missed > 0 && reached == 0 && started.elapsed() < limit,
                OnFull::Discard => false,
            };
            if !retry {
                self.undelivered.fetch_add(missed as u64, Ordering::Relaxed);
                return Ok(reached);
            }
            std::thread::sleep(Duration::from_micros(100));
        }
    }

    fn undelivered(&self) -> u64 {
        self.undelivered.load(Ordering::Relaxed)
    }

    fn subscribers(&self) -> usize {
        self.pubsub.dynamic_config().number_of_subscribers()
    }
}

/// A shared-memory subscriber with its listener.
pub struct ShmSubscriber<T: WireType> {
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    _pubsub: PubSub<T>,
    _event: EventSvc,
    node: Node<ipc::Service>,
    name: String,
}

impl<T: WireType> Subscriber<T> for ShmSubscriber<T> {
    fn wait(&mut self, timeout: Duration) -> Result<WakeReport, TransportError> {
        let mut report = WakeReport::default();
        let mut tally = |e: EventActivation| match e.id.as_value() {
            EV_WAKE => report.woken = true,
            EV_NOTIFIER_DROPPED => report.publishers_left += e.count,
            EV_NOTIFIER_DEAD => report.publishers_died += e.count,
            _ => report.notifications += e.count,
        };
        let res = if timeout.is_zero() {
            self.listener.try_wait(&mut tally)
        } else {
            self.listener.timed_wait(&mut tally, timeout)
        };
        match res {
            // A signal (the daemon's SIGTERM) interrupted the wait: a normal wake-up.
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(report),
            Err(e) => Err(TransportError::Io {
                op: "wait",
                name: self.name.clone(),
                detail: e.to_string(),
            }),
        }
    }

    fn receive(&mut self, f: &mut dyn FnMut(&T)) -> Result<bool, TransportError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                f(sample.payload());
                Ok(true)
            }
            Ok(None) => Ok(false),
            Err(e) => Err(TransportError::Io {
                op: "receive",
                name: self.name.clone(),
                detail: e.to_string(),
            }),
        }
    }

    fn maintain(&mut self) -> MaintenanceReport {
        let s = self.node.try_cleanup_dead_nodes();
        MaintenanceReport {
            cleaned: s.cleanups,
            failed: s.failed_cleanups,
        }
    }
}

impl Transport for ShmTransport {
    type Publisher<T: WireType> = ShmPublisher<T>;
    type Subscriber<T: WireType> = ShmSubscriber<T>;

    fn publisher<T: WireType>(
        &self,
        service: &str,
        on_full: OnFull,
    ) -> Result<ShmPublisher<T>, TransportError> {
        let node = self.node("pub")?;
        let (pubsub, event) = open_services::<T>(&node, service)?;
        let undelivered = Arc::new(AtomicU64::new(0));
        let publisher = pubsub
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| TransportError::Open {
                what: "publisher",
                name: service.to_owned(),
                detail: e.to_string(),
            })?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::Open {
                what: "notifier",
                name: service.to_owned(),
                detail: e.to_string(),
            })?;
        Ok(ShmPublisher {
            publisher,
            notifier,
            pubsub,
            _event: event,
            _node: node,
            undelivered,
            on_full,
            name: service.to_owned(),
        })
    }

    fn subscriber<T: WireType>(&self, service: &str) -> Result<ShmSubscriber<T>, TransportError> {
        let node = self.node("sub")?;
        let (pubsub, event) = open_services::<T>(&node, service)?;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(T::QOS.buffer)
            .create()
            .map_err(|e| TransportError::Open {
                what: "subscriber",
                name: service.to_owned(),
                detail: e.to_string(),
            })?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| TransportError::Open {
                what: "listener",
                name: service.to_owned(),
                detail: e.to_string(),
            })?;
        Ok(ShmSubscriber {
            subscriber,
            listener,
            _pubsub: pubsub,
            _event: event,
            node,
            name: service.to_owned(),
        })
    }

    fn wake(&self, service: &str) -> Result<(), TransportError> {
        let node = self.node("wake")?;
        let ev_name = format!("{service}/event");
        let event = node
            .service_builder(&service_name(&ev_name)?)
            .event()
            .open()
            .map_err(|e| TransportError::Open {
                what: "service",
                name: ev_name.clone(),
                detail: e.to_string(),
            })?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::Open {
                what: "notifier",
                name: ev_name.clone(),
                detail: e.to_string(),
            })?;
        notifier
            .notify_with_custom_event_id(EventId::new(EV_WAKE))
            .map_err(|e| TransportError::Io {
                op: "notify",
                name: ev_name,
                detail: e.to_string(),
            })?;
        Ok(())
    }
}
