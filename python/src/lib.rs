//! `ferret._native`: the Python package's thin layer over the ferret crates — `run` (the CLI's
//! `ferret run`, with Python policies beside the suite's strategies), `BatchEnv` (a batched
//! environment over one world), `render_view` (a frame at a given pose, for checks) and
//! `rust_baseline` (the same stepping driven from Rust, for the speed comparison).

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::Parser;
use ferret::batch_env::{BatchEnv as CoreEnv, ENV_LABEL, Observations, TurnAndWalk, batch_views};
use ferret::suite::{SensorSpec, StrategySpec, Suite};
use ferret_components::agent::Action;
use ferret_components::episode::EpisodeResult;
use ferret_components::external::{
    AgentView, ExternalParams, ExternalPolicies, ExternalPolicy, Sensor,
};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

create_exception!(
    ferret,
    FerretError,
    PyException,
    "ferret's one-line error: a suite file, field, scene or run that cannot be used."
);

fn ferret_err(e: anyhow::Error) -> PyErr {
    FerretError::new_err(format!("{e:#}"))
}

/// A frame-shaped numpy array over `v` without copying it.
fn array<'py, T: numpy::Element, const D: usize>(
    py: Python<'py>,
    v: Vec<T>,
    shape: [usize; D],
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, v).reshape(&shape[..])?.into_any())
}

/// Habitat's ObjectNav observation dict of a batch; depth normalised to [0, 1] over
/// `(min, max)` when given, as Habitat's `normalize_depth` does.
fn obs_dict<'py>(
    py: Python<'py>,
    obs: Observations,
    normalize: Option<(f32, f32)>,
) -> PyResult<Bound<'py, PyDict>> {
    let (n, h, w) = (obs.num_envs, obs.height, obs.width);
    let d = PyDict::new(py);
    if let Some(rgb) = obs.rgb {
        d.set_item("rgb", array(py, rgb, [n, h, w, 3])?)?;
    }
    if let Some(mut depth) = obs.depth {
        if let Some((lo, hi)) = normalize {
            for x in &mut depth {
                *x = ((*x - lo) / (hi - lo)).clamp(0.0, 1.0);
            }
        }
        d.set_item("depth", array(py, depth, [n, h, w, 1])?)?;
    }
    if let Some(sem) = obs.semantic {
        d.set_item("semantic", array(py, sem, [n, h, w])?)?;
    }
    d.set_item("gps", array(py, obs.gps, [n, 2])?)?;
    d.set_item("compass", array(py, obs.compass, [n, 1])?)?;
    d.set_item("objectgoal", array(py, obs.objectgoal, [n, 1])?)?;
    Ok(d)
}

/// Habitat's metric names of a finished episode, with ferret's id and status.
fn info_dict<'py>(py: Python<'py>, r: &EpisodeResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("episode_id", &r.episode_id)?;
    d.set_item("distance_to_goal", r.distance_to_goal)?;
    d.set_item("success", r.success)?;
    d.set_item("spl", r.spl)?;
    d.set_item("softspl", r.soft_spl)?;
    d.set_item("num_steps", r.num_steps)?;
    d.set_item("status", &r.status)?;
    Ok(d)
}

/// The sensors of Habitat names.
fn sensors_of(names: &[String]) -> PyResult<Vec<Sensor>> {
    names
        .iter()
        .map(|n| {
            Sensor::from_name(n).ok_or_else(|| {
                PyValueError::new_err(format!("sensors: `{n}` is not one of rgb, depth, semantic"))
            })
        })
        .collect()
}

/// A suite with the camera preset `camera`.
fn suite_with_camera(suite: &str, camera: &str) -> PyResult<Suite> {
    let mut s = Suite::load(suite).map_err(ferret_err)?;
    s.sensor = SensorSpec::Preset(camera.to_string());
    s.camera().map_err(ferret_err)?;
    Ok(s)
}

