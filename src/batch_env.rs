//! A batched environment over one world (the Python package's `BatchEnv`): `num_envs` slots,
//! each holding one live episode of the suite; `step` applies one action per slot and returns
//! the next observations, refilling finished slots with the suite's next episodes until it is
//! exhausted, like a vector environment's auto-reset.
//!
//! The world runs the suite through the ordinary runner on its own thread with an `external`
//! strategy whose policy hands each step's observations over and waits for the actions, so an
//! environment's episodes are the runner's, written to `episodes.jsonl` as a run writes them.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use anyhow::{Result, anyhow};
use bevy_ecs::entity::Entity;
use ferret_components::agent::Action;
use ferret_components::episode::EpisodeResult;
use ferret_components::external::{AgentView, ExternalPolicies, ExternalPolicy, Sensor};

use crate::runner::{RunOptions, RunReport, run_suite};
use crate::suite::{StrategySpec, Suite};

/// The strategy label of an environment's agents.
pub const ENV_LABEL: &str = "env";

/// The observations of every slot, batched slot-major (Habitat's ObjectNav names).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Observations {
    /// Slots.
    pub num_envs: usize,
    /// Frame height and width (px).
    pub height: usize,
    /// Frame width (px).
    pub width: usize,
    /// `[N, H, W, 3]` RGB when observed.
    pub rgb: Option<Vec<u8>>,
    /// `[N, H, W, 1]` depth (m) when observed.
    pub depth: Option<Vec<f32>>,
    /// `[N, H, W]` instance ids when observed.
    pub semantic: Option<Vec<u32>>,
    /// `[N, 2]` GPS: forward, right from the start (m).
    pub gps: Vec<f32>,
    /// `[N, 1]` compass (rad).
    pub compass: Vec<f32>,
    /// `[N, 1]` goal task id.
    pub objectgoal: Vec<i64>,
    /// `[N]` whether the slot holds a live episode (an exhausted suite empties slots).
    pub active: Vec<bool>,
    /// `[N]` the slot's episode id (`scene_id:index`), empty when inactive.
    pub episode_ids: Vec<String>,
    /// `[N, 5]` base point x, y, z (m), yaw and pitch (rad): for checks, not for agents.
    pub poses: Vec<f32>,
}

/// What a step returns besides the observations.
#[derive(Clone, Debug, Default)]
pub struct StepOutput {
    /// The observations after the step (a refilled slot shows its new episode's first).
    pub obs: Observations,
    /// `[N]` whether the slot's episode ended in this step.
    pub done: Vec<bool>,
    /// `[N]` the ended episode's result, where `done`.
    pub results: Vec<Option<EpisodeResult>>,
    /// No live episode is left: the suite is exhausted.
    pub finished: bool,
}

/// What the world thread hands over.
enum Message {
    Step(StepOutput),
    Finished(
        Result<RunReport, String>,
        Vec<bool>,
        Vec<Option<EpisodeResult>>,
    ),
}

/// Episodes that ended since the last hand-over, per slot.
#[derive(Default)]
struct Ended {
    done: Vec<bool>,
    results: Vec<Option<EpisodeResult>>,
}

/// The policy the world thread calls: hands the views over and waits for the actions.
struct Bridge {
    slots: Vec<Option<Entity>>,
    ended: Arc<Mutex<Ended>>,
    finished: Arc<Mutex<Vec<EpisodeResult>>>,
    to_env: Sender<Message>,
    /// Behind a lock only because a resource must be `Sync`; one thread ever takes it.
    from_env: Mutex<Receiver<Vec<i64>>>,
}

