//! Hosts on one machine: a network namespace per host, each joined by a veth pair to a bridge in
//! a namespace of its own (the switch), with addresses in a private range inside the namespaces
//! only. Nothing is added to the machine's own namespace but the namespaces' names; everything
//! is deleted when the [`Net`] is dropped, also when the test panics. Where namespaces cannot be
//! made (not root, no `ip`), [`Net::new`] says SKIPPED and returns None, or panics under
//! `SGIM_REQUIRE_NETNS` (as in CI).

use std::net::{Ipv4Addr, SocketAddr};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

/// The prefix of every namespace these tests make: `sgim-net-PID-N-HOST`.
const PREFIX: &str = "sgim-net-";

/// The hosts' network: 10.77.N.0/24, host i at .(i + 1), the switch's bridge at .254.
const SUBNET: [u8; 2] = [10, 77];
const SWITCH_ADDRESS: u8 = 254;

/// The interface of every host namespace on the bridge.
pub const IFACE: &str = "eth0";

/// One host: its namespace and its address on the bridge.
pub struct Host {
    pub name: String,
    pub ns: String,
    pub ip: Ipv4Addr,
    /// The switch's end of this host's veth pair (in the switch's namespace).
    pub switch_port: String,
}

/// The namespaces of a test: the switch and the hosts.
pub struct Net {
    pub switch: String,
    /// The bridge's address, in the switch's namespace (where relays listen).
    pub switch_ip: Ipv4Addr,
    pub hosts: Vec<Host>,
}

fn skip_or_fail(why: &str) -> Option<Net> {
    if std::env::var_os("SGIM_REQUIRE_NETNS").is_some() {
        panic!("SGIM_REQUIRE_NETNS is set but {why}");
    }
    eprintln!(
        "SKIPPED: {why}; these tests make network namespaces (`ip netns`, veth, a bridge, \
         iptables): run them as root on Linux with iproute2 and iptables"
    );
    None
}

