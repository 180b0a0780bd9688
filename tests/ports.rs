//! The tests' ports (tests/support/procs.rs, `free_port`): never handed out twice in a process,
//! never in the kernel's ephemeral range (where every outgoing connection takes its port).

mod support;

#[test]
fn free_ports_are_distinct_and_never_ephemeral() {
    let range = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .unwrap_or_else(|_| "32768 60999".into());
    let first: u16 = range.split_whitespace().next().unwrap().parse().unwrap();
    let ports: Vec<u16> = (0..200).map(|_| support::procs::free_port()).collect();
    let mut distinct = ports.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), ports.len(), "a port handed out twice");
    assert!(ports.iter().all(|&p| p < first), "{ports:?}");
    // Each can be bound when handed out (the process it is for binds it next).
    for p in &ports[..20] {
        std::net::TcpListener::bind(("127.0.0.1", *p)).unwrap();
    }
}
