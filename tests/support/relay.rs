//! A delaying TCP relay between namespaces: it listens in one namespace (the switch's, see
//! [`super::netns`]) and forwards each connection to a target, holding every byte for half the
//! round trip, plus or minus a jitter, in each direction. This kernel has no netem; a relay of
//! the test's own gives the delay. The bytes keep their order (a chunk is never released before
//! the one read before it), as TCP's would. The delay can be changed while connections are open.

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

/// How often a blocked accept or read looks at the stop flag.
const POLL: Duration = Duration::from_millis(20);

/// The delay a relay applies: a round trip, and the jitter of each direction's half.
#[derive(Clone, Copy, Debug, Default)]
pub struct Delay {
    pub round_trip: Duration,
    pub jitter: Duration,
}

pub struct Relay {
    pub listen: SocketAddr,
    /// The round trip and jitter, in microseconds.
    delay: Arc<(AtomicU64, AtomicU64)>,
    stop: Arc<AtomicBool>,
    conns: Arc<Mutex<Vec<TcpStream>>>,
}

/// Moves the calling thread into the network namespace `ns` (sockets it makes from then on, and
/// threads it starts, are that namespace's).
fn enter(ns: &str) {
    let f = std::fs::File::open(super::netns::Net::ns_path(ns))
        .unwrap_or_else(|e| panic!("namespace {ns}: {e}"));
    // SAFETY: setns on a file descriptor we own; it changes this thread only.
    let r = unsafe { libc::setns(f.as_raw_fd(), libc::CLONE_NEWNET) };
    assert_eq!(r, 0, "setns {ns}: {}", std::io::Error::last_os_error());
}

impl Relay {
    /// Listens on `listen` inside namespace `ns` and forwards to `target` (reached from `ns`).
    pub fn start(ns: &str, listen: SocketAddr, target: SocketAddr, delay: Delay) -> Relay {
        let d = Arc::new((
            AtomicU64::new(delay.round_trip.as_micros() as u64),
            AtomicU64::new(delay.jitter.as_micros() as u64),
        ));
        let stop = Arc::new(AtomicBool::new(false));
        let conns: Arc<Mutex<Vec<TcpStream>>> = Arc::default();
        let (ready_tx, ready_rx) = mpsc::channel();
        let (ns2, d2, s2, c2) = (ns.to_string(), d.clone(), stop.clone(), conns.clone());
        std::thread::spawn(move || {
            enter(&ns2);
            let listener = TcpListener::bind(listen).unwrap_or_else(|e| panic!("{listen}: {e}"));
            listener.set_nonblocking(true).unwrap();
            ready_tx.send(()).unwrap();
            let mut seed = 0x9e37_79b9_7f4a_7c15_u64 ^ u64::from(listen.port());
            while !s2.load(Ordering::SeqCst) {
                match listener.accept() {
                    Ok((client, _)) => {
                        client.set_nonblocking(false).unwrap();
                        let Ok(server) = TcpStream::connect_timeout(&target, POLL * 50) else {
                            continue; // the target is cut off: the client sees its link close
                        };
                        for s in [&client, &server] {
                            let _ = s.set_nodelay(true);
                            let _ = s.set_read_timeout(Some(POLL));
                            c2.lock().unwrap().push(s.try_clone().unwrap());
                        }
                        seed = seed.wrapping_add(1);
                        let (a, b) = (client.try_clone().unwrap(), server.try_clone().unwrap());
                        pump(a, b, d2.clone(), s2.clone(), seed);
                        pump(server, client, d2.clone(), s2.clone(), seed ^ 0xff);
                    }
                    Err(_) => std::thread::sleep(POLL / 4),
                }
            }
        });
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("the relay listens");
        Relay {
            listen,
            delay: d,
            stop,
            conns,
        }
    }

    /// Changes the delay; bytes already held keep their release time.
    pub fn set(&self, delay: Delay) {
        self.delay
            .0
            .store(delay.round_trip.as_micros() as u64, Ordering::SeqCst);
        self.delay
            .1
            .store(delay.jitter.as_micros() as u64, Ordering::SeqCst);
    }

    pub fn endpoint(&self) -> String {
        format!("tcp/{}", self.listen)
    }
}

/// A small deterministic generator for the jitter (xorshift64*).
fn next(state: &mut u64) -> u64 {
    *state ^= *state >> 12;
    *state ^= *state << 25;
    *state ^= *state >> 27;
    state.wrapping_mul(0x2545_f491_4f6c_dd1d)
}

/// One direction: a reader stamps each chunk with its release time (now + half the round trip
/// + a jitter in [-jitter, +jitter], never before the previous chunk's), a writer sends it then.
fn pump(
    mut from: TcpStream,
    mut to: TcpStream,
    delay: Arc<(AtomicU64, AtomicU64)>,
    stop: Arc<AtomicBool>,
    mut seed: u64,
) {
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    let writer_to = to.try_clone().unwrap();
    std::thread::spawn(move || {
        let mut to = writer_to;
        for (at, chunk) in rx {
            let now = Instant::now();
            if at > now {
                std::thread::sleep(at - now);
            }
            if to.write_all(&chunk).is_err() {
                break;
            }
        }
        let _ = to.shutdown(Shutdown::Write);
    });
    std::thread::spawn(move || {
        let mut buf = vec![0u8; 64 * 1024];
        let mut last = Instant::now();
        seed |= 1;
        loop {
            if stop.load(Ordering::SeqCst) {
                break;
            }
            match from.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    let half = delay.0.load(Ordering::SeqCst) / 2;
                    let jitter = delay.1.load(Ordering::SeqCst);
                    let offset = if jitter == 0 {
                        0
                    } else {
                        (next(&mut seed) % (2 * jitter + 1)) as i64 - jitter as i64
                    };
                    let hold = Duration::from_micros((half as i64 + offset).max(0) as u64);
                    last = last.max(Instant::now() + hold);
                    if tx.send((last, buf[..n].to_vec())).is_err() {
                        break;
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(_) => break,
            }
        }
        // The writer sends what it holds, then closes its side.
        drop(tx);
        let _ = from.shutdown(Shutdown::Read);
        let _ = to.flush();
    });
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for c in self.conns.lock().unwrap().drain(..) {
            let _ = c.shutdown(Shutdown::Both);
        }
    }
}
