//! The charged Chamfer mean: d̄ of a hypothesis's edges inside the image, with a charge for
//! edges it moves out of view or hides, measured against a typical hypothesis.

use bodyschema_renderer::{ChamferSum, DistanceImage};

/// The median of the sums' edge pixels, and of their edge pixels beyond the image.
pub(crate) fn typical_counts(sums: &[ChamferSum]) -> (f64, f64) {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    (
        median(sums.iter().map(|s| s.edge_pixels).collect()),
        median(sums.iter().map(|s| s.edge_pixels - s.visible_pixels).collect()),
    )
}

/// d̄ over a hypothesis's edges inside the image, charged `charge_px` for each edge pixel
/// it has beyond the image more than the typical hypothesis (`typical` = its edge pixels
/// in all and beyond the image), and for each it shows fewer in all than `fraction` of the
/// typical. The first charge is for moving the hand out of view, the second for hiding it
/// behind the arm: either would otherwise hide its misfit. What lies beyond the image for
/// every hypothesis alike (the upper arm below the border) is not charged. No edge in the
/// image, uncharged, scores the worst.
pub fn charged_mean(sum: &ChamferSum, typical: (f64, f64), charge_px: f64, fraction: f64) -> f64 {
    let worst = DistanceImage::MAX as f64;
    match charged_terms(sum, typical, charge_px, fraction) {
        Some((distance, pixels)) => (distance / pixels).min(worst),
        None => worst,
    }
}

/// The two sums of [`charged_mean`]: Σ distances with the charges, and the pixels they are
/// over (charged ones included); `None` when the hypothesis shows no edge in the image.
pub(crate) fn charged_terms(
    sum: &ChamferSum,
    typical: (f64, f64),
    charge_px: f64,
    fraction: f64,
) -> Option<(f64, f64)> {
    let outside = sum.edge_pixels - sum.visible_pixels;
    let moved_out = (outside - typical.1).max(0.0);
    let hidden = (fraction * typical.0 - sum.edge_pixels).max(0.0);
    let charged = moved_out + hidden;
    let pixels = sum.visible_pixels + charged;
    if sum.visible_pixels <= 0.0 || pixels <= 0.0 {
        return None;
    }
    Some((sum.weighted + charged * charge_px, pixels))
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::DEFAULT_MISSING_EDGE_FRACTION;

    #[test]
    fn the_charges_spare_what_a_pose_changes_and_charge_hiding_the_hand() {
        // 2 px on every edge inside the image; the typical hypothesis shows 1000 edge
        // pixels, 100 of them beyond the image.
        let d = |edges: f64, visible: f64| {
            let sum = ChamferSum { weighted: 2.0 * visible, edge_pixels: edges, visible_pixels: visible };
            charged_mean(&sum, (1000.0, 100.0), 10.0, DEFAULT_MISSING_EDGE_FRACTION)
        };
        assert_eq!(d(1000.0, 900.0), 2.0);
        assert_eq!(d(700.0, 600.0), 2.0, "30 % fewer edges than the median is not charged");
        // Hidden behind the arm: 300 pixels in all, 200 below half the median.
        assert_eq!(d(300.0, 200.0), (400.0 + 200.0 * 10.0) / 400.0);
        // Moved out of view: 400 pixels beyond the image, 300 more than typical.
        assert_eq!(d(1000.0, 600.0), (1200.0 + 300.0 * 10.0) / 900.0);
        assert_eq!(d(500.0, 0.0), DistanceImage::MAX as f64, "nothing in view scores the worst");
    }
}
