//! Random draws that depend only on the seed of the stream they come from.

use rand::Rng;

/// A standard normal sample by Box–Muller (one draw of two uniforms), so a seeded stream
/// gives the same samples on every platform and `rand` version.
pub fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
