//! Built-in strategies, each a plugin: `random`, `oracle` (the check on the whole chain),
//! `fbe` (frontier-based exploration on the agent's own maps), `fbe_verify`, `stubborn` (Luo
//! et al. 2022), `vlfm` (VLFM-like value-map exploration), `chain_of_search` and `l3mvn`
//! (L3MVN-like frontier scoring by the objects near each frontier), `hule_nav` (HuLE-Nav's
//! multi-dimensional semantic value map), `topv_nav` (TopV-Nav's top-view map prompts) and
//! `peanut` / `peanut_llm` (PEANUT's predicted-target goals, with PEANUT-LLM's validation), and
//! `external` (agents acted for by a policy outside the schedule, e.g. from Python).

mod cos;
mod external;
mod fbe;
mod hule;
mod l3mvn;
mod oracle;
mod peanut;
mod random;
mod stubborn;
mod topv;
mod vlfm;

pub use cos::{
    ChainOfSearch, ChainOfSearchPlugin, Confidence, CosState, Fusion, choose_destination,
    decide_cos, frontier_score, nearest_quarter_centroid, read_cos_verdict, verify_cos_candidate,
};
pub use external::{ExternalPlugin, decide_external, report_external_outcomes};
pub use fbe::{Fbe, FbePlugin, FbeState, decide_fbe, read_fbe_verdict, verify_fbe_target};
pub use hule::{
    HuleNav, HuleNavPlugin, HuleState, HuleTerms, add_direction_score, ask_hule_queries,
    choose_long_term_goal, decide_hule_nav, direction_value, is_observation_point, object_value,
    read_hule_replies, trajectory_value,
};
pub use l3mvn::{
    L3mvn, L3mvnPlugin, L3mvnState, choose_l3mvn, decide_l3mvn, frontier_text_score, objects_near,
    read_relevance_l3mvn,
};
pub use oracle::{Oracle, OraclePlugin, decide_oracle};
pub use peanut::{
    PEANUT_CLASSES, PRIOR_SIGMA_M as PEANUT_PRIOR_SIGMA_M, Peanut, PeanutNet, PeanutPlugin,
    PeanutPredictor, PeanutState, Prediction, TargetPredictor, Weighting, centroid, choose_goal,
    collect as peanut_collect, decide_peanut, input as peanut_input, load_model,
    model as peanut_model, prior_prediction, read_peanut_verdict, resample, seen_target,
    spawn_peanut,
};
pub use random::{RandomPlugin, RandomWalker, decide_random};
pub use stubborn::{
    Identification, Stubborn, StubbornClassifier, StubbornIdentifier, StubbornPlugin,
    StubbornSamples, StubbornState, accumulate_stubborn_evidence, decide_stubborn,
    label_stubborn_candidates, load_classifier,
};
pub use topv::{
    DrawnMap, TopvNav, TopvNavPlugin, TopvState, ZOOM_RATIOS, ask_topv_queries, choose_marker,
    choose_topv_marker, decide_topv_nav, key_area_markers, marker_scores, object_shown,
    position_score, read_topv_replies,
};
pub use vlfm::{
    Fusion as VlfmFusion, Vlfm, VlfmPlugin, VlfmState, choose_frontier, decide_vlfm, frontier_value,
};
