"""Reliability of the node over real DDS, with rclpy (Jazzy, Fast DDS) as the client.

- crash safety: 50 times, the node is killed with SIGKILL at a random moment of a stream of
  accepted changes (often with a request in flight) and restarted on its state file; the design
  it resumes must be one that was acknowledged (or the one in flight when it was killed, if that
  was persisted), bit for bit, never a mix, never a corrupt file;
- memory: 30 000 accepted changes and 30 000 dry runs, back to back, without subscribers and
  then with a reliable, a best-effort and a joint_states subscriber: resident memory within 3 MB
  of the idle size each time;
- load: 8 concurrent clients x 250 requests of mixed good, failing and invalid changes: every
  request answered, the final design equal to the last accepted change, resident memory before
  and after, and the node still serving.
Ends with 'N passed, N failed'; prints the figures.

    python test_reliability.py --binary PATH --domain ID --work DIR [--kills 50] [--clients 8] [--requests 250] [--stream 30000]
"""

import argparse
import os
import random
import signal
import sys
import time

import rclpy

from rclpy.qos import QoSProfile, ReliabilityPolicy

from harness import cleanup, Harness, change, check, reliable, start_node, stop_node, summary
from reassembly_interfaces.msg import MechanismDesign
from reassembly_interfaces.srv import GetDesign, Reassemble
from sensor_msgs.msg import JointState


def design_key(joints):
    """A design, exactly: every value of every joint."""
    return tuple(
        (j.name, tuple(j.q), (j.s_parent.x, j.s_parent.y, j.s_parent.z), (j.s_child.x, j.s_child.y, j.s_child.z),
         (j.frame_parent.x, j.frame_parent.y, j.frame_parent.z, j.frame_parent.w),
         (j.frame_child.x, j.frame_child.y, j.frame_child.z, j.frame_child.w))
        for j in joints
    )


def s23_y(joints):
    return [j for j in joints if j.name == "S23"][0].s_parent.y