/// A Python callable acting for one strategy label.
struct PyPolicy {
    label: String,
    callable: Py<PyAny>,
}

impl ExternalPolicy for PyPolicy {
    fn act(&mut self, views: &[AgentView<'_>]) -> Result<Vec<Action>, String> {
        Python::attach(|py| {
            let slots: Vec<usize> = (0..views.len()).collect();
            let obs = batch_views(views, views.len(), &slots);
            let ids = obs.episode_ids.clone();
            let call = || -> PyResult<Vec<i64>> {
                let d = obs_dict(py, obs, None)?;
                d.set_item("episode_id", PyList::new(py, &ids)?)?;
                self.callable.call1(py, (d,))?.extract::<Vec<i64>>(py)
            };
            let ids_of = match call() {
                Ok(a) => a,
                Err(e) => {
                    return Err(format!(
                        "policy `{}` raised {}",
                        self.label,
                        e.to_string().lines().next().unwrap_or_default()
                    ));
                }
            };
            if ids_of.len() != views.len() {
                return Err(format!(
                    "policy `{}` returned {} actions for {} agents",
                    self.label,
                    ids_of.len(),
                    views.len()
                ));
            }
            ids_of
                .iter()
                .map(|&a| {
                    Action::from_habitat_id(a).ok_or_else(|| {
                        format!(
                            "policy `{}` returned {a}: not a Habitat action id (0..5)",
                            self.label
                        )
                    })
                })
                .collect()
        })
    }
}

/// `ferret run ARGV…` as the command line runs it, with Python policies by strategy label;
/// returns the output folder.
#[pyfunction]
#[pyo3(signature = (argv, policies=None))]
fn run(py: Python<'_>, argv: Vec<String>, policies: Option<Bound<'_, PyDict>>) -> PyResult<String> {
    let cli = ferret::cli::Cli::try_parse_from(
        ["ferret".to_string(), "run".to_string()]
            .into_iter()
            .chain(argv),
    )
    .map_err(|e| FerretError::new_err(e.to_string().trim().to_string()))?;
    let ferret::cli::Command::Run(args) = cli.command else {
        return Err(FerretError::new_err("only `run` is available from Python"));
    };
    let mut map: BTreeMap<String, Box<dyn ExternalPolicy>> = BTreeMap::new();
    if let Some(p) = policies {
        for (k, v) in p.iter() {
            let label: String = k.extract()?;
            if !v.is_callable() {
                return Err(PyValueError::new_err(format!(
                    "policies[{label:?}]: not callable"
                )));
            }
            map.insert(
                label.clone(),
                Box::new(PyPolicy {
                    label,
                    callable: v.unbind(),
                }),
            );
        }
    }
    py.detach(|| ferret::cli::run_command_with(&args, map))
        .map(|p| p.display().to_string())
        .map_err(ferret_err)
}

/// A batched environment: `num_envs` slots over one world (see the Python `ferret.BatchEnv`).
#[pyclass(unsendable)]
struct BatchEnv {
    env: CoreEnv,
    normalize: Option<(f32, f32)>,
    active: Vec<bool>,
    poses: Vec<f32>,
    episode_ids: Vec<String>,
    finished: bool,
    rig: (u32, u32, f32, f32),
}

impl BatchEnv {
    fn keep(&mut self, obs: &Observations) {
        self.active = obs.active.clone();
        self.poses = obs.poses.clone();
        self.episode_ids = obs.episode_ids.clone();
    }
}

#[pymethods]
impl BatchEnv {
    #[new]
    #[pyo3(signature = (suite, num_envs, camera="fast", sensors=None, out=None, normalize_depth=false))]
    fn new(
        suite: &str,
        num_envs: usize,
        camera: &str,
        sensors: Option<Vec<String>>,
        out: Option<String>,
        normalize_depth: bool,
    ) -> PyResult<BatchEnv> {
        let suite = suite_with_camera(suite, camera)?;
        let rig = suite.camera().map_err(ferret_err)?;
        let sensors = match sensors {
            Some(names) => sensors_of(&names)?,
            None => ExternalParams::default().sensors,
        };
        let out =
            PathBuf::from(out.ok_or_else(|| PyValueError::new_err("out: a folder is needed"))?);
        let env = CoreEnv::new(&suite, num_envs, sensors, out).map_err(ferret_err)?;
        Ok(BatchEnv {
            env,
            normalize: normalize_depth.then_some((rig.min_depth_m, rig.max_depth_m)),
            active: vec![false; num_envs],
            poses: vec![0.0; num_envs * 5],
            episode_ids: vec![String::new(); num_envs],
            finished: false,
            rig: (rig.width, rig.height, rig.min_depth_m, rig.max_depth_m),
        })
    }

