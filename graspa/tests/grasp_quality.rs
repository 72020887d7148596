//! Computed grasp quality (S3) against answers derived by hand.

use std::path::PathBuf;
use std::time::Instant;

use iolite_graspa::quality::{
    Contact, ContactModel, HandModel, ObjectModel, PerturbationOptions, QualityError,
    QualityOptions, ZeroQuality, close_hand, grasp_quality, perturbed_quality,
};
use iolite_robots::math::{Point3, Pose, Rotation, Vector3};

fn opts(friction: f64, edges: usize, model: ContactModel) -> QualityOptions {
    QualityOptions {
        friction,
        cone_edges: edges,
        model,
        ..QualityOptions::default()
    }
}

/// Data shared with the other checkouts; a missing file is a failure, never a skip.
fn shared(rel: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join("shared")
        .join(rel);
    assert!(
        p.exists(),
        "missing test data {} (expected the shared data checkout at ../shared)",
        p.display()
    );
    p
}

#[test]
fn box_squeezed_by_two_points_needs_soft_fingers() {
    let cube = ObjectModel::cuboid([0.02, 0.02, 0.02]).unwrap();
    let contacts = [
        Contact::new(Point3::new(0.02, 0.0, 0.0), -Vector3::x()),
        Contact::new(Point3::new(-0.02, 0.0, 0.0), Vector3::x()),
    ];
    // Both contacts lie on the x axis through the centre: every cone edge f gives a torque
    // p x f perpendicular to x, so no wrench has a torque about x: the wrenches span 5
    // dimensions and a twist about the contact line cannot be resisted.
    let pcwf = grasp_quality(&cube, &contacts, &QualityOptions::default());
    assert_eq!(pcwf.quality, 0.0);
    assert!(!pcwf.force_closure);
    assert_eq!(pcwf.reason, Some(ZeroQuality::RankDeficient { rank: 5 }));
    // Soft fingers add +-gamma n: the missing torque about x.
    let soft = grasp_quality(&cube, &contacts, &opts(0.35, 8, ContactModel::SoftFinger));
    assert!(soft.force_closure && soft.quality > 0.0, "{soft:?}");
}

#[test]
fn cube_with_six_face_centre_contacts_has_the_derived_ball_radius() {
    // Cube of half size a, centre of mass at 0, length scale L = a sqrt 3. One contact at the
    // centre of each face, inward normal, friction mu, 4 cone edges along the other two axes.
    // The contact on face s e_i (s = +-1) with edge sigma e_j (k the third axis) gives
    //   f = -s e_i + sigma mu e_j,   tau = (s a e_i) x (sigma mu e_j) / L = s sigma eps_ijk m e_k
    // with m = mu a / L = mu / sqrt 3. The support function of the 24 wrenches in a unit
    // direction u = (x, y) is h(u) = max over i != j, s of (-s x_i + |mu x_j + s eps_ijk m y_k|).
    //
    // Pure torque directions (x = 0): h = m max_k |y_k|, smallest at y = (1,1,1)/sqrt 3:
    // h = m / sqrt 3 = mu / 3, and the hyperplane y1 + y2 + y3 = m (in units of u) holds the
    // six wrenches with s sigma eps_ijk = +1 for each k, which are affinely independent: it is a
    // facet at distance mu / 3. That no other facet is nearer is checked below without the
    // hull, by the support function h(u) = max_w u.w over many directions (h >= r for every u,
    // with equality at the nearest facet's normal). So the GWS ball radius is mu / 3.
    let a = 0.03;
    let cube = ObjectModel::cuboid([a, a, a]).unwrap();
    assert!((cube.length_scale() - a * 3f64.sqrt()).abs() < 1e-12);
    let mut contacts = Vec::new();
    for i in 0..3 {
        for s in [-1.0, 1.0] {
            let mut p = Vector3::zeros();
            p[i] = s * a;
            contacts.push(Contact::new(Point3::from(p), -p / a));
        }
    }
    for mu in [0.2, 0.35, 0.5] {
        let q = grasp_quality(
            &cube,
            &contacts,
            &opts(mu, 4, ContactModel::PointWithFriction),
        );
        assert!(q.force_closure, "{q:?}");
        assert!(
            (q.gws_radius - mu / 3.0).abs() < 1e-6,
            "mu {mu}: {} vs {}",
            q.gws_radius,
            mu / 3.0
        );
        assert!((q.quality - q.gws_radius / cube.ows_radius()).abs() < 1e-12);
        // The 24 wrenches by the formula above, and their support function.
        let m = mu / 3f64.sqrt();
        let mut w: Vec<[f64; 6]> = Vec::new();
        for i in 0..3 {
            for j in 0..3 {
                if i == j {
                    continue;
                }
                let k = 3 - i - j;
                let eps = if (i + 1) % 3 == j { 1.0 } else { -1.0 };
                for s in [-1.0, 1.0] {
                    for sg in [-1.0, 1.0] {
                        let mut p = [0.0; 6];
                        p[i] = -s;
                        p[j] = sg * mu;
                        p[3 + k] = s * sg * eps * m;
                        w.push(p);
                    }
                }
            }
        }
        let h = |u: &[f64; 6]| {
            let n = u.iter().map(|x| x * x).sum::<f64>().sqrt();
            w.iter()
                .map(|p| p.iter().zip(u).map(|(a, b)| a * b).sum::<f64>() / n)
                .fold(f64::NEG_INFINITY, f64::max)
        };
        assert!((h(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0]) - mu / 3.0).abs() < 1e-12);
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200_000 {
            let mut u = [0.0; 6];
            for x in &mut u {
                *x = next();
            }
            // Half of the directions near the torque diagonal, where the minimum is.
            if next() > 0.0 {
                for (i, x) in u.iter_mut().enumerate() {
                    *x = if i < 3 { 0.2 * *x } else { 1.0 + 0.2 * *x };
                }
            }
            assert!(h(&u) >= mu / 3.0 - 1e-12, "{u:?}: {}", h(&u));
        }
    }
}

