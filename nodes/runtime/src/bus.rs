//! Typed, event-driven iceoryx2 publish-subscribe between node processes.
//!
//! Each topic is an iceoryx2 publish-subscribe service plus an event service
//! of the same name: a publisher sends a sample and then notifies; a
//! subscriber sleeps on the event listener (no busy polling) and drains its
//! buffer when woken. Publishers block when a subscriber's buffer is full
//! (`RetryUntilDelivered`), so an as-fast-as-possible replay loses nothing.

use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::prelude::*;

/// The marker trait every message type on the bus implements (re-exported).
pub use iceoryx2::prelude::ZeroCopySend;

/// Raw IMU samples from `acquire`.
pub const IMU_RAW: &str = "mountnet/imu/raw";
/// Levelled 20 Hz samples from `preprocess`.
pub const IMU_LEVEL: &str = "mountnet/imu/level";
/// Raw yaw at 2 Hz from `infer`.
pub const YAW_RAW: &str = "mountnet/yaw/raw";
/// Smoothed estimate at 2 Hz from `smooth`.
pub const YAW_ESTIMATE: &str = "mountnet/yaw/estimate";
/// Per-node health.
pub const HEALTH: &str = "mountnet/health";
/// Commands to the stage nodes (e.g. reset the alignment).
pub const CMD: &str = "mountnet/cmd";

/// Longest a subscriber sleeps before it looks at its connections again.
pub const SUBSCRIBER_POLL: Duration = Duration::from_millis(250);

/// Buffer of each subscriber, samples (2.5 s of raw IMU at 200 Hz).
pub const SUBSCRIBER_BUFFER: usize = 512;

/// The iceoryx2 node of this process.
pub type Node = iceoryx2::node::Node<ipc::Service>;

/// Create this process's iceoryx2 node and remove what crashed nodes left behind.
pub fn open_node(name: &str) -> Result<Node> {
    quiet();
    let node = NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| anyhow!("node name '{name}': {e:?}"))?)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("cannot create iceoryx2 node '{name}': {e:?}"))?;
    cleanup_dead_nodes();
    Ok(node)
}

/// iceoryx2 warns that it uses its built-in defaults; that is intended here.
fn quiet() {
    set_log_level(LogLevel::Error);
}

/// Remove the shared-memory and socket files of nodes whose process died,
/// and the services that a crash left half-created
/// ([`cleanup_orphaned_services`]). Returns how many nodes and services
/// were cleaned up.
pub fn cleanup_dead_nodes() -> usize {
    quiet();
    let mut dead = Vec::new();
    let _ = Node::list(Config::global_config(), |state| {
        if let iceoryx2::node::NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    let n = dead.len();
    for d in dead {
        let _ = d.try_remove_stale_resources();
    }
    n + cleanup_orphaned_services(ORPHAN_MIN_AGE).len()
}

/// A service's static config without a dynamic one must be at least this
/// old to count as orphaned (iceoryx2's creation timeout is 0.5 s; a
/// service being created right now is younger).
pub const ORPHAN_MIN_AGE: Duration = Duration::from_secs(2);

/// Remove the services whose creation a crash cut short: a static config
/// file with no dynamic config behind it, older than `min_age`. iceoryx2
/// 0.10 leaves these behind when a process dies between the two (its issue
/// #1584), and every later open of the service then waits out the creation
/// timeout and fails with `HangsInCreation`. (A service whose last user is
/// removing it right now has lost its dynamic config too, and its static
/// one goes a moment later anyway.) Returns the names of the services
/// removed.
pub fn cleanup_orphaned_services(min_age: Duration) -> Vec<String> {
    quiet();
    let config = Config::global_config();
    let mut orphans = Vec::new();
    let _ = ipc::Service::list(config, |s| {
        if s.dynamic_details.is_none() {
            orphans.push((s.static_details.name().as_str().to_string(), s.static_details.service_hash().as_str().to_string()));
        }
        CallbackProgression::Continue
    });
    let g = &config.global;
    let dir = std::path::PathBuf::from(g.service_dir().as_str());
    let mut removed = Vec::new();
    for (name, hash) in orphans {
        let file = dir.join(format!("{}{hash}{}", g.prefix.as_str(), g.service.static_config_storage_suffix.as_str()));
        let old_enough = std::fs::metadata(&file).and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok()).is_some_and(|age| age >= min_age);
        if old_enough && std::fs::remove_file(&file).is_ok() {
            removed.push(name);
        }
    }
    removed
}

fn service_name(topic: &str) -> Result<ServiceName> {
    ServiceName::new(topic).map_err(|e| anyhow!("service name '{topic}': {e:?}"))
}

/// Publishes `T` on a topic and wakes its subscribers.
pub struct BusPublisher<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    topic: String,
}

