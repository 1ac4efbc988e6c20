//! Completing joint states (`joint_states_in` to `joint_states`), for the Bennett linkage (R1
//! measured) and Cassie (`cassie_simple.sdf`: each knee motor and shin spring measured):
//!
//! - the solve alone: `NodeCore::complete` in this process, one call per input of a 1 Hz motion
//!   sampled at 1 kHz, p50/p99 over `--seconds` of inputs (after a second of warm-up);
//! - over DDS: the node binary, and in this process a ros2-client publisher on joint_states_in
//!   (reliable) at 1 kHz and a subscriber on joint_states; the latency from each publish to the
//!   receipt of its completion (matched by stamp), p50/p99, and the inputs without one.
//!
//! `cargo bench --bench completion -- --node target/release/reassembly --robots DIR [--seconds 5] [--domain 43] [--no-dds]`
//! (`bash tests/ros/latency.sh` builds the release binary and finds the robot files).

#[path = "node_common.rs"]
mod node_common;

use std::collections::HashMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use futures::{FutureExt, StreamExt};
use node_common::{Stop, percentile};
use reassembly::ros::msg::{Header, JointState, Time};
use reassembly::ros::{NodeCore, ParamValue, Settings};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile};

const RATE: f64 = 1000.0;

struct Args {
    node: String,
    robots: String,
    seconds: f64,
    domain: u16,
    /// The solve alone, no DDS.
    no_dds: bool,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        node: String::new(),
        robots: std::env::var("REASSEMBLY_ROBOTS").unwrap_or_default(),
        seconds: 5.0,
        domain: 43,
        no_dds: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or_else(|| format!("{k} needs a value"));
        match k.as_str() {
            "--node" => a.node = v()?,
            "--robots" => a.robots = v()?,
            "--seconds" => a.seconds = v()?.parse().map_err(|e| format!("--seconds: {e}"))?,
            "--domain" => a.domain = v()?.parse().map_err(|e| format!("--domain: {e}"))?,
            "--no-dds" => a.no_dds = true,
            "--bench" => {} // added by `cargo bench`
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if a.node.is_empty() || a.robots.is_empty() {
        return Err("--node PATH (the reassembly binary) and --robots DIR (tests/robots/setup.sh) are required".into());
    }
    Ok(a)
}

/// A mechanism, its measured coordinates and their motion: positions and velocities at `t`.
struct Case {
    name: &'static str,
    file: String,
    actuated: Vec<String>,
    motion: fn(f64) -> (Vec<f64>, Vec<f64>),
}

fn cases(robots: &str) -> Vec<Case> {
    vec![
        Case {
            name: "Bennett linkage",
            file: concat!(env!("CARGO_MANIFEST_DIR"), "/config/bennett.yaml").into(),
            actuated: vec!["R1".into()],
            motion: |t| {
                let w = 2.0 * std::f64::consts::PI;
                (vec![0.6 + 0.5 * (w * t).sin()], vec![0.5 * w * (w * t).cos()])
            },
        },
        Case {
            name: "Cassie, both knees",
            file: format!("{robots}/cassie_description/robots/cassie_simple.sdf"),
            actuated: ["left-knee-op", "left-knee-shin-joint", "right-knee-op", "right-knee-shin-joint"]
                .map(String::from)
                .to_vec(),
            motion: |t| {
                let w = 2.0 * std::f64::consts::PI;
                let (l, r) = (-0.25 + 0.25 * (w * t).cos(), -0.25 + 0.25 * (w * t + 1.0).cos());
                let (dl, dr) = (-0.25 * w * (w * t).sin(), -0.25 * w * (w * t + 1.0).sin());
                let (s, ds) = (0.01 * (w * t).sin(), 0.01 * w * (w * t).cos());
                (vec![l, s, r, -s], vec![dl, ds, dr, -ds])
            },
        },
    ]
}

fn input(case: &Case, k: usize) -> JointState {
    let (position, velocity) = (case.motion)(k as f64 / RATE);
    JointState {
        header: Header {
            stamp: Time { sec: (k / 1000) as i32, nanosec: (k % 1000) as u32 * 1_000_000 },
            frame_id: String::new(),
        },
        name: case.actuated.clone(),
        position,
        velocity,
        effort: Vec::new(),
    }
}

fn index(stamp: &Time) -> usize {
    stamp.sec as usize * 1000 + stamp.nanosec as usize / 1_000_000
}

/// `NodeCore::complete` alone: nanoseconds per input.
fn solve_alone(case: &Case, n: usize) -> Result<Vec<u64>, String> {
    let path = std::path::Path::new(&case.file);
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", case.file))?;
    let imported = reassembly::import::import(Some(path), &text, None).map_err(|e| e.to_string())?;
    let model = reassembly::Mechanism::from_file(imported.file).map_err(|e| e.to_string())?;
    let mut settings = Settings::default();
    settings.set("actuated", &ParamValue::StringArray(case.actuated.clone()))?;
    let mut core = NodeCore::new(model, settings, Time::default())?;
    let warm = RATE as usize;
    let mut times = Vec::with_capacity(n);
    for k in 0..warm + n {
        let m = input(case, k);
        let t = Instant::now();
        let out = core.complete(&m).map_err(|e| format!("input {k}: {e}"))?;
        let dt = t.elapsed().as_nanos() as u64;
        std::hint::black_box(out);
        if k >= warm {
            times.push(dt);
        }
    }
    times.sort_unstable();
    Ok(times)
}

fn qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1000 })
}

