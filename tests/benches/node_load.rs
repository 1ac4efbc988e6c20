//! The node under load, measured from a ros2-client client over DDS (run by
//! `bash tests/ros/load.sh`, which starts the trivial rclpy service this compares with):
//!
//! - the round trip of `~/reassemble` for the paper's Table 2 change (a dry run, so that every
//!   call solves the same change from the same design), p50/p90/p99 over `--calls` calls,
//!   interleaved call by call with the same client type calling a trivial rclpy service of the
//!   same type (`--trivial`), which answers at once with an empty response: the bare transport;
//! - the node's start-up: process spawned to service discovered, and to first answer;
//! - the node's resident memory idle (after start-up and a second's rest) and after
//!   `--requests` committed requests (the paper's change and back, alternately), and for
//!   comparison that of the same requests through `NodeCore` alone, in this process, before DDS.
//!
//! `cargo bench --bench node_load -- --node target/release/reassembly --trivial /trivial/reassemble --domain 42`

#[path = "node_common.rs"]
mod node_common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use futures::FutureExt;
use node_common::{Stop, percentile};
use reassembly::ros::msg::{DesignChange, ReassembleRequest, ReassembleResponse};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Client, Context, ContextOptions, Name, Node, NodeName, NodeOptions, QosProfile, ServiceMapping, ServiceTypeName,
};

struct Args {
    node: String,
    trivial: String,
    domain: u16,
    calls: usize,
    requests: usize,
    /// The memory run with dry runs (nothing published, nothing stored): tells the service's
    /// share of the growth from the publishers'.
    dry: bool,
    /// Committed requests per second in the memory run (0: as fast as answered).
    rate: f64,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        node: String::new(),
        trivial: "/trivial/reassemble".into(),
        domain: 42,
        calls: 1000,
        requests: 10_000,
        dry: false,
        rate: 0.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or_else(|| format!("{k} needs a value"));
        match k.as_str() {
            "--node" => a.node = v()?,
            "--trivial" => a.trivial = v()?,
            "--domain" => a.domain = v()?.parse().map_err(|e| format!("--domain: {e}"))?,
            "--calls" => a.calls = v()?.parse().map_err(|e| format!("--calls: {e}"))?,
            "--requests" => a.requests = v()?.parse().map_err(|e| format!("--requests: {e}"))?,
            "--dry" => a.dry = true,
            "--rate" => a.rate = v()?.parse().map_err(|e| format!("--rate: {e}"))?,
            "--bench" => {} // added by `cargo bench`
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if a.node.is_empty() {
        return Err("--node PATH (the reassembly binary) is required".into());
    }
    Ok(a)
}

type ReassembleClient = Client<ReassembleRequest, ReassembleResponse>;

fn client(node: &mut Node, full: &str) -> Result<ReassembleClient, String> {
    let (ns, base) = full.rsplit_once('/').ok_or("service names are absolute")?;
    let name = Name::new(if ns.is_empty() { "/" } else { ns }, base).map_err(|e| format!("{e:?}"))?;
    let qos = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 });
    node.create_client(
        ServiceMapping::Enhanced,
        &name,
        &ServiceTypeName::new("reassembly_interfaces", "Reassemble"),
        qos.clone(),
        qos,
    )
    .map_err(|e| format!("client {full}: {e:?}"))
}

fn change(y: f64, dry_run: bool) -> ReassembleRequest {
    ReassembleRequest {
        changes: vec![DesignChange { parameter: "S23.s_parent".into(), value: vec![0.0, y, 0.0] }],
        free: vec!["q".into()],
        tolerance: 0.0,
        max_iterations: 0,
        dry_run,
        timeout: 0.0,
        mode: 0,
    }
}

/// One call with a time limit; the round trip in nanoseconds.
async fn call(c: &ReassembleClient, req: ReassembleRequest) -> Result<(u64, ReassembleResponse), String> {
    let t = Instant::now();
    let answer = c.async_call_service(req).map(Some);
    let limit = smol::Timer::after(Duration::from_secs(5)).map(|_| None);
    match futures::select_biased! { a = answer.fuse() => a, l = limit.fuse() => l } {
        Some(Ok(r)) => Ok((t.elapsed().as_nanos() as u64, r)),
        Some(Err(e)) => Err(format!("call failed: {e:?}")),
        None => Err("no answer within 5 s".into()),
    }
}

fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// The same committed requests through `NodeCore` alone, in this process, before any DDS: the
/// resident memory of the core without the transport (kB before, after).
fn core_alone(requests: usize) -> Result<(u64, u64), String> {
    use reassembly::ros::{NodeCore, Settings, msg::Time};
    let own = std::process::id();
    let model = reassembly::Mechanism::from_yaml(reassembly::SPATIAL_FOURBAR_YAML).map_err(|e| e.to_string())?;
    let mut core = NodeCore::new(model, Settings::default(), Time::default())?;
    let before = rss_kb(own).ok_or("no /proc entry")?;
    for i in 0..requests {
        let (r, _) = core.reassemble(&change(if i % 2 == 0 { -10.0 } else { -12.2 }, false), Time::default());
        if !r.success {
            return Err(format!("NodeCore request {i} failed: {}", r.message));
        }
    }
    Ok((before, rss_kb(own).ok_or("no /proc entry")?))
}