/// Runs `ip ARGS` (or another program), panicking with its stderr when it fails.
pub fn run(program: &str, args: &[&str]) {
    let out = Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{program} {args:?}: {e}"));
    assert!(
        out.status.success(),
        "{program} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Deletes the namespaces that an earlier test process of this kind left behind when it was
/// killed (its pid no longer runs), so that they do not pile up.
fn delete_orphans() {
    let Ok(out) = Command::new("ip").args(["netns", "list"]).output() else {
        return;
    };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let name = line.split_whitespace().next().unwrap_or("");
        let Some(rest) = name.strip_prefix(PREFIX) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if !std::path::Path::new(&format!("/proc/{pid}")).exists() {
            let _ = Command::new("ip").args(["netns", "del", name]).status();
        }
    }
}

impl Net {
    /// Makes the switch and one namespace per host of `hosts`; None (SKIPPED printed) where
    /// namespaces cannot be made here.
    pub fn new(hosts: &[&str]) -> Option<Net> {
        static MADE: AtomicU32 = AtomicU32::new(0);
        let n = MADE.fetch_add(1, Ordering::SeqCst);
        assert!(n < 250, "one subnet per Net of this process");
        let pid = std::process::id();
        let iptables = Command::new("iptables").arg("--version").output();
        if !iptables.is_ok_and(|o| o.status.success()) {
            return skip_or_fail("iptables does not run (apt-get install -y iptables)");
        }
        delete_orphans();
        let switch = format!("{PREFIX}{pid}-{n}-switch");
        let made = Command::new("ip").args(["netns", "add", &switch]).output();
        match made {
            Ok(o) if o.status.success() => {}
            Ok(o) => {
                return skip_or_fail(&format!(
                    "`ip netns add` fails: {}",
                    String::from_utf8_lossy(&o.stderr).trim()
                ))
            }
            Err(e) => return skip_or_fail(&format!("`ip` does not run: {e}")),
        }
        let ip = |i: u8| Ipv4Addr::new(SUBNET[0], SUBNET[1], n as u8, i);
        // From here on, Drop deletes what was made.
        let mut net = Net {
            switch: switch.clone(),
            switch_ip: ip(SWITCH_ADDRESS),
            hosts: vec![],
        };
        let sw = |args: &[&str]| {
            let mut a = vec!["netns", "exec", &switch, "ip"];
            a.extend_from_slice(args);
            run("ip", &a);
        };
        sw(&["link", "set", "lo", "up"]);
        sw(&["link", "add", "br0", "type", "bridge"]);
        let cidr = format!("{}/24", net.switch_ip);
        sw(&["addr", "add", &cidr, "dev", "br0"]);
        sw(&["link", "set", "br0", "up"]);
        for (i, h) in hosts.iter().enumerate() {
            let ns = format!("{PREFIX}{pid}-{n}-{h}");
            run("ip", &["netns", "add", &ns]);
            let host = Host {
                name: h.to_string(),
                ns: ns.clone(),
                ip: ip(i as u8 + 1),
                // Interface names are at most 15 bytes; these live in the root namespace only
                // between their creation and their move.
                switch_port: format!("v{pid:x}-{n}-{i}"),
            };
            let inner = format!("{}i", host.switch_port);
            net.hosts.push(host);
            let host = net.hosts.last().unwrap();
            run(
                "ip",
                &[
                    "link",
                    "add",
                    &host.switch_port,
                    "type",
                    "veth",
                    "peer",
                    "name",
                    &inner,
                ],
            );
            run("ip", &["link", "set", &host.switch_port, "netns", &switch]);
            run("ip", &["link", "set", &inner, "netns", &ns]);
            sw(&["link", "set", &host.switch_port, "master", "br0", "up"]);
            let cidr = format!("{}/24", host.ip);
            for args in [
                &["link", "set", "lo", "up"][..],
                &["link", "set", &inner, "name", IFACE],
                &["addr", "add", &cidr, "dev", IFACE],
                &["link", "set", IFACE, "up"],
            ] {
                net.ip(h, args);
            }
        }
        Some(net)
    }

    pub fn host(&self, name: &str) -> &Host {
        self.hosts
            .iter()
            .find(|h| h.name == name)
            .unwrap_or_else(|| panic!("no host {name}"))
    }

    /// Runs `PROGRAM ARGS` inside host `name`'s namespace (panics if it fails).
    pub fn exec(&self, name: &str, program: &str, args: &[&str]) {
        let ns = &self.host(name).ns;
        let mut a = vec!["netns", "exec", ns, program];
        a.extend_from_slice(args);
        run("ip", &a);
    }

    /// `ip ARGS` inside host `name`.
    pub fn ip(&self, name: &str, args: &[&str]) {
        self.exec(name, "ip", args);
    }

    /// `iptables ARGS` inside host `name`.
    pub fn iptables(&self, name: &str, args: &[&str]) {
        self.exec(name, "iptables", args);
    }

    /// `tc ARGS` inside host `name`.
    pub fn tc(&self, name: &str, args: &[&str]) {
        self.exec(name, "tc", args);
    }

    /// `tc ARGS` on the switch (its end of a host's veth pair shapes what the host receives).
    pub fn switch_tc(&self, args: &[&str]) {
        let mut a = vec!["netns", "exec", &self.switch, "tc"];
        a.extend_from_slice(args);
        run("ip", &a);
    }

    /// A zenoh TCP endpoint at host `name`'s address.
    pub fn endpoint(&self, name: &str, port: u16) -> String {
        format!("tcp/{}:{port}", self.host(name).ip)
    }

    pub fn addr(&self, name: &str, port: u16) -> SocketAddr {
        SocketAddr::from((self.host(name).ip, port))
    }

    /// The namespace's file, for setns(2).
    pub fn ns_path(ns: &str) -> String {
        format!("/var/run/netns/{ns}")
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        // Deleting a namespace deletes its interfaces, and a veth pair goes with either end.
        for h in &self.hosts {
            let _ = Command::new("ip").args(["netns", "del", &h.ns]).status();
        }
        let _ = Command::new("ip")
            .args(["netns", "del", &self.switch])
            .status();
    }
}
