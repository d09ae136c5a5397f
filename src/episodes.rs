//! From a suite to episodes: load or generate its scenes, compile them, sample episodes
//! (docs/TASK.md §2.4), and write them in Habitat's ObjectNav-v1 layout (docs/TASK.md §4).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use ferret_components::episode::{EpisodeKey, EpisodeSpec};
use ferret_components::scene_library::{LoadedScene, SceneHandle, SceneLibrary};
use ferret_scenes::generate::{generate_house, house_rng};
use ferret_scenes::goals::{StartRules, sample_start};
use ferret_scenes::import::{AssetDatabase, import_procthor_checked};
use ferret_scenes::mesh::{MeshScene, load_mesh_scene};
use ferret_scenes::solid::CompileOptions;
use ferret_scenes::{AgentBody, Category, Scene, SceneGeometry, assets, load_scene};
use rand::Rng;
use rayon::prelude::*;
use serde_json::{Value, json};

use crate::habitat::{EpisodeSource, HabitatCheck, read_episodes};
use crate::suite::{SceneSource, Suite};

/// Seed offset separating episode sampling from house generation.
const EPISODE_STREAM: u64 = 0x45_5049_534F_4445;

/// A suite's scenes compiled, and its episodes in run order.
#[derive(Clone)]
pub struct PreparedSuite {
    /// Scenes by handle.
    pub library: SceneLibrary,
    /// Episodes, scene by scene.
    pub episodes: Vec<EpisodeSpec>,
    /// Scenes or episodes that could not be made, one line each.
    pub problems: Vec<String>,
    /// Wall time of each stage of the preparation.
    pub timings: SetupTimings,
    /// With episodes read from a Habitat dataset: how they matched ferret's goals.
    pub habitat: Option<HabitatCheck>,
}

/// Wall time of the stages of [`prepare`] (s).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct SetupTimings {
    /// Generating (and validating) or loading the scene models.
    pub scenes_s: f64,
    /// Solid boxes, ray casters, colliders and navigability grids.
    pub geometry_s: f64,
    /// View points and geodesic goal fields of the suite's categories.
    pub goal_fields_s: f64,
    /// Sampling the episodes.
    pub episodes_s: f64,
}

impl SetupTimings {
    /// All stages together (s).
    pub fn total_s(&self) -> f64 {
        self.scenes_s + self.geometry_s + self.goal_fields_s + self.episodes_s
    }
}

/// A suite's scene: a model compiled from its boxes, or one read from a mesh file with its
/// triangles.
#[derive(Clone, Debug)]
pub enum SuiteScene {
    /// Generated, hand-made, RON or ProcTHOR scenes: geometry from the model's boxes.
    Model(Scene),
    /// A mesh scene: geometry from its triangles.
    Mesh(MeshScene),
}

impl SuiteScene {
    /// The scene model.
    pub fn scene(&self) -> &Scene {
        match self {
            SuiteScene::Model(s) => s,
            SuiteScene::Mesh(m) => &m.scene,
        }
    }

    /// Compiles the scene for simulation (a mesh the colliders reject is an error line).
    pub fn compile(self, options: CompileOptions, body: AgentBody) -> Result<LoadedScene> {
        match self {
            SuiteScene::Model(scene) => {
                let geometry = SceneGeometry::build(&scene, options, body);
                Ok(LoadedScene::new(scene, geometry))
            }
            SuiteScene::Mesh(mesh) => {
                let geometry = mesh.geometry(body)?;
                Ok(LoadedScene::new(mesh.scene, geometry))
            }
        }
    }
}

/// The suite's scenes, in order; a scene that cannot be had is reported and skipped.
pub fn suite_scenes(suite: &Suite) -> (Vec<SuiteScene>, Vec<String>) {
    let models = |r: Vec<Result<Scene>>| -> Vec<Result<SuiteScene>> {
        r.into_iter().map(|r| r.map(SuiteScene::Model)).collect()
    };
    let results: Vec<Result<SuiteScene>> = match &suite.scenes {
        SceneSource::Generated { count, seed } => models(
            (0..*count)
                .into_par_iter()
                .map(|i| {
                    generate_house(&suite.house, *seed, i)
                        .map(|h| h.scene)
                        .map_err(Into::into)
                })
                .collect(),
        ),
        SceneSource::Files(paths) => models(
            paths
                .iter()
                .map(|p| load_scene(&suite.base_dir.join(p)).map_err(Into::into))
                .collect(),
        ),
        SceneSource::ProcThor(patterns) => models(procthor_houses(suite, patterns)),
        SceneSource::HandMade(names) => models(
            names
                .iter()
                .map(|n| {
                    assets::hand_made(n)
                        .ok_or_else(|| anyhow!("unknown hand-made scene `{n}`"))?
                        .map_err(Into::into)
                })
                .collect(),
        ),
        SceneSource::Mesh(sources) => sources
            .par_iter()
            .map(|m| Ok(SuiteScene::Mesh(load_mesh_scene(m, &suite.base_dir)?)))
            .collect(),
    };
    let mut problems = Vec::new();
    let scenes = keep_ok(results, &mut problems);
    (scenes, problems)
}

