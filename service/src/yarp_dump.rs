//! Recorded sets in the iCub ecosystem's `yarpdatadumper` layout: one folder per port, each
//! with `info.log` and `data.log`. Numeric ports (`head`, `rightArm`, `torso`) have lines
//! `<count> <timestamp> <v1> <v2> …`; image ports have lines `<count> <timestamp> <file>`
//! (with tags such as `[rgb]` or a type such as `Image:ppm` or `Image:png` before or after
//! the file) with PPM/PGM or PNG files in the port's folder. The packet count may be `-1`
//! (writers that do not count). Frames pair each left image with the nearest right image and
//! the nearest sample of every encoder port, within a tolerance; a frame whose pictures are
//! the same as the frame before (a simulator re-sending its last picture while the arm stands
//! still) is one frame, not many; what cannot be paired is skipped and counted, and
//! malformed lines are skipped and reported, not fatal.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use bodyschema_calib::vision::Image8;
use serde::Deserialize;

use crate::frame_record::FrameRecord;
use crate::set_files::SetFiles;

/// The largest layout file read (bytes).
const MAX_LAYOUT_BYTES: u64 = 64 << 10;

/// Which folder of a dump holds which port, relative to the dump. A TOML file with the same
/// keys overrides the iCub defaults: `left`, `right`, `tolerance_s` and an `[encoders]` table
/// from the robot profile's port names to folders.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YarpLayout {
    pub left: Option<String>,
    pub right: Option<String>,
    #[serde(default)]
    pub encoders: BTreeMap<String, String>,
    /// Largest time difference (s) between a left image and what is paired with it.
    #[serde(default = "default_tolerance")]
    pub tolerance_s: f64,
}

fn default_tolerance() -> f64 {
    0.05
}

impl Default for YarpLayout {
    fn default() -> Self {
        YarpLayout { left: None, right: None, encoders: BTreeMap::new(), tolerance_s: default_tolerance() }
    }
}

/// Where iCub users' dumps usually put the ports, tried in order.
const LEFT_FOLDERS: [&str; 4] = ["images/left", "left", "camLeft", "cam/left"];
const RIGHT_FOLDERS: [&str; 4] = ["images/right", "right", "camRight", "cam/right"];

/// The folders a port is looked for in: its name, its name in camelCase (iCub's `rightArm`
/// for `right_arm`), and both with iCub's `State` suffix.
fn encoder_folders(port: &str) -> Vec<String> {
    let mut camel = String::new();
    let mut upper = false;
    for c in port.chars() {
        if c == '_' {
            upper = true;
        } else if upper {
            camel.extend(c.to_uppercase());
            upper = false;
        } else {
            camel.push(c);
        }
    }
    let mut folders = vec![port.to_owned(), camel.clone(), format!("{port}State"), format!("{camel}State")];
    folders.dedup();
    folders
}

impl YarpLayout {
    /// Reads a layout file (TOML, at most 64 KiB) through `files`.
    pub fn load(path: &Path, files: &SetFiles) -> Result<YarpLayout> {
        let text =
            files.read_text(path, MAX_LAYOUT_BYTES).with_context(|| format!("cannot read {}", path.display()))?;
        let layout: YarpLayout =
            toml::from_str(&text).with_context(|| format!("{}: not a dump layout", path.display()))?;
        if !(layout.tolerance_s.is_finite() && layout.tolerance_s > 0.0) {
            bail!("{}: tolerance_s must be a positive number of seconds", path.display());
        }
        Ok(layout)
    }
}

/// True when `dir` looks like a dump: some folder below it (two levels at most) has a `data.log`.
pub fn is_dump(dir: &Path, files: &SetFiles) -> bool {
    let has_log = |d: &Path| files.is_file(&d.join("data.log"));
    let children = |d: &Path| -> Vec<PathBuf> { files.subfolders(d) };
    children(dir).iter().any(|c| has_log(c) || children(c).iter().any(|g| has_log(g)))
}

/// One parsed line of a `data.log`.
#[derive(Debug, Clone, PartialEq)]
struct Entry {
    timestamp: f64,
    /// The values after the timestamp, parentheses dropped.
    tokens: Vec<String>,
}

