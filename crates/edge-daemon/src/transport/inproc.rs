//! The in-process backend: the [`super::Transport`] contract with mutexes and condvars.
//!
//! A service is a list of subscriber queues; a publisher copies each sample into every queue (bounded at
//! [`Qos::buffer`](super::Qos::buffer), preallocated) and signals its condvar. Used by tests, so the
//! ingest and publish code is checked without shared memory, and by anything that wants the daemon's
//! threads inside one process.

use std::any::Any;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use super::{
    MaintenanceReport, OnFull, Publisher, Subscriber, Transport, TransportError, WakeReport,
    WireType,
};

struct QueueState<T> {
    items: VecDeque<T>,
    notifications: u64,
    publishers_left: u64,
    woken: bool,
    closed: bool,
}

struct Queue<T> {
    state: Mutex<QueueState<T>>,
    /// Signalled when something arrives (or on wake).
    arrived: Condvar,
    /// Signalled when the subscriber takes something.
    room: Condvar,
    capacity: usize,
}

fn lock<X>(m: &Mutex<X>) -> MutexGuard<'_, X> {
    // A panic in another thread while holding the lock leaves plain data; keep going.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

struct Service<T> {
    queues: Mutex<Vec<Arc<Queue<T>>>>,
    publishers: Mutex<usize>,
}

type Registry = Arc<Mutex<HashMap<String, Arc<dyn Any + Send + Sync>>>>;
type Waker = Arc<dyn Fn() + Send + Sync>;

/// The in-process transport; clones share the same services.
#[derive(Clone, Default)]
pub struct InProcTransport {
    registry: Registry,
    wakers: Arc<Mutex<HashMap<String, Vec<Waker>>>>,
}

impl std::fmt::Debug for InProcTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InProcTransport").finish_non_exhaustive()
    }
}

impl InProcTransport {
    /// An empty set of services.
    pub fn new() -> Self {
        Self::default()
    }

    fn service<T: WireType>(&self, name: &str) -> Result<Arc<Service<T>>, TransportError> {
        if name.is_empty() {
            return Err(TransportError::Name {
                name: name.to_owned(),
            });
        }
        let mut reg = lock(&self.registry);
        let entry = reg
            .entry(name.to_owned())
            .or_insert_with(|| {
                Arc::new(Service::<T> {
                    queues: Mutex::new(Vec::new()),
                    publishers: Mutex::new(0),
                }) as Arc<dyn Any + Send + Sync>
            })
            .clone();
        entry
            .downcast::<Service<T>>()
            .map_err(|_| TransportError::Open {
                what: "service",
                name: name.to_owned(),
                detail: format!(
                    "it exists with another payload type than {}",
                    std::any::type_name::<T>()
                ),
            })
    }
}

/// A publisher of the in-process backend.
pub struct InProcPublisher<T: WireType> {
    service: Arc<Service<T>>,
    scratch: Box<T>,
    on_full: OnFull,
    undelivered: u64,
}

impl<T: WireType> Publisher<T> for InProcPublisher<T> {
    fn publish(&mut self, fill: &mut dyn FnMut(&mut T)) -> Result<usize, TransportError> {
        *self.scratch = T::default();
        fill(&mut self.scratch);
        // Under the service lock (no copy of the list: publishing allocates nothing). A subscriber being
        // dropped meanwhile waits for the lock; `Wait` is bounded, so it does not wait forever.
        let queues = lock(&self.service.queues);
        let mut reached = 0;
        for q in queues.iter() {
            let mut st = lock(&q.state);
            if st.closed {
                continue;
            }
            if st.items.len() >= q.capacity
                && let OnFull::Wait(limit) = self.on_full
            {
                let deadline = Instant::now() + limit;
                while st.items.len() >= q.capacity && !st.closed {
                    let now = Instant::now();
                    if now >= deadline {
                        break;
                    }
                    st = q
                        .room
                        .wait_timeout(st, deadline - now)
                        .unwrap_or_else(|e| e.into_inner())
                        .0;
                }
            }
            if st.closed {
                continue;
            }
            if st.items.len() >= q.capacity {
                self.undelivered += 1;
            } else {
                st.items.push_back(*self.scratch);
                reached += 1;
            }
            st.notifications += 1;
            drop(st);
            q.arrived.notify_all();
        }
        Ok(reached)
    }

    fn undelivered(&self) -> u64 {
        self.undelivered
    }

