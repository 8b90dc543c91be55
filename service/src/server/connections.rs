//! The server's TCP connections, limited before any byte of HTTP/2 is read: at most
//! `--max-connections` in all and `--max-connections-per-ip` from one address (others are
//! closed as they are accepted), each closed when it sends nothing for `--handshake-timeout-s`
//! after it opens or for `--idle-timeout-s` later on (HTTP/2 keep-alive pings keep a live
//! client's connection busy). Accept errors (out of file descriptors) back off instead of
//! spinning.

use std::collections::HashMap;
use std::io;
use std::net::IpAddr;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::time::Sleep;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::server::{Connected, TcpConnectInfo};

/// How many connections the server takes and how long it waits for their bytes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConnectionLimits {
    pub(crate) total: usize,
    pub(crate) per_ip: usize,
    /// Time a new connection has to send its first bytes.
    pub(crate) handshake: Duration,
    /// Time a connection may send nothing afterwards.
    pub(crate) idle: Duration,
}

/// The open connections per address.
#[derive(Debug, Default)]
struct Tracker {
    open: Mutex<(usize, HashMap<IpAddr, usize>)>,
}

/// One admitted connection's place; dropping it frees the place.
#[derive(Debug)]
struct Place {
    tracker: Arc<Tracker>,
    ip: IpAddr,
}

impl Tracker {
    fn admit(self: &Arc<Self>, ip: IpAddr, limits: &ConnectionLimits) -> Option<Place> {
        let mut open = self.open.lock().ok()?;
        let from_ip = open.1.get(&ip).copied().unwrap_or(0);
        if open.0 >= limits.total || from_ip >= limits.per_ip {
            return None;
        }
        open.0 += 1;
        *open.1.entry(ip).or_insert(0) += 1;
        Some(Place { tracker: self.clone(), ip })
    }
}

impl Drop for Place {
    fn drop(&mut self) {
        if let Ok(mut open) = self.tracker.open.lock() {
            open.0 -= 1;
            if let Some(n) = open.1.get_mut(&self.ip) {
                *n -= 1;
                if *n == 0 {
                    open.1.remove(&self.ip);
                }
            }
        }
    }
}

/// An admitted TCP connection that ends itself when its client falls silent.
#[derive(Debug)]
pub(crate) struct Connection {
    stream: TcpStream,
    _place: Place,
    silence: Pin<Box<Sleep>>,
    idle: Duration,
}

impl Connected for Connection {
    type ConnectInfo = TcpConnectInfo;

    fn connect_info(&self) -> Self::ConnectInfo {
        self.stream.connect_info()
    }
}

impl AsyncRead for Connection {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        match Pin::new(&mut self.stream).poll_read(cx, buf) {
            Poll::Ready(Ok(())) => {
                if buf.filled().len() > before {
                    let next = tokio::time::Instant::now() + self.idle;
                    self.silence.as_mut().reset(next);
                }
                Poll::Ready(Ok(()))
            }
            Poll::Pending if self.silence.as_mut().poll(cx).is_ready() => {
                Poll::Ready(Err(io::Error::new(io::ErrorKind::TimedOut, "the client sent nothing for too long")))
            }
            other => other,
        }
    }
}

impl AsyncWrite for Connection {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.stream).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.stream).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }
}

/// Says at most once every 10 s that connections are being refused, with how many.
#[derive(Debug)]
struct RefusalLog {
    since: Instant,
    refused: u64,
}

impl RefusalLog {
    fn note(&mut self, limits: &ConnectionLimits) {
        self.refused += 1;
        if self.since.elapsed() >= Duration::from_secs(10) {
            tracing::warn!(
                refused = self.refused,
                "connections refused: the server holds --max-connections {} / --max-connections-per-ip {}",
                limits.total,
                limits.per_ip
            );
            (self.since, self.refused) = (Instant::now(), 0);
        }
    }
}

/// The admitted connections of `listener`, as the server's incoming stream; the accept loop
/// ends when the server stops taking connections.
pub(crate) fn admitted(listener: TcpListener, limits: ConnectionLimits) -> ReceiverStream<io::Result<Connection>> {
    let (sender, receiver) = tokio::sync::mpsc::channel(8);
    tokio::spawn(async move {
        let tracker = Arc::new(Tracker::default());
        let mut log = RefusalLog { since: Instant::now() - Duration::from_secs(60), refused: 0 };
        loop {
            let accepted = tokio::select! {
                _ = sender.closed() => return,
                accepted = listener.accept() => accepted,
            };
            let (stream, peer) = match accepted {
                Ok(accepted) => accepted,
                Err(e) => {
                    // Out of descriptors (or a transient error): wait rather than spin.
                    tracing::warn!("cannot accept a connection: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            };
            let Some(place) = tracker.admit(peer.ip(), &limits) else {
                log.note(&limits);
                continue;
            };
            let _ = stream.set_nodelay(true);
            let silence = Box::pin(tokio::time::sleep(limits.handshake));
            let connection = Connection { stream, _place: place, silence, idle: limits.idle };
            if sender.send(Ok(connection)).await.is_err() {
                return;
            }
        }
    });
    ReceiverStream::new(receiver)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_are_counted_per_address_and_in_all_and_come_back() {
        let limits =
            ConnectionLimits { total: 3, per_ip: 2, handshake: Duration::from_secs(1), idle: Duration::from_secs(1) };
        let tracker = Arc::new(Tracker::default());
        let (a, b): (IpAddr, IpAddr) = ("127.0.0.1".parse().expect("ip"), "127.0.0.2".parse().expect("ip"));
        let first = tracker.admit(a, &limits).expect("first");
        let second = tracker.admit(a, &limits).expect("second");
        assert!(tracker.admit(a, &limits).is_none(), "per address");
        let third = tracker.admit(b, &limits).expect("another address");
        assert!(tracker.admit(b, &limits).is_none(), "in all");
        drop((first, second, third));
        assert_eq!(tracker.open.lock().expect("lock").0, 0);
        assert!(tracker.open.lock().expect("lock").1.is_empty());
    }
}