    /// The first observations of every slot.
    fn reset<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let env = &mut self.env;
        let obs = py.detach(|| env.reset()).map_err(ferret_err)?;
        self.keep(&obs);
        obs_dict(py, obs, self.normalize)
    }

    /// One Habitat action id per slot; returns `(obs, done, infos)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyAny>, Bound<'py, PyList>)> {
        let ids = actions.as_slice()?.to_vec();
        // The caller's mistakes are ValueErrors; what the world reports is ferret's.
        self.env
            .check_step(&ids)
            .map_err(|e| PyValueError::new_err(format!("{e:#}")))?;
        let env = &mut self.env;
        let out = py.detach(|| env.step(&ids)).map_err(ferret_err)?;
        self.finished = out.finished;
        if !out.finished {
            self.keep(&out.obs);
        } else {
            self.active = vec![false; self.active.len()];
        }
        let infos = PyList::empty(py);
        for r in &out.results {
            match r {
                Some(r) => infos.append(info_dict(py, r)?)?,
                None => infos.append(PyDict::new(py))?,
            }
        }
        let done = PyArray1::from_vec(py, out.done).into_any();
        let obs = if out.finished {
            let (w, h) = (self.rig.0 as usize, self.rig.1 as usize);
            let n = self.active.len();
            let mut empty = out.obs;
            empty.height = h;
            empty.width = w;
            empty.gps = vec![0.0; 2 * n];
            empty.compass = vec![0.0; n];
            empty.objectgoal = vec![0; n];
            obs_dict(py, empty, None)?
        } else {
            obs_dict(py, out.obs, self.normalize)?
        };
        Ok((obs, done, infos))
    }

    /// Slots.
    #[getter]
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    /// `[N]` which slots hold a live episode.
    #[getter]
    fn active<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        PyArray1::from_vec(py, self.active.clone()).into_any()
    }

    /// `[N, 5]` base point x, y, z (m), yaw and pitch (rad) of each slot's agent.
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array(py, self.poses.clone(), [self.active.len(), 5])
    }

    /// `[N]` each slot's episode id (`""` when inactive).
    #[getter]
    fn episode_ids(&self) -> Vec<String> {
        self.episode_ids.clone()
    }

    /// Whether every episode of the suite has finished.
    #[getter]
    fn finished(&self) -> bool {
        self.finished
    }

    /// `(width, height, min_depth_m, max_depth_m)` of the camera.
    #[getter]
    fn camera(&self) -> (u32, u32, f32, f32) {
        self.rig
    }

    /// Finished episodes as `episodes.jsonl` lines (JSON text), in the order they finished.
    #[getter]
    fn episodes_done_json(&self) -> PyResult<Vec<String>> {
        self.env
            .episodes_done()
            .iter()
            .map(|r| serde_json::to_string(r).map_err(|e| FerretError::new_err(e.to_string())))
            .collect()
    }

    /// Stops the world (live episodes are not written) and waits for it.
    fn close(&mut self, py: Python<'_>) {
        let env = &mut self.env;
        py.detach(|| env.close());
    }
}

