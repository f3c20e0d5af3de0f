//! Frame folders: recorded from real CARLA, or written by `sightline render --trajectory`.
//!
//! # Folder format
//!
//! ```text
//! DIR/poses.csv         frame,x,y,z,roll,pitch,yaw   one row per frame
//! DIR/intrinsics.json   {"width": 800, "height": 600, "fx": 400, "fy": 400, "cx": 400, "cy": 300,
//!                        "mount": {"forward": 1.6, "up": 1.7}}
//! DIR/frame_00000.png   one PNG per row of poses.csv: frame_{frame:05}.png (RGB or greyscale)
//! ```
//!
//! `poses.csv` holds the **camera's** world transform for each frame exactly as CARLA's Python
//! API reports a `carla.Transform` (`sensor.get_transform()`, or `image.transform` in a camera
//! callback): location `x, y, z` in metres and rotation `roll, pitch, yaw` in degrees, in
//! Unreal's **left-handed** frame (`x` forward, `y` right, `z` up; yaw positive clockwise seen
//! from above). On load it is converted into Sightline's right-handed frame
//! ([`crate::camera`]) by mirroring `y`: camera position `(x, -y)`, heading `-yaw` (radians); the
//! vehicle pose is the camera position moved back by `mount.forward` along the heading. `z`,
//! `roll` and `pitch` are kept as recorded ([`RecordedPose`]); Sightline's camera model is level,
//! so recordings should be made with a level camera (`pitch = roll = 0` relative to a level road).
//!
//! `intrinsics.json` may give `"fov"` (CARLA's horizontal field-of-view attribute, degrees)
//! instead of `fx, fy, cx, cy`; then `fx = fy = width / (2 tan(fov / 2))` and the principal point
//! is the image centre, as in CARLA. `mount` defaults to CARLA's dashboard mount.
//!
//! [`Recording::open`] checks everything before returning (every row parses and is finite,
//! frame numbers are unique, every image exists, is a PNG and has the declared size: its header
//! is read, not its pixels); any problem is a typed [`SceneError`] and nothing is returned.
//! [`Recording::load`] decodes one frame when it is needed, so a long recording does not have to
//! fit in memory.

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::{CameraSpec, Frame, Mount, Pose, SceneError};

/// Name of the pose table in a frame folder.
pub const POSES_FILE: &str = "poses.csv";
/// Name of the intrinsics file in a frame folder.
pub const INTRINSICS_FILE: &str = "intrinsics.json";
/// Header of `poses.csv`.
pub const POSES_HEADER: &str = "frame,x,y,z,roll,pitch,yaw";

/// The image file name of frame `n`: `frame_{n:05}.png`.
pub fn frame_file_name(n: u64) -> String {
    format!("frame_{n:05}.png")
}

/// `intrinsics.json` as written (all fields) and as read (`fov` instead of the focal lengths
/// and principal point is accepted too).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Focal length along `u` (pixels).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fx: Option<f64>,
    /// Focal length along `v` (pixels).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fy: Option<f64>,
    /// Principal point `u` (pixels).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cx: Option<f64>,
    /// Principal point `v` (pixels).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cy: Option<f64>,
    /// Horizontal field of view (degrees), CARLA's `fov` attribute.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fov: Option<f64>,
    /// Camera mount on the vehicle.
    #[serde(default)]
    pub mount: Mount,
}

impl Intrinsics {
    /// The file contents for `camera`.
    pub fn of(camera: &CameraSpec) -> Self {
        Self {
            width: camera.width,
            height: camera.height,
            fx: Some(camera.fx),
            fy: Some(camera.fy),
            cx: Some(camera.cx),
            cy: Some(camera.cy),
            fov: Some(camera.horizontal_fov_degrees()),
            mount: camera.mount,
        }
    }

