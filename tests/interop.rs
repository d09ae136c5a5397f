//! Real data in, standard formats out: ProcTHOR houses imported and run, closed doors, bad
//! house files (docs/SCENES.md §3).

use std::path::{Path, PathBuf};
use std::process::Command;

use ferret::runner::{RunOptions, run_suite};
use ferret::scenes::import::{AssetDatabase, import_procthor, import_procthor_checked};
use ferret::scenes::model::OpeningKind;
use ferret::scenes::solid::CompileOptions;
use ferret::scenes::{Category, SceneGeometry};
use ferret::suite::{SceneSource, StrategySpec, Suite};
use glam::Vec3;
use serde_json::Value;

fn ferret() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ferret"))
}

fn house(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes/assets/procthor/houses")
        .join(format!("{name}.json"))
}

fn house_json(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(house(name)).unwrap()).unwrap()
}

/// Writes `value` as `dir/name.json`.
fn write_house(dir: &Path, name: &str, value: &Value) -> PathBuf {
    let p = dir.join(format!("{name}.json"));
    std::fs::write(&p, serde_json::to_string(value).unwrap()).unwrap();
    p
}

/// Runs `ferret scenes import procthor HOUSE --out OUT` and returns (success, stderr).
fn import_cli(house: &Path, out: &Path) -> (bool, String) {
    let o = ferret()
        .args(["scenes", "import", "procthor"])
        .arg(house)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The stderr lines that are errors.
fn error_lines(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.starts_with("error")).collect()
}

#[test]
fn shipped_procthor_houses_import_and_the_oracle_reaches_every_goal() {
    let mut suite = Suite::load(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config/suites/procthor.ron")
            .to_str()
            .unwrap(),
    )
    .unwrap();
    suite.strategies = vec![StrategySpec {
        name: "oracle".into(),
        label: None,
        params: ron::Value::Unit,
    }];
    let dir = tempfile::tempdir().unwrap();
    let report = run_suite(&suite, dir.path(), &RunOptions::default(), |_| {}).unwrap();
    let text = std::fs::read_to_string(dir.path().join("episodes.jsonl")).unwrap();
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // Four houses, three episodes each, every one a success.
    assert_eq!(lines.len(), 12, "{report:?}");
    let mut scenes: Vec<&str> = lines
        .iter()
        .map(|l| l["scene_id"].as_str().unwrap())
        .collect();
    scenes.sort();
    scenes.dedup();
    assert_eq!(scenes.len(), 4);
    for l in &lines {
        assert_eq!(l["success"], 1.0, "{l}");
    }
}

#[test]
fn procthor_objects_keep_their_type_size_and_turn() {
    let h = import_procthor(
        &house("procthor_houses_20_house_0"),
        AssetDatabase::shipped(),
    )
    .unwrap();
    let by_source = |id: &str| {
        h.scene
            .objects
            .iter()
            .find(|o| o.source_id.as_deref() == Some(id))
            .unwrap_or_else(|| panic!("{id} not imported"))
    };
    // Dresser_315_1: 1.613 × 0.970 × 0.594 m at yaw 270°, standing on the floor.
    let dresser = by_source("Dresser|4|0");
    assert_eq!(dresser.category, Category::ChestOfDrawers);
    assert!((dresser.bounds.half_extents - Vec3::new(0.8065, 0.4849, 0.2970)).length() < 1e-3);
    assert!((dresser.bounds.yaw - 270f32.to_radians()).abs() < 1e-4);
    assert!((dresser.bounds.y_range().0).abs() < 1e-3);
    // Its front (local +Z) faces into the room, away from the wall at x = 6.164.
    assert!(dresser.bounds.local_to_world(Vec3::Z).x < dresser.bounds.centre.x);
    // Children on receptacles come along; unknown types keep their name.
    let book = by_source("Book|4|0");
    assert_eq!(book.category, Category::Book);
    let dog_bed = by_source("DogBed|4|1");
    assert_eq!(dog_bed.category, Category::Other);
    assert_eq!(dog_bed.source_type.as_deref(), Some("DogBed"));
    assert_eq!(by_source("Houseplant_6|4|3|0").category, Category::Plant);
    // A bat laid down (x = 270°) is a quarter turn: its 0.96 m length lies along the floor.
    let bat = by_source("BaseballBat|4|4");
    assert!(bat.bounds.half_extents.y < 0.05, "{:?}", bat.bounds);
    // Walls drawn once per side are one slab; open connections (`empty`) none.
    let lines: std::collections::HashSet<_> = h
        .scene
        .walls
        .iter()
        .map(|w| {
            let (a, b) = (w.start.min(w.end), w.start.max(w.end));
            (
                (a * 100.0).round().to_array().map(|v| v as i64),
                (b * 100.0).round().to_array().map(|v| v as i64),
            )
        })
        .collect();
    assert_eq!(lines.len(), h.scene.walls.len());
    assert!(
        !lines.contains(&([616, 616], [822, 616])),
        "an empty wall became a slab"
    );
}

