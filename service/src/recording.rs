//! Recorded sets. The project's own format: `manifest.json` (robot, cameras, calibrated
//! joints, encoder ports), `frames.jsonl` (per frame: timestamp, encoder values in degrees,
//! image files), PNG images, and — for simulated sets — `ground_truth.json`, which
//! calibration never reads. `yarpdatadumper` dumps are read into the same structures
//! ([`crate::yarp_dump`]), with the cameras and joints of the robot profile.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use bodyschema_calib::vision::Image8;
use bodyschema_model::{Intrinsics, RobotProfile};
use serde::{Deserialize, Serialize};

use crate::frame_record::FrameRecord;
use crate::image_decode::SizeLimits;
use crate::set_files::SetFiles;

pub const FORMAT: &str = "bodyschema-recording";
pub const VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    /// The URDF the set was recorded with (absolute, or relative to the set); absent = bundled robot.
    pub urdf: Option<String>,
    /// The robot profile it was recorded with (absolute, or relative to the set); absent =
    /// the one beside the URDF.
    #[serde(default)]
    pub profile: Option<String>,
    /// The profile arm the set records; absent = the profile's first arm.
    #[serde(default)]
    pub arm: Option<String>,
    pub cameras: Vec<CameraEntry>,
    /// The joints whose offsets are estimated.
    pub joints: Vec<String>,
    /// The links rendered for scoring: these and everything below them.
    pub rendered_links_from: Vec<String>,
    pub encoder_ports: Vec<PortEntry>,
    pub frames: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraEntry {
    pub name: String,
    #[serde(flatten)]
    pub intrinsics: Intrinsics,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PortEntry {
    pub name: String,
    pub values: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    pub offsets_deg: BTreeMap<String, f64>,
}

/// A recorded set opened for reading.
#[derive(Debug)]
pub struct Recording {
    pub dir: PathBuf,
    pub manifest: Manifest,
    pub frames: Vec<FrameRecord>,
    /// Where and how much its images may be read from.
    pub files: SetFiles,
}

/// The largest manifest, layout file or ground truth read (bytes).
const MAX_SMALL_FILE_BYTES: u64 = 1 << 20;

/// Which layout a recorded set's folder holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SetFormat {
    /// `manifest.json` when there is one, else a yarpdatadumper dump
    Auto,
    /// The project's own format
    Bodyschema,
    /// yarpdatadumper: one folder per port with data.log
    Yarp,
}

impl Recording {
    /// Opens a set in `format`; a dump takes its cameras (the gaze's), the joints and links of
    /// `profile`'s arm `arm` (the first when empty) and its ports from `profile`, its folders
    /// from `layout` (a TOML file) or the iCub defaults; every file is read through `files`.
    pub fn open_as(
        dir: &Path,
        format: SetFormat,
        layout: Option<&Path>,
        profile: &RobotProfile,
        arm: &str,
        files: &SetFiles,
    ) -> Result<Recording> {
        files.check_dir(dir)?;
        let format = match format {
            SetFormat::Auto if files.is_file(&dir.join("manifest.json")) => SetFormat::Bodyschema,
            SetFormat::Auto if crate::yarp_dump::is_dump(dir, files) => SetFormat::Yarp,
            SetFormat::Auto => bail!(
                "{}: neither a recorded set (manifest.json) nor a yarpdatadumper dump (port folders with data.log)",
                dir.display()
            ),
            other => other,
        };
        if format == SetFormat::Bodyschema {
            return Recording::open_in(dir, files);
        }
        let layout = match layout {
            Some(path) => crate::yarp_dump::YarpLayout::load(path, files)?,
            None => crate::yarp_dump::YarpLayout::default(),
        };
        let ports: BTreeMap<String, usize> = profile
            .encoders
            .port_names()
            .map(|p| Ok((p.to_owned(), profile.encoders.port_values(p)?.len())))
            .collect::<Result<_>>()?;
        let arm = profile.arm(arm).context("--arm")?;
        let gaze = profile.gaze().context("a dump's cameras are the profile's [gaze] cameras")?;
        let required: Vec<String> = [gaze.port.clone(), arm.port.clone()].into_iter().flatten().collect();
        let cameras = [gaze.left_camera.as_str(), gaze.right_camera.as_str()];
        let dump = crate::yarp_dump::read_dump(dir, &layout, &ports, &required, cameras, files)?;
        for line in &dump.malformed {
            tracing::warn!("skipped a malformed line: {line}");
        }
        tracing::info!(
            frames = dump.frames.len(),
            unmatched = dump.unmatched,
            repeated = dump.repeated,
            malformed = dump.malformed.len(),
            folders = ?dump.folders,
            "read a yarpdatadumper dump"
        );
        if dump.frames.is_empty() {
            bail!(
                "{}: no frame pairs a left and a right image with every encoder port within {} s",
                dir.display(),
                layout.tolerance_s
            );
        }
        let cameras = cameras
            .iter()
            .map(|name| {
                let camera = profile
                    .camera(name)
                    .with_context(|| format!("the robot profile has no '{name}' camera for the dump"))?;
                Ok(CameraEntry { name: camera.name.clone(), intrinsics: camera.intrinsics })
            })
            .collect::<Result<_>>()?;
        let manifest = Manifest {
            format: FORMAT.into(),
            version: VERSION,
            urdf: None,
            profile: None,
            arm: Some(arm.name.clone()),
            cameras,
            joints: arm.joints.clone(),
            rendered_links_from: arm.render_from.clone(),
            encoder_ports: dump
                .folders
                .keys()
                .filter(|k| ports.contains_key(*k))
                .map(|p| Ok(PortEntry { name: p.clone(), values: profile.encoders.port_values(p)?.to_vec() }))
                .collect::<Result<_>>()?,
            frames: dump.frames.len(),
        };
        Ok(Recording { dir: dir.to_owned(), manifest, frames: dump.frames, files: files.clone() })
    }

