//! Property tests of every parser a file or a client reaches: the URDF, meshes, robot
//! profiles, yarpdatadumper logs, PPM/PGM, PNG and JPEG images, reachability-map JSON and
//! particle-filter snapshots. Each is fed mutations of a valid input and arbitrary bytes, and
//! must answer with a value or an error, never a panic, a hang or an unbounded allocation.
//!
//! `cargo test` runs a short bounded number of cases (`PROPTEST_CASES`, 32 by default here);
//! `scripts/fuzz-parsers.sh` runs many more. A failure proptest finds is kept in
//! `service/tests/parser_fuzz.proptest-regressions` and becomes a regression case.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bodyschema::image_decode::{SizeLimits, decode_jpeg, decode_png, decode_pnm};
use bodyschema::set_files::SetFiles;
use bodyschema::yarp_dump::{YarpLayout, read_dump};
use bodyschema_calib::estimation::ParticleFilter;
use bodyschema_calib::reach::map::{Attempt, ReachabilityMap};
use bodyschema_model::{LoadOptions, PackagePath, ProfileSpec, Robot, RobotProfile};
use proptest::prelude::*;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn bundled_urdf() -> PathBuf {
    repo().join("meshes/icub-like/robot.urdf")
}

fn config() -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(32);
    ProptestConfig { cases, max_shrink_iters: 200, ..ProptestConfig::default() }
}

/// A mutation of `base`: bytes overwritten, a span removed, a span repeated, or cut short.
fn mutated(base: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    let len = base.len().max(1);
    (0..4u8, 0..len, 0..len, any::<u8>(), 1..64usize).prop_map(move |(kind, a, b, byte, n)| {
        let mut bytes = base.clone();
        let (start, end) = (a.min(b), a.max(b).min(bytes.len()));
        match kind {
            0 => {
                for k in start..(start + n).min(bytes.len()) {
                    bytes[k] = byte;
                }
            }
            1 => {
                bytes.drain(start..end.min(start + 64 * n));
            }
            2 => {
                let span = bytes[start..end.min(start + n)].to_vec();
                for _ in 0..n {
                    bytes.splice(start..start, span.iter().copied());
                }
            }
            _ => bytes.truncate(start),
        }
        bytes
    })
}

/// Text with a number replaced by an extreme one (NaN, infinities, 1e308, huge counts).
fn extreme_numbers(base: String) -> impl Strategy<Value = String> {
    let positions: Vec<usize> = base.match_indices(|c: char| c.is_ascii_digit()).map(|(i, _)| i).collect();
    let positions = if positions.is_empty() { vec![0] } else { positions };
    let values = ["1e308", "-1e308", "NaN", "inf", "4294967295", "18446744073709551616", "-0", "1e-320", "0"];
    (prop::sample::select(positions), prop::sample::select(values.to_vec())).prop_map(move |(at, value)| {
        let end = base[at..]
            .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
            .map_or(base.len(), |e| at + e);
        format!("{}{value}{}", &base[..at], &base[end..])
    })
}

fn bundled_robot() -> Robot {
    let spec = ProfileSpec::load(&repo().join("meshes/icub-like/profile.toml")).expect("the bundled profile");
    let options = LoadOptions { package_path: PackagePath::default(), meshes: false, attachments: spec.attachments() };
    Robot::load(&bundled_urdf(), &options).expect("the bundled robot")
}

