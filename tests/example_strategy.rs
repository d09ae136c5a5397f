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