#[test]
fn a_turned_object_is_left_out_with_a_warning_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("h2.ron");
    let (ok, err) = import_cli(&house("procthor_houses_20_house_2"), &out);
    assert!(ok, "{err}");
    assert!(
        err.lines().any(|l| l.starts_with("warning")
            && l.contains("BaseballBat|4|1")
            && l.contains("not only about +Y")),
        "{err}"
    );
    let scene = ferret::scenes::load_scene(&out).unwrap();
    assert!(
        scene
            .objects
            .iter()
            .all(|o| o.source_id.as_deref() != Some("BaseballBat|4|1"))
    );
}

#[test]
fn a_closed_door_is_solid_and_an_open_one_passable() {
    let dir = tempfile::tempdir().unwrap();
    let mut json = house_json("procthor_houses_20_house_0");
    // door|4|6 joins the bedroom and the kitchen through the wall x = 6.164, z 4.11–6.16.
    assert_eq!(json["doors"][1]["id"], "door|4|6");
    let open = write_house(dir.path(), "open", &json);
    json["doors"][1]["openness"] = 0.into();
    let closed = write_house(dir.path(), "closed", &json);
    let cell_in_doorway = |path: &Path| {
        let h =
            import_procthor_checked(path, AssetDatabase::shipped(), Default::default()).unwrap();
        let wall = h
            .scene
            .walls
            .iter()
            .find(|w| {
                w.start.x.min(w.end.x) > 6.1 && w.start.x.max(w.end.x) < 6.2 && w.length_m() < 2.1
            })
            .expect("the wall of door|4|6");
        let door = wall.openings[0];
        let centre = wall.start + wall.direction() * (door.offset + 0.5 * door.width);
        let g = SceneGeometry::build_for_validation(
            &h.scene,
            CompileOptions::default(),
            Default::default(),
        );
        (
            door.kind,
            g.nav.is_navigable(Vec3::new(centre.x, 0.0, centre.y)),
        )
    };
    assert_eq!(cell_in_doorway(&open), (OpeningKind::Doorway, true));
    assert_eq!(cell_in_doorway(&closed), (OpeningKind::ClosedDoor, false));
}

#[test]
fn an_unknown_asset_id_is_one_error_line_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let mut json = house_json("procthor_houses_20_house_1");
    json["objects"][1]["children"][0]["assetId"] = "No_Such_Asset_7".into();
    let bad = write_house(dir.path(), "unknown_asset", &json);
    let out = dir.path().join("out.ron");
    let (ok, err) = import_cli(&bad, &out);
    assert!(!ok);
    let errors = error_lines(&err);
    assert_eq!(errors.len(), 1, "{err}");
    assert!(
        errors[0].contains("unknown_asset.json: objects[1].children[0].assetId"),
        "{err}"
    );
    assert!(errors[0].contains("No_Such_Asset_7"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_broken_house_json_is_one_error_line_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(house("procthor_klbr_house_0")).unwrap();
    let broken = dir.path().join("broken.json");
    std::fs::write(&broken, &text[..text.len() / 2]).unwrap();
    let wrong_type = dir.path().join("wrong_type.json");
    std::fs::write(
        &wrong_type,
        text.replacen("\"roomType\": \"Bedroom\"", "\"roomType\": 3", 1),
    )
    .unwrap();
    for (path, expect) in [(&broken, "line"), (&wrong_type, "rooms[0].roomType")] {
        let out = dir.path().join("out.ron");
        let (ok, err) = import_cli(path, &out);
        assert!(!ok);
        let errors = error_lines(&err);
        assert_eq!(errors.len(), 1, "{err}");
        assert!(errors[0].contains(expect), "{err}");
        assert!(!out.exists());
    }
}

#[test]
fn an_open_exterior_is_refused_naming_the_house_and_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let mut open_door = house_json("procthor_houses_20_house_0");
    assert!(
        open_door["doors"][2]["wall1"]
            .as_str()
            .unwrap()
            .contains("exterior")
    );
    open_door["doors"][2]["openness"] = 1.into();
    let mut no_wall = house_json("procthor_houses_20_house_0");
    let walls = no_wall["walls"].as_array_mut().unwrap();
    // Both sides of the exterior line z = 0 along the bathroom (room 5): x 0–2.055.
    walls.retain(|w| {
        let p = &w["polygon"];
        let (z0, z1) = (p[0]["z"].as_f64().unwrap(), p[1]["z"].as_f64().unwrap());
        let (x0, x1) = (p[0]["x"].as_f64().unwrap(), p[1]["x"].as_f64().unwrap());
        !(z0 == 0.0 && z1 == 0.0 && x0.max(x1) < 2.1)
    });
    for (name, json, reason) in [
        ("open_door", &open_door, "open exterior"),
        ("no_wall", &no_wall, "has no wall"),
    ] {
        let path = write_house(dir.path(), name, json);
        let e = import_procthor(&path, AssetDatabase::shipped())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("{name}.json")) && e.contains(reason),
            "{e}"
        );
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

