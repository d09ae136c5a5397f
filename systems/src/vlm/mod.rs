//! Reason: VLM request entities, answered by a backend while the world keeps stepping
//! (ARCHITECTURE "VLM requests", docs/METHODS.md §3).
//!
//! A strategy spawns a [`VlmRequest`] entity; `dispatch_vlm_requests` marks its agent
//! [`AwaitingVlm`], answers it from the cache or an inline backend at once, or hands it to the
//! worker threads of a blocking one; `collect_vlm_replies` inserts the [`VlmReply`] when it is
//! back, releases the agent and books the call on the agent's [`Measures`]. The kit's slot
//! systems then move the typed answer into the agent's `Asking` slot and despawn the request
//! (`ReasonSet::Receive`).
//!
//! - [`simulated`]: the offline, deterministic backend (answers from what a request shows).
//! - [`openai`]: OpenAI-compatible chat completions over HTTP.
//! - [`cache`]: the content-addressed on-disk cache wrapping either.
//! - [`prompts`]: the prompt templates of `config/prompts/`.
//! - [`protocol`]: the questions on the wire, one module per question behind a trait.
//! - [`schema`]: the answers' JSON schemas and their check.
//! - [`views`]: the pictures requests carry, and writing them to PNG.
//! - [`topview`]: the top-view map picture with visual prompts (TopV-Nav) and its legend.

pub mod cache;
pub mod openai;
pub mod prompts;
pub mod protocol;
pub mod schema;
pub mod simulated;
pub mod topview;
pub mod views;

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferret_components::agent::AwaitingVlm;
use ferret_components::episode::{EpisodeEnded, Measures};
use ferret_components::vlm::{VlmProfile, VlmReply, VlmRequest};

use crate::schedule::{ReasonSet, Step};

use cache::VlmCache;
use prompts::{Prompt, Prompts};

/// Adds request dispatch and reply collection to Reason; inserts a simulated
/// [`VlmService`] unless the app already has one.
pub struct VlmPlugin;

impl Plugin for VlmPlugin {
    fn build(&self, app: &mut App) {
        if !app.world().contains_resource::<VlmService>() {
            let service = VlmService::new(&VlmProfile::default(), None, None)
                .expect("the default simulated profile builds");
            app.insert_resource(service);
        }
        app.add_systems(
            Step,
            (dispatch_vlm_requests, collect_vlm_replies)
                .chain()
                .in_set(ReasonSet::Dispatch),
        );
    }
}

/// What a backend sends back before it is checked: the answer's JSON text and the call's cost.
#[derive(Clone, Debug, PartialEq)]
pub struct RawReply {
    /// The model's answer (JSON text, unchecked).
    pub json: String,
    /// Time the call took (s).
    pub latency_s: f64,
    /// Prompt tokens.
    pub tokens_in: u32,
    /// Completion tokens.
    pub tokens_out: u32,
}

/// A model behind the request entities.
pub trait VlmBackend: Send + Sync {
    /// `simulated`, `openai`, … (part of the cache key).
    fn name(&self) -> &str;
    /// The model (part of the cache key).
    fn model(&self) -> &str;
    /// Whether a call waits on I/O: such calls run on worker threads, the others inline.
    fn blocking(&self) -> bool;
    /// Bytes beyond prompt and images that the answer depends on (the cache key includes them).
    fn key_extra(&self, request: &VlmRequest) -> Vec<u8>;
    /// Asks the question; `Err` is a failure for good (after the backend's own retries).
    fn call(&self, request: &VlmRequest, prompt: &Prompt) -> Result<RawReply, String>;
}

/// A request handed to the worker threads.
struct Job {
    entity: Entity,
    request: VlmRequest,
    prompt: Prompt,
    key: String,
}

/// A finished job: the reply to insert and, when the model answered, what to cache.
type Done = (Entity, VlmReply, Option<(String, RawReply)>);

/// The backend, its cache and its worker threads (a resource).
#[derive(Resource)]
pub struct VlmService {
    backend: Arc<dyn VlmBackend>,
    prompts: Prompts,
    cache: Option<VlmCache>,
    jobs: Option<Mutex<Sender<Job>>>,
    done: Mutex<Receiver<Done>>,
    done_tx: Mutex<Sender<Done>>,
    in_flight: usize,
    save_images: Option<PathBuf>,
    breaker: Breaker,
    /// Requests answered from the cache.
    pub cache_hits: u64,
    /// Requests that reached the backend.
    pub backend_calls: u64,
}

/// Gives up on a backend that failed this many calls in a row (0: never), and says so.
#[derive(Debug, Default)]
struct Breaker {
    after: u32,
    in_a_row: u32,
    open: bool,
    warned: u32,
}

/// Failures printed on stderr before the rest go to the debug log.
const WARN_FIRST_FAILURES: u32 = 3;

