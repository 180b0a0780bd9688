//! The live view: what a record writes, served while the run learns over the Foxglove WebSocket
//! protocol (subprotocol `foxglove.websocket.v1`), so that Foxglove shows the arm, the table,
//! the episodes and the interest map as they happen.
//!
//! Only the protocol's subset that a viewer of JSON channels needs: the server sends
//! `serverInfo` and `advertise` (every channel of the record, its JSON schema as the record has
//! it), a client sends `subscribe` and `unsubscribe`, and the server sends each subscribed
//! message as a binary `messageData` frame (opcode 0x01, the subscription's id as a little-endian
//! u32, the message's log time in nanoseconds as a little-endian u64, the JSON). No capability
//! (no client publishing, parameters, services or time) is offered.
//!
//! The messages are the record's own bytes: [`McapFile`](super::mcap_file) hands every channel
//! it adds and every message it writes to [`LiveServer::advertise`] and
//! [`LiveServer::publish`], so that nothing is encoded twice and the live view cannot differ from
//! the file. Publishing runs on the record's writer thread, never the learner's, and never
//! waits: with no subscription it is one atomic load; otherwise the message is copied once and
//! queued for each subscribed client, and a client whose queue is full (a slow client) loses it,
//! counted in [`LiveStats::dropped`]. A client is served by a thread of its own, which writes
//! its queue into its socket. So a slow, stuck or absent viewer changes nothing of the run.
//!
//! Plain synchronous sockets (tungstenite without TLS) rather than an async runtime or the
//! `foxglove` SDK: a few threads per process is all it takes, and it adds five small crates to
//! the build instead of about seventy.

use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use thiserror::Error;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::{Message, WebSocket};

/// The WebSocket subprotocol of Foxglove's protocol, which Foxglove asks for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The address `--live` serves on when given no address: loopback only, Foxglove's usual port.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Messages queued for one client before the next ones are dropped for it: a few 3D replays or
/// thousands of episodes, a few MB (tens with long procedural episodes) at worst.
const CLIENT_QUEUE: usize = 4096;

/// Connections served at once; those beyond are closed at once, so that a flood of connections
/// (a port scanner, when the server is exposed on purpose) cannot take the machine's threads.
const MAX_CONNECTIONS: usize = 16;

/// How long a client thread waits for the client's requests before it writes its queue again:
/// the live view's latency at worst, and its idle cost (a wake-up per interval and client).
const POLL: Duration = Duration::from_millis(5);

/// How long a connection may take to send its WebSocket handshake, and a write may block
/// before its client is dropped as dead.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);
const WRITE_TIMEOUT: Duration = Duration::from_secs(10);

/// Why the live server could not start.
#[derive(Debug, Error)]
pub enum LiveError {
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot start the live server's thread: {0}")]
    Thread(#[source] std::io::Error),
}

/// What the live server did, for a run's summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LiveStats {
    /// Clients that completed the handshake.
    pub clients: u64,
    /// Messages written to clients.
    pub sent: u64,
    /// Messages lost by clients whose queue was full.
    pub dropped: u64,
}

/// A channel as advertised.
struct Advertised {
    id: u32,
    topic: String,
    schema_name: String,
    schema: String,
}

impl Advertised {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "id": self.id,
            "topic": self.topic,
            "encoding": "json",
            "schemaName": self.schema_name,
            "schema": self.schema,
            "schemaEncoding": "jsonschema",
        })
    }
}

/// A message as queued for the clients, shared between them (the subscription id differs per
/// client, so each client's thread makes its frame).
struct Payload {
    log_time: u64,
    data: Vec<u8>,
}

/// A connected client, as the publishing side sees it.
struct Client {
    /// Rare messages (channels advertised after the connection): never dropped.
    control: Sender<String>,
    data: SyncSender<(u32, Arc<Payload>)>,
    /// (subscription id, channel id).
    subscriptions: Mutex<Vec<(u32, u32)>>,
    /// Messages queued and not yet written.
    queued: AtomicUsize,
}

