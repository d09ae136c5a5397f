//! `ferret bench …`: throughput figures for docs/BENCHMARKS.md.

use std::time::Instant;

use anyhow::Result;
use glam::Vec3;
use rayon::prelude::*;

use ferret_scenes::generate::{HouseConfig, generate_house};
use ferret_scenes::solid::CompileOptions;
use ferret_scenes::viewpoints::camera_basis;
use ferret_scenes::{Scene, SceneGeometry};

/// Primary camera rays of a pinhole camera at `eye` (W × H, HFOV in degrees), cast once each;
/// returns how many hit something (so the work cannot be optimised away).
pub fn cast_frame(
    geometry: &SceneGeometry,
    eye: Vec3,
    yaw: f32,
    width: usize,
    height: usize,
    hfov_deg: f32,
) -> usize {
    let (r, u, f) = camera_basis(yaw, 0.0);
    let fx = (width as f32 * 0.5) / (0.5 * hfov_deg.to_radians()).tan();
    let mut hits = 0;
    for v in 0..height {
        for c in 0..width {
            let x = (c as f32 + 0.5 - 0.5 * width as f32) / fx;
            let y = (0.5 * height as f32 - (v as f32 + 0.5)) / fx;
            let d = (f + r * x + u * y).normalize();
            hits += geometry.rays.cast_distance(eye, d, 10.0).is_some() as usize;
        }
    }
    hits
}

fn camera_poses(scene: &Scene, geometry: &SceneGeometry, n: usize) -> Vec<(Vec3, f32)> {
    let nav = &geometry.nav;
    let cells: Vec<usize> = (0..nav.component.len())
        .filter(|&k| nav.component[k] == 1)
        .collect();
    let _ = scene;
    (0..n)
        .map(|k| {
            let cell = cells[(k * 7919) % cells.len()];
            let p = nav.cell_centre(cell % nav.width, cell / nav.width);
            (p + Vec3::Y * 0.88, k as f32 * 0.7)
        })
        .collect()
}

/// `ferret bench scenes`: house generation rate and primary-ray rate on this machine.
pub fn scenes(houses: u64, threads: Option<usize>) -> Result<()> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()?;
    let config = HouseConfig::default();
    pool.install(|| -> Result<()> {
        let t = Instant::now();
        let results: Vec<_> = (0..houses).into_par_iter().map(|i| generate_house(&config, 1, i)).collect();
        let secs = t.elapsed().as_secs_f64();
        let ok: Vec<_> = results.into_iter().filter_map(Result::ok).collect();
        let drawn: u32 = ok.iter().map(|h| h.attempts).sum();
        let threads = rayon::current_num_threads();
        println!(
            "houses: {} in {:.2} s on {threads} threads = {:.1} houses/s ({:.2} ms per house per thread, validation included); {:.1}% passed validation first time",
            ok.len(),
            secs,
            ok.len() as f64 / secs,
            1e3 * secs * threads as f64 / ok.len() as f64,
            100.0 * ok.len() as f64 / drawn as f64
        );
        // Primary rays at the `fast` (160 × 120) and `habitat` (640 × 480) cameras, HFOV 79°.
        let house = &ok[0].scene;
        let geometry = SceneGeometry::build(house, CompileOptions::default(), config.body);
        for (w, h) in [(160usize, 120usize), (640, 480)] {
            let poses = camera_poses(house, &geometry, if w == 160 { 2000 } else { 200 });
            let t = Instant::now();
            let hits: usize = poses.par_iter().map(|&(eye, yaw)| cast_frame(&geometry, eye, yaw, w, h, 79.0)).sum();
            let secs = t.elapsed().as_secs_f64();
            let rays = (poses.len() * w * h) as f64;
            println!(
                "rays {w}x{h}: {:.2} M rays/s on {threads} threads ({:.1}% hit) against {} ({} boxes)",
                rays / secs / 1e6,
                100.0 * hits as f64 / rays,
                house.id,
                geometry.rays.len()
            );
        }
        Ok(())
    })
}
