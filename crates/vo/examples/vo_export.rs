//! Writes the frames of the OpenCV cross-check (`tools/reference/vo_reference.py`): database
//! frames on the reference loop and query frames near them, grayscale PGM + depth (`.f32`,
//! little-endian, row-major) + `meta.json` with the poses.
//!
//! ```sh
//! cargo run --release -p sightline-vo --example vo_export -- /tmp/vo_frames
//! ```

use std::io::Write;

#[path = "../tests/common/mod.rs"]
mod common;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).ok_or("usage: vo_export DIR")?;
    std::fs::create_dir_all(&dir)?;
    let set = common::ReferenceSet::render();
    let write = |name: &str, f: &common::Rendered| -> std::io::Result<()> {
        let mut pgm = std::fs::File::create(format!("{dir}/{name}.pgm"))?;
        write!(pgm, "P5\n{} {}\n255\n", f.gray.width(), f.gray.height())?;
        pgm.write_all(f.gray.as_slice())?;
        let bytes: Vec<u8> = f.depth.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(format!("{dir}/{name}.f32"), bytes)?;
        Ok(())
    };
    let mut db = Vec::new();
    for (i, f) in set.database.iter().enumerate() {
        let name = format!("db_{i:02}");
        write(&name, f)?;
        db.push(common::pose_json(&name, &f.pose));
    }
    let mut qs = Vec::new();
    for (i, (f, frame)) in set.queries.iter().enumerate() {
        let name = format!("query_{i:02}");
        write(&name, f)?;
        let mut j = common::pose_json(&name, &f.pose);
        j["database_frame"] = (*frame).into();
        qs.push(j);
    }
    let k = set.intrinsics;
    let meta = serde_json::json!({
        "width": set.width, "height": set.height,
        "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
        "scene_seed": common::SCENE_SEED,
        "database": db, "queries": qs,
    });
    std::fs::write(
        format!("{dir}/meta.json"),
        serde_json::to_string_pretty(&meta)?,
    )?;
    eprintln!(
        "wrote {} database and {} query frames to {dir}",
        set.database.len(),
        set.queries.len()
    );
    Ok(())
}
