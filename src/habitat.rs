//! Habitat ObjectNav-v1 episodes read into a suite (docs/TASK.md §4.2): start pose, category
//! and goals from the file, on scenes ferret loads, matched through `scene_id`; the file's view
//! points and geodesic distances checked against ferret's own.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::Read;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use ferret_components::episode::{EpisodeKey, EpisodeSpec};
use ferret_components::scene_library::{SceneHandle, SceneLibrary};
use ferret_scenes::Category;
use glam::Vec3;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Where a suite's episodes come from.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub enum EpisodeSource {
    /// Sampled on the suite's scenes (docs/TASK.md §2.4), `episodes_per_scene` each.
    #[default]
    Sampled,
    /// Read from a Habitat ObjectNav-v1 dataset: `dir/<split>/<split>.json.gz` (Habitat's
    /// layout) or `dir/<split>.json.gz` (what `ferret episodes generate` writes), with its
    /// `content/*.json.gz` beside it; `dir` is relative to the suite file's folder.
    Habitat {
        /// Dataset folder.
        dir: PathBuf,
        /// Split name, e.g. `val`.
        split: String,
    },
}

/// How a Habitat dataset's episodes matched ferret's scenes and goals.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct HabitatCheck {
    /// Episodes in the files.
    pub read: usize,
    /// Episodes that will run.
    pub used: usize,
    /// Episodes skipped because their scene is not among the suite's.
    pub missing_scene: usize,
    /// Episodes skipped for another reason (a non-goal category, a start off the grid).
    pub unusable: usize,
    /// Episodes whose goal instances are exactly ferret's for the category.
    pub goals_agree: usize,
    /// View points listed in the files (each scene and category once).
    pub file_view_points: usize,
    /// Of those, the ones ferret also finds within one navigability cell.
    pub view_points_within_cell: usize,
    /// Mean |ferret's geodesic distance − `info.geodesic_distance`| over the used episodes (m).
    pub geodesic_mean_abs_diff_m: f64,
    /// The largest such difference (m).
    pub geodesic_max_abs_diff_m: f64,
}

impl HabitatCheck {
    /// Share of the file's view points ferret finds within one cell.
    pub fn view_point_agreement(&self) -> f64 {
        self.view_points_within_cell as f64 / self.file_view_points.max(1) as f64
    }

    /// One line for the run's output.
    pub fn summary(&self) -> String {
        format!(
            "habitat episodes: {} read, {} used, {} skipped (scene not loaded), {} unusable; goals agree in {} of {}; view points within one cell {:.1} % of {}; geodesic |Δ| mean {:.3} m, max {:.3} m",
            self.read,
            self.used,
            self.missing_scene,
            self.unusable,
            self.goals_agree,
            self.used,
            100.0 * self.view_point_agreement(),
            self.file_view_points,
            self.geodesic_mean_abs_diff_m,
            self.geodesic_max_abs_diff_m
        )
    }
}

/// The scene a Habitat `scene_id` names: its file name without extensions
/// (`hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb` → `TEEsavR23oF`,
/// `ferret/smoke/house-s7-00000.scene.ron` → `house-s7-00000`).
pub fn scene_key(scene_id: &str) -> &str {
    let base = scene_id.rsplit('/').next().unwrap_or(scene_id);
    base.split('.').next().unwrap_or(base)
}

/// Yaw (rad, Habitat's) of a `[x, y, z, w]` rotation about +Y, computed in f64 so ferret's own
/// exports read back to the same f32.
pub fn quaternion_yaw(q: [f64; 4]) -> f32 {
    (2.0 * q[1].atan2(q[3])) as f32
}

/// Reads one `.json.gz` (or plain `.json`) file.
fn read_json(path: &Path) -> Result<Value> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let text = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_string(&mut s)
            .with_context(|| format!("{}: not valid gzip", path.display()))?;
        s
    } else {
        String::from_utf8(bytes).with_context(|| format!("{}: not UTF-8", path.display()))?
    };
    serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))
}

