//! Replays: one animated GIF per episode, a frame per agent-step plus the end — the agent's
//! view (an RGB frame from the suite camera) beside the top-down map as it grows (obstacles,
//! explored floor, frontiers, value layer, trajectory, current goal, the true target's box),
//! with the step, the action and the last VLM question and answer as captions. The same
//! drawing, for the last frame only, is `ferret episodes render`'s picture.
//!
//! Recording only reads the world, so a replayed episode ends as it did in its run.

use std::collections::{BTreeSet, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Mutex;

use anyhow::{Result, anyhow};
use bevy_app::App;
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::IntoScheduleConfigs;
use ferret_components::agent::{AgentPose, CameraPitch, NextAction, Odometry, Trajectory};
use ferret_components::episode::{Episode, EpisodeEnded, EpisodeResult};
use ferret_components::grid::{Cell, GridFrame, GridWindow, MAP_CELL_M, TiledGrid};
use ferret_components::maps::{ExploredMap, Frontiers, MapFrame, ObstacleMap, ValueLayers};
use ferret_components::planning::NavGoal;
use ferret_components::scene_library::SceneLibrary;
use ferret_components::sensors::{CameraRig, SuiteCamera};
use ferret_components::vlm::{VlmReply, VlmRequest};
use ferret_systems::measure::Outcome;
use ferret_systems::strategies::PeanutState;
use ferret_systems::strategies::peanut_input::pixel_of;
use ferret_systems::vlm::topview::{TopViewSpec, draw_top_view};
use glam::{Vec2, Vec3};
use image::{Rgb, RgbImage};
use plotters::prelude::*;

use crate::episodes::PreparedSuite;
use crate::runner::{RunOptions, run_prepared};
use crate::suite::Suite;

/// Which episodes of a run get replays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReplaySelection {
    /// Episodes that did not succeed.
    Failures,
    /// Every episode.
    All,
    /// The first N (episode, strategy) pairs in id order.
    First(usize),
}

impl FromStr for ReplaySelection {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text {
            "failures" => Ok(ReplaySelection::Failures),
            "all" => Ok(ReplaySelection::All),
            n => n
                .parse()
                .map(ReplaySelection::First)
                .map_err(|_| format!("`{text}` is not `failures`, `all` or a number of episodes")),
        }
    }
}

impl ReplaySelection {
    /// The (episode id, strategy label) pairs of `results` it selects, in id order.
    pub fn select(&self, results: &[EpisodeResult]) -> Vec<(String, String)> {
        let mut keys: Vec<(String, String)> = results
            .iter()
            .filter(|r| r.status == "ok")
            .filter(|r| *self != ReplaySelection::Failures || r.success < 0.5)
            .map(|r| (r.episode_id.clone(), r.strategy.clone()))
            .collect();
        keys.sort();
        if let ReplaySelection::First(n) = self {
            keys.truncate(*n);
        }
        keys
    }
}

/// File name of an episode's replay: `<scene>_<index>__<strategy>.gif`.
pub fn replay_file_name(episode_id: &str, strategy: &str) -> String {
    format!("{}__{strategy}.gif", episode_id.replace([':', '/'], "_"))
}

/// What to write for a recorded episode.
#[derive(Clone, Debug)]
enum Output {
    /// An animated GIF, every step.
    Gif(PathBuf),
    /// A PNG of the last frame only.
    LastFrame(PathBuf),
    /// Writing failed (reported once); nothing more is drawn.
    Failed,
}

/// What the map panel draws on.
enum MapPanel {
    /// The agent's own map: the map cells shown (the whole house with a margin).
    AgentMap(GridWindow),
    /// The ground-truth floor plan at the map's scale, for agents that keep no map, and the
    /// world XZ of its pixel (0, 0) corner.
    FloorPlan(RgbImage, Vec2),
}

/// Pixel layout of one episode's frames, fixed at its start so every frame has one size.
struct Layout {
    /// The map panel.
    panel: MapPanel,
    /// Picture pixels per map cell.
    px_per_cell: u32,
}

/// One episode being recorded.
struct Recording {
    output: Output,
    encoder: Option<gif::Encoder<BufWriter<File>>>,
    layout: Layout,
    /// Frames written.
    frames: u32,
    /// The agent-step of the last frame written.
    last_step: Option<u32>,
    /// The last VLM question and answer.
    caption: String,
}