impl Breaker {
    /// Books a reply from the backend (not the cache).
    fn book(&mut self, kind: &str, error: Option<&String>) {
        let Some(error) = error else {
            self.in_a_row = 0;
            return;
        };
        self.in_a_row += 1;
        if self.warned < WARN_FIRST_FAILURES {
            self.warned += 1;
            eprintln!("warning: VLM {kind}: {error}");
        }
        if self.after > 0 && self.in_a_row >= self.after && !self.open {
            self.open = true;
            eprintln!(
                "warning: VLM: {} calls in a row failed; no more calls this run, every question now fails at once (`circuit_breaker_failures` in the profile)",
                self.in_a_row
            );
        }
    }
}

/// A request already dispatched, waiting for its reply.
#[derive(Component)]
pub struct VlmInFlight;

impl VlmService {
    /// The service a profile names, with an optional cache folder and a folder to write every
    /// attached picture to.
    pub fn new(
        profile: &VlmProfile,
        cache: Option<PathBuf>,
        save_images: Option<PathBuf>,
    ) -> Result<VlmService, String> {
        let backend: Arc<dyn VlmBackend> = match profile.backend.as_str() {
            "simulated" => Arc::new(simulated::SimulatedVlm::new(profile.clone())?),
            "openai" => Arc::new(openai::OpenAiVlm::new(profile.clone())?),
            other => {
                return Err(format!(
                    "VLM profile: backend \"{other}\" is not \"simulated\" or \"openai\""
                ));
            }
        };
        let mut service =
            VlmService::with_backend(backend, profile.max_concurrency, cache, save_images);
        service.breaker.after = profile.circuit_breaker_failures;
        Ok(service)
    }

    /// A service around any backend; blocking backends get `workers` threads.
    pub fn with_backend(
        backend: Arc<dyn VlmBackend>,
        workers: usize,
        cache: Option<PathBuf>,
        save_images: Option<PathBuf>,
    ) -> VlmService {
        let (done_tx, done) = channel::<Done>();
        let jobs = backend.blocking().then(|| {
            let (tx, rx) = channel::<Job>();
            let rx = Arc::new(Mutex::new(rx));
            for _ in 0..workers.max(1) {
                let (rx, out, backend) = (rx.clone(), done_tx.clone(), backend.clone());
                std::thread::spawn(move || {
                    loop {
                        let job = match rx.lock() {
                            Ok(rx) => rx.recv(),
                            Err(_) => return,
                        };
                        let Ok(job) = job else { return };
                        let raw = call_caught(backend.as_ref(), &job.request, &job.prompt);
                        let reply = check(&job.request, &raw);
                        let keep = raw.ok().map(|r| (job.key, r));
                        if out.send((job.entity, reply, keep)).is_err() {
                            return;
                        }
                    }
                });
            }
            Mutex::new(tx)
        });
        VlmService {
            backend,
            prompts: Prompts::embedded(),
            cache: cache.map(VlmCache::new),
            jobs,
            done: Mutex::new(done),
            done_tx: Mutex::new(done_tx),
            in_flight: 0,
            save_images,
            breaker: Breaker::default(),
            cache_hits: 0,
            backend_calls: 0,
        }
    }

    /// The backend's name.
    pub fn backend_name(&self) -> &str {
        self.backend.name()
    }
}

/// Calls the backend; a panic in it is a failed call for this request, not a dead worker (a
/// dead worker would leave its request in flight for ever).
fn call_caught(
    backend: &dyn VlmBackend,
    request: &VlmRequest,
    prompt: &Prompt,
) -> Result<RawReply, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        backend.call(request, prompt)
    }))
    .unwrap_or_else(|panic| {
        let what = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        Err(format!("the VLM backend panicked: {what}"))
    })
}

/// Checks a backend's raw answer against the query's schema and parses it into a reply.
fn check(request: &VlmRequest, raw: &Result<RawReply, String>) -> VlmReply {
    let failed = |error: String, r: Option<&RawReply>| VlmReply {
        answer: None,
        latency_s: r.map_or(0.0, |r| r.latency_s),
        tokens_in: r.map_or(0, |r| r.tokens_in),
        tokens_out: r.map_or(0, |r| r.tokens_out),
        cached: false,
        error: Some(error),
    };
    let raw = match raw {
        Ok(r) => r,
        Err(e) => return failed(e.clone(), None),
    };
    let value: serde_json::Value = match serde_json::from_str(raw.json.trim()) {
        Ok(v) => v,
        Err(e) => return failed(format!("invalid: answer is not JSON ({e})"), Some(raw)),
    };
    match protocol::parse_answer(&request.query, &value) {
        Ok(answer) => VlmReply {
            answer: Some(answer),
            latency_s: raw.latency_s,
            tokens_in: raw.tokens_in,
            tokens_out: raw.tokens_out,
            cached: false,
            error: None,
        },
        Err(e) => failed(format!("invalid: {e}"), Some(raw)),
    }
}

