//! The ROS 2 node: the only code that touches DDS. It moves messages between the graph and
//! [`NodeCore`]; every decision is the core's.
//!
//! ros2-client 0.12 pitfalls handled here: names are resolved to absolute ones before they reach
//! ros2-client (its relative names in the root namespace become `rt//x`); every QoS is explicit
//! (its default is best effort, depth 1); the parameter validator and set action, which run in
//! the Spinner, only check and copy values (the solver runs on the main loop, never in the
//! Spinner); ROS_DOMAIN_ID is read here (Context::new() ignores it).

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::{FutureExt, StreamExt};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, Message, MessageTypeName, Name, Node, NodeName, NodeOptions, ParameterValue, Publisher, QosProfile,
    RmwRequestId, Server, ServiceMapping, ServiceTypeName, Subscription,
};

use super::args::RosArgs;
use super::core::{NodeCore, Outputs, ParamValue, QOS_RELIABLE, Settings};
use super::msg::*;
use crate::Mechanism;
use crate::import::Source;

impl Message for JointState {}
impl Message for TfMessage {}
impl Message for MechanismDesign {}
impl Message for ReassembleRequest {}
impl Message for ReassembleResponse {}
impl Message for Empty {}
impl Message for GetDesignResponse {}
impl Message for TriggerResponse {}
impl Message for MarkerArray {}
impl Message for StringMsg {}
impl Message for AnalyzeRequest {}
impl Message for AnalyzeResponse {}
impl Message for DiagnosticArray {}
impl Message for Clock {}

fn from_ros(v: &ParameterValue) -> ParamValue {
    match v {
        ParameterValue::Boolean(b) => ParamValue::Bool(*b),
        ParameterValue::Integer(i) => ParamValue::Integer(*i),
        ParameterValue::Double(d) => ParamValue::Double(*d),
        ParameterValue::String(s) => ParamValue::String(s.clone()),
        ParameterValue::StringArray(s) => ParamValue::StringArray(s.clone()),
        _ => ParamValue::Other,
    }
}

fn to_ros(v: &ParamValue) -> ParameterValue {
    match v {
        ParamValue::Bool(b) => ParameterValue::Boolean(*b),
        ParamValue::Integer(i) => ParameterValue::Integer(*i),
        ParamValue::Double(d) => ParameterValue::Double(*d),
        ParamValue::String(s) => ParameterValue::String(s.clone()),
        ParamValue::StringArray(s) => ParameterValue::StringArray(s.clone()),
        ParamValue::Other => ParameterValue::NotSet,
    }
}

/// A fully qualified name as ros2-client wants it: an absolute namespace and a base name.
fn name(full: &str) -> Result<Name, String> {
    let (ns, base) = full.rsplit_once('/').ok_or_else(|| format!("'{full}' is not absolute"))?;
    let ns = if ns.is_empty() { "/" } else { ns };
    Name::new(ns, base).map_err(|e| format!("name '{full}': {e:?}"))
}

fn reliable(depth: usize, durability: Durability) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(durability)
        .history(History::KeepLast { depth })
}

/// Whether anyone subscribes to `publisher` now. `seen` says whether it has ever had a
/// subscriber: before its first match ros2-client 0.12 does not know the publisher in its match
/// table and logs an error on every `get_subscription_count` (returning 0), so it is asked only
/// after `Publisher::wait_for_subscription` has resolved once (the table entry then stays).
fn subscribed<M: Message>(publisher: &Publisher<M>, node: &Node, seen: &Cell<bool>) -> bool {
    seen.get() && publisher.get_subscription_count(node) > 0
}

fn domain_id() -> Result<u16, String> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => match s.trim().parse::<u16>() {
            Ok(d) if d <= 232 => Ok(d),
            _ => Err(format!("ROS_DOMAIN_ID '{s}' is not a domain id (0 to 232)")),
        },
    }
}

