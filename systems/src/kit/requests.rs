//! Typed request slots: a strategy asks through an [`Asking<Q>`] component, one per question
//! of the VLM protocol ([`Question`]), and reads the typed answer (or the failure) back from it; the request entities, their
//! replies and their despawning are the slot systems' business (ARCHITECTURE "The strategy kit").
//!
//! A question put in a slot in Decide of step t is spawned as a [`VlmRequest`] in
//! [`ReasonSet::Send`](crate::ReasonSet::Send) of step t + 1, answered in `Dispatch` and moved
//! into the slot in `Receive`, before the strategy's `Read` systems of that step.

use std::collections::VecDeque;
use std::marker::PhantomData;

use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemParam;
use ferret_components::episode::Episode;
use ferret_components::vlm::{
    DirectionScores, EscapePlan, ObjectRelevance, TopViewLayout, TopViewZoom, VerifyTarget,
    ViewScore, VlmReply, VlmRequest,
};
use ferret_scenes::Category;

use crate::vlm::protocol::{self, Question};

/// Who asks: the agent, its episode (whose seed the request carries) and its step.
#[derive(Clone, Copy)]
pub struct Asker<'a> {
    /// The asking agent.
    pub agent: Entity,
    /// Its episode.
    pub episode: &'a Episode,
    /// Its step count.
    pub step: u32,
}

impl<'a> Asker<'a> {
    /// `agent` of `episode` at its step `step`.
    pub fn new(agent: Entity, episode: &'a Episode, step: u32) -> Self {
        Asker {
            agent,
            episode,
            step,
        }
    }
}

/// One landed answer: the target the question was about and the typed answer, `None` when the
/// call failed or the answer was of another kind.
#[derive(Clone, Debug, PartialEq)]
pub struct Answered<A> {
    /// The query's target category.
    pub target: Category,
    /// The typed answer, or `None` for a failure.
    pub answer: Option<A>,
}

/// Where a question of a slot is.
enum Pending {
    /// Decided, not sent yet.
    Wanted(Box<VlmRequest>),
    /// Sent as this request entity.
    Sent(Entity, Category),
}

/// An agent's questions of one type: waiting to be sent, in flight, and answered but not yet
/// taken (in asking order).
#[derive(Component)]
pub struct Asking<Q: Question> {
    pending: Vec<Pending>,
    answered: VecDeque<Answered<Q::Answer>>,
    query: PhantomData<Q>,
}

impl<Q: Question> Default for Asking<Q> {
    fn default() -> Self {
        Asking {
            pending: Vec::new(),
            answered: VecDeque::new(),
            query: PhantomData,
        }
    }
}

impl<Q: Question> Asking<Q> {
    /// Puts a question in the slot; it is sent at the next `Send`.
    pub fn ask(&mut self, by: Asker, question: Q) {
        let request = VlmRequest::new(by.agent, by.episode, by.step, question);
        self.pending.push(Pending::Wanted(Box::new(request)));
    }

    /// Whether a question of this slot is waiting, in flight or answered but not taken.
    pub fn is_waiting(&self) -> bool {
        !self.pending.is_empty() || !self.answered.is_empty()
    }

    /// Whether an answer has landed and waits to be taken.
    pub fn has_answer(&self) -> bool {
        !self.answered.is_empty()
    }

    /// The oldest answer that landed, removed from the slot.
    pub fn take(&mut self) -> Option<Answered<Q::Answer>> {
        self.answered.pop_front()
    }
}

/// The slots of every query type, as one system parameter (one system serves them all: a
/// system per type would cost the executor more than the work).
#[derive(SystemParam)]
pub struct AllSlots<'w, 's> {
    relevance: Query<'w, 's, &'static mut Asking<ObjectRelevance>>,
    directions: Query<'w, 's, &'static mut Asking<DirectionScores>>,
    verify: Query<'w, 's, &'static mut Asking<VerifyTarget>>,
    escape: Query<'w, 's, &'static mut Asking<EscapePlan>>,
    zoom: Query<'w, 's, &'static mut Asking<TopViewZoom>>,
    layout: Query<'w, 's, &'static mut Asking<TopViewLayout>>,
    view_score: Query<'w, 's, &'static mut Asking<ViewScore>>,
}

/// Calls `$f` on each of the slot queries of an [`AllSlots`].
macro_rules! each_slot {
    ($slots:expr, $f:expr) => {{
        let s = $slots;
        $f(&mut s.relevance);
        $f(&mut s.directions);
        $f(&mut s.verify);
        $f(&mut s.escape);
        $f(&mut s.zoom);
        $f(&mut s.layout);
        $f(&mut s.view_score);
    }};
}

/// Spawns the questions waiting in every slot as request entities (Reason, Send).
pub fn send_requests(mut commands: Commands, mut slots: AllSlots) {
    each_slot!(&mut slots, |q| send_slot(&mut commands, q));
}

/// Moves the replies of every slot's requests into the slots, typed, and despawns the request
/// entities (Reason, Receive).
pub fn receive_replies(mut commands: Commands, replies: Query<&VlmReply>, mut slots: AllSlots) {
    each_slot!(&mut slots, |q| receive_slot(&mut commands, &replies, q));
}

/// [`send_requests`] for the slots of type `Q`.
fn send_slot<Q: Question>(commands: &mut Commands, slots: &mut Query<&mut Asking<Q>>) {
    for mut slot in slots.iter_mut() {
        if !slot.pending.iter().any(|p| matches!(p, Pending::Wanted(_))) {
            continue;
        }
        let pending = std::mem::take(&mut slot.pending);
        slot.pending = pending
            .into_iter()
            .map(|p| match p {
                Pending::Wanted(request) => {
                    let target = protocol::target(&request.query);
                    Pending::Sent(commands.spawn(*request).id(), target)
                }
                sent => sent,
            })
            .collect();
    }
}

/// [`receive_replies`] for the slots of type `Q`.
fn receive_slot<Q: Question>(
    commands: &mut Commands,
    replies: &Query<&VlmReply>,
    slots: &mut Query<&mut Asking<Q>>,
) {
    for mut slot in slots.iter_mut() {
        let landed = |p: &Pending| matches!(p, Pending::Sent(e, _) if replies.contains(*e));
        if !slot.pending.iter().any(landed) {
            continue;
        }
        let slot = &mut *slot;
        slot.pending.retain(|p| match p {
            Pending::Sent(request, target) => match replies.get(*request) {
                Ok(reply) => {
                    commands.entity(*request).despawn();
                    slot.answered.push_back(Answered {
                        target: *target,
                        answer: reply.answer.clone().and_then(Q::answer_of),
                    });
                    false
                }
                Err(_) => true,
            },
            Pending::Wanted(_) => true,
        });
    }
}
