//! PEANUT with a prediction model: a fixed prediction steers the agent to the predicted room,
//! the shipped model gives the same results whatever the thread and episode counts, and data
//! collection writes, keeps and resumes its samples.

use std::path::Path;
use std::sync::Arc;

use ferret::components::episode::EpisodeResult;
use ferret::components::strategy::StrategyRegistry;
use ferret::runner::{RunOptions, run_suite};
use ferret::suite::Suite;
use ferret::systems::strategies::peanut_input::{INPUT_SIDE, MapInput};
use ferret::systems::strategies::{Peanut, PeanutPredictor, TargetPredictor, spawn_peanut};

fn results(path: &Path) -> Vec<EpisodeResult> {
    let mut rs: Vec<EpisodeResult> = std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    rs.sort_by(|a, b| a.episode_id.cmp(&b.episode_id));
    rs
}

/// 0.9 inside one rectangle of the world (x0, z0, x1, z1), 0.01 elsewhere, for every goal.
struct RoomPrediction([f32; 4]);

impl TargetPredictor for RoomPrediction {
    fn predict(&self, input: &MapInput) -> Result<Vec<f32>, String> {
        let [x0, z0, x1, z1] = self.0;
        let plane: Vec<f32> = (0..INPUT_SIDE * INPUT_SIDE)
            .map(|p| {
                let at = input.pixel_xz(p);
                if (x0..x1).contains(&at.x) && (z0..z1).contains(&at.y) {
                    0.9
                } else {
                    0.01
                }
            })
            .collect();
        Ok(plane.repeat(6))
    }
}

fn write_suite(dir: &Path, name: &str, body: &str) -> Suite {
    let path = dir.join(format!("{name}.ron"));
    std::fs::write(&path, body).unwrap();
    Suite::load(path.to_str().unwrap()).unwrap()
}

/// Runs `peanut` on the two-room flat's plant episodes with the prediction replaced by one
/// that points at `room`.
fn run_with_prediction(dir: &Path, label: &str, room: [f32; 4]) -> Vec<EpisodeResult> {
    let suite = write_suite(
        dir,
        label,
        &format!(
            r#"(
  name: "{label}",
  seed: 11,
  scenes: HandMade(["two_room_apartment"]),
  episodes_per_scene: 4,
  categories: [plant],
  strategies: [(name: "{label}", params: (detector: "ground_truth"))],
  task: (step_limit: 300),
  sensor: "fast",
  max_live_episodes: 4,
)"#
        ),
    );
    let name = label.to_string();
    run_suite(
        &suite,
        &dir.join(label),
        &RunOptions::default(),
        move |app| {
            let mut registry = app.world_mut().resource_mut::<StrategyRegistry>();
            registry.register_params::<Peanut>(&name, move |agent, p| {
                spawn_peanut(agent, p, false)?;
                agent.insert(PeanutPredictor(Arc::new(RoomPrediction(room))));
                Ok(())
            });
        },
    )
    .unwrap();
    results(&dir.join(label).join("episodes.jsonl"))
}

#[test]
fn a_fixed_prediction_leads_to_the_predicted_room_and_the_target() {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    // The plant is in the bedroom (x 0–4), in its far corner; the living room is x 4–9.
    let right = run_with_prediction(dir.path(), "peanut_bedroom", [0.3, 0.3, 3.7, 3.7]);
    let wrong = run_with_prediction(dir.path(), "peanut_living", [4.3, 0.3, 8.7, 3.7]);
    assert_eq!((right.len(), wrong.len()), (4, 4));
    for r in &right {
        assert!(r.stop_called && r.success == 1.0, "{r:?}");
    }
    // Sent to the other room first, the same episodes take longer.
    let steps = |rs: &[EpisodeResult]| rs.iter().map(|r| r.num_steps).sum::<u32>();
    assert!(
        steps(&right) < steps(&wrong),
        "bedroom prediction {} steps, living-room prediction {} steps\n{right:?}\n{wrong:?}",
        steps(&right),
        steps(&wrong)
    );
}

#[test]
fn the_shipped_model_runs_the_same_whatever_the_threads_and_parallel_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let suite = write_suite(
        dir.path(),
        "peanut_det",
        r#"(
  name: "peanut_det",
  seed: 5,
  scenes: Generated(count: 2, seed: 5),
  episodes_per_scene: 2,
  strategies: [(name: "peanut"), (name: "peanut_llm")],
  task: (step_limit: 120),
  sensor: "fast",
  max_live_episodes: 8,
)"#,
    );
    let mut outputs = Vec::new();
    for (threads, parallel) in [("1", "1"), ("2", "8")] {
        let out = dir.path().join(format!("t{threads}"));
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_ferret"))
            .args(["run", suite.source.as_ref().unwrap().0.to_str().unwrap()])
            .args(["--threads", threads, "--parallel", parallel, "--out"])
            .arg(&out)
            .status()
            .unwrap();
        assert!(status.success());
        let mut lines: Vec<String> = std::fs::read_to_string(out.join("episodes.jsonl"))
            .unwrap()
            .lines()
            .map(String::from)
            .collect();
        lines.sort();
        outputs.push(lines);
    }
    assert_eq!(outputs[0].len(), 8);
    assert_eq!(outputs[0], outputs[1]);
}

