//! The fleet across hosts, simulated on one machine: the broker, the teachers and each learner
//! on a host of their own (a network namespace each, joined by veth pairs to a bridge in a
//! switch namespace: tests/support/netns.rs), every link to the broker through a delaying relay
//! on the switch (tests/support/relay.rs: this kernel has no netem), with faults made by
//! iptables (random drop, partitions) and tc tbf (a rate limit) inside the hosts' namespaces.
//! Skipped, with SKIPPED and why, where namespaces cannot be made (a failure under
//! SGIM_REQUIRE_NETNS). Every namespace is deleted at the end, also when a test fails.
//!
//! The namespaces are fresh, so their ports are all free: the broker listens on
//! [`BROKER_PORT`] of its host, and the relays on the switch's [`RELAY_PORT`] + the host's index.

mod support;

use serde_json::Value;
use std::time::{Duration, Instant};
use support::fleet::{
    answered_iterations, json, last_iteration, no_record_lost, wait_iterations, AgentSpec,
    PATIENT_AGENT, PATIENT_BROKER, READY, SIMULATION,
};
use support::netns::{Net, IFACE};
use support::procs::Proc;
use support::relay::{Delay, Relay};
use support::Scratch;

const LEFT_ARM: &str = "configs/setups/left-arm.toml";
const PHYSICAL: &str = "configs/setups/physical.toml";
const BROKER_PORT: u16 = 7447;
const RELAY_PORT: u16 = 7500;
/// How many teachers setup file `setup` has (its `[[teachers]]` tables): the broker's registry
/// has them all once they are live.
fn teachers_of(setup: &str) -> usize {
    std::fs::read_to_string(support::root().join(setup))
        .unwrap()
        .lines()
        .filter(|l| l.trim() == "[[teachers]]")
        .count()
}

/// The agent's and the broker's default timeouts (`sgim agent --demo-timeout-ms`, `sgim broker
/// --forward-timeout-ms`), which the fault cases run with.
fn demo_timeout() -> Duration {
    fleet::remote_teacher::Timeouts::default().demo
}

/// How long past its timeout a request may take before the test calls it hung (a request held
/// by a cut link would wait for zenoh's lease, 10 s, or for ever), besides how late the machine
/// ran a thread meanwhile ([`Lateness`]): the processes here share one core with other work, and
/// with a load of 15 to 33 a request answered in time once waited 1.8 s for its process to be
/// scheduled. tests/faults.rs allows 400 ms on loopback; a link adds its round trip.
const SLACK: Duration = Duration::from_millis(500);

/// How often [`Lateness`] sleeps: short against a request's timeout.
const LATENESS_TICK: Duration = Duration::from_millis(5);

/// How late a thread of the test, at the agents' priority and on their cores, wakes from its
/// sleeps while a case runs: a request cannot be held to its timeout more closely than that.
struct Lateness {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    worst: std::thread::JoinHandle<Duration>,
}

impl Lateness {
    fn start() -> Lateness {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let s = stop.clone();
        let worst = std::thread::spawn(move || {
            let mut worst = Duration::ZERO;
            while !s.load(std::sync::atomic::Ordering::SeqCst) {
                let t = Instant::now();
                std::thread::sleep(LATENESS_TICK);
                worst = worst.max(t.elapsed().saturating_sub(LATENESS_TICK));
            }
            worst
        });
        Lateness { stop, worst }
    }

    /// The latest wake-up seen.
    fn finish(self) -> Duration {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        self.worst.join().unwrap()
    }
}

/// A fleet over hosts. Fields drop in order: the processes (killed, their logs printed if the
/// test failed), the relays, then the namespaces, then the folder.
struct Fleet {
    broker: Proc,
    teachers: Vec<Proc>,
    relays: Vec<(String, Relay)>,
    net: Net,
    dir: Scratch,
}

