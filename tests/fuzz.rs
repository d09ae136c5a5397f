//! Structured fuzzing of the loaders (issue 17): shipped and bad-input scene, suite,
//! house-config, detector and VLM-profile files, mutated where their numbers and tokens are,
//! through the loaders (suites also through the strategies' parameter checks) and — for scenes
//! that load — `scenes validate`'s checks. A mutant must
//! give `Ok` or `Err`, never a panic, an allocation over the cap (the allocator below refuses
//! it, which aborts the test binary: a failure, not a dead machine) or a case over 20 s.
//!
//! `cargo test` runs 500 cases with a fixed seed; `FERRET_FUZZ_CASES=N FERRET_FUZZ_SEED=S cargo
//! test --release --test fuzz -- --ignored` runs a campaign.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use ferret::components::perception::DetectorProfile;
use ferret::components::vlm::VlmProfile;
use ferret::scenes::generate::HouseConfig;
use ferret::scenes::io::{parse_ron, parse_scene};
use ferret::scenes::solid::CompileOptions;
use ferret::scenes::validate::{placement_warnings, validate_house};
use ferret::scenes::{SceneGeometry, assets};

/// Live heap bytes above which an allocation is refused (the binary then aborts).
const HEAP_CAP: usize = 6 << 30;

struct Capped;