/// Three contacts 120 deg apart on the equator of a sphere, normals through the centre.
fn equator_contacts(r: f64) -> Vec<Contact> {
    (0..3)
        .map(|i| {
            let phi = std::f64::consts::TAU * i as f64 / 3.0;
            let radial = Vector3::new(phi.cos(), phi.sin(), 0.0);
            Contact::new(Point3::from(r * radial), -radial)
        })
        .collect()
}

#[test]
fn sphere_three_finger_grasp() {
    let r = 0.04;
    let sphere = ObjectModel::uv_sphere(r, 24, 48).unwrap();
    assert!(sphere.centre().coords.norm() < 1e-9);
    assert!((sphere.length_scale() - r).abs() < 1e-12);
    let contacts = equator_contacts(r);
    // Force closure iff mu > 0. Normals through the centre give no torque, so every torque
    // comes from friction; and with friction: a vertical force is balanced by equal vertical
    // frictions at the three points (their horizontal torques cancel since the points sum to
    // zero), the normal forces (120 deg apart, equal) cancel each other and can be made as
    // large as the friction needs; a torque about z by equal equatorial frictions, a
    // horizontal torque by vertical frictions of unequal sizes. So the bound is mu > 0.
    let q0 = grasp_quality(
        &sphere,
        &contacts,
        &opts(0.0, 8, ContactModel::PointWithFriction),
    );
    assert_eq!(q0.quality, 0.0);
    assert!(matches!(q0.reason, Some(ZeroQuality::RankDeficient { .. })));
    let tiny = grasp_quality(
        &sphere,
        &contacts,
        &opts(0.01, 8, ContactModel::PointWithFriction),
    );
    assert!(tiny.force_closure && tiny.quality > 0.0, "{tiny:?}");

    // Monotonic in mu (8 edges).
    let mut last = 0.0;
    for mu in [0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0] {
        let q = grasp_quality(
            &sphere,
            &contacts,
            &opts(mu, 8, ContactModel::PointWithFriction),
        );
        assert!(q.quality > last, "mu {mu}: {} after {last}", q.quality);
        last = q.quality;
    }
}

/// The parallel jaw's hand frame at the object origin: closing along object y, approach -z.
fn top_down(x: f64, y: f64, z: f64) -> Pose {
    // Hand z (approach) = object -z, hand y = object y, hand x = y x z = -x.
    let rot = Rotation::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI);
    Pose::from_parts(Vector3::new(x, y, z).into(), rot)
}

#[test]
fn parallel_jaw_stops_at_the_faces_of_a_box() {
    let hand = HandModel::builtin("parallel-jaw").unwrap();
    let half_width = 0.025;
    let object = ObjectModel::cuboid([0.02, half_width, 0.03]).unwrap();
    let closure = close_hand(&hand, &object, &top_down(0.0, 0.0, 0.0)).unwrap();
    assert!(!closure.initial_collision);
    assert_eq!(closure.touching_fingers(), 2);
    for f in &closure.fingers {
        // Each pad travels from 40 mm to 25 mm off the centre.
        assert!((f.travel - 0.015).abs() < 1e-3, "{f:?}");
        assert_eq!(f.contacts, 9, "{f:?}");
    }
    for c in &closure.contacts {
        assert!((c.position.y.abs() - half_width).abs() < 1e-3, "{c:?}");
        assert!((c.normal.y + c.position.y.signum()).abs() < 1e-9, "{c:?}");
    }
    // The 3 x 3 pad grids resist the twist that two point contacts cannot.
    let q = grasp_quality(&object, &closure.contacts, &QualityOptions::default());
    assert!(q.force_closure && q.quality > 0.0, "{q:?}");
    assert_eq!(q.contacts, 18);
}