/// What reading a port gave: its entries and the malformed lines (file:line: why).
fn read_port(folder: &Path, files: &SetFiles) -> Result<(Vec<Entry>, Vec<String>)> {
    let path = folder.join("data.log");
    let text = files.read_text(&path, u64::MAX).with_context(|| format!("cannot read {}", path.display()))?;
    let mut entries = Vec::new();
    let mut malformed = Vec::new();
    for (number, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let tokens: Vec<&str> = line.split_whitespace().filter(|t| *t != "(" && *t != ")").collect();
        let bad = |why: &str| format!("{}:{}: {why}", path.display(), number + 1);
        if tokens.len() < 3 {
            malformed.push(bad("fewer than three fields (count, timestamp, data)"));
            continue;
        }
        if tokens[0].parse::<i64>().is_err() {
            malformed.push(bad("the first field is not a packet count"));
            continue;
        }
        match tokens[1].parse::<f64>() {
            Ok(t) if t.is_finite() => entries.push(Entry {
                timestamp: t,
                tokens: tokens[2..].iter().map(|t| t.trim_matches(|c| c == '(' || c == ')').to_owned()).collect(),
            }),
            _ => malformed.push(bad("the second field is not a timestamp")),
        }
    }
    entries.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
    Ok((entries, malformed))
}

/// The entry nearest in time to `t`, if within `tolerance`.
fn nearest(entries: &[Entry], t: f64, tolerance: f64) -> Option<&Entry> {
    let i = entries.partition_point(|e| e.timestamp < t);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|k| entries.get(k))
        .min_by(|a, b| (a.timestamp - t).abs().total_cmp(&(b.timestamp - t).abs()))
        .filter(|e| (e.timestamp - t).abs() <= tolerance)
}

/// A dump read into frames.
#[derive(Debug)]
pub struct YarpDump {
    pub frames: Vec<FrameRecord>,
    /// Left images without a right image or an encoder sample within the tolerance.
    pub unmatched: usize,
    /// Frames dropped because both their pictures were the frame before's, byte for byte.
    pub repeated: usize,
    /// Lines skipped as malformed (file:line: why).
    pub malformed: Vec<String>,
    /// The folders used: camera or port name → folder.
    pub folders: BTreeMap<String, String>,
}

fn find_folder(
    dir: &Path,
    given: Option<&String>,
    candidates: &[&str],
    what: &str,
    files: &SetFiles,
) -> Result<Option<String>> {
    let has_log = |folder: &str| -> Result<bool> { Ok(files.is_file(&SetFiles::join(dir, folder)?.join("data.log"))) };
    if let Some(folder) = given {
        if !has_log(folder)? {
            bail!("{}: the layout's {what} folder '{folder}' has no data.log", dir.display());
        }
        return Ok(Some(folder.clone()));
    }
    for candidate in candidates {
        if has_log(candidate)? {
            return Ok(Some((*candidate).to_owned()));
        }
    }
    Ok(None)
}

