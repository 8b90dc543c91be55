//! The arbiter of the ASIMO whole-body interaction paper: each behaviour reports a fitness
//! into a competitive dynamical system whose directed inhibition matrix lets one behaviour
//! suppress another (tracking suppresses searching), and the search behaviour's
//! inhibition-of-return map over the head's pan/tilt range.

use rand::SeedableRng;

use crate::random::standard_normal;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The competitive dynamics τ·ȧ_i = −a_i + f_i − Σ_j W_ij·a_j, activations held in [0, 1];
/// the behaviour with the highest activation is active.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Arbiter {
    names: Vec<String>,
    /// W_ij: how much behaviour j inhibits behaviour i.
    inhibition: Vec<Vec<f64>>,
    activation: Vec<f64>,
    /// τ of the dynamics (s).
    time_constant_s: f64,
}

/// The arbiter of the head: track (fitness 1 when any object is held) and search (fitness
/// always 1), track inhibiting search with weight 2 so that a tracked object silences the
/// search entirely (its steady activation 1 − 2·1 is clipped to 0). τ = 0.1 s: a new object
/// takes over within about three frames, a lost one gives the head back to the search as fast.
pub const TRACK: usize = 0;
/// Index of the search behaviour in [`Arbiter::head`].
pub const SEARCH: usize = 1;

impl Arbiter {
    /// An arbiter of the named behaviours with inhibition matrix `inhibition` (rows: the
    /// inhibited behaviour), all activations 0.
    ///
    /// # Panics
    /// When `inhibition` is not square of the names' size (a programming error: the matrices
    /// are the code's, never a client's).
    pub fn new(names: &[&str], inhibition: Vec<Vec<f64>>, time_constant_s: f64) -> Arbiter {
        assert!(inhibition.len() == names.len() && inhibition.iter().all(|row| row.len() == names.len()));
        Arbiter {
            names: names.iter().map(|n| n.to_string()).collect(),
            inhibition,
            activation: vec![0.0; names.len()],
            time_constant_s,
        }
    }

    /// The head's arbiter: track and search ([`TRACK`], [`SEARCH`]), starting as a search
    /// (nothing has been seen yet).
    pub fn head() -> Arbiter {
        let mut arbiter = Arbiter::new(&["track", "search"], vec![vec![0.0, 0.0], vec![2.0, 0.0]], 0.1);
        arbiter.activation[SEARCH] = 1.0;
        arbiter
    }

    /// The behaviours' names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The activations.
    pub fn activation(&self) -> &[f64] {
        &self.activation
    }

    /// Advances the dynamics by `dt_s` with each behaviour's `fitness` (one explicit Euler
    /// step, sub-stepped so a step never exceeds τ/4) and returns the active behaviour.
    pub fn step(&mut self, fitness: &[f64], dt_s: f64) -> usize {
        let n = self.activation.len();
        let steps = (dt_s / (self.time_constant_s / 4.0)).ceil().max(1.0) as usize;
        let h = dt_s.max(0.0) / steps as f64;
        for _ in 0..steps {
            let a = self.activation.clone();
            for i in 0..n {
                let inhibition: f64 = (0..n).map(|j| self.inhibition[i][j] * a[j]).sum();
                let f = fitness.get(i).copied().unwrap_or(0.0);
                let rate = (-a[i] + f - inhibition) / self.time_constant_s;
                self.activation[i] = (a[i] + h * rate).clamp(0.0, 1.0);
            }
        }
        self.active()
    }

    /// The behaviour with the highest activation (the first on a tie).
    pub fn active(&self) -> usize {
        (0..self.activation.len()).fold(0, |best, k| if self.activation[k] > self.activation[best] { k } else { best })
    }
}

/// The inhibition-of-return map of the search: rows × columns cells over the head's tilt
/// and pan ranges; a fixated cell is incremented, the next fixation goes to the lowest cell,
/// and every cell relaxes to 0 with time constant τ, plus small noise that breaks ties.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct InhibitionOfReturn {
    rows: usize,
    columns: usize,
    pan: [f64; 2],
    tilt: [f64; 2],
    values: Vec<f64>,
    time_constant_s: f64,
    noise_std: f64,
    rng: ChaCha8Rng,
}

impl InhibitionOfReturn {
    /// The paper's 5 × 7 map over `pan` and `tilt` (radians). τ = 20 s: longer than a sweep
    /// over all 35 cells at one fixation every 0.3–0.5 s, so a visited cell stays above the
    /// unvisited ones until every cell has been looked at. Noise σ = 0.01, a hundredth of one
    /// visit: it only orders cells that are otherwise equal.
    pub fn new(pan: [f64; 2], tilt: [f64; 2], seed: u64) -> InhibitionOfReturn {
        InhibitionOfReturn::with_grid(5, 7, pan, tilt, 20.0, 0.01, seed)
    }

