//! What the strategy experiment reports: a row per target, a row per sweep, and the summary.

use bodyschema_calib::decide::strategy::{StrategyConfig, StrategyCost};
use serde::Serialize;

/// One single-decision target and how it ended.
#[derive(Debug, Clone, Serialize)]
pub struct TargetRow {
    /// How it was drawn: "wholebody" (needs the torso), "free" (fixated from rest) or "far".
    pub kind: &'static str,
    /// The target (m, base frame).
    pub target_m: [f64; 3],
    /// The chosen strategy ("none" for no reach).
    pub chosen: String,
    /// The oracle's choice.
    pub oracle: String,
    /// Strategies that reach it on the true model.
    pub reachable_by: Vec<String>,
    /// R the selection predicted for its choice (`None` for none).
    pub r_estimated: Option<f64>,
    /// R of carrying the choice out on the true model.
    pub r_actual: Option<f64>,
    /// The choice reached it (for none: nothing could).
    pub success: bool,
    /// Every strategy's cost as the selection saw it.
    pub costs: Vec<StrategyCost>,
}

/// One control cycle of the sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRow {
    /// Time (s).
    pub t_s: f64,
    /// The true target (m).
    pub target_m: [f64; 3],
    /// The memory's target (m), `None` before the first detection.
    pub remembered_m: Option<[f64; 3]>,
    /// The chosen strategy.
    pub chosen: String,
    /// The oracle's choice.
    pub oracle: String,
    /// The cost of each strategy, in the selection's order.
    pub costs: Vec<f64>,
    /// The oracle's cost of each strategy.
    pub oracle_costs: Vec<f64>,
}

/// What the experiments measured; the field names are the acceptance's.
#[derive(Debug, Clone, Serialize)]
pub struct StrategyReport {
    /// Fraction of the single-decision targets whose choice succeeded.
    pub success_rate: f64,
    /// Targets some strategy reaches on the true model.
    pub reachable_targets: usize,
    /// Of those, the ones the choice reached.
    pub reachable_reached: usize,
    /// Fraction of targets where none was chosen though some strategy reaches them.
    pub wrong_none_rate: f64,
    /// Mean |R_actual − R_estimated| over the carried-out choices.
    pub mean_abs_r_error: f64,
    /// Fraction of the sweep's control cycles whose choice matches the oracle's.
    pub oracle_agreement: f64,
    /// Switches of the choice during the boundary hold.
    pub boundary_switches: usize,
    /// The same without hysteresis.
    pub boundary_switches_without_hysteresis: usize,
    /// The boundary target (m).
    pub boundary_m: [f64; 3],
    /// Standard deviation of the cost gap between the two cheapest strategies during the
    /// boundary hold: the noise the switching margin must exceed.
    pub boundary_cost_gap_std: f64,
    /// Largest error of the remembered target while it was hidden (mm).
    pub occlusion_bridge_error_mm: f64,
    /// Mean of that error over the hidden cycles (mm).
    pub occlusion_mean_error_mm: f64,
    /// Mean fixations until a search found its target.
    pub search_fixations_mean: f64,
    /// Fixations of each search.
    pub search_fixations: Vec<usize>,
    /// Mean time of one selection cycle (memory, costs, choice) in the sweep and the hold (µs).
    pub select_us: f64,
    /// Slowest selection cycle (µs).
    pub select_max_us: f64,
    /// Single-decision targets.
    pub targets: usize,
    /// The single-decision targets.
    pub target_rows: Vec<TargetRow>,
    /// The sweep, cycle by cycle.
    pub sweep: Vec<SweepRow>,
    /// The strategies' names in cost order.
    pub strategies: Vec<String>,
    /// The selection's settings.
    pub config: StrategyConfig,
}