/// What recording wrote: (file, frames) per episode, or the error naming it.
type Written = std::sync::Arc<Mutex<Vec<Result<(PathBuf, u32), String>>>>;

/// The recorder: the episodes to record, their recordings, and what was written.
#[derive(Resource, Default)]
struct Recorder {
    wanted: HashMap<(String, String), Output>,
    recordings: HashMap<Entity, Recording>,
    /// (file, frames) written, and errors by episode.
    written: Written,
}

/// Picture pixels of the longer side of the map panel.
const MAP_PANEL_PX: u32 = 480;
/// View panel: the camera frame scaled to this width (px).
const VIEW_PANEL_PX: u32 = 320;
/// Title strip and caption strip heights (px).
const TITLE_PX: u32 = 30;
const CAPTION_PX: u32 = 64;
/// GIF frame delay (1/100 s): 10 frames a second.
const FRAME_DELAY_CS: u16 = 10;

/// Left edge of the map panel in a frame (px).
pub const MAP_PANEL_X: u32 = VIEW_PANEL_PX + 20;
/// Colour of frontiers (beyond the top view's own palette: unknown white, free pale green,
/// obstacle dark grey, objects and agent red).
pub const FRONTIER: [u8; 3] = [255, 170, 0];
/// Colour of the trajectory.
pub const PATH: [u8; 3] = [0, 140, 70];
/// Colour of the current goal cells.
pub const GOAL: [u8; 3] = [230, 0, 200];

/// Heat-map colour of a value in [0, 1] (pale yellow → red), light enough that the floor,
/// walls and frontiers stay visible under it.
pub fn heat(v: f32) -> [u8; 3] {
    let t = v.clamp(0.0, 1.0);
    let g = (235.0 - 150.0 * t).round() as u8;
    [255, g, g - 65]
}

/// Whether a pixel is one of [`heat`]'s colours.
pub fn is_heat(p: [u8; 3]) -> bool {
    p[0] == 255 && (85..=235).contains(&p[1]) && p[1] as i16 - p[2] as i16 == 65
}

impl Layout {
    /// The whole house (bounds with a 0.5 m margin) in the map frame, at a scale that fits
    /// the panel; with the floor plan for agents without a map.
    fn new(
        scene: &ferret_scenes::Scene,
        geometry: &ferret_scenes::SceneGeometry,
        frame: Option<&GridFrame>,
    ) -> Layout {
        let (lo, hi) = scene.bounds_xz();
        let (lo, hi) = (lo - Vec2::splat(0.5), hi + Vec2::splat(0.5));
        let side_cells = ((hi - lo).max_element() / MAP_CELL_M).ceil() as u32;
        let px_per_cell = (MAP_PANEL_PX / side_cells.max(1)).max(1);
        let panel = match frame {
            Some(f) => {
                let a = f.cell_of(Vec3::new(lo.x, 0.0, lo.y));
                let b = f.cell_of(Vec3::new(hi.x, 0.0, hi.y));
                MapPanel::AgentMap(GridWindow {
                    r0: a.r,
                    c0: a.c,
                    rows: b.r - a.r + 1,
                    cols: b.c - a.c + 1,
                })
            }
            None => {
                let px_per_m = px_per_cell as f32 / MAP_CELL_M;
                let plan = ferret_scenes::render::render_top_down(scene, geometry, px_per_m);
                // The floor plan's own legend strip is left off: the frame has a legend.
                let h = plan.height() - ferret_scenes::render::LEGEND_PX;
                let plan = image::imageops::crop_imm(&plan, 0, 0, plan.width(), h).to_image();
                MapPanel::FloorPlan(plan, lo)
            }
        };
        Layout { panel, px_per_cell }
    }

    /// Map panel size (px).
    fn map_size(&self) -> (u32, u32) {
        match &self.panel {
            MapPanel::FloorPlan(p, _) => (p.width(), p.height()),
            MapPanel::AgentMap(w) => (
                w.cols as u32 * self.px_per_cell,
                w.rows as u32 * self.px_per_cell,
            ),
        }
    }

