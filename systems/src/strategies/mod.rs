//! Built-in strategies, each a plugin: `random`, `oracle` (the check on the whole chain),
//! `fbe` (frontier-based exploration on the agent's own maps), `fbe_verify`, `stubborn` (Luo
//! et al. 2022), `vlfm` (VLFM-like value-map exploration) and `chain_of_search`.

mod cos;
mod fbe;
mod oracle;
mod random;
mod stubborn;
mod vlfm;

pub use cos::{
    ChainOfSearch, ChainOfSearchPlugin, FrontierScore, choose_destination, decide_cos,
    frontier_score, nearest_quarter_centroid, verify_cos_candidate,
};
pub use fbe::{Fbe, FbePlugin, RejectedTargets, decide_fbe, verify_fbe_target};
pub use oracle::{Oracle, OraclePlugin, decide_oracle};
pub use random::{RandomPlugin, RandomWalker, decide_random};
pub use stubborn::{
    Identification, Stubborn, StubbornIdentifier, StubbornPlugin, StubbornSamples,
    accumulate_stubborn_evidence, decide_stubborn, label_stubborn_candidates, load_classifier,
};
pub use vlfm::{Vlfm, VlfmPlugin, choose_frontier, decide_vlfm, frontier_value};
