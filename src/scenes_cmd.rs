//! `ferret scenes …`: generate houses in parallel, import, render, validate.

use ferret_scenes::mesh::{MeshSource, UpAxis, load_mesh_scene};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use rayon::prelude::*;

use ferret_scenes::generate::{GenerateError, GeneratedHouse, HouseConfig, generate_house};
use ferret_scenes::import::{AssetDatabase, import_procthor_checked};
use ferret_scenes::solid::CompileOptions;
use ferret_scenes::validate::{placement_warnings, validate_house};
use ferret_scenes::{SceneGeometry, assets, load_scene, render, save_scene};

use crate::cli::{GenerateArgs, RenderArgs};

/// Reads a `HouseConfig` RON file, naming file, line and field on error.
pub fn load_house_config(path: &Path) -> Result<HouseConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    crate::suite::parse_ron(&text, path)
}

/// Generates houses `0..count` of a seed in parallel; results in index order.
pub fn generate_batch(
    config: &HouseConfig,
    seed: u64,
    count: u64,
) -> Vec<Result<GeneratedHouse, GenerateError>> {
    (0..count)
        .into_par_iter()
        .map(|i| generate_house(config, seed, i))
        .collect()
}

/// `ferret scenes generate`.
pub fn generate(args: &GenerateArgs) -> Result<()> {
    let config = match &args.config {
        Some(p) => load_house_config(p)?,
        None => HouseConfig::default(),
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create", args.out.display()))?;
    let results = generate_batch(&config, args.seed, args.count);
    let (mut written, mut attempts) = (0u64, 0u64);
    for result in results {
        match result {
            Ok(house) => {
                let path = args.out.join(format!("{}.ron", house.scene.id));
                save_scene(&house.scene, &path)?;
                if args.render {
                    let geometry = SceneGeometry::build_for_validation(
                        &house.scene,
                        CompileOptions::default(),
                        config.body,
                    );
                    render::write_top_down_png(
                        &house.scene,
                        &geometry,
                        40.0,
                        &path.with_extension("png"),
                    )
                    .with_context(|| format!("{}: cannot write PNG", path.display()))?;
                }
                written += 1;
                attempts += house.attempts as u64;
            }
            // One house that cannot be made is reported; the rest of the batch is kept.
            Err(e) => eprintln!("error: {e}"),
        }
    }
    let pass = if attempts > 0 {
        written as f64 / attempts as f64
    } else {
        0.0
    };
    println!(
        "wrote {written} of {} houses to {} ({attempts} drawn, {:.1}% passed validation first time)",
        args.count,
        args.out.display(),
        100.0 * pass
    );
    if written < args.count {
        bail!("{} houses could not be generated", args.count - written);
    }
    Ok(())
}

/// Loads a scene file, or a hand-made scene by name.
pub fn load_scene_arg(name: &str) -> Result<ferret_scenes::Scene> {
    if let Some(scene) = assets::hand_made(name) {
        return Ok(scene?);
    }
    Ok(load_scene(Path::new(name))?)
}

/// `ferret scenes render`.
pub fn render(args: &RenderArgs) -> Result<()> {
    let scene = load_scene_arg(&args.scene)?;
    let (lo, hi) = scene.bounds_xz();
    let side_px = (hi - lo).max_element() * args.scale;
    if side_px > render::MAX_PICTURE_PX as f32 {
        anyhow::bail!(
            "--scale {}: the picture of {} would be {side_px:.0} px wide, more than {} px",
            args.scale,
            args.scene,
            render::MAX_PICTURE_PX
        );
    }
    let geometry =
        SceneGeometry::build_for_validation(&scene, CompileOptions::default(), Default::default());
    render::write_top_down_png(&scene, &geometry, args.scale, &args.out)
        .with_context(|| format!("{}: cannot write PNG", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}

/// `ferret scenes validate`: the model's rules and reachability are errors; objects inside
/// each other or inside walls are warnings (errors with `deny_warnings`).
pub fn validate(path: &Path, deny_warnings: bool) -> Result<()> {
    let scene = load_scene(path)?;
    let geometry =
        SceneGeometry::build_for_validation(&scene, CompileOptions::default(), Default::default());
    validate_house(&scene, &geometry).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let warnings = placement_warnings(&scene);
    if deny_warnings && let Some(first) = warnings.first() {
        anyhow::bail!(
            "{}: {first} ({} placement warnings, --deny-warnings)",
            path.display(),
            warnings.len()
        );
    }
    for w in &warnings {
        eprintln!("warning: {}: {w}", path.display());
    }
    println!(
        "{}: valid ({} rooms, {} objects, {:.1} m² navigable in the largest component; {} placement warnings)",
        path.display(),
        scene.rooms.len(),
        scene.objects.len(),
        geometry.nav.component_area_m2(1),
        warnings.len()
    );
    Ok(())
}

/// `ferret scenes import procthor`: each house imported, checked and written, or one error
/// line; the summary counts both and fails the command if any house was rejected.
pub fn import_procthor(houses: &[PathBuf], assets: Option<&Path>, out: &Path) -> Result<()> {
    let db = match assets {
        Some(p) => AssetDatabase::load(p)?,
        None => AssetDatabase::shipped().clone(),
    };
    let single = houses.len() == 1 && !out.is_dir();
    if !single {
        std::fs::create_dir_all(out)
            .with_context(|| format!("{}: cannot create", out.display()))?;
    }
    let mut rejected = 0;
    for house in houses {
        let clock = std::time::Instant::now();
        let imported = match import_procthor_checked(house, &db, Default::default()) {
            Ok(h) => h,
            // One house: its error is the command's, one line.
            Err(e) if single => return Err(e.into()),
            Err(e) => {
                eprintln!("error: {e}");
                rejected += 1;
                continue;
            }
        };
        let ms = clock.elapsed().as_secs_f64() * 1e3;
        for w in &imported.warnings {
            eprintln!("warning: {}: {w}", house.display());
        }
        let scene = &imported.scene;
        let path = if single {
            out.to_owned()
        } else {
            out.join(format!("{}.ron", scene.id))
        };
        save_scene(scene, &path)?;
        let goals: Vec<&str> = scene.goal_categories().iter().map(|c| c.name()).collect();
        println!(
            "{} → {}: {} rooms, {} walls, {} objects, goals [{}], {} warnings, {ms:.0} ms",
            house.display(),
            path.display(),
            scene.rooms.len(),
            scene.walls.len(),
            scene.objects.len(),
            goals.join(", "),
            imported.warnings.len()
        );
    }
    println!(
        "imported {} of {} houses ({rejected} rejected)",
        houses.len() - rejected,
        houses.len()
    );
    if rejected > 0 {
        anyhow::bail!(
            "{rejected} of {} houses rejected (errors above)",
            houses.len()
        );
    }
    Ok(())
}

/// `ferret scenes export SCENE --out house.glb`.
pub fn export_glb(scene: &str, out: &Path) -> Result<()> {
    let scene = load_scene_arg(scene)?;
    ferret_scenes::export::write_glb(&scene, out)
        .with_context(|| format!("{}: cannot write", out.display()))?;
    println!("wrote {} ({} objects)", out.display(), scene.objects.len());
    Ok(())
}

/// `ferret scenes navmap`: the navigability grid as PNG (white navigable, grey walkable floor
/// eroded away, black elsewhere; +x right, +z down) and a JSON sidecar with the frame and the
/// floor height. A `.glb` is read as a suite's `Mesh` entry reads it, so an imported mesh can
/// be checked before it is run.
pub fn navmap(name: &str, out: &Path, floor_y: Option<f32>, up: UpAxis) -> Result<()> {
    let (scene, geometry) = if name.ends_with(".glb") {
        let source = MeshSource {
            floor_y,
            up,
            ..MeshSource::new(name)
        };
        let mesh = load_mesh_scene(&source, Path::new(""))?;
        let geometry = mesh.geometry(Default::default())?;
        (mesh.scene, geometry)
    } else {
        let scene = load_scene_arg(name)?;
        let g = SceneGeometry::build_for_validation(
            &scene,
            CompileOptions::default(),
            Default::default(),
        );
        (scene, g)
    };
    let nav = &geometry.nav;
    let mut img = image::GrayImage::new(nav.width as u32, nav.depth as u32);
    for j in 0..nav.depth {
        for i in 0..nav.width {
            let k = nav.index(i, j);
            let v = if nav.navigable[k] {
                255
            } else if nav.floor_y[k].is_finite() {
                96
            } else {
                0
            };
            img.put_pixel(i as u32, j as u32, image::Luma([v]));
        }
    }
    img.save(out)
        .with_context(|| format!("{}: cannot write PNG", out.display()))?;
    let sidecar = serde_json::json!({
        "scene_id": scene.id,
        "floor_y_m": scene.storeys.first().map_or(0.0, |s| s.floor_height),
        "origin_xz_m": [nav.origin.x, nav.origin.y],
        "cell_m": nav.cell_m,
        "width_cells": nav.width,
        "depth_cells": nav.depth,
        "pixel": "column i = x cell, row j = z cell; world x = origin_x + (i + 0.5) cell_m, z = origin_z + (j + 0.5) cell_m",
        "values": {"255": "navigable", "96": "floor, not navigable", "0": "no floor"},
        "components": nav.component_cells.len(),
        "navigable_m2": nav.navigable.iter().filter(|&&n| n).count() as f32 * nav.cell_m * nav.cell_m,
        "largest_component_m2": nav.component_area_m2(1),
    });
    let json_path = out.with_extension("json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&sidecar)?)
        .with_context(|| format!("{}: cannot write", json_path.display()))?;
    println!("wrote {} and {}", out.display(), json_path.display());
    Ok(())
}

/// Size statistics of a suite's houses and episodes (`ferret scenes stats`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct SuiteStats {
    /// Houses.
    pub houses: usize,
    /// Episodes.
    pub episodes: usize,
    /// Rooms per house, mean.
    pub rooms_per_house: f64,
    /// Object instances per house, mean.
    pub objects_per_house: f64,
    /// Object instances per room, mean over houses.
    pub objects_per_room: f64,
    /// Navigable area of the start's component (m²), mean over episodes' houses.
    pub navigable_m2: f64,
    /// Start geodesic distance (m): mean and median over episodes.
    pub geodesic_m: (f64, f64),
    /// Geodesic over Euclidean distance to the nearest goal instance's centre, mean.
    pub geodesic_over_euclidean: f64,
}

/// Measures a suite's prepared houses and episodes.
pub fn suite_stats(suite: &crate::suite::Suite) -> SuiteStats {
    let prepared = crate::episodes::prepare(suite);
    let scenes = &prepared.library.scenes;
    let n = scenes.len().max(1) as f64;
    let rooms: usize = scenes.iter().map(|s| s.scene.rooms.len()).sum();
    let objects: usize = scenes.iter().map(|s| s.scene.objects.len()).sum();
    let mut geodesic: Vec<f64> = Vec::new();
    let (mut ratio, mut area) = (0.0, 0.0);
    for e in &prepared.episodes {
        let loaded = prepared.library.get(e.scene);
        let d = e.info_geodesic_m as f64;
        let start = glam::Vec2::new(e.start_position.x, e.start_position.z);
        let euclid = loaded
            .scene
            .objects
            .iter()
            .filter(|o| o.category == e.category)
            .map(|o| (glam::Vec2::new(o.bounds.centre.x, o.bounds.centre.z) - start).length())
            .fold(f32::INFINITY, f32::min) as f64;
        geodesic.push(d);
        ratio += d / euclid.max(0.1);
        let nav = &loaded.geometry.nav;
        area += nav.component_area_m2(nav.component_at(e.start_position)) as f64;
    }
    let m = prepared.episodes.len().max(1) as f64;
    geodesic.sort_by(f64::total_cmp);
    let median = geodesic
        .get(geodesic.len() / 2)
        .copied()
        .unwrap_or(f64::NAN);
    SuiteStats {
        houses: scenes.len(),
        episodes: prepared.episodes.len(),
        rooms_per_house: rooms as f64 / n,
        objects_per_house: objects as f64 / n,
        objects_per_room: objects as f64 / rooms.max(1) as f64,
        navigable_m2: area / m,
        geodesic_m: (geodesic.iter().sum::<f64>() / m, median),
        geodesic_over_euclidean: ratio / m,
    }
}

impl SuiteStats {
    /// The printed table.
    pub fn table(&self) -> String {
        format!(
            "houses {}  episodes {}\nrooms per house        {:.1}\nobjects per house      {:.1}\nobjects per room       {:.1}\nnavigable area (m²)    {:.1}  (the start's component, mean over episodes)\ngeodesic distance (m)  mean {:.2}, median {:.2}\ngeodesic / Euclidean   {:.2}  (to the nearest goal instance's centre)",
            self.houses,
            self.episodes,
            self.rooms_per_house,
            self.objects_per_house,
            self.objects_per_room,
            self.navigable_m2,
            self.geodesic_m.0,
            self.geodesic_m.1,
            self.geodesic_over_euclidean
        )
    }
}