    fn subscribers(&self) -> usize {
        lock(&self.service.queues).len()
    }
}

impl<T: WireType> Drop for InProcPublisher<T> {
    fn drop(&mut self) {
        *lock(&self.service.publishers) -= 1;
        for q in lock(&self.service.queues).iter() {
            lock(&q.state).publishers_left += 1;
            q.arrived.notify_all();
        }
    }
}

/// A subscriber of the in-process backend.
pub struct InProcSubscriber<T: WireType> {
    service: Arc<Service<T>>,
    queue: Arc<Queue<T>>,
}

impl<T: WireType> Subscriber<T> for InProcSubscriber<T> {
    fn wait(&mut self, timeout: Duration) -> Result<WakeReport, TransportError> {
        let deadline = Instant::now() + timeout;
        let mut st = lock(&self.queue.state);
        while st.notifications == 0 && st.publishers_left == 0 && !st.woken {
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            st = self
                .queue
                .arrived
                .wait_timeout(st, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        let report = WakeReport {
            notifications: st.notifications,
            publishers_left: st.publishers_left,
            publishers_died: 0,
            woken: st.woken,
        };
        st.notifications = 0;
        st.publishers_left = 0;
        st.woken = false;
        Ok(report)
    }

    fn receive(&mut self, f: &mut dyn FnMut(&T)) -> Result<bool, TransportError> {
        let item = lock(&self.queue.state).items.pop_front();
        match item {
            Some(item) => {
                self.queue.room.notify_all();
                f(&item);
                Ok(true)
            }
            None => Ok(false),
        }
    }

    fn maintain(&mut self) -> MaintenanceReport {
        MaintenanceReport::default()
    }
}

impl<T: WireType> Drop for InProcSubscriber<T> {
    fn drop(&mut self) {
        lock(&self.queue.state).closed = true;
        self.queue.room.notify_all();
        lock(&self.service.queues).retain(|q| !Arc::ptr_eq(q, &self.queue));
    }
}

impl Transport for InProcTransport {
    type Publisher<T: WireType> = InProcPublisher<T>;
    type Subscriber<T: WireType> = InProcSubscriber<T>;

    fn publisher<T: WireType>(
        &self,
        service: &str,
        on_full: OnFull,
    ) -> Result<InProcPublisher<T>, TransportError> {
        let svc = self.service::<T>(service)?;
        {
            let mut n = lock(&svc.publishers);
            if *n >= T::QOS.max_publishers {
                return Err(TransportError::Open {
                    what: "publisher",
                    name: service.to_owned(),
                    detail: format!(
                        "the service has its maximum of {} publishers",
                        T::QOS.max_publishers
                    ),
                });
            }
            *n += 1;
        }
        Ok(InProcPublisher {
            service: svc,
            scratch: Box::default(),
            on_full,
            undelivered: 0,
        })
    }

    fn subscriber<T: WireType>(
        &self,
        service: &str,
    ) -> Result<InProcSubscriber<T>, TransportError> {
        let svc = self.service::<T>(service)?;
        let queue = Arc::new(Queue {
            state: Mutex::new(QueueState {
                items: VecDeque::with_capacity(T::QOS.buffer),
                notifications: 0,
                publishers_left: 0,
                woken: false,
                closed: false,
            }),
            arrived: Condvar::new(),
            room: Condvar::new(),
            capacity: T::QOS.buffer,
        });
        {
            let mut qs = lock(&svc.queues);
            if qs.len() >= T::QOS.max_subscribers {
                return Err(TransportError::Open {
                    what: "subscriber",
                    name: service.to_owned(),
                    detail: format!(
                        "the service has its maximum of {} subscribers",
                        T::QOS.max_subscribers
                    ),
                });
            }
            qs.push(queue.clone());
        }
        let weak = Arc::downgrade(&queue);
        lock(&self.wakers)
            .entry(service.to_owned())
            .or_default()
            .push(Arc::new(move || {
                if let Some(q) = weak.upgrade() {
                    lock(&q.state).woken = true;
                    q.arrived.notify_all();
                }
            }));
        Ok(InProcSubscriber {
            service: svc,
            queue,
        })
    }

    fn wake(&self, service: &str) -> Result<(), TransportError> {
        let wakers = lock(&self.wakers).get(service).cloned().unwrap_or_default();
        for w in wakers {
            w();
        }
        Ok(())
    }
}