/// What the server's threads share.
#[derive(Default)]
struct Hub {
    channels: Mutex<Vec<Advertised>>,
    clients: Mutex<Vec<Arc<Client>>>,
    /// Subscriptions of every client: publishing with none costs one load.
    subscriptions: AtomicUsize,
    /// Connections being served (handshake included).
    connections: AtomicUsize,
    closed: AtomicBool,
    clients_served: AtomicU64,
    sent: AtomicU64,
    dropped: AtomicU64,
}

/// A poisoned lock is still usable here: every critical section leaves its data consistent.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Stops the accept loop when the last handle on the server goes.
struct Guard {
    addr: SocketAddr,
    hub: Arc<Hub>,
}

impl Drop for Guard {
    fn drop(&mut self) {
        self.hub.closed.store(true, Ordering::SeqCst);
        // Wakes the accept loop, which sees `closed` and returns.
        let mut wake = self.addr;
        if wake.ip().is_unspecified() {
            wake.set_ip(match wake {
                SocketAddr::V4(_) => std::net::Ipv4Addr::LOCALHOST.into(),
                SocketAddr::V6(_) => std::net::Ipv6Addr::LOCALHOST.into(),
            });
        }
        let _ = TcpStream::connect_timeout(&wake, Duration::from_millis(200));
    }
}

/// A Foxglove WebSocket server that a run's record publishes to (`sgim run --live ADDR`). Cheap
/// to clone: the clones are one server, which stops when the last one goes.
#[derive(Clone)]
pub struct LiveServer {
    guard: Arc<Guard>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LiveServer({})", self.guard.addr)
    }
}

/// Two handles are equal when they are the same server.
impl PartialEq for LiveServer {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.guard, &other.guard)
    }
}

impl LiveServer {
    /// Listens on `addr` (port 0: a free port, see [`LiveServer::local_addr`]) and accepts
    /// clients on a thread of its own. Binds only what it is given: the callers default to
    /// loopback.
    pub fn bind(addr: SocketAddr) -> Result<LiveServer, LiveError> {
        let listener =
            TcpListener::bind(addr).map_err(|source| LiveError::Bind { addr, source })?;
        let local = listener
            .local_addr()
            .map_err(|source| LiveError::Bind { addr, source })?;
        let hub = Arc::new(Hub::default());
        let accepting = hub.clone();
        std::thread::Builder::new()
            .name("sgim-live".into())
            .spawn(move || accept_loop(listener, accepting))
            .map_err(LiveError::Thread)?;
        Ok(LiveServer {
            guard: Arc::new(Guard { addr: local, hub }),
        })
    }

    /// The address it listens on (the port chosen when 0 was given).
    pub fn local_addr(&self) -> SocketAddr {
        self.guard.addr
    }

    fn hub(&self) -> &Hub {
        &self.guard.hub
    }

    /// What it did so far.
    pub fn stats(&self) -> LiveStats {
        let h = self.hub();
        LiveStats {
            clients: h.clients_served.load(Ordering::Relaxed),
            sent: h.sent.load(Ordering::Relaxed),
            dropped: h.dropped.load(Ordering::Relaxed),
        }
    }

    /// Announces a channel to every client, now and to those that come later, and returns its
    /// id for [`LiveServer::publish`]. The same topic and schema advertised again (a second
    /// record on one server) keeps its id.
    pub fn advertise(&self, topic: &str, schema_name: &str, schema: &[u8]) -> u32 {
        let hub = self.hub();
        let schema = String::from_utf8_lossy(schema).into_owned();
        let mut channels = lock(&hub.channels);
        if let Some(c) = channels
            .iter()
            .find(|c| c.topic == topic && c.schema_name == schema_name && c.schema == schema)
        {
            return c.id;
        }
        let channel = Advertised {
            id: channels.len() as u32 + 1,
            topic: topic.to_string(),
            schema_name: schema_name.to_string(),
            schema,
        };
        let text = serde_json::json!({"op": "advertise", "channels": [channel.json()]}).to_string();
        // Under the channels' lock, so that a client registering now gets the channel either in
        // its first advertise or here, never both or neither.
        for c in lock(&hub.clients).iter() {
            let _ = c.control.send(text.clone());
        }
        let id = channel.id;
        channels.push(channel);
        id
    }

