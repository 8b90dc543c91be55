//! The simulator's images and motion: a babbling arm trajectory, and camera images that are
//! not what the scorer renders — shaded colour renders over a cluttered wall, blurred, with
//! sensor noise. The rendering itself is passed in ([`super::CameraSimulator`] does it).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use bodyschema_calib::random::standard_normal;

/// A smooth babbling trajectory: each joint is a centre plus a sum of two sinusoids with
/// seeded frequencies and phases; every `away_every`-th stretch of frames the arm swings
/// out of view.
#[derive(Debug, Clone)]
pub struct Babbling {
    centre: Vec<f64>,
    amplitude: Vec<f64>,
    waves: Vec<[(f64, f64); 2]>,
    away: Vec<f64>,
    away_every: usize,
}

impl Babbling {
    /// `centre` and `amplitude` per joint (any unit); `away` is added when out of view.
    pub fn new(centre: &[f64], amplitude: &[f64], away: &[f64], away_every: usize, seed: u64) -> Babbling {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let waves = centre
            .iter()
            .map(|_| {
                [0, 1].map(|_| {
                    (rng.random_range(0.05..0.16) * std::f64::consts::TAU, rng.random_range(0.0..std::f64::consts::TAU))
                })
            })
            .collect();
        Babbling { centre: centre.to_vec(), amplitude: amplitude.to_vec(), waves, away: away.to_vec(), away_every }
    }

    /// The joint values at frame `t`.
    pub fn at(&self, t: usize) -> Vec<f64> {
        let leaving = self.away_every > 0 && t % self.away_every >= self.away_every - 2 && t >= self.away_every;
        (0..self.centre.len())
            .map(|j| {
                let wave: f64 = self.waves[j].iter().map(|(f, p)| (f * t as f64 + p).sin()).sum::<f64>() / 2.0;
                self.centre[j] + self.amplitude[j] * wave + if leaving { self.away[j] } else { 0.0 }
            })
            .collect()
    }
}

/// A textured wall with strong edges: rectangles, discs and lines of random grey; `clutter`
/// scales how many (1.0: 40 rectangles, 25 discs, 30 lines at any size).
pub fn cluttered_background(width: u32, height: u32, clutter: f64, seed: u64) -> Vec<u8> {
    let count = |n: f64| (n * clutter.max(0.0) * (width as f64 * height as f64) / (320.0 * 240.0)).round() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (w, h) = (width as i64, height as i64);
    let mut image = vec![110u8; (w * h) as usize];
    let put = |x: i64, y: i64, v: u8, image: &mut Vec<u8>| {
        if (0..w).contains(&x) && (0..h).contains(&y) {
            image[(y * w + x) as usize] = v;
        }
    };
    for _ in 0..count(40.0) {
        let (x0, y0) = (rng.random_range(0..w), rng.random_range(0..h));
        let (rw, rh) = (rng.random_range(4..w / 4), rng.random_range(4..h / 4));
        let v = rng.random_range(20..235);
        for y in y0..y0 + rh {
            for x in x0..x0 + rw {
                put(x, y, v, &mut image);
            }
        }
    }
    for _ in 0..count(25.0) {
        let (cx, cy, r) = (rng.random_range(0..w), rng.random_range(0..h), rng.random_range(3..20i64));
        let v = rng.random_range(20..235);
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                if (x - cx).pow(2) + (y - cy).pow(2) <= r * r {
                    put(x, y, v, &mut image);
                }
            }
        }
    }
    for _ in 0..count(30.0) {
        let (x0, y0, x1, y1) =
            (rng.random_range(0..w), rng.random_range(0..h), rng.random_range(0..w), rng.random_range(0..h));
        let v = rng.random_range(0..255);
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).max(1);
        for s in 0..=steps {
            put(x0 + (x1 - x0) * s / steps, y0 + (y1 - y0) * s / steps, v, &mut image);
        }
    }
    image
}

