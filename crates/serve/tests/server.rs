//! The served controller, the protocol and the TCP server (loopback, ephemeral ports).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_lti::{Controller, Mat, StateSpace, StateSpaceController};
use sightline_serve::bench::{run_client, ClientPlan};
use sightline_serve::server::serve_stream;
use sightline_serve::{ServeError, ServedController, Server};
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;

/// A random controller of order `nk` with spectral norm of `A_K` below 0.9 (so long runs stay
/// bounded), `p = 2`, `m = 1`, with feedthrough.
fn controller(nk: usize, seed: u64) -> (Mat, Mat, Mat, Mat) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut r = |rows, cols| Mat::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0));
    let a = r(nk, nk);
    let a = &a * (0.9 / a.norm());
    (a, r(nk, 2), r(1, nk), r(1, 2))
}

fn served(nk: usize, seed: u64) -> ServedController {
    let (a, b, c, d) = controller(nk, seed);
    ServedController::from_dense(&a, &b, &c, &d).unwrap()
}

/// The plant the bench client closes the loop with: a stable 2-state, 1-input, 2-output system.
fn plan(client: usize, seed: u64, max_steps: u64, checkpoint_every: u64) -> ClientPlan {
    ClientPlan {
        client,
        seed,
        max_steps,
        deadline: None,
        checkpoint_every,
    }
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

#[test]
fn sparse_step_equals_the_dense_state_space_controller() {
    let (a, b, c, d) = controller(7, 3);
    let mut dense = StateSpaceController::new(a.clone(), b.clone(), c.clone(), d.clone()).unwrap();
    let mut sparse = ServedController::from_dense(&a, &b, &c, &d).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (mut u1, mut u2) = ([0.0], [0.0]);
    for _ in 0..200 {
        let y = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        dense.step(&y, &mut u1);
        sparse.step(&y, &mut u2);
        assert!(
            (u1[0] - u2[0]).abs() <= 1e-12 * (1.0 + u1[0].abs()),
            "{u1:?} vs {u2:?}"
        );
    }
    assert_eq!(sparse.k(), 200);
}

#[test]
fn bad_shapes_and_non_finite_matrices_are_refused() {
    let (a, b, c, d) = controller(3, 1);
    let e = ServedController::from_dense(&a, &b.transpose(), &c, &d).unwrap_err();
    assert!(matches!(e, ServeError::Shape { matrix: "B_K", .. }), "{e}");
    let mut bad = a.clone();
    bad[(1, 2)] = f64::NAN;
    let e = ServedController::from_dense(&bad, &b, &c, &d).unwrap_err();
    assert!(
        matches!(
            e,
            ServeError::NonFinite {
                matrix: "A_K",
                row: 1,
                col: 2
            }
        ),
        "{e}"
    );
}

fn connect(addr: std::net::SocketAddr) -> (BufReader<TcpStream>, TcpStream) {
    let s = TcpStream::connect(addr).unwrap();
    s.set_nodelay(true).unwrap();
    (BufReader::new(s.try_clone().unwrap()), s)
}

fn ask(r: &mut BufReader<TcpStream>, w: &mut TcpStream, line: &str) -> serde_json::Value {
    w.write_all(line.as_bytes()).unwrap();
    w.write_all(b"\n").unwrap();
    let mut reply = String::new();
    assert!(
        r.read_line(&mut reply).unwrap() > 0,
        "server closed on {line:?}"
    );
    serde_json::from_str(&reply).unwrap_or_else(|e| panic!("reply {reply:?} is not JSON: {e}"))
}

#[test]
fn bad_lines_get_an_error_and_change_nothing() {
    let template = served(5, 2);
    let server = Server::bind("127.0.0.1:0", template.clone())
        .unwrap()
        .spawn();
    let (mut r, mut w) = connect(server.addr());
    let mut local = template.clone();
    let mut u = [0.0];
    let step =
        |r: &mut _, w: &mut _, local: &mut ServedController, u: &mut [f64; 1], y: [f64; 2]| {
            let k = local.k();
            local.advance(&y, u);
            let v = ask(r, w, &format!("{{\"y\": [{}, {}]}}", y[0], y[1]));
            assert_eq!(v["k"].as_u64(), Some(k), "{v}");
            assert_eq!(v["u"][0].as_f64(), Some(u[0]), "{v}");
        };
    step(&mut r, &mut w, &mut local, &mut u, [0.5, -0.25]);
    let bad = [
        ("not json", "not a request"),
        ("{\"y\": [1.0]}", "length 1"),
        ("{\"y\": [1.0, 2.0, 3.0]}", "length 3"),
        ("{\"y\": [NaN, 1.0]}", "not a request"),
        ("{\"y\": [1e999, 1.0]}", "not a request"),
        ("{\"y\": [\"a\", 1.0]}", "not a request"),
        ("{\"x\": [1.0, 2.0]}", "not a request"),
        ("{\"y\": [1.0, 2.0], \"reset\": true}", "exactly one"),
        ("{}", "exactly one"),
        ("{\"reset\": false}", "must be true"),
        ("{\"restore\": {\"k\": 3, \"xi\": [1.0]}}", "length 1"),
        ("[1, 2]", "not a request"),
    ];
    for (i, (line, needle)) in bad.iter().enumerate() {
        let v = ask(&mut r, &mut w, line);
        let msg = v["error"]
            .as_str()
            .unwrap_or_else(|| panic!("no error for {line:?}: {v}"));
        assert!(msg.contains(needle), "{line:?}: {msg}");
        assert_eq!(v["line"].as_u64(), Some(i as u64 + 2), "{v}");
    }
    // The state was not touched: the next step continues the local run.
    step(&mut r, &mut w, &mut local, &mut u, [0.125, 1.0]);
    step(&mut r, &mut w, &mut local, &mut u, [-1.0, 0.0]);
    // Reset starts over.
    let v = ask(&mut r, &mut w, "{\"reset\": true}");
    assert_eq!(v["k"].as_u64(), Some(0));
    local.reset();
    step(&mut r, &mut w, &mut local, &mut u, [0.5, -0.25]);
    server.shutdown();
}

#[test]
fn state_and_restore_replay_exactly() {
    let template = served(6, 4);
    let server = Server::bind("127.0.0.1:0", template).unwrap().spawn();
    let (mut r, mut w) = connect(server.addr());
    let ys: Vec<String> = (0..10)
        .map(|i| {
            format!(
                "{{\"y\": [{}, {}]}}",
                (i as f64 * 0.37).sin(),
                (i as f64 * 0.11).cos()
            )
        })
        .collect();
    for y in &ys[..4] {
        ask(&mut r, &mut w, y);
    }
    let state = ask(&mut r, &mut w, "{\"state\": true}");
    assert_eq!(state["state"]["k"].as_u64(), Some(4));
    assert_eq!(state["state"]["xi"].as_array().unwrap().len(), 6);
    let first: Vec<serde_json::Value> = ys[4..].iter().map(|y| ask(&mut r, &mut w, y)).collect();
    // Restore on a *different* connection: the checkpoint carries the whole state.
    let (mut r2, mut w2) = connect(server.addr());
    let v = ask(
        &mut r2,
        &mut w2,
        &format!("{{\"restore\": {}}}", state["state"]),
    );
    assert_eq!(v, serde_json::json!({"restore": true, "k": 4}));
    let again: Vec<serde_json::Value> = ys[4..].iter().map(|y| ask(&mut r2, &mut w2, y)).collect();
    assert_eq!(first, again);
    assert_eq!(first[0]["k"].as_u64(), Some(4));
    server.shutdown();
}

#[test]
fn concurrent_clients_are_independent_and_a_disconnect_harms_no_one() {
    let template = served(8, 5);
    let plant = plant();
    let server = Server::bind("127.0.0.1:0", template.clone())
        .unwrap()
        .spawn();
    let addr = server.addr();
    std::thread::scope(|s| {
        let clients: Vec<_> = (0..4)
            .map(|i| {
                let (t, p) = (&template, &plant);
                s.spawn(move || run_client(addr, t, p, plan(i, 100 + i as u64, 3_000, 500)))
            })
            .collect();
        // A client that sends half a line and vanishes, and one that leaves mid-run.
        s.spawn(move || {
            let mut c = TcpStream::connect(addr).unwrap();
            c.write_all(b"{\"y\": [1.0, ").unwrap();
        });
        s.spawn(move || {
            let (mut r, mut w) = connect(addr);
            for _ in 0..50 {
                ask(&mut r, &mut w, "{\"y\": [0.1, 0.2]}");
            }
            w.shutdown(std::net::Shutdown::Both).unwrap();
        });
        for c in clients {
            let run = c.join().unwrap().unwrap();
            assert_eq!(run.steps, 3_000);
            assert_eq!(run.checkpoints, 6);
        }
    });
    assert!(server.connections() >= 6);
    // The server still takes new clients.
    let run = run_client(addr, &template, &plant, plan(9, 7, 100, 0)).unwrap();
    assert_eq!(run.steps, 100);
    server.shutdown();
}

#[test]
fn only_loopback_addresses_are_served() {
    let e = Server::bind("0.0.0.0:0", served(2, 1)).unwrap_err();
    assert!(matches!(e, ServeError::NotLoopback { .. }), "{e}");
    let e = Server::bind("localhost", served(2, 1)).unwrap_err();
    assert!(e.to_string().contains("IP:PORT"), "{e}");
}

#[test]
fn the_stream_transport_answers_every_line_in_order() {
    let template = served(4, 8);
    let mut input = Vec::new();
    input.extend_from_slice(b"{\"y\": [1.0, 2.0]}\r\n\n   \n{\"state\": true}\n{\"y\": [1.0]}\n");
    // An over-long line is answered with an error and skipped.
    input.extend(std::iter::repeat_n(
        b' ',
        sightline_serve::server::MAX_LINE + 10,
    ));
    input.extend_from_slice(b"\n{\"y\": [0.5, 0.5]}");
    let mut out = Vec::new();
    let lines = serve_stream(&template, &input[..], &mut out).unwrap();
    assert_eq!(lines, 5);
    let replies: Vec<serde_json::Value> = out
        .split(|b| *b == b'\n')
        .filter(|l| !l.is_empty())
        .map(|l| serde_json::from_slice(l).unwrap())
        .collect();
    assert_eq!(replies.len(), 5);
    assert_eq!(replies[0]["k"].as_u64(), Some(0));
    assert_eq!(replies[1]["state"]["k"].as_u64(), Some(1));
    assert_eq!(replies[2]["line"].as_u64(), Some(3));
    assert!(replies[3]["error"]
        .as_str()
        .unwrap()
        .contains("longer than"));
    assert_eq!(replies[4]["k"].as_u64(), Some(1));
    let mut local = template.clone();
    let mut u = [0.0];
    local.advance(&[1.0, 2.0], &mut u);
    local.advance(&[0.5, 0.5], &mut u);
    assert_eq!(replies[4]["u"][0].as_f64(), Some(u[0]));
}

#[test]
fn the_bench_check_catches_a_different_controller() {
    let server = Server::bind("127.0.0.1:0", served(8, 5)).unwrap().spawn();
    let e = run_client(server.addr(), &served(8, 6), &plant(), plan(0, 1, 50, 0)).unwrap_err();
    assert!(matches!(e, ServeError::Mismatch { step: 0, .. }), "{e}");
    server.shutdown();
}