/// Reads a dump. `ports` are the encoder ports of the robot profile (name → value count):
/// the `required` ones (the head's and the arm's) must be there, the others are used when
/// found. The left and right images become the frames' images of the cameras `cameras`.
/// Every file is read through `files`.
pub fn read_dump(
    dir: &Path,
    layout: &YarpLayout,
    ports: &BTreeMap<String, usize>,
    required: &[String],
    cameras: [&str; 2],
    files: &SetFiles,
) -> Result<YarpDump> {
    let mut folders = BTreeMap::new();
    let left = find_folder(dir, layout.left.as_ref(), &LEFT_FOLDERS, "left", files)?.with_context(|| {
        format!("{}: no left image port (tried {}); name it in a layout file", dir.display(), LEFT_FOLDERS.join(", "))
    })?;
    let right = find_folder(dir, layout.right.as_ref(), &RIGHT_FOLDERS, "right", files)?.with_context(|| {
        format!("{}: no right image port (tried {}); name it in a layout file", dir.display(), RIGHT_FOLDERS.join(", "))
    })?;
    folders.insert(cameras[0].to_owned(), left.clone());
    folders.insert(cameras[1].to_owned(), right.clone());
    for port in ports.keys() {
        let defaults = encoder_folders(port);
        let defaults: Vec<&str> = defaults.iter().map(String::as_str).collect();
        match find_folder(dir, layout.encoders.get(port), &defaults, port, files)? {
            Some(folder) => {
                folders.insert(port.clone(), folder);
            }
            None if required.contains(port) => {
                bail!(
                    "{}: no '{port}' encoder port (tried {}); name it in a layout file",
                    dir.display(),
                    defaults.join(", ")
                )
            }
            None => {}
        }
    }
    let mut malformed = Vec::new();
    let mut read = |folder: &str| -> Result<Vec<Entry>> {
        let (entries, bad) = read_port(&SetFiles::join(dir, folder)?, files)?;
        malformed.extend(bad);
        Ok(entries)
    };
    let mut rejected = Vec::new();
    let lefts = read(&left)?;
    let rights = read(&right)?;
    let mut encoders: Vec<(String, usize, Vec<Entry>)> = Vec::new();
    for (port, &count) in ports {
        if let Some(folder) = folders.get(port) {
            let entries = read(folder)?;
            // A sample with the wrong number of values or a non-number is malformed.
            let (good, bad): (Vec<Entry>, Vec<Entry>) = entries.into_iter().partition(|e| {
                e.tokens.len() == count && e.tokens.iter().all(|t| t.parse::<f64>().is_ok_and(f64::is_finite))
            });
            for entry in bad {
                rejected.push(format!(
                    "{}/data.log: sample at {} has not {count} finite values",
                    dir.join(folder).display(),
                    entry.timestamp
                ));
            }
            encoders.push((port.clone(), count, good));
        }
    }
    malformed.extend(rejected);
    let image_file = |folder: &str, entry: &Entry| format!("{folder}/{}", image_token(&entry.tokens));
    let mut frames = Vec::new();
    let mut unmatched = 0;
    let (mut repeated, mut last_pictures) = (0, None);
    for l in &lefts {
        let Some(r) = nearest(&rights, l.timestamp, layout.tolerance_s) else {
            unmatched += 1;
            continue;
        };
        let mut values = BTreeMap::new();
        for (port, _, entries) in &encoders {
            if let Some(e) = nearest(entries, l.timestamp, layout.tolerance_s) {
                values.insert(port.clone(), e.tokens.iter().filter_map(|t| t.parse().ok()).collect());
            }
        }
        if values.len() != encoders.len() {
            unmatched += 1;
            continue;
        }
        let (left_file, right_file) = (image_file(&left, l), image_file(&right, r));
        let pictures = Some([picture_digest(dir, &left_file, files), picture_digest(dir, &right_file, files)]);
        // A file that cannot be read is not a repeat: reading the frame says what is wrong.
        if pictures.is_some_and(|p| p.iter().all(Option::is_some)) && pictures == last_pictures {
            repeated += 1;
            continue;
        }
        last_pictures = pictures;
        frames.push(FrameRecord {
            index: frames.len(),
            timestamp: l.timestamp,
            encoders: values,
            images: BTreeMap::from([(cameras[0].to_owned(), left_file), (cameras[1].to_owned(), right_file)]),
        });
    }
    Ok(YarpDump { frames, unmatched, repeated, malformed, folders })
}

/// The file of an image port's line: the first field named like an image file (`.ppm`,
/// `.pgm`, `.png`), so that type tags before or after it (`[rgb]`, `Image:ppm`) are passed
/// over; the first field when none is.
fn image_token(tokens: &[String]) -> &str {
    let is_image = |t: &&String| {
        let lower = t.to_ascii_lowercase();
        [".ppm", ".pgm", ".png"].iter().any(|e| lower.ends_with(e)) && !lower.starts_with('[')
    };
    tokens.iter().find(is_image).or(tokens.first()).map_or("", String::as_str)
}

