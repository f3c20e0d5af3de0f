//! The server under misbehaving clients (loopback only, bounded in count and time): clients
//! that disconnect mid-line or mid-run, over-long lines, invalid UTF-8 and nesting bombs, a
//! client that never reads its replies, many concurrent clients, and a stop while clients run.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_lti::{Controller, Mat, StateSpace};
use sightline_serve::bench::{run_client, ClientPlan};
use sightline_serve::server::{serve_stream_closing, MAX_LINE};
use sightline_serve::{ServedController, Server};
use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn served(nk: usize, seed: u64) -> ServedController {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut r = |rows, cols| Mat::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0));
    let a = r(nk, nk);
    let a = &a * (0.9 / a.norm());
    ServedController::from_dense(&a, &r(nk, 2), &r(1, nk), &r(1, 2)).unwrap()
}

fn plant() -> StateSpace {
    StateSpace::new(
        Mat::from_row_slice(2, 2, &[0.9, 0.1, 0.0, 0.8]),
        Mat::from_row_slice(2, 1, &[0.0, 0.1]),
        Mat::identity(2, 2),
        None,
    )
    .unwrap()
}

fn plan(client: usize, steps: u64) -> ClientPlan {
    ClientPlan {
        client,
        seed: 100 + client as u64,
        max_steps: steps,
        deadline: None,
        checkpoint_every: 50,
    }
}

/// Waits (at most 10 s) until `cond` holds.
fn eventually(what: &str, mut cond: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !cond() {
        assert!(t0.elapsed() < Duration::from_secs(10), "timed out: {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn connect(addr: SocketAddr) -> (BufReader<TcpStream>, TcpStream) {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    (BufReader::new(s.try_clone().unwrap()), s)
}

fn reply(r: &mut BufReader<TcpStream>) -> serde_json::Value {
    let mut line = String::new();
    assert!(r.read_line(&mut line).unwrap() > 0, "connection closed");
    serde_json::from_str(&line).unwrap_or_else(|e| panic!("{line:?}: {e}"))
}

#[test]
fn clients_that_vanish_mid_line_or_mid_run_end_only_their_own_connection() {
    let ctrl = served(6, 1);
    let server = Server::bind("127.0.0.1:0", ctrl.clone()).unwrap().spawn();
    let addr = server.addr();
    // Mid-line: half a request, then gone.
    {
        let (_, mut w) = connect(addr);
        w.write_all(b"{\"y\": [0.25, ").unwrap();
    }
    // Mid-run: 20 steps answered, then a half-written request, then gone without reading.
    {
        let (mut r, mut w) = connect(addr);
        for k in 0..20 {
            w.write_all(b"{\"y\": [0.1, 0.2]}\n").unwrap();
            assert_eq!(reply(&mut r)["k"], k);
        }
        w.write_all(b"{\"y\": [0.1, 0.2]}\n{\"y\": [0.1").unwrap();
    }
    // Reset by the peer (SO_LINGER 0 is not in std: shut down both halves abruptly instead).
    {
        let (_, mut w) = connect(addr);
        w.write_all(b"{\"state\": true}\n").unwrap();
        w.shutdown(std::net::Shutdown::Both).unwrap();
    }
    eventually("the vanished clients' threads end", || {
        server.live_connections() == 0
    });
    // A new client starts from k = 0 and is checked step by step.
    let run = run_client(addr, &ctrl, &plant(), plan(0, 500)).unwrap();
    assert_eq!(run.steps, 500);
    assert_eq!(server.connections(), 4);
    server.shutdown();
}

/// A reader of `len` bytes of `b'a'` that counts what was taken from it.
struct Endless {
    left: usize,
    taken: Arc<std::sync::atomic::AtomicUsize>,
}
impl Read for Endless {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.left);
        buf[..n].fill(b'a');
        self.left -= n;
        self.taken.fetch_add(n, Ordering::SeqCst);
        Ok(n)
    }
}

