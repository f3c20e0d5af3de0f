//! Throughput and ordering benchmark of the server over loopback.
//!
//! Every client closes the loop with the plant the controller was designed for
//! (`x+ = A x + B u + H w`, `y = C x + e`, with seeded uniform `w` and `e` in `[-0.01, 0.01]`),
//! sends `{"y": ..}`, waits for the reply (lock-step, as a simulator does) and records it. After
//! the timed loop every reply is checked against a local [`ServedController`] run on the same
//! measurements: the step index `k` must be the next one and `u` must be bit-for-bit equal
//! (both sides compute the same sums in the same order and JSON floats round-trip exactly).
//! Every `checkpoint_every` steps the client also asks for `{"state": true}`, and the whole
//! state is compared with the local run's at that step. (The check runs after the loop so the
//! timing measures the server and the transport, not the client's own copy of the controller.) Any difference is a
//! [`ServeError::Mismatch`]: a lost, duplicated or reordered step cannot go unnoticed.

use crate::controller::ServedController;
use crate::server::Server;
use crate::ServeError;
use serde::{Deserialize, Serialize};
use sightline_lti::StateSpace;
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

/// Settings of [`bench_serve`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ServeBenchSettings {
    /// Steps of the single-client phase.
    pub single_steps: u64,
    /// Concurrent clients of the second phase (0: skip it).
    pub clients: usize,
    /// Duration of the concurrent phase (seconds).
    pub seconds: f64,
    /// Compare the whole controller state every this many steps (0: never).
    pub checkpoint_every: u64,
    /// Base seed of the disturbances (client `i` uses `seed + i`).
    pub seed: u64,
    /// Run the single-client phase with the client and its server thread pinned to one CPU
    /// (the one the benchmark starts on; see [`crate::affinity`]). The concurrent phase is
    /// never pinned.
    pub pin_single: bool,
}

impl Default for ServeBenchSettings {
    fn default() -> Self {
        Self {
            single_steps: 100_000,
            clients: 8,
            seconds: 60.0,
            checkpoint_every: 10_000,
            seed: 1,
            pin_single: true,
        }
    }
}

/// One client's run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClientRun {
    /// Steps sent, answered and checked.
    pub steps: u64,
    /// State checkpoints compared.
    pub checkpoints: u64,
    /// Wall time (seconds).
    pub seconds: f64,
    /// `steps / seconds`.
    pub steps_per_second: f64,
    /// The CPU the client and its server thread were pinned to (`null`: not pinned).
    #[serde(default)]
    pub pinned_cpu: Option<usize>,
}

/// Result of [`bench_serve`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ServeBenchReport {
    /// Controller order `n_K`.
    pub order: usize,
    /// The single client.
    pub single: ClientRun,
    /// The concurrent clients (every one checked step by step).
    pub concurrent: Vec<ClientRun>,
    /// Total steps of the concurrent phase.
    pub concurrent_steps: u64,
    /// Total steps per second of the concurrent phase.
    pub concurrent_steps_per_second: f64,
    /// Steps that differed from the local run (always 0 in a report: a mismatch is an error).
    pub mismatches: u64,
    /// The settings.
    pub settings: ServeBenchSettings,
}