    /// Frame size (px).
    fn frame_size(&self, rig: &CameraRig) -> (u32, u32) {
        let (mw, _) = self.map_size();
        (VIEW_PANEL_PX + mw + 30, self.caption_y(rig) + CAPTION_PX)
    }

    /// Top of the caption lines: below the map's scale bar and the view's legend (px).
    fn caption_y(&self, rig: &CameraRig) -> u32 {
        let (_, mh) = self.map_size();
        let view_h = VIEW_PANEL_PX * rig.height / rig.width.max(1);
        TITLE_PX + mh.max(view_h + 120) + 30
    }

    /// Metres per map pixel.
    fn metres_per_px(&self) -> f32 {
        MAP_CELL_M / self.px_per_cell as f32
    }
}

/// What one frame shows.
struct FrameText {
    title: String,
    caption: String,
}

/// The agent's layers a frame draws, when it keeps a map.
struct MapLayers<'a> {
    frame: &'a GridFrame,
    explored: &'a TiledGrid<bool>,
    obstacle: &'a TiledGrid<bool>,
    frontiers: Option<&'a Frontiers>,
    value: Option<TiledGrid<f32>>,
    goal: Option<&'a NavGoal>,
}

/// Draws the map panel.
fn draw_map(
    layout: &Layout,
    scene: &ferret_scenes::Scene,
    category: ferret_scenes::Category,
    trajectory: &[Vec3],
    layers: Option<&MapLayers>,
) -> RgbImage {
    match (&layout.panel, layers) {
        (MapPanel::AgentMap(w), Some(m)) => {
            let w = *w;
            let mut areas: Vec<(Vec<Cell>, [u8; 3])> = Vec::new();
            if let Some(value) = &m.value {
                value.for_each_in_window(&w, |c, v| {
                    if v > 0.0 && !m.obstacle.get(c) {
                        areas.push((vec![c], heat(v)));
                    }
                });
            }
            if let Some(f) = m.frontiers {
                for c in &f.clusters {
                    areas.push((c.members.clone(), FRONTIER));
                }
            }
            areas.push((
                trajectory.iter().map(|p| m.frame.cell_of(*p)).collect(),
                PATH,
            ));
            if let Some(g) = m.goal {
                areas.push((g.cells.clone(), GOAL));
            }
            let targets: Vec<(ferret_scenes::Category, Vec<Cell>)> = scene
                .objects
                .iter()
                .filter(|o| o.category == category)
                .map(|o| {
                    let cells = o
                        .bounds
                        .footprint()
                        .iter()
                        .map(|p| m.frame.cell_of(Vec3::new(p.x, 0.0, p.y)))
                        .collect();
                    (category, cells)
                })
                .collect();
            let agent = trajectory
                .last()
                .map_or(Cell::new(0, 0), |p| m.frame.cell_of(*p));
            let map = draw_top_view(&TopViewSpec {
                explored: m.explored,
                obstacle: m.obstacle,
                frame: m.frame,
                window: w,
                px_per_cell: layout.px_per_cell,
                agent,
                areas: &areas,
                objects: &targets,
                markers: &[],
            });
            RgbImage::from_raw(map.width, map.height, map.rgb).expect("top view of its size")
        }
        (MapPanel::FloorPlan(plan, origin), _) => {
            let mut img = plan.clone();
            let px_per_m = 1.0 / layout.metres_per_px();
            let to_px = |p: Vec2| (p - *origin) * px_per_m;
            for o in scene.objects.iter().filter(|o| o.category == category) {
                let fp = o.bounds.footprint();
                let (a, b) = fp.iter().fold(
                    (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY)),
                    |(a, b), p| (a.min(*p), b.max(*p)),
                );
                outline(&mut img, to_px(a), to_px(b), [214, 39, 40]);
            }
            for p in trajectory {
                dot(&mut img, to_px(Vec2::new(p.x, p.z)), 1.5, PATH);
            }
            if let Some(p) = trajectory.last() {
                dot(&mut img, to_px(Vec2::new(p.x, p.z)), 5.0, [214, 39, 40]);
            }
            img
        }
        // An agent that kept a map when its recording began keeps it.
        (MapPanel::AgentMap(w), None) => RgbImage::new(
            w.cols as u32 * layout.px_per_cell,
            w.rows as u32 * layout.px_per_cell,
        ),
    }
}

