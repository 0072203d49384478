//! The connection layer of `texsearch serve`: the accept loop, the bounds
//! on connections and the timeouts a slow or hostile client meets, and the
//! shutdown with a deadline.
//!
//! Each accepted connection takes a slot: one of [`Limits::max_connections`]
//! in all and of [`Limits::max_connections_per_address`] for its client
//! address (an IPv6 address counts by its /64, the block one host is
//! usually given). A connection over either bound is closed at once,
//! unread and unanswered: the browser client retries a failed request, and
//! an attacker gets nothing to wait on. The others are served with hyper's
//! HTTP/1.1 server, which closes a connection whose request head is not
//! complete within [`Limits::header_timeout`] of its opening or of its
//! previous response (so an idle keep-alive connection is closed after as
//! long); a request body not received within [`Limits::body_timeout`] of
//! its head is refused. One address holding its maximum of half-sent
//! requests thus holds them for at most the header timeout and leaves the
//! other slots to everybody else.
//!
//! On shutdown the loop stops accepting, asks every connection to close
//! after its request in flight (idle ones close at once), waits for them
//! at most [`Limits::shutdown_timeout`] and then drops the rest. An event
//! that was acknowledged was fsync'ed before its answer left, so what a
//! dropped connection loses is only what its client will send again.
//!
//! What the requests mean is [`super::server`]'s; nothing here reads them.
//!
//! ```no_run
//! # async fn example(router: axum::Router) -> std::io::Result<()> {
//! use texsearch::online::listener::{serve_connections, Limits};
//! let listener = tokio::net::TcpListener::bind("127.0.0.1:8080").await?;
//! let stop = async {
//!     let _ = tokio::signal::ctrl_c().await;
//! };
//! let report = serve_connections(listener, router, &Limits::default(), stop).await;
//! eprintln!("{} connections dropped at the deadline", report.dropped);
//! # Ok(())
//! # }
//! ```

use std::collections::HashMap;
use std::future::Future;
use std::net::{IpAddr, Ipv6Addr};
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::Bytes;
use axum::Router;
use hyper::body::{Body, Frame, Incoming, SizeHint};
use hyper::service::Service as _;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tokio::task::JoinSet;

use crate::range::InRange;

/// The times in seconds `serve --header-timeout-s`, `--body-timeout-s`
/// and `--shutdown-timeout-s` take.
pub const TIMEOUT_S_RANGE: InRange<f64> = InRange::from_to(0.001, 86_400.0, "a time in seconds");

/// Default of [`Limits::header_timeout`].
pub const HEADER_TIMEOUT: Duration = Duration::from_secs(10);
/// Default of [`Limits::body_timeout`].
pub const BODY_TIMEOUT: Duration = Duration::from_secs(30);
/// Default of [`Limits::max_connections`]: half of the usual 1024 open
/// files a process may have, leaving the rest to the session files.
pub const MAX_CONNECTIONS: usize = 512;
/// Default of [`Limits::max_connections_per_address`]: room for a lab or
/// a household behind one address, each browser opening up to six.
pub const MAX_CONNECTIONS_PER_ADDRESS: usize = 128;
/// Default of [`Limits::shutdown_timeout`]: with the runtime's own
/// shutdown, the process ends within 5 s of Ctrl-C.
pub const SHUTDOWN_TIMEOUT: Duration = Duration::from_secs(3);
/// Pause after a failed accept (out of file descriptors, say) before the
/// next, so the loop does not spin.
const ACCEPT_RETRY: Duration = Duration::from_millis(100);

/// The bounds every connection is held to (docs/online.md, "Limits").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Time a connection has to send a complete request head, from its
    /// opening or its previous response; then it is closed.
    pub header_timeout: Duration,
    /// Time a request's body has to arrive, from its head; then the
    /// request is refused.
    pub body_timeout: Duration,
    /// Connections open at once, over all clients.
    pub max_connections: usize,
    /// Connections open at once from one client address (an IPv6 /64).
    pub max_connections_per_address: usize,
    /// Time the shutdown waits for requests in flight before it drops the
    /// connections left.
    pub shutdown_timeout: Duration,
}

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            header_timeout: HEADER_TIMEOUT,
            body_timeout: BODY_TIMEOUT,
            max_connections: MAX_CONNECTIONS,
            max_connections_per_address: MAX_CONNECTIONS_PER_ADDRESS,
            shutdown_timeout: SHUTDOWN_TIMEOUT,
        }
    }
}

