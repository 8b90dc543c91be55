//! A session's filter settings: every default filled in, every value checked against its
//! range and the server's limits, each error naming the field.

use bodyschema_calib::estimation::{CalibratorSettings, FilterConfig};
use bodyschema_calib::vision::EdgeOptions;
use bodyschema_proto::v1 as pb;
use tonic::Status;

use super::convert::{finite, invalid};
use super::state::Limits;

/// The longest window a session may ask for.
const MAX_WINDOW: usize = 16;

/// `v` in (0, `max`].
fn in_range(field: &str, v: Option<f64>, max: f64) -> Result<f64, Status> {
    let v = finite(field, v.unwrap_or_default())?;
    if v > 0.0 && v <= max { Ok(v) } else { Err(invalid(field, format!("{v} is not in (0, {max}]"))) }
}

/// The request's settings with the defaults filled in.
fn filled(given: Option<&pb::FilterParameters>) -> pb::FilterParameters {
    let given = given.cloned().unwrap_or_default();
    let defaults = FilterConfig::default();
    let base = CalibratorSettings::default();
    pb::FilterParameters {
        particles: Some(given.particles.unwrap_or(defaults.particles as u32)),
        seed: Some(given.seed.unwrap_or(1)),
        lambda: Some(given.lambda.unwrap_or(defaults.lambda)),
        window: Some(given.window.unwrap_or(base.window as u32)),
        window_spacing: Some(given.window_spacing.unwrap_or(base.window_spacing as u32)),
        truncate_px: Some(given.truncate_px.unwrap_or(base.truncate_px)),
        prior_std_deg: Some(given.prior_std_deg.unwrap_or(defaults.initial_spread_deg)),
        canny_low: Some(given.canny_low.unwrap_or(base.edges.canny_low)),
        canny_high: Some(given.canny_high.unwrap_or(base.edges.canny_high)),
    }
}

/// The particle count, window and spacing, checked against the server's limits on the
/// particles, the views a frame renders (particles × cameras × window) and the frames a
/// session keeps for its window ((window − 1) × spacing).
fn sizes(filled: &pb::FilterParameters, limits: &Limits, cameras: usize) -> Result<(usize, usize, usize), Status> {
    let particles = filled.particles.unwrap_or_default() as usize;
    let max = limits.max_particles;
    if !(2..=max).contains(&particles) {
        return Err(invalid(
            "filter.particles",
            format!("{particles} is not in 2..={max} (the server's --max-particles)"),
        ));
    }
    let window = filled.window.unwrap_or_default() as usize;
    if !(1..=MAX_WINDOW).contains(&window) {
        return Err(invalid("filter.window", format!("{window} is not in 1..={MAX_WINDOW}")));
    }
    let views = particles * cameras * window;
    if views > limits.max_views_per_frame {
        return Err(invalid(
            "filter.particles",
            format!(
                "{particles} particles × {cameras} cameras × window {window} = {views} views a frame, over the \
                 server's --max-views-per-frame {}",
                limits.max_views_per_frame
            ),
        ));
    }
    let spacing = filled.window_spacing.unwrap_or_default() as usize;
    if spacing == 0 {
        return Err(invalid("filter.window_spacing", "must be at least 1"));
    }
    let kept = (window - 1).saturating_mul(spacing);
    if kept > limits.max_window_frames {
        return Err(invalid(
            "filter.window_spacing",
            format!(
                "(window {window} − 1) × spacing {spacing} = {kept} frames kept, over the server's \
                 --max-window-frames {}",
                limits.max_window_frames
            ),
        ));
    }
    Ok((particles, window, spacing))
}

/// The filter settings with every default filled in, checked against the server's limits.
pub(crate) fn settings(
    given: Option<&pb::FilterParameters>,
    limits: &Limits,
    cameras: usize,
) -> Result<(pb::FilterParameters, CalibratorSettings), Status> {
    let filled = filled(given);
    let (particles, window, window_spacing) = sizes(&filled, limits, cameras)?;
    let defaults = FilterConfig::default();
    let base = CalibratorSettings::default();
    let edges = EdgeOptions {
        canny_low: finite("filter.canny_low", filled.canny_low.unwrap_or_default())?,
        canny_high: finite("filter.canny_high", filled.canny_high.unwrap_or_default())?,
        ..base.edges
    }
    .checked()
    .map_err(|e| invalid("filter.canny_low", e.to_string()))?;
    let settings = CalibratorSettings {
        // One cycle per frame, as `bodyschema calibrate` runs by default: the same frames and
        // seed give the same estimate here and there.
        filter: FilterConfig {
            particles,
            seed: filled.seed.unwrap_or_default(),
            lambda: in_range("filter.lambda", filled.lambda, 1000.0)?,
            initial_spread_deg: in_range("filter.prior_std_deg", filled.prior_std_deg, 180.0)?,
            cycles: 1,
            ..defaults
        },
        window,
        window_spacing,
        truncate_px: in_range("filter.truncate_px", filled.truncate_px, 10_000.0)?,
        // The same coarse-to-fine distance cap as `bodyschema calibrate`'s.
        truncate_start_px: base.truncate_start_px,
        coarse_frames: base.coarse_frames,
        edges,
        // The same online refinement as `bodyschema calibrate`'s, over the same kept frames.
        keep_every: 1,
        keep_at_most: base.keep_at_most,
        filter_downscale: base.filter_downscale,
        filter_triangles: base.filter_triangles,
        online: base.online,
    };
    Ok((filled, settings))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits {
            max_sessions: 4,
            max_particles: 2000,
            max_image_pixels: 1 << 24,
            max_message_bytes: 1 << 20,
            max_views_per_frame: 16_000,
            max_window_frames: 64,
            max_session_queue: 2,
            max_history: 1000,
            max_map_attempts: 100,
        }
    }

    fn refused(filter: pb::FilterParameters) -> String {
        settings(Some(&filter), &limits(), 2).expect_err("refused").message().to_owned()
    }

    #[test]
    fn the_defaults_pass_and_each_limit_names_its_field() {
        let (filled, _) = settings(None, &limits(), 2).expect("defaults");
        assert_eq!(filled.particles, Some(200));
        let big = pb::FilterParameters { particles: Some(2000), window: Some(16), ..Default::default() };
        assert!(refused(big).contains("--max-views-per-frame"));
        let spaced = pb::FilterParameters { window_spacing: Some(u32::MAX), ..Default::default() };
        assert!(refused(spaced).starts_with("filter.window_spacing"));
        assert!(
            refused(pb::FilterParameters { lambda: Some(f64::MAX), ..Default::default() }).starts_with("filter.lambda")
        );
        let canny = pb::FilterParameters { canny_low: Some(f64::NAN), ..Default::default() };
        assert!(refused(canny).starts_with("filter.canny_low"));
    }
}
