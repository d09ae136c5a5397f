//! The outside-plugin example (`examples/custom_strategy.rs`) is built and run here.

#[path = "../examples/custom_strategy.rs"]
mod custom_strategy;

#[test]
fn the_wall_follower_plugin_registers_and_runs_in_a_suite() {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let report = custom_strategy::run_example(dir.path()).unwrap();
    assert!(report.table.contains("wall_follower"), "{}", report.table);
    let text = std::fs::read_to_string(dir.path().join("episodes.jsonl")).unwrap();
    let mine: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|v: &serde_json::Value| v["strategy"] == "wall_follower")
        .collect();
    assert_eq!(mine.len(), 4);
    // It moves: every episode covers ground, and it reads depth to turn before walls.
    assert!(
        mine.iter()
            .all(|v| v["path_length"].as_f64().unwrap() > 2.0)
    );
}

#[path = "../examples/verified_frontier.rs"]
mod verified_frontier;

#[test]
fn the_kit_built_frontier_plugin_verifies_before_it_stops() {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("verified.ron");
    std::fs::write(
        &path,
        r#"(
  name: "verified",
  seed: 3,
  scenes: HandMade(["two_room_apartment"]),
  episodes_per_scene: 3,
  categories: [sofa, bed],
  strategies: [(name: "verified_frontier", params: (detector: "ground_truth"))],
  task: (step_limit: 300),
  sensor: "fast",
  max_live_episodes: 3,
)"#,
    )
    .unwrap();
    let suite = ferret::suite::Suite::load(path.to_str().unwrap()).unwrap();
    verified_frontier::run_example(&suite, &dir.path().join("out")).unwrap();
    let text = std::fs::read_to_string(dir.path().join("out/episodes.jsonl")).unwrap();
    let rs: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rs.len(), 3);
    // Exact detections in a two-room flat: it finds the target, asks, and STOPs on a "yes".
    for r in &rs {
        assert!(
            r["stop_called"] == true && r["vlm_calls"].as_u64().unwrap() >= 1,
            "{r}"
        );
    }
    assert!(
        rs.iter().filter(|r| r["success"] == 1.0).count() >= 2,
        "{rs:?}"
    );
}