/// The parameter naming the state file (read-only once the node runs).
pub const STATE_FILE: &str = "state_file";
/// ROS's parameter for simulated time: stamps from `/clock` (read at start-up).
pub const USE_SIM_TIME: &str = "use_sim_time";

/// The node's clock: the system's, or with `use_sim_time` the last `/clock` received (zero
/// before the first, as in rclcpp).
struct NodeClock {
    sim: Option<Cell<Time>>,
}

impl NodeClock {
    fn now(&self) -> Time {
        match &self.sim {
            Some(t) => t.get(),
            None => Time::from_nanos(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_nanos() as i64)
                    .unwrap_or(0),
            ),
        }
    }
}

/// How long a reply waits for its client's response reader to be matched (see `reply`).
const REPLY_MATCH_WAIT: Duration = Duration::from_secs(1);

/// Sends `resp` to the client of request `id` once `server`'s response writer has matched the
/// client's response reader, or after [`REPLY_MATCH_WAIT`]. The writer is volatile: a reply
/// written before that match is never sent to the reader, and an rclpy client calls as soon as
/// its own endpoints have matched the node's, which can be before the node has matched its
/// (rmw_fastrtps's servers wait likewise, up to 100 ms).
async fn reply<Q: Message + 'static, P: Message + 'static>(
    server: &Server<Q, P>,
    id: RmwRequestId,
    resp: P,
    service: &str,
) {
    let matched = server.client_reader_matched(id);
    let in_time = smol::future::or(
        async {
            matched.await;
            true
        },
        async {
            smol::Timer::after(REPLY_MATCH_WAIT).await;
            false
        },
    )
    .await;
    if !in_time {
        log::warn!(
            "{service}: the client's response reader is not matched after {REPLY_MATCH_WAIT:?}; replying anyway"
        );
    }
    if let Err(e) = server.async_send_response(id, resp).await {
        log::warn!("{service}: sending the response: {e:?}");
    }
}

/// A request refused for its content or because the design could not be stored is worth a
/// warning on the node's side too (a design that does not assemble is an ordinary answer).
fn warn_if_refused(resp: &ReassembleResponse) {
    if resp.status == status::INVALID_REQUEST || resp.status == status::STORAGE_ERROR {
        log::warn!("{}", resp.message);
    }
}

/// The node's DDS participant on `domain`, as the environment asks: on the loopback interface
/// only (`localhost_only`); without DDS Security, which `security` refuses or warns about when
/// it is asked for.
fn participant(domain: u16) -> Result<ros2_client::dds::rustdds::DomainParticipant, String> {
    let env = |k: &str| std::env::var(k).ok();
    let mut builder = ros2_client::dds::rustdds::DomainParticipantBuilder::new(domain);
    if super::args::localhost_only(env)? {
        log::info!("discovery range LOCALHOST: DDS on the loopback interface only");
        builder = builder.with_only_networks([std::net::Ipv4Addr::LOCALHOST]);
    }
    if let Some(warning) = super::args::security(env)? {
        log::warn!("{warning}");
    }
    builder.build().map_err(|e| format!("DDS: {e:?}"))
}

/// What the node starts with: its settings from `-p` and parameter files, the state file (from
/// `--state-file` or the `state_file` parameter) and whether stamps come from `/clock`.
struct Startup {
    settings: Settings,
    state_file: Option<std::path::PathBuf>,
    use_sim_time: bool,
}

impl Startup {
    fn read(ros: &RosArgs, mut state_file: Option<std::path::PathBuf>) -> Result<Startup, String> {
        let mut settings = Settings::default();
        let mut use_sim_time = false;
        for (n, v) in &ros.params {
            if n == USE_SIM_TIME {
                let ParamValue::Bool(b) = v else { return Err(format!("parameter {USE_SIM_TIME} must be a boolean")) };
                use_sim_time = *b;
            } else if n == STATE_FILE {
                match v {
                    ParamValue::String(p) if p.is_empty() => {}
                    ParamValue::String(p) => state_file = Some(p.into()),
                    _ => return Err(format!("parameter {STATE_FILE} must be a file path")),
                }
            } else if Settings::NAMES.contains(&n.as_str()) {
                settings.set(n, v).map_err(|e| format!("parameter {e}"))?;
            } else {
                log::warn!("parameter '{n}' is not one of this node's ({}); ignored", Settings::NAMES.join(", "));
            }
        }
        Ok(Startup { settings, state_file, use_sim_time })
    }
}

