//! What a run leaves to look at and to scale out (issue 21): the report's charts for one run
//! and two side by side, replays, shards and their merge, progress in a log, run metadata.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ferret(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ferret"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn sorted_lines(path: &Path) -> Vec<String> {
    let mut lines: Vec<String> = std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(String::from)
        .collect();
    lines.sort();
    lines
}

/// A chart PNG decodes, has the size of a chart and is not blank: ink in several colours.
fn assert_chart(path: &Path) -> image::RgbImage {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    assert!(
        img.width() >= 600 && img.height() >= 300,
        "{}",
        path.display()
    );
    let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    let colours: std::collections::HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    assert!(
        inked > 4000 && colours.len() > 8,
        "{}: {inked} inked pixels, {} colours",
        path.display(),
        colours.len()
    );
    img
}

fn has_colour(img: &image::RgbImage, c: [u8; 3]) -> bool {
    img.pixels().filter(|p| p.0 == c).count() > 50
}

#[test]
fn a_run_writes_its_report_and_replays_and_two_runs_compare_on_the_same_axes() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, both) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("both"),
    );
    let s = |p: &PathBuf| p.to_str().unwrap().to_string();
    ok(ferret(&["run", "smoke", "--replays", "1", "--out", &s(&a)]));
    ok(ferret(&["run", "smoke", "--seed", "11", "--out", &s(&b)]));
    let oracle = ferret::charts::strategy_colour("oracle");
    for run in [&a, &b] {
        for chart in ferret::report::Chart::ALL {
            let stem = chart.stem();
            assert_chart(&run.join("report").join(format!("{stem}.png")));
            assert!(run.join("report").join(format!("{stem}.svg")).exists());
        }
    }
    // One replay, linked from the report.
    let replays: Vec<_> = std::fs::read_dir(a.join("replays"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(replays.len(), 1, "{replays:?}");
    let html = std::fs::read_to_string(a.join("report/report.html")).unwrap();
    assert!(
        html.contains(&format!("../replays/{}", replays[0])),
        "no link to the replay"
    );
    assert_eq!(html.matches("src=\"data:image/png;base64,").count(), 6);
    // Side by side: every chart again; the second run's bars are the lighter shade.
    let out = ok(ferret(&["report", &s(&a), &s(&b), "--out", &s(&both)]));
    assert!(String::from_utf8_lossy(&out.stdout).contains("6 charts"));
    for chart in ferret::report::Chart::ALL {
        let stem = chart.stem();
        let img = assert_chart(&both.join(format!("{stem}.png")));
        if stem == "sr_spl" {
            assert!(has_colour(&img, [oracle.0, oracle.1, oracle.2]));
            let light = ferret::charts::run_shade("oracle", 1);
            assert!(has_colour(&img, [light.0, light.1, light.2]));
        }
    }
    let md = std::fs::read_to_string(both.join("report.md")).unwrap();
    assert!(
        md.contains("| oracle | a |") && md.contains("| oracle | b |"),
        "{md}"
    );
    assert_eq!(md.matches("![").count(), 6, "{md}");
    assert!(md.contains("(../a/replays/"), "{md}");
    // Several folders need an output folder.
    let out = ferret(&["report", &s(&a), &s(&b)]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_replay_has_one_frame_per_step_and_one_for_the_end() {
    ferret::runner::init_thread_pools(None);
    let dir = tempfile::tempdir().unwrap();
    let mut suite = ferret::suite::Suite::load("smoke").unwrap();
    suite.strategies.retain(|s| s.name == "random");
    suite.strategies.push(ferret::suite::StrategySpec {
        name: "fbe".into(),
        label: None,
        params: ron::Value::Unit,
    });
    let run = dir.path().join("run");
    ferret::runner::run_suite(&suite, &run, &Default::default(), |_| {}).unwrap();
    let results: Vec<ferret::components::episode::EpisodeResult> =
        std::fs::read_to_string(run.join("episodes.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
    for strategy in ["fbe", "random"] {
        let r = results.iter().find(|r| r.strategy == strategy).unwrap();
        let gif = dir.path().join(format!("{strategy}.gif"));
        let frames = ferret::replay::replay_episode(&suite, &r.episode_id, strategy, &gif).unwrap();
        assert_eq!(frames, r.num_steps + 1, "{strategy}");
        // The file holds that many frames, all of one size.
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options
            .read_info(std::fs::File::open(&gif).unwrap())
            .unwrap();
        let (w, h) = (decoder.width(), decoder.height());
        let mut n = 0;
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            assert_eq!((frame.width, frame.height), (w, h));
            n += 1;
        }
        assert_eq!(n, r.num_steps + 1, "{strategy}");
    }
}

#[test]
fn shards_merge_into_the_single_process_run_and_mixed_suites_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    ok(ferret(&[
        "run",
        "smoke",
        "--no-report",
        "--out",
        &p("single"),
    ]));
    let mut shard_lines = 0;
    for k in 0..3 {
        ok(ferret(&[
            "run",
            "smoke",
            "--no-report",
            "--shard",
            &format!("{k}/3"),
            "--out",
            &p(&format!("s{k}")),
        ]));
        shard_lines += sorted_lines(&dir.path().join(format!("s{k}/episodes.jsonl"))).len();
    }
    let single = sorted_lines(&dir.path().join("single/episodes.jsonl"));
    assert_eq!(shard_lines, single.len(), "the shards split the jobs");
    ok(ferret(&[
        "merge",
        &p("merged"),
        &p("s0"),
        &p("s1"),
        &p("s2"),
    ]));
    assert_eq!(
        sorted_lines(&dir.path().join("merged/episodes.jsonl")),
        single
    );
    let summary = |d: &str| -> serde_json::Value {
        serde_json::from_str(
            &std::fs::read_to_string(dir.path().join(d).join("summary.json")).unwrap(),
        )
        .unwrap()
    };
    assert_eq!(
        summary("merged")["strategies"],
        summary("single")["strategies"]
    );
    assert!(dir.path().join("merged/report/report.html").exists());
    // A shard resumes in its own folder; another shard there is refused.
    let out = ok(ferret(&[
        "run",
        "smoke",
        "--no-report",
        "--shard",
        "1/3",
        "--out",
        &p("s1"),
    ]));
    assert!(String::from_utf8_lossy(&out.stdout).contains("0 episodes run now"));
    let out = ferret(&["run", "smoke", "--shard", "2/3", "--out", &p("s1")]);
    assert_eq!(out.status.code(), Some(2));
    // Repeated folders: duplicates dropped, the same lines. A missing shard: reported.
    let out = ok(ferret(&[
        "merge",
        &p("m2"),
        &p("s0"),
        &p("s1"),
        &p("s2"),
        &p("s1"),
    ]));
    assert!(String::from_utf8_lossy(&out.stdout).contains("repeated"));
    assert_eq!(sorted_lines(&dir.path().join("m2/episodes.jsonl")), single);
    let out = ok(ferret(&["merge", &p("m3"), &p("s0"), &p("s1")]));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("shards [2] are missing"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A shard of another suite (another seed) is refused with one line.
    ok(ferret(&[
        "run",
        "smoke",
        "--no-report",
        "--seed",
        "9",
        "--shard",
        "0/3",
        "--out",
        &p("other"),
    ]));
    let out = ferret(&["merge", &p("m4"), &p("s0"), &p("other")]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("different suites"), "{err}");
    assert!(!dir.path().join("m4/episodes.jsonl").exists());
}

#[test]
fn progress_in_a_log_stays_under_a_line_per_minute_and_a_folder_says_how_it_was_made() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("run");
    let start = std::time::Instant::now();
    // stderr is a pipe here, as in CI: lines, not a bar.
    let out = ok(ferret(&[
        "run",
        "smoke",
        "--no-report",
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    let minutes = start.elapsed().as_secs_f64() / 60.0;
    let err = String::from_utf8_lossy(&out.stderr);
    let progress = err.lines().filter(|l| l.starts_with("progress:")).count();
    assert!(
        progress as f64 <= minutes + 1.0,
        "{progress} lines in {minutes:.1} min:\n{err}"
    );
    // Nothing per episode.
    assert!(err.lines().count() < 8, "{err}");
    // run.json: version, commit, command line, machine, times; suite.ron the suite as run.
    let meta: ferret::run_meta::RunMeta =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(meta.suite, "smoke");
    assert_eq!(
        meta.suite_hash,
        std::fs::read_to_string(out_dir.join("suite.hash"))
            .unwrap()
            .trim()
    );
    let inv = &meta.invocations[0];
    assert_eq!(inv.ferret_version, env!("CARGO_PKG_VERSION"));
    assert!(inv.command_line.iter().any(|a| a == "run"));
    assert!(inv.machine.cores >= 1 && inv.machine.os.starts_with(std::env::consts::OS));
    let started = humantime::parse_rfc3339(&inv.started).unwrap();
    let ended = humantime::parse_rfc3339(inv.ended.as_deref().unwrap()).unwrap();
    assert!(ended >= started);
    assert!(inv.wall_s.unwrap() > 0.0);
    assert_eq!(inv.episodes_run, Some(8));
    let head = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output();
    if let Ok(h) = head
        && h.status.success()
    {
        assert_eq!(inv.commit, String::from_utf8_lossy(&h.stdout).trim());
    }
    let as_run = ferret::suite::Suite::load(out_dir.join("suite.ron").to_str().unwrap()).unwrap();
    assert_eq!(
        ferret::run_folder::suite_hash(&as_run),
        meta.suite_hash,
        "suite.ron is the suite that ran"
    );
    // A resumed run adds an invocation.
    ok(ferret(&[
        "run",
        "smoke",
        "--no-report",
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    let meta: ferret::run_meta::RunMeta =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(meta.invocations.len(), 2);
    assert_eq!(meta.invocations[1].episodes_run, Some(0));
    // A damaged record neither stops a resume nor a report: it is kept aside, named.
    std::fs::write(out_dir.join("run.json"), "{ not json").unwrap();
    let out = ok(ferret(&[
        "run",
        "smoke",
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("run.json") && err.contains("run.json.damaged"),
        "{err}"
    );
    assert!(out_dir.join("run.json.damaged").exists());
    assert!(out_dir.join("report/report.html").exists());
}
