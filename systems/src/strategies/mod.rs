//! Built-in strategies, each a plugin: `random`, `oracle` (the check on the whole chain) and
//! `fbe` (frontier-based exploration on the agent's own maps).

mod fbe;
mod oracle;
mod random;

pub use fbe::{Fbe, FbePlugin, decide_fbe};
pub use oracle::{Oracle, OraclePlugin, decide_oracle};
pub use random::{RandomPlugin, RandomWalker, decide_random};
