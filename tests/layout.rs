//! The project's shape: the README's first two commands, CI running the test command, the
//! workspace crates and folders of the design card.

use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn readme_opens_with_the_two_commands_and_ci_runs_the_second() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let block = readme.split("```").nth(1).expect("a code block");
    let commands: Vec<&str> = block
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split('#').next().unwrap().trim())
        .collect();
    assert_eq!(
        commands,
        ["cargo run --release -- run", "cargo test --workspace"]
    );
    assert!(
        readme.find("```").unwrap() < readme.find("## ").unwrap(),
        "the commands come first"
    );
    let ci = std::fs::read_to_string(root().join(".ci/run")).unwrap();
    assert!(
        ci.lines().any(|l| l.trim().starts_with(commands[1])),
        "{ci}"
    );
}

#[test]
fn the_workspace_has_the_design_card_layout() {
    let manifest = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    assert!(manifest.contains(r#"members = ["scenes", "components", "systems"]"#));
    for (dir, name) in [
        ("scenes", "ferret_scenes"),
        ("components", "ferret_components"),
        ("systems", "ferret_systems"),
    ] {
        let m = std::fs::read_to_string(root().join(dir).join("Cargo.toml")).unwrap();
        assert!(m.contains(&format!("name = \"{name}\"")), "{dir}");
    }
    for dir in [
        "src",
        "config",
        "tests",
        "examples",
        "benches",
        "docs",
        "scenes/assets",
        "config/suites",
    ] {
        assert!(root().join(dir).is_dir(), "{dir}/ missing");
    }
    for file in [
        "docs/ARCHITECTURE.md",
        "docs/BENCHMARKS.md",
        "config/suites/default.ron",
        "config/suites/smoke.ron",
    ] {
        assert!(root().join(file).is_file(), "{file} missing");
    }
}