/// The values that could be had; one line in `problems` for each error.
fn keep_ok<T>(results: Vec<Result<T>>, problems: &mut Vec<String>) -> Vec<T> {
    let mut kept = Vec::with_capacity(results.len());
    for r in results {
        match r {
            Ok(v) => kept.push(v),
            Err(e) => problems.push(format!("{e:#}")),
        }
    }
    kept
}

/// The files ProcTHOR patterns (paths or globs, relative to `base_dir`) name, sorted per
/// pattern; a pattern that matches nothing is an error line.
pub fn procthor_paths(base_dir: &Path, patterns: &[String]) -> Vec<Result<PathBuf>> {
    let mut paths = Vec::new();
    for p in patterns {
        let pattern = base_dir.join(p).to_string_lossy().into_owned();
        match glob::glob(&pattern) {
            Err(e) => paths.push(Err(anyhow!("scenes: ProcThor: `{p}`: {e}"))),
            Ok(found) => {
                let mut found: Vec<PathBuf> = found.filter_map(|f| f.ok()).collect();
                found.sort();
                if found.is_empty() {
                    paths.push(Err(anyhow!("scenes: ProcThor: `{p}` matches no file")));
                }
                paths.extend(found.into_iter().map(Ok));
            }
        }
    }
    paths
}

/// The houses a suite's ProcTHOR patterns name, imported and checked in parallel; a house
/// that cannot be used is one error line naming it.
fn procthor_houses(suite: &Suite, patterns: &[String]) -> Vec<Result<Scene>> {
    let db = AssetDatabase::shipped();
    procthor_paths(&suite.base_dir, patterns)
        .into_par_iter()
        .map(|p| {
            let house = import_procthor_checked(&p?, db, suite.house.body)?;
            for w in &house.warnings {
                tracing::warn!("{}: {w}", house.scene.id);
            }
            Ok(house.scene)
        })
        .collect()
}

/// Compiles the scenes, computes the goal fields the suite needs and samples its episodes.
pub fn prepare(suite: &Suite) -> PreparedSuite {
    let mut timings = SetupTimings::default();
    let clock = Instant::now();
    let (scenes, mut problems) = suite_scenes(suite);
    timings.scenes_s = clock.elapsed().as_secs_f64();
    let categories = suite.goal_categories();
    let clock = Instant::now();
    let options = CompileOptions {
        renderer: suite.renderer,
        ..Default::default()
    };
    let compiled: Vec<Result<LoadedScene>> = scenes
        .into_par_iter()
        .map(|scene| scene.compile(options, suite.house.body))
        .collect();
    let loaded = keep_ok(compiled, &mut problems);
    timings.geometry_s = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    loaded.par_iter().for_each(|l| {
        for &c in &categories {
            l.goals(c);
        }
    });
    timings.goal_fields_s = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let mut library = SceneLibrary::default();
    for l in loaded {
        library.add(l);
    }
    let mut episodes = Vec::new();
    let mut habitat = None;
    match &suite.episodes {
        EpisodeSource::Sampled => {
            let per_scene: Vec<(Vec<EpisodeSpec>, Vec<String>)> = (0..library.scenes.len())
                .into_par_iter()
                .map(|h| sample_scene_episodes(suite, &library, SceneHandle(h as u32), &categories))
                .collect();
            for (e, p) in per_scene {
                episodes.extend(e);
                problems.extend(p);
            }
        }
        EpisodeSource::Habitat { dir, split } => {
            match read_episodes(&suite.base_dir.join(dir), split, &library, &categories) {
                Ok((e, p, check)) => {
                    episodes = e;
                    problems.extend(p);
                    habitat = Some(check);
                }
                Err(e) => problems.push(format!("{e:#}")),
            }
        }
    }
    timings.episodes_s = clock.elapsed().as_secs_f64();
    PreparedSuite {
        library,
        episodes,
        problems,
        timings,
        habitat,
    }
}

fn sample_scene_episodes(
    suite: &Suite,
    library: &SceneLibrary,
    handle: SceneHandle,
    categories: &[Category],
) -> (Vec<EpisodeSpec>, Vec<String>) {
    let loaded = library.get(handle);
    let scene_id = loaded.scene.id.clone();
    let available: Vec<Category> = categories
        .iter()
        .copied()
        .filter(|&c| !loaded.goals(c).is_empty())
        .collect();
    if available.is_empty() {
        return (
            Vec::new(),
            vec![format!(
                "scene {scene_id}: no goal of the suite's categories has a view point; skipped"
            )],
        );
    }
    let mut rng = house_rng(suite.seed ^ EPISODE_STREAM, handle.0 as u64);
    let rules = StartRules::default();
    let mut episodes = Vec::new();
    let mut problems = Vec::new();
    for index in 0..suite.episodes_per_scene {
        let category = available[rng.random_range(0..available.len())];
        let goals = loaded.goals(category);
        match sample_start(&loaded.geometry, goals, &rules, &mut rng) {
            Some(start) => episodes.push(EpisodeSpec {
                key: EpisodeKey {
                    scene_id: scene_id.clone(),
                    index,
                },
                scene: handle,
                category,
                start_position: start.position,
                start_yaw: start.yaw,
                info_geodesic_m: start.geodesic_m,
            }),
            None => problems.push(format!(
                "episode {scene_id}:{index}: no start for {} within the sampling rules",
                category.name()
            )),
        }
    }
    (episodes, problems)
}