fn dot(img: &mut RgbImage, c: Vec2, r: f32, colour: [u8; 3]) {
    let (x0, x1) = ((c.x - r).floor() as i64, (c.x + r).ceil() as i64);
    let (y0, y1) = ((c.y - r).floor() as i64, (c.y + r).ceil() as i64);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let d = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - c;
            if d.length() <= r
                && x >= 0
                && y >= 0
                && (x as u32) < img.width()
                && (y as u32) < img.height()
            {
                img.put_pixel(x as u32, y as u32, Rgb(colour));
            }
        }
    }
}

fn outline(img: &mut RgbImage, a: Vec2, b: Vec2, colour: [u8; 3]) {
    let (x0, y0) = (a.x.floor().max(0.0) as u32, a.y.floor().max(0.0) as u32);
    let (x1, y1) = (
        (b.x.ceil() as u32).min(img.width().saturating_sub(1)),
        (b.y.ceil() as u32).min(img.height().saturating_sub(1)),
    );
    for x in x0..=x1 {
        for y in [y0, y1] {
            img.put_pixel(x, y, Rgb(colour));
        }
    }
    for y in y0..=y1 {
        for x in [x0, x1] {
            img.put_pixel(x, y, Rgb(colour));
        }
    }
}

/// The view panel: an RGB frame from the camera at the agent's pose, scaled up.
fn draw_view(
    rays: &ferret_scenes::raycast::RayCaster,
    rig: &CameraRig,
    pose: &AgentPose,
    pitch: f32,
) -> RgbImage {
    let n = rig.pixels();
    let mut rgb = vec![0u8; 3 * n];
    ferret_systems::sense::render_frame(
        rays,
        rig,
        pose.position + Vec3::Y * rig.height_m,
        pose.yaw,
        pitch,
        None,
        None,
        Some(&mut rgb),
    );
    let img = RgbImage::from_raw(rig.width, rig.height, rgb).expect("frame of the rig's size");
    let h = VIEW_PANEL_PX * rig.height / rig.width.max(1);
    image::imageops::resize(&img, VIEW_PANEL_PX, h, image::imageops::FilterType::Nearest)
}

/// Composes a frame: title, view, map, legend, scale bar, captions.
fn compose(
    layout: &Layout,
    rig: &CameraRig,
    view: &RgbImage,
    map: &RgbImage,
    text: &FrameText,
    has_map: bool,
) -> RgbImage {
    let (w, h) = layout.frame_size(rig);
    let mut frame = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    image::imageops::replace(&mut frame, view, 10, TITLE_PX as i64);
    let map_x = MAP_PANEL_X as i64;
    image::imageops::replace(&mut frame, map, map_x, TITLE_PX as i64);
    let legend: Vec<(&str, [u8; 3])> = if has_map {
        vec![
            ("explored floor", ferret_systems::vlm::topview::FREE),
            ("obstacle", ferret_systems::vlm::topview::OBSTACLE),
            ("frontier", FRONTIER),
            ("value (low → high)", heat(0.7)),
            ("trajectory", PATH),
            ("current goal", GOAL),
            ("target box, agent", ferret_systems::vlm::topview::OBJECT),
        ]
    } else {
        vec![
            ("ground-truth floor plan (no agent map)", [220, 220, 220]),
            ("trajectory", PATH),
            ("target box, agent", [214, 39, 40]),
        ]
    };
    let (mw, mh) = map.dimensions();
    let view_h = view.height();
    let mut buf = frame.into_raw();
    {
        crate::charts::register_font();
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let font = |s: u32| ("sans-serif", s).into_font();
        let _ = root.draw_text(&text.title, &font(17).color(&BLACK), (10, 7));
        // Legend below the view.
        let mut y = (TITLE_PX + view_h + 10) as i32;
        for (label, c) in &legend {
            let _ = root.draw(&Rectangle::new(
                [(10, y), (24, y + 12)],
                RGBColor(c[0], c[1], c[2]).filled(),
            ));
            let _ = root.draw(&Rectangle::new(
                [(10, y), (24, y + 12)],
                BLACK.stroke_width(1),
            ));
            let _ = root.draw_text(label, &font(13).color(&BLACK), (30, y - 1));
            y += 16;
        }
        // Scale bar under the map, at most a third of its width.
        let px_per_m = 1.0 / layout.metres_per_px();
        let metres = ferret_scenes::render::scale_bar_m(px_per_m, mw as f32 / 3.0);
        let (x0, yb) = (map_x as i32 + 4, (TITLE_PX + mh) as i32 + 8);
        let x1 = x0 + (metres * px_per_m).round() as i32;
        let _ = root.draw(&Rectangle::new([(x0, yb), (x1, yb + 5)], BLACK.filled()));
        let _ = root.draw_text(
            &format!("{metres:.0} m"),
            &font(13).color(&BLACK),
            (x1 + 6, yb - 4),
        );
        let cap_y = layout.caption_y(rig) as i32;
        for (k, line) in wrap(&text.caption, (w as usize - 20) / 7)
            .iter()
            .take(3)
            .enumerate()
        {
            let _ = root.draw_text(
                line,
                &font(13).color(&RGBColor(40, 40, 40)),
                (10, cap_y + 18 * k as i32),
            );
        }
        let _ = root.present();
    }
    RgbImage::from_raw(w, h, buf).expect("frame buffer of its size")
}

