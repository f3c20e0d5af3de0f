//! Transports: TCP on a loopback address (one thread and one controller state per connection)
//! and stdin/stdout.
//!
//! Replies are written in request order and flushed whenever no further request is already
//! buffered, so a lock-step client gets each reply at once and a pipelining client gets them in
//! batches. Sockets use `TCP_NODELAY`. A connection that fails or closes ends only its own
//! thread.
//!
//! What a misbehaving client can cost the server is bounded:
//! - a line longer than [`MAX_LINE`] bytes gets an error reply; on TCP the connection is then
//!   closed (on stdin/stdout the line is skipped), so at most `MAX_LINE` bytes of one request
//!   are ever held;
//! - a client that sends but never reads its replies stalls only its own connection: once the
//!   socket's send buffer is full the server stops reading from it (TCP backpressure), and after
//!   [`WRITE_TIMEOUT`] without progress the connection is dropped;
//! - at most [`MAX_CONNECTIONS`] connections are served at once; one more gets an error reply
//!   and is closed.
//!
//! [`Server::run_until`] stops on a flag (set by SIGTERM or SIGINT through
//! [`stop_on_signals`]): it stops accepting, every connection answers the requests it has
//! already received (those arriving within [`DRAIN_IDLE`] of one another, for at most
//! [`DRAIN_LIMIT`]), flushes its replies and closes, and then `run_until` returns.

use crate::controller::ServedController;
use crate::protocol::Session;
use crate::ServeError;
use std::io::{BufRead, BufReader, BufWriter, ErrorKind, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Longest accepted request line (bytes); a `restore` of the paper's 1,200-state controller is
/// about 30 kB.
pub const MAX_LINE: usize = 1 << 20;

/// Most connections served at once.
pub const MAX_CONNECTIONS: usize = 1024;

/// A connection whose replies cannot be written for this long is dropped.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(30);

/// While stopping, a connection keeps answering while requests arrive within this interval...
pub const DRAIN_IDLE: Duration = Duration::from_millis(20);

/// ... for at most this long after the stop.
pub const DRAIN_LIMIT: Duration = Duration::from_secs(1);

/// How often a blocked read or accept looks at the stop flag.
const POLL: Duration = Duration::from_millis(50);

/// What to do with a line longer than [`MAX_LINE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Overlong {
    /// Answer with an error and skip to the next newline.
    Skip,
    /// Answer with an error and end the stream.
    Close,
}

fn is_timeout(e: &std::io::Error) -> bool {
    matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut)
}

/// Serve one stream of requests until end of input. Returns the number of lines handled.
/// A line longer than [`MAX_LINE`] gets an error reply and is skipped.
pub fn serve_stream<R: Read, W: Write>(
    template: &ServedController,
    input: R,
    output: W,
) -> std::io::Result<u64> {
    serve_stream_until(template, input, output, None, Overlong::Skip)
}

/// As [`serve_stream`], but a line longer than [`MAX_LINE`] gets an error reply and ends the
/// stream (what the TCP transport does): at most `MAX_LINE + 1` bytes of it are read.
pub fn serve_stream_closing<R: Read, W: Write>(
    template: &ServedController,
    input: R,
    output: W,
) -> std::io::Result<u64> {
    serve_stream_until(template, input, output, None, Overlong::Close)
}

/// Reads one line (with its newline, if any) into `line`, at most `MAX_LINE + 1` bytes.
/// `Ok(true)`: a line (or the last bytes before end of input) is in `line`; `Ok(false)`: end
/// of input with nothing read, or a stop while waiting. Read timeouts of the underlying stream
/// are retried until `stopping()` says otherwise.
fn read_line_bounded<R: BufRead>(
    reader: &mut R,
    line: &mut Vec<u8>,
    stop: &mut dyn FnMut() -> bool,
) -> std::io::Result<bool> {
    loop {
        let budget = (MAX_LINE + 1).saturating_sub(line.len()) as u64;
        match reader.take(budget).read_until(b'\n', line) {
            Ok(0) => return Ok(!line.is_empty()),
            Ok(_) if line.last() == Some(&b'\n') || line.len() > MAX_LINE => return Ok(true),
            // The budget is spent exactly at MAX_LINE + 1 or the input ended mid-line.
            Ok(_) => continue,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) if is_timeout(&e) => {
                if stop() {
                    // A partial line at the stop is dropped: its request was never complete.
                    return Ok(false);
                }
            }
            Err(e) => return Err(e),
        }
    }
}

