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

/// How a client leaves after its steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ending {
    /// Close the connection.
    Close,
    /// Send a garbage line and check that it gets an error reply, before the steps.
    GarbageFirst,
    /// Send half a request and drop the connection without reading on.
    DropMidLine,
    /// Send a burst of requests and drop the connection without reading their replies.
    DropMidRun,
}

/// Run one checked lock-step client: `max_steps` steps or until `deadline`.
pub fn run_client(
    addr: SocketAddr,
    template: &ServedController,
    plant: &StateSpace,
    plan: ClientPlan,
) -> Result<ClientRun, ServeError> {
    run_client_ending(addr, template, plant, plan, Ending::Close)
}

fn run_client_ending(
    addr: SocketAddr,
    template: &ServedController,
    plant: &StateSpace,
    plan: ClientPlan,
    ending: Ending,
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
    if ending == Ending::GarbageFirst {
        writer
            .write_all(b"{\"y\": [1, \xff]}\n")
            .map_err(io("send"))?;
        line.clear();
        reader.read_line(&mut line).map_err(io("receive"))?;
        let v: serde_json::Value = serde_json::from_str(&line)
            .map_err(|e| mismatch(0, format!("reply {line:?} to garbage is not JSON: {e}")))?;
        if !v["error"].is_string() || v["line"] != 1 {
            return Err(mismatch(
                0,
                format!("garbage got {line:?}, not an error reply"),
            ));
        }
    }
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
    match ending {
        Ending::Close | Ending::GarbageFirst => {}
        Ending::DropMidLine => {
            let _ = writer.write_all(b"{\"y\": [0.1");
        }
        Ending::DropMidRun => {
            let _ = writer.write_all(&b"{\"state\": true}\n".repeat(64));
        }
    }
    drop(writer);
    drop(reader);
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

/// Settings of [`soak_serve`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SoakSettings {
    /// Duration (seconds).
    pub seconds: f64,
    /// Client threads running at once; each runs one session after another.
    pub clients: usize,
    /// A session runs a uniformly drawn number of steps in `1..=max_session_steps`.
    pub max_session_steps: u64,
    /// Compare the whole controller state every this many steps of a session (0: never).
    pub checkpoint_every: u64,
    /// Seed of every random choice (client `i` draws from `seed + i`).
    pub seed: u64,
    /// Seconds between resource samples.
    pub sample_every: f64,
}

impl Default for SoakSettings {
    fn default() -> Self {
        Self {
            seconds: 600.0,
            clients: 16,
            max_session_steps: 5_000,
            checkpoint_every: 1_000,
            seed: 1,
            sample_every: 10.0,
        }
    }
}

/// The process's resources at one moment (Linux `/proc/self`; `None` elsewhere).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ResourceSample {
    /// Seconds since the soak started.
    pub at_seconds: f64,
    /// Resident memory (kB, `VmRSS`).
    pub rss_kb: Option<u64>,
    /// Peak resident memory so far (kB, `VmHWM`).
    pub peak_rss_kb: Option<u64>,
    /// Open file descriptors.
    pub open_fds: Option<usize>,
    /// Connections the server had open.
    pub live_connections: usize,
}

/// Result of [`soak_serve`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SoakReport {
    /// Controller order `n_K`.
    pub order: usize,
    /// Sessions (connections) run.
    pub sessions: u64,
    /// Of them: closed normally / sent garbage first (an error reply checked) / dropped
    /// mid-line / dropped mid-run with replies unread.
    pub endings: [u64; 4],
    /// Steps sent, answered and checked against the local run.
    pub steps: u64,
    /// Steps that differed from the local run (always 0 in a report: a mismatch is an error).
    pub mismatches: u64,
    /// Wall time (seconds).
    pub seconds: f64,
    /// Before the first client.
    pub start: ResourceSample,
    /// The first sample at or after 60 s (or the last one of a shorter soak).
    pub first_minute: ResourceSample,
    /// The last sample while the clients ran.
    pub end: ResourceSample,
    /// After every client finished and the server closed its connections.
    pub after: ResourceSample,
    /// Every sample, in order.
    pub samples: Vec<ResourceSample>,
    /// The settings.
    pub settings: SoakSettings,
}

fn proc_status_kb(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with(key))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn sample(t0: Instant, live: usize) -> ResourceSample {
    ResourceSample {
        at_seconds: t0.elapsed().as_secs_f64(),
        rss_kb: proc_status_kb("VmRSS:"),
        peak_rss_kb: proc_status_kb("VmHWM:"),
        open_fds: std::fs::read_dir("/proc/self/fd").ok().map(|d| d.count()),
        live_connections: live,
    }
}

