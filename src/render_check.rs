//! The column caster against the reference BVH: the same frames cast both ways from random
//! navigable poses, compared pixel by pixel (depth, instance id, RGB), and both timed
//! (`ferret bench render`, and a smaller sample in `cargo test`).

use std::time::Instant;

use anyhow::{Result, anyhow};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use ferret_components::sensors::CameraRig;
use ferret_scenes::generate::{HouseConfig, generate_house};
use ferret_scenes::solid::CompileOptions;
use ferret_scenes::{RayCaster, Renderer, Scene, SceneGeometry, assets};
use ferret_systems::sense::render_frame;

/// The pitches frames are compared at (rad): Habitat's −30°, 0°, +30°.
pub const PITCHES: [f32; 3] = [
    -std::f32::consts::FRAC_PI_6,
    0.0,
    std::f32::consts::FRAC_PI_6,
];

/// How the column caster's frames differ from the reference's, over a sample.
#[derive(Clone, Debug, Default)]
pub struct RenderDiff {
    /// Frames compared.
    pub frames: u64,
    /// Pixels compared.
    pub pixels: u64,
    /// Largest depth difference (m).
    pub worst_depth_m: f32,
    /// Pixels whose instance id differs.
    pub id_mismatches: u64,
    /// Pixels whose RGB differs.
    pub rgb_mismatches: u64,
    /// The worst pixel: scene, eye, yaw, pitch, rig width, pixel index.
    pub worst: Option<(String, Vec3, f32, f32, u32, usize)>,
}

impl RenderDiff {
    /// Whether every pixel agrees (depth within 1e-4 m, ids and RGB equal).
    pub fn exact(&self) -> bool {
        self.worst_depth_m <= 1e-4 && self.id_mismatches == 0 && self.rgb_mismatches == 0
    }

    fn merge(mut self, o: RenderDiff) -> RenderDiff {
        self.frames += o.frames;
        self.pixels += o.pixels;
        self.id_mismatches += o.id_mismatches;
        self.rgb_mismatches += o.rgb_mismatches;
        if o.worst_depth_m > self.worst_depth_m || self.worst.is_none() {
            self.worst_depth_m = self.worst_depth_m.max(o.worst_depth_m);
            self.worst = o.worst.or(self.worst);
        }
        self
    }
}

/// A frame's buffers.
struct Frame {
    depth: Vec<f32>,
    ids: Vec<u32>,
    rgb: Vec<u8>,
}

fn cast(rays: &RayCaster, rig: &CameraRig, eye: Vec3, yaw: f32, pitch: f32) -> Frame {
    let n = rig.pixels();
    let mut f = Frame {
        depth: vec![0.0; n],
        ids: vec![0; n],
        rgb: vec![0; 3 * n],
    };
    let buffers = (
        Some(f.depth.as_mut_slice()),
        Some(f.ids.as_mut_slice()),
        Some(f.rgb.as_mut_slice()),
    );
    render_frame(rays, rig, eye, yaw, pitch, buffers.0, buffers.1, buffers.2);
    f
}

/// Random camera poses on a scene's navigable cells: `(eye, yaw, pitch)`.
pub fn random_poses(
    geometry: &SceneGeometry,
    rig: &CameraRig,
    n: usize,
    seed: u64,
) -> Vec<(Vec3, f32, f32)> {
    let nav = &geometry.nav;
    let cells: Vec<usize> = (0..nav.navigable.len())
        .filter(|&k| nav.navigable[k])
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|k| {
            let cell = cells[rng.random_range(0..cells.len())];
            let p = nav.cell_centre(cell % nav.width, cell / nav.width);
            let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            (p + Vec3::Y * rig.height_m, yaw, PITCHES[k % PITCHES.len()])
        })
        .collect()
}