impl Fleet {
    /// The hosts `broker`, `teachers` and `learners`; the broker (with `broker_args`) and
    /// one teacher process per setup of `setups` on the teachers' host, every non-broker host's
    /// link through a relay of `delay`. None: skipped.
    fn start(
        tag: &str,
        learners: &[&str],
        broker_args: &[&str],
        setups: &[&str],
        delay: Delay,
    ) -> Option<Fleet> {
        let mut hosts = vec!["broker", "teachers"];
        hosts.extend_from_slice(learners);
        let net = Net::new(&hosts)?;
        let dir = Scratch::new(tag);
        let listen = net.endpoint("broker", BROKER_PORT);
        let out = dir.path("broker");
        let mut args = vec!["broker", "--listen", &listen, "--out", &out];
        args.extend_from_slice(broker_args);
        let mut broker = Proc::start_in_netns("broker", &dir.0, &net.host("broker").ns, &args);
        broker.wait_ready(READY);
        let target = net.addr("broker", BROKER_PORT);
        let relays = net
            .hosts
            .iter()
            .enumerate()
            .filter(|(_, h)| h.name != "broker")
            .map(|(i, h)| {
                let listen = std::net::SocketAddr::from((net.switch_ip, RELAY_PORT + i as u16));
                (
                    h.name.clone(),
                    Relay::start(&net.switch, listen, target, delay),
                )
            })
            .collect();
        let mut f = Fleet {
            broker,
            teachers: vec![],
            relays,
            net,
            dir,
        };
        for setup in setups {
            let ep = f.endpoint("teachers");
            let name = format!("teachers-{}", setup.rsplit('/').next().unwrap());
            let args = ["teacher", "--setup", setup, "--connect", &ep];
            let mut t = Proc::start_in_netns(&name, &f.dir.0, &f.net.host("teachers").ns, &args);
            t.wait_ready(READY);
            f.teachers.push(t);
        }
        f.wait_live(setups.iter().map(|s| teachers_of(s)).sum());
        Some(f)
    }

    /// Where host `name`'s processes connect: its relay on the switch.
    fn endpoint(&self, name: &str) -> String {
        self.relay(name).endpoint()
    }

    fn relay(&self, name: &str) -> &Relay {
        &self.relays.iter().find(|(h, _)| h == name).unwrap().1
    }

    /// Sets every link's delay.
    fn delay(&self, d: Delay) {
        for (_, r) in &self.relays {
            r.set(d);
        }
    }