/// The node's options: every parameter declared with its start-up value, a validator and a set
/// action that check and copy values into `shared` (the main loop reads them from there), and
/// refuse a change of those fixed at start-up.
fn node_options(start: &Startup, shared: &Arc<Mutex<Settings>>) -> NodeOptions {
    let settings = &start.settings;
    let mut options = NodeOptions::new().enable_rosout(true).start_parameter_services(true);
    for (n, v) in settings.values() {
        options = options.declare_parameter(n, to_ros(&v));
    }
    let state_name = start.state_file.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
    options = options.declare_parameter(STATE_FILE, ParameterValue::String(state_name.clone()));
    options = options.declare_parameter(USE_SIM_TIME, ParameterValue::Boolean(start.use_sim_time));
    let (check, apply) = (shared.clone(), shared.clone());
    // The state file is fixed at start-up: only its own value (the declaration) is accepted.
    let state_file_fixed = move |v: &ParameterValue| match v {
        ParameterValue::String(s) if *s == state_name => Ok(()),
        _ => Err(format!("{STATE_FILE} is read-only: set it at start-up (--state-file or -p {STATE_FILE}:=PATH)")),
    };
    // So are read_only (a node started read-only cannot be opened by a parameter client), the
    // actuated coordinates and the input's QoS (its subscription is made at start-up).
    let started: Vec<(&'static str, ParameterValue)> = settings
        .values()
        .into_iter()
        .filter(|(n, _)| Settings::FIXED.contains(n))
        .map(|(n, v)| (n, to_ros(&v)))
        .collect();
    let fixed = move |n: &str, v: &ParameterValue| match n {
        STATE_FILE => Some(state_file_fixed(v)),
        _ => started
            .iter()
            .find(|(name, _)| *name == n)
            .filter(|(_, start)| start != v)
            .map(|(name, _)| Err(format!("{name} is fixed at start-up (-p {name}:=...)"))),
    };
    let fixed2 = fixed.clone();
    options
        .parameter_validator(Box::new(move |n, v| {
            if let Some(r) = fixed(n, v) {
                return r;
            }
            check.lock().map_err(|_| "poisoned".to_string())?.validate(n, &from_ros(v))
        }))
        .parameter_set_action(Box::new(move |n, v| {
            if let Some(r) = fixed2(n, v) {
                return r;
            }
            apply.lock().map_err(|_| "poisoned".to_string())?.set(n, &from_ros(v))
        }))
}

/// The node's services, topics and subscriptions.
struct Endpoints {
    reassemble: Server<ReassembleRequest, ReassembleResponse>,
    get_design: Server<Empty, GetDesignResponse>,
    analyze: Server<AnalyzeRequest, AnalyzeResponse>,
    reset: Server<Empty, TriggerResponse>,
    joint_states: Publisher<JointState>,
    design: Publisher<MechanismDesign>,
    markers: Publisher<MarkerArray>,
    /// For a model read from SDFormat or URDF.
    robot_description: Option<Publisher<StringMsg>>,
    tf: Publisher<TfMessage>,
    result: Publisher<ReassembleResponse>,
    diagnostics: Publisher<DiagnosticArray>,
    changes: Subscription<ReassembleRequest>,
    drive: Subscription<JointState>,
    measured: Subscription<JointState>,
    /// With `use_sim_time`.
    sim_clock: Option<Subscription<Clock>>,
    // RustDDS keeps every sample a writer's matched readers have not all acknowledged, and with
    // no reader matched that is up to 8 192 samples a writer, trimmed every 6 s: publishing to
    // nobody costs memory (README, Performance). So the volatile topics are written only while
    // someone subscribes (a volatile subscriber gets nothing older anyway). The latched ones are
    // always written: a late subscriber must get the latest, not an older one from the history.
    // Whether each gated topic has had a subscriber yet (see `subscribed`).
    joint_states_seen: Cell<bool>,
    tf_seen: Cell<bool>,
    result_seen: Cell<bool>,
    diagnostics_seen: Cell<bool>,
}

impl Endpoints {
    fn create(
        node: &mut Node,
        ros: &RosArgs,
        described: bool,
        settings: &Settings,
        use_sim_time: bool,
    ) -> Result<Endpoints, String> {
        let service_qos = reliable(10, Durability::Volatile);
        let service = |n: &str, pkg: &str, ty: &str| {
            let full = ros.resolve(n);
            log::info!("service {full} ({pkg}/{ty})");
            Ok::<_, String>((name(&full)?, ServiceTypeName::new(pkg, ty)))
        };
        macro_rules! server {
            ($n:expr, $pkg:expr, $ty:expr) => {{
                let (n, t) = service($n, $pkg, $ty)?;
                node.create_server(ServiceMapping::Enhanced, &n, &t, service_qos.clone(), service_qos.clone())
                    .map_err(|e| format!("service: {e:?}"))?
            }};
        }
        let reassemble = server!("~/reassemble", "reassembly_interfaces", "Reassemble");
        let get_design = server!("~/get_design", "reassembly_interfaces", "GetDesign");
        let analyze = server!("~/analyze", "reassembly_interfaces", "Analyze");
        let reset = server!("~/reset", "std_srvs", "Trigger");

        let topic = |node: &mut Node, n: &str, pkg: &str, ty: &str, qos: &QosProfile| {
            let full = ros.resolve(n);
            log::info!("topic {full} ({pkg}/{ty})");
            node.create_topic(&name(&full)?, MessageTypeName::new(pkg, ty), qos)
                .map_err(|e| format!("topic {full}: {e:?}"))
        };
        macro_rules! publisher {
            ($n:expr, $pkg:expr, $ty:expr, $qos:expr) => {{
                let t = topic(node, $n, $pkg, $ty, $qos)?;
                node.create_publisher(&t, Some($qos.clone())).map_err(|e| format!("{e:?}"))?
            }};
        }
        macro_rules! subscription {
            ($n:expr, $pkg:expr, $ty:expr, $qos:expr) => {{
                let t = topic(node, $n, $pkg, $ty, $qos)?;
                node.create_subscription(&t, Some($qos.clone())).map_err(|e| format!("{e:?}"))?
            }};
        }
        let volatile = reliable(10, Durability::Volatile);
        let latched = reliable(1, Durability::TransientLocal);
        let joint_states = publisher!("joint_states", "sensor_msgs", "JointState", &volatile);
        let design = publisher!("~/design", "reassembly_interfaces", "MechanismDesign", &latched);
        let markers = publisher!("~/markers", "visualization_msgs", "MarkerArray", &latched);
        // robot_description as robot_state_publisher, RViz and MoveIt read it (relative: in the
        // node's namespace), for a model read from SDFormat or URDF.
        let robot_description =
            if described { Some(publisher!("robot_description", "std_msgs", "String", &latched)) } else { None };
        let tf = publisher!("/tf", "tf2_msgs", "TFMessage", &reliable(100, Durability::Volatile));
        let result = publisher!("~/result", "reassembly_interfaces", "ReassembleResult", &volatile);
        let changes = subscription!("~/design_change", "reassembly_interfaces", "DesignRequest", &volatile);
        let drive = subscription!("~/drive", "sensor_msgs", "JointState", &volatile);
        // The measured joints, completed on joint_states. Sensor data (rclcpp's
        // SensorDataQoS: best effort, depth 5) matches reliable and best-effort publishers alike.
        let input_qos = if settings.joint_states_in_qos == QOS_RELIABLE {
            volatile.clone()
        } else {
            QosProfile::publisher_default()
                .reliability_best_effort()
                .durability(Durability::Volatile)
                .history(History::KeepLast { depth: 5 })
        };
        let measured = subscription!("joint_states_in", "sensor_msgs", "JointState", &input_qos);
        let diagnostics = publisher!("/diagnostics", "diagnostic_msgs", "DiagnosticArray", &volatile);
        // /clock as rclcpp publishes it (best effort, depth 1), read only with use_sim_time.
        let clock_qos = QosProfile::publisher_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 1 });
        let sim_clock =
            if use_sim_time { Some(subscription!("/clock", "rosgraph_msgs", "Clock", &clock_qos)) } else { None };
        Ok(Endpoints {
            reassemble,
            get_design,
            analyze,
            reset,
            joint_states,
            design,
            markers,
            robot_description,
            tf,
            result,
            diagnostics,
            changes,
            drive,
            measured,
            sim_clock,
            joint_states_seen: Cell::new(false),
            tf_seen: Cell::new(false),
            result_seen: Cell::new(false),
            diagnostics_seen: Cell::new(false),
        })
    }

    /// Publishes what the core's answer carries: the latched topics always, the gated ones to
    /// their subscribers.
    fn publish(&self, node: &Node, out: &Outputs) {
        if let Some(m) = &out.design
            && let Err(e) = self.design.publish(m.clone())
        {
            log::warn!("publishing the design: {e:?}");
        }
        if let Some(m) = &out.joint_state
            && subscribed(&self.joint_states, node, &self.joint_states_seen)
        {
            let _ = self.joint_states.publish(m.clone());
        }
        if let Some(m) = &out.tf
            && subscribed(&self.tf, node, &self.tf_seen)
        {
            let _ = self.tf.publish(m.clone());
        }
        if let Some(m) = &out.markers {
            let _ = self.markers.publish(m.clone());
        }
        if let (Some(p), Some(m)) = (&self.robot_description, &out.robot_description)
            && let Err(e) = p.publish(m.clone())
        {
            log::warn!("publishing robot_description: {e:?}");
        }
    }

    /// The joint state (made only if someone subscribes) and with `publish_tf` the transforms
    /// at `stamp`, to their subscribers.
    fn publish_state(
        &self,
        node: &Node,
        core: &mut NodeCore,
        stamp: Time,
        state: impl FnOnce(&mut NodeCore) -> JointState,
    ) {
        if subscribed(&self.joint_states, node, &self.joint_states_seen) {
            let _ = self.joint_states.publish(state(core));
        }
        if core.settings.publish_tf && subscribed(&self.tf, node, &self.tf_seen) {
            let _ = self.tf.publish(core.tf(stamp));
        }
    }
}