/// RGB, depth (m) and instance ids of the suite's camera at a pose in one of its scenes, as
/// the simulator renders them: `(rgb [H,W,3], depth [H,W,1], semantic [H,W])`.
#[pyfunction]
#[pyo3(signature = (suite, scene_id, position, yaw, pitch, camera="fast"))]
fn render_view<'py>(
    py: Python<'py>,
    suite: &str,
    scene_id: &str,
    position: [f32; 3],
    yaw: f32,
    pitch: f32,
    camera: &str,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let suite = suite_with_camera(suite, camera)?;
    let rig = suite.camera().map_err(ferret_err)?;
    let (rgb, depth, sem) = py
        .detach(|| -> anyhow::Result<(Vec<u8>, Vec<f32>, Vec<u32>)> {
            let (scenes, _) = ferret::episodes::suite_scenes(&suite);
            let scene = scenes
                .into_iter()
                .find(|s| s.scene().id == scene_id)
                .ok_or_else(|| anyhow::anyhow!("scene `{scene_id}` is not among the suite's"))?;
            let options = ferret_scenes::solid::CompileOptions {
                renderer: suite.renderer,
                ..Default::default()
            };
            let loaded = scene.compile(options, suite.house.body)?;
            let n = rig.pixels();
            let (mut rgb, mut depth, mut sem) = (vec![0u8; 3 * n], vec![0f32; n], vec![0u32; n]);
            let eye = glam::Vec3::from(position) + glam::Vec3::Y * rig.height_m;
            ferret_systems::sense::render_frame(
                &loaded.geometry.rays,
                &rig,
                eye,
                yaw,
                pitch,
                Some(&mut depth),
                Some(&mut sem),
                Some(&mut rgb),
            );
            Ok((rgb, depth, sem))
        })
        .map_err(ferret_err)?;
    let (w, h) = (rig.width as usize, rig.height as usize);
    Ok((
        array(py, rgb, [h, w, 3])?,
        array(py, depth, [h, w, 1])?,
        array(py, sem, [h, w])?,
    ))
}

/// The same stepping driven from Rust: `num_envs` live episodes of `suite` at `camera` with
/// `sensors`, acted for by the turn-and-walk rule; `(agent_steps, stepping_seconds)`.
#[pyfunction]
#[pyo3(signature = (suite, num_envs, out, camera="fast", sensors=None))]
fn rust_baseline(
    py: Python<'_>,
    suite: &str,
    num_envs: usize,
    out: String,
    camera: &str,
    sensors: Option<Vec<String>>,
) -> PyResult<(u64, f64)> {
    let mut suite = suite_with_camera(suite, camera)?;
    let sensors = match sensors {
        Some(names) => sensors_of(&names)?,
        None => ExternalParams::default().sensors,
    };
    suite.strategies = vec![StrategySpec {
        name: "external".into(),
        label: Some(ENV_LABEL.into()),
        params: ExternalParams { sensors }.to_ron(),
    }];
    let options = ferret::runner::RunOptions {
        parallel: Some(num_envs),
        ..Default::default()
    };
    let report = py
        .detach(|| {
            ferret::runner::run_suite(&suite, std::path::Path::new(&out), &options, |app| {
                app.world_mut()
                    .resource_mut::<ExternalPolicies>()
                    .0
                    .insert(ENV_LABEL.into(), Box::new(TurnAndWalk));
            })
        })
        .map_err(ferret_err)?;
    Ok((report.agent_steps, report.step_seconds))
}

/// Sizes the worker pools once per process (later calls keep the first sizes).
#[pyfunction]
#[pyo3(signature = (threads=None))]
fn init_threads(threads: Option<usize>) {
    ferret::runner::init_thread_pools(threads);
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("FerretError", m.py().get_type::<FerretError>())?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(render_view, m)?)?;
    m.add_function(wrap_pyfunction!(rust_baseline, m)?)?;
    m.add_function(wrap_pyfunction!(init_threads, m)?)?;
    m.add_class::<BatchEnv>()?;
    Ok(())
}
