//! A slice of a reachability map as a picture: R over yaw × vergence at one neck pitch.

use anyhow::{Result, bail};
use bodyschema_calib::reach::map::ReachabilityMap;

/// The map at neck pitch `pitch_deg` over yaw × vergence as PNG bytes, the attempts within
/// `tolerance_deg` of that pitch dotted on it (filled: reached); also how many were dotted.
pub fn slice_png(map: &ReachabilityMap, pitch_deg: f64, tolerance_deg: f64) -> Result<(Vec<u8>, usize)> {
    if !pitch_deg.is_finite() || !tolerance_deg.is_finite() || tolerance_deg < 0.0 {
        bail!("the pitch and the tolerance must be finite numbers (tolerance ≥ 0)");
    }
    let pitch = pitch_deg.to_radians();
    if pitch < map.lower[1] || pitch > map.upper[1] {
        bail!(
            "pitch {pitch_deg}° is outside the map's pitch range {:.1}°..{:.1}°",
            map.lower[1].to_degrees(),
            map.upper[1].to_degrees()
        );
    }
    let points: Vec<_> = map
        .attempts()
        .iter()
        .filter(|a| (a.gaze[1] - pitch).abs() <= tolerance_deg.to_radians())
        .map(|a| (a.gaze[0].to_degrees(), a.gaze[2].to_degrees(), a.reached))
        .collect();
    let title = format!(
        "{} arm: R at neck pitch {pitch_deg:.1}° (attempts within ±{tolerance_deg}°: ● reached, ○ not)",
        map.arm
    );
    let png = crate::plots::heat_map(
        &title,
        ("neck yaw [°]", [map.lower[0].to_degrees(), map.upper[0].to_degrees()]),
        ("vergence [°]", [map.lower[2].to_degrees(), map.upper[2].to_degrees()]),
        "R",
        |yaw, vergence| map.r(&[yaw.to_radians(), pitch, vergence.to_radians()]).unwrap_or(f64::NAN),
        &points,
    )?;
    Ok((png, points.len()))
}
