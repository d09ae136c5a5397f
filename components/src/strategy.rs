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

/// Reads a strategy's parameters through its own type from any deserializer (a suite file as
/// it is parsed, or a RON value) and checks what serde cannot (files they name), for the
/// error alone.
pub type ParamsCheck = Arc<
    dyn Fn(&mut dyn erased_serde::Deserializer<'_>) -> Result<(), erased_serde::Error>
        + Send
        + Sync,
>;

/// A registered strategy: how it spawns, and how its parameters are checked when it has a
/// parameter type.
#[derive(Clone)]
struct Entry {
    spawn: SpawnFn,
    check: Option<ParamsCheck>,
    privileged: Option<PrivilegedFn>,
}

/// Why a strategy's parameters make it privileged (it reads hidden ground truth), if they do.
type PrivilegedFn = Arc<dyn Fn(&ron::Value) -> Option<String> + Send + Sync>;

/// Registered strategies by name.
#[derive(Resource, Default, Clone)]
pub struct StrategyRegistry {
    entries: BTreeMap<String, Entry>,
}

/// The check of parameter type `P`: `()` stands for the defaults, anything else must read as
/// a `P`; then `valid` judges the value.
fn check_as<P: serde::de::DeserializeOwned + Default>(
    de: &mut dyn erased_serde::Deserializer<'_>,
    valid: &(dyn Fn(&P) -> Result<(), String> + Send + Sync),
) -> Result<(), erased_serde::Error> {
    struct UnitOr<P>(std::marker::PhantomData<P>);
    impl<'de, P: serde::de::DeserializeOwned + Default> serde::de::Visitor<'de> for UnitOr<P> {
        type Value = P;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("the strategy's parameters, or () for its defaults")
        }
        fn visit_unit<E: serde::de::Error>(self) -> Result<P, E> {
            Ok(P::default())
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<P, A::Error> {
            P::deserialize(serde::de::value::MapAccessDeserializer::new(map))
        }
    }
    let params = serde::Deserializer::deserialize_any(de, UnitOr::<P>(std::marker::PhantomData))?;
    valid(&params).map_err(<erased_serde::Error as serde::de::Error>::custom)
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
        let entry = Entry {
            spawn: Arc::new(spawn),
            check: None,
            privileged: None,
        };
        self.entries.insert(name.to_string(), entry);
    }

    /// Registers (or replaces) a strategy with a parameter type: `spawn` gets the parameters
    /// read into `P` (`()` in a suite means `P::default()`), and suites are checked against
    /// `P` when they load.
    pub fn register_params<P>(
        &mut self,
        name: &str,
        spawn: impl Fn(&mut EntityWorldMut<'_>, P) -> Result<(), String> + Send + Sync + 'static,
    ) where
        P: serde::de::DeserializeOwned + Default + 'static,
    {
        self.register_params_checked(name, |_: &P| Ok(()), spawn);
    }

    /// As [`Self::register_params`], with a check of the read value that runs when a suite
    /// loads, before any episode: for what serde cannot judge, such as a file the parameters
    /// name.
    pub fn register_params_checked<P>(
        &mut self,
        name: &str,
        valid: impl Fn(&P) -> Result<(), String> + Send + Sync + 'static,
        spawn: impl Fn(&mut EntityWorldMut<'_>, P) -> Result<(), String> + Send + Sync + 'static,
    ) where
        P: serde::de::DeserializeOwned + Default + 'static,
    {
        let valid = Arc::new(valid);
        let entry = Entry {
            spawn: Arc::new(move |agent, params| spawn(agent, parse_params::<P>(params)?)),
            check: Some(Arc::new(move |de| check_as::<P>(de, valid.as_ref()))),
            privileged: None,
        };
        self.entries.insert(name.to_string(), entry);
    }

    /// Marks a registered strategy as privileged when `why` finds a reason in its parameters
    /// (read as `P`): an upper bound that reads hidden ground truth, refused by comparison
    /// suites.
    pub fn mark_privileged<P>(
        &mut self,
        name: &str,
        why: impl Fn(&P) -> Option<String> + Send + Sync + 'static,
    ) where
        P: serde::de::DeserializeOwned + Default + 'static,
    {
        if let Some(entry) = self.entries.get_mut(name) {
            entry.privileged = Some(Arc::new(move |params| {
                parse_params::<P>(params).ok().and_then(|p| why(&p))
            }));
        }
    }

    /// Why `name` with `params` is privileged, if it is.
    pub fn privileged(&self, name: &str, params: &ron::Value) -> Option<String> {
        self.entries
            .get(name)
            .and_then(|e| e.privileged.as_ref())
            .and_then(|why| why(params))
    }

    /// The parameter check of `name`, when it registered a parameter type.
    pub fn params_check(&self, name: &str) -> Option<ParamsCheck> {
        self.entries.get(name).and_then(|e| e.check.clone())
    }

    /// Names of every registered strategy, sorted.
    pub fn names(&self) -> Vec<String> {
        self.entries.keys().cloned().collect()
    }

    /// The spawn function of `name`.
    pub fn get(&self, name: &str) -> Result<SpawnFn, StrategyError> {
        self.entries
            .get(name)
            .map(|e| e.spawn.clone())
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
        v => {
            let value = v.clone();
            serde_path_to_error::deserialize(value).map_err(|e| {
                let field = e.path().to_string();
                format!("{field}: {}", e.into_inner())
            })
        }
    }
}

/// Reads a parameter enum written as a string (`detector: "noisy"`): the string names the
/// variant as serde spells it, so a typo is serde's "unknown variant" error listing the
/// variants. Use as `#[serde(deserialize_with = "by_name")]` on the field.
pub fn by_name<'de, D, T>(deserializer: D) -> Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::de::DeserializeOwned,
{
    use serde::Deserialize;
    use serde::de::Error;
    let name = String::deserialize(deserializer)?;
    T::deserialize(serde::de::value::StringDeserializer::<
        serde::de::value::Error,
    >::new(name))
    .map_err(D::Error::custom)
}