    /// Queues a message of channel `channel` (an id from [`LiveServer::advertise`]) for every
    /// client subscribed to it; never waits (a full queue loses the message for that client).
    pub fn publish(&self, channel: u32, log_time: u64, data: &[u8]) {
        let hub = self.hub();
        if hub.subscriptions.load(Ordering::Acquire) == 0 {
            return;
        }
        let mut payload: Option<Arc<Payload>> = None;
        for c in lock(&hub.clients).iter() {
            for &(sub, _) in lock(&c.subscriptions).iter().filter(|s| s.1 == channel) {
                let p = payload
                    .get_or_insert_with(|| {
                        Arc::new(Payload {
                            log_time,
                            data: data.to_vec(),
                        })
                    })
                    .clone();
                c.queued.fetch_add(1, Ordering::Relaxed);
                match c.data.try_send((sub, p)) {
                    Ok(()) => {}
                    Err(TrySendError::Full(_)) => {
                        c.queued.fetch_sub(1, Ordering::Relaxed);
                        hub.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(TrySendError::Disconnected(_)) => {
                        c.queued.fetch_sub(1, Ordering::Relaxed);
                    }
                }
            }
        }
    }

    /// Waits, at most `limit`, until every client has been written what was queued for it: at
    /// the end of a run, so that the last evaluation reaches the viewers before the process
    /// exits.
    pub fn drain(&self, limit: Duration) {
        let end = Instant::now() + limit;
        while Instant::now() < end {
            let pending: usize = lock(&self.hub().clients)
                .iter()
                .map(|c| c.queued.load(Ordering::Relaxed))
                .sum();
            if pending == 0 {
                return;
            }
            std::thread::sleep(POLL);
        }
    }
}

fn accept_loop(listener: TcpListener, hub: Arc<Hub>) {
    for stream in listener.incoming() {
        if hub.closed.load(Ordering::SeqCst) {
            return;
        }
        let Ok(stream) = stream else { continue };
        if hub.connections.fetch_add(1, Ordering::AcqRel) >= MAX_CONNECTIONS {
            hub.connections.fetch_sub(1, Ordering::AcqRel);
            continue; // dropped: closed
        }
        let serving = hub.clone();
        let spawned = std::thread::Builder::new()
            .name("sgim-live-client".into())
            .spawn(move || {
                serve(stream, &serving);
                serving.connections.fetch_sub(1, Ordering::AcqRel);
            });
        // A client the machine cannot give a thread is simply not served.
        if spawned.is_err() {
            hub.connections.fetch_sub(1, Ordering::AcqRel);
        }
    }
}

/// Answers the handshake with the Foxglove subprotocol when the client asks for it.
#[allow(clippy::result_large_err)] // tungstenite's callback type
fn subprotocol(request: &Request, mut response: Response) -> Result<Response, ErrorResponse> {
    let asked = request
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if asked {
        response.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
        );
    }
    Ok(response)
}

/// One client's thread: the handshake, the channels, then its queue written and its requests
/// read in turn until it leaves or the server stops.
fn serve(stream: TcpStream, hub: &Hub) {
    let _ = stream.set_nodelay(true);
    if stream.set_read_timeout(Some(HANDSHAKE_TIMEOUT)).is_err()
        || stream.set_write_timeout(Some(WRITE_TIMEOUT)).is_err()
    {
        return;
    }
    let Ok(mut ws) = tungstenite::accept_hdr(stream, subprotocol) else {
        return;
    };
    if ws.get_ref().set_read_timeout(Some(POLL)).is_err() {
        return;
    }
    let (control, control_rx) = mpsc::channel();
    let (data, data_rx) = mpsc::sync_channel(CLIENT_QUEUE);
    let client = Arc::new(Client {
        control,
        data,
        subscriptions: Mutex::new(Vec::new()),
        queued: AtomicUsize::new(0),
    });
    let advertise = {
        let channels = lock(&hub.channels);
        lock(&hub.clients).push(client.clone());
        serde_json::json!({
            "op": "advertise",
            "channels": channels.iter().map(Advertised::json).collect::<Vec<_>>(),
        })
        .to_string()
    };
    hub.clients_served.fetch_add(1, Ordering::Relaxed);
    let info = serde_json::json!({
        "op": "serverInfo",
        "name": "sgim",
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": format!("{}", std::process::id()),
    })
    .to_string();
    let hello = ws
        .send(Message::text(info))
        .and_then(|()| ws.send(Message::text(advertise)));
    if hello.is_ok() {
        session(&mut ws, hub, &client, &control_rx, &data_rx);
    }
    let _ = ws.close(None);
    let _ = ws.flush();
    lock(&hub.clients).retain(|c| !Arc::ptr_eq(c, &client));
    let held = lock(&client.subscriptions).len();
    hub.subscriptions.fetch_sub(held, Ordering::AcqRel);
}

