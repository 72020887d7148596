//! The planner on known shapes: which hand, how close, what it keeps clear of, and why it
//! gives up.

use iolite_grasp::{
    Arm, GraspError, GraspPlan, GraspSettings, Hand, Rejection, plan, raw_grasp_poses,
};
use iolite_superquadric::Superquadric;
use nalgebra::{Point3, Vector3};

const TABLE: f64 = -0.15;

fn arms() -> Vec<Arm> {
    let v2 = "v2".parse().unwrap();
    vec![
        Arm::icub(Hand::Right, v2, false).unwrap(),
        Arm::icub(Hand::Left, v2, false).unwrap(),
    ]
}

/// A can 6 cm wide and 10 cm high standing on the table at (x, y).
fn can(x: f64, y: f64) -> Superquadric {
    Superquadric::upright(
        Vector3::new(x, y, TABLE + 0.05),
        0.0,
        [0.03, 0.03, 0.05],
        0.2,
        1.0,
    )
}

fn check_ranked(plan: &GraspPlan, settings: &GraspSettings) {
    for g in &plan.ranked {
        assert!(g.pos_err < settings.position_error_threshold, "{g:?}");
        assert!(
            settings.hand(g.hand).lowest_corner(&g.pose) >= TABLE - 1e-4,
            "hand box under the table: {g:?}"
        );
        let expected = settings.w * g.cost_orientation + (1.0 - settings.w) * g.cost_width;
        assert!((g.cost - expected).abs() < 1e-12);
    }
    // After the chosen one, the rest are in cost order.
    for pair in plan.ranked[1..].windows(2) {
        assert!(pair[0].cost <= pair[1].cost);
    }
}

#[test]
fn a_can_on_either_side_is_grasped_by_the_hand_on_that_side() {
    let settings = GraspSettings::default();
    let arms = arms();
    for (y, hand) in [(0.12, Hand::Right), (-0.12, Hand::Left)] {
        let p = plan(&can(-0.30, y), TABLE, &[], &arms, &settings).unwrap();
        check_ranked(&p, &settings);
        let best = p.best().expect("the can is reachable");
        assert_eq!(best.hand, hand, "{best:?}");
        assert!(best.pos_err < 0.002, "{best:?}");
        // It closes across the can (6 cm, within the 7.5 cm aperture) and the grasp point
        // is on the can's surface, not inside nor off it.
        assert!(best.extent[0] <= 0.075);
        let c = can(-0.30, y);
        let reached = best.pose.translation.vector;
        let radial = ((reached.x - c.centre.x).powi(2) + (reached.y - c.centre.y).powi(2)).sqrt();
        assert!(radial < 0.06, "grasp point {reached:?} far from the can");
        // Both hands were considered.
        assert!(p.best_for(Hand::Left).is_some() && p.best_for(Hand::Right).is_some());
        assert!(best.limit_margin > 0.0 && best.limit_margin <= 1.0);
    }
}

#[test]
fn a_low_object_is_lifted_clear_of_the_table() {
    let settings = GraspSettings::default();
    // A 5 x 6 x 2 cm box: top grasps put the hand box below the table unless lifted.
    let flat = Superquadric::upright(
        Vector3::new(-0.28, 0.1, TABLE + 0.01),
        0.3,
        [0.025, 0.03, 0.01],
        0.2,
        0.2,
    );
    let p = plan(&flat, TABLE, &[], &arms(), &settings).unwrap();
    check_ranked(&p, &settings);
    assert!(p.ranked.iter().any(|g| g.lift > 0.0), "{p:#?}");
}

#[test]
fn out_of_reach_too_big_and_blocked_objects_say_why() {
    let settings = GraspSettings::default();
    let arms = arms();
    let far = plan(&can(-1.2, 0.0), TABLE, &[], &arms, &settings).unwrap();
    assert!(far.best().is_none());
    assert!(far.why_none().contains("unreachable"), "{}", far.why_none());

    let wide = Superquadric::upright(
        Vector3::new(-0.3, 0.1, TABLE + 0.1),
        0.0,
        [0.15, 0.15, 0.1],
        0.2,
        0.2,
    );
    let p = plan(&wide, TABLE, &[], &arms, &settings).unwrap();
    assert!(p.best().is_none());
    assert!(p.why_none().contains("too wide"), "{}", p.why_none());

    // A neighbour where the chosen hand would go: that grasp is rejected as a collision.
    let target = can(-0.30, 0.12);
    let free = plan(&target, TABLE, &[], &arms, &settings).unwrap();
    let chosen = free.best().unwrap().clone();
    let at = chosen.pose * Point3::new(0.025, 0.0, 0.025 * chosen.hand.sign());
    let blocker = Superquadric::upright(at.coords, 0.0, [0.01, 0.01, 0.01], 1.0, 1.0);
    let blocked = plan(&target, TABLE, &[blocker], &arms, &settings).unwrap();
    assert!(blocked.rejected.iter().any(|r| r.hand == chosen.hand
        && r.approach == chosen.approach
        && r.step_deg == chosen.step_deg
        && r.reason == Rejection::HitsObstacle(0)));
    assert_ne!(
        blocked.best().map(|g| (g.hand, g.approach, g.step_deg)),
        Some((chosen.hand, chosen.approach, chosen.step_deg))
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let settings = GraspSettings::default();
    let arms = arms();
    let mut nan = can(-0.3, 0.1);
    nan.centre.x = f64::NAN;
    assert!(matches!(
        plan(&nan, TABLE, &[], &arms, &settings),
        Err(GraspError::Shape(_))
    ));
    let mut flat = can(-0.3, 0.1);
    flat.axes[2] = 0.0;
    assert!(matches!(
        plan(&flat, TABLE, &[], &arms, &settings),
        Err(GraspError::Shape(_))
    ));
    assert!(matches!(
        plan(&can(-0.3, 0.1), f64::NAN, &[], &arms, &settings),
        Err(GraspError::Table)
    ));
    let bad = GraspSettings {
        w: 2.0,
        ..GraspSettings::default()
    };
    assert!(matches!(
        plan(&can(-0.3, 0.1), TABLE, &[], &arms, &bad),
        Err(GraspError::Setting(_))
    ));
    // No arm: nothing to plan with, an empty plan rather than an error.
    assert!(
        plan(&can(-0.3, 0.1), TABLE, &[], &[], &settings)
            .unwrap()
            .best()
            .is_none()
    );
}

#[test]
fn raw_poses_are_the_originals_24() {
    let poses = raw_grasp_poses(&can(-0.3, 0.1), Hand::Right, &GraspSettings::default()).unwrap();
    assert_eq!(poses.len(), 24);
    // The first is the top of the first direction: the palm faces down onto the can's top.
    let top = poses[0];
    assert!((top.translation.vector.z - (TABLE + 0.1)).abs() < 0.011);
    assert!((top.rotation * Vector3::z()).z < -0.5);
}
