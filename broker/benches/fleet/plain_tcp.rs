//! The floor under the fleet bench's first figure: a demonstration request on the same path
//! (learner, broker, teacher and back, three processes, four TCP hops on 127.0.0.1) with the same
//! work (frames encoded, decoded, and the real teacher demonstrating), over plain TCP sockets
//! with one thread per process blocked on its socket, and the learner polling for the answer as
//! it does over zenoh. What is left between this and zenoh's figure is zenoh's own cost (its
//! thread hand-offs in each process), not the machine's loopback and scheduler.
//!
//! Also the learner asking its teacher straight ([`serve_teachers_direct`]: two processes, two
//! hops), the floor under the fleet bench's direct zenoh peer-to-peer figure.
//!
//! Frames: a u32 length (little endian), then the frame of common::wire. A connection opens with
//! one byte saying who dials: `T` a teacher, `L` a learner.

use common::teacher::Teacher;
use common::wire::{self, DemoReply, Message};
use fleet::teacher_server::fleet_name;
use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn write_frame(s: &mut TcpStream, frame: &[u8]) -> io::Result<()> {
    let mut b = Vec::with_capacity(4 + frame.len());
    b.extend_from_slice(&(frame.len() as u32).to_le_bytes());
    b.extend_from_slice(frame);
    s.write_all(&b)
}

fn read_frame(s: &mut TcpStream) -> io::Result<Vec<u8>> {
    let mut len = [0u8; 4];
    s.read_exact(&mut len)?;
    let n = u32::from_le_bytes(len) as usize;
    if n > wire::MAX_FRAME_BYTES {
        return Err(io::Error::other(format!("a frame of {n} bytes")));
    }
    let mut f = vec![0; n];
    s.read_exact(&mut f)?;
    Ok(f)
}

fn dial(addr: &str, who: u8) -> io::Result<TcpStream> {
    let mut s = TcpStream::connect(addr)?;
    s.set_nodelay(true)?;
    s.write_all(&[who])?;
    Ok(s)
}

/// Whether `e` is the end of a peer (the bench killing this process's peers at its end).
pub fn is_hang_up(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::UnexpectedEof | io::ErrorKind::ConnectionReset | io::ErrorKind::BrokenPipe
    )
}

/// The broker's side: forwards each learner's frame, once decoded, to the teacher and its answer
/// back. Prints `ready` once listening on `addr`; ends when a peer hangs up.
pub fn serve_broker(addr: &str) -> io::Result<()> {
    let listener = TcpListener::bind(addr)?;
    println!("ready");
    let (mut teacher, mut learner) = (None, None);
    while teacher.is_none() || learner.is_none() {
        let (mut s, _) = listener.accept()?;
        s.set_nodelay(true)?;
        let mut who = [0u8];
        s.read_exact(&mut who)?;
        match who[0] {
            b'T' => teacher = Some(s),
            _ => learner = Some(s),
        }
    }
    let (mut teacher, mut learner) = (teacher.unwrap(), learner.unwrap());
    loop {
        let f = read_frame(&mut learner)?;
        wire::decode(&f).map_err(io::Error::other)?;
        write_frame(&mut teacher, &f)?;
        let r = read_frame(&mut teacher)?;
        write_frame(&mut learner, &r)?;
    }
}

/// The teachers' side: answers each request with the named teacher's demonstration. Prints
/// `ready` once connected to the broker at `addr`.
pub fn serve_teachers(addr: &str, setup: &str, teachers: &[Arc<dyn Teacher>]) -> io::Result<()> {
    let s = dial(addr, b'T')?;
    println!("ready");
    answer(s, setup, teachers)
}

/// The teachers' side with no broker: listens on `addr` (printing `ready` once it does) for one
/// learner, which dials it as it dials the broker ([`Learner::connect`]), and answers it as
/// [`serve_teachers`] does: two hops a request instead of four.
pub fn serve_teachers_direct(
    addr: &str,
    setup: &str,
    teachers: &[Arc<dyn Teacher>],
) -> io::Result<()> {
    let listener = TcpListener::bind(addr)?;
    println!("ready");
    let (mut s, _) = listener.accept()?;
    s.set_nodelay(true)?;
    s.read_exact(&mut [0u8])?;
    answer(s, setup, teachers)
}

/// Answers the requests that come on `s` until its peer hangs up.
fn answer(mut s: TcpStream, setup: &str, teachers: &[Arc<dyn Teacher>]) -> io::Result<()> {
    loop {
        let f = read_frame(&mut s)?;
        let Message::DemoRequest(r) = wire::decode(&f).map_err(io::Error::other)? else {
            return Err(io::Error::other("not a DemoRequest"));
        };
        let name = r.teacher.clone().unwrap_or_default();
        let t = teachers
            .iter()
            .find(|t| fleet_name(setup, &t.info().name) == name)
            .ok_or_else(|| io::Error::other(format!("no teacher {name}")))?;
        let demo = t.demonstrate(r.space, &r.goal).map_err(io::Error::other)?;
        let reply = Message::DemoReply(DemoReply::from_demo(r.request_id, &name, &demo));
        write_frame(&mut s, &wire::encode(&reply).map_err(io::Error::other)?)?;
    }
}

/// A learner's connection to the plain-TCP broker, or to a teacher ([`serve_teachers_direct`]).
pub struct Learner(TcpStream);

impl Learner {
    pub fn connect(addr: &str) -> io::Result<Learner> {
        Ok(Learner(dial(addr, b'L')?))
    }

    /// Sends `m` and waits for the answer, polling for it during `spin` (yielding the core) as
    /// a fleet learner does, then blocking.
    pub fn ask(&mut self, m: &Message, spin: Duration) -> io::Result<Message> {
        let s = &mut self.0;
        write_frame(s, &wire::encode(m).map_err(io::Error::other)?)?;
        s.set_nonblocking(true)?;
        let start = Instant::now();
        let polled = loop {
            match s.peek(&mut [0u8]) {
                Ok(0) => break Err(io::ErrorKind::UnexpectedEof.into()),
                Ok(_) => break Ok(()),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    if start.elapsed() >= spin {
                        break Ok(());
                    }
                    std::thread::yield_now();
                }
                Err(e) => break Err(e),
            }
        };
        s.set_nonblocking(false)?;
        polled?;
        wire::decode(&read_frame(s)?).map_err(io::Error::other)
    }
}