def rss_kb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", required=True)
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--kills", type=int, default=50)
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--requests", type=int, default=250)
    ap.add_argument("--stream", type=int, default=30000)
    args = ap.parse_args()
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    rng = random.Random(os.getpid())
    rclpy.init()
    node = rclpy.create_node("reassembly_reliability_client")
    h = Harness(node)
    procs = []
    figures = {}

    @check(f"crash safety: {args.kills} SIGKILLs during a stream of accepted changes")
    def crash():
        os.makedirs(args.work, exist_ok=True)
        path = os.path.join(args.work, "crash-design.json")
        if os.path.exists(path):
            os.remove(path)
        acked = {}       # design -> s23 y, every acknowledged design
        resumed_acked = resumed_in_flight = 0
        value = -10.0
        first = None
        reassemble = node.create_client(Reassemble, "/reassembly/reassemble")
        get_design = node.create_client(GetDesign, "/reassembly/get_design")
        in_flight = None
        for cycle in range(args.kills):
            proc = start_node(args.binary, args.domain, node_args=["--state-file", path], quiet=True)
            procs.append(proc)
            h.wait_service(get_design)
            h.wait_service(reassemble)
            g = h.call(get_design, GetDesign.Request(), retries=10, timeout=2.0)
            key = design_key(g.design.joints)
            if first is None:
                first = key
                acked[key] = s23_y(g.design.joints)
            elif key in acked:
                resumed_acked += 1
            elif in_flight is not None and s23_y(g.design.joints) == in_flight and g.design.residual_norm < 1e-9:
                resumed_in_flight += 1
                acked[key] = in_flight
            else:
                raise AssertionError(f"cycle {cycle}: resumed a design that was never acknowledged "
                                     f"(S23 y = {s23_y(g.design.joints)}, in flight {in_flight})")
            assert proc.poll() is None, "the node stopped"
            # A stream of accepted changes; the kill comes at a random point, mid-request.
            n_before_kill = rng.randrange(1, 12)
            in_flight = None
            for k in range(n_before_kill):
                value -= 0.001
                req = Reassemble.Request(changes=[change("S23.s_parent", [0, value, 0])], free=["q"])
                if k == n_before_kill - 1:
                    future = reassemble.call_async(req)
                    in_flight = value
                    deadline = time.time() + rng.uniform(0.0, 0.004)
                    while time.time() < deadline:
                        rclpy.spin_once(node, timeout_sec=0.0005)
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait()
                    if future.done() and future.result().success:
                        acked[design_key(future.result().design)] = value
                        in_flight = None
                    else:
                        reassemble.remove_pending_request(future)
                    break
                r = h.call(reassemble, req, retries=3, timeout=2.0)
                assert r.success, r.message
                acked[design_key(r.design)] = value
        # A last restart checks the last kill.
        proc = start_node(args.binary, args.domain, node_args=["--state-file", path], quiet=True)
        procs.append(proc)
        h.wait_service(get_design)
        g = h.call(get_design, GetDesign.Request(), retries=10, timeout=2.0)
        key = design_key(g.design.joints)
        if key in acked:
            resumed_acked += 1
        elif in_flight is not None and s23_y(g.design.joints) == in_flight:
            resumed_in_flight += 1
        else:
            raise AssertionError("the last resumed design was never acknowledged")
        assert stop_node(proc) == 0
        leftovers = [f for f in os.listdir(args.work) if f.startswith(".crash-design.json.tmp")]
        figures["kills"] = args.kills
        figures["resumed acknowledged"] = resumed_acked
        figures["resumed in-flight (persisted, reply lost with the process)"] = resumed_in_flight
        figures["temporary files left by kills"] = len(leftovers)
        node.destroy_client(reassemble)
        node.destroy_client(get_design)

    @check(f"load: {args.clients} concurrent clients x {args.requests} mixed requests")
    def load():
        proc = start_node(args.binary, args.domain, quiet=True)
        procs.append(proc)
        clients = [node.create_client(Reassemble, "/reassembly/reassemble") for _ in range(args.clients)]
        get_design = node.create_client(GetDesign, "/reassembly/get_design")
        for c in clients + [get_design]:
            h.wait_service(c)
        for c in clients:  # the first call of each client after discovery, retried
            assert h.call(c, Reassemble.Request(dry_run=True), retries=10, timeout=2.0).success
        time.sleep(1.0)
        rss_before = rss_kb(proc.pid)
        kinds = {"good": 0, "failing": 0, "invalid": 0}

        def make(c, i):
            kind = ("good", "good", "failing", "invalid")[(i + c) % 4]
            kinds[kind] += 1
            if kind == "good":
                y = -9.0 - ((c * args.requests + i) % 3000) * 0.001
                return kind, Reassemble.Request(changes=[change("S23.s_parent", [0, y, 0])], free=["q"])
            if kind == "failing":
                return kind, Reassemble.Request(changes=[change("S23.s_parent", [0, -6, 0])], free=["q"])
            bad = rng.choice([[0, float("nan"), 0], [0, 1], [float("inf"), 0, 0]])
            return kind, Reassemble.Request(changes=[change(rng.choice(["S23.s_parent", "S99.s_parent"]), bad)])

        sent = [0] * len(clients)
        pending = {}
        answered = lost = 0
        wrong = []
        accepted = []
        t0 = time.time()
        for c in range(len(clients)):
            kind, req = make(c, 0)
            pending[c] = (clients[c].call_async(req), kind, time.time())
            sent[c] = 1
        while pending:
            rclpy.spin_once(node, timeout_sec=0.01)
            for c, (future, kind, started) in list(pending.items()):
                if future.done():
                    r = future.result()
                    answered += 1
                    expect_ok = kind == "good"
                    if r.success != expect_ok:
                        wrong.append((kind, r.status, r.message))
                    if kind == "invalid" and r.status != Reassemble.Response.STATUS_INVALID_REQUEST:
                        wrong.append((kind, r.status, r.message))
                    if r.success:
                        st = r.joint_state.header.stamp
                        accepted.append((st.sec * 10**9 + st.nanosec, design_key(r.design)))
                elif time.time() - started > 10.0:
                    clients[c].remove_pending_request(future)
                    lost += 1
                else:
                    continue
                del pending[c]
                if sent[c] < args.requests:
                    kind, req = make(c, sent[c])
                    pending[c] = (clients[c].call_async(req), kind, time.time())
                    sent[c] += 1
        elapsed = time.time() - t0
        time.sleep(0.5)
        rss_after = rss_kb(proc.pid)
        g = h.call(get_design, GetDesign.Request(), retries=3)
        last = max(accepted)[1]
        total = args.clients * args.requests
        figures.update({
            "requests": total, "answered": answered, "lost": lost,
            "good / failing / invalid": f"{kinds['good']} / {kinds['failing']} / {kinds['invalid']}",
            "seconds": round(elapsed, 2), "RSS before kB": rss_before, "RSS after kB": rss_after,
            "RSS growth kB": rss_after - rss_before,
        })
        assert answered == total and lost == 0, f"{answered} of {total} answered, {lost} lost"
        assert not wrong, wrong[:5]
        assert design_key(g.design.joints) == last, "the held design is the last accepted change"
        assert rss_after - rss_before < 16 * 1024, f"RSS grew by {rss_after - rss_before} kB"
        assert stop_node(proc) == 0

    @check(f"memory: {args.stream} accepted changes and {args.stream} dry runs at full rate, "
           "without and then with subscribers, stay within 3 MB of the idle size")
    def memory():
        proc = start_node(args.binary, args.domain, quiet=True)
        procs.append(proc)
        c = node.create_client(Reassemble, "/reassembly/reassemble")
        h.wait_service(c)
        assert h.call(c, Reassemble.Request(dry_run=True), retries=10, timeout=2.0).success
        time.sleep(1.0)
        idle = rss_kb(proc.pid)

        def stream(dry_run):
            for i in range(args.stream):
                y = -10.0 - 0.5 * (i % 2)
                req = Reassemble.Request(changes=[change("S23.s_parent", [0, y, 0])], free=["q"], dry_run=dry_run)
                r = h.call(c, req)
                assert r.success, r.message
            return rss_kb(proc.pid) - idle

        for subscribers in (False, True):
            if subscribers:
                subs = [node.create_subscription(t, topic, lambda m: None, qos) for topic, t, qos in (
                    ("/reassembly/design", MechanismDesign, reliable(1, latched=True)),
                    ("/reassembly/design", MechanismDesign, QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, depth=1)),
                    ("/joint_states", JointState, reliable(10)),
                )]
            for dry_run in (False, True):
                grown = stream(dry_run)
                label = f"RSS growth kB, {'dry runs' if dry_run else 'changes'}, {'with' if subscribers else 'without'} subscribers"
                figures[label] = grown
                assert grown < 3 * 1024, f"{label}: {grown}"
        for sub in subs:
            node.destroy_subscription(sub)
        figures["RSS idle kB"] = idle
        assert stop_node(proc) == 0

    try:
        crash()
        load()
        memory()
    finally:
        cleanup(procs, node)
    for k, v in figures.items():
        print(f"figure: {k}: {v}")
    return summary()


if __name__ == "__main__":
    sys.exit(main())
