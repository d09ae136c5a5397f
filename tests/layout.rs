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

/// Every tracked source and doc file under the root (no target, no hidden folders).
fn project_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if name.starts_with('.') || name == "target" || name == "runs" {
            continue;
        }
        if path.is_dir() {
            project_files(&path, out);
        } else if ["rs", "md", "ron", "txt", "toml"]
            .iter()
            .any(|e| name.ends_with(&format!(".{e}")))
        {
            out.push(path);
        }
    }
}

#[test]
fn every_reference_to_the_task_methods_and_scenes_notes_resolves_in_the_repository() {
    let mut files = Vec::new();
    project_files(root(), &mut files);
    let mut checked = 0;
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let outside = ["..", "/shared"].concat();
        assert!(
            !text.contains(&outside),
            "{} points outside the repository",
            file.display()
        );
        for (k, _) in text.match_indices(".md §") {
            let name_start = text[..k]
                .rfind(|c: char| !c.is_ascii_alphabetic())
                .map_or(0, |i| i + 1);
            let name = &text[name_start..k];
            if !["TASK", "METHODS", "SCENES"].contains(&name) {
                continue;
            }
            let section: String = text[k + ".md §".len()..]
                .chars()
                .take_while(|c| c.is_ascii_digit() || *c == '.')
                .collect();
            let section = section.trim_end_matches('.');
            let doc = std::fs::read_to_string(root().join("docs").join(format!("{name}.md")))
                .unwrap_or_else(|_| panic!("{}: docs/{name}.md is missing", file.display()));
            // A section is a heading `## N.` or `### N.M`.
            let heading = |l: &str| {
                l.trim_start_matches('#')
                    .split_whitespace()
                    .next()
                    .is_some_and(|n| n.trim_end_matches('.') == section)
            };
            assert!(
                doc.lines().filter(|l| l.starts_with("##")).any(heading),
                "{}: {name}.md §{section} has no heading in docs/{name}.md",
                file.display()
            );
            checked += 1;
        }
    }
    assert!(checked > 50, "only {checked} references found");
}