/// Splits text into lines of at most `width` characters at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let last = lines.last_mut().expect("one line");
        if !last.is_empty() && last.chars().count() + 1 + word.chars().count() > width {
            lines.push(word.to_string());
        } else {
            if !last.is_empty() {
                last.push(' ');
            }
            last.push_str(word);
        }
    }
    lines
}

/// The GIF palette: a 6 × 6 × 6 colour cube and 40 greys.
fn palette() -> Vec<u8> {
    let mut p = Vec::with_capacity(256 * 3);
    for r in 0..6u32 {
        for g in 0..6u32 {
            for b in 0..6u32 {
                p.extend([(r * 51) as u8, (g * 51) as u8, (b * 51) as u8]);
            }
        }
    }
    for k in 0..40u32 {
        let v = (k * 255 / 39) as u8;
        p.extend([v, v, v]);
    }
    p
}

/// Palette index of a colour: greys to the grey ramp, the rest to the nearest cube colour.
fn palette_index(c: [u8; 3]) -> u8 {
    let q = |v: u8| ((v as u32 * 5 + 127) / 255) as u8;
    if c[0] == c[1] && c[1] == c[2] {
        return 216 + ((c[0] as u32 * 39 + 127) / 255) as u8;
    }
    q(c[0]) * 36 + q(c[1]) * 6 + q(c[2])
}

/// Short text of a VLM exchange: the question's kind and the answer (or why there is none).
fn exchange_caption(step: u32, request: &VlmRequest, reply: &VlmReply) -> String {
    let kind = format!("{:?}", request.query);
    let kind = kind
        .split(['(', ' ', '{'])
        .next()
        .unwrap_or("question")
        .to_string();
    let answer = match (&reply.answer, &reply.error) {
        (Some(a), _) => format!("{a:?}"),
        (None, Some(e)) => format!("no answer ({e})"),
        (None, None) => "no answer".into(),
    };
    let answer: String = answer.chars().take(220).collect();
    format!("VLM at step {step}: {kind} → {answer}")
}

/// Books the VLM exchanges of recorded agents as their caption (Reason, Receive).
fn record_vlm_captions(
    mut recorder: ResMut<Recorder>,
    replies: Query<(&VlmRequest, &VlmReply), Added<VlmReply>>,
) {
    for (request, reply) in &replies {
        if let Some(rec) = recorder.recordings.get_mut(&request.agent) {
            rec.caption = exchange_caption(request.issued_at_step, request, reply);
        }
    }
}

type FrameQuery<'a> = (
    Entity,
    &'a Episode,
    (
        &'a AgentPose,
        &'a CameraPitch,
        &'a Odometry,
        &'a Trajectory,
        &'a NextAction,
    ),
    Option<(&'a MapFrame, &'a ExploredMap, &'a ObstacleMap)>,
    (
        Option<&'a Frontiers>,
        Option<&'a ValueLayers>,
        Option<&'a NavGoal>,
        Option<&'a PeanutState>,
        Option<&'a CameraRig>,
    ),
);