#[test]
fn collection_keeps_episodes_that_saw_something_and_resumes() {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let suite = write_suite(
        dir.path(),
        "peanut_collect",
        r#"(
  name: "peanut_collect",
  seed: 2,
  scenes: HandMade(["two_room_apartment"]),
  episodes_per_scene: 2,
  strategies: [(name: "peanut", params: (collect: true))],
  sensor: "fast",
  max_live_episodes: 2,
)"#,
    );
    let data = dir.path().join("data");
    let m = ferret::peanut::collect(&suite, &data, None).unwrap();
    assert_eq!((m.episodes, m.kept + m.dropped), (2, 2));
    assert!(m.kept >= 1, "{m:?}");
    assert_eq!(m.samples, 20 * m.kept);
    assert_eq!(m.channels.len(), 13);
    let files: Vec<_> = std::fs::read_dir(&data)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "safetensors"))
        .collect();
    assert_eq!(files.len(), m.kept);
    let sample = ferret::peanut::SampleFile::read(&files[0].path()).unwrap();
    assert_eq!(
        (sample.count, sample.house.as_str()),
        (20, "two_room_apartment")
    );
    // Targets only where the snapshot had not explored; the last snapshot's inputs show the
    // agent explored more than it did at the first.
    let plane = INPUT_SIDE * INPUT_SIDE;
    let explored = |k: usize| -> u32 {
        let input = &sample.input[k * 13 * plane..(k + 1) * 13 * plane];
        input[plane..2 * plane].iter().map(|&v| v as u32).sum()
    };
    assert!(explored(19) > explored(0));
    for k in 0..20 {
        let input = &sample.input[k * 13 * plane..(k + 1) * 13 * plane];
        let target = &sample.target[k * 6 * plane..(k + 1) * 6 * plane];
        for (q, &t) in target.iter().enumerate() {
            assert!(
                t == 0 || input[plane + q % plane] < 128,
                "snapshot {k} pixel {q}"
            );
        }
    }
    // A second run resumes: nothing is run again and the manifest is the same.
    let before = std::fs::metadata(files[0].path())
        .unwrap()
        .modified()
        .unwrap();
    let again = ferret::peanut::collect(&suite, &data, None).unwrap();
    assert_eq!(again, m);
    assert_eq!(
        std::fs::metadata(files[0].path())
            .unwrap()
            .modified()
            .unwrap(),
        before
    );
    // A suite that is not a collection is refused.
    let not = write_suite(
        dir.path(),
        "not_collect",
        r#"(
  name: "not_collect",
  seed: 2,
  scenes: HandMade(["two_room_apartment"]),
  episodes_per_scene: 1,
  strategies: [(name: "peanut")],
  sensor: "fast",
  max_live_episodes: 1,
)"#,
    );
    let err = ferret::peanut::collect(&not, &dir.path().join("x"), None).unwrap_err();
    assert!(err.to_string().contains("collect: true"), "{err}");
}

#[test]
fn a_comparison_suite_refuses_privileged_strategies() {
    let dir = tempfile::tempdir().unwrap();
    let registry = ferret::runner::builtin_registry();
    for (strategy, why) in [
        (
            r#"(name: "peanut", params: (prediction: "oracle"))"#,
            "oracle reads the hidden ground truth",
        ),
        (r#"(name: "oracle")"#, "ground-truth shortest path"),
    ] {
        for comparison in [true, false] {
            let suite = write_suite(
                dir.path(),
                "cmp",
                &format!(
                    r#"(
  name: "cmp",
  seed: 1,
  scenes: HandMade(["two_room_apartment"]),
  episodes_per_scene: 1,
  strategies: [(name: "fbe"), {strategy}],
  sensor: "fast",
  max_live_episodes: 1,
  comparison: {comparison},
)"#
                ),
            );
            let checked = suite.check_strategies(&registry);
            if comparison {
                let err = checked.unwrap_err().to_string();
                assert!(err.contains("strategies[1]") && err.contains(why), "{err}");
            } else {
                checked.unwrap();
            }
        }
    }
    // The paper suite is a comparison suite.
    assert!(Suite::load("config/suites/paper.ron").unwrap().comparison);
}

/// Share of the map panel's pixels drawn in the value heat map's colours.
fn heat_share(path: &Path) -> f64 {
    let img = image::open(path).unwrap().to_rgb8();
    let map: Vec<[u8; 3]> = img
        .enumerate_pixels()
        .filter(|(x, _, _)| *x >= ferret::replay::MAP_PANEL_X)
        .map(|(_, _, p)| p.0)
        .collect();
    let heat = map.iter().filter(|p| ferret::replay::is_heat(**p)).count();
    heat as f64 / map.len() as f64
}

#[test]
fn the_episode_picture_shows_the_prediction_as_the_value_heat_map() {
    let dir = tempfile::tempdir().unwrap();
    let mut shares = Vec::new();
    for strategy in ["peanut", "fbe"] {
        let out = dir.path().join(format!("{strategy}.png"));
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_ferret"))
            .args([
                "episodes",
                "render",
                "smoke",
                "--episode",
                "house-s7-00000:0",
            ])
            .args(["--strategy", strategy, "--out"])
            .arg(&out)
            .status()
            .unwrap();
        assert!(status.success());
        shares.push(heat_share(&out));
    }
    // PEANUT paints its prediction over the whole window; FBE has no value layer.
    assert!(shares[0] > 0.2 && shares[1] < 0.02, "{shares:?}");
}
