//! The line protocol of one connection (see the crate docs for the messages).

use crate::controller::{ControllerState, ServedController};
use serde::Deserialize;
use std::io::Write;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Request {
    y: Option<Vec<f64>>,
    reset: Option<bool>,
    state: Option<bool>,
    restore: Option<ControllerState>,
}

/// One connection's controller and line counter.
#[derive(Debug, Clone)]
pub struct Session {
    ctrl: ServedController,
    u: Vec<f64>,
    line: u64,
}

fn error_reply(out: &mut Vec<u8>, line: u64, message: &str) {
    out.extend_from_slice(b"{\"error\":");
    serde_json::to_writer(&mut *out, message).expect("writing to a Vec cannot fail");
    let _ = write!(out, ",\"line\":{line}}}");
}

impl Session {
    /// A session with its own copy of the controller state (starting at zero).
    pub fn new(template: &ServedController) -> Self {
        let mut ctrl = template.clone();
        sightline_lti::Controller::reset(&mut ctrl);
        Self {
            u: vec![0.0; ctrl.m()],
            ctrl,
            line: 0,
        }
    }

    /// The session's controller.
    pub fn controller(&self) -> &ServedController {
        &self.ctrl
    }

    /// Count a line that cannot be handled (too long) and append an error reply for it.
    pub fn reject(&mut self, message: &str, out: &mut Vec<u8>) {
        self.line += 1;
        error_reply(out, self.line, message);
    }

    /// Handle one request line (without its newline) and append the reply (without newline) to
    /// `out`. Never fails: a bad request gets an error object and changes nothing.
    pub fn handle(&mut self, line: &[u8], out: &mut Vec<u8>) {
        self.line += 1;
        let n = self.line;
        let text = match std::str::from_utf8(line) {
            Ok(t) => t.trim(),
            Err(_) => return error_reply(out, n, "the line is not UTF-8"),
        };
        let req: Request = match serde_json::from_str(text) {
            Ok(r) => r,
            Err(e) => {
                return error_reply(
                    out,
                    n,
                    &format!(
                        "not a request ({e}); send one JSON object per line: {{\"y\": [..]}}, {{\"reset\": true}}, {{\"state\": true}} or {{\"restore\": {{\"k\": .., \"xi\": [..]}}}}"
                    ),
                )
            }
        };
        let given = [
            req.y.is_some(),
            req.reset.is_some(),
            req.state.is_some(),
            req.restore.is_some(),
        ]
        .iter()
        .filter(|b| **b)
        .count();
        if given != 1 {
            return error_reply(
                out,
                n,
                "a request has exactly one of the keys \"y\", \"reset\", \"state\", \"restore\"",
            );
        }
        if let Some(y) = req.y {
            let p = self.ctrl.p();
            if y.len() != p {
                return error_reply(
                    out,
                    n,
                    &format!("y has length {}, the controller takes p = {p}", y.len()),
                );
            }
            if let Some(i) = y.iter().position(|v| !v.is_finite()) {
                return error_reply(out, n, &format!("y[{i}] is not finite"));
            }
            let k = self.ctrl.k();
            self.ctrl.advance(&y, &mut self.u);
            if let Some(i) = self.u.iter().position(|v| !v.is_finite()) {
                return error_reply(
                    out,
                    n,
                    &format!("u[{i}] at step {k} is not finite (the controller state diverged); send {{\"reset\": true}} or restore a checkpoint"),
                );
            }
            out.extend_from_slice(b"{\"u\":");
            serde_json::to_writer(&mut *out, &self.u).expect("writing to a Vec cannot fail");
            let _ = write!(out, ",\"k\":{k}}}");
        } else if let Some(r) = req.reset {
            if !r {
                return error_reply(out, n, "\"reset\" must be true");
            }
            sightline_lti::Controller::reset(&mut self.ctrl);
            out.extend_from_slice(b"{\"reset\":true,\"k\":0}");
        } else if let Some(s) = req.state {
            if !s {
                return error_reply(out, n, "\"state\" must be true");
            }
            out.extend_from_slice(b"{\"state\":");
            serde_json::to_writer(&mut *out, &self.ctrl.state())
                .expect("writing to a Vec cannot fail");
            out.push(b'}');
        } else if let Some(s) = req.restore {
            if let Err(m) = self.ctrl.restore(&s) {
                return error_reply(out, n, &m);
            }
            let _ = write!(out, "{{\"restore\":true,\"k\":{}}}", s.k);
        }
    }
}
