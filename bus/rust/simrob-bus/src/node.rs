//! One role's runtime over Zenoh, the protocol of bus/node.py: a replica with the owner check, steps on
//! grants, writes under its own prefix, checkpoints in every done, restores from P/state/<role>.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use simrob_wire::codec::{decode_value, digest, Envelope, NdArray, Value};
use simrob_wire::messages::{Done, Grant};
use simrob_wire::r250::R250;
use zenoh::qos::CongestionControl;
use zenoh::query::{ConsolidationMode, Query, QueryTarget};
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::participant::{Context, Entry, Participant, Snapshot};

pub const HISTORY: usize = 2;
pub const FETCH_AFTER: Duration = Duration::from_millis(50);
pub const REFUSED_RETRY: Duration = Duration::from_secs(1);
pub const DUPLICATE_GIVE_UP: Duration = Duration::from_secs(10);
pub const QUERY_TIMEOUT: Duration = Duration::from_secs(2);
pub const TAKEOVER_TIMEOUT: Duration = Duration::from_secs(60);

/// A swap request this instance makes to replace the running instance of its role (docs/wire-protocol.md §7).
#[derive(Clone, Debug)]
pub struct Takeover {
    pub nonce: String,
    pub at_tick: Option<u64>,
}

/// The key expressions of one run, `P = simrob/<run_id>` (bus/keys.py).
#[derive(Clone)]
pub struct RunKeys {
    pub prefix: String,
}

impl RunKeys {
    pub fn new(run_id: &str) -> RunKeys {
        RunKeys { prefix: format!("simrob/{run_id}") }
    }
    pub fn bb(&self, key: &str) -> String {
        format!("{}/bb/{key}", self.prefix)
    }
    pub fn grant(&self) -> String {
        format!("{}/clock/grant", self.prefix)
    }
    pub fn done(&self, role: &str) -> String {
        format!("{}/clock/done/{role}", self.prefix)
    }
    pub fn alive(&self, role: &str, instance: &str) -> String {
        format!("{}/alive/{role}/{instance}", self.prefix)
    }
    pub fn alive_of_role(&self, role: &str) -> String {
        format!("{}/alive/{role}/*", self.prefix)
    }
    pub fn state(&self, role: &str) -> String {
        format!("{}/state/{role}", self.prefix)
    }
    pub fn ctl(&self, name: &str) -> String {
        format!("{}/ctl/{name}", self.prefix)
    }
    /// 'P/bb/role/entry' -> 'role/entry', None when it is not a blackboard key.
    pub fn bb_key_of<'a>(&self, keyexpr: &'a str) -> Option<&'a str> {
        let rest = keyexpr.strip_prefix(&self.prefix)?.strip_prefix("/bb/")?;
        let mut parts = rest.split('/');
        let ok = matches!((parts.next(), parts.next(), parts.next()), (Some(a), Some(b), None) if valid_name(a) && valid_name(b));
        ok.then_some(rest)
    }
}

/// A role or entry name: lower case letters, digits and '_', starting with a letter.
pub fn valid_name(name: &str) -> bool {
    let mut chars = name.chars();
    chars.next().is_some_and(|c| c.is_ascii_lowercase())
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
}

/// The last HISTORY envelopes of each key, accepted only from the key's owner; counts what it drops.
#[derive(Default)]
pub struct Replica {
    pub versions: BTreeMap<String, BTreeMap<u64, Entry>>,
    pub dropped: u64,
    pub forged: u64,
}

impl Replica {
    /// Store a sample; its 'role/entry' key when it is new and valid, else None (counted).
    pub fn accept(&mut self, keys: &RunKeys, keyexpr: &str, payload: &[u8]) -> Option<String> {
        let Some(key) = keys.bb_key_of(keyexpr) else {
            self.dropped += 1;
            return None;
        };
        let envelope = match Envelope::decode(payload) {
            Ok(e) => e,
            Err(_) => {
                self.dropped += 1;
                return None;
            }
        };
        if envelope.owner != key.split('/').next().unwrap_or("") {
            self.forged += 1;
            return None;
        }
        let versions = self.versions.entry(key.to_string()).or_default();
        if versions.contains_key(&envelope.seq) {
            return None;
        }
        versions.insert(envelope.seq, Entry { value: envelope.v, tick: envelope.tick, seq: envelope.seq });
        while versions.len() > HISTORY {
            let oldest = *versions.keys().next().unwrap();
            versions.remove(&oldest);
        }
        Some(key.to_string())
    }

