//! Suites: which scenes, episodes, strategies, task rules and camera a run uses (RON in
//! `config/suites/`). `default` and `smoke` are embedded, so `ferret run` works anywhere.

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use ferret_components::episode::TaskConfig;
use ferret_components::sensors::CameraRig;
use ferret_components::strategy::StrategyRegistry;
use ferret_scenes::Category;
use ferret_scenes::generate::HouseConfig;
use serde::{Deserialize, Serialize};

/// Where a suite's scenes come from.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub enum SceneSource {
    /// Procedural houses `0..count` of the batch seeded `seed`.
    Generated {
        /// Number of houses.
        count: u64,
        /// Batch seed.
        seed: u64,
    },
    /// Scene RON files (relative paths are resolved against the suite file's folder).
    Files(Vec<PathBuf>),
    /// Hand-made scenes by name.
    HandMade(Vec<String>),
    /// ProcTHOR house JSONs, as paths or glob patterns (relative to the suite file's folder),
    /// imported with the shipped asset database (docs/SCENES.md §3).
    ProcThor(Vec<String>),
    /// Binary glTF meshes, each `(glb: "house.glb")` with optional `semantics`, `floor_y` and
    /// `up` (docs/SCENES.md §5); paths relative to the suite file's folder.
    Mesh(Vec<ferret_scenes::mesh::MeshSource>),
}

/// One strategy entry of a suite.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StrategySpec {
    /// Registered strategy name.
    pub name: String,
    /// Label in results; defaults to the name (give one per variant of the same strategy).
    #[serde(default)]
    pub label: Option<String>,
    /// The strategy's own parameters (RON); `()` means its defaults.
    #[serde(default = "unit")]
    pub params: ron::Value,
}

fn unit() -> ron::Value {
    ron::Value::Unit
}

impl StrategySpec {
    /// The label results carry.
    pub fn label(&self) -> &str {
        self.label.as_deref().unwrap_or(&self.name)
    }
}

/// A camera preset by name (`fast`, `habitat`) or written out.
#[derive(Clone, Debug, PartialEq)]
pub enum SensorSpec {
    /// A preset in `config/sensors/`.
    Preset(String),
    /// An explicit rig.
    Rig(CameraRig),
}

/// Writes a unit-variant enum as the string `by_name` reads back (its serde name).
fn as_name<S: serde::Serializer, T: Serialize>(
    value: &T,
    serializer: S,
) -> Result<S::Ok, S::Error> {
    use serde::ser::Error;
    match serde_json::to_value(value).map_err(S::Error::custom)? {
        serde_json::Value::String(name) => serializer.serialize_str(&name),
        other => Err(S::Error::custom(format!("{other} is not a unit variant"))),
    }
}

/// A preset is written as its name, a rig field by field (what [`SensorSpec`]'s reader takes).
impl Serialize for SensorSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            SensorSpec::Preset(name) => s.serialize_str(name),
            SensorSpec::Rig(rig) => rig.serialize(s),
        }
    }
}

/// A string is a preset, anything else a rig read field by field (so a bad field is named,
/// which an untagged enum cannot do).
impl<'de> Deserialize<'de> for SensorSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Spec;
        impl<'de> serde::de::Visitor<'de> for Spec {
            type Value = SensorSpec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a preset name or a camera rig")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<SensorSpec, E> {
                Ok(SensorSpec::Preset(v.to_string()))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<SensorSpec, A::Error> {
                let rig =
                    CameraRig::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(SensorSpec::Rig(rig))
            }
        }
        d.deserialize_any(Spec)
    }
}