#[test]
fn a_box_wider_than_the_opening_is_reported() {
    let hand = HandModel::builtin("parallel-jaw").unwrap();
    let object = ObjectModel::cuboid([0.02, 0.05, 0.03]).unwrap();
    let closure = close_hand(&hand, &object, &top_down(0.0, 0.0, 0.0)).unwrap();
    assert!(closure.initial_collision);
    let p = perturbed_quality(
        &hand,
        &object,
        &top_down(0.0, 0.0, 0.0),
        &PerturbationOptions::default(),
        &QualityOptions::default(),
    )
    .unwrap();
    assert_eq!(p.colliding, p.samples.len());
    assert_eq!((p.collision_free, p.overall), (0.0, 0.0));
}

#[test]
fn perturbation_averaging() {
    let hand = HandModel::builtin("parallel-jaw").unwrap();
    let object = ObjectModel::cuboid([0.02, 0.025, 0.03]).unwrap();
    // The palm 3 mm above the box top, so that some perturbations collide with it.
    let pose = top_down(0.0, 0.0, -0.012);
    let options = QualityOptions::default();
    let popts = PerturbationOptions {
        samples: 20,
        position_std: 0.01,
        seed: 7,
        ..PerturbationOptions::default()
    };
    let a = perturbed_quality(&hand, &object, &pose, &popts, &options).unwrap();
    let b = perturbed_quality(&hand, &object, &pose, &popts, &options).unwrap();
    assert_eq!(a, b, "a seed makes it deterministic");
    assert_eq!(a.samples.len(), 20);
    assert!(a.collision_free >= a.overall);
    let free = a.samples.len() - a.colliding;
    assert!(
        (a.overall * a.samples.len() as f64 - a.collision_free * free as f64).abs() < 1e-9,
        "overall counts the colliding samples as zero"
    );
    let c = perturbed_quality(
        &hand,
        &object,
        &pose,
        &PerturbationOptions { seed: 8, ..popts },
        &options,
    )
    .unwrap();
    assert_ne!(a.samples[0].pose, c.samples[0].pose);

    let still = PerturbationOptions {
        position_std: 0.0,
        orientation_std: 0.0,
        ..popts
    };
    let nominal_pose = top_down(0.0, 0.0, 0.0);
    let s = perturbed_quality(&hand, &object, &nominal_pose, &still, &options).unwrap();
    assert!(s.nominal.quality > 0.0);
    assert_eq!(s.colliding, 0);
    assert!((s.collision_free - s.nominal.quality).abs() < 1e-12);
    assert!((s.overall - s.nominal.quality).abs() < 1e-12);
}

#[test]
fn bad_input_is_an_error_or_a_zero_with_a_reason() {
    let hand = HandModel::builtin("parallel-jaw").unwrap();
    let object = ObjectModel::cuboid([0.02, 0.02, 0.02]).unwrap();
    let nan = Pose::translation(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        close_hand(&hand, &object, &nan),
        Err(QualityError::NonFinitePose)
    ));
    assert!(matches!(
        ObjectModel::from_mesh(vec![], vec![]),
        Err(QualityError::Object(_))
    ));
    // Far away: nothing touched.
    let far = top_down(1.0, 0.0, 0.0);
    let closure = close_hand(&hand, &object, &far).unwrap();
    assert_eq!(closure.touching_fingers(), 0);
    let q = grasp_quality(&object, &closure.contacts, &QualityOptions::default());
    assert_eq!((q.quality, q.reason), (0.0, Some(ZeroQuality::NoContacts)));
    let p = perturbed_quality(
        &hand,
        &object,
        &far,
        &PerturbationOptions::default(),
        &QualityOptions::default(),
    )
    .unwrap();
    assert!(p.samples.is_empty() && p.collision_free == 0.0 && p.overall == 0.0);
    // A NaN contact.
    let c = [Contact::new(Point3::new(f64::NAN, 0.0, 0.0), Vector3::x())];
    let q = grasp_quality(&object, &c, &QualityOptions::default());
    assert_eq!(q.reason, Some(ZeroQuality::InvalidContact));
    assert!(matches!(
        ObjectModel::from_stl("/no/such/file.stl", 1.0),
        Err(QualityError::Io { .. })
    ));
}