/// Starts the node and serves until SIGINT or SIGTERM.
pub fn run(
    model: Mechanism,
    source: Source,
    mut ros: RosArgs,
    state_file: Option<std::path::PathBuf>,
) -> Result<(), String> {
    ros.load_params_files()?;
    let start = Startup::read(&ros, state_file)?;
    let domain = domain_id()?;
    let context = Context::from_domain_participant(participant(domain)?).map_err(|e| format!("DDS: {e:?}"))?;

    let clock = NodeClock { sim: start.use_sim_time.then(|| Cell::new(Time::default())) };
    let mut core = NodeCore::open(model, start.settings.clone(), clock.now(), start.state_file.clone())?;
    let described = !matches!(source, Source::Yaml);
    core.describe_as(source);
    let shared = Arc::new(Mutex::new(start.settings.clone()));
    let node_name = NodeName::new(&ros.namespace, &ros.node_name).map_err(|e| format!("node name: {e:?}"))?;
    let mut node = context.new_node(node_name, node_options(&start, &shared)).map_err(|e| format!("node: {e:?}"))?;
    let ends = Endpoints::create(&mut node, &ros, described, &core.settings, start.use_sim_time)?;

    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).map_err(|e| format!("signal handler: {e}"))?;
    }
    let logger = node.logging_handle();
    let spinner = node.spinner().map_err(|e| format!("spinner: {e:?}"))?;
    let spin = smol::spawn(spinner.spin());

    ros2_client::rosout!(
        logger,
        ros2_client::log::LogLevel::Info,
        "reassembly: {} assembled ({} joints, {} loops), serving on {}",
        core.model().name,
        core.model().joints.len(),
        core.model().cuts.len(),
        ros.fully_qualified_node()
    );
    log::info!("node {} up on domain {domain}", ros.fully_qualified_node());
    ends.publish(&node, &core.outputs(clock.now()));
    smol::block_on(serve(&mut core, &node, &ends, &clock, &shared, &stop));

    log::info!("shutting down");
    // Dropping the node stops its Spinner (and leaves the graph); give it a moment to finish.
    drop(node);
    smol::block_on(async {
        let _ = futures::future::select(spin, smol::Timer::after(Duration::from_secs(1))).await;
    });
    Ok(())
}