/// A suite.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    /// Name; the default output folder is `runs/<name>/`.
    pub name: String,
    /// Seed of episode sampling and of every episode RNG.
    pub seed: u64,
    /// Scenes.
    pub scenes: SceneSource,
    /// House generator settings for generated scenes.
    #[serde(default)]
    pub house: HouseConfig,
    /// Episodes sampled per scene.
    pub episodes_per_scene: u32,
    /// Where episodes come from: sampled (default) or a Habitat dataset's
    /// (`Habitat(dir: "…", split: "val")`), in which case `episodes_per_scene` is not used.
    #[serde(default)]
    pub episodes: crate::habitat::EpisodeSource,
    /// Goal categories to draw from; empty means the six HM3D goals.
    #[serde(default)]
    pub categories: Vec<Category>,
    /// Strategies, each run on every episode.
    pub strategies: Vec<StrategySpec>,
    /// Task rules.
    #[serde(default)]
    pub task: TaskConfig,
    /// Camera of strategies that use one.
    pub sensor: SensorSpec,
    /// Episodes alive in the world at once.
    pub max_live_episodes: usize,
    /// A comparison table (the paper suite): privileged strategies and parameters (hidden
    /// ground truth, upper bounds only) are refused.
    #[serde(default)]
    pub comparison: bool,
    /// How camera frames are cast: `columns` (default) or `reference` (every ray through the
    /// BVH); the same pixels either way.
    #[serde(
        default,
        deserialize_with = "ferret_components::strategy::by_name",
        serialize_with = "as_name"
    )]
    pub renderer: ferret_scenes::Renderer,
    /// What separates ferret's worlds from HM3D's scans for every detector (docs/FIDELITY.md);
    /// 1 × 1 (the profiles as written) unless set; the default and paper suites carry the
    /// calibration study's fit.
    #[serde(default)]
    pub domain_gap: ferret_components::perception::DomainGap,
    /// Edits of detector, VLM and strategy numbers by dotted path (`crate::overrides`), what
    /// `ferret sweep` writes for each point.
    #[serde(default)]
    pub overrides: Vec<crate::overrides::Override>,
    /// Folder of the suite file, for relative paths (set when loading).
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// The file it was read from and its text, for errors that name a line (set when loading).
    #[serde(skip)]
    pub source: Option<(PathBuf, String)>,
}

/// Scenes a suite may generate or list.
pub const MAX_SCENES: u64 = 100_000;
/// Episodes a suite may sample per scene.
pub const MAX_EPISODES_PER_SCENE: u32 = 10_000;
/// Episodes alive in the world at once.
pub const MAX_LIVE_EPISODES: usize = 100_000;

/// Suites shipped inside the binary.
pub const EMBEDDED_SUITES: [(&str, &str); 2] = [
    ("default", include_str!("../config/suites/default.ron")),
    ("smoke", include_str!("../config/suites/smoke.ron")),
];

/// Camera presets shipped inside the binary.
pub const EMBEDDED_SENSORS: [(&str, &str); 2] = [
    ("habitat", include_str!("../config/sensors/habitat.ron")),
    ("fast", include_str!("../config/sensors/fast.ron")),
];

/// Parses RON into `T`, naming file, line, column and field on error.
pub fn parse_ron<T: serde::de::DeserializeOwned>(text: &str, origin: &Path) -> Result<T> {
    Ok(ferret_scenes::io::parse_ron(text, origin)?)
}

impl Suite {
    /// Loads a suite by embedded name (`default`, `smoke`) or by path.
    pub fn load(name_or_path: &str) -> Result<Suite> {
        if let Some((name, text)) = EMBEDDED_SUITES.iter().find(|(n, _)| *n == name_or_path) {
            let origin = PathBuf::from(format!("config/suites/{name}.ron"));
            let mut suite: Suite = parse_ron(text, &origin)?;
            suite.base_dir = PathBuf::from(".");
            suite.source = Some((origin, text.to_string()));
            suite.apply_own_overrides()?;
            suite.check()?;
            return Ok(suite);
        }
        let path = Path::new(name_or_path);
        let text = ferret_scenes::io::read_text(path)?;
        let mut suite: Suite = parse_ron(&text, path)?;
        suite.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        suite.source = Some((path.to_path_buf(), text));
        suite.apply_own_overrides()?;
        suite.check()?;
        Ok(suite)
    }

    /// Writes the strategy edits of the file's own `overrides` into the strategies.
    fn apply_own_overrides(&mut self) -> Result<()> {
        let overrides = self.overrides.clone();
        crate::overrides::apply_to_strategies(&mut self.strategies, &overrides)
            .map_err(|e| anyhow!("{}: overrides: {e}", self.origin()))
    }

    /// Where the suite came from, for errors: its file, else its name.
    pub(crate) fn origin(&self) -> String {
        match &self.source {
            Some((path, _)) => path.display().to_string(),
            None => format!("suite {}", self.name),
        }
    }