    pub fn has(&self, key: &str, seq: u64) -> bool {
        self.versions.get(key).is_some_and(|v| v.contains_key(&seq))
    }
}

/// What arrives from Zenoh's threads, handled one at a time on the node's thread.
pub enum Event {
    Sample(String, Vec<u8>),
    Grant(Vec<u8>),
    RollCall,
    Retire(Vec<u8>),
    Takeover(Vec<u8>),
    Welcome(Vec<u8>),
    Query(Query),
    SwapQuery(Query),
    Checkpoint(Vec<(String, Vec<u8>)>),
    Fetched(Vec<(String, Vec<u8>)>),
}

/// Why a node stopped early.
#[derive(Debug)]
pub enum NodeError {
    /// Another instance holds the role (its instance id).
    Refused(String),
    /// The role's own code failed at a tick.
    Step { tick: u64, problem: String },
    /// A swap's new instance was not handed the role in time.
    NoTakeover,
    Zenoh(String),
}

pub struct Node {
    participant: Box<dyn Participant>,
    role: String,
    implementation: String,
    keys: RunKeys,
    session: zenoh::Session,
    events: Receiver<Event>,
    sender: Sender<Event>,
    rng: R250,
    reads: Vec<String>,
    declared: BTreeSet<String>,
    replica: Replica,
    seqs: BTreeMap<String, u64>,
    own: BTreeMap<String, BTreeMap<u64, Vec<u8>>>,
    pending: Option<Grant>,
    last_done: Option<Done>,
    publishers: BTreeMap<String, zenoh::pubsub::Publisher<'static>>,
    token: Option<zenoh::liveliness::LivelinessToken>,
    keep: Vec<Box<dyn std::any::Any>>,
    instance: String,
    announced: bool,
    welcomed: bool,
    refused: Option<String>,
    refused_since: Option<Instant>,
    next_hello: Option<Instant>,
    fetch_at: Option<Instant>,
    takeover: Option<Takeover>,
    takeover_deadline: Option<Instant>,
    pub finished: bool,
    pub steps: u64,
}

fn instance_id() -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let seed = nanos ^ ((std::process::id() as u128) << 64);
    let bytes = digest(&seed.to_le_bytes());
    bytes[..16].iter().map(|b| format!("{b:02x}")).collect()
}

fn zerr(e: impl std::fmt::Display) -> NodeError {
    NodeError::Zenoh(e.to_string())
}

impl Node {
    /// Set the participant up and subscribe; `start` then looks for a checkpoint and says hello.
    /// `takeover`: this instance is a swap's new one; it stays silent until the conductor hands it the role.
    pub fn new(mut participant: Box<dyn Participant>, ctx: &Context, implementation: &str, keys: RunKeys,
               session: zenoh::Session, takeover: Option<Takeover>) -> Result<Node, NodeError> {
        participant.setup(ctx).map_err(|problem| NodeError::Step { tick: 0, problem })?;
        let reads = participant.reads();
        for key in &reads {
            let mut parts = key.split('/');
            if !matches!((parts.next(), parts.next(), parts.next()), (Some(a), Some(b), None) if valid_name(a) && valid_name(b)) {
                return Err(NodeError::Step { tick: 0, problem: format!("read key {key:?} is not of the form 'role/entry'") });
            }
        }
        let (sender, events) = channel();
        Ok(Node {
            participant, role: ctx.role.clone(), implementation: implementation.into(), keys, session, events, sender,
            rng: R250::stream_for(ctx.run_seed, &ctx.role), declared: reads.iter().cloned().collect(), reads,
            replica: Replica::default(), seqs: BTreeMap::new(), own: BTreeMap::new(), pending: None, last_done: None,
            publishers: BTreeMap::new(), token: None, keep: Vec::new(), instance: instance_id(), announced: false,
            welcomed: false, refused: None, refused_since: None, next_hello: None, fetch_at: None, takeover,
            takeover_deadline: None, finished: false, steps: 0,
        })
    }