/// The client's session after the handshake; returns when it ends.
fn session(
    ws: &mut WebSocket<TcpStream>,
    hub: &Hub,
    client: &Client,
    control: &Receiver<String>,
    data: &Receiver<(u32, Arc<Payload>)>,
) {
    while !hub.closed.load(Ordering::SeqCst) {
        let mut written = false;
        while let Ok(text) = control.try_recv() {
            if ws.write(Message::text(text)).is_err() {
                return;
            }
            written = true;
        }
        while let Ok((sub, p)) = data.try_recv() {
            let mut frame = Vec::with_capacity(13 + p.data.len());
            frame.push(0x01);
            frame.extend_from_slice(&sub.to_le_bytes());
            frame.extend_from_slice(&p.log_time.to_le_bytes());
            frame.extend_from_slice(&p.data);
            client.queued.fetch_sub(1, Ordering::Relaxed);
            if ws.write(Message::binary(frame)).is_err() {
                return;
            }
            hub.sent.fetch_add(1, Ordering::Relaxed);
            written = true;
        }
        if written && ws.flush().is_err() {
            return;
        }
        match ws.read() {
            Ok(Message::Text(text)) => {
                if let Some(reply) = request(text.as_str(), hub, client) {
                    if ws.send(Message::text(reply)).is_err() {
                        return;
                    }
                }
            }
            Ok(Message::Close(_)) => return,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => return,
        }
    }
}

/// A `status` message (level 0 info, 1 warning, 2 error) for a request the server ignores.
fn status(level: u8, message: String) -> String {
    serde_json::json!({"op": "status", "level": level, "message": message}).to_string()
}