    /// Checks what a field alone cannot: at least one strategy and no label twice, the live
    /// episodes, the scene and episode counts within their limits, a camera whose depth range
    /// is ordered.
    pub fn check(&self) -> Result<()> {
        if self.strategies.is_empty() {
            return Err(anyhow!(
                "{}: strategies: at least one is needed",
                self.origin()
            ));
        }
        if !(1..=MAX_LIVE_EPISODES).contains(&self.max_live_episodes) {
            return Err(anyhow!(
                "{}: max_live_episodes: {} is out of range: must be at least 1 and at most {MAX_LIVE_EPISODES}",
                self.origin(),
                self.max_live_episodes
            ));
        }
        if let SceneSource::Generated { count, .. } = self.scenes
            && !(1..=MAX_SCENES).contains(&count)
        {
            return Err(anyhow!(
                "{}: scenes: Generated(count: {count}) is out of range: must be at least 1 and at most {MAX_SCENES}",
                self.origin()
            ));
        }
        if self.episodes_per_scene > MAX_EPISODES_PER_SCENE {
            return Err(anyhow!(
                "{}: episodes_per_scene: {} is out of range: at most {MAX_EPISODES_PER_SCENE}",
                self.origin(),
                self.episodes_per_scene
            ));
        }
        let rig = self.camera()?;
        if rig.min_depth_m >= rig.max_depth_m {
            return Err(anyhow!(
                "{}: sensor: min_depth_m ({}) must be below max_depth_m ({})",
                self.origin(),
                rig.min_depth_m,
                rig.max_depth_m
            ));
        }
        self.detector_library()?;
        crate::overrides::vlm_profile(&Default::default(), &self.overrides)
            .map_err(|e| anyhow!("{}: overrides: {e}", self.origin()))?;
        let mut labels: Vec<&str> = self.strategies.iter().map(StrategySpec::label).collect();
        labels.sort();
        if let Some(w) = labels.windows(2).find(|w| w[0] == w[1]) {
            return Err(anyhow!(
                "{}: strategies: label `{}` is used twice; give variants a `label`",
                self.origin(),
                w[0]
            ));
        }
        Ok(())
    }

    /// Checks every strategy's name and parameters against the registry: an unknown name, or
    /// a parameter its type does not take, is an error naming the file, line, column and field
    /// (`strategies[2].params.fusion`) when the suite came from a file, else the strategy.
    pub fn check_strategies(&self, registry: &StrategyRegistry) -> Result<()> {
        for s in &self.strategies {
            registry
                .get(&s.name)
                .map_err(|e| anyhow!("suite {}: {e}", self.name))?;
        }
        if self.comparison {
            for (i, s) in self.strategies.iter().enumerate() {
                if let Some(why) = registry.privileged(&s.name, &s.params) {
                    anyhow::bail!(
                        "suite {}: strategies[{i}] ({}) is privileged ({why}): a comparison suite refuses it",
                        self.name,
                        s.label()
                    );
                }
            }
        }
        let from_file = self.source.as_ref().filter(|(_, text)| {
            // A suite changed after loading (strategies filtered, parameters set) is checked
            // by its values.
            parse_ron::<Suite>(text, Path::new("")).is_ok_and(|s| s.strategies == self.strategies)
        });
        if let Some((origin, text)) = from_file {
            ferret_scenes::io::parse_ron_seed(text, origin, params_check::SuiteSeed(registry))?;
            return Ok(());
        }
        for (i, s) in self.strategies.iter().enumerate() {
            if let Some(check) = registry.params_check(&s.name) {
                let mut track = serde_path_to_error::Track::new();
                let value = serde_path_to_error::Deserializer::new(s.params.clone(), &mut track);
                check(&mut <dyn erased_serde::Deserializer>::erase(value)).map_err(|e| {
                    let field = match track.path().to_string().as_str() {
                        "." => "params".to_string(),
                        path => format!("params.{path}"),
                    };
                    anyhow!(
                        "suite {}: strategies[{i}] ({}): {field}: {e}",
                        self.name,
                        s.label()
                    )
                })?;
            }
        }
        Ok(())
    }

    /// The detector profiles the suite's agents perceive with: the embedded ones after its
    /// `detector.` and `domain_gap.` overrides.
    pub fn detector_library(&self) -> Result<ferret_components::perception::DetectorLibrary> {
        crate::overrides::detector_library(self.domain_gap, &self.overrides)
            .map_err(|e| anyhow!("{}: overrides: {e}", self.origin()))
    }