    fn subscribe(&mut self, keyexpr: String, wrap: fn(String, Vec<u8>) -> Event) -> Result<(), NodeError> {
        let sender = self.sender.clone();
        let subscriber = self.session.declare_subscriber(keyexpr).callback(move |sample| {
            if sample.kind() == SampleKind::Put {
                let _ = sender.send(wrap(sample.key_expr().as_str().to_string(), sample.payload().to_bytes().into_owned()));
            }
        }).wait().map_err(zerr)?;
        self.keep.push(Box::new(subscriber));
        Ok(())
    }

    fn query(&self, selector: String, wrap: fn(Vec<(String, Vec<u8>)>) -> Event) {
        let sender = self.sender.clone();
        let replies = self.session.get(selector).target(QueryTarget::All).consolidation(ConsolidationMode::None)
            .timeout(QUERY_TIMEOUT).wait();
        std::thread::spawn(move || {
            let mut out = Vec::new();
            if let Ok(replies) = replies {
                while let Ok(reply) = replies.recv() {
                    if let Ok(sample) = reply.result() {
                        out.push((sample.key_expr().as_str().to_string(), sample.payload().to_bytes().into_owned()));
                    }
                }
            }
            let _ = sender.send(wrap(out));
        });
    }

    fn put(&mut self, key: String, payload: Vec<u8>) -> Result<(), NodeError> {
        if !self.publishers.contains_key(&key) {
            let publisher = self.session.declare_publisher(key.clone()).congestion_control(CongestionControl::Block)
                .express(true).wait().map_err(zerr)?;
            self.publishers.insert(key.clone(), publisher);
        }
        self.publishers[&key].put(payload).wait().map_err(zerr)
    }

    pub fn start(&mut self) -> Result<(), NodeError> {
        self.subscribe(self.keys.grant(), |_, p| Event::Grant(p))?;
        for key in self.reads.clone() {
            self.subscribe(self.keys.bb(&key), Event::Sample)?;
        }
        let sender = self.sender.clone();
        let queryable = self.session.declare_queryable(self.keys.bb(&format!("{}/**", self.role)))
            .callback(move |query| {
                let _ = sender.send(Event::Query(query));
            }).wait().map_err(zerr)?;
        self.keep.push(Box::new(queryable));
        self.subscribe(self.keys.ctl("roll_call"), |_, _| Event::RollCall)?;
        self.subscribe(self.keys.ctl(&format!("retire/{}", self.role)), |_, p| Event::Retire(p))?;
        self.subscribe(self.keys.ctl(&format!("welcome/{}", self.role)), |_, p| Event::Welcome(p))?;
        if self.takeover.is_some() {
            self.subscribe(self.keys.ctl(&format!("takeover/{}", self.role)), |_, p| Event::Takeover(p))?;
            self.takeover_deadline = Some(Instant::now() + TAKEOVER_TIMEOUT);
            let sender = self.sender.clone();
            let queryable = self.session.declare_queryable(self.keys.ctl(&format!("swap/{}", self.role)))
                .callback(move |query| {
                    let _ = sender.send(Event::SwapQuery(query));
                }).wait().map_err(zerr)?;
            self.keep.push(Box::new(queryable));
            self.ask_to_swap()?;
        } else {
            self.query(self.keys.state(&self.role), Event::Checkpoint);
        }
        Ok(())
    }

    /// `P/ctl/swap/<role>` {"at_tick", "impl", "nonce"}: the request to hand this instance the role.
    fn swap_request(&self) -> Result<Option<(String, Vec<u8>)>, NodeError> {
        let Some(takeover) = self.takeover.clone() else { return Ok(None) };
        let request = Value::map([("impl", Value::str(self.implementation.clone())),
                                  ("nonce", Value::str(takeover.nonce)),
                                  ("at_tick", takeover.at_tick.map_or(Value::Nil, |t| Value::Int(t as i128)))]);
        let payload = simrob_wire::codec::encode_value(&request).map_err(|e| NodeError::Zenoh(e.0))?;
        Ok(Some((self.keys.ctl(&format!("swap/{}", self.role)), payload)))
    }

