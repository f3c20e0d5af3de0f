//! Recorded frame folders: `intrinsics.json`, `poses.csv` and one PNG frame (the input split
//! at `\n----\n` lines): a typed error or a recording whose frames decode.
#![no_main]
use libfuzzer_sys::fuzz_target;
use sightline_scene::recording::{frame_file_name, Recording};

fuzz_target!(|data: &[u8]| {
    let parts = sightline_fuzz::parts(data, 3);
    let dir = sightline_fuzz::scratch().join("recording");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("intrinsics.json"), parts[0]).unwrap();
    std::fs::write(dir.join("poses.csv"), parts[1]).unwrap();
    std::fs::write(dir.join(frame_file_name(0)), parts[2]).unwrap();
    if let Ok(rec) = Recording::open(&dir) {
        for i in 0..rec.len().min(4) {
            let _ = rec.load(i);
        }
    }
});
