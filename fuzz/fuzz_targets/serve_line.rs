//! The `serve` protocol: any sequence of lines gets exactly one reply per non-blank line, each
//! one JSON object, and the server never panics.
#![no_main]
use libfuzzer_sys::fuzz_target;
use sightline_lti::Mat;
use sightline_serve::server::serve_stream;
use sightline_serve::ServedController;
use std::sync::OnceLock;

fn controller() -> &'static ServedController {
    static C: OnceLock<ServedController> = OnceLock::new();
    C.get_or_init(|| {
        let a = Mat::from_row_slice(2, 2, &[0.5, 0.1, 0.0, 0.4]);
        let b = Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
        let c = Mat::from_row_slice(1, 2, &[0.3, -0.2]);
        let d = Mat::from_row_slice(1, 2, &[0.1, 0.0]);
        ServedController::from_dense(&a, &b, &c, &d).unwrap()
    })
}

fuzz_target!(|data: &[u8]| {
    let mut out = Vec::new();
    let n = serve_stream(controller(), data, &mut out).unwrap();
    let replies: Vec<&[u8]> = out
        .split(|b| *b == b'\n')
        .filter(|l| !l.is_empty())
        .collect();
    assert_eq!(replies.len() as u64, n);
    for r in replies {
        let v: serde_json::Value = match serde_json::from_slice(r) {
            Ok(v) => v,
            Err(e) => panic!("reply {:?} is not JSON: {e}", String::from_utf8_lossy(r)),
        };
        assert!(v.is_object());
    }
});