    /// Adds overrides (`ferret sweep`'s point) and writes their strategy edits into the
    /// strategies' parameters; checks every path as loading does.
    pub fn with_overrides(&self, extra: &[crate::overrides::Override]) -> Result<Suite> {
        let mut suite = self.clone();
        crate::overrides::apply_to_strategies(&mut suite.strategies, extra)
            .map_err(|e| anyhow!("{}: {e}", suite.origin()))?;
        suite.overrides.extend_from_slice(extra);
        suite.check()?;
        Ok(suite)
    }

    /// Goal categories episodes are drawn from.
    pub fn goal_categories(&self) -> Vec<Category> {
        if self.categories.is_empty() {
            Category::GOALS.to_vec()
        } else {
            self.categories.clone()
        }
    }

    /// The camera rig of the suite.
    pub fn camera(&self) -> Result<CameraRig> {
        match &self.sensor {
            SensorSpec::Rig(rig) => Ok(*rig),
            SensorSpec::Preset(name) => {
                let (_, text) = EMBEDDED_SENSORS
                    .iter()
                    .find(|(n, _)| n == name)
                    .ok_or_else(|| {
                        anyhow!(
                            "suite {}: sensor: unknown preset `{name}` (known: habitat, fast)",
                            self.name
                        )
                    })?;
                parse_ron(text, Path::new(&format!("config/sensors/{name}.ron")))
            }
        }
    }
}

/// The second read of a suite file: each strategy's `params` through the type its name
/// registered, so that serde's error stops at the bad token.
mod params_check {
    use std::fmt;

    use ferret_components::strategy::{ParamsCheck, StrategyRegistry};
    use serde::de::{self, DeserializeSeed, IgnoredAny, MapAccess, SeqAccess, Visitor};

    /// The whole suite: only `strategies` is read, the rest skipped.
    pub struct SuiteSeed<'a>(pub &'a StrategyRegistry);

    impl<'de> DeserializeSeed<'de> for SuiteSeed<'_> {
        type Value = ();
        fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
            d.deserialize_struct("Suite", &[], self)
        }
    }

    impl<'de> Visitor<'de> for SuiteSeed<'_> {
        type Value = ();
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a suite")
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
            while let Some(key) = map.next_key::<String>()? {
                if key == "strategies" {
                    map.next_value_seed(StrategiesSeed(self.0))?;
                } else {
                    map.next_value::<IgnoredAny>()?;
                }
            }
            Ok(())
        }
    }

    /// The list of strategies.
    struct StrategiesSeed<'a>(&'a StrategyRegistry);

    impl<'de> DeserializeSeed<'de> for StrategiesSeed<'_> {
        type Value = ();
        fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
            d.deserialize_seq(self)
        }
    }

    impl<'de> Visitor<'de> for StrategiesSeed<'_> {
        type Value = ();
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a list of strategies")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
            while seq.next_element_seed(StrategySeed(self.0))?.is_some() {}
            Ok(())
        }
    }

    /// One strategy entry: its `params` read by the check its `name` (written before them)
    /// registered.
    struct StrategySeed<'a>(&'a StrategyRegistry);

    impl<'de> DeserializeSeed<'de> for StrategySeed<'_> {
        type Value = ();
        fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
            d.deserialize_struct("StrategySpec", &["name", "label", "params"], self)
        }
    }

    impl<'de> Visitor<'de> for StrategySeed<'_> {
        type Value = ();
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a strategy entry")
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
            let mut check = None;
            while let Some(key) = map.next_key::<String>()? {
                match (key.as_str(), &check) {
                    ("name", _) => check = self.0.params_check(&map.next_value::<String>()?),
                    ("params", Some(check)) => map.next_value_seed(ParamsSeed(check.clone()))?,
                    _ => map.next_value::<IgnoredAny>().map(drop)?,
                }
            }
            Ok(())
        }
    }

    /// A strategy's parameters, read by its check.
    struct ParamsSeed(ParamsCheck);

    impl<'de> DeserializeSeed<'de> for ParamsSeed {
        type Value = ();
        fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
            (self.0)(&mut <dyn erased_serde::Deserializer>::erase(d)).map_err(de::Error::custom)
        }
    }
}