/// How a [`serve_connections`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShutdownReport {
    /// Connections open when the shutdown began that closed within its
    /// deadline.
    pub drained: usize,
    /// Connections still open at the deadline, dropped.
    pub dropped: usize,
}

/// Serves `router` on every connection `listener` accepts, within
/// `limits`, until `stop` completes; then shuts down as the module
/// describes and says how.
pub async fn serve_connections(
    listener: TcpListener,
    router: Router,
    limits: &Limits,
    stop: impl Future<Output = ()>,
) -> ShutdownReport {
    let slots = Arc::new(Slots::new(
        limits.max_connections,
        limits.max_connections_per_address,
    ));
    let (closing, closing_rx) = watch::channel(false);
    let mut connections = JoinSet::new();
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(limits.header_timeout)
        .keep_alive(true);
    let mut stop = std::pin::pin!(stop);
    loop {
        let (stream, peer) = tokio::select! {
            () = &mut stop => break,
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(_) => {
                    tokio::time::sleep(ACCEPT_RETRY).await;
                    continue;
                }
            },
        };
        while connections.try_join_next().is_some() {}
        let Some(slot) = Slots::take(&slots, peer.ip()) else {
            drop(stream);
            continue;
        };
        let router = TowerToHyperService::new(router.clone());
        let body_timeout = limits.body_timeout;
        let service = hyper::service::service_fn(move |request: hyper::Request<Incoming>| {
            router.call(request.map(|body| TimedBody::new(body, body_timeout)))
        });
        let connection = http.serve_connection(TokioIo::new(stream), service);
        let mut closing = closing_rx.clone();
        connections.spawn(async move {
            let _slot = slot;
            let mut connection = std::pin::pin!(connection);
            tokio::select! {
                _ = connection.as_mut() => {}
                _ = closing.changed() => {
                    connection.as_mut().graceful_shutdown();
                    let _ = connection.await;
                }
            }
        });
    }
    drop(listener);
    let _ = closing.send(true);
    while connections.try_join_next().is_some() {}
    let open = connections.len();
    let _ = tokio::time::timeout(limits.shutdown_timeout, async {
        while connections.join_next().await.is_some() {}
    })
    .await;
    let dropped = connections.len();
    connections.shutdown().await;
    ShutdownReport {
        drained: open - dropped,
        dropped,
    }
}

/// How long the runtime waits for blocking tasks once the connections are
/// gone: with [`Limits::shutdown_timeout`], within 5 s of the signal.
pub const RUNTIME_SHUTDOWN: Duration = Duration::from_secs(1);

/// Completes at the first Ctrl-C (SIGINT) or SIGTERM; the handlers are
/// installed before it returns.
pub fn stop_signal() -> std::io::Result<impl std::future::Future<Output = ()>> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut interrupt = signal(SignalKind::interrupt())?;
        let mut terminate = signal(SignalKind::terminate())?;
        Ok(async move {
            tokio::select! {
                _ = interrupt.recv() => {}
                _ = terminate.recv() => {}
            }
        })
    }
    #[cfg(not(unix))]
    {
        Ok(async {
            let _ = tokio::signal::ctrl_c().await;
        })
    }
}

/// The connection counts, in all and per client address.
#[derive(Debug)]
struct Slots {
    max_total: usize,
    max_per_address: usize,
    open: Mutex<Open>,
}

#[derive(Debug, Default)]
struct Open {
    total: usize,
    per_address: HashMap<IpAddr, usize>,
}

/// One open connection's place in [`Slots`], given back when dropped.
#[derive(Debug)]
struct Slot {
    slots: Arc<Slots>,
    address: IpAddr,
}

impl Slots {
    fn new(max_total: usize, max_per_address: usize) -> Slots {
        Slots {
            max_total,
            max_per_address,
            open: Mutex::new(Open::default()),
        }
    }