/// The camera image: the robot's shaded colour render over the background, a 3×3 blur, then
/// Gaussian sensor noise of `noise` grey levels. RGB, row-major, `width × height`.
///
/// The robot is rendered `samples` times finer in each direction (`rgb`, with `covered`
/// marking its sub-pixels, `width·samples × height·samples`) and each pixel averages its
/// sub-pixels, as a camera's pixel integrates the light over its area: the outline falls
/// between pixels wherever it really lies, not on the pixel grid the scorer renders on (an
/// edge detector on grid-aligned steps would localise every outline half a pixel off to the
/// same side). The background is given at the image's own resolution.
#[allow(clippy::too_many_arguments)]
pub fn camera_image(
    width: u32,
    height: u32,
    samples: u32,
    background: &[u8],
    rgb: &[[u8; 3]],
    covered: &[bool],
    noise: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<u8> {
    let (w, h, s) = (width as usize, height as usize, samples.max(1) as usize);
    let composed: Vec<[f32; 3]> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let mut sum = [0.0f32; 3];
            for sy in y * s..(y + 1) * s {
                for sx in x * s..(x + 1) * s {
                    let k = sy * w * s + sx;
                    let p = if covered[k] { rgb[k].map(f32::from) } else { [background[i] as f32; 3] };
                    sum = [sum[0] + p[0], sum[1] + p[1], sum[2] + p[2]];
                }
            }
            sum.map(|c| c / (s * s) as f32)
        })
        .collect();
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let mut sum = [0.0f32; 3];
            let mut n = 0.0;
            for (dx, dy) in [(-1i64, -1i64), (0, -1), (1, -1), (-1, 0), (0, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (sx, sy) = (x as i64 + dx, y as i64 + dy);
                if (0..w as i64).contains(&sx) && (0..h as i64).contains(&sy) {
                    let p = composed[sy as usize * w + sx as usize];
                    sum = [sum[0] + p[0], sum[1] + p[1], sum[2] + p[2]];
                    n += 1.0;
                }
            }
            for c in sum {
                let gauss = standard_normal(rng);
                out.push((c as f64 / n + noise * gauss).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn babbling_is_smooth_seeded_and_sometimes_leaves() {
        let b = Babbling::new(&[0.0, 10.0], &[5.0, 5.0], &[40.0, 0.0], 10, 3);
        let same = Babbling::new(&[0.0, 10.0], &[5.0, 5.0], &[40.0, 0.0], 10, 3);
        assert_eq!(b.at(7), same.at(7));
        for t in 1..8 {
            assert!((b.at(t)[1] - b.at(t - 1)[1]).abs() < 5.0, "smooth");
            assert!(b.at(t)[0].abs() <= 5.0);
        }
        assert!(b.at(18)[0] > 30.0, "away at the end of each stretch");
    }

    #[test]
    fn the_camera_image_has_clutter_noise_and_the_robot() {
        let wall = cluttered_background(320, 240, 1.0, 1);
        let distinct: std::collections::BTreeSet<u8> = wall.iter().copied().collect();
        assert!(distinct.len() > 30, "a cluttered wall");
        assert!(cluttered_background(320, 240, 0.0, 1).iter().all(|&v| v == 110), "clutter 0: a plain wall");
        let (w, h) = (64, 48);
        let background = cluttered_background(w, h, 1.0, 1);
        let covered: Vec<bool> = (0..w * h).map(|i| (i % w) > 40).collect();
        let rgb = vec![[200u8, 40, 40]; (w * h) as usize];
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let image = camera_image(w, h, 1, &background, &rgb, &covered, 3.0, &mut rng);
        assert_eq!(image.len(), (w * h * 3) as usize);
        let pixel = |x: u32, y: u32| &image[((y * w + x) * 3) as usize..((y * w + x) * 3 + 3) as usize];
        assert!(pixel(55, 20)[0] > 180 && pixel(55, 20)[1] < 70, "the robot's colour shows");
    }

    #[test]
    fn a_pixel_averages_its_sub_pixels() {
        // A white half-plane over a black wall whose edge lies a third into pixel column 2,
        // rendered 3× finer: that column is two thirds white, the others black or white.
        let (w, h, s) = (6u32, 4u32, 3u32);
        let background = vec![0u8; (w * h) as usize];
        let covered: Vec<bool> = (0..w * s * h * s).map(|i| (i % (w * s)) >= 7).collect();
        let rgb = vec![[240u8; 3]; covered.len()];
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let image = camera_image(w, h, s, &background, &rgb, &covered, 0.0, &mut rng);
        let row: Vec<u8> = (0..w).map(|x| image[((w + x) * 3) as usize]).collect();
        // After the 3×3 blur: columns 0..6 hold 0, 0, 160, 240, 240, 240 before blurring.
        assert_eq!(row, vec![0, 53, 133, 213, 240, 240]);
    }
}