/// SplitMix64: a tiny seeded generator for the disturbances (quality is irrelevant here; it
/// keeps the benchmark free of a dependency and identical on every platform).
struct SplitMix(u64);
impl SplitMix {
    fn next_unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

#[derive(Deserialize)]
struct StepReply {
    u: Vec<f64>,
    k: u64,
}

#[derive(Deserialize)]
struct StateReply {
    state: crate::ControllerState,
}

/// What one benchmark client does.
#[derive(Debug, Clone, Copy)]
pub struct ClientPlan {
    /// Client index (in error messages).
    pub client: usize,
    /// Seed of its disturbances.
    pub seed: u64,
    /// Stop after this many steps...
    pub max_steps: u64,
    /// ... or at this instant.
    pub deadline: Option<Instant>,
    /// Compare the whole state every this many steps (0: never).
    pub checkpoint_every: u64,
}

/// Run one checked lock-step client: `max_steps` steps or until `deadline`.
pub fn run_client(
    addr: SocketAddr,
    template: &ServedController,
    plant: &StateSpace,
    plan: ClientPlan,
) -> Result<ClientRun, ServeError> {
    let ClientPlan {
        client,
        seed,
        max_steps,
        deadline,
        checkpoint_every,
    } = plan;
    let io = |context: &str| {
        let context = format!("bench client {client}: {context}");
        move |source| ServeError::Io { context, source }
    };
    let stream = TcpStream::connect(addr).map_err(io("connect"))?;
    stream.set_nodelay(true).map_err(io("nodelay"))?;
    let mut reader = BufReader::new(stream.try_clone().map_err(io("clone"))?);
    let mut writer = stream;
    let (n, m, p, nw) = (plant.n(), plant.m(), plant.p(), plant.nw());
    let mut rng = SplitMix(seed);
    let (mut x, mut xn) = (vec![0.0; n], vec![0.0; n]);
    let (mut y, mut w) = (vec![0.0; p], vec![0.0; nw]);
    let mut req = Vec::with_capacity(256);
    let mut line = String::with_capacity(256);
    let mismatch = |step, message: String| ServeError::Mismatch {
        client,
        step,
        message,
    };
    // Everything sent and received, checked against the local run after the timed loop (the
    // plant is closed with the server's inputs; if they equal the local run's, so do the
    // measurements, and a first difference is reported at its step).
    let mut sent: Vec<f64> = Vec::new();
    let mut got: Vec<f64> = Vec::new();
    let mut got_k: Vec<u64> = Vec::new();
    let mut states: Vec<(u64, crate::ControllerState)> = Vec::new();
    let start = Instant::now();
    let mut steps = 0u64;
    while steps < max_steps
        && deadline.is_none_or(|d| !steps.is_multiple_of(64) || Instant::now() < d)
    {
        plant.output(&x, &mut y);
        for v in y.iter_mut() {
            *v += 0.01 * rng.next_unit();
        }
        req.clear();
        req.extend_from_slice(b"{\"y\":");
        serde_json::to_writer(&mut req, &y).expect("vec write");
        req.extend_from_slice(b"}\n");
        writer.write_all(&req).map_err(io("send"))?;
        line.clear();
        if reader.read_line(&mut line).map_err(io("receive"))? == 0 {
            return Err(mismatch(steps, "the server closed the connection".into()));
        }
        let reply: StepReply = serde_json::from_str(&line)
            .map_err(|e| mismatch(steps, format!("reply {line:?} is not a step reply: {e}")))?;
        if reply.u.len() != m {
            return Err(mismatch(
                steps,
                format!("u has length {}, expected {m}", reply.u.len()),
            ));
        }
        sent.extend_from_slice(&y);
        got.extend_from_slice(&reply.u);
        got_k.push(reply.k);
        for v in w.iter_mut() {
            *v = 0.01 * rng.next_unit();
        }
        plant.step(&x, &reply.u, &w, &mut xn);
        std::mem::swap(&mut x, &mut xn);
        steps += 1;
        if checkpoint_every > 0 && steps.is_multiple_of(checkpoint_every) {
            writer
                .write_all(b"{\"state\":true}\n")
                .map_err(io("send"))?;
            line.clear();
            reader.read_line(&mut line).map_err(io("receive"))?;
            let s: StateReply = serde_json::from_str(&line)
                .map_err(|e| mismatch(steps, format!("state reply is not a state: {e}")))?;
            states.push((steps, s.state));
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    // The check: a local run of the same controller on the same measurements.
    let mut local = template.clone();
    sightline_lti::Controller::reset(&mut local);
    let mut u = vec![0.0; m];
    let mut next_state = states.iter().peekable();
    for step in 0..steps {
        let i = step as usize;
        let k = local.k();
        local.advance(&sent[i * p..(i + 1) * p], &mut u);
        if got_k[i] != k {
            return Err(mismatch(
                step,
                format!("reply has k = {}, expected {k}", got_k[i]),
            ));
        }
        let theirs = &got[i * m..(i + 1) * m];
        if theirs
            .iter()
            .zip(&u)
            .any(|(a, b)| a.to_bits() != b.to_bits())
        {
            return Err(mismatch(
                step,
                format!("u = {theirs:?}, the local run gives {u:?}"),
            ));
        }
        if let Some((_, s)) = next_state.next_if(|(at, _)| *at == step + 1) {
            let mine = local.state();
            if s.k != mine.k
                || s.xi.len() != mine.xi.len()
                || s.xi
                    .iter()
                    .zip(&mine.xi)
                    .any(|(a, b)| a.to_bits() != b.to_bits())
            {
                return Err(mismatch(
                    step + 1,
                    "checkpointed state differs from the local run".into(),
                ));
            }
        }
    }
    let checkpoints = states.len() as u64;
    Ok(ClientRun {
        steps,
        checkpoints,
        seconds,
        steps_per_second: steps as f64 / seconds,
        pinned_cpu: None,
    })
}

/// Start a server on `127.0.0.1:0` with `template`, run the single-client phase and then the
/// concurrent phase, every reply checked (module docs).
pub fn bench_serve(
    template: &ServedController,
    plant: &StateSpace,
    settings: &ServeBenchSettings,
) -> Result<ServeBenchReport, ServeError> {
    if plant.p() != template.p() || plant.m() != template.m() {
        return Err(ServeError::Shape {
            matrix: "D_K",
            rows: template.m(),
            cols: template.p(),
            expected: format!("m x p = {} x {} of the plant", plant.m(), plant.p()),
        });
    }
    let server = Server::bind("127.0.0.1:0", template.clone())?.spawn();
    let addr = server.addr();
    let saved = crate::affinity::mask();
    let pinned = match (settings.pin_single, crate::affinity::current_cpu(), &saved) {
        (true, Some(cpu), Some(_)) if crate::affinity::pin_current_thread(cpu) => {
            server.pin_connections(Some(cpu));
            Some(cpu)
        }
        _ => None,
    };
    let single = run_client(
        addr,
        template,
        plant,
        ClientPlan {
            client: 0,
            seed: settings.seed,
            max_steps: settings.single_steps,
            deadline: None,
            checkpoint_every: settings.checkpoint_every,
        },
    );
    if pinned.is_some() {
        server.pin_connections(None);
        if let Some(m) = &saved {
            crate::affinity::restore(m);
        }
    }
    let mut single = single?;
    single.pinned_cpu = pinned;
    let deadline = Instant::now() + Duration::from_secs_f64(settings.seconds.max(0.0));
    let results: Vec<Result<ClientRun, ServeError>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..settings.clients)
            .map(|i| {
                s.spawn(move || {
                    run_client(
                        addr,
                        template,
                        plant,
                        ClientPlan {
                            client: i + 1,
                            seed: settings.seed + 1 + i as u64,
                            max_steps: u64::MAX,
                            deadline: Some(deadline),
                            checkpoint_every: settings.checkpoint_every,
                        },
                    )
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("bench client thread panicked"))
            .collect()
    });
    let concurrent = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    // The clients' timed loops (the checks run after them, see the module docs).
    let wall = concurrent.iter().map(|c| c.seconds).fold(0.0, f64::max);
    server.shutdown();
    let concurrent_steps = concurrent.iter().map(|c| c.steps).sum();
    Ok(ServeBenchReport {
        order: template.order(),
        single,
        concurrent,
        concurrent_steps,
        concurrent_steps_per_second: concurrent_steps as f64 / wall,
        mismatches: 0,
        settings: settings.clone(),
    })
}