fn pubsub<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
    node: &Node,
    topic: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>> {
    node.service_builder(&service_name(topic)?)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .enable_safe_overflow(false)
        .max_publishers(8)
        .max_subscribers(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| anyhow!("cannot open service '{topic}': {e:?}"))
}

fn event(node: &Node, topic: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>> {
    node.service_builder(&service_name(topic)?)
        .event()
        .max_notifiers(8)
        .max_listeners(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| anyhow!("cannot open event service '{topic}': {e:?}"))
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> BusPublisher<T> {
    /// Open (or create) the topic and a publisher on it.
    pub fn new(node: &Node, topic: &str) -> Result<Self> {
        let service = pubsub::<T>(node, topic)?;
        let publisher = service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(|e| anyhow!("cannot create publisher on '{topic}': {e:?}"))?;
        let notifier = event(node, topic)?
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("cannot create notifier on '{topic}': {e:?}"))?;
        Ok(BusPublisher { publisher, notifier, service, topic: topic.to_string() })
    }

    /// Send one message (copied into shared memory once) and wake the subscribers.
    pub fn send(&self, msg: &T) -> Result<()> {
        let sample = self.publisher.loan_uninit().map_err(|e| anyhow!("loan on '{}': {e:?}", self.topic))?;
        sample.write_payload(*msg).send().map_err(|e| anyhow!("send on '{}': {e:?}", self.topic))?;
        self.notifier.notify().map_err(|e| anyhow!("notify on '{}': {e:?}", self.topic))?;
        Ok(())
    }

    /// Subscribers currently connected.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Wait until at least `n` subscribers are connected (a subscriber misses
    /// samples sent before it connected), or fail after `timeout`.
    ///
    /// A subscriber completes its side of a new connection only on its next
    /// `receive`; until then a full buffer drops samples instead of blocking.
    /// Subscribers here call `receive` at least every [`SUBSCRIBER_POLL`], so
    /// this waits that long (plus margin) after they appear.
    pub fn wait_for_subscribers(&self, node: &Node, n: usize, timeout: Duration) -> Result<()> {
        let start = std::time::Instant::now();
        while self.subscribers() < n {
            if start.elapsed() > timeout {
                return Err(anyhow!("'{}': only {} of {n} subscribers connected after {timeout:?}", self.topic, self.subscribers()));
            }
            if node.wait(Duration::from_millis(10)).is_err() {
                return Err(anyhow!("interrupted while waiting for subscribers on '{}'", self.topic));
            }
        }
        if node.wait(SUBSCRIBER_POLL + Duration::from_millis(100)).is_err() {
            return Err(anyhow!("interrupted while waiting for subscribers on '{}'", self.topic));
        }
        Ok(())
    }
}

/// Receives `T` from a topic, sleeping on its event between bursts.
pub struct BusSubscriber<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    topic: String,
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> BusSubscriber<T> {
    /// Open (or create) the topic and a subscriber on it.
    pub fn new(node: &Node, topic: &str) -> Result<Self> {
        let subscriber = pubsub::<T>(node, topic)?
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(|e| anyhow!("cannot create subscriber on '{topic}': {e:?}"))?;
        let listener = event(node, topic)?
            .listener_builder()
            .create()
            .map_err(|e| anyhow!("cannot create listener on '{topic}': {e:?}"))?;
        Ok(BusSubscriber { subscriber, listener, topic: topic.to_string() })
    }

    /// Sleep until woken or `timeout` (at most [`SUBSCRIBER_POLL`]), then hand
    /// every buffered message to `f`. Returns the number of messages handled.
    /// A termination signal ends the wait early without an error.
    pub fn wait_and_drain(&self, timeout: Duration, mut f: impl FnMut(&T) -> Result<()>) -> Result<usize> {
        match self.listener.timed_wait(|_| {}, timeout.min(SUBSCRIBER_POLL)) {
            Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {}
            Err(e) => return Err(anyhow!("wait on '{}': {e:?}", self.topic)),
        }
        self.drain(&mut f)
    }

    /// The event listener, to attach to a WaitSet that waits on several topics.
    pub fn listener(&self) -> &iceoryx2::port::listener::Listener<ipc::Service> {
        &self.listener
    }

    /// Consume pending wake-ups without waiting, then drain like [`Self::drain`].
    pub fn ack_and_drain(&self, f: impl FnMut(&T) -> Result<()>) -> Result<usize> {
        let _ = self.listener.try_wait(|_| {});
        self.drain(f)
    }

    /// Hand every buffered message to `f` without waiting.
    pub fn drain(&self, mut f: impl FnMut(&T) -> Result<()>) -> Result<usize> {
        let mut n = 0;
        while let Some(sample) = self.subscriber.receive().map_err(|e| anyhow!("receive on '{}': {e:?}", self.topic))? {
            f(&*sample).with_context(|| format!("handling a message from '{}'", self.topic))?;
            n += 1;
        }
        Ok(n)
    }
}
