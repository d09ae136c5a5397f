//! ferret_components — the data of the simulation: components, resources and messages.
//! No behaviour lives here; systems are in `ferret_systems`.
//!
//! - [`agent`]: the body, its pose, the chosen action, odometry and trajectory.
//! - [`episode`]: what an episode is, its RNG, the task rules and the result it ends with.
//! - [`external`]: agents acted for from outside the schedule (Python policies, batched environments).
//! - [`grid`]: the tiled, sparse grid every map layer is stored in, and world ↔ cell frames.
//! - [`maps`]: an agent's own map layers and mapping settings.
//! - [`objects`]: object-instance beliefs (entities, children of the agent) with their evidence.
//! - [`perception`]: detector profiles and each frame's detections.
//! - [`priors`]: the co-occurrence and room–object prior tables of `config/priors/`.
//! - [`planning`]: the goal handed to the local planner, collision and visited layers, planner state.
//! - [`stubborn`]: Stubborn's goal evidence blocks and its Naive Bayes object identification.
//! - [`sensors`]: camera rigs and the frame buffers they fill.
//! - [`scene_library`]: scenes shared by every episode in them, with cached goal fields.
//! - [`strategy`]: the registry strategies add themselves to.
//! - [`vlm`]: VLM request entities, typed queries and answers, backend profiles, accounting.

pub mod agent;
pub mod episode;
pub mod external;
pub mod grid;
pub mod maps;
pub mod objects;
pub mod perception;
pub mod planning;
pub mod priors;
pub mod scene_library;
pub mod sensors;
pub mod strategy;
pub mod stubborn;
pub mod vlm;