/// The length and a digest of a picture file's bytes (`None` when it cannot be read), to tell
/// a re-sent picture from a new one.
fn picture_digest(dir: &Path, file: &str, files: &SetFiles) -> Option<(u64, u64)> {
    use std::hash::Hasher as _;
    use std::io::Read as _;
    let path = SetFiles::join(dir, file).ok()?;
    let (mut opened, _) = files.open(&path, u64::MAX).ok()?;
    let mut bytes = Vec::new();
    opened.read_to_end(&mut bytes).ok()?;
    // SipHash with fixed keys: the same bytes give the same digest in every run.
    let mut hasher = std::hash::DefaultHasher::new();
    hasher.write(&bytes);
    Some((bytes.len() as u64, hasher.finish()))
}

/// A binary PPM (P6, RGB) or PGM (P5, gray), 8-bit, as yarpdatadumper writes them, of at
/// most 4096 × 4096 pixels.
pub fn read_pnm(path: &Path) -> Result<Image8> {
    let (file, _) = SetFiles::anywhere().open(path, u64::MAX)?;
    crate::image_decode::decode_pnm(std::io::BufReader::new(file), &crate::image_decode::SizeLimits::default())
        .with_context(|| path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(path: &Path, text: &str) {
        std::fs::create_dir_all(path.parent().expect("parent")).expect("dir");
        std::fs::write(path, text).expect("write");
    }

    fn ppm(path: &Path, w: u32, h: u32, value: u8) {
        let mut bytes = format!("P6\n# yarp\n{w} {h}\n255\n").into_bytes();
        bytes.extend(std::iter::repeat_n(value, (w * h * 3) as usize));
        std::fs::write(path, bytes).expect("ppm");
    }

    #[test]
    fn a_port_is_looked_for_under_its_name_camel_case_and_state_suffix() {
        assert_eq!(encoder_folders("right_arm"), ["right_arm", "rightArm", "right_armState", "rightArmState"]);
        assert_eq!(encoder_folders("head"), ["head", "headState"]);
    }

    #[test]
    fn a_dump_pairs_frames_by_time_and_reports_what_it_skips() {
        let dir = tempfile::tempdir().expect("tempdir");
        let d = dir.path();
        let mut left = String::new();
        let mut right = String::new();
        for k in 0..4 {
            let t = 100.0 + k as f64 * 0.1;
            left += &format!("{k} {t:.3} {k:08}.ppm [rgb]\n");
            // The right camera misses the last frame.
            if k < 3 {
                right += &format!("{k} {:.3} {k:08}.ppm\n", t + 0.01);
            }
            for side in ["left", "right"] {
                std::fs::create_dir_all(d.join("images").join(side)).expect("dir");
                ppm(&d.join(format!("images/{side}/{k:08}.ppm")), 4, 3, 10 * k as u8);
            }
        }
        write(&d.join("images/left/data.log"), &left);
        write(&d.join("images/right/data.log"), &right);
        write(&d.join("images/left/info.log"), "Type: Image;\n");
        let mut head = String::new();
        let mut arm = String::new();
        for k in 0..8 {
            let t = 100.0 + k as f64 * 0.05;
            head += &format!("{k} {t:.3} -25.0 0.0 -20.0 -10.0 0.0 5.0\n");
            let values: Vec<String> = (0..16).map(|i| format!("{}", i as f64 + k as f64)).collect();
            arm += &format!("{k} {t:.3} {}\n", values.join(" "));
        }
        arm += "oops this is not a line\n9 100.5 1 2 3\n";
        write(&d.join("head/data.log"), &head);
        write(&d.join("rightArm/data.log"), &arm);
        let files = SetFiles::anywhere();
        assert!(is_dump(d, &files));
        let ports = BTreeMap::from([("head".to_owned(), 6), ("right_arm".to_owned(), 16), ("torso".to_owned(), 3)]);
        let required = ["head".to_owned(), "right_arm".to_owned()];
        let dump = read_dump(d, &YarpLayout::default(), &ports, &required, ["left", "right"], &files).expect("dump");
        assert_eq!(dump.frames.len(), 3);
        assert_eq!(dump.unmatched, 1, "the left image without a right one");
        assert_eq!(dump.malformed.len(), 2, "{:?}", dump.malformed);
        let f1 = &dump.frames[1];
        assert_eq!(f1.images["left"], "images/left/00000001.ppm");
        assert_eq!(f1.images["right"], "images/right/00000001.ppm");
        assert_eq!(f1.encoders["head"], vec![-25.0, 0.0, -20.0, -10.0, 0.0, 5.0]);
        assert_eq!(f1.encoders["right_arm"][0], 2.0, "the arm sample at 100.1 s (k = 2)");
        assert!(!f1.encoders.contains_key("torso"), "no torso port in this dump");
        let image = read_pnm(&d.join("images/left/00000002.ppm")).expect("ppm");
        assert_eq!((image.width, image.height, image.channels, image.data[0]), (4, 3, 3, 20));

        // A layout naming a folder that does not exist is an error naming it.
        let layout = YarpLayout { left: Some("nowhere".into()), ..Default::default() };
        let error =
            read_dump(d, &layout, &ports, &required, ["left", "right"], &files).expect_err("missing").to_string();
        assert!(error.contains("nowhere"), "{error}");
        std::fs::write(d.join("bad.ppm"), b"P3\n1 1\n255\n0 0 0").expect("write");
        let error = format!("{:#}", read_pnm(&d.join("bad.ppm")).expect_err("ASCII PPM"));
        assert!(
            error.contains("not a binary PPM") && !error.contains("P3"),
            "the file's bytes are not echoed: {error}"
        );
    }

    #[test]
    fn counts_of_minus_one_type_tags_and_re_sent_pictures_read_as_other_tools_write_them() {
        let dir = tempfile::tempdir().expect("tempdir");
        let d = dir.path();
        let (mut left, mut right, mut head, mut arm) = (String::new(), String::new(), String::new(), String::new());
        // Six pictures per camera, sent as a simulator does: 0 and 1 twice each (the arm still),
        // then 2; the lines carry a count of -1 and a type tag before or after the file.
        for (k, picture) in [0u8, 0, 1, 1, 1, 2].iter().enumerate() {
            let t = 10.0 + k as f64 * 0.1;
            left += &format!("-1 {t:.3} Image:ppm {k:08}.ppm\n");
            right += &format!("-1 {t:.3} {k:08}.ppm [Image:ppm]\n");
            for side in ["left", "right"] {
                std::fs::create_dir_all(d.join(side)).expect("dir");
                ppm(&d.join(format!("{side}/{k:08}.ppm")), 4, 3, 40 * picture);
            }
            head += &format!("-1 {t:.3} -25.0 0.0 -20.0 -10.0 0.0 5.0\n");
            arm += &format!("-1 {t:.3} {}\n", vec!["1.0"; 16].join(" "));
        }
        write(&d.join("left/data.log"), &left);
        write(&d.join("right/data.log"), &right);
        write(&d.join("head/data.log"), &head);
        write(&d.join("rightArm/data.log"), &arm);
        let files = SetFiles::anywhere();
        let ports = BTreeMap::from([("head".to_owned(), 6), ("right_arm".to_owned(), 16)]);
        let required = ["head".to_owned(), "right_arm".to_owned()];
        let dump = read_dump(d, &YarpLayout::default(), &ports, &required, ["left", "right"], &files).expect("dump");
        assert!(dump.malformed.is_empty(), "a count of -1 is a count: {:?}", dump.malformed);
        assert_eq!(dump.frames.len(), 3, "one frame per distinct picture");
        assert_eq!(dump.repeated, 3);
        let files_of = |f: &FrameRecord| (f.images["left"].clone(), f.images["right"].clone());
        assert_eq!(files_of(&dump.frames[0]), ("left/00000000.ppm".into(), "right/00000000.ppm".into()));
        assert_eq!(files_of(&dump.frames[1]), ("left/00000002.ppm".into(), "right/00000002.ppm".into()));
        assert_eq!(files_of(&dump.frames[2]), ("left/00000005.ppm".into(), "right/00000005.ppm".into()));
        assert_eq!(dump.frames.iter().map(|f| f.index).collect::<Vec<_>>(), [0, 1, 2]);
        assert_eq!(image_token(&["[rgb]".into(), "a.PNG".into()]), "a.PNG");
        assert_eq!(image_token(&["frame".into()]), "frame", "no image name: the first field, as before");
    }
}
