//! The strategy registry: a strategy plugin registers a name and a spawn function that reads
//! its RON parameters and inserts its marker and capability components on the agent.

use std::collections::BTreeMap;
use std::sync::Arc;

use bevy_ecs::prelude::*;
use bevy_ecs::world::EntityWorldMut;

/// Why a strategy could not be spawned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StrategyError {
    /// No strategy has this name.
    #[error("unknown strategy `{name}` (known: {known})")]
    Unknown {
        /// The name asked for.
        name: String,
        /// Registered names, comma-separated.
        known: String,
    },
    /// The parameters do not fit the strategy.
    #[error("strategy `{name}`: bad parameters: {message}")]
    Params {
        /// Strategy name.
        name: String,
        /// What is wrong.
        message: String,
    },
}

/// Inserts a strategy's components on a freshly spawned agent, given its RON parameters.
pub type SpawnFn =
    Arc<dyn Fn(&mut EntityWorldMut<'_>, &ron::Value) -> Result<(), String> + Send + Sync>;

/// Registered strategies by name.
#[derive(Resource, Default, Clone)]
pub struct StrategyRegistry {
    entries: BTreeMap<String, SpawnFn>,
}

impl StrategyRegistry {
    /// Registers (or replaces) a strategy.
    pub fn register(
        &mut self,
        name: &str,
        spawn: impl Fn(&mut EntityWorldMut<'_>, &ron::Value) -> Result<(), String>
        + Send
        + Sync
        + 'static,
    ) {
        self.entries.insert(name.to_string(), Arc::new(spawn));
    }

    /// Names of every registered strategy, sorted.
    pub fn names(&self) -> Vec<String> {
        self.entries.keys().cloned().collect()
    }

    /// The spawn function of `name`.
    pub fn get(&self, name: &str) -> Result<SpawnFn, StrategyError> {
        self.entries
            .get(name)
            .cloned()
            .ok_or_else(|| StrategyError::Unknown {
                name: name.to_string(),
                known: self.names().join(", "),
            })
    }
}

/// Reads a strategy's parameters into its own type; `()` (no parameters) gives the defaults.
pub fn parse_params<T: serde::de::DeserializeOwned + Default>(
    params: &ron::Value,
) -> Result<T, String> {
    match params {
        ron::Value::Unit => Ok(T::default()),
        v => v.clone().into_rust::<T>().map_err(|e| e.to_string()),
    }
}
