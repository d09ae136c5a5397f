//! The strategy kit: the blocks strategies are built from, each a component plus the
//! functions (or systems) that serve it (ARCHITECTURE "The strategy kit",
//! `docs/WRITING_A_STRATEGY.md`).
//!
//! | block | component | what it does |
//! |---|---|---|
//! | [`requests`] | `Asking<Q>` per query type | sends a question, waits, hands the typed answer back (or the failure); systems `send_requests` (Reason/Send), `receive_replies` (Reason/Receive) |
//! | [`frontier_choice`] | `FrontierChoice` | when to re-choose, reached waypoints, reachability through the planner's field, minimum distance, the spin fallback; the strategy scores |
//! | [`target_check`] | `TargetCheck` | the target's cells away from rejected candidates, VerifyTarget before STOP, rejected centres, the found-goal routine |
//! | [`perception`] | — | the camera, detector, beliefs and map layers of a map strategy in one call; the point-goal planner |
//! | [`scan`] | `Scan` | a circular scan: six views 60° apart, their cells and pictures |
//! | [`escape`] | `Escape` | stuck detection, the VLM's escape plan, replayed open-loop |
//! | [`cells`] | — | 8-connected components, DBSCAN |
//!
//! [`prelude`] re-exports the blocks with the components and sets a strategy usually needs.

pub mod cells;
pub mod escape;
pub mod frontier_choice;
pub mod perception;
pub mod prelude;
pub mod requests;
pub mod scan;
pub mod target_check;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;

use crate::schedule::{ReasonSet, Step};
use requests::{receive_replies, send_requests};

/// Adds the typed request slots' systems: one sending and one receiving for every query type.
pub struct KitPlugin;

impl Plugin for KitPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Step,
            (
                send_requests.in_set(ReasonSet::Send),
                receive_replies.in_set(ReasonSet::Receive),
            ),
        );
    }
}