#[test]
fn a_10_mb_line_is_refused_and_the_connection_closed() {
    // Over TCP: an error reply, then end of stream, long before 10 MB are taken in.
    let server = Server::bind("127.0.0.1:0", served(3, 2)).unwrap().spawn();
    let (mut r, w) = connect(server.addr());
    let writer = std::thread::spawn(move || {
        let mut w = w;
        let chunk = vec![b'a'; 1 << 16];
        let mut sent = 0usize;
        while sent < 10 << 20 {
            match w.write(&chunk) {
                Ok(n) => sent += n,
                Err(_) => break,
            }
        }
        sent
    });
    let mut line = String::new();
    r.read_line(&mut line).unwrap();
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    assert!(
        v["error"].as_str().unwrap().contains("longer than"),
        "{line}"
    );
    assert_eq!(v["line"], 1);
    // Then the server closes its side: end of stream (or a reset once it stops reading).
    line.clear();
    match r.read_line(&mut line) {
        Ok(n) => assert_eq!(n, 0, "more after the refusal: {line:?}"),
        Err(e) => assert!(
            matches!(e.kind(), ErrorKind::ConnectionReset),
            "unexpected {e}"
        ),
    }
    let _ = writer.join().unwrap();
    eventually("the connection thread ends", || {
        server.live_connections() == 0
    });
    server.shutdown();

    // Memory: the server takes in at most MAX_LINE + 1 bytes of the line (plus one read
    // buffer of 64 KiB) before it refuses it, so it cannot hold more.
    let taken = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut out = Vec::new();
    let input = Endless {
        left: 10 << 20,
        taken: taken.clone(),
    };
    let lines = serve_stream_closing(&served(3, 2), input, &mut out).unwrap();
    assert_eq!(lines, 1);
    assert!(String::from_utf8_lossy(&out).contains("longer than"));
    let n = taken.load(Ordering::SeqCst);
    assert!(
        n <= MAX_LINE + 1 + (1 << 16),
        "{n} bytes of a 10 MB line read before refusing it"
    );
}

#[test]
fn invalid_utf8_and_nesting_bombs_get_error_replies_and_change_nothing() {
    let ctrl = served(4, 3);
    let server = Server::bind("127.0.0.1:0", ctrl.clone()).unwrap().spawn();
    let (mut r, mut w) = connect(server.addr());
    let deep = |open: &str, close: &str, n: usize| {
        let mut s = open.repeat(n);
        s.push_str(&close.repeat(n));
        s.into_bytes()
    };
    let mut object_bomb = b"{\"y\":".to_vec();
    object_bomb.extend(deep("{\"y\":", "}", 100_000));
    object_bomb.push(b'}');
    let mut restore_bomb = b"{\"restore\":{\"k\":1,\"xi\":".to_vec();
    restore_bomb.extend(deep("[", "]", 200_000));
    restore_bomb.extend_from_slice(b"}}");
    let bad: Vec<Vec<u8>> = vec![
        b"\xff\xfe{\"y\": [1, 2]}".to_vec(),
        b"{\"y\": [1, 2], \"\xc3\x28\": 1}".to_vec(),
        deep("[", "]", 500_000),
        object_bomb,
        restore_bomb,
        format!("{{\"y\": [{}1]}}", "1,".repeat(100_000)).into_bytes(),
        b"{\"y\": [1e999, 0]}".to_vec(),
        b"\"\\ud800\"".to_vec(),
        vec![0u8; 1000],
    ];
    for (i, b) in bad.iter().enumerate() {
        assert!(b.len() < MAX_LINE);
        w.write_all(b).unwrap();
        w.write_all(b"\n").unwrap();
        let v = reply(&mut r);
        assert!(v["error"].is_string(), "case {i}: {v}");
        assert_eq!(v["line"], i + 1, "case {i}: {v}");
    }
    // Nothing changed: the next step is step 0 and equals a fresh local run.
    w.write_all(b"{\"y\": [0.5, -0.5]}\n").unwrap();
    let v = reply(&mut r);
    assert_eq!(v["k"], 0, "{v}");
    let mut local = ctrl.clone();
    local.reset();
    let mut u = [0.0];
    local.advance(&[0.5, -0.5], &mut u);
    assert_eq!(v["u"][0].as_f64(), Some(u[0]));
    server.shutdown();
}