fn serve_stream_until<R: Read, W: Write>(
    template: &ServedController,
    input: R,
    output: W,
    stop: Option<&AtomicBool>,
    overlong: Overlong,
) -> std::io::Result<u64> {
    let mut reader = BufReader::with_capacity(1 << 16, input);
    let mut writer = BufWriter::with_capacity(1 << 16, output);
    let mut session = Session::new(template);
    let mut line = Vec::with_capacity(256);
    let mut reply = Vec::with_capacity(256);
    let mut lines = 0u64;
    // When the stop was first seen and when the last request arrived after it.
    let mut stopped_at: Option<Instant> = None;
    let mut last_request = Instant::now();
    loop {
        line.clear();
        if line.capacity() > 1 << 16 {
            // Give back the memory of an earlier long line.
            line.shrink_to(1 << 16);
        }
        let mut stopping = || {
            let Some(flag) = stop else { return false };
            if !flag.load(Ordering::SeqCst) {
                return false;
            }
            let now = Instant::now();
            let at = *stopped_at.get_or_insert(now);
            now.duration_since(last_request) >= DRAIN_IDLE || now.duration_since(at) >= DRAIN_LIMIT
        };
        if !read_line_bounded(&mut reader, &mut line, &mut stopping)? {
            break;
        }
        last_request = Instant::now();
        reply.clear();
        let mut close = false;
        if line.last() != Some(&b'\n') && line.len() > MAX_LINE {
            session.reject(&format!("line longer than {MAX_LINE} bytes"), &mut reply);
            match overlong {
                Overlong::Close => close = true,
                Overlong::Skip => {
                    // Skip the rest of the over-long line.
                    let mut rest = Vec::new();
                    loop {
                        rest.clear();
                        match (&mut reader).take(1 << 20).read_until(b'\n', &mut rest) {
                            Ok(0) => break,
                            Ok(_) if rest.last() == Some(&b'\n') => break,
                            Ok(_) => {}
                            Err(e) if e.kind() == ErrorKind::Interrupted || is_timeout(&e) => {}
                            Err(e) => return Err(e),
                        }
                    }
                }
            }
        } else {
            let body = line.strip_suffix(b"\n").unwrap_or(&line);
            let body = body.strip_suffix(b"\r").unwrap_or(body);
            if body.iter().all(|b| b.is_ascii_whitespace()) {
                // Blank lines are ignored (no reply), as line-delimited JSON readers do.
                continue;
            }
            session.handle(body, &mut reply);
        }
        lines += 1;
        reply.push(b'\n');
        writer.write_all(&reply)?;
        if close {
            break;
        }
        if reader.buffer().is_empty() {
            writer.flush()?;
        }
        if stop.is_some_and(|f| f.load(Ordering::SeqCst))
            && stopped_at.get_or_insert_with(Instant::now).elapsed() >= DRAIN_LIMIT
        {
            break;
        }
    }
    writer.flush()?;
    Ok(lines)
}

/// Serve on stdin/stdout until stdin closes.
pub fn serve_stdio(template: &ServedController) -> Result<u64, ServeError> {
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    serve_stream(template, stdin.lock(), stdout.lock()).map_err(|source| ServeError::Io {
        context: "serving stdin/stdout".into(),
        source,
    })
}

/// A flag that SIGTERM and SIGINT set (instead of ending the process), for
/// [`Server::run_until`].
pub fn stop_on_signals() -> Result<Arc<AtomicBool>, ServeError> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, flag.clone()).map_err(|source| ServeError::Io {
            context: format!("installing the handler of signal {sig}"),
            source,
        })?;
    }
    Ok(flag)
}