/// Casts `frames` frames per rig of one scene both ways and compares them.
pub fn compare_scene(
    name: &str,
    scene: &Scene,
    rigs: &[(CameraRig, usize)],
    seed: u64,
) -> RenderDiff {
    let geometry =
        SceneGeometry::build_for_validation(scene, CompileOptions::default(), Default::default());
    let columns = RayCaster::new(&geometry.boxes);
    let reference = RayCaster::new(&geometry.boxes).with_renderer(Renderer::Reference);
    let mut diff = RenderDiff::default();
    for (r, (rig, frames)) in rigs.iter().enumerate() {
        let poses = random_poses(&geometry, rig, *frames, seed ^ (r as u64) << 32);
        let d = poses
            .par_iter()
            .map(|&(eye, yaw, pitch)| {
                let (a, b) = (
                    cast(&columns, rig, eye, yaw, pitch),
                    cast(&reference, rig, eye, yaw, pitch),
                );
                let mut d = RenderDiff {
                    frames: 1,
                    pixels: a.depth.len() as u64,
                    ..Default::default()
                };
                for k in 0..a.depth.len() {
                    let dd = (a.depth[k] - b.depth[k]).abs();
                    if dd > d.worst_depth_m || d.worst.is_none() {
                        d.worst_depth_m = d.worst_depth_m.max(dd);
                        d.worst = Some((name.to_string(), eye, yaw, pitch, rig.width, k));
                    }
                    d.id_mismatches += (a.ids[k] != b.ids[k]) as u64;
                    d.rgb_mismatches += (a.rgb[3 * k..3 * k + 3] != b.rgb[3 * k..3 * k + 3]) as u64;
                }
                d
            })
            .reduce(RenderDiff::default, RenderDiff::merge);
        diff = diff.merge(d);
    }
    diff
}

/// The scenes of a check: `houses` generated houses (default configuration, seed 1) and the
/// hand-made scenes.
pub fn check_scenes(houses: u64) -> Result<Vec<(String, Scene)>> {
    let config = HouseConfig::default();
    let mut out = Vec::new();
    for i in 0..houses {
        let h = generate_house(&config, 1, i).map_err(|e| anyhow!("house {i}: {e}"))?;
        out.push((h.scene.id.clone(), h.scene));
    }
    for (name, _) in assets::HAND_MADE {
        let scene = assets::hand_made(name).expect("listed")?;
        out.push((name.to_string(), scene));
    }
    Ok(out)
}

/// `ferret bench render`: the exactness check over `houses` houses and the hand-made scenes
/// (`frames` frames per scene at the `fast` camera, a tenth of that at `habitat`), then the
/// primary-ray rate of both casters at both cameras on level frames.
pub fn bench(houses: u64, frames: usize, threads: Option<usize>) -> Result<()> {
    crate::runner::init_thread_pools(threads);
    let scenes = check_scenes(houses)?;
    let rigs = [
        (CameraRig::FAST, frames),
        (CameraRig::HABITAT, (frames / 10).max(1)),
    ];
    let t = Instant::now();
    let diff = scenes
        .iter()
        .enumerate()
        .map(|(i, (name, scene))| compare_scene(name, scene, &rigs, i as u64))
        .fold(RenderDiff::default(), RenderDiff::merge);
    println!(
        "exactness: {} frames ({} pixels) in {} scenes at pitches −30°, 0°, +30° and both cameras in {:.0} s: worst depth difference {:.2e} m, {} instance-id and {} RGB mismatches — {}",
        diff.frames,
        diff.pixels,
        scenes.len(),
        t.elapsed().as_secs_f64(),
        diff.worst_depth_m,
        diff.id_mismatches,
        diff.rgb_mismatches,
        if diff.exact() { "exact" } else { "NOT exact" }
    );
    if let Some((scene, eye, yaw, pitch, w, k)) = &diff.worst {
        println!(
            "  worst pixel: {scene} eye {eye} yaw {yaw:.4} pitch {pitch:.4} width {w} pixel {k}"
        );
    }
    let (_, scene) = &scenes[0];
    let geometry =
        SceneGeometry::build_for_validation(scene, CompileOptions::default(), Default::default());
    let threads = rayon::current_num_threads();
    for rig in [CameraRig::FAST, CameraRig::HABITAT] {
        let n = if rig.width == 160 { 2000 } else { 200 };
        let poses: Vec<(Vec3, f32)> = random_poses(&geometry, &rig, n, 7)
            .into_iter()
            .map(|(eye, yaw, _)| (eye, yaw))
            .collect();
        for renderer in [Renderer::Reference, Renderer::Columns] {
            let rays = RayCaster::new(&geometry.boxes).with_renderer(renderer);
            let t = Instant::now();
            let hits: usize = poses
                .par_iter()
                .map(|&(eye, yaw)| crate::bench::cast_frame(&rays, &rig, eye, yaw))
                .sum();
            let secs = t.elapsed().as_secs_f64();
            let rays_n = (poses.len() * rig.pixels()) as f64;
            println!(
                "rays {}x{} {:?}: {:.1} M rays/s on {threads} threads ({:.1}% hit, {} boxes)",
                rig.width,
                rig.height,
                renderer,
                rays_n / secs / 1e6,
                100.0 * hits as f64 / rays_n,
                geometry.boxes.len()
            );
        }
    }
    Ok(())
}
