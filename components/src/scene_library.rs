//! Scenes shared by every episode in them (behind `Arc`), with goal fields cached per category.

use std::sync::{Arc, OnceLock};

use bevy_ecs::prelude::*;
use ferret_scenes::goals::GoalSet;
use ferret_scenes::viewpoints::ViewPointSettings;
use ferret_scenes::{Category, Scene, SceneGeometry};

/// Index of a scene in the [`SceneLibrary`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SceneHandle(pub u32);

/// A scene compiled for simulation; goal sets are computed on first use and kept.
pub struct LoadedScene {
    /// The scene model.
    pub scene: Scene,
    /// Ray caster, colliders and navigability.
    pub geometry: SceneGeometry,
    /// Category of each instance id (index = id), `None` for structure and unused ids.
    pub category_of: Vec<Option<Category>>,
    goals: Vec<OnceLock<Arc<GoalSet>>>,
}

impl LoadedScene {
    /// Wraps a compiled scene.
    pub fn new(scene: Scene, geometry: SceneGeometry) -> LoadedScene {
        let goals = Category::ALL.iter().map(|_| OnceLock::new()).collect();
        let mut category_of = vec![None; scene.max_instance_id() as usize + 1];
        for o in &scene.objects {
            category_of[o.id.0 as usize] = Some(o.category);
        }
        LoadedScene {
            scene,
            geometry,
            category_of,
            goals,
        }
    }

    /// View points and the geodesic field of one category (computed once, then cached).
    pub fn goals(&self, category: Category) -> &Arc<GoalSet> {
        let slot = Category::ALL
            .iter()
            .position(|&c| c == category)
            .expect("category is listed in ALL");
        self.goals[slot].get_or_init(|| {
            Arc::new(GoalSet::build(
                &self.scene,
                &self.geometry,
                category,
                &ViewPointSettings::default(),
            ))
        })
    }
}

/// Every scene of the run.
#[derive(Resource, Default, Clone)]
pub struct SceneLibrary {
    /// Scenes by handle.
    pub scenes: Vec<Arc<LoadedScene>>,
}

impl SceneLibrary {
    /// The scene behind a handle.
    pub fn get(&self, handle: SceneHandle) -> &Arc<LoadedScene> {
        &self.scenes[handle.0 as usize]
    }

    /// Adds a scene and returns its handle.
    pub fn add(&mut self, scene: LoadedScene) -> SceneHandle {
        self.scenes.push(Arc::new(scene));
        SceneHandle(self.scenes.len() as u32 - 1)
    }
}
