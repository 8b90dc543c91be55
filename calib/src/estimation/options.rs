//! A calibration's settings as a user gives them — the CLI's flags, a gRPC session's filter
//! parameters — with the one set of defaults both take and the checks that name the setting
//! at fault, made into the [`CalibratorSettings`] the calibrator runs with. The CLI and the
//! server only say how they name each setting (a flag, a field).

use super::{CalibratorSettings, FilterConfig, OnlineConfig, ValidationConfig};
use crate::vision::EdgeOptions;

/// The settings of a calibration, in the units a user gives them (degrees, pixels, counts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationOptions {
    /// Particles of the filter.
    pub particles: usize,
    /// The seed of every random draw of the run.
    pub seed: u64,
    /// Cycles (weigh, resample, jitter) per frame.
    pub cycles: usize,
    /// Likelihood sharpness λ in exp(−λ·d̄), per pixel.
    pub lambda: f64,
    /// Standard deviation of the particles' initial offsets (degrees).
    pub initial_spread_deg: f64,
    /// No weighing leaves fewer effective particles than this fraction of them.
    pub min_ess: f64,
    /// Distances beyond this many pixels count as this (truncated Chamfer).
    pub truncate_px: f64,
    /// Coarse to fine: the cap starts at this many pixels and falls to `truncate_px` over `coarse_frames`.
    pub truncate_start_px: f64,
    /// Used frames over which the cap falls to `truncate_px`.
    pub coarse_frames: usize,
    /// Canny's low hysteresis threshold.
    pub canny_low: f64,
    /// Canny's high threshold (`canny_low` the low one).
    pub canny_high: f64,
    /// Frames kept (spread over the run) for the online refinement and the offline pass;
    /// 0: none, the filter's estimate is published.
    pub kept_frames: usize,
    /// Kept frames scored by each generation of the online refinement once narrowed; 0: off.
    pub online_frames: usize,
    /// Candidates per generation of the online refinement once narrowed.
    pub online_population: usize,
    /// Frames per generation while the search is wide (`None`: 12, or `online_frames` when fewer).
    pub online_frames_wide: Option<usize>,
    /// Candidates per generation while the search is wide.
    pub online_population_wide: usize,
    /// The wide search scores at 1/N of the resolution.
    pub online_wide_downscale: u32,
    /// Generations per used frame once the search has narrowed.
    pub online_generations: usize,
    /// Generations per used frame while the search is wide.
    pub online_generations_wide: usize,
    /// The filter scores at 1/N of the cameras' resolution.
    pub filter_downscale: u32,
    /// Frames scored together (the newest included).
    pub window: usize,
    /// Used frames between two frames of the window.
    pub window_spacing: usize,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        let (filter, base, online) = (FilterConfig::default(), CalibratorSettings::default(), OnlineConfig::default());
        CalibrationOptions {
            particles: filter.particles,
            seed: 1,
            cycles: 1,
            lambda: filter.lambda,
            initial_spread_deg: filter.initial_spread_deg,
            min_ess: filter.min_ess,
            truncate_px: base.truncate_px,
            truncate_start_px: base.truncate_start_px,
            coarse_frames: base.coarse_frames,
            canny_low: base.edges.canny_low,
            canny_high: base.edges.canny_high,
            kept_frames: base.keep_at_most,
            online_frames: online.frames,
            online_population: online.population,
            online_frames_wide: None,
            online_population_wide: online.population_wide,
            online_wide_downscale: online.wide_downscale,
            online_generations: online.generations_per_frame,
            online_generations_wide: online.generations_per_frame_wide,
            filter_downscale: base.filter_downscale,
            window: base.window,
            window_spacing: base.window_spacing,
        }
    }
}

/// A setting that cannot work: `setting` is the field's name in [`CalibrationOptions`]
/// (the CLI and the server say it as their flag or field), `message` what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{setting} {message}")]
pub struct OptionError {
    /// The field of [`CalibrationOptions`] at fault.
    pub setting: &'static str,
    /// What is wrong with its value.
    pub message: String,
}

fn refuse<T>(setting: &'static str, message: String) -> Result<T, OptionError> {
    Err(OptionError { setting, message })
}

/// `value` in (0, `max`].
fn in_range(setting: &'static str, value: f64, max: f64) -> Result<f64, OptionError> {
    if value.is_finite() && value > 0.0 && value <= max {
        Ok(value)
    } else {
        refuse(setting, format!("must be in (0, {max}], got {value}"))
    }
}

impl CalibrationOptions {
    /// Frames per generation of the online refinement while its search is wide.
    pub fn frames_wide(&self) -> usize {
        self.online_frames_wide.unwrap_or(OnlineConfig::default().frames_wide.min(self.online_frames))
    }