#[test]
fn a_client_that_never_reads_stalls_only_itself_and_is_bounded() {
    let ctrl = served(8, 4);
    let server = Server::bind("127.0.0.1:0", ctrl.clone()).unwrap().spawn();
    let addr = server.addr();
    let slow = TcpStream::connect(addr).unwrap();
    slow.set_nonblocking(true).unwrap();
    let req = b"{\"y\": [0.125, -0.25]}\n".repeat(1000);
    let mut sent = 0usize;
    let mut blocked_since: Option<Instant> = None;
    let t0 = Instant::now();
    // Send until the server has stopped taking requests for 300 ms (its replies fill the
    // socket buffers and it stops reading), at most 64 MB.
    loop {
        match (&slow).write(&req) {
            Ok(n) => {
                sent += n;
                blocked_since = None;
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                let at = *blocked_since.get_or_insert_with(Instant::now);
                if at.elapsed() > Duration::from_millis(300) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(e) => panic!("slow client: {e}"),
        }
        assert!(
            sent < 64 << 20,
            "the server kept taking requests from a client that reads nothing"
        );
        assert!(t0.elapsed() < Duration::from_secs(30), "no backpressure");
    }
    // Others are served meanwhile, every reply checked.
    let run = run_client(addr, &ctrl, &plant(), plan(1, 2000)).unwrap();
    assert_eq!(run.steps, 2000);
    // The stalled connection is still open (it is stalled, not dropped, within WRITE_TIMEOUT);
    // the checked client's has ended.
    eventually("only the stalled connection is open", || {
        server.live_connections() == 1
    });
    drop(slow);
    eventually("the stalled connection ends when its client goes", || {
        server.live_connections() == 0
    });
    server.shutdown();
}

#[test]
fn two_hundred_fifty_six_concurrent_clients_are_each_served_in_order() {
    let ctrl = served(10, 5);
    let server = Server::bind("127.0.0.1:0", ctrl.clone()).unwrap().spawn();
    let addr = server.addr();
    let p = plant();
    let runs: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..256)
            .map(|i| {
                let (ctrl, p) = (&ctrl, &p);
                s.spawn(move || run_client(addr, ctrl, p, plan(i, 200)))
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (i, r) in runs.into_iter().enumerate() {
        let r = r.unwrap_or_else(|e| panic!("client {i}: {e}"));
        assert_eq!(r.steps, 200);
        assert_eq!(r.checkpoints, 4);
    }
    assert_eq!(server.connections(), 256);
    eventually("all connections end", || server.live_connections() == 0);
    server.shutdown();
}

/// The stop (what SIGTERM sets in `sightline serve`) while clients run: each connection
/// answers what it received, closes cleanly, and the server returns; no reply is cut short.
#[test]
fn a_stop_while_clients_run_finishes_the_replies_in_flight() {
    let ctrl = served(6, 6);
    let server = Server::bind("127.0.0.1:0", ctrl.clone()).unwrap();
    let addr = server.local_addr();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let t = std::thread::spawn(move || server.run_until(flag));
    let clients: Vec<_> = (0..8)
        .map(|i| {
            let ctrl = ctrl.clone();
            std::thread::spawn(move || {
                // Pipelined: 5 requests in flight at a time; every reply checked against a
                // local run; the stream must end between replies, never inside one.
                let (mut r, mut w) = connect(addr);
                let mut local = ctrl.clone();
                local.reset();
                let mut u = [0.0];
                let y = [0.01 * i as f64, -0.02];
                let req = format!("{{\"y\": [{}, {}]}}\n", y[0], y[1]);
                let mut answered = 0u64;
                let mut sent = 0u64;
                loop {
                    while sent < answered + 5 {
                        if w.write_all(req.as_bytes()).is_err() {
                            break;
                        }
                        sent += 1;
                    }
                    let mut line = String::new();
                    match r.read_line(&mut line) {
                        Ok(0) | Err(_) => break,
                        Ok(_) => {}
                    }
                    assert!(line.ends_with('\n'), "a reply cut short: {line:?}");
                    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
                    local.advance(&y, &mut u);
                    assert_eq!(v["k"], answered, "{line}");
                    assert_eq!(v["u"][0].as_f64(), Some(u[0]), "{line}");
                    answered += 1;
                }
                answered
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(300));
    let t0 = Instant::now();
    stop.store(true, Ordering::SeqCst);
    t.join().unwrap().unwrap();
    let took = t0.elapsed();
    for c in clients {
        assert!(c.join().unwrap() > 0);
    }
    assert!(took < Duration::from_secs(5), "the stop took {took:?}");
    assert!(TcpStream::connect(addr).is_err(), "still accepting");
}

#[test]
fn a_short_soak_checks_every_reply_and_leaves_no_connection_behind() {
    use sightline_serve::bench::{soak_serve, SoakSettings};
    let settings = SoakSettings {
        seconds: 3.0,
        clients: 6,
        max_session_steps: 300,
        checkpoint_every: 100,
        seed: 7,
        sample_every: 1.0,
    };
    let r = soak_serve(&served(5, 8), &plant(), &settings).unwrap();
    assert_eq!(r.mismatches, 0);
    assert!(r.sessions >= 12, "{} sessions", r.sessions);
    assert_eq!(r.endings.iter().sum::<u64>(), r.sessions);
    assert!(
        r.endings.iter().all(|&e| e > 0),
        "every way of leaving was drawn: {:?}",
        r.endings
    );
    assert!(r.steps > 0);
    assert_eq!(r.after.live_connections, 0);
    // (Open descriptors are a process-wide count, shared here with the other tests of this
    // binary running in parallel; the soak in its own process checks them: BENCHMARKS.md.)
    assert!(r.samples.len() >= 2);
}