    /// A slot for a connection from `peer`, or `None` when either bound
    /// is reached.
    fn take(slots: &Arc<Slots>, peer: IpAddr) -> Option<Slot> {
        let address = client_address(peer);
        let mut open = slots.open.lock().unwrap_or_else(|e| e.into_inner());
        let mine = open.per_address.get(&address).copied().unwrap_or(0);
        if open.total >= slots.max_total || mine >= slots.max_per_address {
            return None;
        }
        open.total += 1;
        open.per_address.insert(address, mine + 1);
        Some(Slot {
            slots: Arc::clone(slots),
            address,
        })
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut open = self.slots.open.lock().unwrap_or_else(|e| e.into_inner());
        open.total -= 1;
        if let Some(n) = open.per_address.get_mut(&self.address) {
            *n -= 1;
            if *n == 0 {
                open.per_address.remove(&self.address);
            }
        }
    }
}

/// The address a connection counts against: an IPv4 address (also when
/// written as IPv4-mapped IPv6) as it is, an IPv6 address by its /64.
fn client_address(peer: IpAddr) -> IpAddr {
    match peer {
        IpAddr::V4(v4) => IpAddr::V4(v4),
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => IpAddr::V4(v4),
            None => {
                let s = v6.segments();
                IpAddr::V6(Ipv6Addr::new(s[0], s[1], s[2], s[3], 0, 0, 0, 0))
            }
        },
    }
}

/// The request body did not arrive within [`Limits::body_timeout`].
#[derive(Debug, thiserror::Error)]
#[error("request body not received within {0:?}")]
pub struct BodyTimeout(Duration);

/// A request body that fails once its deadline has passed.
struct TimedBody {
    body: Incoming,
    deadline: Pin<Box<tokio::time::Sleep>>,
    timeout: Duration,
}

impl TimedBody {
    fn new(body: Incoming, timeout: Duration) -> TimedBody {
        TimedBody {
            body,
            deadline: Box::pin(tokio::time::sleep(timeout)),
            timeout,
        }
    }
}

impl Body for TimedBody {
    type Data = Bytes;
    type Error = axum::BoxError;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, axum::BoxError>>> {
        if let Poll::Ready(frame) = Pin::new(&mut self.body).poll_frame(cx) {
            return Poll::Ready(frame.map(|f| f.map_err(Into::into)));
        }
        match self.deadline.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Some(Err(BodyTimeout(self.timeout).into()))),
            Poll::Pending => Poll::Pending,
        }
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.body.size_hint()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ip(s: &str) -> IpAddr {
        s.parse().unwrap()
    }

    #[test]
    fn an_address_at_its_bound_leaves_the_others_served() {
        let slots = Arc::new(Slots::new(10, 3));
        let held: Vec<_> = (0..3)
            .map(|_| Slots::take(&slots, ip("192.0.2.1")).unwrap())
            .collect();
        assert!(Slots::take(&slots, ip("192.0.2.1")).is_none());
        assert!(Slots::take(&slots, ip("192.0.2.2")).is_some());
        drop(held);
        assert!(Slots::take(&slots, ip("192.0.2.1")).is_some());
    }

    #[test]
    fn the_total_bound_holds_over_all_addresses_and_slots_come_back() {
        let slots = Arc::new(Slots::new(4, 3));
        let a: Vec<_> = (0..3)
            .map(|_| Slots::take(&slots, ip("192.0.2.1")).unwrap())
            .collect();
        let b = Slots::take(&slots, ip("192.0.2.2")).unwrap();
        assert!(Slots::take(&slots, ip("192.0.2.3")).is_none());
        drop(b);
        assert!(Slots::take(&slots, ip("192.0.2.3")).is_some());
        drop(a);
        let open = slots.open.lock().unwrap();
        assert_eq!(open.total, 0);
        assert!(open.per_address.is_empty(), "{:?}", open.per_address);
    }

    #[test]
    fn an_ipv6_host_counts_by_its_slash_64_and_mapped_ipv4_as_ipv4() {
        assert_eq!(
            client_address(ip("2001:db8:1:2:aaaa::1")),
            client_address(ip("2001:db8:1:2:bbbb::2"))
        );
        assert_ne!(
            client_address(ip("2001:db8:1:2::1")),
            client_address(ip("2001:db8:1:3::1"))
        );
        assert_eq!(client_address(ip("::ffff:192.0.2.1")), ip("192.0.2.1"));
        let slots = Arc::new(Slots::new(10, 1));
        let _held = Slots::take(&slots, ip("2001:db8::1")).unwrap();
        assert!(Slots::take(&slots, ip("2001:db8::2")).is_none());
    }
}