#[test]
fn hand_files_report_where_they_are_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hand.ron");
    std::fs::write(&path, "(name: \"x\", palm: (center: (0, 0, 0)))").unwrap();
    let err = HandModel::from_file(&path).unwrap_err();
    assert!(matches!(err, QualityError::HandParse { .. }), "{err}");
    assert!(err.to_string().contains("hand.ron:1:"), "{err}");
    let hand =
        HandModel::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/icub_hand.ron")).unwrap();
    assert_eq!(hand, HandModel::builtin("icub").unwrap());
}

#[test]
fn icub_hand_wraps_a_ball() {
    let hand = HandModel::builtin("icub").unwrap();
    let ball = ObjectModel::uv_sphere(0.03, 16, 32).unwrap();
    // The ball centre at (-0.005, 0, 0.04) in the hand frame, just above the palm.
    let pose = Pose::translation(0.005, 0.0, -0.04);
    let closure = close_hand(&hand, &ball, &pose).unwrap();
    assert!(!closure.initial_collision);
    assert!(closure.touching_fingers() >= 3, "{closure:?}");
    for c in &closure.contacts {
        assert!((c.position.coords.norm() - 0.03).abs() < 1e-3, "{c:?}");
        // Inward normals of a sphere point to its centre.
        assert!(
            c.normal.dot(&(-c.position.coords.normalize())) > 0.95,
            "{c:?}"
        );
    }
    let q = grasp_quality(&ball, &closure.contacts, &QualityOptions::default());
    println!("icub on a 3 cm ball: {q:?}");
}

#[test]
fn parallel_jaw_across_the_ycb_banana() {
    let path = shared("data/graspa/objects/banana/nontextured.stl");
    let t = Instant::now();
    let banana = ObjectModel::from_stl(&path, 1.0).unwrap();
    let ows_time = t.elapsed();
    let (lo, hi) = banana.bounds();
    let c = banana.centre();
    println!(
        "banana: bounds {lo:?} .. {hi:?}, centre {c:?}, L {:.4}, OWS radius {:.4} ({ows_time:?})",
        banana.length_scale(),
        banana.ows_radius()
    );
    // Across the banana's narrower horizontal side, from above, at its centre of mass.
    let size = hi - lo;
    let across_y = size.y < size.x;
    let rot = if across_y {
        Rotation::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI)
    } else {
        Rotation::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI)
            * Rotation::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2)
    };
    let pose = Pose::from_parts(c.coords.into(), rot);
    let hand = HandModel::builtin("parallel-jaw").unwrap();
    let closure = close_hand(&hand, &banana, &pose).unwrap();
    assert!(!closure.initial_collision, "{closure:?}");
    assert_eq!(closure.touching_fingers(), 2, "{:?}", closure.fingers);
    let q = grasp_quality(&banana, &closure.contacts, &QualityOptions::default());
    println!("banana nominal: {q:?}");
    assert!(q.force_closure && q.quality > 0.0, "{q:?}");

    let options = QualityOptions::default();
    let popts = PerturbationOptions::default();
    let _ = perturbed_quality(&hand, &banana, &pose, &popts, &options).unwrap();
    let runs = 10;
    let t = Instant::now();
    let mut last = None;
    for _ in 0..runs {
        last = Some(perturbed_quality(&hand, &banana, &pose, &popts, &options).unwrap());
    }
    let per_grasp = t.elapsed() / runs;
    let p = last.unwrap();
    println!(
        "banana S3: collision free {:.4}, overall {:.4}, {} colliding, fc rate {:.2}; \
         {per_grasp:?} per grasp ({} perturbations, OWS excluded)",
        p.collision_free, p.overall, p.colliding, p.force_closure_rate, popts.samples
    );
    assert!(p.collision_free >= p.overall);
    // The same with 2 x 2 pad grids (fewer wrenches).
    let hand2 = HandModel::parallel_jaw(0.08, 0.02, 0.02, 2).unwrap();
    let _ = perturbed_quality(&hand2, &banana, &pose, &popts, &options).unwrap();
    let t = Instant::now();
    let mut last = None;
    for _ in 0..runs {
        last = Some(perturbed_quality(&hand2, &banana, &pose, &popts, &options).unwrap());
    }
    let p = last.unwrap();
    println!(
        "banana S3, 2 x 2 pads: collision free {:.4}, overall {:.4}; {:?} per grasp",
        p.collision_free,
        p.overall,
        t.elapsed() / runs
    );
}