/// The main loop until `stop`: each request, message and tick handed to the core, its answer
/// replied and published; the diagnostics once a second and the state at `publish_rate`.
async fn serve(
    core: &mut NodeCore,
    node: &Node,
    ends: &Endpoints,
    clock: &NodeClock,
    shared: &Mutex<Settings>,
    stop: &AtomicBool,
) {
    let mut reassemble_requests = ends.reassemble.receive_request_stream();
    let mut get_requests = ends.get_design.receive_request_stream();
    let mut reset_requests = ends.reset.receive_request_stream();
    let mut analyze_requests = ends.analyze.receive_request_stream();
    let mut change_messages = Box::pin(ends.changes.async_stream());
    let mut drive_messages = Box::pin(ends.drive.async_stream());
    let mut measured_messages = Box::pin(ends.measured.async_stream());
    let mut clock_messages = match &ends.sim_clock {
        Some(s) => Box::pin(s.async_stream()).left_stream(),
        None => futures::stream::pending().right_stream(),
    };
    let mut last_periodic = Instant::now();
    let mut last_diagnostics = Instant::now();
    // Whether the last input of joint_states_in failed: a failure is logged when it starts
    // and when it ends, not for each sample (/diagnostics counts them).
    let mut failing = false;
    // Marks each gated topic at its first subscriber (see `subscribed`). It is a select
    // branch, so that it drains its graph events as they come (ros2-client's event channels
    // hold 8), and it is also polled before each event is handled, so that a match and a
    // request arriving together are taken in that order.
    let first_matches = async {
        futures::join!(
            async {
                ends.joint_states.wait_for_subscription(node).await;
                ends.joint_states_seen.set(true)
            },
            async {
                ends.tf.wait_for_subscription(node).await;
                ends.tf_seen.set(true)
            },
            async {
                ends.result.wait_for_subscription(node).await;
                ends.result_seen.set(true)
            },
            async {
                ends.diagnostics.wait_for_subscription(node).await;
                ends.diagnostics_seen.set(true)
            },
        )
    };
    let mut first_matches = Box::pin(first_matches.fuse());
    // Replies on their way (see `reply`): one waiting for a new client's match holds up
    // nothing else.
    let mut replies =
        futures::stream::FuturesUnordered::<std::pin::Pin<Box<dyn std::future::Future<Output = ()> + '_>>>::new();
    loop {
        let _ = (&mut first_matches).now_or_never();
        if stop.load(Ordering::Relaxed) {
            break;
        }
        core.settings = shared.lock().map(|s| s.clone()).unwrap_or_else(|_| core.settings.clone());
        let mut tick = FutureExt::fuse(smol::Timer::after(Duration::from_millis(20)));
        futures::select! {
            r = reassemble_requests.select_next_some() => match r {
                Ok((id, req)) => {
                    let (resp, out) = core.reassemble(&req, clock.now());
                    warn_if_refused(&resp);
                    ends.publish(node, &out);
                    replies.push(Box::pin(reply(&ends.reassemble, id, resp, "reassemble")));
                }
                Err(e) => log::warn!("reassemble: bad request: {e:?}"),
            },
            r = get_requests.select_next_some() => match r {
                Ok((id, _)) => {
                    let resp = core.get_design(clock.now());
                    replies.push(Box::pin(reply(&ends.get_design, id, resp, "get_design")));
                }
                Err(e) => log::warn!("get_design: bad request: {e:?}"),
            },
            r = analyze_requests.select_next_some() => match r {
                Ok((id, req)) => {
                    let resp = core.analyze(&req);
                    if !resp.success {
                        log::warn!("analyze: {}", resp.message);
                    }
                    replies.push(Box::pin(reply(&ends.analyze, id, resp, "analyze")));
                }
                Err(e) => log::warn!("analyze: bad request: {e:?}"),
            },
            r = reset_requests.select_next_some() => match r {
                Ok((id, _)) => {
                    let (resp, out) = core.reset(clock.now());
                    ends.publish(node, &out);
                    replies.push(Box::pin(reply(&ends.reset, id, resp, "reset")));
                }
                Err(e) => log::warn!("reset: bad request: {e:?}"),
            },
            m = change_messages.select_next_some() => match m {
                Ok((req, _info)) => {
                    let (resp, out) = core.reassemble(&req, clock.now());
                    warn_if_refused(&resp);
                    ends.publish(node, &out);
                    if subscribed(&ends.result, node, &ends.result_seen) {
                        let _ = ends.result.publish(resp);
                    }
                }
                Err(e) => log::warn!("design_change: bad message: {e:?}"),
            },
            m = drive_messages.select_next_some() => match m {
                Ok((input, _info)) => {
                    let (resp, out) = core.drive(&input, clock.now());
                    if !resp.success {
                        log::warn!("drive: {}", resp.message);
                    }
                    ends.publish(node, &out);
                }
                Err(e) => log::warn!("drive: bad message: {e:?}"),
            },
            m = measured_messages.select_next_some() => match m {
                Ok((input, _info)) => match core.complete(&input) {
                    Ok(js) => {
                        if failing {
                            failing = false;
                            log::info!("joint_states_in: completing again");
                        }
                        let stamp = js.header.stamp;
                        ends.publish_state(node, core, stamp, |_| js);
                    }
                    Err(e) => {
                        if !failing {
                            failing = true;
                            log::warn!("joint_states_in: not completed ({e}); further failures are counted on /diagnostics");
                        }
                    }
                },
                Err(e) => log::warn!("joint_states_in: bad message: {e:?}"),
            },
            m = clock_messages.select_next_some() => {
                if let (Ok((c, _info)), Some(sim)) = (m, &clock.sim) {
                    sim.set(c.clock);
                }
            }
            _ = first_matches => {}
            _ = replies.select_next_some() => {}
            _ = tick => {}
        }
        let since = last_diagnostics.elapsed().as_secs_f64();
        if since >= 1.0 {
            last_diagnostics = Instant::now();
            let d = core.diagnostics(clock.now(), since);
            if subscribed(&ends.diagnostics, node, &ends.diagnostics_seen) {
                let _ = ends.diagnostics.publish(d);
            }
        }
        let rate = core.settings.publish_rate;
        if rate > 0.0 && last_periodic.elapsed().as_secs_f64() >= 1.0 / rate {
            last_periodic = Instant::now();
            let stamp = clock.now();
            ends.publish_state(node, core, stamp, |c| c.joint_state(stamp));
        }
    }
}