/// A recorded agent's state as one frame (with `outcome`: the episode's end).
fn frame_of(
    rec: &Recording,
    item: &FrameQuery,
    library: &SceneLibrary,
    suite_rig: &CameraRig,
    outcome: Option<&EpisodeResult>,
) -> RgbImage {
    let (
        _,
        episode,
        (pose, pitch, odo, trajectory, next),
        maps,
        (frontiers, values, goal, peanut, rig),
    ) = item;
    let entry = library.get(episode.spec.scene);
    let rig = rig.copied().unwrap_or(*suite_rig);
    let layers = maps.map(|(frame, explored, obstacle)| MapLayers {
        frame: &frame.0,
        explored: &explored.0,
        obstacle: &obstacle.0,
        frontiers: *frontiers,
        value: peanut
            .and_then(|p| p.prediction.as_ref())
            .map(|(w, px)| prediction_layer(w, px))
            .or_else(|| values.map(|v| v.value.clone())),
        goal: *goal,
    });
    let map = draw_map(
        &rec.layout,
        &entry.scene,
        episode.spec.category,
        &trajectory.0,
        layers.as_ref(),
    );
    let view = draw_view(&entry.geometry.rays, &rig, pose, pitch.0);
    let head = format!(
        "{} · {} · find {}",
        episode.spec.key.id(),
        episode.strategy_label,
        episode.spec.category.name()
    );
    let title = match outcome {
        Some(r) => format!(
            "{head} · {} after {} steps · SPL {:.2}",
            if r.success > 0.5 {
                "success".to_string()
            } else {
                format!("failure ({})", r.failure_mode.map_or("—", |m| m.name()))
            },
            r.num_steps,
            r.spl
        ),
        None => format!(
            "{head} · step {} · action {}",
            odo.steps,
            next.0.map_or(
                "—",
                ferret_systems::vlm::protocol::escape_plan::habitat_name
            )
        ),
    };
    let caption = if rec.caption.is_empty() {
        format!("geodesic start distance {:.1} m", episode.d0_m)
    } else {
        rec.caption.clone()
    };
    compose(
        &rec.layout,
        &rig,
        &view,
        &map,
        &FrameText { title, caption },
        layers.is_some(),
    )
}

/// PEANUT's last prediction of the target as a value layer on its map cells, scaled to its
/// maximum (the probabilities are small where goals are rare).
fn prediction_layer(window: &GridWindow, pixels: &[f32]) -> TiledGrid<f32> {
    let mut layer = TiledGrid::new();
    let max = pixels.iter().copied().fold(0.0f32, f32::max).max(1e-6);
    for k in 0..window.area() {
        let cell = window.cell(k);
        if let Some(p) = pixel_of(window, cell) {
            layer.set(cell, pixels[p] / max);
        }
    }
    layer
}

impl Recording {
    /// Appends a frame to the GIF.
    fn push(&mut self, img: &RgbImage) -> Result<(), String> {
        let (w, h) = img.dimensions();
        if self.encoder.is_none()
            && let Output::Gif(path) = &self.output
        {
            let file = File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
            let mut enc = gif::Encoder::new(BufWriter::new(file), w as u16, h as u16, &palette())
                .map_err(|e| format!("{}: {e}", path.display()))?;
            enc.set_repeat(gif::Repeat::Infinite)
                .map_err(|e| format!("{}: {e}", path.display()))?;
            self.encoder = Some(enc);
        }
        if let Some(enc) = &mut self.encoder {
            let indices: Vec<u8> = img.pixels().map(|p| palette_index(p.0)).collect();
            let mut frame = gif::Frame::from_indexed_pixels(w as u16, h as u16, indices, None);
            frame.delay = FRAME_DELAY_CS;
            enc.write_frame(&frame)
                .map_err(|e| format!("GIF frame: {e}"))?;
        }
        self.frames += 1;
        Ok(())
    }
}