/// Habitat's `[x, y, z, w]` quaternion of a yaw about +Y, in f64 so that
/// [`crate::habitat::quaternion_yaw`] reads the same f32 yaw back.
pub fn yaw_quaternion(yaw: f32) -> [f64; 4] {
    let half = 0.5 * yaw as f64;
    [0.0, half.sin(), 0.0, half.cos()]
}

fn category_map() -> Value {
    Value::Object(
        Category::GOALS
            .iter()
            .map(|c| (c.name().to_string(), json!(c.goal_id().unwrap())))
            .collect(),
    )
}

fn write_gz(path: &Path, value: &Value) -> Result<()> {
    let file = std::fs::File::create(path)
        .with_context(|| format!("{}: cannot create", path.display()))?;
    let mut gz = flate2::write::GzEncoder::new(file, flate2::Compression::default());
    serde_json::to_writer(&mut gz, value)?;
    gz.finish()?.flush()?;
    Ok(())
}

/// Writes the prepared episodes as an ObjectNav-v1 dataset split named after the suite:
/// `DIR/<split>.json.gz`, `DIR/content/<scene>.json.gz`, and the scenes themselves at
/// `DIR/ferret/<split>/<scene>.scene.ron` (the `scene_id`, relative to DIR as scene root).
pub fn write_habitat_dataset(suite: &Suite, prepared: &PreparedSuite, dir: &Path) -> Result<usize> {
    let split = &suite.name;
    std::fs::create_dir_all(dir.join("content"))?;
    let scene_dir = dir.join("ferret").join(split);
    std::fs::create_dir_all(&scene_dir)?;
    write_gz(
        &dir.join(format!("{split}.json.gz")),
        &json!({
            "episodes": [],
            "category_to_task_category_id": category_map(),
            "category_to_scene_annotation_category_id": category_map(),
        }),
    )?;
    let mut written = 0;
    for (h, loaded) in prepared.library.scenes.iter().enumerate() {
        let scene = &loaded.scene;
        let file_name = format!("{}.scene.ron", scene.id);
        ferret_scenes::save_scene(scene, &scene_dir.join(&file_name))?;
        let scene_id = format!("ferret/{split}/{file_name}");
        let mut goals_by_category = serde_json::Map::new();
        let mut episodes = Vec::new();
        let mine: Vec<&EpisodeSpec> = prepared
            .episodes
            .iter()
            .filter(|e| e.scene.0 as usize == h)
            .collect();
        let mut categories: Vec<Category> = mine.iter().map(|e| e.category).collect();
        categories.sort();
        categories.dedup();
        for &c in &categories {
            let goals = loaded.goals(c);
            let list: Vec<Value> = goals
                .instances
                .iter()
                .map(|g| {
                    let o = scene.object(g.object).expect("goal instance exists");
                    let room = o.room.and_then(|r| scene.room(r));
                    json!({
                        "position": o.bounds.centre.to_array(),
                        "radius": null,
                        "object_id": o.id.0,
                        "object_name": o.name(),
                        "object_name_id": o.id.0,
                        "object_category": c.name(),
                        "room_id": room.map(|r| r.id.0),
                        "room_name": room.map(|r| r.room_type.name()),
                        "view_points": g.view_points.iter().map(|v| json!({
                            "agent_state": {"position": v.position.to_array(), "rotation": yaw_quaternion(v.yaw)},
                            "iou": v.iou,
                        })).collect::<Vec<_>>(),
                    })
                })
                .collect();
            goals_by_category.insert(format!("{file_name}_{}", c.name()), Value::Array(list));
        }
        for e in mine {
            let goals = loaded.goals(e.category);
            let (closest, euclid) = goals
                .nearest_view_point(&loaded.geometry, e.start_position)
                .map_or((None, None), |(g, v)| {
                    (
                        Some(g.object.0),
                        Some((v.position - e.start_position).length()),
                    )
                });
            episodes.push(json!({
                "episode_id": e.key.index.to_string(),
                "scene_id": scene_id,
                "scene_dataset_config": "default",
                "additional_obj_config_paths": [],
                "start_position": e.start_position.to_array(),
                "start_rotation": yaw_quaternion(e.start_yaw),
                "info": {
                    "geodesic_distance": e.info_geodesic_m,
                    "euclidean_distance": euclid,
                    "closest_goal_object_id": closest,
                },
                "goals": [],
                "start_room": null,
                "shortest_paths": null,
                "object_category": e.category.name(),
            }));
            written += 1;
        }
        write_gz(
            &dir.join("content").join(format!("{}.json.gz", scene.id)),
            &json!({
                "episodes": episodes,
                "goals_by_category": goals_by_category,
                "category_to_task_category_id": category_map(),
                "category_to_scene_annotation_category_id": category_map(),
            }),
        )?;
    }
    Ok(written)
}