/// A TCP server bound to a loopback address.
#[derive(Debug)]
pub struct Server {
    listener: TcpListener,
    template: ServedController,
    /// CPU new connection threads are pinned to (`usize::MAX`: none).
    cpu: Arc<AtomicUsize>,
}

/// A server running on a background thread ([`Server::spawn`]).
#[derive(Debug)]
pub struct RunningServer {
    addr: SocketAddr,
    cpu: Arc<AtomicUsize>,
    stop: Arc<AtomicBool>,
    connections: Arc<AtomicU64>,
    live: Arc<AtomicUsize>,
    thread: Option<JoinHandle<()>>,
}

/// Decrements the live-connection count when a connection thread ends (also by a panic).
struct LiveGuard(Arc<AtomicUsize>);
impl Drop for LiveGuard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Server {
    /// Bind `addr` (loopback only; port 0 picks a free port).
    pub fn bind(addr: &str, template: ServedController) -> Result<Self, ServeError> {
        let parsed: SocketAddr = addr.parse().map_err(|e| ServeError::Io {
            context: format!("--listen {addr}: expected IP:PORT such as 127.0.0.1:7878"),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, e),
        })?;
        if !parsed.ip().is_loopback() {
            return Err(ServeError::NotLoopback {
                addr: addr.to_string(),
            });
        }
        let listener = TcpListener::bind(parsed).map_err(|source| ServeError::Io {
            context: format!("binding {addr}"),
            source,
        })?;
        Ok(Self {
            listener,
            template,
            cpu: Arc::new(AtomicUsize::new(usize::MAX)),
        })
    }

    /// Pin the threads of connections accepted from now on to `cpu` (`None`: do not pin);
    /// see [`crate::affinity`].
    pub fn pin_connections(&self, cpu: Option<usize>) {
        self.cpu.store(cpu.unwrap_or(usize::MAX), Ordering::SeqCst);
    }

    /// The bound address (with the actual port).
    pub fn local_addr(&self) -> SocketAddr {
        self.listener
            .local_addr()
            .expect("a bound listener has an address")
    }

    fn accept_loop(
        self,
        stop: Arc<AtomicBool>,
        connections: Arc<AtomicU64>,
        live: Arc<AtomicUsize>,
    ) -> Result<(), ServeError> {
        // Non-blocking accept, polled, so that the stop flag is seen without a wake-up
        // connection.
        self.listener
            .set_nonblocking(true)
            .map_err(|source| ServeError::Io {
                context: "setting the listener non-blocking".into(),
                source,
            })?;
        let mut threads: Vec<JoinHandle<()>> = Vec::new();
        while !stop.load(Ordering::SeqCst) {
            let stream = match self.listener.accept() {
                Ok((s, _)) => s,
                Err(e) if is_timeout(&e) || e.kind() == ErrorKind::Interrupted => {
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                }
                Err(_) => {
                    // Out of descriptors or a connection reset before it was accepted: wait
                    // a little rather than spin.
                    std::thread::sleep(POLL);
                    continue;
                }
            };
            threads.retain(|t| !t.is_finished());
            let _ = stream.set_nonblocking(false);
            if live.load(Ordering::SeqCst) >= MAX_CONNECTIONS {
                refuse(
                    stream,
                    &format!(
                        "server busy: {MAX_CONNECTIONS} connections are open; try again later"
                    ),
                );
                continue;
            }
            connections.fetch_add(1, Ordering::SeqCst);
            live.fetch_add(1, Ordering::SeqCst);
            let guard = LiveGuard(live.clone());
            let template = self.template.clone();
            let cpu = self.cpu.load(Ordering::SeqCst);
            let flag = stop.clone();
            let Ok(refusal) = stream.try_clone() else {
                continue;
            };
            let spawned = std::thread::Builder::new()
                .name("serve-connection".into())
                .spawn(move || {
                    let _guard = guard;
                    if cpu != usize::MAX {
                        crate::affinity::pin_current_thread(cpu);
                    }
                    handle_connection(&template, stream, &flag)
                });
            match spawned {
                Ok(t) => threads.push(t),
                // Out of threads: this client is told so; the others keep running.
                Err(_) => refuse(refusal, "server out of threads; try again later"),
            }
        }
        // Stopping: every connection drains (see the module docs); wait for them.
        for t in threads {
            let _ = t.join();
        }
        Ok(())
    }

    /// Serve forever on this thread.
    pub fn run(self) {
        let _ = self.run_until(Arc::new(AtomicBool::new(false)));
    }

    /// Serve on this thread until `stop` is set; then stop accepting, let every connection
    /// answer what it has received (module docs) and return.
    pub fn run_until(self, stop: Arc<AtomicBool>) -> Result<(), ServeError> {
        self.accept_loop(
            stop,
            Arc::new(AtomicU64::new(0)),
            Arc::new(AtomicUsize::new(0)),
        )
    }

    /// Serve on a background thread until [`RunningServer::shutdown`].
    pub fn spawn(self) -> RunningServer {
        let addr = self.local_addr();
        let cpu = self.cpu.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let connections = Arc::new(AtomicU64::new(0));
        let live = Arc::new(AtomicUsize::new(0));
        let (s, c, l) = (stop.clone(), connections.clone(), live.clone());
        let thread = std::thread::spawn(move || {
            let _ = self.accept_loop(s, c, l);
        });
        RunningServer {
            addr,
            cpu,
            stop,
            connections,
            live,
            thread: Some(thread),
        }
    }
}