/// Starts recordings of wanted agents and writes a frame for every agent about to act
/// (Act, before `apply_actions`): frame k is the state after k actions, with action k + 1.
fn record_step_frames(
    mut recorder: ResMut<Recorder>,
    library: Res<SceneLibrary>,
    camera: Res<SuiteCamera>,
    agents: Query<FrameQuery, Without<EpisodeEnded>>,
) {
    let recorder = &mut *recorder;
    for item in &agents {
        let (entity, episode, (_, _, odo, _, next), maps, _) = &item;
        let key = (episode.spec.key.id(), episode.strategy_label.clone());
        if !recorder.recordings.contains_key(entity) {
            let Some(output) = recorder.wanted.remove(&key) else {
                continue;
            };
            let entry = library.get(episode.spec.scene);
            let layout = Layout::new(&entry.scene, &entry.geometry, maps.map(|m| &m.0.0));
            recorder.recordings.insert(
                *entity,
                Recording {
                    output,
                    encoder: None,
                    layout,
                    frames: 0,
                    last_step: None,
                    caption: String::new(),
                },
            );
        }
        let Some(rec) = recorder.recordings.get_mut(entity) else {
            continue;
        };
        if next.0.is_none()
            || rec.last_step.is_some_and(|s| s >= odo.steps)
            || !matches!(rec.output, Output::Gif(_))
        {
            continue;
        }
        rec.last_step = Some(odo.steps);
        let img = frame_of(rec, &item, &library, &camera.0, None);
        if let Err(e) = rec.push(&img) {
            recorder
                .written
                .lock()
                .expect("recorder lock")
                .push(Err(format!("episode {}: {e}", key.0)));
            rec.encoder = None;
            rec.output = Output::Failed;
        }
    }
}

/// Writes the last frame (the state after the last action, with the outcome) of agents whose
/// episode just ended, and closes their files (Measure, after `end_episodes`).
fn record_final_frames(
    mut recorder: ResMut<Recorder>,
    library: Res<SceneLibrary>,
    camera: Res<SuiteCamera>,
    agents: Query<(FrameQuery, &Outcome), Added<EpisodeEnded>>,
) {
    let written = recorder.written.clone();
    for (item, outcome) in &agents {
        let Some(mut rec) = recorder.recordings.remove(&item.0) else {
            continue;
        };
        if matches!(rec.output, Output::Failed) {
            continue;
        }
        let img = frame_of(&rec, &item, &library, &camera.0, Some(&outcome.0));
        let result = match rec.output.clone() {
            Output::Gif(path) => rec.push(&img).map(|_| {
                drop(rec.encoder.take());
                (path, rec.frames)
            }),
            Output::Failed => unreachable!("failed recordings are skipped above"),
            Output::LastFrame(path) => img
                .save(&path)
                .map(|_| (path.clone(), 1))
                .map_err(|e| format!("{}: {e}", path.display())),
        };
        written
            .lock()
            .expect("recorder lock")
            .push(result.map_err(|e| format!("episode {}: {e}", item.1.spec.key.id())));
    }
}

/// Adds the recorder and its systems to an app.
fn add_recorder(app: &mut App, recorder: Recorder) {
    app.insert_resource(recorder);
    app.add_systems(
        ferret_systems::Step,
        (
            record_vlm_captions.in_set(ferret_systems::ReasonSet::Receive),
            record_step_frames
                .in_set(ferret_systems::StepSet::Act)
                .before(ferret_systems::physics::apply_actions),
            record_final_frames
                .in_set(ferret_systems::StepSet::Measure)
                .after(ferret_systems::measure::end_episodes),
        ),
    );
}