    /// Puts the swap request (again on every roll call until this instance is handed the role).
    fn ask_to_swap(&mut self) -> Result<(), NodeError> {
        match self.swap_request()? {
            Some((key, payload)) => self.put(key, payload),
            None => Ok(()),
        }
    }

    fn nonce_of(payload: &[u8]) -> Option<String> {
        decode_value(payload).ok()?.get("nonce")?.as_str().map(String::from)
    }

    /// Handle events until the final grant (or a retire); an error when refused for too long or a step fails.
    pub fn run(&mut self) -> Result<(), NodeError> {
        while !self.finished {
            match self.events.recv_timeout(Duration::from_millis(20)) {
                Ok(event) => self.handle(event)?,
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            self.timers()?;
        }
        Ok(())
    }

    fn timers(&mut self) -> Result<(), NodeError> {
        let now = Instant::now();
        if !self.announced && self.takeover_deadline.is_some_and(|t| now > t) {
            return Err(NodeError::NoTakeover);
        }
        if let (Some(holder), Some(since)) = (&self.refused, self.refused_since) {
            if !self.welcomed && now - since > DUPLICATE_GIVE_UP {
                return Err(NodeError::Refused(holder.clone()));
            }
        }
        if self.next_hello.is_some_and(|t| now >= t) {
            self.next_hello = (self.refused.is_some() && !self.welcomed).then(|| now + REFUSED_RETRY);
            if self.next_hello.is_some() {
                self.announce()?;
            }
        }
        if self.fetch_at.is_some_and(|t| now >= t) {
            self.fetch_at = None;
            let missing = self.pending.as_ref().map(|g| self.missing(g)).unwrap_or_default();
            for key in &missing {
                self.query(self.keys.bb(key), Event::Fetched);
            }
            if !missing.is_empty() {
                self.fetch_at = Some(now + FETCH_AFTER * 4);
            }
        }
        Ok(())
    }

    fn handle(&mut self, event: Event) -> Result<(), NodeError> {
        match event {
            Event::Sample(key, payload) => {
                if self.replica.accept(&self.keys, &key, &payload).is_some() && self.pending.is_some() {
                    self.try_step()?;
                }
            }
            Event::Grant(payload) => self.on_grant(&payload)?,
            Event::RollCall => self.announce()?,
            Event::Retire(payload) => match Node::nonce_of(&payload) {
                Some(nonce) => {
                    let waiting = self.takeover.is_some() && !self.announced; // its own turn is still to come
                    if !waiting && self.takeover.as_ref().is_none_or(|t| t.nonce != nonce) {
                        self.finished = true;
                        if let Some(token) = self.token.take() {
                            token.undeclare().wait().map_err(zerr)?;
                        }
                    }
                }
                None => self.replica.dropped += 1,
            },
            Event::Takeover(payload) => match Node::nonce_of(&payload) {
                Some(nonce) => {
                    if self.takeover.as_ref().is_some_and(|t| t.nonce == nonce) && !self.announced {
                        self.query(self.keys.state(&self.role), Event::Checkpoint);
                    }
                }
                None => self.replica.dropped += 1,
            },
            Event::Welcome(payload) => self.on_welcome(&payload)?,
            Event::Query(query) => {
                for (entry, history) in &self.own {
                    let key = self.keys.bb(&format!("{}/{entry}", self.role));
                    let Ok(concrete) = zenoh::key_expr::KeyExpr::try_from(key.clone()) else { continue };
                    if query.key_expr().intersects(&concrete) {
                        for payload in history.values() {
                            query.reply(key.clone(), payload.clone()).wait().map_err(zerr)?;
                        }
                    }
                }
            }
            Event::SwapQuery(query) => {  // a conductor starting up asks before its first grant
                if let (false, Some((key, payload))) = (self.announced, self.swap_request()?) {
                    query.reply(key, payload).wait().map_err(zerr)?;
                }
            }
            Event::Checkpoint(replies) => {
                for (_key, payload) in replies {
                    if let Ok(envelope) = Envelope::decode(&payload) {
                        if envelope.owner == self.role {
                            self.restore(&envelope.v)?;
                            break;
                        }
                    }
                }
                self.hello()?;
            }
            Event::Fetched(replies) => {
                for (key, payload) in replies {
                    self.replica.accept(&self.keys, &key, &payload);
                }
                self.try_step()?;
            }
        }
        Ok(())
    }

    /// Resume the runtime's part always; the participant's own state only for the same implementation.
    fn restore(&mut self, checkpoint: &Value) -> Result<(), NodeError> {
        let bad = |what: &str| NodeError::Step { tick: 0, problem: format!("the checkpoint in {} is malformed: {what}",
                                                                             self.keys.state(&self.role)) };
        let their_impl = checkpoint.get("impl").and_then(Value::as_str).unwrap_or(&self.implementation).to_string();
        let theirs = checkpoint.get("state_format").and_then(Value::as_str);
        let ours = self.participant.state_format();
        // another implementation's checkpoint, and one of the two names no format: its state starts cold
        let cold = (ours.is_none() || theirs.is_none()) && their_impl != self.implementation;
        if !cold && (theirs != ours || (theirs.is_none() && their_impl != self.implementation)) {
            let tick = checkpoint.get("tick").and_then(Value::as_i64).unwrap_or(0).max(0) as u64;
            return Err(NodeError::Step { tick, problem: format!(
                "{}: the checkpoint's state is in format {} (written by {their_impl}), but {} reads {}; hand a role \
                 only to an implementation that declares the same state_format", self.keys.state(&self.role),
                theirs.unwrap_or("(undeclared)"), self.implementation, ours.unwrap_or("(undeclared)")) });
        }
        if !cold {
            let state = checkpoint.get("state").ok_or_else(|| bad("state"))?;
            self.participant.restore(state).map_err(|e| bad(&e))?;
        }
        self.rng.restore(checkpoint.get("rng").ok_or_else(|| bad("rng"))?).map_err(|e| bad(&e))?;
        self.seqs = checkpoint.get("seqs").and_then(Value::as_map).ok_or_else(|| bad("seqs"))?.iter()
            .map(|(k, v)| v.as_i64().map(|n| (k.clone(), n as u64))).collect::<Option<_>>().ok_or_else(|| bad("seqs"))?;
        let mut own = BTreeMap::new();
        for (entry, history) in checkpoint.get("own").and_then(Value::as_map).ok_or_else(|| bad("own"))? {
            let mut versions = BTreeMap::new();
            for pair in history.as_array().ok_or_else(|| bad("own"))? {
                match pair.as_array() {
                    Some([Value::Int(seq), Value::Bin(b)]) => versions.insert(*seq as u64, b.clone()),
                    _ => return Err(bad("own")),
                };
            }
            own.insert(entry.clone(), versions);
        }
        self.own = own;
        let done = checkpoint.get("done").and_then(Value::as_bin).ok_or_else(|| bad("done"))?;
        self.last_done = Some(Done::decode(done).map_err(|e| bad(&e.0))?);
        Ok(())
    }

    fn hello(&mut self) -> Result<(), NodeError> {
        let token = self.session.liveliness().declare_token(self.keys.alive(&self.role, &self.instance)).wait()
            .map_err(zerr)?;
        self.token = Some(token);
        self.announced = true;
        self.announce()
    }

    /// Say hello: the first tick wanted (after a restart, the next one) and the wake-on keys.
    fn announce(&mut self) -> Result<(), NodeError> {
        if !self.announced {
            return self.ask_to_swap(); // a conductor that started after our request: ask again
        }
        if let Some(done) = self.last_done.clone() {
            if !done.checkpoint.is_empty() {
                self.put(self.keys.done(&self.role), done.encode())?;
            }
        }
        let first = match &self.last_done {
            None => self.participant.first_tick(),
            Some(done) => done.next,
        };
        let resumed_at = self.last_done.as_ref().map_or(-1, |d| d.tick);
        let mut extra = BTreeMap::from([("resumed_at".to_string(), Value::Int(resumed_at as i128)),
                                        ("instance".to_string(), Value::str(self.instance.clone()))]);
        if let Some(takeover) = &self.takeover {
            extra.insert("nonce".to_string(), Value::str(takeover.nonce.clone()));
        }
        let hello = Done { role: self.role.clone(), tick: -1, next: first, wakes_on: self.participant.wakes_on(),
                           implementation: self.implementation.clone(), extra, ..Done::default() };
        self.put(self.keys.done(&self.role), hello.encode())
    }

    fn on_welcome(&mut self, payload: &[u8]) -> Result<(), NodeError> {
        let holder = match decode_value(payload) {
            Ok(v) => match v.get("holder").and_then(Value::as_str) {
                Some(h) => h.to_string(),
                None => {
                    self.replica.dropped += 1;
                    return Ok(());
                }
            },
            Err(_) => {
                self.replica.dropped += 1;
                return Ok(());
            }
        };
        if holder == self.instance {
            self.welcomed = true;
            self.refused = None;
            self.refused_since = None;
            if self.pending.is_some() {
                self.try_step()?;
            }
        } else if !self.welcomed {
            if self.refused.is_none() {
                self.next_hello = Some(Instant::now() + REFUSED_RETRY);
                self.refused_since = Some(Instant::now());
            }
            self.refused = Some(holder);
        }
        Ok(())
    }

    fn on_grant(&mut self, payload: &[u8]) -> Result<(), NodeError> {
        let grant = match Grant::decode(payload) {
            Ok(g) => g,
            Err(_) => {
                self.replica.dropped += 1;
                return Ok(());
            }
        };
        if grant.is_final {
            self.finished = true;
            return Ok(());
        }
        if self.finished || !self.announced || !grant.due.contains(&self.role) {
            return Ok(());
        }
        if !self.welcomed {
            self.pending = Some(grant);
            return Ok(());
        }
        if let Some(done) = self.last_done.clone() {
            if grant.tick as i64 <= done.tick {
                if grant.tick as i64 == done.tick {
                    self.put(self.keys.done(&self.role), done.encode())?;
                }
                return Ok(());
            }
        }
        self.pending = Some(grant);
        self.try_step()
    }

    fn missing(&self, grant: &Grant) -> Vec<String> {
        self.reads.iter().filter(|k| grant.latest.get(*k).is_some_and(|seq| !self.replica.has(k, *seq))).cloned().collect()
    }

    fn try_step(&mut self) -> Result<(), NodeError> {
        let Some(grant) = self.pending.as_ref() else { return Ok(()) };
        if !self.welcomed {
            return Ok(());
        }
        if !self.missing(grant).is_empty() {
            if self.fetch_at.is_none() {
                self.fetch_at = Some(Instant::now() + FETCH_AFTER);
            }
            return Ok(());
        }
        let grant = self.pending.take().unwrap();
        self.step(&grant)
    }

    fn step(&mut self, grant: &Grant) -> Result<(), NodeError> {
        let tick = grant.tick;
        let no_inject = Vec::new();
        let outputs = {
            let entries = self.reads.iter().filter_map(|k| {
                let seq = grant.latest.get(k)?;
                Some((k.clone(), self.replica.versions.get(k)?.get(seq)?))
            }).collect();
            let snapshot = Snapshot { role: &self.role, tick, declared: &self.declared, entries,
                                      injected: grant.inject.get(&self.role).unwrap_or(&no_inject) };
            self.participant.step(tick, &snapshot, &mut self.rng).map_err(|problem| NodeError::Step { tick, problem })?
        };
        let mut writes = BTreeMap::new();
        for (entry, value) in outputs {
            if !valid_name(&entry) {
                return Err(NodeError::Step { tick, problem: format!("entry name {entry:?}: lower case letters, digits and '_' (no '/')") });
            }
            let key = format!("{}/{entry}", self.role);
            let seq = self.seqs.get(&entry).copied().unwrap_or(0) + 1;
            self.seqs.insert(entry.clone(), seq);
            let payload = Envelope { tick, owner: self.role.clone(), seq, v: value }.encode()
                .map_err(|e| NodeError::Step { tick, problem: format!("{key}: {e}") })?;
            let history = self.own.entry(entry.clone()).or_default();
            history.insert(seq, payload.clone());
            while history.len() > HISTORY {
                let oldest = *history.keys().next().unwrap();
                history.remove(&oldest);
            }
            writes.insert(key.clone(), (seq, digest(&payload).to_vec()));
            self.put(self.keys.bb(&key), payload)?;
        }
        let wanted = self.participant.next_tick(tick);
        if wanted.is_some_and(|w| w <= tick) {
            return Err(NodeError::Step { tick, problem: format!("next_tick returned {wanted:?}, which is not after {tick}") });
        }
        let mut done = Done { role: self.role.clone(), tick: tick as i64, writes, next: wanted,
                              wakes_on: self.participant.wakes_on(), dropped: self.replica.dropped,
                              forged: self.replica.forged, implementation: self.implementation.clone(),
                              ..Done::default() };
        done.checkpoint = self.checkpoint(&done).map_err(|e| NodeError::Step { tick, problem: e })?;
        self.steps += 1;
        self.put(self.keys.done(&self.role), done.encode())?;
        self.last_done = Some(done);
        Ok(())
    }

    /// Everything needed to redo the next tick after a crash, as an envelope (it travels in `done`).
    fn checkpoint(&self, done: &Done) -> Result<Vec<u8>, String> {
        let rng = Value::map([("format", Value::str("r250/1")), ("ring", Value::NdArray(NdArray::from_u32(&self.rng.ring()))),
                              ("spare", self.rng.spare().map_or(Value::Nil, Value::Float))]);
        let seqs = Value::map(self.seqs.iter().map(|(k, v)| (k.clone(), Value::Int(*v as i128))));
        let own = Value::map(self.own.iter().map(|(e, h)| {
            (e.clone(), Value::Array(h.iter().map(|(s, b)| Value::Array(vec![Value::Int(*s as i128), Value::Bin(b.clone())])).collect()))
        }));
        let checkpoint = Value::map([
            ("tick", Value::Int(done.tick as i128)), ("impl", Value::str(self.implementation.clone())),
            ("state_format", self.participant.state_format().map_or(Value::Nil, Value::str)),
            ("state", self.participant.state()), ("rng", rng), ("seqs", seqs), ("done", Value::Bin(done.encode())),
            ("own", own),
        ]);
        Envelope { tick: done.tick as u64, owner: self.role.clone(), seq: done.tick as u64 + 1, v: checkpoint }.encode()
            .map_err(|e| e.0)
    }

    pub fn alive_key(&self) -> String {
        self.keys.alive_of_role(&self.role)
    }

    pub fn close(self) {
        drop(self.keep);
        drop(self.token);
        drop(self.publishers);
        let _ = self.session.close().wait();
    }
}


#[cfg(test)]
mod tests {
    use super::*;

