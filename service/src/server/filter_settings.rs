//! A session's filter settings as the wire gives them: every default filled in from the one
//! set of defaults (`CalibrationOptions`), each value checked there and against the server's
//! limits, each error naming the field.

use bodyschema_calib::estimation::{CalibrationOptions, CalibratorSettings};
use bodyschema_proto::v1 as pb;
use tonic::Status;

use super::limits::Limits;
use super::status::invalid;

/// The longest window a session may ask for.
const MAX_WINDOW: usize = 16;

/// The request's settings with the defaults filled in.
fn filled(given: Option<&pb::FilterParameters>) -> pb::FilterParameters {
    let given = given.cloned().unwrap_or_default();
    let defaults = CalibrationOptions::default();
    pb::FilterParameters {
        particles: Some(given.particles.unwrap_or(defaults.particles as u32)),
        seed: Some(given.seed.unwrap_or(defaults.seed)),
        lambda: Some(given.lambda.unwrap_or(defaults.lambda)),
        window: Some(given.window.unwrap_or(defaults.window as u32)),
        window_spacing: Some(given.window_spacing.unwrap_or(defaults.window_spacing as u32)),
        truncate_px: Some(given.truncate_px.unwrap_or(defaults.truncate_px)),
        prior_std_deg: Some(given.prior_std_deg.unwrap_or(defaults.initial_spread_deg)),
        canny_low: Some(given.canny_low.unwrap_or(defaults.canny_low)),
        canny_high: Some(given.canny_high.unwrap_or(defaults.canny_high)),
    }
}

/// The wire's field for a `CalibrationOptions` setting.
fn field(setting: &str) -> String {
    match setting {
        "initial_spread_deg" => "filter.prior_std_deg".to_owned(),
        other => format!("filter.{other}"),
    }
}

/// The calibration options a filled request asks for: a session runs one cycle per frame
/// and keeps every used frame, as `bodyschema calibrate` does by default, so the same
/// frames and seed give the same estimate here and there.
fn options(filled: &pb::FilterParameters) -> CalibrationOptions {
    CalibrationOptions {
        particles: filled.particles.unwrap_or_default() as usize,
        seed: filled.seed.unwrap_or_default(),
        lambda: filled.lambda.unwrap_or_default(),
        window: filled.window.unwrap_or_default() as usize,
        window_spacing: filled.window_spacing.unwrap_or_default() as usize,
        truncate_px: filled.truncate_px.unwrap_or_default(),
        initial_spread_deg: filled.prior_std_deg.unwrap_or_default(),
        canny_low: filled.canny_low.unwrap_or_default(),
        canny_high: filled.canny_high.unwrap_or_default(),
        ..CalibrationOptions::default()
    }
}

/// The particle count, window and spacing, checked against the server's limits on the
/// particles, the views a frame renders (particles × cameras × window) and the frames a
/// session keeps for its window ((window − 1) × spacing).
fn check_sizes(options: &CalibrationOptions, limits: &Limits, cameras: usize) -> Result<(), Status> {
    let (particles, window, spacing) = (options.particles, options.window, options.window_spacing);
    let max = limits.max_particles;
    if !(2..=max).contains(&particles) {
        return Err(invalid(
            "filter.particles",
            format!("{particles} is not in 2..={max} (the server's --max-particles)"),
        ));
    }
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
    // A spacing of 0 keeps nothing here; `CalibrationOptions` refuses it, naming the field.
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
    Ok(())
}

/// The filter settings with every default filled in, checked against the server's limits.
pub(crate) fn settings(
    given: Option<&pb::FilterParameters>,
    limits: &Limits,
    cameras: usize,
) -> Result<(pb::FilterParameters, CalibratorSettings), Status> {
    let filled = filled(given);
    let options = options(&filled);
    check_sizes(&options, limits, cameras)?;
    let settings = options.calibrator_settings().map_err(|e| invalid(&field(e.setting), e.message))?;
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