/// Soak the server: for `settings.seconds`, `settings.clients` threads connect, run a seeded
/// random number of checked lock-step steps and leave in a seeded random way (close, garbage
/// first, drop mid-line, drop mid-run with replies unread), one session after another. Every
/// reply is checked against a local run as in [`bench_serve`]; resident memory and open
/// descriptors are sampled every `sample_every` seconds.
pub fn soak_serve(
    template: &ServedController,
    plant: &StateSpace,
    settings: &SoakSettings,
) -> Result<SoakReport, ServeError> {
    if plant.p() != template.p() || plant.m() != template.m() {
        return Err(ServeError::Shape {
            matrix: "D_K",
            rows: template.m(),
            cols: template.p(),
            expected: format!("m x p = {} x {} of the plant", plant.m(), plant.p()),
        });
    }
    let t0 = Instant::now();
    let server = Server::bind("127.0.0.1:0", template.clone())?.spawn();
    let addr = server.addr();
    let start = sample(t0, server.live_connections());
    let deadline = t0 + Duration::from_secs_f64(settings.seconds.max(0.0));
    let done = std::sync::atomic::AtomicBool::new(false);
    let (results, samples) = std::thread::scope(|s| {
        let server = &server;
        let done = &done;
        let sampler = s.spawn(move || {
            let mut out = Vec::new();
            let every = Duration::from_secs_f64(settings.sample_every.max(0.1));
            let mut next = Instant::now() + every;
            while !done.load(std::sync::atomic::Ordering::SeqCst) {
                if Instant::now() >= next {
                    out.push(sample(t0, server.live_connections()));
                    next += every;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            out.push(sample(t0, server.live_connections()));
            out
        });
        let handles: Vec<_> = (0..settings.clients)
            .map(|i| {
                s.spawn(move || -> Result<(u64, [u64; 4], u64), ServeError> {
                    let mut rng = SplitMix(settings.seed.wrapping_add(i as u64));
                    let (mut sessions, mut endings, mut steps) = (0u64, [0u64; 4], 0u64);
                    while Instant::now() < deadline {
                        let draw = |rng: &mut SplitMix| 0.5 * (rng.next_unit() + 1.0);
                        let n = 1 + (draw(&mut rng) * settings.max_session_steps as f64) as u64;
                        let n = n.min(settings.max_session_steps.max(1));
                        let e = (draw(&mut rng) * 4.0) as usize % 4;
                        let ending = [
                            Ending::Close,
                            Ending::GarbageFirst,
                            Ending::DropMidLine,
                            Ending::DropMidRun,
                        ][e];
                        let run = run_client_ending(
                            addr,
                            template,
                            plant,
                            ClientPlan {
                                client: i,
                                seed: rng.0,
                                max_steps: n,
                                deadline: Some(deadline),
                                checkpoint_every: settings.checkpoint_every,
                            },
                            ending,
                        )?;
                        sessions += 1;
                        endings[e] += 1;
                        steps += run.steps;
                    }
                    Ok((sessions, endings, steps))
                })
            })
            .collect();
        let results: Vec<_> = handles
            .into_iter()
            .map(|h| h.join().expect("soak client thread panicked"))
            .collect();
        done.store(true, std::sync::atomic::Ordering::SeqCst);
        let samples = sampler.join().expect("sampler thread panicked");
        (results, samples)
    });
    let seconds = t0.elapsed().as_secs_f64();
    let (mut sessions, mut endings, mut steps) = (0, [0u64; 4], 0);
    for r in results {
        let (n, e, k) = r?;
        sessions += n;
        steps += k;
        for (a, b) in endings.iter_mut().zip(e) {
            *a += b;
        }
    }
    // Wait for the server to notice every dropped client (bounded by its drain of 0.5 s).
    let wait = Instant::now();
    while server.live_connections() > 0 && wait.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let after = sample(t0, server.live_connections());
    server.shutdown();
    let running: Vec<&ResourceSample> = samples
        .iter()
        .filter(|x| x.at_seconds <= settings.seconds)
        .collect();
    let first_minute = running
        .iter()
        .find(|x| x.at_seconds >= 60.0)
        .or(running.last())
        .map_or_else(|| start.clone(), |x| (*x).clone());
    let end = running
        .last()
        .map_or_else(|| start.clone(), |x| (*x).clone());
    Ok(SoakReport {
        order: template.order(),
        sessions,
        endings,
        steps,
        mismatches: 0,
        seconds,
        start,
        first_minute,
        end,
        after,
        samples,
        settings: settings.clone(),
    })
}