static LIVE: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Capped {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size() > HEAP_CAP {
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from `alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: Capped = Capped;

/// What a seed file is, and so which loader reads it.
#[derive(Clone, Copy, Debug)]
enum Kind {
    Scene,
    Suite,
    House,
    Detector,
    Vlm,
}

fn seeds() -> Vec<(Kind, String)> {
    let mut out: Vec<(Kind, String)> = Vec::new();
    for (_, text) in assets::HAND_MADE {
        out.push((Kind::Scene, text.to_string()));
    }
    for (_, text) in ferret::suite::EMBEDDED_SUITES {
        out.push((Kind::Suite, text.to_string()));
    }
    for (_, text) in ferret::components::perception::EMBEDDED_DETECTORS {
        out.push((Kind::Detector, text.to_string()));
    }
    for (_, text) in ferret::components::vlm::EMBEDDED_VLM_PROFILES {
        out.push((Kind::Vlm, text.to_string()));
    }
    out.push((
        Kind::House,
        ron::to_string(&HouseConfig::default()).unwrap(),
    ));
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad-inputs");
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let kind = if name.starts_with("suite_")
            || name == "badparam.ron"
            || name.starts_with("cos_")
            || name == "other_seed8.ron"
        {
            Kind::Suite
        } else if name.starts_with("vlm_") {
            Kind::Vlm
        } else if name.starts_with("house_") {
            Kind::House
        } else if name.ends_with(".ron") {
            Kind::Scene
        } else {
            continue;
        };
        out.push((kind, std::fs::read_to_string(&path).unwrap()));
    }
    out
}

/// Numbers a mutant may put in place of one.
const NUMBERS: [&str; 14] = [
    "0",
    "-0.0",
    "-1",
    "1e30",
    "-1e30",
    "NaN",
    "inf",
    "-inf",
    "4294967296",
    "18446744073709551615",
    "1e-30",
    "0.5",
    "100000",
    "2147483647",
];

/// One mutant of `text`: a few numbers replaced, tokens deleted or repeated.
fn mutate(text: &str, rng: &mut ChaCha8Rng) -> String {
    let mut t = text.to_string();
    for _ in 0..rng.random_range(1..=3) {
        // Spans of digits (with a sign, point and exponent) are the numbers.
        let bytes = t.as_bytes();
        let spans: Vec<(usize, usize)> = {
            let mut v = Vec::new();
            let mut i = 0;
            while i < bytes.len() {
                if bytes[i].is_ascii_digit() {
                    let start = if i > 0 && bytes[i - 1] == b'-' {
                        i - 1
                    } else {
                        i
                    };
                    let mut j = i;
                    while j < bytes.len()
                        && (bytes[j].is_ascii_digit() || b".eE-+".contains(&bytes[j]))
                    {
                        j += 1;
                    }
                    v.push((start, j));
                    i = j;
                } else {
                    i += 1;
                }
            }
            v
        };
        match rng.random_range(0..10) {
            0..=6 if !spans.is_empty() => {
                let (a, b) = spans[rng.random_range(0..spans.len())];
                let n = NUMBERS[rng.random_range(0..NUMBERS.len())];
                t.replace_range(a..b, n);
            }
            7 if !t.is_empty() => {
                let a = rng.random_range(0..t.len());
                if t.is_char_boundary(a) && t.is_char_boundary((a + 1).min(t.len())) {
                    t.remove(a);
                }
            }
            _ => {
                let lines: Vec<&str> = t.lines().collect();
                if lines.is_empty() {
                    continue;
                }
                let k = rng.random_range(0..lines.len());
                let mut v: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
                v.insert(k, lines[k].to_string());
                t = v.join("\n");
            }
        }
    }
    t
}

/// Loads a mutant the way the CLI would; whether it was accepted (the answer itself does not
/// matter, only that there is one).
fn load(kind: Kind, text: &str, dir: &Path) -> bool {
    let path = dir.join("mutant.ron");
    match kind {
        Kind::Scene => {
            let Ok(scene) = parse_scene(text, &path) else {
                return false;
            };
            let g = SceneGeometry::build_for_validation(
                &scene,
                CompileOptions::default(),
                Default::default(),
            );
            let _ = placement_warnings(&scene);
            validate_house(&scene, &g).is_ok()
        }
        Kind::Suite => {
            std::fs::write(&path, text).unwrap();
            ferret::suite::Suite::load(path.to_str().unwrap()).is_ok_and(|s| {
                s.camera().is_ok() && s.check_strategies(builtin_strategies()).is_ok()
            })
        }
        Kind::House => {
            let Ok(config) = parse_ron::<HouseConfig>(text, &path) else {
                return false;
            };
            ferret::scenes::generate::generate_house(&config, 1, 0).is_ok()
        }
        Kind::Detector => parse_ron::<DetectorProfile>(text, &path).is_ok(),
        Kind::Vlm => parse_ron::<VlmProfile>(text, &path)
            .is_ok_and(|p| ferret::systems::vlm::VlmService::new(&p, None, None).is_ok()),
    }
}

/// The built-in strategies' registry, whose parameter checks a suite's strategies go through.
fn builtin_strategies() -> &'static ferret::components::strategy::StrategyRegistry {
    static REGISTRY: std::sync::OnceLock<ferret::components::strategy::StrategyRegistry> =
        std::sync::OnceLock::new();
    REGISTRY.get_or_init(ferret::runner::builtin_registry)
}

/// Runs `cases` mutants from `seed`; returns how many were accepted and the failures.
fn campaign(cases: usize, seed: u64) -> (usize, Vec<String>) {
    let seeds = seeds();
    let dir = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut failures = Vec::new();
    let mut accepted = 0;
    std::panic::set_hook(Box::new(|_| {}));
    for case in 0..cases {
        let (kind, text) = &seeds[rng.random_range(0..seeds.len())];
        let mutant = mutate(text, &mut rng);
        if std::env::var("FERRET_FUZZ_VERBOSE").is_ok() {
            eprintln!("start {case} ({kind:?}) {}", mutant.replace('\n', " "));
        }
        let started = Instant::now();
        let result = std::panic::catch_unwind(|| load(*kind, &mutant, dir.path()));
        let took = started.elapsed();
        accepted += matches!(result, Ok(true)) as usize;
        if std::env::var("FERRET_FUZZ_VERBOSE").is_ok() && took > Duration::from_millis(500) {
            eprintln!("case {case} ({kind:?}) took {took:?}");
        }
        if result.is_err() {
            failures.push(format!("case {case} ({kind:?}): panic on\n{mutant}"));
        } else if took > Duration::from_secs(20) {
            failures.push(format!("case {case} ({kind:?}): {took:?} on\n{mutant}"));
        }
    }
    let _ = std::panic::take_hook();
    (accepted, failures)
}

#[test]
fn five_hundred_mutants_load_or_fail_cleanly() {
    let (accepted, failures) = campaign(500, 17);
    assert!(
        failures.is_empty(),
        "{} of 500:\n{}",
        failures.len(),
        failures.join("\n---\n")
    );
    // Mutants that load too are part of the test: a run of parse errors alone would prove little.
    assert!(accepted >= 15, "only {accepted} of 500 loaded");
}

#[test]
#[ignore]
fn fuzz_campaign() {
    let cases = std::env::var("FERRET_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000);
    let seed = std::env::var("FERRET_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2026);
    let started = Instant::now();
    let (accepted, failures) = campaign(cases, seed);
    println!(
        "fuzz: {cases} mutants from seed {seed} in {:.0} s: {accepted} accepted, {} failures",
        started.elapsed().as_secs_f64(),
        failures.len()
    );
    for f in failures.iter().take(5) {
        println!("---\n{f}");
    }
    assert!(failures.is_empty());
}
