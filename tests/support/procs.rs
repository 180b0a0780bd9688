//! Fleet processes for tests: free ports on 127.0.0.1 ([`free_port`]), processes that are waited for until they
//! say they serve, killed when dropped, and whose logs are printed when a test fails.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A TCP port free on 127.0.0.1 now, never one this test process has handed out before, and
/// outside the kernel's ephemeral range. The port is released before the process it is meant
/// for binds it; in between, the likeliest thief is an outgoing connection (every zenoh client's
/// is one), which always takes an ephemeral port: so none is handed out here. The tests of one
/// binary run in parallel (the list of ports given keeps them apart), and each test process
/// starts its search at a place of its own (its pid), so that two test binaries run at once
/// rarely try the same ports. What is left: another program binding that very port in between.
pub fn free_port() -> u16 {
    static GIVEN: std::sync::Mutex<Vec<u16>> = std::sync::Mutex::new(Vec::new());
    let mut given = GIVEN.lock().unwrap_or_else(|p| p.into_inner());
    let (low, high) = non_ephemeral_ports();
    let span = u32::from(high - low);
    let start = std::process::id().wrapping_mul(7919) % span;
    for i in 0..span {
        let port = low + ((start + i) % span) as u16;
        if given.contains(&port) {
            continue;
        }
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
            given.push(port);
            return port;
        }
    }
    panic!("no free port in {low}..{high}");
}

/// The ports below the kernel's ephemeral range (`/proc/sys/net/ipv4/ip_local_port_range`,
/// 32768 to 60999 by default on Linux), from 10000 up.
fn non_ephemeral_ports() -> (u16, u16) {
    let first_ephemeral = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u16>().ok())
        .unwrap_or(32768);
    (10000, first_ephemeral.max(10001))
}

pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A started `sgim` process.
pub struct Proc {
    pub name: String,
    pub child: Option<Child>,
    pub log: PathBuf,
    ready: mpsc::Receiver<String>,
    lines: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

impl Proc {
    /// Starts `sgim ARGS` from the repository root, stderr into `dir/NAME.log`.
    pub fn start(name: &str, dir: &Path, args: &[&str]) -> Proc {
        Proc::start_logging(name, dir, args, "warn,zenoh=error,fleet=info,broker=info")
    }

    /// [`Proc::start`] with its own `RUST_LOG`.
    pub fn start_logging(name: &str, dir: &Path, args: &[&str], rust_log: &str) -> Proc {
        Proc::spawn(name, dir, args, rust_log, &super::root())
    }

    /// [`Proc::start`] from the folder `cwd` instead of the repository root.
    pub fn start_in(name: &str, dir: &Path, args: &[&str], cwd: &Path) -> Proc {
        Proc::spawn(
            name,
            dir,
            args,
            "warn,zenoh=error,fleet=info,broker=info",
            cwd,
        )
    }

    /// Starts another program (a Python teacher) from the repository root, with the same
    /// handling: stderr into `dir/NAME.log`, the ready line awaited, killed when dropped.
    pub fn start_program(name: &str, dir: &Path, program: &Path, args: &[&str]) -> Proc {
        Proc::spawn_program(name, dir, program, args, "", &super::root())
    }

    /// [`Proc::start`] inside the network namespace `ns` (`ip netns exec NS sgim ARGS`: `ip`
    /// execs sgim, so the process is sgim's own and signals reach it).
    pub fn start_in_netns(name: &str, dir: &Path, ns: &str, args: &[&str]) -> Proc {
        let sgim = env!("CARGO_BIN_EXE_sgim");
        let mut all = vec!["netns", "exec", ns, sgim];
        all.extend_from_slice(args);
        Proc::spawn_program(
            name,
            dir,
            Path::new("ip"),
            &all,
            "warn,zenoh=error,fleet=info,broker=info",
            &super::root(),
        )
    }

    fn spawn(name: &str, dir: &Path, args: &[&str], rust_log: &str, cwd: &Path) -> Proc {
        let sgim = Path::new(env!("CARGO_BIN_EXE_sgim"));
        Proc::spawn_program(name, dir, sgim, args, rust_log, cwd)
    }

    fn spawn_program(
        name: &str,
        dir: &Path,
        program: &Path,
        args: &[&str],
        rust_log: &str,
        cwd: &Path,
    ) -> Proc {
        let log = dir.join(format!("{name}.log"));
        let child = Command::new(program)
            .args(args)
            .current_dir(cwd)
            .env("RUST_LOG", rust_log)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap_or_else(|e| panic!("{} starts: {e}", program.display()));
        let mut p = Proc {
            name: name.to_string(),
            child: Some(child),
            log,
            ready: mpsc::channel().1,
            lines: Default::default(),
        };
        let stdout = p.child.as_mut().unwrap().stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        let lines = p.lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                // Kept before the ready line is announced, so that a test woken by it finds the
                // line in stdout().
                let ready = line.contains("\"ready\"");
                lines.lock().unwrap().push(line.clone());
                if ready {
                    let _ = tx.send(line);
                }
            }
        });
        p.ready = rx;
        p
    }

    /// Waits for its ready line (panics, with its log, if it exits or takes over `limit`).
    pub fn wait_ready(&mut self, limit: Duration) -> &mut Self {
        let end = Instant::now() + limit;
        loop {
            if self.ready.recv_timeout(Duration::from_millis(20)).is_ok() {
                return self;
            }
            if let Some(s) = self.child.as_mut().unwrap().try_wait().unwrap() {
                panic!(
                    "{} exited ({s}) before it was ready:\n{}",
                    self.name,
                    self.log_text()
                );
            }
            assert!(
                Instant::now() < end,
                "{} not ready within {limit:?}:\n{}",
                self.name,
                self.log_text()
            );
        }
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits until its log contains `needle`.
    pub fn wait_log(&mut self, needle: &str, limit: Duration) {
        let end = Instant::now() + limit;
        while !self.log_text().contains(needle) {
            if let Some(s) = self.child.as_mut().unwrap().try_wait().unwrap() {
                panic!(
                    "{} exited ({s}) before logging {needle:?}:\n{}",
                    self.name,
                    self.log_text()
                );
            }
            assert!(
                Instant::now() < end,
                "{} did not log {needle:?} within {limit:?}:\n{}",
                self.name,
                self.log_text()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGKILL.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGTERM, then waits for its exit (SIGKILL after `limit`); returns whether it exited 0.
    pub fn terminate(&mut self, limit: Duration) -> bool {
        let Some(mut c) = self.child.take() else {
            return false;
        };
        let _ = Command::new("kill")
            .args(["-TERM", &c.id().to_string()])
            .status();
        let end = Instant::now() + limit;
        loop {
            if let Some(s) = c.try_wait().unwrap() {
                return s.success();
            }
            if Instant::now() > end {
                let _ = c.kill();
                let _ = c.wait();
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits for its exit; returns whether it exited 0.
    pub fn wait_exit(&mut self, limit: Duration) -> bool {
        let mut c = self.child.take().expect("running");
        let end = Instant::now() + limit;
        loop {
            if let Some(s) = c.try_wait().unwrap() {
                return s.success();
            }
            if Instant::now() > end {
                let _ = c.kill();
                let _ = c.wait();
                panic!(
                    "{} did not exit within {limit:?}:\n{}",
                    self.name,
                    self.log_text()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Its stdout lines so far.
    pub fn stdout(&self) -> Vec<String> {
        self.lines.lock().unwrap().clone()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
        if std::thread::panicking() {
            eprintln!("----- log of {} -----\n{}", self.name, self.log_text());
        }
    }
}
