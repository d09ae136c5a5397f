//! Built-in strategies, each a plugin: `random` and `oracle` (the check on the whole chain).

mod oracle;
mod random;

pub use oracle::{Oracle, OraclePlugin, decide_oracle};
pub use random::{RandomPlugin, RandomWalker, decide_random};