/// Applies a client's request; returns a status to send back when it is refused.
fn request(text: &str, hub: &Hub, client: &Client) -> Option<String> {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
        return Some(status(2, "not a JSON request".into()));
    };
    match v["op"].as_str() {
        Some("subscribe") => {
            let known: Vec<u32> = lock(&hub.channels).iter().map(|c| c.id).collect();
            let mut subs = lock(&client.subscriptions);
            let mut refused = Vec::new();
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                let id = s["id"].as_u64().and_then(|x| u32::try_from(x).ok());
                let channel = s["channelId"].as_u64().and_then(|x| u32::try_from(x).ok());
                match (id, channel) {
                    (Some(id), Some(ch))
                        if known.contains(&ch) && !subs.iter().any(|x| x.0 == id) =>
                    {
                        subs.push((id, ch));
                        hub.subscriptions.fetch_add(1, Ordering::AcqRel);
                    }
                    _ => refused.push(s.to_string()),
                }
            }
            (!refused.is_empty()).then(|| {
                status(
                    1,
                    format!(
                        "subscriptions refused (unknown channel or id in use): {}",
                        refused.join(", ")
                    ),
                )
            })
        }
        Some("unsubscribe") => {
            let mut subs = lock(&client.subscriptions);
            for id in v["subscriptionIds"].as_array().into_iter().flatten() {
                let before = subs.len();
                subs.retain(|s| Some(u64::from(s.0)) != id.as_u64());
                hub.subscriptions
                    .fetch_sub(before - subs.len(), Ordering::AcqRel);
            }
            None
        }
        Some(op) => Some(status(1, format!("`{op}` is not supported by this server"))),
        None => Some(status(2, "a request without `op`".into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(ws: &mut WebSocket<TcpStream>) -> serde_json::Value {
        loop {
            if let Message::Text(t) = ws.read().expect("a message") {
                return serde_json::from_str(t.as_str()).expect("JSON");
            }
        }
    }

    #[test]
    fn a_client_gets_the_channels_and_the_messages_it_subscribes_to() {
        let server = LiveServer::bind("127.0.0.1:0".parse().unwrap()).unwrap();
        let episodes = server.advertise("/episodes", "sgim.Episode", br#"{"type":"object"}"#);
        // Nobody listens yet: published for no one, at no cost.
        server.publish(episodes, 1, b"{}");
        let stream = TcpStream::connect(server.local_addr()).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        let mut request = tungstenite::client::IntoClientRequest::into_client_request(format!(
            "ws://{}",
            server.local_addr()
        ))
        .unwrap();
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().unwrap());
        let (mut ws, response) = tungstenite::client(request, stream).unwrap();
        assert_eq!(response.headers()["Sec-WebSocket-Protocol"], SUBPROTOCOL);
        assert_eq!(text(&mut ws)["op"], "serverInfo");
        let advertise = text(&mut ws);
        assert_eq!(advertise["op"], "advertise");
        let channel = &advertise["channels"][0];
        assert_eq!(channel["topic"], "/episodes");
        assert_eq!(channel["encoding"], "json");
        assert_eq!(channel["schemaName"], "sgim.Episode");
        assert_eq!(channel["schema"], r#"{"type":"object"}"#);
        // A channel added later is advertised to the clients already there.
        let tf = server.advertise("/tf", "foxglove.FrameTransforms", b"{}");
        assert_eq!(text(&mut ws)["channels"][0]["topic"], "/tf");
        // Requests the server does not serve are answered with a status, not a disconnection.
        ws.send(Message::text("not json")).unwrap();
        assert_eq!(text(&mut ws)["level"], 2);
        ws.send(Message::text(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":99}]}"#,
        ))
        .unwrap();
        assert_eq!(text(&mut ws)["op"], "status");
        let subscribe = serde_json::json!({"op": "subscribe",
            "subscriptions": [{"id": 7, "channelId": episodes}]});
        ws.send(Message::text(subscribe.to_string())).unwrap();
        // Once subscribed, the server has one subscription; then a message of each channel: only
        // the subscribed one arrives, as opcode 1, the subscription id, the log time, the bytes.
        let end = Instant::now() + Duration::from_secs(10);
        while server.hub().subscriptions.load(Ordering::Acquire) == 0 {
            assert!(Instant::now() < end, "subscribed");
            std::thread::sleep(Duration::from_millis(1));
        }
        server.publish(tf, 5, b"{\"tf\":1}");
        server.publish(episodes, 0x0102_0304_0506_0708, b"{\"iteration\":3}");
        let frame = loop {
            if let Message::Binary(b) = ws.read().unwrap() {
                break b;
            }
        };
        assert_eq!(frame[0], 0x01);
        assert_eq!(u32::from_le_bytes(frame[1..5].try_into().unwrap()), 7);
        assert_eq!(
            u64::from_le_bytes(frame[5..13].try_into().unwrap()),
            0x0102_0304_0506_0708
        );
        assert_eq!(&frame[13..], b"{\"iteration\":3}");
        server.drain(Duration::from_secs(5));
        let stats = server.stats();
        assert_eq!((stats.clients, stats.sent, stats.dropped), (1, 1, 0));
    }

    #[test]
    fn the_same_channel_advertised_again_keeps_its_id() {
        let server = LiveServer::bind("127.0.0.1:0".parse().unwrap()).unwrap();
        let a = server.advertise("/episodes", "sgim.Episode", b"{}");
        assert_eq!(server.advertise("/episodes", "sgim.Episode", b"{}"), a);
        assert_ne!(
            server.advertise("/tf", "foxglove.FrameTransforms", b"{}"),
            a
        );
    }
}
