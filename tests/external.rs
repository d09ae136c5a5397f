//! Agents acted for from outside the schedule: the batched environment and external policies
//! beside built-in strategies (the Python package's Rust side).

use std::collections::BTreeMap;

use ferret::batch_env::{BatchEnv, ENV_LABEL, TurnAndWalk};
use ferret::runner::{RunOptions, run_suite};
use ferret::suite::{StrategySpec, Suite};
use ferret_components::agent::Action;
use ferret_components::external::{AgentView, ExternalPolicies, ExternalPolicy, Sensor};

fn sorted_lines(dir: &std::path::Path) -> Vec<String> {
    let mut l: Vec<String> = std::fs::read_to_string(dir.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    l.sort();
    l
}

/// Steps a batched environment over the smoke suite with the turn-and-walk rule to its end.
fn drive(num_envs: usize, out: &std::path::Path) -> (usize, usize) {
    let suite = Suite::load("smoke").unwrap();
    let mut env = BatchEnv::new(&suite, num_envs, vec![Sensor::Depth], out.to_owned()).unwrap();
    let mut obs = env.reset().unwrap();
    let (mut steps, mut done) = (0, 0);
    loop {
        let (w, h) = (obs.width, obs.height);
        let actions: Vec<i64> = (0..num_envs)
            .map(|s| match obs.depth.as_ref() {
                Some(d) if obs.active[s] => {
                    TurnAndWalk::action(&d[s * w * h..(s + 1) * w * h], w, h) as i64
                }
                _ => 0,
            })
            .collect();
        let out = env.step(&actions).unwrap();
        steps += 1;
        done += out.done.iter().filter(|&&d| d).count();
        for (d, r) in out.done.iter().zip(&out.results) {
            assert_eq!(*d, r.is_some());
        }
        if out.finished {
            break;
        }
        obs = out.obs;
    }
    assert_eq!(env.episodes_done().len(), 4);
    (steps, done)
}

#[test]
fn a_batched_environment_gives_the_same_episodes_for_any_slot_count_and_as_a_rust_policy() {
    let dir = tempfile::tempdir().unwrap();
    let (steps_one, done_one) = drive(1, &dir.path().join("one"));
    let (steps_three, done_three) = drive(3, &dir.path().join("three"));
    assert_eq!((done_one, done_three), (4, 4));
    // Episodes run to the step limit (150): one slot steps them one after another.
    assert_eq!(steps_one, 4 * 150);
    assert!(steps_three < steps_one);
    assert_eq!(
        sorted_lines(&dir.path().join("one")),
        sorted_lines(&dir.path().join("three"))
    );
    // The same rule as a policy inside a run.
    let mut suite = Suite::load("smoke").unwrap();
    suite.strategies = vec![StrategySpec {
        name: "external".into(),
        label: Some(ENV_LABEL.into()),
        params: ron::from_str("(sensors: [\"depth\"])").unwrap(),
    }];
    let out = dir.path().join("rust");
    run_suite(&suite, &out, &RunOptions::default(), |app| {
        app.world_mut()
            .resource_mut::<ExternalPolicies>()
            .0
            .insert(ENV_LABEL.into(), Box::new(TurnAndWalk));
    })
    .unwrap();
    assert_eq!(sorted_lines(&out), sorted_lines(&dir.path().join("one")));
}

#[test]
fn bad_actions_are_refused_and_nothing_moves() {
    let dir = tempfile::tempdir().unwrap();
    let suite = Suite::load("smoke").unwrap();
    let mut env = BatchEnv::new(&suite, 2, vec![Sensor::Depth], dir.path().to_owned()).unwrap();
    let before = env.reset().unwrap();
    assert!(
        env.step(&[1])
            .unwrap_err()
            .to_string()
            .contains("expected 2 action ids")
    );
    let e = env.step(&[1, 7]).unwrap_err().to_string();
    assert!(e.contains("actions[1] = 7: not a Habitat action id"), "{e}");
    let after = env.step(&[4, 4]).unwrap();
    // Looking up moves no one.
    assert_eq!(before.poses[..3], after.obs.poses[..3]);
    assert_ne!(before.poses[4], after.obs.poses[4]);
    env.close();
}

/// Fails every call.
struct Broken;

impl ExternalPolicy for Broken {
    fn act(&mut self, _: &[AgentView<'_>]) -> Result<Vec<Action>, String> {
        Err("my policy broke".into())
    }
}

#[test]
fn a_failing_policy_ends_only_its_own_episodes_and_a_missing_one_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let base = Suite::load("smoke").unwrap();
    run_suite(
        &base,
        &dir.path().join("base"),
        &RunOptions::default(),
        |_| {},
    )
    .unwrap();
    let mut mixed = base.clone();
    for label in ["broken", "orphan"] {
        mixed.strategies.push(StrategySpec {
            name: "external".into(),
            label: Some(label.into()),
            params: ron::Value::Unit,
        });
    }
    let out = dir.path().join("mixed");
    run_suite(&mixed, &out, &RunOptions::default(), |app| {
        let mut p: BTreeMap<String, Box<dyn ExternalPolicy>> = BTreeMap::new();
        p.insert("broken".into(), Box::new(Broken));
        app.world_mut()
            .resource_mut::<ExternalPolicies>()
            .0
            .extend(p);
    })
    .unwrap();
    let lines = sorted_lines(&out);
    assert_eq!(lines.len(), 16);
    let of = |label: &str| -> Vec<serde_json::Value> {
        lines
            .iter()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .filter(|v| v["strategy"] == label)
            .collect()
    };
    for v in of("broken") {
        assert_eq!(v["status"], "failed_run");
        assert_eq!(v["error"], "my policy broke");
        assert_eq!(v["num_steps"], 0);
    }
    for v in of("orphan") {
        assert_eq!(v["status"], "failed_run");
        assert!(
            v["error"]
                .as_str()
                .unwrap()
                .contains("no policy is registered for strategy label `orphan`")
        );
    }
    // The built-in strategies' lines are the run without the outside ones, byte for byte.
    let builtin: Vec<String> = lines
        .iter()
        .filter(|l| {
            !l.contains("\"strategy\":\"broken\"") && !l.contains("\"strategy\":\"orphan\"")
        })
        .cloned()
        .collect();
    assert_eq!(builtin, sorted_lines(&dir.path().join("base")));
}

#[test]
fn closing_an_environment_keeps_what_finished_and_a_new_one_resumes_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let suite = Suite::load("smoke").unwrap();
    let forward = |env: &mut BatchEnv, steps: usize| {
        for _ in 0..steps {
            if env.step(&[1, 1]).unwrap().finished {
                break;
            }
        }
    };
    let mut env = BatchEnv::new(&suite, 2, vec![Sensor::Depth], dir.path().to_owned()).unwrap();
    env.reset().unwrap();
    // 150 steps end the first two episodes (the step limit); close mid-way through the next two.
    forward(&mut env, 160);
    assert_eq!(env.episodes_done().len(), 2);
    env.close();
    let written = sorted_lines(dir.path());
    assert_eq!(written.len(), 2, "the live episodes are not written");
    let mut again = BatchEnv::new(&suite, 2, vec![Sensor::Depth], dir.path().to_owned()).unwrap();
    again.reset().unwrap();
    forward(&mut again, 1000);
    assert_eq!(
        again.episodes_done().len(),
        2,
        "only the two unfinished episodes run again"
    );
    let all = sorted_lines(dir.path());
    assert_eq!(all.len(), 4);
    assert!(
        written.iter().all(|l| all.contains(l)),
        "nothing written is lost"
    );
}
