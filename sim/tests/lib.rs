//! Integration tests of iolite-sim: rays through known pixels, label images against
//! projected silhouettes, determinism, bad scenes, and a timing print.

use std::path::{Path, PathBuf};
use std::time::Instant;

use iolite_robots::math::{Point3, Vector3};
use iolite_sim::{
    Eye, Object, Robot, Scene, SceneError, Shape, Table, Texture, View, World, render_eye,
    render_frames, render_stereo,
};

/// The GRASPA data of the workspace; panics (never skips) when it is missing.
fn graspa_object(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/graspa/objects")
        .join(name)
        .join("nontextured.stl");
    assert!(
        p.is_file(),
        "test data missing: {} (the GRASPA meshes of shared/data)",
        p.display()
    );
    p
}

fn sphere(name: &str, r: f64, position: [f64; 2]) -> Object {
    Object {
        name: name.into(),
        shape: Shape::Superquadric {
            size: [r, r, r],
            exponents: [1.0, 1.0],
        },
        position,
        ..Object::default()
    }
}

/// A scene without noise or exposure difference, looking down at the table.
fn quiet(objects: Vec<Object>, table_z: f64) -> Scene {
    Scene {
        objects,
        table: Table {
            z: table_z,
            ..Table::default()
        },
        robot: Robot {
            fixate: None,
            head_deg: [-30.0, 0.0, 0.0, -20.0, 0.0, 5.0],
            ..Robot::default()
        },
        noise_sigma: 0.0,
        exposure: [1.0, 1.0],
        ..Scene::default()
    }
}

/// The analytic first hit of a ray with a sphere, if any.
fn ray_sphere(o: &Point3, d: &Vector3, c: &Point3, r: f64) -> Option<f64> {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.norm_squared() - r * r);
    (disc >= 0.0).then(|| -b - disc.sqrt())
}

/// Left view of frame 0.
fn left_view(world: &World) -> View {
    world.frame_views(0).unwrap().0
}

#[test]
fn ray_through_known_pixel_hits_the_analytic_sphere_point() {
    // Put a sphere on the ray of the centre pixel, 0.4 m from the left camera.
    let probe = World::new(quiet(vec![], -0.15), Path::new(".")).unwrap();
    let view = left_view(&probe);
    let (i, j) = (160u32, 120u32);
    let ray = view.ray(i as f64, j as f64);
    let r = 0.04;
    let c = ray.at(0.4);
    let world = World::new(
        quiet(vec![sphere("ball", r, [c.x, c.y])], c.z - r),
        Path::new("."),
    )
    .unwrap();
    let hit = world.cast(&ray).unwrap();
    assert_eq!(hit.label, 1);
    let expected = ray.at(0.4 - r);
    assert!(
        (hit.hit.point - expected).norm() < 1e-6,
        "{:?} vs {expected:?}",
        hit.hit.point
    );
    let img = render_eye(&world, &view, Eye::Left, 0);
    let axis = view.pose.rotation * Vector3::z();
    let z = (0.4 - r) * ray.dir.dot(&axis);
    assert!((img.depth_at(i, j).unwrap() as f64 - z).abs() < 1e-6);
    assert_eq!(img.label(i, j), Some(1));

    // An off-centre pixel that still meets the sphere.
    let ray = view.ray(150.0, 112.0);
    let t = ray_sphere(&ray.origin, &ray.dir, &c, r).expect("the pixel sees the sphere");
    let hit = world.cast(&ray).unwrap();
    assert!((hit.hit.point - ray.at(t)).norm() < 1e-6);
    let normal = (ray.at(t) - c) / r;
    assert!((hit.hit.normal - normal).norm() < 1e-6);
}