/// Tell a client it is not served, and close.
fn refuse(mut stream: TcpStream, message: &str) {
    let mut reply = Vec::new();
    reply.extend_from_slice(b"{\"error\":");
    serde_json::to_writer(&mut reply, message).expect("writing to a Vec cannot fail");
    reply.extend_from_slice(b",\"line\":0}\n");
    let _ = stream.set_write_timeout(Some(Duration::from_secs(1)));
    let _ = stream.write_all(&reply);
    let _ = stream.shutdown(Shutdown::Both);
}

fn handle_connection(template: &ServedController, stream: TcpStream, stop: &AtomicBool) {
    let _ = stream.set_nodelay(true);
    // The read timeout only makes a blocked read look at the stop flag; it ends nothing.
    let _ = stream.set_read_timeout(Some(POLL.min(DRAIN_IDLE)));
    let _ = stream.set_write_timeout(Some(WRITE_TIMEOUT));
    let Ok(read_half) = stream.try_clone() else {
        return;
    };
    let Ok(write_half) = stream.try_clone() else {
        return;
    };
    // Errors (a client resetting the connection) end this connection only.
    let _ = serve_stream_until(template, read_half, write_half, Some(stop), Overlong::Close);
    // Send what was written, then take in (and drop) what the client still sends for a moment,
    // so that closing with unread input does not reset the connection before the client has
    // read the last replies.
    let _ = stream.shutdown(Shutdown::Write);
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let deadline = Instant::now() + Duration::from_millis(500);
    let mut sink = [0u8; 1 << 14];
    let mut s = &stream;
    while Instant::now() < deadline {
        match s.read(&mut sink) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => break,
        }
    }
}

impl RunningServer {
    /// The address clients connect to.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// As [`Server::pin_connections`].
    pub fn pin_connections(&self, cpu: Option<usize>) {
        self.cpu.store(cpu.unwrap_or(usize::MAX), Ordering::SeqCst);
    }

    /// Connections accepted so far.
    pub fn connections(&self) -> u64 {
        self.connections.load(Ordering::SeqCst)
    }

    /// Connections open now (their threads still running).
    pub fn live_connections(&self) -> usize {
        self.live.load(Ordering::SeqCst)
    }

    /// Stop accepting connections, let the open ones answer what they have received (module
    /// docs), and join the server thread.
    pub fn shutdown(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for RunningServer {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.stop_now();
        }
    }
}