fn tiny_map() -> ReachabilityMap {
    let mut map = ReachabilityMap::new("right", [-0.6, -0.7, 0.15], [0.2, 0.1, 0.34]).expect("map");
    for k in 0..30 {
        let t = k as f64 / 30.0;
        let gaze = [-0.6 + 0.8 * t, -0.7 + 0.8 * (1.0 - t), 0.15 + 0.19 * t];
        map.update(Attempt { gaze, r: t, reached: t > 0.5 }).expect("update");
    }
    map
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn urdf_text_never_panics(xml in mutated(std::fs::read(bundled_urdf()).expect("urdf"))) {
        let options = LoadOptions { package_path: PackagePath::default(), meshes: false, attachments: Vec::new() };
        let text = String::from_utf8_lossy(&xml);
        let _ = Robot::from_urdf_str(&text, &bundled_urdf(), &options);
    }

    #[test]
    fn urdf_numbers_never_panic(xml in extreme_numbers(std::fs::read_to_string(bundled_urdf()).expect("urdf"))) {
        let options = LoadOptions { package_path: PackagePath::default(), meshes: false, attachments: Vec::new() };
        if let Ok(robot) = Robot::from_urdf_str(&xml, &bundled_urdf(), &options) {
            let _ = robot.dof();
        }
    }

    #[test]
    fn mesh_files_never_panic(bytes in prop_oneof![
        mutated(std::fs::read(repo().join("meshes/icub-like/meshes/r_index_3.stl")).expect("stl")),
        mutated(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec()),
        prop::collection::vec(any::<u8>(), 0..512),
    ], ext in prop::sample::select(vec!["stl", "obj", "dae"])) {
        let dir = tempfile::tempdir().expect("tempdir");
        let mesh = dir.path().join(format!("part.{ext}"));
        std::fs::write(&mesh, &bytes).expect("write");
        let xml = format!(
            r#"<robot name="r"><link name="a"><visual><geometry><mesh filename="part.{ext}"/></geometry></visual></link></robot>"#
        );
        let options = LoadOptions { package_path: PackagePath::default(), meshes: true, attachments: Vec::new() };
        let _ = Robot::from_urdf_str(&xml, &dir.path().join("robot.urdf"), &options);
    }

    #[test]
    fn profiles_never_panic(text in extreme_numbers(
        std::fs::read_to_string(repo().join("meshes/icub-like/profile.toml")).expect("profile"))
    ) {
        let robot = bundled_robot();
        if let Ok(spec) = toml::from_str::<ProfileSpec>(&text)
            && let Ok(profile) = RobotProfile::from_spec(&spec, &robot, None)
        {
            let mut q = robot.home_positions();
            for port in profile.encoders.port_names().map(str::to_owned).collect::<Vec<_>>() {
                let n = profile.encoders.port_values(&port).map_or(0, |v| v.len());
                let _ = profile.encoders.apply(&port, &vec![1e308; n], &mut q);
            }
        }
    }

    #[test]
    fn profile_bytes_never_panic(bytes in mutated(
        std::fs::read(repo().join("meshes/icub-like/profile.toml")).expect("profile"))
    ) {
        let robot = bundled_robot();
        if let Ok(spec) = toml::from_str::<ProfileSpec>(&String::from_utf8_lossy(&bytes)) {
            let _ = RobotProfile::from_spec(&spec, &robot, None);
        }
    }

    #[test]
    fn yarp_logs_never_panic(
        log in prop_oneof![
            mutated(b"0 100.000 -25.0 0.0 -20.0 -10.0 0.0 5.0\n1 100.050 -25 0 -20 -10 0 5\n".to_vec()),
            prop::collection::vec(prop::sample::select(b"0123456789.e- ()\n[]abcNaNinf/".to_vec()), 0..400),
        ],
        images in mutated(b"0 100.000 00000000.ppm [rgb]\n1 100.050 ../../etc/passwd\n".to_vec()),
    ) {
        let dir = tempfile::tempdir().expect("tempdir");
        let d = dir.path();
        for folder in ["images/left", "images/right", "head", "rightArm"] {
            std::fs::create_dir_all(d.join(folder)).expect("dir");
        }
        std::fs::write(d.join("head/data.log"), &log).expect("write");
        std::fs::write(d.join("rightArm/data.log"), &log).expect("write");
        std::fs::write(d.join("images/left/data.log"), &images).expect("write");
        std::fs::write(d.join("images/right/data.log"), &images).expect("write");
        let ports = BTreeMap::from([("head".to_owned(), 6), ("right_arm".to_owned(), 16)]);
        let required = ["head".to_owned()];
        let files = SetFiles::under(d, 1 << 20, 1 << 20).expect("root");
        let _ = read_dump(d, &YarpLayout::default(), &ports, &required, ["left", "right"], &files);
    }

    #[test]
    fn images_never_panic_nor_allocate_past_their_limit(bytes in prop_oneof![
        mutated(b"P6\n# c\n4 3\n255\n".iter().copied().chain(std::iter::repeat_n(9u8, 36)).collect()),
        mutated(bodyschema::png_out::encode(8, 4, png::ColorType::Grayscale, &[7; 32]).expect("png")),
        prop::collection::vec(any::<u8>(), 0..256),
    ]) {
        let limits = SizeLimits { max_pixels: 1 << 16, expected: None };
        for image in [
            decode_pnm(bytes.as_slice(), &limits),
            decode_png(std::io::Cursor::new(&bytes), &limits),
            decode_jpeg(&bytes, &limits),
        ].into_iter().flatten() {
            prop_assert!(u64::from(image.width) * u64::from(image.height) <= limits.max_pixels);
        }
    }

    #[test]
    fn map_json_never_panics(json in extreme_numbers(tiny_map().to_json().expect("json"))) {
        if let Ok(mut map) = ReachabilityMap::from_json(&json) {
            // A map that loads answers and learns finitely.
            let estimate = map.estimate(&[-0.2, -0.3, 0.25]);
            if let Ok(e) = estimate {
                prop_assert!(e.r.is_finite());
            }
            let _ = map.update(Attempt { gaze: [-0.2, -0.3, 0.25], r: 0.5, reached: false });
        }
    }

    #[test]
    fn map_bytes_never_panic(bytes in mutated(tiny_map().to_json().expect("json").into_bytes())) {
        let _ = ReachabilityMap::from_json(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn filter_snapshots_never_panic(json in extreme_numbers(filter_snapshot())) {
        let _ = ParticleFilter::from_json(&json);
    }

    #[test]
    fn filter_snapshot_bytes_never_panic(bytes in mutated(filter_snapshot().into_bytes())) {
        let _ = ParticleFilter::from_json(&String::from_utf8_lossy(&bytes));
    }
}

/// A small filter's snapshot (8 particles of 2 joints).
fn filter_snapshot() -> String {
    let config = bodyschema_calib::estimation::FilterConfig { particles: 8, ..Default::default() };
    ParticleFilter::new(config, 2).expect("filter").to_json().expect("json")
}
