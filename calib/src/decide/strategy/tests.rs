use nalgebra::Point3;

use super::*;
use crate::reach::ReachSetup;
use crate::reach::map::ReachabilityMap;
use crate::reach::wholebody::WholeBody;

/// B given by the test, the same for every strategy of an arm.
struct Fixed(Vec<f64>);

impl Reachability for Fixed {
    fn predict(
        &mut self,
        index: usize,
        _arm: &ArmView,
        _q: &[f64],
        _gaze: &[f64; 3],
        _target: &Point3<f64>,
    ) -> Result<(f64, f64, Source), StrategyError> {
        Ok((self.0[index], self.0[index], Source::Map))
    }
}

type TestArm = (ReachSetup, WholeBody, ReachabilityMap);

/// The bundled robot's two arms with empty maps, and a target both eyes fixate at rest.
fn arms() -> (Vec<TestArm>, Vec<f64>, Point3<f64>) {
    let (robot, profile) = crate::bundled_for_tests();
    let arms: Vec<_> = ["right", "left"]
        .iter()
        .map(|name| {
            let setup = ReachSetup::new(&robot, &profile, name).expect("setup");
            let body = setup.whole_body().expect("body");
            let map = ReachabilityMap::new(name, setup.lower, setup.upper).expect("map");
            (setup, body, map)
        })
        .collect();
    let q = arms[0].0.start();
    let target = arms[0].0.gaze.fixation(&q).expect("fixation").expect("the axes meet");
    (arms, q, target)
}

fn views(arms: &[TestArm]) -> Vec<ArmView<'_>> {
    arms.iter().map(|(s, b, m)| ArmView { name: &s.arm_name, model: &s.arm, body: b, map: m }).collect()
}

#[test]
fn a_strategy_enters_below_xi1_and_is_lost_only_above_xi2() {
    let (arms, q, target) = arms();
    let views = views(&arms);
    let mut selector = Selector::new(StrategyConfig::default());
    let mut reachable_after = |bound: f64| {
        let costs = selector.costs(&views, &q, &target, &mut Fixed(vec![bound, 0.0]), true).expect("costs");
        costs[0].reachable
    };
    // e = 1 − B: 0.48 is not below ξ1 = 0.45; 0.44 is; 0.52 stays within ξ2 = 0.55; 0.56 not.
    assert!(!reachable_after(0.52));
    assert!(reachable_after(0.56));
    assert!(reachable_after(0.48));
    assert!(!reachable_after(0.44));
    assert!(!reachable_after(0.52), "lost, it must enter again below ξ1");
}

#[test]
fn the_choice_changes_only_for_a_margin_and_none_when_nothing_is_reachable() {
    let (arms, q, target) = arms();
    let views = views(&arms);
    let mut selector = Selector::new(StrategyConfig::default());
    let mut decide = |right: f64, left: f64| {
        let costs = selector.costs(&views, &q, &target, &mut Fixed(vec![right, left]), true).expect("costs");
        selector.choose(costs).name().to_owned()
    };
    assert_eq!(decide(0.9, 0.8), "right");
    // Left cheaper, but by less than the margin (0.005): the right arm stays.
    assert_eq!(decide(0.9, 0.903), "right");
    assert_eq!(decide(0.9, 0.95), "left");
    assert_eq!(decide(0.3, 0.3), "none");
    // Without hysteresis the same small difference switches at once.
    let mut plain = Selector::new(StrategyConfig::default().without_hysteresis());
    let costs = plain.costs(&views, &q, &target, &mut Fixed(vec![0.9, 0.8]), false).expect("costs");
    assert_eq!(plain.choose(costs).name(), "right");
    let costs = plain.costs(&views, &q, &target, &mut Fixed(vec![0.9, 0.903]), false).expect("costs");
    assert_eq!(plain.choose(costs).name(), "left");
}

#[test]
fn the_fast_predictor_adds_the_offsets_and_refuses_the_wrong_number() {
    let (arms, q, target) = arms();
    let views = views(&arms);
    let config = StrategyConfig::default();
    let gaze = views[0].body.gaze.gaze_of(&q);
    let plain = MapPredictor { config: &config, offsets: &[] }.ik(0, &views[0], &q, &target).expect("ik");
    // A shoulder pitch 40° off starts the IK elsewhere: a different answer.
    let mut offsets = vec![0.0; views[0].model.variables().len()];
    offsets[0] = 40f64.to_radians();
    let offsets = vec![offsets];
    let shifted = MapPredictor { config: &config, offsets: &offsets }.ik(0, &views[0], &q, &target).expect("ik");
    assert_eq!((plain.2, shifted.2), (Source::Predictor, Source::Predictor));
    assert!((plain.0 - shifted.0).abs() > 1e-6, "{plain:?} {shifted:?}");
    let wrong = vec![vec![0.0; 2]];
    let mut predictor = MapPredictor { config: &config, offsets: &wrong };
    // An empty map has no active field: the predictor answers, and finds the length wrong.
    let error = predictor.predict(0, &views[0], &q, &gaze, &target).expect_err("2 offsets for 7 joints");
    assert!(error.to_string().contains("2 offsets for the right arm's 7 joints"), "{error}");
}

fn cost(name: &str, arm: usize, torso: bool, cost: f64, travel_s: f64) -> StrategyCost {
    StrategyCost {
        name: name.into(),
        arm,
        torso,
        r: 0.8,
        bound: 0.8,
        source: Source::Map,
        discomfort: 0.0,
        laziness: if torso { 0.15 } else { 0.0 },
        time_to_target_s: travel_s,
        reachable: true,
        cost,
        gaze: [0.0; 3],
        torso_joints: [0.0; 3],
    }
}

#[test]
fn a_torso_strategy_is_kept_until_the_torso_has_arrived() {
    let mut selector = Selector::new(StrategyConfig::default());
    let first = selector.choose(vec![cost("right", 0, false, 0.5, 0.0), cost("right+torso", 0, true, 0.3, 1.0)]);
    assert_eq!((first.name(), first.committed), ("right+torso", true));
    // On its way, a cheaper arm-only strategy does not take over.
    let moving = selector.choose(vec![cost("right", 0, false, 0.2, 0.0), cost("right+torso", 0, true, 0.3, 0.5)]);
    assert_eq!((moving.name(), moving.committed), ("right+torso", true));
    // Arrived: the arm alone, without the laziness penalty, is cheaper by more than the margin.
    let arrived = selector.choose(vec![cost("right", 0, false, 0.1, 0.0), cost("right+torso", 0, true, 0.25, 0.0)]);
    assert_eq!((arrived.name(), arrived.committed), ("right", false));
    // A committed strategy that stops being reachable is dropped at once.
    let mut selector = Selector::new(StrategyConfig::default());
    selector.choose(vec![cost("right", 0, false, 0.5, 0.0), cost("right+torso", 0, true, 0.3, 1.0)]);
    let mut lost = cost("right+torso", 0, true, 0.3, 0.8);
    lost.reachable = false;
    assert_eq!(selector.choose(vec![cost("right", 0, false, 0.5, 0.0), lost]).name(), "right");
}