/// Over DDS: latencies in nanoseconds of the inputs that got a completion, and how many did not.
fn over_dds(a: &Args, case: &Case, n: usize, ns: &str) -> Result<(Vec<u64>, usize), String> {
    let context =
        Context::with_options(ContextOptions::new().domain_id(a.domain)).map_err(|e| format!("DDS: {e:?}"))?;
    let mut node = context
        .new_node(NodeName::new("/", "completion_bench").map_err(|e| format!("{e:?}"))?, NodeOptions::new())
        .map_err(|e| format!("{e:?}"))?;
    let ty = || MessageTypeName::new("sensor_msgs", "JointState");
    let name = |base: &str| Name::new(ns, base).map_err(|e| format!("{e:?}"));
    let t_in = node.create_topic(&name("joint_states_in")?, ty(), &qos()).map_err(|e| format!("{e:?}"))?;
    let t_out = node.create_topic(&name("joint_states")?, ty(), &qos()).map_err(|e| format!("{e:?}"))?;
    let publisher = node.create_publisher::<JointState>(&t_in, Some(qos())).map_err(|e| format!("{e:?}"))?;
    let subscription = node.create_subscription::<JointState>(&t_out, Some(qos())).map_err(|e| format!("{e:?}"))?;
    smol::spawn(node.spinner().map_err(|e| format!("{e:?}"))?.spin()).detach();
    let actuated = format!("actuated:=[{}]", case.actuated.join(", "));
    let child = Command::new(&a.node)
        .args(["node", "--config", &case.file, "--ros-args", "-r", &format!("__ns:={ns}"), "-p", "publish_rate:=0.0"])
        .args(["-p", "publish_tf:=false", "-p", "joint_states_in.qos:=reliable", "-p", &actuated])
        .env("ROS_DOMAIN_ID", a.domain.to_string())
        .env("RUST_LOG", "error")
        .stdin(Stdio::null())
        .spawn()
        .map_err(|e| format!("starting {}: {e}", a.node))?;
    let _stop = Stop(child);
    smol::block_on(async {
        publisher.wait_for_subscription(&node).await;
        let mut stream = Box::pin(subscription.async_stream());
        // Warm-up: a second of inputs, until completions come back.
        let warm = RATE as usize;
        let mut answered = false;
        for k in 0..warm {
            let _ = publisher.publish(input(case, k));
            smol::Timer::after(Duration::from_secs_f64(1.0 / RATE)).await;
            while let Some(Some(_)) = stream.next().now_or_never() {
                answered = true;
            }
        }
        if !answered {
            return Err("no completion came back in the warm-up".to_string());
        }
        let mut sent: HashMap<usize, Instant> = HashMap::with_capacity(n);
        let mut latencies = Vec::with_capacity(n);
        let start = Instant::now();
        let publishing = async {
            for k in warm..warm + n {
                let due = start + Duration::from_secs_f64((k - warm) as f64 / RATE);
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    smol::Timer::after(wait).await;
                }
                sent.insert(k, Instant::now());
                let _ = publisher.publish(input(case, k));
            }
        };
        let receiving = async {
            let end = start + Duration::from_secs_f64(n as f64 / RATE + 2.0);
            loop {
                let limit = FutureExt::fuse(smol::Timer::at(end));
                futures::pin_mut!(limit);
                futures::select! {
                    m = stream.select_next_some() => {
                        if let Ok((js, _)) = m {
                            latencies.push((index(&js.header.stamp), Instant::now()));
                        }
                    }
                    _ = limit => break,
                }
            }
        };
        futures::join!(publishing, receiving);
        let mut out: Vec<u64> = latencies
            .iter()
            .filter_map(|(k, at)| sent.get(k).map(|s| at.duration_since(*s).as_nanos() as u64))
            .collect();
        out.sort_unstable();
        let lost = n - out.len();
        Ok((out, lost))
    })
}

fn run(a: Args) -> Result<(), String> {
    let n = (a.seconds * RATE) as usize;
    println!("completing joint states at {RATE:.0} Hz, {n} inputs ({:.0} s) each:", a.seconds);
    println!(
        "  {:<22} {:>16} {:>16} {:>16} {:>16} {:>6}",
        "", "solve p50 µs", "solve p99 µs", "DDS p50 µs", "DDS p99 µs", "lost"
    );
    for (i, case) in cases(&a.robots).iter().enumerate() {
        let solve = solve_alone(case, n)?;
        let (dds, lost) = if a.no_dds { (vec![0], 0) } else { over_dds(&a, case, n, &format!("/completion{i}"))? };
        if dds.is_empty() {
            return Err(format!("{}: no completion over DDS", case.name));
        }
        println!(
            "  {:<22} {:>16.1} {:>16.1} {:>16.1} {:>16.1} {:>6}",
            case.name,
            percentile(&solve, 0.5),
            percentile(&solve, 0.99),
            percentile(&dds, 0.5),
            percentile(&dds, 0.99),
            lost
        );
    }
    Ok(())
}

fn main() {
    if let Err(e) = args().and_then(run) {
        eprintln!("completion: {e}");
        std::process::exit(1);
    }
}
