//! `reach learn --rerun`: the gaze-coded reachability map in gaze space (neck yaw, neck
//! pitch, vergence, degrees, as x, y, z), under the view's root:
//!
//! | path | what |
//! |---|---|
//! | `reach/attempts` | every attempt so far (`frame`: the attempt's number), green reached, red not |
//! | `reach/map` | the learnt map on a grid over the gaze box, coloured from red (R = 0) to green (R = 1), at the last attempt |
//! | `reach/nmse` | the held-out NMSE at its checkpoints |

use anyhow::Result;
use bodyschema_calib::reach::map::ReachabilityMap;

use super::LiveView;

/// Grid points per gaze axis of the logged map.
const GRID: usize = 10;

/// Logs the attempts of `map` one by one, then the map's predictions on a grid.
pub fn log_reach_map(view: &LiveView, map: &ReachabilityMap, nmse_after: &[(usize, f64)]) -> Result<()> {
    let degrees = |g: &[f64; 3]| g.map(|v| v.to_degrees() as f32);
    let mut points = Vec::with_capacity(map.attempts().len());
    let mut colours = Vec::with_capacity(map.attempts().len());
    for (k, attempt) in map.attempts().iter().enumerate() {
        view.at_frame(k as u64 + 1, k as f64);
        points.push(degrees(&attempt.gaze));
        colours.push(if attempt.reached { [64, 255, 96] } else { [255, 64, 64] });
        view.log(
            "reach/attempts",
            &rerun::Points3D::new(points.clone()).with_colors(colours.clone()).with_radii([0.2]),
        );
        if let Some((_, nmse)) = nmse_after.iter().find(|(n, _)| *n == k + 1) {
            view.log("reach/nmse", &rerun::Scalars::single(*nmse));
        }
    }
    let (lower, upper) = map.gaze_box();
    let axis = |k: usize, i: usize| lower[k] + (upper[k] - lower[k]) * (i as f64 + 0.5) / GRID as f64;
    let (mut grid, mut shades) = (Vec::new(), Vec::new());
    for (i, j, l) in (0..GRID).flat_map(|i| (0..GRID).flat_map(move |j| (0..GRID).map(move |l| (i, j, l)))) {
        let gaze = [axis(0, i), axis(1, j), axis(2, l)];
        let r = map.r(&gaze)?.clamp(0.0, 1.0);
        grid.push(degrees(&gaze));
        shades.push([(255.0 * (1.0 - r)) as u8, (255.0 * r) as u8, 64]);
    }
    view.log("reach/map", &rerun::Points3D::new(grid).with_colors(shades).with_radii([0.3]));
    view.flush();
    Ok(())
}

/// `reach strategy --rerun`: the sweep, one `frame` per row and `time` its time (s): the
/// target and the remembered target in 3-D (`strategy/target`, `strategy/remembered`, m),
/// the chosen and the oracle's strategy (`strategy/chosen`, `strategy/oracle`: 0 none, then
/// the strategies in order) and each strategy's cost (`strategy/cost/<strategy>`).
pub fn log_strategy_sweep(
    view: &LiveView,
    strategies: &[String],
    sweep: &[bodyschema_experiments::strategy_experiment::SweepRow],
) {
    let level = |name: &str| strategies.iter().position(|s| s == name).map_or(0.0, |k| (k + 1) as f64);
    let point = |p: [f64; 3]| [p[0] as f32, p[1] as f32, p[2] as f32];
    for (k, row) in sweep.iter().enumerate() {
        view.at_frame(k as u64, row.t_s);
        view.log("strategy/target", &rerun::Points3D::new([point(row.target_m)]).with_radii([0.01]));
        if let Some(remembered) = row.remembered_m {
            view.log(
                "strategy/remembered",
                &rerun::Points3D::new([point(remembered)]).with_colors([[64, 255, 96]]).with_radii([0.008]),
            );
        }
        view.log("strategy/chosen", &rerun::Scalars::single(level(&row.chosen)));
        view.log("strategy/oracle", &rerun::Scalars::single(level(&row.oracle)));
        for (name, cost) in strategies.iter().zip(&row.costs) {
            view.log(&format!("strategy/cost/{name}"), &rerun::Scalars::single(*cost));
        }
    }
    view.flush();
}