    /// Waits until the broker has said `n` teachers are live (counting since its start).
    fn wait_live(&mut self, n: usize) {
        let t = Instant::now();
        while self.broker.log_text().matches(" is live: ").count() < n {
            assert!(
                t.elapsed() < READY,
                "the broker has not seen {n} teachers:\n{}",
                self.broker.log_text()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Starts `spec` on host `host` with setup `setup`, through its link.
    fn agent(&self, host: &str, setup: &str, spec: &AgentSpec) -> Proc {
        let args: Vec<String> = spec
            .args(&self.dir, &self.endpoint(host))
            .into_iter()
            .map(|a| {
                if a == SIMULATION {
                    setup.to_string()
                } else {
                    a
                }
            })
            .collect();
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let mut a = Proc::start_in_netns(spec.name, &self.dir.0, &self.net.host(host).ns, &args);
        a.wait_ready(READY);
        a
    }

    /// Host `host` cut from the bridge (both directions, its own loopback untouched), or back.
    fn cut(&self, host: &str, cut: bool) {
        let op = if cut { "-A" } else { "-D" };
        self.net
            .iptables(host, &[op, "INPUT", "-i", IFACE, "-j", "DROP"]);
        self.net
            .iptables(host, &[op, "OUTPUT", "-o", IFACE, "-j", "DROP"]);
    }

    /// Host `host` drops each packet it sends or receives with probability `p`, or no more.
    fn loss(&self, host: &str, p: f64, on: bool) {
        let op = if on { "-A" } else { "-D" };
        let p = p.to_string();
        for (chain, dir) in [("INPUT", "-i"), ("OUTPUT", "-o")] {
            let rule = [
                op,
                chain,
                dir,
                IFACE,
                "-m",
                "statistic",
                "--mode",
                "random",
                "--probability",
                &p,
                "-j",
                "DROP",
            ];
            self.net.iptables(host, &rule);
        }
    }
}

/// Measured over one agent's run: its iterations per second and its requests' round trips.
struct Measure {
    link: String,
    iterations_per_s: f64,
    answered: u64,
    failed: u64,
    mean_ms: f64,
    max_ms: f64,
    /// How late a thread woke meanwhile ([`Lateness`]): the machine's share of `max_ms`.
    late_ms: f64,
}

impl Measure {
    fn of(link: &str, summary: &Value, late: Duration) -> Measure {
        let req = &summary["fleet"]["requests"];
        let n = req["requests"].as_u64().unwrap().max(1);
        Measure {
            link: link.to_string(),
            iterations_per_s: summary["iterations"].as_f64().unwrap()
                / summary["wall_seconds"].as_f64().unwrap(),
            answered: req["answered"].as_u64().unwrap(),
            failed: req["failed"].as_u64().unwrap(),
            mean_ms: req["total_us"].as_f64().unwrap() / n as f64 / 1000.0,
            max_ms: req["max_us"].as_f64().unwrap() / 1000.0,
            late_ms: late.as_secs_f64() * 1000.0,
        }
    }

    fn row(&self) -> String {
        format!(
            "| {} | {:.1} | {:.1} | {:.0} | {} / {} | {:.0} |",
            self.link,
            self.mean_ms,
            self.max_ms,
            self.late_ms,
            self.failed,
            self.answered + self.failed,
            self.iterations_per_s
        )
    }
}

/// No request waited past the agent's timeout, [`SLACK`] and how late the machine ran a thread
/// meanwhile.
fn no_request_hung(summary: &Value, late: Duration) {
    let bound = demo_timeout() + SLACK + late;
    let req = &summary["fleet"]["requests"];
    assert!(
        req["max_us"].as_u64().unwrap() < bound.as_micros() as u64,
        "no request past {bound:?}: {req}"
    );
}

/// The one-process run of the same learner, compared file by file with the agent's.
fn same_as_sgim_run(dir: &Scratch, learner: &str, seed: &str, iterations: &str, every: &str) {
    let single = dir.path("single");
    support::ok(&support::sgim(&[
        "run",
        "--setup",
        SIMULATION,
        "--algorithm",
        "SGIM-PB",
        "--iterations",
        iterations,
        "--seed",
        seed,
        "--evaluate-every",
        every,
        "--no-record",
        "--out",
        &single,
    ]));
    support::same_results(
        &dir.0.join(learner),
        &dir.0.join("single"),
        "the fleet across hosts against one process",
    );
}

/// Every teacher reachable through a delayed, jittery link and nothing lost: the right arm's
/// results are `sgim run`'s with the same seed, bit for bit; the left arm's SGIM-TL fetches the
/// right arm's whole dataset across its own link at start; every record is on the broker's disk
/// once.
#[test]
fn across_hosts_a_learner_is_sgim_run_and_the_left_arm_transfers() {
    // The tests measure: one at a time.
    let _alone = support::one_at_a_time();
    let delay = Delay {
        round_trip: Duration::from_millis(10),
        jitter: Duration::from_millis(2),
    };
    let Some(f) = Fleet::start(
        "multihost-identical",
        &["right", "left", "physical"],
        &PATIENT_BROKER,
        &[SIMULATION, LEFT_ARM, PHYSICAL],
        delay,
    ) else {
        return;
    };
    let (iterations, every) = ("1500", "500");
    let right = AgentSpec {
        name: "right",
        algorithm: "SGIM-PB",
        iterations,
        seed: "5",
        extra: &[
            "--evaluate-every",
            every,
            PATIENT_AGENT[0],
            PATIENT_AGENT[1],
        ],
    };
    let mut a = f.agent("right", SIMULATION, &right);
    let summary = right.finish(&mut a, &f.dir);
    let req = &summary["fleet"]["requests"];
    assert!(req["answered"].as_u64().unwrap() > 0, "{req}");
    assert_eq!(req["failed"], 0, "{req}");
    no_record_lost(&f.dir, "right");
    same_as_sgim_run(&f.dir, "right", "5", iterations, every);

    let left = AgentSpec {
        name: "left",
        algorithm: "SGIM-TL",
        iterations: "300",
        seed: "6",
        extra: &["--transfer-from", "right", "--evaluate-every", "300"],
    };
    let mut l = f.agent("left", LEFT_ARM, &left);
    let ls = left.finish(&mut l, &f.dir);
    assert_eq!(
        ls["transferred_procedures"], summary["procedures"],
        "the left arm starts from the right arm's whole dataset: {ls}"
    );
    assert!(ls["fleet"]["requests"]["answered"].as_u64().unwrap() > 0);
    no_record_lost(&f.dir, "left");

    // The physical robot's host: its simulated controller (EGM on the host's own loopback), its
    // table (a client of the broker across the link) and its agent, driving the arm over EGM.
    let ns = &f.net.host("physical").ns;
    let (egm, sim) = support::egm::fleet_files(&f.dir);
    let ep = f.endpoint("physical");
    let table = [
        "table",
        "--config",
        &egm,
        "--setup",
        PHYSICAL,
        "--connect",
        &ep,
    ];
    let mut table = Proc::start_in_netns("table", &f.dir.0, ns, &table);
    table.wait_ready(READY);
    let sim = ["egm-sim", "--config", &sim];
    let mut egm_sim = Proc::start_in_netns("egm-sim", &f.dir.0, ns, &sim);
    egm_sim.wait_ready(READY);
    let physical = AgentSpec {
        name: "physical",
        algorithm: "SGIM-PB",
        iterations: "200",
        seed: "3",
        extra: &["--evaluate-every", "100", "--egm", &egm],
    };
    let mut p = f.agent("physical", PHYSICAL, &physical);
    let ps = physical.finish(&mut p, &f.dir);
    assert_eq!(ps["iterations"], 200, "{ps}");
    assert!(
        ps["fleet"]["requests"]["answered"].as_u64().unwrap() > 0,
        "{ps}"
    );
    // It learnt through the arm: touches reached (omega0), as in tests/physical.rs.
    let e0 = ps["final_error"]["omega0"].as_f64().unwrap();
    assert!(e0 < 1.0, "omega0 error {e0}: {ps}");
    no_record_lost(&f.dir, "physical");
}

/// How long a learner is partitioned, and the broker's host cut, before the link heals: as long
/// as zenoh's lease, so that the links are closed and the sessions made again.
const PARTITION: Duration = Duration::from_secs(10);
/// The short cut of the broker's host that the suite runs (the long one is ignored): within
/// zenoh's lease, so the sessions outlive it and only the requests of the cut fail.
const SHORT_CUT: Duration = Duration::from_secs(3);
/// The rate limit's case: tc tbf on both ends of the learner's link.
const RATE: &str = "1mbit";
const RATE_BURST: &str = "16kb";
/// How long tbf queues a packet before it drops it.
const RATE_LATENCY: &str = "200ms";
/// Iterations of each measured case: long enough for about a hundred requests.
const CASE_ITERATIONS: &str = "1500";

/// The longest run of consecutive requests that got no answer in learner `learner`'s run, and
/// how many iterations it spans (the learner went on alone meanwhile).
fn longest_unanswered(dir: &Scratch, learner: &str) -> (usize, usize) {
    let text = std::fs::read_to_string(dir.0.join(learner).join("choices.csv")).unwrap();
    let (mut best, mut run, mut from, mut span) = (0, 0, 0, 0);
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let it: usize = f[2].parse().unwrap();
        let unanswered = f.get(5).is_some_and(|u| !u.is_empty());
        if unanswered {
            if run == 0 {
                from = it;
            }
            run += 1;
            if run > best {
                (best, span) = (run, it - from);
            }
        } else if !f[4].starts_with("autonomous_") {
            run = 0;
        }
    }
    (best, span)
}

/// A right-arm agent that runs until the test stops it.
fn long_spec(name: &str) -> AgentSpec<'_> {
    AgentSpec {
        name,
        algorithm: "SGIM-PB",
        iterations: "10000000",
        seed: "3",
        extra: &["--evaluate-every", "1000000", "--execution-sample", "5"],
    }
}

/// A long right-arm agent through a fault: `fault(true)` after 2,000 iterations, `fault(false)`
/// `hold` later, then 2,000 iterations after a teacher answers again. Asserts that it
/// went on alone through the fault (a run of unanswered requests, each an episode of autonomous
/// exploration instead), asked its teachers again after, no request hung and every record
/// reached the broker once.
fn through_a_fault(f: &Fleet, name: &str, hold: Duration, fault: impl Fn(bool)) {
    let late = Lateness::start();
    let mut a = f.agent("right", SIMULATION, &long_spec(name));
    wait_iterations(&mut a, 2000);
    fault(true);
    let at_cut = Instant::now();
    let said = |a: &Proc| a.log_text().matches("answers again").count();
    let before = said(&a);
    std::thread::sleep(hold);
    fault(false);
    let t = Instant::now();
    while said(&a) == before {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "no teacher answers within 60 s of the healing:\n{}",
            a.log_text()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!(
        "{name}: a teacher answers again {:?} after the healing ({:?} after the cut)",
        t.elapsed(),
        at_cut.elapsed()
    );
    let back = last_iteration(&a);
    wait_iterations(&mut a, back + 2000);
    assert!(a.terminate(READY), "agent:\n{}", a.log_text());
    let late = late.finish();
    let summary = json(&f.dir.0.join(name).join("summary.json"));
    eprintln!("{name}: threads woke up to {late:?} late");
    no_request_hung(&summary, late);
    no_record_lost(&f.dir, name);
    let (run, span) = longest_unanswered(&f.dir, name);
    eprintln!("{name}: {run} requests in a row unanswered, over {span} iterations");
    // Each request through the fault fails within its timeout and the learner asks again within
    // a few iterations: the fault holds half of hold / timeout requests at the least (most
    // fail at once, once zenoh has closed the link).
    let expected = (hold.as_millis() / demo_timeout().as_millis() / 2) as usize;
    assert!(
        run >= expected,
        "{name}: {run} requests in a row unanswered, {expected} expected through the fault"
    );
    let last_answered = *answered_iterations(&f.dir, name).last().unwrap();
    assert!(
        last_answered > back,
        "{name}: it asks its teachers again after the fault (last answer at {last_answered})"
    );
}

/// Delay, loss and a rate limit on the learner's and the teachers' links, each with a fresh
/// agent at the default timeouts: its requests' round trips and iterations per second (the
/// table of docs/fleet.md); then a learner partitioned and healed (the broker's host cut is
/// [`the_broker_host_cut_for_seconds`]). Through every fault the learner keeps learning, no
/// request waits past its timeout and [`SLACK`], and every record reaches the broker's disk once.
#[test]
fn faults_on_the_links_keep_the_learners_learning() {
    let _alone = support::one_at_a_time();
    let Some(f) = Fleet::start(
        "multihost-faults",
        &["right"],
        &[],
        &[SIMULATION],
        Delay::default(),
    ) else {
        return;
    };
    let ms = Duration::from_millis;
    let us = Duration::from_micros;
    let delay = |round_trip, jitter| Delay { round_trip, jitter };
    let mut rows = vec![];
    let case = |link: &str, name: &str| -> Measure {
        let spec = AgentSpec {
            name,
            algorithm: "SGIM-PB",
            iterations: CASE_ITERATIONS,
            seed: "7",
            extra: &["--evaluate-every", CASE_ITERATIONS],
        };
        let late = Lateness::start();
        let mut a = f.agent("right", SIMULATION, &spec);
        let summary = spec.finish(&mut a, &f.dir);
        let late = late.finish();
        assert_eq!(
            summary["iterations"].as_u64().unwrap().to_string(),
            CASE_ITERATIONS
        );
        no_request_hung(&summary, late);
        no_record_lost(&f.dir, name);
        let m = Measure::of(link, &summary, late);
        eprintln!("{}", m.row());
        assert!(m.answered > 0, "{link}: no request answered");
        m
    };
    for (link, name, d) in [
        ("relay, no delay", "right-0ms", delay(ms(0), ms(0))),
        ("1 ms ± 0.2 ms", "right-1ms", delay(ms(1), us(200))),
        ("10 ms ± 2 ms", "right-10ms", delay(ms(10), ms(2))),
        ("50 ms ± 10 ms", "right-50ms", delay(ms(50), ms(10))),
    ] {
        f.delay(d);
        let m = case(link, name);
        rows.push(m.row());
        // The default timeouts suit a link of 50 ms: most requests are answered.
        assert!(
            m.failed * 10 < m.answered + m.failed,
            "{link}: {} of {} requests failed",
            m.failed,
            m.answered + m.failed
        );
    }
    f.delay(delay(ms(1), us(200)));
    for (p, link, name) in [
        (0.01, "1 ms, 1 % loss", "right-loss1"),
        (0.05, "1 ms, 5 % loss", "right-loss5"),
    ] {
        f.loss("right", p, true);
        f.loss("teachers", p, true);
        rows.push(case(link, name).row());
        f.loss("right", p, false);
        f.loss("teachers", p, false);
    }
    let port = f.net.host("right").switch_port.clone();
    fn with<'a>(dev: &'a str, op: &'a str) -> Vec<&'a str> {
        let mut args = vec!["qdisc", op, "dev", dev, "root"];
        if op == "add" {
            args.extend_from_slice(&["tbf", "rate", RATE, "burst", RATE_BURST]);
            args.extend_from_slice(&["latency", RATE_LATENCY]);
        }
        args
    }
    f.net.tc("right", &with(IFACE, "add"));
    f.net.switch_tc(&with(&port, "add"));
    rows.push(case(&format!("1 ms, tbf {RATE}"), "right-rate").row());
    f.net.tc("right", &with(IFACE, "del"));
    f.net.switch_tc(&with(&port, "del"));
    eprintln!(
        "| link (round trip, both links) | request mean (ms) | max (ms) | thread late (ms) | failed | iterations/s |\n|---|---|---|---|---|---|\n{}",
        rows.join("\n")
    );

    through_a_fault(&f, "right-partition", PARTITION, |cut| f.cut("right", cut));
}

/// The broker's host cut for `hold` and restored, on a fleet of its own behind 1 ms links: the
/// learner goes on alone, then asks its teachers again.
fn broker_cut(name: &str, hold: Duration) {
    let _alone = support::one_at_a_time();
    let Some(f) = Fleet::start(name, &["right"], &[], &[SIMULATION], Delay::default()) else {
        return;
    };
    f.delay(Delay {
        round_trip: Duration::from_millis(1),
        jitter: Duration::from_micros(200),
    });
    through_a_fault(&f, "right-brokercut", hold, |cut| f.cut("broker", cut));
}

/// The broker's host cut for [`SHORT_CUT`], within zenoh's lease: the short version of
/// [`the_broker_host_cut_and_restored`] that the suite runs.
#[test]
fn the_broker_host_cut_for_seconds() {
    broker_cut("multihost-shortcut", SHORT_CUT);
}

/// The broker's host cut for [`PARTITION`], past zenoh's lease, and restored. Ignored: it passed
/// in 15 runs (teachers answering 1 to 5.4 s after the host's return; alone, after a partition,
/// and beside a busy loop on both cores), but once, in a run of the whole suite, no request of
/// the learner was answered in the 60 s after, although the broker had every teacher back within
/// 3 s and the learner's records were stored again (docs/fleet.md, "Across a network"). Until
/// that is understood, run it with `cargo test --test multihost -- --ignored`.
#[test]
#[ignore = "seen once: no teacher answered within 60 s of the broker's return (docs/fleet.md)"]
fn the_broker_host_cut_and_restored() {
    broker_cut("multihost-brokercut", PARTITION);
}
