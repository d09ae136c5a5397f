//! Built-in strategies, each a plugin: `random`, `oracle` (the check on the whole chain),
//! `fbe` (frontier-based exploration on the agent's own maps), `fbe_verify`, `stubborn` (Luo
//! et al. 2022), `vlfm` (VLFM-like value-map exploration), `chain_of_search` and `l3mvn`
//! (L3MVN-like frontier scoring by the objects near each frontier).

mod cos;
mod fbe;
mod l3mvn;
mod oracle;
mod random;
mod stubborn;
mod vlfm;

pub use cos::{
    ChainOfSearch, ChainOfSearchPlugin, FrontierScore, choose_destination, decide_cos,
    frontier_score, nearest_quarter_centroid, verify_cos_candidate,
};
pub use fbe::{Fbe, FbePlugin, RejectedTargets, decide_fbe, verify_fbe_target};
pub use l3mvn::{
    L3mvn, L3mvnPlugin, MAP_CATEGORIES, ask_relevance_l3mvn, choose_l3mvn, decide_l3mvn,
    frontier_text_score, objects_near, read_relevance_l3mvn,
};
pub use oracle::{Oracle, OraclePlugin, decide_oracle};
pub use random::{RandomPlugin, RandomWalker, decide_random};
pub use stubborn::{
    Identification, Stubborn, StubbornIdentifier, StubbornPlugin, StubbornSamples,
    accumulate_stubborn_evidence, decide_stubborn, label_stubborn_candidates, load_classifier,
};
pub use vlfm::{Vlfm, VlfmPlugin, choose_frontier, decide_vlfm, frontier_value};