    /// The calibrator's settings, or the first setting that cannot work.
    pub fn calibrator_settings(&self) -> Result<CalibratorSettings, OptionError> {
        let edges = EdgeOptions { canny_low: self.canny_low, canny_high: self.canny_high, ..EdgeOptions::default() };
        let edges = edges
            .checked()
            .or_else(|e| refuse("canny_low", format!("{}, canny_high {}: {e}", self.canny_low, self.canny_high)))?;
        in_range("truncate_px", self.truncate_px, 10_000.0)?;
        in_range("truncate_start_px", self.truncate_start_px, 10_000.0)?;
        in_range("lambda", self.lambda, 1000.0)?;
        in_range("initial_spread_deg", self.initial_spread_deg, 180.0)?;
        if self.particles < 2 {
            return refuse("particles", format!("must be at least 2, got {}", self.particles));
        }
        if self.cycles == 0 {
            return refuse("cycles", "must be at least 1, got 0".into());
        }
        if self.window == 0 {
            return refuse("window", "must be at least 1, got 0".into());
        }
        if self.window_spacing == 0 {
            return refuse("window_spacing", "must be at least 1, got 0".into());
        }
        for (setting, value) in
            [("filter_downscale", self.filter_downscale), ("online_wide_downscale", self.online_wide_downscale)]
        {
            if !(1..=8).contains(&value) {
                return refuse(setting, format!("must be 1 to 8, got {value}"));
            }
        }
        if self.online_frames > 0 {
            for (setting, value, least) in [
                ("online_population", self.online_population, 4),
                ("online_population_wide", self.online_population_wide, 4),
                ("online_generations", self.online_generations, 1),
            ] {
                if value < least {
                    return refuse(setting, format!("must be at least {least}, got {value}"));
                }
            }
            if !(1..=self.online_frames).contains(&self.frames_wide()) {
                return refuse(
                    "online_frames_wide",
                    format!("must be 1 to the online frames ({}), got {}", self.online_frames, self.frames_wide()),
                );
            }
        }
        Ok(CalibratorSettings {
            filter: FilterConfig {
                particles: self.particles,
                seed: self.seed,
                cycles: self.cycles,
                lambda: self.lambda,
                initial_spread_deg: self.initial_spread_deg,
                min_ess: self.min_ess,
                ..FilterConfig::default()
            },
            window: self.window,
            window_spacing: self.window_spacing,
            truncate_px: self.truncate_px,
            truncate_start_px: self.truncate_start_px,
            coarse_frames: self.coarse_frames,
            edges,
            keep_every: if self.kept_frames > 0 { 1 } else { 0 },
            keep_at_most: self.kept_frames,
            filter_downscale: self.filter_downscale,
            filter_triangles: None,
            online: OnlineConfig {
                frames: self.online_frames,
                frames_wide: self.frames_wide(),
                population: self.online_population,
                population_wide: self.online_population_wide,
                generations_per_frame: self.online_generations,
                generations_per_frame_wide: self.online_generations_wide,
                wide_downscale: self.online_wide_downscale,
                ..OnlineConfig::default()
            },
            validation: ValidationConfig::default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_make_the_calibrators_defaults_with_every_frame_kept() {
        let settings = CalibrationOptions::default().calibrator_settings().expect("the defaults work");
        let base = CalibratorSettings::default();
        assert_eq!(settings.filter, FilterConfig { cycles: 1, seed: 1, ..FilterConfig::default() });
        assert_eq!((settings.window, settings.window_spacing), (base.window, base.window_spacing));
        assert_eq!((settings.keep_every, settings.keep_at_most), (1, base.keep_at_most));
        assert_eq!(settings.online, base.online);
        assert_eq!(settings.edges, base.edges);
    }

    #[test]
    fn each_refusal_names_its_setting() {
        let refused = |options: CalibrationOptions| options.calibrator_settings().expect_err("refused").setting;
        let defaults = CalibrationOptions::default();
        assert_eq!(refused(CalibrationOptions { canny_low: 100.0, canny_high: 50.0, ..defaults }), "canny_low");
        assert_eq!(refused(CalibrationOptions { lambda: f64::MAX, ..defaults }), "lambda");
        assert_eq!(refused(CalibrationOptions { truncate_px: 0.0, ..defaults }), "truncate_px");
        assert_eq!(refused(CalibrationOptions { initial_spread_deg: f64::NAN, ..defaults }), "initial_spread_deg");
        assert_eq!(refused(CalibrationOptions { particles: 1, ..defaults }), "particles");
        assert_eq!(refused(CalibrationOptions { window_spacing: 0, ..defaults }), "window_spacing");
        assert_eq!(refused(CalibrationOptions { online_wide_downscale: 0, ..defaults }), "online_wide_downscale");
        assert_eq!(
            refused(CalibrationOptions { online_frames: 4, online_frames_wide: Some(6), ..defaults }),
            "online_frames_wide"
        );
        // With the refinement off its settings do not matter.
        assert!(
            CalibrationOptions { online_frames: 0, online_population: 0, ..defaults }.calibrator_settings().is_ok()
        );
    }
}