fn run(a: Args) -> Result<(), String> {
    let (core_before, core_after) = core_alone(a.requests)?;
    let context =
        Context::with_options(ContextOptions::new().domain_id(a.domain)).map_err(|e| format!("DDS: {e:?}"))?;
    let mut node = context
        .new_node(NodeName::new("/", "load_generator").map_err(|e| format!("{e:?}"))?, NodeOptions::new())
        .map_err(|e| format!("{e:?}"))?;
    let ours = client(&mut node, "/reassembly_load/reassemble")?;
    let trivial = client(&mut node, &a.trivial)?;
    smol::spawn(node.spinner().map_err(|e| format!("{e:?}"))?.spin()).detach();

    let spawned = Instant::now();
    let child = Command::new(&a.node)
        .args(["node", "--ros-args", "-r", "__node:=reassembly_load", "-p", "publish_rate:=0.0"])
        .env("ROS_DOMAIN_ID", a.domain.to_string())
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .spawn()
        .map_err(|e| format!("starting {}: {e}", a.node))?;
    let pid = child.id();
    let _stop = Stop(child);

    smol::block_on(async {
        ours.wait_for_service(&node).await;
        let discovered = spawned.elapsed();
        call(&ours, change(-10.0, true)).await?;
        let first = spawned.elapsed();
        trivial.wait_for_service(&node).await;
        call(&trivial, change(-10.0, true)).await?;
        smol::Timer::after(Duration::from_secs(1)).await;
        let idle = rss_kb(pid).ok_or("no /proc entry for the node")?;

        // Round trips, interleaved.
        for _ in 0..50 {
            call(&ours, change(-10.0, true)).await?;
            call(&trivial, change(-10.0, true)).await?;
        }
        let (mut t_ours, mut t_trivial) = (Vec::with_capacity(a.calls), Vec::with_capacity(a.calls));
        for _ in 0..a.calls {
            let (t, r) = call(&ours, change(-10.0, true)).await?;
            if !r.success {
                return Err(format!("the node refused the paper's change: {}", r.message));
            }
            t_ours.push(t);
            t_trivial.push(call(&trivial, change(-10.0, true)).await?.0);
        }
        t_ours.sort_unstable();
        t_trivial.sort_unstable();

        // Committed requests: the paper's change and back.
        let started = Instant::now();
        let mut samples = Vec::new();
        for i in 0..a.requests {
            if i > 0 && i % (a.requests / 5).max(1) == 0 {
                samples.push((i, rss_kb(pid).unwrap_or(0)));
            }
            let y = if i % 2 == 0 { -10.0 } else { -12.2 };
            if a.rate > 0.0 {
                let due = started + Duration::from_secs_f64(i as f64 / a.rate);
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    smol::Timer::after(wait).await;
                }
            }
            let (_, r) = call(&ours, change(y, a.dry)).await?;
            if !r.success {
                return Err(format!("request {i} failed: {}", r.message));
            }
        }
        let busy = started.elapsed();
        let after = rss_kb(pid).ok_or("no /proc entry for the node")?;
        samples.push((a.requests, after));

        println!("round trip of ~/reassemble, Table 2 change (dry run), {} calls each, interleaved:", a.calls);
        println!("  {:<34} {:>9} {:>9} {:>9}", "", "p50 µs", "p90 µs", "p99 µs");
        for (label, t) in [("reassembly node (ros2-client)", &t_ours), ("trivial rclpy service", &t_trivial)] {
            println!(
                "  {label:<34} {:>9.1} {:>9.1} {:>9.1}",
                percentile(t, 0.5),
                percentile(t, 0.9),
                percentile(t, 0.99)
            );
        }
        let ratio = |p| percentile(&t_ours, p) / percentile(&t_trivial, p);
        println!("  {:<34} {:>9.2} {:>9.2} {:>9.2}", "ratio node / trivial", ratio(0.5), ratio(0.9), ratio(0.99));
        println!(
            "start-up: service discovered {:.0} ms, first answer {:.0} ms after spawn",
            discovered.as_secs_f64() * 1e3,
            first.as_secs_f64() * 1e3
        );
        println!(
            "resident memory: idle {idle} kB, after {} committed requests {after} kB ({:+} kB; {:.0} requests/s)",
            a.requests,
            after as i64 - idle as i64,
            a.requests as f64 / busy.as_secs_f64()
        );
        println!(
            "resident memory of NodeCore alone (this process, no DDS): {core_before} kB before, {core_after} kB after {} requests",
            a.requests
        );
        let trace: Vec<String> = samples.iter().map(|(i, kb)| format!("{i}: {kb}")).collect();
        println!("resident memory (kB) after n requests: {}", trace.join(", "));
        Ok::<(), String>(())
    })
}

fn main() {
    if let Err(e) = args().and_then(run) {
        eprintln!("node_load: {e}");
        std::process::exit(1);
    }
}
