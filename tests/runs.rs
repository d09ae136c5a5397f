//! Runs end to end through the CLI and the library: determinism, resume, bad input,
//! the Habitat dataset, the navigability map, and the oracle check on the default suite.

use std::io::Read;
use std::path::Path;
use std::process::Command;

use ferret::components::episode::EpisodeResult;
use ferret::runner::{RunOptions, run_suite};
use ferret::suite::Suite;

fn ferret() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ferret"))
}

fn sorted_lines(path: &Path) -> Vec<String> {
    let mut lines: Vec<String> = std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    lines.sort();
    lines
}

fn results(path: &Path) -> Vec<EpisodeResult> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn same_suite_and_seed_give_identical_results_whatever_the_batch_or_threads() {
    let dir = tempfile::tempdir().unwrap();
    let mut outputs = Vec::new();
    for (parallel, threads) in [("1", "1"), ("64", "2"), ("3", "2")] {
        let out = dir.path().join(format!("p{parallel}t{threads}"));
        let status = ferret()
            .args([
                "run",
                "smoke",
                "--strategies",
                "oracle,random,fbe",
                "--parallel",
                parallel,
                "--threads",
                threads,
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        outputs.push(sorted_lines(&out.join("episodes.jsonl")));
    }
    assert_eq!(outputs[0].len(), 12, "4 episodes × oracle, random, fbe");
    assert_eq!(outputs[0], outputs[1]);
    assert_eq!(outputs[0], outputs[2]);
}

#[test]
fn a_rerun_resumes_and_a_torn_line_is_not_lost_work() {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let suite = Suite::load("smoke").unwrap();
    let full = dir.path().join("full");
    run_suite(&suite, &full, &RunOptions::default(), |_| {}).unwrap();
    let reference = sorted_lines(&full.join("episodes.jsonl"));

    // A run killed after three episodes, in the middle of writing the fourth.
    let part = dir.path().join("part");
    std::fs::create_dir_all(&part).unwrap();
    let text = std::fs::read_to_string(full.join("episodes.jsonl")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let torn = format!(
        "{}\n{}\n{}\n{}",
        lines[0],
        lines[1],
        lines[2],
        &lines[3][..lines[3].len() / 2]
    );
    std::fs::write(part.join("episodes.jsonl"), torn).unwrap();
    // The killed run left its suite's hash and its lock (its process is gone).
    std::fs::copy(full.join("suite.hash"), part.join("suite.hash")).unwrap();
    std::fs::write(part.join("run.lock"), "4194303").unwrap();
    let report = run_suite(&suite, &part, &RunOptions::default(), |_| {}).unwrap();
    assert!(
        !part.join("run.lock").exists(),
        "the lock goes with the run"
    );
    assert_eq!(report.resumed, 3, "three complete lines were kept");
    assert_eq!(report.finished_now, 5, "only the missing episodes ran");
    assert_eq!(sorted_lines(&part.join("episodes.jsonl")), reference);
    // Nothing left to do on a third run.
    let again = run_suite(&suite, &part, &RunOptions::default(), |_| {}).unwrap();
    assert_eq!(again.finished_now, 0);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(part.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["episodes"], 8);
    assert!(
        summary["strategies"]["oracle"]["sr"]["mean"]
            .as_f64()
            .unwrap()
            > 0.99
    );
}

#[test]
fn a_results_folder_belongs_to_one_suite_and_one_run_at_a_time() {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let suite = Suite::load("smoke").unwrap();
    run_suite(&suite, &out, &RunOptions::default(), |_| {}).unwrap();
    // Another seed, or another strategy selection, is another suite: refused, saying what to do.
    let mut other = suite.clone();
    other.seed = 8;
    let e = run_suite(&other, &out, &RunOptions::default(), |_| {}).unwrap_err();
    assert!(format!("{e:#}").contains("another suite"), "{e:#}");
    let mut fewer = suite.clone();
    fewer.strategies.truncate(1);
    assert!(run_suite(&fewer, &out, &RunOptions::default(), |_| {}).is_err());
    // A live run's lock (this process) stops a second writer.
    std::fs::write(out.join("run.lock"), std::process::id().to_string()).unwrap();
    let e = run_suite(&suite, &out, &RunOptions::default(), |_| {}).unwrap_err();
    assert!(format!("{e:#}").contains("another run"), "{e:#}");
    std::fs::remove_file(out.join("run.lock")).unwrap();
    // Lines written twice (two runs at once, before the lock) are dropped on resume.
    let path = out.join("episodes.jsonl");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, format!("{text}{text}")).unwrap();
    let again = run_suite(&suite, &out, &RunOptions::default(), |_| {}).unwrap();
    assert_eq!((again.resumed, again.finished_now), (8, 0));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
}

#[test]
fn unknown_strategies_and_broken_suites_are_one_line_errors_with_exit_code_2() {
    let out = ferret()
        .args(["run", "smoke", "--strategies", "oracle,teleporter"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("teleporter")
            && err.contains(
                "known: chain_of_search, external, fbe, fbe_verify, hule_nav, l3mvn, oracle, peanut, peanut_llm, random, stubborn, topv_nav, vlfm"
            ),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("bad.ron");
    std::fs::write(&suite, "(\n  name: \"bad\",\n  seed: \"zero\",\n)").unwrap();
    let out = ferret().args(["run"]).arg(&suite).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.ron:3:") && err.contains("seed"), "{err}");
}

#[test]
fn a_typo_in_a_strategy_parameter_is_rejected_at_load_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("typo.ron");
    let text = r#"(
  name: "typo",
  seed: 7,
  scenes: Generated(count: 2, seed: 7),
  episodes_per_scene: 2,
  strategies: [
    (name: "fbe", params: (detector: "ground_truth")),
    (name: "chain_of_search", label: Some("cos/typo"),
      params: (rdv: false, fusion: "sem_times_cots")),
  ],
  task: (step_limit: 20),
  sensor: "fast",
  max_live_episodes: 8,
)"#;
    std::fs::write(&suite, text).unwrap();
    let out_dir = dir.path().join("out");
    let out = ferret()
        .args(["run"])
        .arg(&suite)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("typo.ron:9:")
            && err.contains("strategies[1].params.fusion")
            && err.contains("unknown variant `sem_times_cots`")
            && err.contains("sem_times_cost"),
        "{err}"
    );
    // Rejected before anything ran.
    assert!(!out_dir.join("episodes.jsonl").exists());

    // A suite built in code (no file to point into) names the strategy and the field.
    let registry = ferret::runner::builtin_registry();
    let mut loaded = Suite::load("smoke").unwrap();
    loaded.check_strategies(&registry).unwrap();
    loaded.strategies = vec![ferret::suite::StrategySpec {
        name: "stubborn".into(),
        label: None,
        params: ron::from_str("(identification: \"max_confidense\")").unwrap(),
    }];
    let err = loaded.check_strategies(&registry).unwrap_err().to_string();
    assert!(
        err.contains(
            "strategies[0] (stubborn): params.identification: unknown variant `max_confidense`"
        ),
        "{err}"
    );
}

#[test]
fn bad_vlm_profiles_and_backends_are_one_line_errors_naming_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("vlm.ron");
    std::fs::write(&profile, "(\n  backend: \"openai\",\n  timeout: 3.0,\n)").unwrap();
    let out = ferret()
        .args(["run", "smoke", "--strategies", "oracle", "--vlm"])
        .arg(&profile)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("vlm.ron:3:") && err.contains("timeout"),
        "{err}"
    );
    let out = ferret()
        .args(["run", "smoke", "--strategies", "oracle", "--vlm", "gemini"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--vlm gemini"));
    std::fs::write(
        &profile,
        "(backend: \"openai\", base_url: \"localhost:8000\")",
    )
    .unwrap();
    let out = ferret()
        .args(["run", "smoke", "--strategies", "oracle", "--vlm"])
        .arg(&profile)
        .args(["--vlm-base-url", "ftp://nowhere"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("ftp://nowhere"));
}

#[test]
fn the_object_distance_rule_is_selectable_and_recorded() {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let mut suite = Suite::load("smoke").unwrap();
    suite.task.success = ferret::components::episode::SuccessRule::ObjectDistance { radius: 1.0 };
    suite.strategies.retain(|s| s.name == "oracle");
    run_suite(&suite, dir.path(), &RunOptions::default(), |_| {}).unwrap();
    let rs = results(&dir.path().join("episodes.jsonl"));
    assert!(rs.iter().all(|r| r.success_rule == "object_distance_1"
        && r.success == 1.0
        && r.distance_to_object <= 1.0));
}

#[test]
fn episodes_generate_writes_a_habitat_objectnav_v1_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let out = ferret()
        .args(["episodes", "generate", "smoke", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let gunzip = |p: &Path| -> serde_json::Value {
        let mut s = String::new();
        flate2::read::GzDecoder::new(std::fs::File::open(p).unwrap())
            .read_to_string(&mut s)
            .unwrap();
        serde_json::from_str(&s).unwrap()
    };
    let split = gunzip(&dir.path().join("smoke.json.gz"));
    assert_eq!(split["episodes"], serde_json::json!([]));
    assert_eq!(split["category_to_task_category_id"]["tv_monitor"], 4);
    let contents: Vec<_> = std::fs::read_dir(dir.path().join("content"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(contents.len(), 2);
    let mut total = 0;
    for c in contents {
        let content = gunzip(&c);
        for e in content["episodes"].as_array().unwrap() {
            total += 1;
            let scene_id = e["scene_id"].as_str().unwrap();
            assert!(
                dir.path().join(scene_id).exists(),
                "{scene_id} resolves against the dataset root"
            );
            let base = Path::new(scene_id).file_name().unwrap().to_str().unwrap();
            let key = format!("{base}_{}", e["object_category"].as_str().unwrap());
            let goals = content["goals_by_category"][&key]
                .as_array()
                .unwrap_or_else(|| panic!("no {key}"));
            assert!(!goals.is_empty());
            let vp = &goals[0]["view_points"][0];
            assert_eq!(vp["agent_state"]["position"].as_array().unwrap().len(), 3);
            assert_eq!(vp["agent_state"]["rotation"].as_array().unwrap().len(), 4);
            let d = e["info"]["geodesic_distance"].as_f64().unwrap();
            let euclid = e["info"]["euclidean_distance"].as_f64().unwrap();
            assert!(
                (1.0..=30.0).contains(&d) && d / euclid >= 1.05 - 1e-6,
                "{d} {euclid}"
            );
            let q = e["start_rotation"].as_array().unwrap();
            assert!(q[0].as_f64().unwrap() == 0.0 && q[2].as_f64().unwrap() == 0.0);
        }
    }
    assert_eq!(total, 4);
}

#[test]
fn navmap_has_one_pixel_per_cell_and_a_sidecar() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("nav.png");
    let out = ferret()
        .args(["scenes", "navmap", "two_room_apartment", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(png.with_extension("json")).unwrap())
            .unwrap();
    let img = image::open(&png).unwrap().to_luma8();
    assert_eq!(img.width() as u64, side["width_cells"].as_u64().unwrap());
    assert_eq!(img.height() as u64, side["depth_cells"].as_u64().unwrap());
    assert_eq!(side["cell_m"].as_f64().unwrap(), 0.05f32 as f64);
    // The doorway cell at (4.0, 2.0) is white: navigable.
    let (ox, oz) = (
        side["origin_xz_m"][0].as_f64().unwrap(),
        side["origin_xz_m"][1].as_f64().unwrap(),
    );
    let (i, j) = (((4.0 - ox) / 0.05) as u32, ((2.0 - oz) / 0.05) as u32);
    assert_eq!(img.get_pixel(i, j).0[0], 255);
    let white = img.pixels().filter(|p| p.0[0] == 255).count() as f64 * 0.0025;
    assert!(
        (white - side["navigable_m2"].as_f64().unwrap()).abs() < 1e-3,
        "{white} m² white"
    );
    assert!(side["largest_component_m2"].as_f64().unwrap() > 0.8 * white);
}

#[test]
fn oracle_and_random_on_the_default_suite_bound_the_chain() {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let mut suite = Suite::load("default").unwrap();
    // The bounds concern oracle and random; the map-based strategies are checked elsewhere.
    suite
        .strategies
        .retain(|s| s.name == "oracle" || s.name == "random");
    run_suite(&suite, dir.path(), &RunOptions::default(), |_| {}).unwrap();
    let rs = results(&dir.path().join("episodes.jsonl"));
    let mean = |label: &str, f: fn(&EpisodeResult) -> f64| {
        let v: Vec<f64> = rs.iter().filter(|r| r.strategy == label).map(f).collect();
        // Every one of the 60 draws has a start within the sampling rules.
        assert_eq!(v.len(), 60, "{label}: {} episodes", v.len());
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (sr, spl) = (mean("oracle", |r| r.success), mean("oracle", |r| r.spl));
    assert!(sr >= 0.98 && spl >= 0.95, "oracle SR {sr} SPL {spl}");
    assert!(mean("random", |r| r.success) <= 0.03);
    // Every oracle success has SPL = d0 / max(d0, path); random never stops.
    for r in rs
        .iter()
        .filter(|r| r.strategy == "oracle" && r.success == 1.0)
    {
        let expect = r.start_geodesic_distance / r.start_geodesic_distance.max(r.path_length);
        assert!((r.spl - expect).abs() < 1e-9);
    }
    assert!(
        rs.iter()
            .filter(|r| r.strategy == "random")
            .all(|r| !r.stop_called && r.num_steps == 500)
    );
}

/// Runs `strategy` with the `ground_truth` detector on three sofa/bed episodes of the
/// two-room flat; returns the folder (kept alive), the suite and the results.
#[test]
fn a_suite_gives_the_same_results_with_the_reference_renderer() {
    let dir = tempfile::tempdir().unwrap();
    let mut outputs = Vec::new();
    for renderer in ["columns", "reference"] {
        let out = dir.path().join(renderer);
        let status = ferret()
            .args(["run", "smoke", "--strategies", "random,fbe,vlfm"])
            .args(["--renderer", renderer, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        outputs.push(sorted_lines(&out.join("episodes.jsonl")));
    }
    assert_eq!(outputs[0].len(), 12, "4 episodes × random, fbe, vlfm");
    assert_eq!(outputs[0], outputs[1]);
    let bad = ferret()
        .args(["run", "smoke", "--renderer", "gpu"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("columns"), "{err}");
}

fn two_room_ground_truth(strategy: &str) -> (tempfile::TempDir, Suite, Vec<EpisodeResult>) {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let suite_text = format!(
        r#"(
  name: "{strategy}_check",
  seed: 3,
  scenes: HandMade(["two_room_apartment"]),
  episodes_per_scene: 3,
  categories: [sofa, bed],
  strategies: [(name: "{strategy}", params: (detector: "ground_truth"))],
  task: (step_limit: 300),
  sensor: "fast",
  max_live_episodes: 3,
)"#
    );
    let path = dir.path().join(format!("{strategy}.ron"));
    std::fs::write(&path, suite_text).unwrap();
    let suite = Suite::load(path.to_str().unwrap()).unwrap();
    run_suite(
        &suite,
        &dir.path().join("out"),
        &RunOptions::default(),
        |_| {},
    )
    .unwrap();
    let rs = results(&dir.path().join("out/episodes.jsonl"));
    assert_eq!(rs.len(), 3);
    // With exact detections in a two-room flat every episode ends with a STOP next to the target.
    for r in &rs {
        assert!(r.stop_called && r.distance_to_object < 1.0, "{r:?}");
    }
    (dir, suite, rs)
}

#[test]
fn fbe_explores_its_own_map_and_stops_at_a_ground_truth_detection() {
    let (_dir, _, rs) = two_room_ground_truth("fbe");
    assert!(
        rs.iter().filter(|r| r.success == 1.0).count() >= 2,
        "{rs:?}"
    );
}

#[test]
fn vlfm_asks_a_view_score_every_step_and_stops_at_a_ground_truth_detection() {
    let (_dir, _, rs) = two_room_ground_truth("vlfm");
    for r in &rs {
        // One view score per step taken after the 12 start turns at least.
        assert!(
            r.vlm_calls >= r.num_steps.min(12) && r.vlm_calls <= r.num_steps + 1,
            "{r:?}"
        );
    }
    assert!(
        rs.iter().filter(|r| r.success == 1.0).count() >= 2,
        "{rs:?}"
    );
}

#[test]
fn chain_of_search_verifies_its_candidate_and_stops_at_a_ground_truth_detection() {
    let (_dir, _, rs) = two_room_ground_truth("chain_of_search");
    // A view score every step, plus the verifications.
    assert!(
        rs.iter()
            .all(|r| r.vlm_calls > r.num_steps.saturating_sub(2)),
        "{rs:?}"
    );
    assert!(
        rs.iter().filter(|r| r.success == 1.0).count() >= 2,
        "{rs:?}"
    );
}

#[test]
fn l3mvn_asks_relevance_once_per_label_and_stops_at_a_ground_truth_detection() {
    let (_dir, _, rs) = two_room_ground_truth("l3mvn");
    assert!(rs.iter().all(|r| r.vlm_calls == 6), "{rs:?}");
    assert!(
        rs.iter().filter(|r| r.success == 1.0).count() >= 2,
        "{rs:?}"
    );
}

#[test]
fn hule_nav_scans_verifies_and_stops_at_a_ground_truth_detection() {
    let (_dir, _, rs) = two_room_ground_truth("hule_nav");
    // The relevance table and the target's verification in every episode; the start scan's
    // direction scores where the target was not in sight at the start.
    assert!(rs.iter().all(|r| r.vlm_calls >= 2), "{rs:?}");
    assert!(
        rs.iter()
            .any(|r| r.gt_first_seen_step > Some(0) && r.vlm_calls >= 3),
        "{rs:?}"
    );
    assert!(
        rs.iter().filter(|r| r.success == 1.0).count() >= 2,
        "{rs:?}"
    );
}

#[test]
fn topv_nav_asks_its_map_questions_and_stops_at_a_ground_truth_detection() {
    let (_dir, _, rs) = two_room_ground_truth("topv_nav");
    // The relevance table, then two questions (zoom, layout) per decision while the target is
    // not yet mapped.
    assert!(rs.iter().all(|r| r.vlm_calls % 2 == 1), "{rs:?}");
    assert!(
        rs.iter().filter(|r| r.success == 1.0).count() >= 2,
        "{rs:?}"
    );
}

#[test]
fn fbe_agents_hold_object_beliefs_built_from_their_detections() {
    use ferret::components::objects::{KnownObjects, ObjectBelief};
    use rand::SeedableRng;
    ferret::runner::init_thread_pools(None);
    let suite = Suite::load("smoke").unwrap();
    let prepared = ferret::episodes::prepare(&suite);
    let mut app = ferret::runner::build_app(&suite, prepared.library.clone(), |_| {}).unwrap();
    let spawn = app
        .world()
        .resource::<ferret::components::strategy::StrategyRegistry>()
        .get("fbe")
        .unwrap();
    let e = &prepared.episodes[0];
    let mut agent = app.world_mut().spawn((
        ferret::components::episode::Episode {
            spec: e.clone(),
            strategy: "fbe".into(),
            strategy_label: "fbe".into(),
            seed: 1,
            d0_m: 1.0,
        },
        ferret::components::agent::AgentPose {
            position: e.start_position,
            yaw: e.start_yaw,
        },
    ));
    let params: ron::Value = ron::from_str("(detector: \"ground_truth\")").unwrap();
    spawn(&mut agent, &params).unwrap();
    assert!(agent.get::<KnownObjects>().is_some());
    let id = agent.id();
    drop(agent);
    // Spawned on its own it lacks the runner's episode components; give it what the schedule needs.
    app.world_mut().entity_mut(id).insert((
        ferret::components::agent::Body::default(),
        ferret::components::agent::CameraPitch(0.0),
        ferret::components::agent::NextAction(None),
        ferret::components::agent::Odometry::default(),
        ferret::components::agent::Trajectory(vec![e.start_position]),
        ferret::components::episode::Measures::default(),
        ferret::components::episode::EpisodeRng(rand_chacha::ChaCha8Rng::seed_from_u64(1)),
        ferret::components::sensors::GpsCompass::default(),
    ));
    for _ in 0..12 {
        app.world_mut()
            .get_mut::<ferret::components::agent::NextAction>(id)
            .unwrap()
            .0 = Some(ferret::components::agent::Action::TurnLeft);
        app.world_mut().run_schedule(ferret::systems::Step);
    }
    let known = app.world().get::<KnownObjects>(id).unwrap().0.clone();
    assert!(
        !known.is_empty(),
        "a full turn in a furnished house detects something"
    );
    for b in known
        .iter()
        .map(|&k| app.world().get::<ObjectBelief>(k).unwrap())
    {
        assert!(b.views >= 1 && b.max_confidence == 1.0 && !b.cells.is_empty());
    }
}

#[test]
fn stubborn_stops_at_true_objects_and_training_writes_a_model_that_loads() {
    // With the embedded classifier and exact detections, every episode STOPs at its target.
    let (dir, suite, _) = two_room_ground_truth("stubborn");
    // Training on the same suite records labelled candidates and writes a file that fits.
    let model = dir.path().join("models/nb.ron");
    let report = ferret::train::train_stubborn(&suite, &model, None).unwrap();
    let text = std::fs::read_to_string(&model).unwrap();
    let file: ferret::components::stubborn::StubbornModelFile = ron::from_str(&text).unwrap();
    assert!(!file.samples.is_empty());
    assert!(
        file.samples.iter().any(|s| s.label),
        "exact detections of the target are labelled true"
    );
    assert!(
        report.iter().all(|(c, ..)| c == "sofa" || c == "bed"),
        "{report:?}"
    );
    ferret::systems::strategies::load_classifier(Some(model.to_str().unwrap())).unwrap();
    // A model file that cannot be read is refused with its path named.
    let err =
        ferret::systems::strategies::load_classifier(Some("/nonexistent/nb.ron")).unwrap_err();
    assert!(err.contains("/nonexistent/nb.ron"), "{err}");
}

/// Poses of every agent at every step, recorded by a Measure-set system (test-only).
static POSES: std::sync::Mutex<Vec<(String, u32, glam::Vec3, f32)>> =
    std::sync::Mutex::new(Vec::new());

fn record_poses(
    agents: bevy_ecs::prelude::Query<(
        &ferret::components::episode::Episode,
        &ferret::components::agent::Odometry,
        &ferret::components::agent::AgentPose,
    )>,
) {
    let mut log = POSES.lock().unwrap();
    for (e, o, p) in &agents {
        log.push((
            format!("{} {}", e.strategy, e.spec.key.id()),
            o.steps,
            p.position,
            p.yaw,
        ));
    }
}

#[test]
fn the_value_map_strategies_start_with_a_turn_in_place() {
    use bevy_ecs::schedule::IntoScheduleConfigs;
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let mut suite = Suite::load("smoke").unwrap();
    // The start turn of each: VLFM's, CoS's and TopV-Nav's 12 turns, HuLE-Nav's six-view scan
    // (10 turns).
    let turns = [
        ("vlfm", 12),
        ("chain_of_search", 12),
        ("hule_nav", 10),
        ("topv_nav", 12),
    ];
    suite.strategies = turns
        .iter()
        .map(|t| t.0)
        .map(|name| ferret::suite::StrategySpec {
            name: name.to_string(),
            label: None,
            // The turn is what is checked: the `noisy` profile keeps the episodes' detections
            // as they were when the test was written (GroundingDINO's false targets can end
            // TopV-Nav's turn early).
            params: ron::from_str("(detector: \"noisy\")").unwrap(),
        })
        .collect();
    suite.episodes_per_scene = 1;
    run_suite(&suite, dir.path(), &RunOptions::default(), |app| {
        app.add_systems(
            ferret::systems::Step,
            record_poses.in_set(ferret::systems::StepSet::Measure),
        );
    })
    .unwrap();
    let log = POSES.lock().unwrap();
    let runs: std::collections::BTreeSet<&String> = log.iter().map(|e| &e.0).collect();
    assert_eq!(runs.len(), 2 * turns.len(), "{runs:?}");
    for strategy in runs {
        let n = turns
            .iter()
            .find(|t| strategy.starts_with(t.0))
            .map(|t| t.1)
            .unwrap();
        // Measure sees the pose after each step's action: steps 1..=n are the turn.
        let first: Vec<_> = log
            .iter()
            .filter(|(s, steps, _, _)| s == strategy && *steps >= 1 && *steps <= n)
            .collect();
        assert!(first.len() >= n as usize, "{strategy}: {}", first.len());
        let one = first.iter().find(|e| e.1 == 1).unwrap();
        let start = (one.2, one.3 - 30f32.to_radians());
        for (_, steps, p, yaw) in &first {
            assert!(
                p.distance(start.0) < 1e-6,
                "{strategy} moved during the turn"
            );
            let turned = ferret::systems::sense::wrap_angle(yaw - start.1);
            let expected = ferret::systems::sense::wrap_angle(*steps as f32 * 30f32.to_radians());
            assert!(
                ferret::systems::sense::wrap_angle(turned - expected).abs() < 1e-3,
                "{strategy} step {steps}: turned {turned}"
            );
        }
    }
}

#[test]
fn an_episode_picture_shows_the_agents_map_path_and_value_layer() {
    ferret::runner::init_thread_pools(None);
    let suite = Suite::load("smoke").unwrap();
    let id = ferret::episodes::prepare(&suite).episodes[0].key.id();
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("episode.png");
    let out = ferret()
        .args([
            "episodes",
            "render",
            "smoke",
            "--episode",
            &id,
            "--strategy",
            "fbe",
            "--out",
        ])
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&png).unwrap().to_rgb8();
    assert!(img.width() > 400 && img.height() > 300);
    // In the map panel: the trajectory's colour and the explored floor's are both drawn.
    let map_pixels = |img: &image::RgbImage| -> Vec<[u8; 3]> {
        img.enumerate_pixels()
            .filter(|(x, _, _)| *x >= ferret::replay::MAP_PANEL_X)
            .map(|(_, _, p)| p.0)
            .collect()
    };
    let map = map_pixels(&img);
    assert!(map.contains(&ferret::replay::PATH));
    assert!(map.contains(&ferret::systems::vlm::topview::FREE));
    // HuLE-Nav's direction map and TopV-Nav's marker scores are drawn as a heat map; FBE
    // keeps no value layer.
    let heat_pixels = |img: &image::RgbImage| {
        map_pixels(img)
            .into_iter()
            .filter(|p| ferret::replay::is_heat(*p))
            .count()
    };
    assert_eq!(heat_pixels(&img), 0);
    // The title says the episode, the strategy and the outcome; the text is dark ink.
    let ink = img.pixels().filter(|p| p.0.iter().all(|&v| v < 60)).count();
    assert!(ink > 500, "{ink} dark pixels");
    // Their value layers appear once they have decided; the `noisy` profile keeps TopV-Nav
    // from stopping at a GroundingDINO false target before it does.
    let noisy_suite = dir.path().join("smoke_noisy.ron");
    std::fs::write(
        &noisy_suite,
        ferret::suite::EMBEDDED_SUITES[1].1.replace(
            "(name: \"random\"),",
            "(name: \"random\"), (name: \"hule_nav\", params: (detector: \"noisy\")), (name: \"topv_nav\", params: (detector: \"noisy\")),",
        ),
    )
    .unwrap();
    for strategy in ["hule_nav", "topv_nav"] {
        let out = ferret()
            .args(["episodes", "render"])
            .arg(&noisy_suite)
            .args(["--episode", &id])
            .args(["--strategy", strategy, "--out"])
            .arg(&png)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let img = image::open(&png).unwrap().to_rgb8();
        assert!(heat_pixels(&img) > 50, "{strategy}: no value layer drawn");
    }
    let out = ferret()
        .args([
            "episodes",
            "render",
            "smoke",
            "--episode",
            "nowhere:9",
            "--strategy",
            "fbe",
            "--out",
        ])
        .arg(&png)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nowhere:9"));
}

#[test]
fn every_shipped_suite_runs_each_of_its_strategies_and_ablations() {
    ferret::runner::init_thread_pools(None);
    let mut files: Vec<_> =
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/suites"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
    files.sort();
    assert!(files.len() >= 7, "{files:?}");
    for file in files {
        let mut suite = Suite::load(file.to_str().unwrap()).unwrap();
        // One short episode per strategy entry: every variant's parameters must spawn and step.
        suite.scenes = ferret::suite::SceneSource::Generated { count: 1, seed: 5 };
        suite.episodes_per_scene = 1;
        suite.task.step_limit = 40;
        let dir = tempfile::tempdir().unwrap();
        run_suite(&suite, dir.path(), &RunOptions::default(), |_| {}).unwrap();
        let rs = results(&dir.path().join("episodes.jsonl"));
        assert_eq!(rs.len(), suite.strategies.len(), "{}", file.display());
        assert!(
            rs.iter().all(|r| r.status == "ok"),
            "{}: {rs:?}",
            file.display()
        );
    }
}