/// The split's main file and its content files, in name order.
fn dataset_files(dir: &Path, split: &str) -> Result<Vec<PathBuf>> {
    let nested = dir.join(split).join(format!("{split}.json.gz"));
    let flat = dir.join(format!("{split}.json.gz"));
    let main = if nested.exists() {
        nested
    } else if flat.exists() {
        flat
    } else {
        bail!(
            "episodes: Habitat: neither {} nor {} exists",
            nested.display(),
            flat.display()
        );
    };
    let mut files = vec![main.clone()];
    let content = main.parent().unwrap_or(dir).join("content");
    if content.is_dir() {
        let mut more: Vec<PathBuf> = std::fs::read_dir(&content)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.to_string_lossy().ends_with(".json.gz"))
            .collect();
        more.sort();
        files.extend(more);
    }
    Ok(files)
}

fn f64s<const N: usize>(v: &Value) -> Option<[f64; N]> {
    let a = v.as_array()?;
    if a.len() != N {
        return None;
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_f64()?;
    }
    Some(out)
}

/// The episodes of a Habitat dataset on the library's scenes, the problems (one line per
/// skipped scene or episode) and the check against ferret's goals.
pub fn read_episodes(
    dir: &Path,
    split: &str,
    library: &SceneLibrary,
    categories: &[Category],
) -> Result<(Vec<EpisodeSpec>, Vec<String>, HabitatCheck)> {
    let handles: HashMap<&str, SceneHandle> = library
        .scenes
        .iter()
        .enumerate()
        .map(|(h, l)| (l.scene.id.as_str(), SceneHandle(h as u32)))
        .collect();
    let mut check = HabitatCheck::default();
    let mut problems = Vec::new();
    let mut missing: BTreeMap<String, usize> = BTreeMap::new();
    let mut episodes = Vec::new();
    let mut checked_goals: HashSet<String> = HashSet::new();
    let mut geodesic_sum = 0.0;
    for file in dataset_files(dir, split)? {
        let json = read_json(&file)?;
        let goals_by_key = json.get("goals_by_category").and_then(Value::as_object);
        let list = match json.get("episodes") {
            Some(Value::Array(a)) => a.as_slice(),
            None => &[],
            Some(_) => bail!("{}: episodes: not a list", file.display()),
        };
        for (n, e) in list.iter().enumerate() {
            check.read += 1;
            let at = format!("{}: episodes[{n}]", file.display());
            let scene_id = e.get("scene_id").and_then(Value::as_str).unwrap_or("");
            let key = scene_key(scene_id);
            let Some(&handle) = handles.get(key) else {
                *missing.entry(scene_id.to_string()).or_default() += 1;
                check.missing_scene += 1;
                continue;
            };
            let unusable = |why: String| format!("{at}: {why}; skipped");
            let name = e
                .get("object_category")
                .and_then(Value::as_str)
                .unwrap_or("");
            let category = match Category::from_name(name) {
                Some(c) if c.goal_id().is_some() => c,
                _ => {
                    problems.push(unusable(format!(
                        "object_category `{name}` is not a goal category"
                    )));
                    check.unusable += 1;
                    continue;
                }
            };
            if !categories.contains(&category) {
                continue;
            }
            let (Some(p), Some(q)) = (
                e.get("start_position").and_then(f64s::<3>),
                e.get("start_rotation").and_then(f64s::<4>),
            ) else {
                problems.push(unusable("start_position or start_rotation missing".into()));
                check.unusable += 1;
                continue;
            };
            let loaded = library.get(handle);
            let start = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
            let goals = loaded.goals(category);
            let d = goals.distance_m(&loaded.geometry, start);
            if !d.is_finite() {
                problems.push(unusable(format!(
                    "no {} view point is reachable from the start {start}",
                    category.name()
                )));
                check.unusable += 1;
                continue;
            }
            let info_geodesic = e
                .pointer("/info/geodesic_distance")
                .and_then(Value::as_f64)
                .map(|g| g as f32);
            let diff = info_geodesic.map_or(0.0, |g| (g - d).abs() as f64);
            geodesic_sum += diff;
            check.geodesic_max_abs_diff_m = check.geodesic_max_abs_diff_m.max(diff);
            // The file's goals for this scene and category, compared with ferret's.
            let goals_key = format!(
                "{}_{}",
                scene_id.rsplit('/').next().unwrap_or(scene_id),
                category.name()
            );
            let file_goals = goals_by_key
                .and_then(|g| g.get(&goals_key))
                .and_then(Value::as_array)
                .map_or(&[][..], |a| a.as_slice());
            let file_ids: HashSet<u64> = file_goals
                .iter()
                .filter_map(|g| g.get("object_id").and_then(Value::as_u64))
                .collect();
            let ferret_ids: HashSet<u64> =
                goals.instances.iter().map(|g| g.object.0 as u64).collect();
            if file_ids == ferret_ids {
                check.goals_agree += 1;
            }
            if checked_goals.insert(goals_key) {
                let cell = loaded.geometry.nav.cell_m + 1e-4;
                for g in file_goals {
                    let id = g.get("object_id").and_then(Value::as_u64);
                    let mine = goals
                        .instances
                        .iter()
                        .find(|m| Some(m.object.0 as u64) == id);
                    for v in g
                        .get("view_points")
                        .and_then(Value::as_array)
                        .into_iter()
                        .flatten()
                    {
                        let Some(vp) = v.pointer("/agent_state/position").and_then(f64s::<3>)
                        else {
                            continue;
                        };
                        check.file_view_points += 1;
                        let near = mine.is_some_and(|m| {
                            m.view_points.iter().any(|f| {
                                (f.position.x as f64 - vp[0]).abs() <= cell as f64
                                    && (f.position.z as f64 - vp[2]).abs() <= cell as f64
                            })
                        });
                        check.view_points_within_cell += near as usize;
                    }
                }
            }
            let id = e.get("episode_id");
            let index = id
                .and_then(|v| {
                    v.as_str()
                        .and_then(|s| s.parse().ok())
                        .or(v.as_u64().map(|u| u as u32))
                })
                .unwrap_or(n as u32);
            episodes.push(EpisodeSpec {
                key: EpisodeKey {
                    scene_id: loaded.scene.id.clone(),
                    index,
                },
                scene: handle,
                category,
                start_position: start,
                start_yaw: quaternion_yaw(q),
                info_geodesic_m: info_geodesic.unwrap_or(d),
            });
        }
    }
    for (scene, n) in missing {
        problems.push(format!(
            "episodes: Habitat: scene `{scene}` is not among the suite's scenes: {n} episodes skipped"
        ));
    }
    let mut keys = HashSet::new();
    for e in &episodes {
        if !keys.insert(e.key.id()) {
            return Err(anyhow!(
                "episodes: Habitat: episode `{}` appears twice in {}",
                e.key.id(),
                dir.display()
            ));
        }
    }
    episodes.sort_by_key(|e| (e.scene.0, e.key.index));
    check.used = episodes.len();
    check.geodesic_mean_abs_diff_m = geodesic_sum / check.used.max(1) as f64;
    Ok((episodes, problems, check))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_ids_match_by_file_name_and_yaws_round_trip() {
        assert_eq!(
            scene_key("hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb"),
            "TEEsavR23oF"
        );
        assert_eq!(
            scene_key("ferret/smoke/house-s7-00000.scene.ron"),
            "house-s7-00000"
        );
        assert_eq!(scene_key("plain"), "plain");
        for k in 0..10_000 {
            let yaw = k as f32 * (std::f32::consts::TAU / 10_000.0);
            assert_eq!(
                quaternion_yaw(crate::episodes::yaw_quaternion(yaw)),
                yaw,
                "{yaw}"
            );
        }
    }
}