#[test]
fn a_suite_goes_on_past_a_house_that_cannot_be_used() {
    let dir = tempfile::tempdir().unwrap();
    let mut json = house_json("procthor_klbr_house_0");
    // Without its chairs the house has no goal object.
    json["objects"]
        .as_array_mut()
        .unwrap()
        .retain(|o| !o["assetId"].as_str().unwrap().starts_with("Chair"));
    write_house(dir.path(), "no_goal", &json);
    write_house(dir.path(), "good", &house_json("procthor_klbr_house_0"));
    let mut suite = Suite::load("smoke").unwrap();
    suite.base_dir = dir.path().to_owned();
    suite.scenes = SceneSource::ProcThor(vec!["*.json".into(), "missing/*.json".into()]);
    let (scenes, problems) = ferret::episodes::suite_scenes(&suite);
    assert_eq!(scenes.len(), 1);
    assert_eq!(scenes[0].scene().id, "good");
    assert_eq!(problems.len(), 2, "{problems:?}");
    assert!(
        problems
            .iter()
            .any(|p| p.contains("no_goal.json") && p.contains("goal")),
        "{problems:?}"
    );
    assert!(
        problems
            .iter()
            .any(|p| p.contains("missing/*.json") && p.contains("matches no file"))
    );
}

#[test]
fn habitat_round_trip_gives_the_same_episodes_and_the_same_results() {
    use ferret::habitat::EpisodeSource;
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("dataset");
    let o = ferret()
        .args(["episodes", "generate", "smoke", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sampled = Suite::load("smoke").unwrap();
    let mut read = sampled.clone();
    read.base_dir = dir.path().to_owned();
    read.episodes = EpisodeSource::Habitat {
        dir: "dataset".into(),
        split: "smoke".into(),
    };
    let a = ferret::episodes::prepare(&sampled);
    let b = ferret::episodes::prepare(&read);
    assert!(b.problems.is_empty(), "{:?}", b.problems);
    assert_eq!(a.episodes.len(), b.episodes.len());
    for (x, y) in a.episodes.iter().zip(&b.episodes) {
        assert_eq!(x.key, y.key);
        assert_eq!(x.category, y.category);
        assert_eq!(x.start_position, y.start_position);
        assert_eq!(x.start_yaw, y.start_yaw, "{:?}", x.key);
        assert_eq!(x.info_geodesic_m, y.info_geodesic_m);
    }
    let check = b.habitat.clone().unwrap();
    assert_eq!(
        (check.read, check.used, check.goals_agree),
        (4, 4, 4),
        "{check:?}"
    );
    assert!(check.file_view_points > 100);
    assert_eq!(check.view_point_agreement(), 1.0, "{}", check.summary());
    assert_eq!(check.geodesic_max_abs_diff_m, 0.0);
    // The same results, line for line.
    let lines = |suite: &Suite, name: &str| {
        let out = dir.path().join(name);
        run_suite(suite, &out, &RunOptions::default(), |_| {}).unwrap();
        let mut l: Vec<String> = std::fs::read_to_string(out.join("episodes.jsonl"))
            .unwrap()
            .lines()
            .map(String::from)
            .collect();
        l.sort();
        l
    };
    assert_eq!(lines(&sampled, "sampled"), lines(&read, "read"));
    // Episodes of a scene the suite does not load are reported and skipped.
    let mut fewer = read.clone();
    fewer.scenes = SceneSource::Generated { count: 1, seed: 7 };
    let c = ferret::episodes::prepare(&fewer);
    let check = c.habitat.unwrap();
    assert_eq!((check.read, check.used, check.missing_scene), (4, 2, 2));
    assert!(
        c.problems
            .iter()
            .any(|p| p.contains("house-s7-00001") && p.contains("2 episodes skipped")),
        "{:?}",
        c.problems
    );
}

#[test]
fn a_scene_exports_as_glb_with_one_named_node_per_instance() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("house.glb");
    let o = ferret()
        .args(["scenes", "export", "two_room_apartment", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&out).unwrap();
    let glb = gltf::Gltf::from_slice(&bytes).expect("a valid GLB");
    let scene = ferret::scenes::assets::hand_made("two_room_apartment")
        .unwrap()
        .unwrap();
    let boxes = ferret::scenes::solid::solid_boxes(&scene, CompileOptions::default());
    let ids: std::collections::BTreeSet<u32> = boxes.iter().map(|b| b.id.0).collect();
    let nodes: Vec<_> = glb.nodes().collect();
    assert_eq!(nodes.len(), ids.len());
    for o in &scene.objects {
        assert!(
            nodes.iter().any(|n| n.name() == Some(o.name().as_str())),
            "{}",
            o.name()
        );
    }
    // Every box is 12 triangles; the vertices span the scene's bounds in metres, +Y up.
    let blob = glb.blob.as_deref().unwrap();
    let (mut triangles, mut lo, mut hi) = (0, Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for mesh in glb.meshes() {
        for p in mesh.primitives() {
            let reader = p.reader(|_| Some(blob));
            triangles += reader.read_indices().unwrap().into_u32().count() / 3;
            for v in reader.read_positions().unwrap() {
                lo = lo.min(Vec3::from(v));
                hi = hi.max(Vec3::from(v));
            }
            let colour = p.material().pbr_metallic_roughness().base_color_factor();
            assert!(colour[..3].iter().all(|c| (0.0..=1.0).contains(c)));
        }
    }
    assert_eq!(triangles, 12 * boxes.len());
    let (slo, shi) = scene.bounds_xz();
    assert!(
        (lo.x - slo.x).abs() < 0.06 && (hi.z - shi.y).abs() < 0.06,
        "{lo} {hi}"
    );
    assert!(lo.y < 0.0 && hi.y > 2.0);
}

/// SR and SPL (percent) of an `episodes.jsonl`.
fn sr_spl(path: &Path) -> (f64, f64, usize) {
    let lines: Vec<Value> = std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let n = lines.len() as f64;
    let mean = |k: &str| 100.0 * lines.iter().map(|l| l[k].as_f64().unwrap()).sum::<f64>() / n;
    (mean("success"), mean("spl"), lines.len())
}

#[test]
fn generated_houses_exported_and_read_back_as_meshes_take_the_same_episodes_and_results() {
    use ferret::habitat::EpisodeSource;
    use ferret::scenes::mesh::MeshSource;
    let dir = tempfile::tempdir().unwrap();
    let mut boxes = Suite::load("smoke").unwrap();
    boxes.scenes = SceneSource::Generated { count: 3, seed: 11 };
    boxes.episodes_per_scene = 4;
    boxes.strategies = vec![StrategySpec {
        name: "oracle".into(),
        label: None,
        params: ron::Value::Unit,
    }];
    boxes.base_dir = dir.path().to_owned();
    // The box scenes' episodes in Habitat's layout, and each scene as `<scene id>.glb`.
    let prepared = ferret::episodes::prepare(&boxes);
    assert!(prepared.problems.is_empty(), "{:?}", prepared.problems);
    ferret::episodes::write_habitat_dataset(&boxes, &prepared, &dir.path().join("dataset"))
        .unwrap();
    let mut meshes = Vec::new();
    for l in &prepared.library.scenes {
        let file = format!("{}.glb", l.scene.id);
        ferret::scenes::export::write_glb(&l.scene, &dir.path().join(&file)).unwrap();
        meshes.push(MeshSource::new(file));
    }
    let mut mesh = boxes.clone();
    mesh.scenes = SceneSource::Mesh(meshes);
    mesh.episodes = EpisodeSource::Habitat {
        dir: "dataset".into(),
        split: "smoke".into(),
    };
    let read = ferret::episodes::prepare(&mesh);
    assert!(read.problems.is_empty(), "{:?}", read.problems);
    let check = read.habitat.clone().unwrap();
    assert_eq!((check.read, check.used), (12, 12), "{}", check.summary());
    assert_eq!(check.goals_agree, 12, "{}", check.summary());
    assert!(check.view_point_agreement() >= 0.99, "{}", check.summary());
    assert!(check.geodesic_max_abs_diff_m < 0.05, "{}", check.summary());
    // Objects and rooms come back with their records.
    for (a, b) in prepared.library.scenes.iter().zip(&read.library.scenes) {
        assert_eq!(a.scene.objects, b.scene.objects);
        assert_eq!(a.scene.rooms, b.scene.rooms);
    }
    // The oracle on the same episodes: SR and SPL within 1 point.
    let run = |suite: &Suite, name: &str| {
        let out = dir.path().join(name);
        run_suite(suite, &out, &RunOptions::default(), |_| {}).unwrap();
        sr_spl(&out.join("episodes.jsonl"))
    };
    let (sr_a, spl_a, n_a) = run(&boxes, "boxes");
    let (sr_b, spl_b, n_b) = run(&mesh, "mesh");
    assert_eq!((n_a, n_b), (12, 12));
    eprintln!(
        "{}; oracle boxes SR {sr_a:.2} SPL {spl_a:.2}, meshes SR {sr_b:.2} SPL {spl_b:.2}",
        check.summary()
    );
    assert!(sr_a >= 90.0, "the oracle succeeds on box scenes: {sr_a}");
    assert!(
        (sr_a - sr_b).abs() <= 1.0 && (spl_a - spl_b).abs() <= 1.0,
        "boxes SR {sr_a:.2} SPL {spl_a:.2}, meshes SR {sr_b:.2} SPL {spl_b:.2}"
    );
    // Mesh scenes sample episodes of their own too.
    let mut own = mesh.clone();
    own.episodes = EpisodeSource::Sampled;
    let sampled = ferret::episodes::prepare(&own);
    assert_eq!(sampled.episodes.len(), 12, "{:?}", sampled.problems);
}

#[test]
fn a_run_past_a_broken_glb_goes_on_and_a_run_of_only_broken_ones_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = ferret::scenes::generate_house(&Default::default(), 11, 0)
        .unwrap()
        .scene;
    ferret::scenes::export::write_glb(&good, &dir.path().join("good.glb")).unwrap();
    let bytes = std::fs::read(dir.path().join("good.glb")).unwrap();
    std::fs::write(dir.path().join("cut.glb"), &bytes[..bytes.len() / 3]).unwrap();
    let suite = |entries: &str| {
        let text = format!(
            "(name: \"m\", seed: 1, scenes: Mesh([{entries}]), episodes_per_scene: 1, strategies: [(name: \"oracle\")], task: (step_limit: 60), sensor: \"fast\", max_live_episodes: 4)"
        );
        let p = dir.path().join("m.ron");
        std::fs::write(&p, text).unwrap();
        p
    };
    let out = dir.path().join("run");
    let o = ferret()
        .arg("run")
        .arg(suite("(glb: \"cut.glb\"), (glb: \"good.glb\")"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("cut.glb: not a readable glTF file"),
        "{stderr}"
    );
    let lines = std::fs::read_to_string(out.join("episodes.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 1);
    let only_bad = dir.path().join("run2");
    let o = ferret()
        .arg("run")
        .arg(suite("(glb: \"cut.glb\")"))
        .arg("--out")
        .arg(&only_bad)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        error_lines(&stderr)
            .iter()
            .any(|l| l.contains("cut.glb: not a readable glTF file")),
        "{stderr}"
    );
    assert!(!only_bad.join("episodes.jsonl").exists());
}
