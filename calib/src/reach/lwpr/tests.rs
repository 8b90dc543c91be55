use super::receptive_field::Field;
use super::*;
use crate::reach::lwpr_cross::cross_benchmark;
use rand::{Rng, SeedableRng};

#[test]
fn learns_the_cross_function() {
    let (model, result) = cross_benchmark(LwprConfig::cross_benchmark(), 20_000, 1).expect("benchmark");
    assert!(result.nmse < 0.025, "nMSE {:.4} with {} fields", result.nmse, model.receptive_fields());
    assert!((20..200).contains(&model.receptive_fields()), "{} fields", model.receptive_fields());
    // The reference defaults (wider fields, slower metric adaptation) learn it less well.
    let (_, defaults) = cross_benchmark(LwprConfig::new(2), 20_000, 1).expect("benchmark");
    assert!(defaults.nmse > result.nmse && defaults.nmse < 0.15, "{defaults:?}");
}

#[test]
fn meta_learning_adapts_the_rates_and_learns_the_cross_function_better() {
    let (meta, with) = cross_benchmark(LwprConfig::cross_benchmark(), 20_000, 1).expect("benchmark");
    let (plain, without) = cross_benchmark(LwprConfig::cross_example(), 20_000, 1).expect("benchmark");
    // The reference's C code gives 0.017532 and 0.020673 on these samples.
    assert!((with.nmse - 0.017532).abs() < 1e-5 && (without.nmse - 0.020673).abs() < 1e-5, "{with:?} {without:?}");
    let rates = |m: &Lwpr| m.fields.iter().flat_map(|f| f.alpha.clone()).collect::<Vec<_>>();
    assert!(rates(&plain).iter().all(|a| *a <= 250.0), "without meta a rate only halves");
    assert!(rates(&meta).iter().any(|a| *a > 400.0), "meta-learning raises rates where D must grow");
    for f in &meta.fields {
        for (a, b) in f.alpha.iter().zip(&f.meta_b) {
            assert!(*a == b.exp() || (*a - 0.5 * b.exp()).abs() < 1e-9 * a, "α = exp(b), or half of it");
        }
    }
}

#[test]
fn with_a_fixed_metric_the_fields_keep_their_width() {
    let (model, _) =
        cross_benchmark(LwprConfig { update_d: false, ..LwprConfig::cross_benchmark() }, 3000, 4).expect("benchmark");
    assert!(model.fields.iter().all(|f| f.m.iter().all(|m| (m * m - 50.0).abs() < 1e-9)));
}

#[test]
fn a_model_round_trips_exactly_and_bad_input_is_an_error() {
    let (model, _) = cross_benchmark(LwprConfig::cross_benchmark(), 2000, 2).expect("benchmark");
    let restored = Lwpr::from_json(&model.to_json().expect("json")).expect("restore");
    assert_eq!(restored, model);
    for x in [[0.1, -0.3], [0.7, 0.2]] {
        assert_eq!(restored.predict(&x).expect("p").value, model.predict(&x).expect("p").value);
    }
    let mut model = model;
    assert!(model.update(&[f64::NAN, 0.0], 1.0).is_err());
    assert!(model.update(&[0.0], 1.0).is_err());
    assert!(model.predict(&[0.0, 0.0, 0.0]).is_err());
    assert!(Lwpr::from_json("{}").is_err());
    let mut broken = restored.clone();
    broken.fields[0].ss_s2.pop();
    assert!(
        Lwpr::from_json(&broken.to_json().expect("json")).is_err(),
        "a field with a short vector is refused, not a panic later"
    );
    assert!(Lwpr::new(LwprConfig { init_d: -1.0, ..LwprConfig::new(2) }).is_err());
    // A file's settings are checked as a new model's are, and meta-learning needs its traces.
    let mut bad_rate = restored.clone();
    bad_rate.config.meta_rate = f64::NAN;
    assert!(Lwpr::from_json(&bad_rate.to_json().expect("json")).is_err());
    let mut no_traces = restored.clone();
    no_traces.fields[0].meta_h.clear();
    assert!(Lwpr::from_json(&no_traces.to_json().expect("json")).is_err());
    // Finite but absurd statistics are refused too: they overflow on the next update.
    for change in [|f: &mut Field| f.lambda = 2.0, |f: &mut Field| f.sum_w = 1e308, |f: &mut Field| f.beta0 = 1e200] {
        let mut absurd = restored.clone();
        change(&mut absurd.fields[0]);
        assert!(Lwpr::from_json(&absurd.to_json().expect("json")).is_err());
    }
}

#[test]
fn a_projection_with_too_little_data_does_not_predict() {
    // One wide field, so that the prediction is that field's.
    let mut model = Lwpr::new(LwprConfig { init_d: 0.01, update_d: false, ..LwprConfig::new(2) }).expect("model");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    for _ in 0..2000 {
        let x = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        model.update(&x, x[0] + (3.0 * x[1]).sin()).expect("update");
    }
    assert_eq!(model.receptive_fields(), 1);
    assert_eq!(model.fields[0].projections(), 2, "the function needs both projections");
    let x = [0.3, 0.4];
    let both = model.predict(&x).expect("p");
    // As if the second projection had just been added: it must not count yet.
    let mut fresh = model.clone();
    fresh.fields[0].n_data[1] = 3.0;
    let mut without = model.clone();
    without.fields[0].beta[1] = 0.0;
    assert_eq!(fresh.predict(&x).expect("p").value, without.predict(&x).expect("p").value);
    assert_ne!(fresh.predict(&x).expect("p").value, both.value);
}

#[test]
fn the_predictive_spread_is_wider_where_there_was_no_data() {
    let mut model = Lwpr::new(LwprConfig::new(1)).expect("model");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for _ in 0..3000 {
        let x: f64 = rng.random_range(-1.0..0.0);
        model.update(&[x], x.sin() + rng.random_range(-0.05..0.05)).expect("update");
    }
    let inside = model.predict(&[-0.5]).expect("p");
    assert!((inside.value - (-0.5f64).sin()).abs() < 0.03, "{inside:?}");
    let outside = model.predict(&[0.8]).expect("p");
    assert!(outside.max_activation < inside.max_activation);
    assert!(outside.std > inside.std || outside.std.is_infinite());
}

#[test]
fn the_rfwr_mode_regresses_on_every_input_from_the_start() {
    let mut model = Lwpr::new(LwprConfig { full_rank: true, ..LwprConfig::new(3) }).expect("model");
    // A plane in three inputs: a full local regression fits it within a few samples.
    let plane = |x: &[f64]| 0.3 * x[0] - 0.2 * x[1] + 0.5 * x[2];
    for k in 0..400 {
        let x = [0.01 * (k % 7) as f64, 0.01 * (k % 5) as f64, 0.01 * (k % 3) as f64];
        model.update(&x, plane(&x)).expect("update");
    }
    assert!(model.fields.iter().all(|f| f.projections() == 3), "three projections in every field");
    let x = [0.03, 0.02, 0.01];
    let predicted = model.predict(&x).expect("predict").value;
    assert!((predicted - plane(&x)).abs() < 1e-3, "{predicted} vs {}", plane(&x));
}
