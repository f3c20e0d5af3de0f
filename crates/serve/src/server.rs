//! Transports: TCP on a loopback address (one thread and one controller state per connection)
//! and stdin/stdout.
//!
//! Replies are written in request order and flushed whenever no further request is already
//! buffered, so a lock-step client gets each reply at once and a pipelining client gets them in
//! batches. Sockets use `TCP_NODELAY`. A line longer than [`MAX_LINE`] bytes gets an error reply
//! and is skipped. A connection that fails or closes ends only its own thread.

use crate::controller::ServedController;
use crate::protocol::Session;
use crate::ServeError;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Longest accepted request line (bytes); a `restore` of the paper's 1,200-state controller is
/// about 30 kB.
pub const MAX_LINE: usize = 16 << 20;

/// Serve one stream of requests until end of input. Returns the number of lines handled.
pub fn serve_stream<R: Read, W: Write>(
    template: &ServedController,
    input: R,
    output: W,
) -> std::io::Result<u64> {
    let mut reader = BufReader::with_capacity(1 << 16, input);
    let mut writer = BufWriter::with_capacity(1 << 16, output);
    let mut session = Session::new(template);
    let mut line = Vec::with_capacity(256);
    let mut reply = Vec::with_capacity(256);
    let mut lines = 0u64;
    loop {
        line.clear();
        let got = (&mut reader)
            .take(MAX_LINE as u64 + 1)
            .read_until(b'\n', &mut line)?;
        if got == 0 {
            break;
        }
        reply.clear();
        if line.last() != Some(&b'\n') && line.len() > MAX_LINE {
            // Skip the rest of the over-long line.
            let mut rest = Vec::new();
            loop {
                rest.clear();
                let more = (&mut reader).take(1 << 20).read_until(b'\n', &mut rest)?;
                if more == 0 || rest.last() == Some(&b'\n') {
                    break;
                }
            }
            session.reject(&format!("line longer than {MAX_LINE} bytes"), &mut reply);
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
        if reader.buffer().is_empty() {
            writer.flush()?;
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
    thread: Option<JoinHandle<()>>,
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

    fn accept_loop(self, stop: Arc<AtomicBool>, connections: Arc<AtomicU64>) {
        for stream in self.listener.incoming() {
            if stop.load(Ordering::SeqCst) {
                break;
            }
            let Ok(stream) = stream else { continue };
            connections.fetch_add(1, Ordering::SeqCst);
            let template = self.template.clone();
            let cpu = self.cpu.load(Ordering::SeqCst);
            std::thread::spawn(move || {
                if cpu != usize::MAX {
                    crate::affinity::pin_current_thread(cpu);
                }
                handle_connection(&template, stream)
            });
        }
    }

    /// Serve forever on this thread.
    pub fn run(self) {
        self.accept_loop(
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicU64::new(0)),
        );
    }

    /// Serve on a background thread until [`RunningServer::shutdown`].
    pub fn spawn(self) -> RunningServer {
        let addr = self.local_addr();
        let cpu = self.cpu.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let connections = Arc::new(AtomicU64::new(0));
        let (s, c) = (stop.clone(), connections.clone());
        let thread = std::thread::spawn(move || self.accept_loop(s, c));
        RunningServer {
            addr,
            cpu,
            stop,
            connections,
            thread: Some(thread),
        }
    }
}

fn handle_connection(template: &ServedController, stream: TcpStream) {
    let _ = stream.set_nodelay(true);
    let Ok(read_half) = stream.try_clone() else {
        return;
    };
    // Errors (a client resetting the connection) end this connection only.
    let _ = serve_stream(template, read_half, stream);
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

    /// Stop accepting connections and join the accept thread (open connections end when their
    /// clients close them).
    pub fn shutdown(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wake the blocking accept.
        let _ = TcpStream::connect(self.addr);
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