/// The views of live agents batched into `num_envs` slots (`slot_of[k]` is view k's slot;
/// other slots stay zero and inactive); a sensor is batched when the views carry it.
pub fn batch_views(views: &[AgentView<'_>], num_envs: usize, slot_of: &[usize]) -> Observations {
    let n = num_envs;
    let first = views.first();
    let (w, h) = first.map_or((0, 0), |v| (v.size.0 as usize, v.size.1 as usize));
    let px = w * h;
    let mut obs = Observations {
        num_envs: n,
        height: h,
        width: w,
        rgb: first.and_then(|v| v.rgb).map(|_| vec![0; n * px * 3]),
        depth: first.and_then(|v| v.depth).map(|_| vec![0.0; n * px]),
        semantic: first.and_then(|v| v.semantic).map(|_| vec![0; n * px]),
        gps: vec![0.0; n * 2],
        compass: vec![0.0; n],
        objectgoal: vec![0; n],
        active: vec![false; n],
        episode_ids: vec![String::new(); n],
        poses: vec![0.0; n * 5],
    };
    for (v, &s) in views.iter().zip(slot_of) {
        if let (Some(dst), Some(src)) = (obs.rgb.as_mut(), v.rgb) {
            dst[s * px * 3..(s + 1) * px * 3].copy_from_slice(src);
        }
        if let (Some(dst), Some(src)) = (obs.depth.as_mut(), v.depth) {
            dst[s * px..(s + 1) * px].copy_from_slice(src);
        }
        if let (Some(dst), Some(src)) = (obs.semantic.as_mut(), v.semantic) {
            dst[s * px..(s + 1) * px].copy_from_slice(src);
        }
        obs.gps[2 * s..2 * s + 2].copy_from_slice(&v.gps);
        obs.compass[s] = v.compass;
        obs.objectgoal[s] = v.goal as i64;
        obs.active[s] = true;
        obs.episode_ids[s] = v.episode_id.to_string();
        let (p, yaw, pitch) = v.pose;
        obs.poses[5 * s..5 * s + 5].copy_from_slice(&[p.x, p.y, p.z, yaw, pitch]);
    }
    obs
}

impl ExternalPolicy for Bridge {
    fn act(&mut self, views: &[AgentView<'_>]) -> Result<Vec<Action>, String> {
        // New episodes take the lowest free slots, in episode-id order.
        let mut slot_of = Vec::with_capacity(views.len());
        for v in views {
            let s = match self.slots.iter().position(|e| *e == Some(v.entity)) {
                Some(s) => s,
                None => {
                    let free = self
                        .slots
                        .iter()
                        .position(Option::is_none)
                        .ok_or("more live episodes than slots")?;
                    self.slots[free] = Some(v.entity);
                    free
                }
            };
            slot_of.push(s);
        }
        let obs = batch_views(views, self.slots.len(), &slot_of);
        let (done, results) = {
            let mut e = self.ended.lock().expect("not poisoned");
            let n = self.slots.len();
            (
                std::mem::replace(&mut e.done, vec![false; n]),
                std::mem::replace(&mut e.results, vec![None; n]),
            )
        };
        let out = StepOutput {
            obs,
            done,
            results,
            finished: false,
        };
        self.to_env
            .send(Message::Step(out))
            .map_err(|_| "the environment was closed".to_string())?;
        let ids = self
            .from_env
            .lock()
            .expect("not poisoned")
            .recv()
            .map_err(|_| "the environment was closed".to_string())?;
        slot_of
            .iter()
            .map(|&s| {
                Action::from_habitat_id(ids[s])
                    .ok_or_else(|| format!("action {} is not a Habitat action id", ids[s]))
            })
            .collect()
    }

    fn episode_ended(&mut self, entity: Entity, result: &EpisodeResult) {
        if let Some(s) = self.slots.iter().position(|e| *e == Some(entity)) {
            self.slots[s] = None;
            let mut e = self.ended.lock().expect("not poisoned");
            e.done[s] = true;
            e.results[s] = Some(result.clone());
        }
        self.finished
            .lock()
            .expect("not poisoned")
            .push(result.clone());
    }
}

/// The environment: a world on its own thread, driven one batched step at a time.
pub struct BatchEnv {
    num_envs: usize,
    to_world: Option<Sender<Vec<i64>>>,
    from_world: Option<Receiver<Message>>,
    thread: Option<JoinHandle<()>>,
    finished: Arc<Mutex<Vec<EpisodeResult>>>,
    last_active: Vec<bool>,
    done: bool,
    report: Option<Result<RunReport, String>>,
    cancel: Arc<AtomicBool>,
}

impl BatchEnv {
    /// An environment of `num_envs` slots over `suite`'s episodes, observing `sensors`, writing
    /// its results into `out` (a run folder, resumable as any).
    pub fn new(
        suite: &Suite,
        num_envs: usize,
        sensors: Vec<Sensor>,
        out: PathBuf,
    ) -> Result<BatchEnv> {
        if num_envs == 0 {
            return Err(anyhow!("num_envs: must be at least 1"));
        }
        let mut suite = suite.clone();
        suite.strategies = vec![StrategySpec {
            name: "external".into(),
            label: Some(ENV_LABEL.into()),
            params: ferret_components::external::ExternalParams { sensors }.to_ron(),
        }];
        suite.check()?;
        let (to_env, from_world) = channel();
        let (to_world, from_env) = channel();
        let ended = Arc::new(Mutex::new(Ended {
            done: vec![false; num_envs],
            results: vec![None; num_envs],
        }));
        let finished = Arc::new(Mutex::new(Vec::new()));
        let cancel = Arc::new(AtomicBool::new(false));
        let bridge = Bridge {
            slots: vec![None; num_envs],
            ended: ended.clone(),
            finished: finished.clone(),
            to_env: to_env.clone(),
            from_env: Mutex::new(from_env),
        };
        let stop = cancel.clone();
        let thread = std::thread::Builder::new()
            .name("ferret-world".into())
            .spawn(move || {
                let options = RunOptions {
                    parallel: Some(num_envs),
                    cancel: Some(stop),
                    ..Default::default()
                };
                let mut bridge = Some(bridge);
                let report = run_suite(&suite, &out, &options, |app| {
                    let policy: Box<dyn ExternalPolicy> = Box::new(bridge.take().expect("once"));
                    app.world_mut()
                        .resource_mut::<ExternalPolicies>()
                        .0
                        .insert(ENV_LABEL.into(), policy);
                })
                .map_err(|e| format!("{e:#}"));
                let e = std::mem::take(&mut *ended.lock().expect("not poisoned"));
                let _ = to_env.send(Message::Finished(report, e.done, e.results));
            })?;
        Ok(BatchEnv {
            num_envs,
            to_world: Some(to_world),
            from_world: Some(from_world),
            thread: Some(thread),
            finished,
            last_active: vec![false; num_envs],
            done: false,
            report: None,
            cancel,
        })
    }

    /// Slots.
    pub fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Waits for the world's next hand-over.
    fn receive(&mut self) -> Result<StepOutput> {
        let rx = self
            .from_world
            .as_ref()
            .ok_or_else(|| anyhow!("the environment is closed"))?;
        match rx.recv() {
            Ok(Message::Step(out)) => {
                self.last_active = out.obs.active.clone();
                Ok(out)
            }
            Ok(Message::Finished(report, done, results)) => {
                self.done = true;
                let failed = report.as_ref().err().cloned();
                self.report = Some(report);
                if let Some(e) = failed {
                    return Err(anyhow!(e));
                }
                let n = self.num_envs;
                self.last_active = vec![false; n];
                Ok(StepOutput {
                    obs: Observations {
                        num_envs: n,
                        active: vec![false; n],
                        episode_ids: vec![String::new(); n],
                        ..Default::default()
                    },
                    done,
                    results,
                    finished: true,
                })
            }
            Err(_) => Err(anyhow!("the world thread ended unexpectedly")),
        }
    }

    /// The first observations (the world prepares the suite's scenes first).
    pub fn reset(&mut self) -> Result<Observations> {
        if self.done {
            return Err(anyhow!(
                "reset: the suite is exhausted; make a new environment"
            ));
        }
        if self.last_active.iter().any(|&a| a) {
            return Err(anyhow!(
                "reset: already running; make a new environment to start again"
            ));
        }
        Ok(self.receive()?.obs)
    }

    /// Whether `actions` can be stepped now: one Habitat id 0..5 per live slot, after `reset`
    /// and before the suite is exhausted. The error is the caller's mistake, in one line.
    pub fn check_step(&self, actions: &[i64]) -> Result<()> {
        if self.done {
            return Err(anyhow!(
                "step: the suite is exhausted (every episode finished)"
            ));
        }
        if !self.last_active.iter().any(|&a| a) {
            return Err(anyhow!("step: call reset() first"));
        }
        if actions.len() != self.num_envs {
            return Err(anyhow!(
                "actions: expected {} action ids (one per env), got {}",
                self.num_envs,
                actions.len()
            ));
        }
        for (i, (&a, &live)) in actions.iter().zip(&self.last_active).enumerate() {
            if live && Action::from_habitat_id(a).is_none() {
                return Err(anyhow!(
                    "actions[{i}] = {a}: not a Habitat action id (0 STOP, 1 MOVE_FORWARD, 2 TURN_LEFT, 3 TURN_RIGHT, 4 LOOK_UP, 5 LOOK_DOWN)"
                ));
            }
        }
        Ok(())
    }

    /// Applies one Habitat action id per slot (inactive slots' are ignored) and returns what
    /// follows; actions [`BatchEnv::check_step`] refuses are an error and nothing moves.
    pub fn step(&mut self, actions: &[i64]) -> Result<StepOutput> {
        self.check_step(actions)?;
        let ids: Vec<i64> = actions
            .iter()
            .zip(&self.last_active)
            .map(|(&a, &live)| if live { a } else { 0 })
            .collect();
        self.to_world
            .as_ref()
            .ok_or_else(|| anyhow!("the environment is closed"))?
            .send(ids)
            .map_err(|_| anyhow!("the world thread ended unexpectedly"))?;
        self.receive()
    }

    /// Results of the episodes finished so far, in the order they finished.
    pub fn episodes_done(&self) -> Vec<EpisodeResult> {
        self.finished.lock().expect("not poisoned").clone()
    }

    /// The run's report once the suite is exhausted.
    pub fn report(&self) -> Option<&Result<RunReport, String>> {
        self.report.as_ref()
    }

    /// Stops the world after its current step (live episodes are not written: a rerun into
    /// the same folder runs them again) and waits for its thread.
    pub fn close(&mut self) {
        self.cancel.store(true, Ordering::SeqCst);
        self.to_world = None;
        self.from_world = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for BatchEnv {
    fn drop(&mut self) {
        self.close();
    }
}

/// A trivial policy for checks and benchmarks, the same rule as the Python tests' numpy one:
/// MOVE_FORWARD unless the centre pixel's depth reads a surface nearer than 0.6 m, then
/// TURN_LEFT; never STOP. It needs the depth sensor and is deterministic per episode.
pub struct TurnAndWalk;

impl TurnAndWalk {
    /// The action for one depth frame of `width × height` pixels.
    pub fn action(depth: &[f32], width: usize, height: usize) -> Action {
        let d = depth[(height / 2) * width + width / 2];
        if d > 0.0 && d < 0.6 {
            Action::TurnLeft
        } else {
            Action::MoveForward
        }
    }
}

impl ExternalPolicy for TurnAndWalk {
    fn act(&mut self, views: &[AgentView<'_>]) -> Result<Vec<Action>, String> {
        views
            .iter()
            .map(|v| {
                let depth = v.depth.ok_or("turn-and-walk needs the depth sensor")?;
                Ok(TurnAndWalk::action(
                    depth,
                    v.size.0 as usize,
                    v.size.1 as usize,
                ))
            })
            .collect()
    }
}
