//! Goals of one category in a scene: every instance's view points and the geodesic distance
//! field to all of them (docs/TASK.md §2.2–2.3), plus episode start sampling (§2.4).

use glam::Vec3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::geodesic::DistanceField;
use crate::geometry::SceneGeometry;
use crate::model::{Category, InstanceId, Scene};
use crate::viewpoints::{ViewPoint, ViewPointSettings, view_points};

/// One goal instance and the places it is seen from.
#[derive(Clone, Debug)]
pub struct GoalInstance {
    /// The object instance.
    pub object: InstanceId,
    /// Its view points, highest `iou` first (as episode files sort them).
    pub view_points: Vec<ViewPoint>,
}

/// All goals of one category in a scene, with the distance field to their view points.
#[derive(Clone, Debug)]
pub struct GoalSet {
    /// The category.
    pub category: Category,
    /// Instances with at least one view point on the start component (others are not goals).
    pub instances: Vec<GoalInstance>,
    /// Geodesic distance to the nearest view point of any instance (m).
    pub field: DistanceField,
    /// Source index of the field → (instance index, view point index).
    sources: Vec<(u32, u32)>,
}

impl GoalSet {
    /// Computes view points and the field; expensive, so cached per scene and category.
    pub fn build(
        scene: &Scene,
        geometry: &SceneGeometry,
        category: Category,
        settings: &ViewPointSettings,
    ) -> GoalSet {
        let mut instances = Vec::new();
        for o in scene.objects_of(category) {
            // Starts are sampled on component 1 (`sample_start`): view points on islands no
            // start reaches are dropped, as Habitat's generator drops them.
            let mut vps = view_points(o, &geometry.nav, &geometry.rays, settings, Some(1), false);
            if vps.is_empty() {
                continue;
            }
            vps.sort_by(|a, b| b.iou.total_cmp(&a.iou));
            instances.push(GoalInstance {
                object: o.id,
                view_points: vps,
            });
        }
        let mut points = Vec::new();
        let mut sources = Vec::new();
        for (i, g) in instances.iter().enumerate() {
            for (v, vp) in g.view_points.iter().enumerate() {
                points.push(vp.position);
                sources.push((i as u32, v as u32));
            }
        }
        let field = DistanceField::from_sources(&geometry.nav, &points);
        GoalSet {
            category,
            instances,
            field,
            sources,
        }
    }

    /// Whether no instance of the category has a view point.
    pub fn is_empty(&self) -> bool {
        self.instances.is_empty()
    }

    /// Geodesic distance from a world point to the nearest view point (m), +∞ if unreachable.
    pub fn distance_m(&self, geometry: &SceneGeometry, p: Vec3) -> f32 {
        self.field.distance_at(&geometry.nav, p)
    }

    /// The view point (and its instance) the field at `p` leads to, if any.
    pub fn nearest_view_point(
        &self,
        geometry: &SceneGeometry,
        p: Vec3,
    ) -> Option<(&GoalInstance, &ViewPoint)> {
        let (i, j) = geometry.nav.cell_of(p)?;
        let src = *self.field.nearest_source.get(geometry.nav.index(i, j))?;
        let &(g, v) = self.sources.get(src as usize)?;
        let goal = &self.instances[g as usize];
        Some((goal, &goal.view_points[v as usize]))
    }

    /// Number of view points over all instances.
    pub fn view_point_count(&self) -> usize {
        self.sources.len()
    }
}

/// Where an episode starts and what the dataset records about it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeStart {
    /// Base point on the floor (world, m).
    pub position: Vec3,
    /// Habitat yaw (rad).
    pub yaw: f32,
    /// Geodesic distance to the nearest view point (m).
    pub geodesic_m: f32,
    /// Euclidean distance to that view point (m).
    pub euclidean_m: f32,
    /// The instance whose view point that is.
    pub closest_object: InstanceId,
}

/// Sampling limits of docs/TASK.md §2.4.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartRules {
    /// Minimum geodesic distance (m).
    pub min_geodesic_m: f32,
    /// Maximum geodesic distance (m).
    pub max_geodesic_m: f32,
    /// Minimum ratio geodesic / Euclidean.
    pub min_ratio: f32,
    /// Start cells tried before giving up.
    pub max_tries: u32,
}

impl Default for StartRules {
    fn default() -> Self {
        StartRules {
            min_geodesic_m: 1.0,
            max_geodesic_m: 30.0,
            min_ratio: 1.05,
            max_tries: 5000,
        }
    }
}

/// Samples a start on the largest navigable component (docs/TASK.md §2.4): geodesic distance in
/// range, path not too straight (ratio ≥ 1.05, thinned by u ≤ 20 (r − 0.98)²), random yaw.
pub fn sample_start(
    geometry: &SceneGeometry,
    goals: &GoalSet,
    rules: &StartRules,
    rng: &mut ChaCha8Rng,
) -> Option<EpisodeStart> {
    let nav = &geometry.nav;
    let cells: Vec<usize> = (0..nav.component.len())
        .filter(|&k| nav.component[k] == 1)
        .collect();
    if cells.is_empty() || goals.is_empty() {
        return None;
    }
    for _ in 0..rules.max_tries {
        let k = cells[rng.random_range(0..cells.len())];
        let p = nav.cell_centre(k % nav.width, k / nav.width);
        let d0 = goals.distance_m(geometry, p);
        if !(d0 >= rules.min_geodesic_m && d0 <= rules.max_geodesic_m) {
            continue;
        }
        let Some((goal, vp)) = goals.nearest_view_point(geometry, p) else {
            continue;
        };
        let euclid = (vp.position - p).length().max(1e-6);
        let r = d0 / euclid;
        let u: f32 = rng.random();
        if r < rules.min_ratio || u > 20.0 * (r - 0.98) * (r - 0.98) {
            continue;
        }
        let yaw = rng.random_range(0.0..std::f32::consts::TAU);
        return Some(EpisodeStart {
            position: p,
            yaw,
            geodesic_m: d0,
            euclidean_m: euclid,
            closest_object: goal.object,
        });
    }
    None
}