    /// Opens a set in the project's own format from the command line's files.
    pub fn open(dir: &Path) -> Result<Recording> {
        Recording::open_in(dir, &SetFiles::anywhere())
    }

    /// Opens a set in the project's own format, reading through `files`.
    pub fn open_in(dir: &Path, files: &SetFiles) -> Result<Recording> {
        let manifest_path = dir.join("manifest.json");
        let text = files
            .read_text(&manifest_path, MAX_SMALL_FILE_BYTES)
            .with_context(|| format!("{} is not a recorded set: cannot read manifest.json", dir.display()))?;
        let manifest: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a valid manifest", manifest_path.display()))?;
        if manifest.format != FORMAT || manifest.version != VERSION {
            bail!(
                "{}: format {} version {} is not {FORMAT} version {VERSION}",
                manifest_path.display(),
                manifest.format,
                manifest.version
            );
        }
        let frames_path = dir.join("frames.jsonl");
        let text = files.read_text(&frames_path, u64::MAX)?;
        let mut frames = Vec::new();
        for (line_number, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let frame: FrameRecord = serde_json::from_str(line).with_context(|| {
                format!("{}: line {} is not a frame record", frames_path.display(), line_number + 1)
            })?;
            for camera in &manifest.cameras {
                if !frame.images.contains_key(&camera.name) {
                    bail!("{}: frame {} has no image for camera '{}'", frames_path.display(), frame.index, camera.name);
                }
            }
            frames.push(frame);
        }
        Ok(Recording { dir: dir.to_owned(), manifest, frames, files: files.clone() })
    }

    /// The image of one camera in one frame, its declared size checked against the camera's
    /// before it is decoded.
    pub fn image(&self, frame: &FrameRecord, camera: &CameraEntry) -> Result<Image8> {
        let file = frame
            .images
            .get(&camera.name)
            .with_context(|| format!("frame {}: no image for camera '{}'", frame.index, camera.name))?;
        let path = SetFiles::join(&self.dir, file)?;
        let limits =
            SizeLimits::for_camera(self.files.max_image_pixels(), camera.intrinsics.width, camera.intrinsics.height);
        read_image(&self.files, &path, &limits)
            .with_context(|| format!("frame {}: camera '{}': {}", frame.index, camera.name, path.display()))
    }

    pub fn ground_truth(dir: &Path) -> Result<GroundTruth> {
        let path = dir.join("ground_truth.json");
        let text = SetFiles::anywhere()
            .read_text(&path, MAX_SMALL_FILE_BYTES)
            .with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{}: not a valid ground truth", path.display()))
    }
}

/// A PPM/PGM (by its extension) or PNG file read through `files` within `limits`.
fn read_image(files: &SetFiles, path: &Path, limits: &SizeLimits) -> Result<Image8> {
    let is_pnm = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("ppm") || e.eq_ignore_ascii_case("pgm"));
    let (file, _) = files.open(path, u64::MAX)?;
    let reader = std::io::BufReader::new(file);
    if is_pnm {
        crate::image_decode::decode_pnm(reader, limits)
    } else {
        crate::image_decode::decode_png(reader, limits)
    }
}

/// An 8-bit gray or RGB PNG (RGBA and gray+alpha lose their alpha), of at most 4096 × 4096.
pub fn read_png(path: &Path) -> Result<Image8> {
    read_image(&SetFiles::anywhere(), path, &SizeLimits::default()).with_context(|| path.display().to_string())
}

/// Decodes a PNG (grey, RGB, with or without alpha; 16-bit stripped to 8) of at most
/// 4096 × 4096 pixels, named `what` in errors.
pub fn decode_png(source: impl std::io::BufRead + std::io::Seek, what: &str) -> Result<Image8> {
    crate::image_decode::decode_png(source, &SizeLimits::default()).with_context(|| what.to_owned())
}

/// Writes a set as it is recorded: the manifest, then one line per frame.
#[derive(Debug)]
pub struct RecordingWriter {
    dir: PathBuf,
    frames: std::io::BufWriter<std::fs::File>,
}

impl RecordingWriter {
    pub fn create(dir: &Path, manifest: &Manifest) -> Result<RecordingWriter> {
        std::fs::create_dir_all(dir.join("frames")).with_context(|| format!("cannot create {}", dir.display()))?;
        let manifest_path = dir.join("manifest.json");
        std::fs::write(&manifest_path, serde_json::to_string_pretty(manifest)? + "\n")
            .with_context(|| format!("cannot write {}", manifest_path.display()))?;
        let frames_path = dir.join("frames.jsonl");
        let file =
            std::fs::File::create(&frames_path).with_context(|| format!("cannot create {}", frames_path.display()))?;
        Ok(RecordingWriter { dir: dir.to_owned(), frames: std::io::BufWriter::new(file) })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn add_frame(&mut self, frame: &FrameRecord) -> Result<()> {
        writeln!(self.frames, "{}", serde_json::to_string(frame)?).context("cannot write frames.jsonl")?;
        self.frames.flush().context("cannot write frames.jsonl")
    }
}
