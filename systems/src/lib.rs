//! ferret_systems — behaviour: the step schedule and the systems that run in it, one plugin
//! per domain.
//!
//! | plugin | set | systems |
//! |---|---|---|
//! | [`StepPlugin`] | — | the `Step` schedule with its eight ordered sets (and the sub-sets [`MapSet`], [`ReasonSet`]) |
//! | [`kit::KitPlugin`] | Reason (Send, Receive) | the typed request slots' `send_requests`, `receive_replies` |
//! | [`sense::SensePlugin`] | Sense | `render_camera_frames`, `update_gps_compass`, `probe_gt_semantics` |
//! | [`perception::PerceptionPlugin`] | Perceive | `detect_objects` |
//! | [`mapping::MappingPlugin`] | Map (Project) | `project_depth` |
//! | [`frontiers::FrontierPlugin`] | Map (Derive) | `extract_frontiers` |
//! | [`objects::ObjectTrackingPlugin`] | Map (Derive) | `track_object_instances` |
//! | [`planning::PlannerPlugin`] | Map (Derive), Plan | `mark_visited_and_collisions`, `plan_local_path` |
//! | [`vlm::VlmPlugin`] | Reason (Dispatch) | `dispatch_vlm_requests`, `collect_vlm_replies` |
//! | [`physics::PhysicsPlugin`] | Act | `apply_actions` |
//! | [`measure::MeasurePlugin`] | Measure | `end_episodes` |
//! | [`strategies::RandomPlugin`] | Decide | `decide_random` |
//! | [`strategies::OraclePlugin`] | Decide | `decide_oracle` |
//! | [`strategies::FbePlugin`] | Reason (Read), Decide | `read_fbe_verdict`, `verify_fbe_target`, `decide_fbe` |
//! | [`values::ValueMapPlugin`] | Reason (Ask, Read) | `ask_view_scores`, `fuse_view_scores` (agents with `ViewScoring`) |
//! | [`strategies::VlfmPlugin`] | Decide | `decide_vlfm` |
//! | [`strategies::ChainOfSearchPlugin`] | Reason (Read), Decide | `read_cos_verdict`, `verify_cos_candidate`, `decide_cos` |
//! | [`strategies::L3mvnPlugin`] | Reason (Read), Decide | `read_relevance_l3mvn`, `decide_l3mvn` |
//! | [`strategies::HuleNavPlugin`] | Reason (Read), Decide | `read_hule_replies`, `ask_hule_queries`, `decide_hule_nav` |
//! | [`strategies::TopvNavPlugin`] | Reason (Read), Decide | `read_topv_replies`, `choose_topv_marker`, `ask_topv_queries`, `decide_topv_nav` |
//! | [`strategies::ExternalPlugin`] | Decide, Measure | `decide_external`, `report_external_outcomes` |
//! | [`strategies::StubbornPlugin`] | Map (Derive), Decide, Measure | `accumulate_stubborn_evidence`, `decide_stubborn`, `label_stubborn_candidates` (training only) |

pub mod frontiers;
pub mod kit;
pub mod mapping;
pub mod measure;
pub mod objects;
pub mod perception;
pub mod physics;
pub mod planning;
pub mod profile;
pub mod schedule;
pub mod sense;
pub mod strategies;
pub mod values;
pub mod vlm;

use bevy_app::{App, Plugin, PluginGroup, PluginGroupBuilder};

pub use schedule::{MapSet, ReasonSet, Step, StepPlugin, StepSet};

/// The simulation without strategies: schedule, sensing, physics, measurement.
pub struct SimPlugins;

impl PluginGroup for SimPlugins {
    fn build(self) -> PluginGroupBuilder {
        PluginGroupBuilder::start::<Self>()
            .add(StepPlugin)
            .add(kit::KitPlugin)
            .add(sense::SensePlugin)
            .add(perception::PerceptionPlugin)
            .add(mapping::MappingPlugin)
            .add(frontiers::FrontierPlugin)
            .add(objects::ObjectTrackingPlugin)
            .add(planning::PlannerPlugin)
            .add(physics::PhysicsPlugin)
            .add(vlm::VlmPlugin)
            .add(values::ValueMapPlugin)
            .add(measure::MeasurePlugin)
    }
}

/// The built-in strategies.
pub struct BuiltinStrategies;

impl Plugin for BuiltinStrategies {
    fn build(&self, app: &mut App) {
        app.add_plugins((
            strategies::RandomPlugin,
            strategies::OraclePlugin,
            strategies::FbePlugin,
            strategies::StubbornPlugin,
            strategies::VlfmPlugin,
            strategies::ChainOfSearchPlugin,
            strategies::L3mvnPlugin,
            strategies::HuleNavPlugin,
            strategies::TopvNavPlugin,
            strategies::PeanutPlugin,
            strategies::ExternalPlugin,
        ));
    }
}