    /// A map of `rows` (tilt) × `columns` (pan) cells.
    pub fn with_grid(
        rows: usize,
        columns: usize,
        pan: [f64; 2],
        tilt: [f64; 2],
        time_constant_s: f64,
        noise_std: f64,
        seed: u64,
    ) -> InhibitionOfReturn {
        InhibitionOfReturn {
            rows: rows.max(1),
            columns: columns.max(1),
            pan,
            tilt,
            values: vec![0.0; rows.max(1) * columns.max(1)],
            time_constant_s,
            noise_std,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The cell values, row-major (tilt rows from the lower tilt, pan columns from the lower pan).
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// (rows, columns).
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.columns)
    }

    /// The centre [pan, tilt] of cell `k` (radians).
    pub fn centre(&self, k: usize) -> [f64; 2] {
        let (row, column) = (k / self.columns, k % self.columns);
        let at = |range: [f64; 2], i: usize, n: usize| range[0] + (range[1] - range[0]) * (i as f64 + 0.5) / n as f64;
        [at(self.pan, column, self.columns), at(self.tilt, row, self.rows)]
    }

    /// The cell holding [pan, tilt] (clipped onto the map).
    pub fn cell(&self, pan: f64, tilt: f64) -> usize {
        let index = |range: [f64; 2], v: f64, n: usize| {
            (((v - range[0]) / (range[1] - range[0]) * n as f64).floor().max(0.0) as usize).min(n - 1)
        };
        index(self.tilt, tilt, self.rows) * self.columns + index(self.pan, pan, self.columns)
    }

    /// The head fixates [pan, tilt]: its cell is incremented by 1.
    pub fn visit(&mut self, pan: f64, tilt: f64) {
        self.dwell(pan, tilt, 1.0);
    }

    /// The head has spent `fraction` of a fixation's dwell at [pan, tilt]: its cell is
    /// incremented by that much (a control loop that reports the gaze every cycle).
    pub fn dwell(&mut self, pan: f64, tilt: f64, fraction: f64) {
        let k = self.cell(pan, tilt);
        self.values[k] += fraction.max(0.0);
    }

    /// Relaxes every cell towards 0 over `dt_s` and adds the noise.
    pub fn relax(&mut self, dt_s: f64) {
        let decay = (-dt_s.max(0.0) / self.time_constant_s).exp();
        let std = self.noise_std.max(0.0) * (1.0 - decay).sqrt();
        for v in &mut self.values {
            *v = *v * decay + standard_normal(&mut self.rng) * std;
        }
    }

    /// The next fixation [pan, tilt]: the centre of the lowest cell.
    pub fn next(&self) -> [f64; 2] {
        let lowest =
            (0..self.values.len()).fold(0, |best, k| if self.values[k] < self.values[best] { k } else { best });
        self.centre(lowest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracking_silences_the_search_and_losing_the_object_brings_it_back() {
        let mut arbiter = Arbiter::head();
        for _ in 0..20 {
            arbiter.step(&[0.0, 1.0], 0.05);
        }
        assert_eq!(arbiter.active(), SEARCH);
        for _ in 0..20 {
            arbiter.step(&[1.0, 1.0], 0.05);
        }
        assert_eq!(arbiter.active(), TRACK);
        assert!(arbiter.activation()[SEARCH] < 1e-6, "{:?}", arbiter.activation());
        for _ in 0..20 {
            arbiter.step(&[0.0, 1.0], 0.05);
        }
        assert_eq!(arbiter.active(), SEARCH);
    }

    #[test]
    fn the_search_visits_every_cell_before_returning() {
        let mut ior = InhibitionOfReturn::new([-1.0, 1.0], [-0.5, 0.5], 3);
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..35 {
            let [pan, tilt] = ior.next();
            assert!(seen.insert(ior.cell(pan, tilt)), "cell revisited after {} fixations", seen.len());
            ior.visit(pan, tilt);
            ior.relax(0.4);
        }
        assert_eq!(seen.len(), 35);
        // The centre of a cell lies in that cell.
        for k in 0..35 {
            let [pan, tilt] = ior.centre(k);
            assert_eq!(ior.cell(pan, tilt), k);
        }
    }

    #[test]
    fn dwelling_a_whole_fixation_in_parts_counts_as_one_visit() {
        let (mut parts, mut whole) = (
            InhibitionOfReturn::new([-1.0, 1.0], [-0.5, 0.5], 1),
            InhibitionOfReturn::new([-1.0, 1.0], [-0.5, 0.5], 1),
        );
        for _ in 0..10 {
            parts.dwell(0.3, 0.1, 0.1);
        }
        whole.visit(0.3, 0.1);
        let k = whole.cell(0.3, 0.1);
        assert!((parts.values()[k] - whole.values()[k]).abs() < 1e-12);
        assert!((whole.values()[k] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_same_seed_gives_the_same_search() {
        let run = |seed| {
            let mut ior = InhibitionOfReturn::new([-1.0, 1.0], [-0.5, 0.5], seed);
            (0..50)
                .map(|_| {
                    let [p, t] = ior.next();
                    ior.visit(p, t);
                    ior.relax(0.3);
                    ior.cell(p, t)
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(5), run(5));
    }
}