#[test]
fn table_point_projected_into_the_left_camera_has_its_depth() {
    let world = World::new(quiet(vec![], -0.15), Path::new(".")).unwrap();
    let view = left_view(&world);
    let img = render_eye(&world, &view, Eye::Left, 0);
    for p in [
        Point3::new(-0.40, 0.05, -0.15),
        Point3::new(-0.30, -0.08, -0.15),
    ] {
        let cam = view.pose.inverse_transform_point(&p);
        let (u, v) = view.intrinsics.project(&cam).unwrap();
        let (i, j) = (u.round() as u32, v.round() as u32);
        let d = img.depth_at(i, j).unwrap() as f64;
        assert_eq!(img.label(i, j), Some(0));
        // Within half a pixel the table depth changes by well under 2 mm.
        assert!((d - cam.z).abs() < 2e-3, "depth {d} vs {}", cam.z);
        // The pixel centre back-projected at the rendered depth lies on the table.
        let back = view
            .pose
            .transform_point(&view.intrinsics.back_project(i as f64, j as f64, d).unwrap());
        assert!((back.z - -0.15).abs() < 1e-5, "{back:?}");
        // And at the exact projection the depth is exact.
        let exact = world.cast(&view.ray(u, v)).unwrap();
        assert!((exact.hit.point - p).norm() < 1e-9);
    }
}

#[test]
fn sphere_label_image_matches_the_analytic_silhouette() {
    let r = 0.035;
    let world = World::new(
        quiet(vec![sphere("ball", r, [-0.33, 0.02])], -0.15),
        Path::new("."),
    )
    .unwrap();
    let c = world.objects()[0].pose.translation.vector.into();
    let view = left_view(&world);
    let img = render_eye(&world, &view, Eye::Left, 0);
    let (mut agree, mut inside, mut mismatched) = (0usize, 0usize, Vec::new());
    for j in 0..img.height {
        for i in 0..img.width {
            let ray = view.ray(i as f64, j as f64);
            let analytic = ray_sphere(&ray.origin, &ray.dir, &c, r).is_some();
            let labelled = img.label(i, j) == Some(1);
            inside += analytic as usize;
            if analytic == labelled {
                agree += 1;
            } else {
                // A mismatch may only graze the silhouette.
                let oc = c - ray.origin;
                let dist = (oc - ray.dir * oc.dot(&ray.dir)).norm();
                mismatched.push((i, j, dist - r));
            }
        }
    }
    let n = (img.width * img.height) as usize;
    println!(
        "sphere silhouette: {inside} pixels, {} mismatches",
        mismatched.len()
    );
    assert!(inside > 500, "{inside}");
    assert!(agree as f64 / n as f64 > 0.995);
    for (i, j, off) in &mismatched {
        assert!(off.abs() < 1e-4, "pixel ({i}, {j}) is {off} m off the rim");
    }
}

#[test]
fn mesh_vertices_project_onto_their_label() {
    for name in ["tennis_ball", "mustard_bottle"] {
        let file = graspa_object(name);
        let obj = Object {
            name: name.into(),
            shape: Shape::Mesh {
                file: file.clone(),
                scale: 1.0,
            },
            position: [-0.33, 0.03],
            yaw_deg: 30.0,
            ..Object::default()
        };
        let world = World::new(quiet(vec![obj], -0.15), Path::new("/")).unwrap();
        let view = left_view(&world);
        let img = render_eye(&world, &view, Eye::Left, 0);
        let placed = &world.objects()[0];
        let iolite_sim::Geometry::Mesh(mesh) = &placed.geometry else {
            panic!("a mesh object")
        };
        let (mut on, mut near, mut exact) = (0usize, 0usize, 0usize);
        let total = mesh.vertices().len();
        for v in mesh.vertices() {
            let p = placed.pose.transform_point(v);
            let (u, v) = view.project(&p).unwrap();
            let (i, j) = (u.round() as i64, v.round() as i64);
            if img.label(i as u32, j as u32) == Some(1) {
                on += 1;
            }
            let hit_near = (-1..=1).any(|dj| {
                (-1..=1).any(|di| img.label((i + di) as u32, (j + dj) as u32) == Some(1))
            });
            near += hit_near as usize;
        }
        // The ray through the projection of a triangle's centroid meets the object at or
        // before it (centroids, not vertices: a ray through a vertex is a tie between
        // triangles that f32 rounding in the BVH may break either way).
        for tri in mesh.triangles() {
            let [a, b, c] = tri.map(|k| mesh.vertices()[k as usize]);
            let centroid = Point3::from((a.coords + b.coords + c.coords) / 3.0);
            let p = placed.pose.transform_point(&centroid);
            let (u, v) = view.project(&p).unwrap();
            let ray = view.ray(u, v);
            let hit = world.cast(&ray).unwrap();
            if hit.label == 1 && hit.hit.t <= (p - ray.origin).norm() + 1e-6 {
                exact += 1;
            }
        }
        let triangles = mesh.triangles().len();
        println!(
            "{name}: rays to {exact}/{triangles} centroids meet the object first; {total} vertices, \
             {on} on a pixel with its label, {near} within 1 px"
        );
        assert_eq!(exact, triangles, "{name}: a centroid ray misses the object");
        assert_eq!(
            near, total,
            "{name}: a vertex projects away from the object"
        );
        // Rim vertices round to a pixel just outside the silhouette: about a tenth of them
        // for an object 35 pixels across.
        assert!(on as f64 > 0.8 * total as f64, "{name}: {on}/{total}");
        // The mesh rests on the table.
        let (lo, _) = placed.bounds();
        assert!((lo.z - -0.15).abs() < 1e-5, "{lo:?}");
    }
}