    /// The camera these intrinsics describe (one sample per pixel).
    pub fn camera(&self) -> Result<CameraSpec, String> {
        let mut cam = CameraSpec::carla_dashboard(self.width, self.height);
        cam.mount = self.mount;
        match (self.fx, self.fov) {
            (Some(fx), _) => {
                cam.fx = fx;
                cam.fy = self.fy.ok_or("fx is given but fy is missing")?;
                cam.cx = self.cx.ok_or("fx is given but cx is missing")?;
                cam.cy = self.cy.ok_or("fx is given but cy is missing")?;
            }
            (None, Some(fov)) => {
                if !(fov.is_finite() && fov > 0.0 && fov < 180.0) {
                    return Err(format!("fov = {fov}: must be between 0 and 180 degrees"));
                }
                let f = f64::from(self.width) / (2.0 * (fov.to_radians() / 2.0).tan());
                cam.fx = f;
                cam.fy = f;
            }
            (None, None) => return Err("give fx, fy, cx, cy or fov".into()),
        }
        cam.validate().map_err(|e| e.to_string())?;
        Ok(cam)
    }
}

/// One row of `poses.csv`, converted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RecordedPose {
    /// The frame number (the `frame` column).
    pub frame: u64,
    /// The vehicle pose in Sightline's frame.
    pub pose: Pose,
    /// Recorded camera height `z` (metres).
    pub z: f64,
    /// Recorded roll (degrees, CARLA's convention).
    pub roll: f64,
    /// Recorded pitch (degrees, CARLA's convention).
    pub pitch: f64,
}

/// The CARLA transform row `(x, y, z, roll, pitch, yaw)` (metres, degrees, left-handed) of the
/// camera on a vehicle at `pose`: the inverse of the conversion on load.
pub fn carla_camera_transform(camera: &CameraSpec, pose: &Pose) -> [f64; 6] {
    let c = camera.centre(pose);
    [c[0], -c[1], c[2], 0.0, 0.0, -pose.yaw.to_degrees()]
}

/// The vehicle pose for a CARLA camera transform (the conversion on load).
pub fn pose_from_carla(camera: &CameraSpec, x: f64, y: f64, yaw_degrees: f64) -> Pose {
    let yaw = -yaw_degrees.to_radians();
    let (s, c) = yaw.sin_cos();
    Pose::new(
        x - camera.mount.forward * c,
        -y - camera.mount.forward * s,
        yaw,
    )
}

/// `poses.csv` for the given frames (frame number, vehicle pose).
pub fn poses_csv(camera: &CameraSpec, poses: &[(u64, Pose)]) -> String {
    let mut out = String::from(POSES_HEADER);
    out.push('\n');
    for (n, p) in poses {
        let t = carla_camera_transform(camera, p);
        out.push_str(&format!(
            "{n},{},{},{},{},{},{}\n",
            t[0], t[1], t[2], t[3], t[4], t[5]
        ));
    }
    out
}

/// A validated frame folder.
#[derive(Debug, Clone)]
pub struct Recording {
    dir: PathBuf,
    camera: CameraSpec,
    poses: Vec<RecordedPose>,
}

impl Recording {
    /// Opens and checks a frame folder (see the module docs); nothing is returned unless every
    /// frame is present and well-formed.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, SceneError> {
        let dir = dir.as_ref().to_path_buf();
        let ipath = dir.join(INTRINSICS_FILE);
        let text = fs::read_to_string(&ipath).map_err(SceneError::io("read", &ipath))?;
        let intr: Intrinsics = serde_json::from_str(&text).map_err(|e| SceneError::Intrinsics {
            path: ipath.clone(),
            message: e.to_string(),
        })?;
        let camera = intr.camera().map_err(|message| SceneError::Intrinsics {
            path: ipath.clone(),
            message,
        })?;
        let ppath = dir.join(POSES_FILE);
        let text = fs::read_to_string(&ppath).map_err(SceneError::io("read", &ppath))?;
        let poses = parse_poses(&ppath, &text, &camera)?;
        for p in &poses {
            let f = dir.join(frame_file_name(p.frame));
            if !f.is_file() {
                return Err(SceneError::MissingFrame {
                    frame: p.frame,
                    path: f,
                });
            }
            let (w, h) = image::image_dimensions(&f).map_err(|e| SceneError::Image {
                path: f.clone(),
                message: e.to_string(),
            })?;
            if (w, h) != (camera.width, camera.height) {
                return Err(SceneError::WrongImageSize {
                    path: f,
                    width: camera.width,
                    height: camera.height,
                    found_width: w,
                    found_height: h,
                });
            }
        }
        Ok(Self { dir, camera, poses })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The camera (from `intrinsics.json`).
    pub fn camera(&self) -> &CameraSpec {
        &self.camera
    }