    fn envelope(owner: &str, seq: u64) -> Vec<u8> {
        Envelope { tick: seq, owner: owner.into(), seq, v: Value::Int(seq as i128) }.encode().unwrap()
    }

    #[test]
    fn replica_keeps_only_the_owners_writes_and_counts_the_rest() {
        let keys = RunKeys::new("r1");
        let mut replica = Replica::default();
        let key = keys.bb("alpha/count");
        assert_eq!(replica.accept(&keys, &key, &envelope("alpha", 1)).as_deref(), Some("alpha/count"));
        assert_eq!(replica.accept(&keys, &key, &envelope("beta", 2)), None, "forged: beta wrote under alpha");
        assert_eq!(replica.accept(&keys, &key, b"\xc1garbage"), None);
        assert_eq!(replica.accept(&keys, "simrob/r1/bb/alpha/x/y", &envelope("alpha", 3)), None);
        assert_eq!(replica.accept(&keys, &key, &envelope("alpha", 1)), None, "a seq already held");
        assert_eq!((replica.forged, replica.dropped), (1, 2));
        for seq in 2..=4 {
            replica.accept(&keys, &key, &envelope("alpha", seq));
        }
        assert_eq!(replica.versions["alpha/count"].keys().copied().collect::<Vec<_>>(), vec![3, 4], "HISTORY newest");
        assert!(!replica.has("alpha/count", 1) && replica.has("alpha/count", 4));
    }

    #[test]
    fn names_and_keys() {
        assert!(valid_name("alpha_2") && !valid_name("Alpha") && !valid_name("2a") && !valid_name(""));
        let keys = RunKeys::new("r1");
        assert_eq!(keys.bb_key_of("simrob/r1/bb/alpha/count"), Some("alpha/count"));
        assert_eq!(keys.bb_key_of("simrob/r2/bb/alpha/count"), None);
        assert_eq!(keys.bb_key_of("simrob/r1/bb/alpha"), None);
    }
}