/// Requests not dispatched yet.
type Undispatched = (Without<VlmReply>, Without<VlmInFlight>);

/// Marks the asking agents as waiting and answers new requests from the cache or an inline
/// backend, or queues them for the workers.
pub fn dispatch_vlm_requests(
    mut commands: Commands,
    mut service: ResMut<VlmService>,
    new: Query<(Entity, &VlmRequest), Undispatched>,
) {
    let mut new: Vec<(Entity, &VlmRequest)> = new.iter().collect();
    new.sort_by_key(|(e, _)| *e);
    for (entity, request) in new {
        commands.entity(request.agent).try_insert(AwaitingVlm);
        commands.entity(entity).insert(VlmInFlight);
        let prompt = service.prompts.render(&request.query);
        if let Some(dir) = &service.save_images {
            views::save_request_images(dir, request, entity);
        }
        let key = cache::key(service.backend.as_ref(), request, &prompt);
        if let Some(raw) = service.cache.as_ref().and_then(|c| c.get(&key)) {
            service.cache_hits += 1;
            let mut reply = check(request, &Ok(raw));
            reply.cached = true;
            send_done(&service, (entity, reply, None));
            continue;
        }
        if service.breaker.open {
            let given_up = format!(
                "the VLM backend was given up after {} failed calls in a row",
                service.breaker.after
            );
            let reply = check(request, &Err(given_up));
            send_done(&service, (entity, reply, None));
            continue;
        }
        service.backend_calls += 1;
        match &service.jobs {
            Some(jobs) => {
                let job = Job {
                    entity,
                    request: request.clone(),
                    prompt,
                    key,
                };
                let sent = jobs.lock().is_ok_and(|jobs| jobs.send(job).is_ok());
                if sent {
                    service.in_flight += 1;
                    continue;
                }
                let reply = check(request, &Err("VLM workers are gone".into()));
                send_done(&service, (entity, reply, None));
            }
            None => {
                let raw = call_caught(service.backend.as_ref(), request, &prompt);
                let reply = check(request, &raw);
                let keep = raw.ok().map(|r| (key, r));
                send_done(&service, (entity, reply, keep));
            }
        }
    }
}

fn send_done(service: &VlmService, done: Done) {
    if let Ok(tx) = service.done_tx.lock() {
        let _ = tx.send(done);
    }
}

/// Live agents that are not waiting for a reply.
type FreeAgents = (With<Measures>, Without<AwaitingVlm>, Without<EpisodeEnded>);

/// Inserts the replies that are back, releases their agents and books the calls. When every
/// live agent is waiting, blocks until a reply arrives instead of spinning the schedule.
pub fn collect_vlm_replies(
    mut commands: Commands,
    mut service: ResMut<VlmService>,
    requests: Query<&VlmRequest, With<VlmInFlight>>,
    mut agents: Query<&mut Measures>,
    free: Query<(), FreeAgents>,
) {
    let mut done = Vec::new();
    if let Ok(rx) = service.done.lock() {
        done.extend(rx.try_iter());
        // Dispatch's markers are applied by now (chained systems get a sync point between).
        let all_waiting = free.is_empty() && service.in_flight > 0;
        if done.is_empty() && all_waiting {
            loop {
                match rx.recv_timeout(Duration::from_millis(200)) {
                    Ok(d) => {
                        done.push(d);
                        done.extend(rx.try_iter());
                        break;
                    }
                    Err(RecvTimeoutError::Timeout) => continue,
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            }
        }
    }
    done.sort_by_key(|d| d.0);
    for (entity, reply, keep) in done {
        if !reply.cached && service.jobs.is_some() {
            service.in_flight = service.in_flight.saturating_sub(1);
        }
        if let (Some(cache), Some((key, raw))) = (&service.cache, keep)
            && let Err(e) = cache.put(&key, &raw)
        {
            tracing::warn!("VLM cache: {e}");
        }
        let Ok(request) = requests.get(entity) else {
            continue;
        };
        if let Ok(mut m) = agents.get_mut(request.agent) {
            m.vlm.calls += 1;
            m.vlm.failures += reply.answer.is_none() as u32;
            m.vlm.latency_s += reply.latency_s;
            m.vlm.tokens_in += reply.tokens_in as u64;
            m.vlm.tokens_out += reply.tokens_out as u64;
        }
        if !reply.cached {
            service
                .breaker
                .book(protocol::kind(&request.query), reply.error.as_ref());
        }
        if let Some(e) = &reply.error {
            tracing::debug!("VLM {}: {e}", protocol::kind(&request.query));
        }
        commands.entity(request.agent).try_remove::<AwaitingVlm>();
        commands
            .entity(entity)
            .remove::<VlmInFlight>()
            .insert(reply);
    }
}