#[test]
fn rendering_is_deterministic_for_a_seed() {
    let mut scene = quiet(vec![sphere("ball", 0.03, [-0.33, 0.0])], -0.15);
    scene.noise_sigma = 3.0;
    scene.exposure = [1.0, 0.95];
    scene.seed = 11;
    let world = World::new(scene.clone(), Path::new(".")).unwrap();
    let a = render_stereo(&world, 0).unwrap();
    let b = render_stereo(&world, 0).unwrap();
    assert_eq!(a, b);
    assert_ne!(a.left.rgb, a.right.rgb);
    scene.seed = 12;
    let other = World::new(scene, Path::new(".")).unwrap();
    let c = render_stereo(&other, 0).unwrap();
    assert_ne!(a.left.rgb, c.left.rgb);
    assert_eq!(a.left.labels, c.left.labels);
    assert_eq!(a.left.depth, c.left.depth);
    // The noise changes from frame to frame too.
    let d = render_stereo(&world, 1).unwrap();
    assert_ne!(a.left.rgb, d.left.rgb);
}

#[test]
fn head_motion_moves_the_eyes_a_little() {
    let mut scene = quiet(vec![], -0.15);
    scene.frames = 4;
    scene.head_motion.amplitude_deg = 0.3;
    let world = World::new(scene, Path::new(".")).unwrap();
    let count = std::sync::atomic::AtomicUsize::new(0);
    let frames = render_frames(&world, &|| {
        count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(count.into_inner(), 4);
    assert_eq!(frames.len(), 4);
    assert_eq!(
        frames.iter().map(|f| f.frame).collect::<Vec<_>>(),
        [0, 1, 2, 3]
    );
    let d = frames[1].head_deg[0] - frames[0].head_deg[0];
    assert!(d.abs() > 1e-3 && d.abs() <= 0.6, "{d}");
    assert_eq!(frames[0].head_deg[5], frames[1].head_deg[5]);
}

#[test]
fn bad_scenes_are_errors() {
    let missing = Object {
        name: "ghost".into(),
        shape: Shape::Mesh {
            file: "no/such/mesh.stl".into(),
            scale: 0.001,
        },
        ..Object::default()
    };
    let e = World::new(quiet(vec![missing], -0.15), Path::new("/tmp")).unwrap_err();
    assert!(matches!(e, SceneError::Mesh { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("/tmp/no/such/mesh.stl") && msg.contains("ghost"),
        "{msg}"
    );

    let mut nan = sphere("nan", 0.03, [-0.3, 0.0]);
    nan.shape = Shape::Superquadric {
        size: [0.03, f64::NAN, 0.03],
        exponents: [1.0, 1.0],
    };
    let e = World::new(quiet(vec![nan], -0.15), Path::new(".")).unwrap_err();
    assert!(e.to_string().contains("objects[0] (nan).shape.size"), "{e}");

    let e = Scene::from_ron(
        "(robot: (version: \"v9x\"))",
        Path::new("scripts/scenes/x.ron"),
    )
    .unwrap_err();
    assert!(matches!(e, SceneError::Version(_)), "{e:?}");
    let e = Scene::from_ron(
        "(frames: 1,\n objects: [(nmae: \"a\")])",
        Path::new("y.ron"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("y.ron:2:"), "{e}");
    let e = Scene::from_file(Path::new("/no/scene.ron"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("/no/scene.ron"), "{e}");
}

#[test]
fn ron_example_parses() {
    let text = r#"(
        table: (z: -0.15, center: (-0.45, 0.0), size: (0.6, 1.2),
                texture: Wood(color: (0.62, 0.42, 0.24), ring: 0.012)),
        objects: [
            (name: "ball", shape: Superquadric(size: (0.03, 0.03, 0.03), exponents: (1.0, 1.0)),
             position: (-0.35, 0.05), texture: Fabric(color: (0.8, 0.3, 0.2), thread: 0.003)),
            (name: "box", shape: Superquadric(size: (0.04, 0.03, 0.05), exponents: (0.2, 0.2)),
             position: (-0.38, -0.08), yaw_deg: 20.0,
             texture: Printed(color: (0.9, 0.9, 0.85), ink: (0.7, 0.1, 0.1), cell: 0.01)),
            (name: "tennis_ball", shape: Mesh(file: "objects/tennis_ball/nontextured.stl"),
             position: (-0.30, 0.12), texture: Plain(color: (0.8, 0.9, 0.2))),
        ],
        robot: (version: "v2", torso_deg: (0.0, 0.0, 0.0), fixate: Some((-0.35, 0.0, -0.15))),
        image: (width: 320, height: 240),
        frames: 10,
        seed: 7,
        noise_sigma: 2.0,
        exposure: (1.0, 0.97),
        shadows: true,
        head_motion: (amplitude_deg: 0.2, period_frames: 30.0),
    )"#;
    let scene = Scene::from_ron(text, Path::new("example.ron")).unwrap();
    assert_eq!(scene.objects.len(), 3);
    assert!(matches!(scene.objects[2].shape, Shape::Mesh { scale, .. } if scale == 1.0));
    let base = graspa_object("tennis_ball");
    let base = base.ancestors().nth(3).unwrap();
    let world = World::new(scene, base).unwrap();
    let f = render_stereo(&world, 0).unwrap();
    for l in 1..=3 {
        assert!(
            f.left.labels.contains(&l),
            "object {l} is not in the left image"
        );
    }
}

#[test]
fn timing_of_a_stereo_pair() {
    let objects = vec![
        sphere("ball", 0.03, [-0.32, 0.08]),
        Object {
            name: "box".into(),
            shape: Shape::Superquadric {
                size: [0.04, 0.03, 0.05],
                exponents: [0.2, 0.2],
            },
            position: [-0.38, -0.06],
            yaw_deg: 25.0,
            texture: Texture::Printed {
                color: [0.9, 0.9, 0.85],
                ink: [0.7, 0.1, 0.1],
                cell: 0.01,
            },
        },
        Object {
            name: "can".into(),
            shape: Shape::Superquadric {
                size: [0.033, 0.033, 0.05],
                exponents: [0.3, 1.0],
            },
            position: [-0.42, 0.12],
            texture: Texture::Fabric {
                color: [0.3, 0.5, 0.8],
                thread: 0.003,
            },
            ..Object::default()
        },
        Object {
            name: "tennis_ball".into(),
            shape: Shape::Mesh {
                file: graspa_object("tennis_ball"),
                scale: 1.0,
            },
            position: [-0.30, -0.12],
            texture: Texture::Plain {
                color: [0.8, 0.9, 0.2],
            },
            ..Object::default()
        },
        Object {
            name: "mustard_bottle".into(),
            shape: Shape::Mesh {
                file: graspa_object("mustard_bottle"),
                scale: 1.0,
            },
            position: [-0.45, -0.02],
            yaw_deg: -40.0,
            ..Object::default()
        },
    ];
    let scene = Scene {
        objects,
        ..Scene::default()
    };
    let world = World::new(scene, Path::new("/")).unwrap();
    let _ = render_stereo(&world, 0).unwrap();
    let runs = 5;
    let start = Instant::now();
    for k in 0..runs {
        let f = render_stereo(&world, k).unwrap();
        assert!(
            (1..=5).all(|l| f.left.labels.contains(&l)),
            "all objects in view"
        );
    }
    let per = start.elapsed().as_secs_f64() / runs as f64;
    println!(
        "320x240 stereo pair, 5 objects (2 YCB meshes), shadows on, {} threads: {:.3} s",
        rayon::current_num_threads(),
        per
    );
}