    /// The poses, in the order of `poses.csv`.
    pub fn poses(&self) -> &[RecordedPose] {
        &self.poses
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there are no frames (never true for an opened recording).
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Decodes frame `i` (the `i`-th row of `poses.csv`) as RGB; greyscale images are expanded.
    /// Recorded frames carry no depth (`depth` is empty).
    pub fn load(&self, i: usize) -> Result<Frame, SceneError> {
        let p = self.poses.get(i).ok_or_else(|| {
            SceneError::invalid(
                "frame index",
                i,
                format!("the recording has {} frames", self.poses.len()),
            )
        })?;
        let path = self.dir.join(frame_file_name(p.frame));
        let bytes = fs::read(&path).map_err(SceneError::io("read", &path))?;
        let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
            .map_err(|e| SceneError::Image {
                path: path.clone(),
                message: e.to_string(),
            })?
            .to_rgb8();
        if img.dimensions() != (self.camera.width, self.camera.height) {
            return Err(SceneError::WrongImageSize {
                path,
                width: self.camera.width,
                height: self.camera.height,
                found_width: img.width(),
                found_height: img.height(),
            });
        }
        Ok(Frame::from_parts(
            self.camera.width,
            self.camera.height,
            img.into_raw(),
            Vec::new(),
            p.pose,
        ))
    }
}

fn parse_poses(
    path: &Path,
    text: &str,
    camera: &CameraSpec,
) -> Result<Vec<RecordedPose>, SceneError> {
    let bad = |line: usize, message: String| SceneError::MalformedPose {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text.lines().enumerate();
    let (_, header) = lines.next().ok_or_else(|| {
        bad(
            1,
            format!("empty file; the header must be `{POSES_HEADER}`"),
        )
    })?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let want = ["frame", "x", "y", "z", "roll", "pitch", "yaw"];
    let mut idx = [0usize; 7];
    for (k, w) in want.iter().enumerate() {
        idx[k] = names.iter().position(|n| n == w).ok_or_else(|| {
            bad(
                1,
                format!("the header has no `{w}` column; it must name `{POSES_HEADER}`"),
            )
        })?;
    }
    let mut out = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for (i, line) in lines {
        let ln = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(bad(
                ln,
                format!(
                    "{} values, but the header has {} columns",
                    cells.len(),
                    names.len()
                ),
            ));
        }
        let frame: u64 = cells[idx[0]].parse().map_err(|_| {
            bad(
                ln,
                format!("frame = `{}` is not a non-negative integer", cells[idx[0]]),
            )
        })?;
        let mut v = [0.0f64; 6];
        for k in 0..6 {
            let cell = cells[idx[k + 1]];
            v[k] = cell
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    bad(
                        ln,
                        format!("{} = `{cell}` is not a finite number", want[k + 1]),
                    )
                })?;
        }
        if !seen.insert(frame) {
            return Err(bad(ln, format!("frame {frame} appears twice")));
        }
        let [x, y, z, roll, pitch, yaw] = v;
        out.push(RecordedPose {
            frame,
            pose: pose_from_carla(camera, x, y, yaw),
            z,
            roll,
            pitch,
        });
    }
    if out.is_empty() {
        return Err(SceneError::EmptyRecording {
            path: path.to_path_buf(),
        });
    }
    Ok(out)
}
