//! Frame folders: recorded from real CARLA, or written by `sightline render --trajectory`.
//!
//! # Folder format
//!
//! ```text
//! DIR/poses.csv         frame,x,y,z,roll,pitch,yaw   one row per frame
//! DIR/intrinsics.json   {"width": 800, "height": 600, "fx": 400, "fy": 400, "cx": 400, "cy": 300,
//!                        "mount": {"forward": 1.6, "up": 1.7}}
//! DIR/frame_00000.png   one image per row of poses.csv: frame_{frame:05}.png (RGB or greyscale)
//! ```
//!
//! **Frame names.** `intrinsics.json` may give `"frame_pattern"`, a printf-style name with one
//! `%d` conversion for the frame number, optionally zero-padded to a width (`%05d`, `%06d`), and
//! nothing else variable: the default is `frame_%05d.png`; CARLA's own tutorial
//! (`image.save_to_disk('%06d.png' % image.frame)`) is `"%06d.png"`. Frames may be **PNG or
//! JPEG**, told apart by their contents (the magic bytes), not by the extension.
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
//! frame numbers are unique, every image exists, is a PNG or JPEG and has the declared size: its header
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

/// The default frame-name pattern (`frame_00000.png`, ...).
pub const DEFAULT_FRAME_PATTERN: &str = "frame_%05d.png";

/// The image file name of frame `n`: `frame_{n:05}.png`.
pub fn frame_file_name(n: u64) -> String {
    format!("frame_{n:05}.png")
}

/// A frame-name pattern: a printf-style name with exactly one `%d` conversion, optionally
/// zero-padded (`%05d`), for the frame number (`%%` is a literal `%`). Written by hand: the
/// pattern is this one conversion, not a formatting language.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FramePattern {
    text: String,
    prefix: String,
    width: usize,
    suffix: String,
}

impl FramePattern {
    /// Parses `text` (`frame_%05d.png`, `%06d.png`, `%d.jpg`); the error says what is wrong.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut prefix = String::new();
        let mut suffix = String::new();
        let mut width = None;
        let mut chars = text.chars().peekable();
        while let Some(c) = chars.next() {
            let out = if width.is_none() {
                &mut prefix
            } else {
                &mut suffix
            };
            if c != '%' {
                out.push(c);
                continue;
            }
            if chars.peek() == Some(&'%') {
                chars.next();
                out.push('%');
                continue;
            }
            let mut digits = String::new();
            while let Some(d) = chars.peek().filter(|d| d.is_ascii_digit()) {
                digits.push(*d);
                chars.next();
            }
            if chars.next() != Some('d') {
                return Err(format!(
                    "frame_pattern `{text}`: only %d or %0Nd (the frame number) may follow a %"
                ));
            }
            if width.is_some() {
                return Err(format!(
                    "frame_pattern `{text}` has two %d conversions; it needs exactly one"
                ));
            }
            if !digits.is_empty() && !digits.starts_with('0') {
                // `%5d` pads with spaces in printf: not a usable file name.
                return Err(format!(
                    "frame_pattern `{text}`: pad with zeros (%0{digits}d), not spaces"
                ));
            }
            let w: usize = if digits.is_empty() {
                0
            } else {
                digits
                    .parse()
                    .map_err(|_| format!("frame_pattern `{text}`: bad width"))?
            };
            if w > 20 {
                return Err(format!(
                    "frame_pattern `{text}`: width {w} is more than 20 digits"
                ));
            }
            width = Some(w);
        }
        let width = width.ok_or_else(|| {
            format!("frame_pattern `{text}` has no %d for the frame number (e.g. %06d.png)")
        })?;
        if prefix.contains('/') || suffix.contains('/') || prefix.contains('\\') {
            return Err(format!(
                "frame_pattern `{text}`: a file name in the folder, without directories"
            ));
        }
        Ok(Self {
            text: text.to_string(),
            prefix,
            width,
            suffix,
        })
    }

    /// The pattern as written.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// The file name of frame `n`.
    pub fn name(&self, n: u64) -> String {
        format!("{}{n:0w$}{}", self.prefix, self.suffix, w = self.width)
    }
}

impl Default for FramePattern {
    fn default() -> Self {
        Self::parse(DEFAULT_FRAME_PATTERN).expect("the default pattern parses")
    }
}

/// `intrinsics.json` as written (all fields) and as read (`fov` instead of the focal lengths
/// and principal point is accepted too).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// Frame-name pattern ([`FramePattern`]; default `frame_%05d.png`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_pattern: Option<String>,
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
            frame_pattern: None,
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
    pattern: FramePattern,
}

/// PNG or JPEG, from the file's first bytes.
fn image_format(path: &Path, head: &[u8]) -> Result<image::ImageFormat, SceneError> {
    match image::guess_format(head) {
        Ok(f @ (image::ImageFormat::Png | image::ImageFormat::Jpeg)) => Ok(f),
        Ok(other) => Err(SceneError::Image {
            path: path.to_path_buf(),
            message: format!("{other:?} image; frames must be PNG or JPEG"),
        }),
        Err(e) => Err(SceneError::Image {
            path: path.to_path_buf(),
            message: format!("not a PNG or JPEG image ({e})"),
        }),
    }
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
        let pattern = match &intr.frame_pattern {
            Some(p) => FramePattern::parse(p).map_err(|message| SceneError::Intrinsics {
                path: ipath.clone(),
                message,
            })?,
            None => FramePattern::default(),
        };
        let ppath = dir.join(POSES_FILE);
        let text = fs::read_to_string(&ppath).map_err(SceneError::io("read", &ppath))?;
        let poses = parse_poses(&ppath, &text, &camera)?;
        for p in &poses {
            let f = dir.join(pattern.name(p.frame));
            if !f.is_file() {
                return Err(SceneError::MissingFrame {
                    frame: p.frame,
                    path: f,
                });
            }
            let mut head = [0u8; 16];
            let n = {
                use std::io::Read;
                let mut file = fs::File::open(&f).map_err(SceneError::io("read", &f))?;
                file.read(&mut head).map_err(SceneError::io("read", &f))?
            };
            let format = image_format(&f, &head[..n])?;
            let reader = image::io::Reader::with_format(
                std::io::BufReader::new(fs::File::open(&f).map_err(SceneError::io("read", &f))?),
                format,
            );
            let (w, h) = reader.into_dimensions().map_err(|e| SceneError::Image {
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
        Ok(Self {
            dir,
            camera,
            poses,
            pattern,
        })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The camera (from `intrinsics.json`).
    pub fn camera(&self) -> &CameraSpec {
        &self.camera
    }

    /// The frame-name pattern (from `intrinsics.json`).
    pub fn frame_pattern(&self) -> &FramePattern {
        &self.pattern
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
        let path = self.dir.join(self.pattern.name(p.frame));
        let bytes = fs::read(&path).map_err(SceneError::io("read", &path))?;
        let format = image_format(&path, &bytes[..bytes.len().min(16)])?;
        let img = image::load_from_memory_with_format(&bytes, format)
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