/// Runs `keys` (episode id, strategy label) of `suite` again, recording each as `output(key)`;
/// returns the files written with their frame counts, and the errors by episode.
fn record(
    suite: &Suite,
    keys: &[(String, String)],
    output: impl Fn(&(String, String)) -> Output,
    vlm: &crate::runner::VlmOptions,
) -> Result<Vec<Result<(PathBuf, u32), String>>> {
    let mut suite = suite.clone();
    let labels: BTreeSet<&str> = keys.iter().map(|k| k.1.as_str()).collect();
    suite.strategies.retain(|s| labels.contains(s.label()));
    for l in &labels {
        if !suite.strategies.iter().any(|s| s.label() == *l) {
            // Any registered strategy by name, with its default parameters (an unknown name
            // is reported by the runner).
            suite.strategies.push(crate::suite::StrategySpec {
                name: l.to_string(),
                label: None,
                params: ron::Value::Unit,
            });
        }
    }
    let prepared = crate::episodes::prepare(&suite);
    let ids: BTreeSet<&str> = keys.iter().map(|k| k.0.as_str()).collect();
    let episodes: Vec<_> = prepared
        .episodes
        .iter()
        .filter(|e| ids.contains(e.key.id().as_str()))
        .cloned()
        .collect();
    if let Some(missing) = ids
        .iter()
        .find(|id| !episodes.iter().any(|e| e.key.id() == **id))
    {
        return Err(anyhow!("suite {}: no episode `{missing}`", suite.name));
    }
    let run = PreparedSuite {
        library: prepared.library.clone(),
        episodes,
        problems: Vec::new(),
        timings: Default::default(),
        habitat: None,
    };
    let recorder = Recorder {
        wanted: keys.iter().map(|k| (k.clone(), output(k))).collect(),
        ..Default::default()
    };
    let written: Written = recorder.written.clone();
    let dir = std::env::temp_dir().join(format!(
        "ferret-replay-{}-{:016x}",
        std::process::id(),
        crate::runner::stable_hash(&[format!("{keys:?}").as_bytes()])
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let options = RunOptions {
        vlm: vlm.clone(),
        // Only the pairs asked for, not every episode with every strategy.
        jobs: Some(std::sync::Arc::new(keys.iter().cloned().collect())),
        ..Default::default()
    };
    let ran = run_prepared(&suite, run, &dir, &options, move |app| {
        add_recorder(app, recorder)
    });
    let _ = std::fs::remove_dir_all(&dir);
    ran?;
    let mut out = written.lock().map_err(|_| anyhow!("recorder lock"))?;
    Ok(std::mem::take(&mut *out))
}

/// Records one (episode, strategy) — a suite label, or any registered strategy with default
/// parameters — as `output`; returns the frames written.
fn record_one(suite: &Suite, episode_id: &str, strategy: &str, output: Output) -> Result<u32> {
    let key = (episode_id.to_string(), strategy.to_string());
    let written = record(
        suite,
        std::slice::from_ref(&key),
        |_| output.clone(),
        &Default::default(),
    )?;
    match written.into_iter().next() {
        Some(Ok((_, frames))) => Ok(frames),
        Some(Err(e)) => Err(anyhow!(e)),
        None => Err(anyhow!(
            "episode {episode_id} ({strategy}) did not run to its end; nothing recorded"
        )),
    }
}

/// `ferret episodes replay`: one episode's GIF; returns its frame count.
pub fn replay_episode(suite: &Suite, episode_id: &str, strategy: &str, out: &Path) -> Result<u32> {
    record_one(suite, episode_id, strategy, Output::Gif(out.to_path_buf()))
}

/// `ferret episodes render`: the last frame of one episode, as PNG.
pub fn render_episode(suite: &Suite, episode_id: &str, strategy: &str, out: &Path) -> Result<()> {
    record_one(
        suite,
        episode_id,
        strategy,
        Output::LastFrame(out.to_path_buf()),
    )
    .map(|_| ())
}

/// `ferret run --replays`: replays of the selected episodes of a finished run folder, into
/// `RUN_DIR/replays/`; an episode that cannot be recorded is a warning and the rest go on.
pub fn write_run_replays(
    suite: &Suite,
    run_dir: &Path,
    selection: ReplaySelection,
    vlm: &crate::runner::VlmOptions,
) -> Result<Vec<PathBuf>> {
    let results = crate::results::read_finished(&run_dir.join(crate::results::EPISODES_FILE))?;
    let keys = selection.select(&results);
    let dir = run_dir.join(crate::report::REPLAY_DIR);
    std::fs::create_dir_all(&dir).map_err(|e| anyhow!("{}: cannot create ({e})", dir.display()))?;
    // Already written replays are kept (a resumed run does not redo them).
    let todo: Vec<(String, String)> = keys
        .into_iter()
        .filter(|(e, s)| !dir.join(replay_file_name(e, s)).exists())
        .collect();
    if todo.is_empty() {
        return Ok(Vec::new());
    }
    let written = record(
        suite,
        &todo,
        |(e, s)| Output::Gif(dir.join(replay_file_name(e, s))),
        vlm,
    )?;
    let mut files = Vec::new();
    for w in written {
        match w {
            Ok((path, _)) => files.push(path),
            Err(e) => eprintln!("warning: replay: {e}"),
        }
    }
    Ok(files)
}
