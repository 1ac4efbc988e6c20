"""The reassembly node against a real ROS 2 client: rclpy (Jazzy, Fast DDS) over DDS.

Starts the node binary, talks to it as a ROS 2 user would, and ends with one line
'N passed, N failed'. Exit status 0 only if every check passed and no node process is left.

    python test_node.py --binary PATH --domain ID
"""

import argparse
import math
import os
import sys
import time
import xml.etree.ElementTree as ET

import rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy

from harness import client_on, run_checks, Harness, change, check, joint_dict, reliable, start_node, stop_node

from reassembly_interfaces.msg import DesignChange, DesignRequest, MechanismDesign, ReassembleResult
from reassembly_interfaces.srv import Analyze, GetDesign, Reassemble
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header
import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

# Table 2, column 4 of the paper (q only, s'23 -> [0, -10, 0]), degrees.
TABLE2_COL4 = {"R41": 28.9745, "U12_1": 142.6831, "R43": 175.4225}

def rotation(q):
    """The rotation of a geometry_msgs/Quaternion."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def placement(j, side):
    """A joint's frame on one of its bodies (4x4): the attachment vector and the joint frame."""
    m = np.eye(4)
    m[:3, :3] = rotation(getattr(j, f"frame_{side}"))
    s = getattr(j, f"s_{side}")
    m[:3, 3] = [s.x, s.y, s.z]
    return m


def motion(kind, q):
    """A tree joint's motion (4x4) from its coordinates, by its definition: a revolute joint turns
    about its frame's z axis, a prismatic one slides along it."""
    m = np.eye(4)
    if kind == "revolute":
        c, s = math.cos(q[0]), math.sin(q[0])
        m[:2, :2] = [[c, -s], [s, c]]
    elif kind == "prismatic":
        m[2, 3] = q[0]
    elif kind != "fixed":
        raise AssertionError(f"no motion written for {kind}")
    return m


def loop_violation(design, topology, q):
    """The largest violation of a cut joint's condition (spherical: the points' distance;
    revolute: that and the axes' misalignment) with the tree joints at `q` (joint name: list of
    coordinates), each body placed from its parent by the joint designs' attachment vectors and
    frames, over the topology read from the mechanism's file ({joint: (parent, child)}). Written
    from the joint definitions, not the node's kinematics."""
    ground = design.header.frame_id
    world = {ground: np.eye(4)}
    tree = [j for j in design.joints if not j.cut]
    while True:
        progress = False
        for j in tree:
            parent, child = topology[j.name]
            pp, pc, m = placement(j, "parent"), placement(j, "child"), motion(j.type, q[j.name])
            if parent in world and child not in world:
                world[child] = world[parent] @ pp @ m @ np.linalg.inv(pc)
            elif child in world and parent not in world:
                world[parent] = world[child] @ pc @ np.linalg.inv(m) @ np.linalg.inv(pp)
            else:
                continue
            progress = True
        if not progress:
            break
    worst = 0.0
    for j in design.joints:
        if not j.cut:
            continue
        parent, child = topology[j.name]
        a, b = world[parent] @ placement(j, "parent"), world[child] @ placement(j, "child")
        v = np.linalg.norm(a[:3, 3] - b[:3, 3])
        if j.type == "revolute":
            v = max(v, np.linalg.norm(np.cross(a[:3, 2], b[:3, 2])))
        elif j.type != "spherical":
            raise AssertionError(f"no condition written for a {j.type} cut")
        worst = max(worst, v)
    return worst


def yaml_topology(path):
    """{joint: (parent, child)} of a mechanism YAML file (its `- name:` / `parent:` / `child:` lines)."""
    out, name, parent = {}, None, None
    for line in open(path):
        key, _, value = line.strip().lstrip("- ").partition(": ")
        if key == "name" and line.startswith("- "):
            name = value
        elif key == "parent":
            parent = value
        elif key == "child" and name:
            out[name] = (parent, value)
    return out


def sdf_topology(path):
    """{joint: (parent, child)} of an SDFormat model."""
    return {j.get("name"): (j.find("parent").text.strip(), j.find("child").text.strip())
            for j in ET.parse(path).getroot().iter("joint")}


def checked_design(h, topology, moved):
    """The node's held design (~/get_design) and its tree coordinates, with `loop_violation`
    shown to hold there and to fail when the joint `moved` turns by 0.1 rad alone."""
    g = h.node.create_client(GetDesign, f"{h.ns}/reassembly/get_design")
    h.wait_service(g)
    design = h.call(g, GetDesign.Request()).design
    q = {j.name: list(j.q) for j in design.joints if not j.cut}
    assert loop_violation(design, topology, q) < 1e-9, "the check holds at the held design"
    assert loop_violation(design, topology, {**q, moved: [q[moved][0] + 0.1]}) > 1e-3, "the check can fail"
    return design, q


def stream(h, design, topology, actuated, trajectory, n=2500, rate=500.0, reassemble=None):
    """Publishes `n` joint states of the `actuated` coordinates at `rate` Hz on the node's
    joint_states_in (positions and velocities from `trajectory(t)`, each stamped apart), and
    checks every output: one per input, stamped as it, every coordinate, the measured ones as
    sent, every loop closed to 1e-9 by `loop_violation`, the passive velocities those of
    central differences of the outputs. Calls `reassemble` (a dry run) every 0.5 s meanwhile."""
    ns = h.ns
    got = []
    h.node.create_subscription(JointState, f"{ns}/joint_states", got.append, reliable(5000))
    pub = h.node.create_publisher(JointState, f"{ns}/joint_states_in", reliable(5000))
    assert h.spin_until(lambda: pub.get_subscription_count() > 0, 20.0), "joint_states_in not matched"
    assert h.spin_until(lambda: h.node.count_publishers(f"{ns}/joint_states") > 0, 20.0)
    h.spin_until(lambda: False, 0.5)
    sent, pending = {}, []
    start = time.time()
    for k in range(n):
        t = k / rate
        while time.time() < start + t:
            h.spin_once(0.0)
            time.sleep(0.0002)
        stamp = Time(sec=1000 + k // 1000, nanosec=(k % 1000) * 1_000_000)
        q, v = trajectory(t)
        sent[(stamp.sec, stamp.nanosec)] = (q, v)
        pub.publish(JointState(header=Header(stamp=stamp), name=actuated, position=q, velocity=v))
        if reassemble and k % 250 == 125:
            pending.append(reassemble.call_async(Reassemble.Request(dry_run=True)))
    elapsed = time.time() - start
    assert h.spin_until(lambda: len(got) >= n and all(f.done() for f in pending), 20.0), \
        f"{len(got)} of {n} joint states, {sum(f.done() for f in pending)} of {len(pending)} replies"
    h.spin_until(lambda: False, 0.5)
    assert len(got) == n, f"{len(got)} joint states for {n} inputs"
    assert all(f.result().success for f in pending), [f.result().message for f in pending]
    names = [c for j in design.joints if not j.cut for c in ([j.name] if len(j.q) == 1 else [f"{j.name}_{i + 1}" for i in range(len(j.q))])]
    worst, rows = 0.0, []
    for m in got:
        key = (m.header.stamp.sec, m.header.stamp.nanosec)
        assert key in sent, f"an output stamped {key}, not an input's"
        assert list(m.name) == names and len(m.position) == len(names) == len(m.velocity), m
        q, v = sent.pop(key)
        position, velocity = dict(zip(m.name, m.position)), dict(zip(m.name, m.velocity))
        assert [position[a] for a in actuated] == q and [velocity[a] for a in actuated] == v, (m, q)
        worst = max(worst, loop_violation(design, topology, {j.name: [position[j.name]] for j in design.joints if not j.cut}))
        rows.append((key, list(m.position), list(m.velocity)))
    assert not sent, f"{len(sent)} inputs without output"
    assert worst < 1e-9, f"largest loop violation {worst:e}"
    rows.sort()
    dt = 2.0 / rate
    for (k0, p0, _), (_, _, v1), (_, p2, _) in zip(rows, rows[1:], rows[2:]):
        for j in range(len(names)):
            fd = (p2[j] - p0[j]) / dt
            assert abs(v1[j] - fd) < 1e-3 * (1 + abs(fd)), (k0, names[j], v1[j], fd)
    return elapsed, worst


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", required=True)
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--robots", required=True, help="example-robot-data's robots/ (tests/robots/setup.sh)")
    args = ap.parse_args()
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    procs = []
    proc = start_node(args.binary, args.domain, ["-p", "publish_rate:=5.0"])
    procs.append(proc)
    rclpy.init()
    node = rclpy.create_node("reassembly_test_client")
    h = Harness(node)
    reassemble = node.create_client(Reassemble, "/reassembly/reassemble")
    get_design = node.create_client(GetDesign, "/reassembly/get_design")
    reset = node.create_client(Trigger, "/reassembly/reset")
    analyze = node.create_client(Analyze, "/reassembly/analyze")
    state = {}

    @check("services are discovered and answer")
    def discovered():
        for c in (reassemble, get_design, reset):
            h.wait_service(c)
        r = h.call(get_design, GetDesign.Request())
        assert r.design.mechanism == "spatial_fourbar", r.design.mechanism
        dry = h.call(reassemble, Reassemble.Request(dry_run=True))
        assert dry.success, dry.message
        state["initial"] = r

    @check("the first call of a new client right after discovery is answered at once, without a retry (100 clients)")
    def first_call():
        # Each client calls as soon as its own endpoints have matched the node's: its request can
        # reach the node before the node has matched the client's writer, and the reply can be
        # ready before the node has matched the client's response reader.
        waits = []
        for k in range(100):
            c = node.create_client(GetDesign if k % 2 else Reassemble, "/reassembly/get_design" if k % 2 else "/reassembly/reassemble")
            try:
                h.wait_service(c)
                t0 = time.time()
                # 2 s: well beyond a round trip (milliseconds), below the 3 s heartbeat period of
                # Fast DDS's writer, after which a request the node had dropped would be repaired.
                r = h.call(c, GetDesign.Request() if k % 2 else Reassemble.Request(dry_run=True), timeout=2.0)
                waits.append(time.time() - t0)
                assert k % 2 or r.success, r.message
            finally:
                node.destroy_client(c)
        print(f"       first calls answered in {min(waits) * 1e3:.1f} to {max(waits) * 1e3:.1f} ms", flush=True)

    @check("paper's change over DDS matches Table 2 column 4")
    def paper_change():
        req = Reassemble.Request(changes=[change("S23.s_parent", [0, -10, 0])], free=["q"])
        r = h.call(reassemble, req)
        assert r.success and r.status == Reassemble.Response.STATUS_CONVERGED, r.message
        assert r.residual_norm < 1e-9, r.residual_norm
        q = joint_dict(r.joint_state)
        for name, deg in TABLE2_COL4.items():
            assert abs(math.degrees(q[name]) - deg) < 0.005, (name, math.degrees(q[name]), deg)
        assert abs(math.degrees(q["U12_2"]) - 227.6) < 1e-6
        s23 = [j for j in r.design if j.name == "S23"][0]
        assert (s23.s_parent.x, s23.s_parent.y, s23.s_parent.z) == (0.0, -10.0, 0.0)
        state["after"] = q

    @check("joint_states carries the new configuration")
    def joint_states():
        want = state["after"]
        js = h.latest("/joint_states", JointState, reliable(10), 5.0,
                      cond=lambda m: abs(joint_dict(m).get("R41", 0.0) - want["R41"]) < 1e-12)
        got = joint_dict(js)
        assert set(got) == {"R41", "U12_1", "U12_2", "R43"}, got
        for k, v in want.items():
            assert abs(got[k] - v) < 1e-12, (k, got[k], v)
        assert js.header.stamp.sec > 0

    @check("a late subscriber gets the latched design")
    def latched():
        d = h.latched("/reassembly/design", MechanismDesign)
        s23 = [j for j in d.joints if j.name == "S23"][0]
        assert s23.s_parent.y == -10.0, s23.s_parent
        assert d.residual_norm < 1e-9
        assert [j.name for j in d.joints] == ["R41", "U12", "R43", "S23"]

    @check("~/markers: RViz markers of the held design agree with /tf")
    def markers():
        m = h.latched("/reassembly/markers", MarkerArray)
        kinds = sorted(k.type for k in m.markers)
        assert kinds == [Marker.LINE_LIST, Marker.SPHERE_LIST] + [Marker.TEXT_VIEW_FACING] * 4, kinds
        assert all(k.header.frame_id == "ground" for k in m.markers)
        labels = {k.text: k.pose.position for k in m.markers if k.type == Marker.TEXT_VIEW_FACING}
        spheres = [k for k in m.markers if k.type == Marker.SPHERE_LIST][0].points
        lines = [k for k in m.markers if k.type == Marker.LINE_LIST][0].points
        assert len(spheres) == 4 and len(lines) == 8, (len(spheres), len(lines))
        # S23 sits at s'23 = [0, -10, 0] on the coupler: its pose from /tf, rotated by hand.
        t = {x.child_frame_id: x.transform for x in h.latest("/tf", TFMessage, reliable(100), 5.0).transforms}["coupler"]
        qx, qy, qz, qw = t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w
        v = (0.0, -10.0, 0.0)
        # v' = v + 2 w (q x v) + 2 q x (q x v)
        c1 = (qy * v[2] - qz * v[1], qz * v[0] - qx * v[2], qx * v[1] - qy * v[0])
        c2 = (qy * c1[2] - qz * c1[1], qz * c1[0] - qx * c1[2], qx * c1[1] - qy * c1[0])
        want = [t.translation.x + v[0] + 2 * (qw * c1[0] + c2[0]), t.translation.y + v[1] + 2 * (qw * c1[1] + c2[1]),
                t.translation.z + v[2] + 2 * (qw * c1[2] + c2[2])]
        got = labels["S23"]
        assert max(abs(a - b) for a, b in zip(want, [got.x, got.y, got.z])) < 1e-9, (want, got)
        assert any(abs(p.x - got.x) + abs(p.y - got.y) + abs(p.z - got.z) < 1e-12 for p in spheres)

    @check("NaN and unknown-joint requests are refused, the node keeps serving")
    def refused():
        for req in (
            Reassemble.Request(changes=[change("S23.s_parent", [0, float("nan"), 0])]),
            Reassemble.Request(changes=[change("S99.s_parent", [0, -9, 0])]),
            Reassemble.Request(changes=[change("S23.s_parent", [0, -9])]),
            Reassemble.Request(free=["q", "bogus"]),
        ):
            r = h.call(reassemble, req)
            assert not r.success and r.status == Reassemble.Response.STATUS_INVALID_REQUEST, r.message
            assert "invalid request" in r.message
        r = h.call(reassemble, Reassemble.Request(changes=[change("S23.s_parent", [0, -6, 0])]))
        assert not r.success and r.status == Reassemble.Response.STATUS_NOT_CONVERGED, r.message
        g = h.call(get_design, GetDesign.Request())
        s23 = [j for j in g.design.joints if j.name == "S23"][0]
        assert s23.s_parent.y == -10.0, "held design unchanged"
        assert joint_dict(g.joint_state) == state["after"]

    @check("parameters through rclpy's parameter client")
    def parameters():
        pc = AsyncParameterClient(node, "/reassembly")
        assert pc.wait_for_services(timeout_sec=10.0), "parameter services"
        f = pc.list_parameters()
        assert h.spin_until(f.done, 5.0)
        names = set(f.result().result.names)
        assert {"solver.tolerance", "solver.max_iterations", "publish_rate", "frame_prefix"} <= names, names
        f = pc.get_parameters(["publish_rate"])
        assert h.spin_until(f.done, 5.0)
        assert f.result().values[0].double_value == 5.0, f.result().values
        f = pc.set_parameters([Parameter("publish_rate", Parameter.Type.DOUBLE, 2.0)])
        assert h.spin_until(f.done, 5.0)
        assert f.result().results[0].successful, f.result().results[0].reason
        f = pc.get_parameters(["publish_rate"])
        assert h.spin_until(f.done, 5.0)
        assert f.result().values[0].double_value == 2.0
        f = pc.set_parameters([Parameter("publish_rate", Parameter.Type.DOUBLE, -1.0)])
        assert h.spin_until(f.done, 5.0)
        res = f.result().results[0]
        assert not res.successful and "publish_rate" in res.reason, res
        f = pc.set_parameters([Parameter("solver.max_iterations", Parameter.Type.INTEGER, 0)])
        assert h.spin_until(f.done, 5.0)
        assert not f.result().results[0].successful

    @check("/tf carries every body's pose in the ground frame")
    def tf():
        m = h.latest("/tf", TFMessage, reliable(100), 5.0)
        frames = {t.child_frame_id: t for t in m.transforms}
        assert set(frames) == {"crank", "coupler", "rocker"}, frames.keys()
        assert all(t.header.frame_id == "ground" for t in m.transforms)
        rocker = frames["rocker"].transform.translation
        assert abs(rocker.x + 4) < 1e-12 and abs(rocker.y + 8.5) < 1e-12, rocker

    @check("~/design_change topic answers on ~/result")
    def topic_request():
        box = []
        sub = node.create_subscription(ReassembleResult, "/reassembly/result", box.append, reliable(10))
        pub = node.create_publisher(DesignRequest, "/reassembly/design_change", reliable(10))
        assert h.spin_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 10.0)
        time.sleep(0.5)
        msg = DesignRequest(changes=[change("S23.s_parent", [0, -11, 0])], free=["q"])
        pub.publish(msg)
        assert h.spin_until(lambda: box, 10.0), "no result"
        assert box[0].success, box[0].message
        g = h.call(get_design, GetDesign.Request())
        s23 = [j for j in g.design.joints if j.name == "S23"][0]
        assert s23.s_parent.y == -11.0
        node.destroy_subscription(sub)
        node.destroy_publisher(pub)

    @check("reset returns to the file's design")
    def reset_design():
        r = h.call(reset, Trigger.Request())
        assert r.success, r.message
        g = h.call(get_design, GetDesign.Request())
        s23 = [j for j in g.design.joints if j.name == "S23"][0]
        assert s23.s_parent.y == -12.2
        assert joint_dict(g.joint_state) == joint_dict(state["initial"].joint_state)

    @check("~/analyze: mobility, and a sensitivity that matches differences of dry runs")
    def analysis():
        h.wait_service(analyze)
        a = h.call(analyze, Analyze.Request(sensitivity=["S23.s_parent"]))
        assert a.success, a.message
        assert (a.equations, a.unknowns, a.rank, a.dof, a.redundant) == (3, 4, 3, 1, 0), a
        assert list(a.idle) == ["U12.q[1]"] and a.dof_without_idle == 0, a.idle
        assert not a.mode_changed and a.mode_note == "", a.mode_note
        s = a.sensitivities[0]
        assert s.parameter == "S23.s_parent" and s.columns == 3 and len(s.values) == 12, s
        eps = 1e-5
        pos = []
        for y in (-12.2 + eps, -12.2 - eps):
            r = h.call(reassemble, Reassemble.Request(changes=[change("S23.s_parent", [0, y, 0])], free=["q"], dry_run=True))
            assert r.success, r.message
            pos.append(list(r.joint_state.position))
        for row in range(4):
            fd = (pos[0][row] - pos[1][row]) / (2 * eps)
            assert abs(fd - s.values[row * 3 + 1]) < 1e-5 * (1 + abs(fd)), (s.unknowns[row], fd, s.values[row * 3 + 1])
        bad = h.call(analyze, Analyze.Request(free=["X99.q"]))
        assert not bad.success and bad.message.startswith("refused"), bad.message

    @check("a change that cannot assemble says where and what to change; the suggestion assembles")
    def nearest():
        bad = [change("S23.s_parent", [0, -6, 0])]
        r = h.call(reassemble, Reassemble.Request(changes=bad, free=["q"]))
        assert not r.success and r.status == Reassemble.Response.STATUS_NOT_CONVERGED, r.message
        assert list(r.cut_joints) == ["S23"] and abs(r.cut_residuals[0] - r.residual_norm) < 1e-12, r.cut_residuals
        assert len(r.nearest_feasible) > 0, r.message
        fixed = h.call(reassemble, Reassemble.Request(changes=bad + list(r.nearest_feasible), free=["q"]))
        assert fixed.success, fixed.message
        assert fixed.cut_residuals[0] < 1e-9 and len(fixed.nearest_feasible) == 0
        assert h.call(reset, Trigger.Request()).success

    @check("a request's assembly mode: K starts from and stays in mode K of the held design")
    def modes():
        seen = []
        for k in (1, 2, 3, 4):
            r = h.call(reassemble, Reassemble.Request(changes=[change("S23.s_parent", [0, -11.9, 0])], free=["q"], dry_run=True, mode=k))
            assert r.success and not r.mode_changed, (k, r.message, r.mode_note)
            r41 = joint_dict(r.joint_state)["R41"]
            assert all(abs(r41 - other) > 0.01 for other in seen), (k, r41, seen)
            seen.append(r41)
        r = h.call(reassemble, Reassemble.Request(dry_run=True, mode=5))
        assert not r.success and r.status == Reassemble.Response.STATUS_INVALID_REQUEST, r.message
        assert "mode 5: the start has 4 assembly mode(s)" in r.message, r.message

    @check("remapped namespace and node name on another domain")
    def remapped():
        domain = args.domain + 1 if args.domain < 101 else args.domain - 1
        other = start_node(args.binary, domain, ["-r", "__ns:=/lab", "-r", "__node:=asm", "-p", "frame_prefix:=lab/"])
        procs.append(other)
        with client_on(domain, "remap_client") as h2:
            c = h2.node.create_client(GetDesign, "/lab/asm/get_design")
            h2.wait_service(c)
            r = h2.call(c, GetDesign.Request())
            assert r.design.header.frame_id == "lab/ground", r.design.header.frame_id
            js = h2.latest("/lab/joint_states", JointState, reliable(10), 5.0)
            assert "R41" in js.name
            assert stop_node(other) == 0

    @check("~/drive: a driven joint of the Bennett linkage, passive joints solved on joint_states")
    def drive():
        domain = args.domain + 1 if args.domain < 101 else args.domain - 1
        config = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "config", "bennett.yaml")
        other = start_node(args.binary, domain, ["-r", "__ns:=/b"], node_args=["--config", config])
        procs.append(other)
        with client_on(domain, "drive_client") as h2:
            got = []
            sub = h2.node.create_subscription(JointState, "/b/joint_states", got.append, reliable(10))
            pub = h2.node.create_publisher(JointState, "/b/reassembly/drive", reliable(10))
            assert h2.spin_until(lambda: pub.get_subscription_count() > 0 and got, 20.0), "no joint_states"
            start = joint_dict(got[-1])
            target = start["R1"] + 0.3
            time.sleep(0.5)
            pub.publish(JointState(name=["R1"], position=[target]))
            assert h2.spin_until(lambda: any(abs(joint_dict(m)["R1"] - target) < 1e-12 for m in got), 10.0), "not driven"
            m = [m for m in got if abs(joint_dict(m)["R1"] - target) < 1e-12][-1]
            q = joint_dict(m)
            assert q["R2"] != start["R2"] and q["R3"] != start["R3"], "the passive joints moved"
            h2.node.destroy_subscription(sub)
            assert stop_node(other) == 0

    @check("Cassie (SDFormat): an achilles rod change, and robot_description carries it to a late subscriber")
    def cassie():
        domain = args.domain + 1 if args.domain < 101 else args.domain - 1
        path = os.path.join(args.robots, "cassie_description", "robots", "cassie_simple.sdf")
        joint = "left-achilles-spring-joint"
        # The joint's pose in its child link (the rod), from the file: its origin 1 cm along the rod.
        pose = [float(v) for v in [j for j in ET.parse(path).getroot().iter("joint")
                                   if j.get("name") == joint][0].find("pose").text.split()]
        new = [pose[0] + 0.01, pose[1], pose[2]]
        other = start_node(args.binary, domain, ["-r", "__ns:=/cassie"], node_args=["--config", path])
        procs.append(other)
        with client_on(domain, "cassie_client") as h2:
            c = h2.node.create_client(Reassemble, "/cassie/reassembly/reassemble")
            h2.wait_service(c)
            assert h2.call(c, Reassemble.Request(dry_run=True)).success
            r = h2.call(c, Reassemble.Request(changes=[change(f"{joint}.s_child", new)], free=["q"]))
            assert r.success and r.residual_norm < 1e-9, r.message
            assert "left-knee-op" in r.joint_state.name, r.joint_state.name
            d = h2.latched("/cassie/robot_description", String)
            root = ET.fromstring(d.data)
            assert root.tag == "sdf" and root.find("model").get("name") == "cassie"
            got = [float(v) for v in [j for j in root.iter("joint") if j.get("name") == joint][0].find("pose").text.split()]
            for a, b in zip(got[:3], new):
                assert abs(a - b) < 1e-12, (got, new)
            assert len(list(root.iter("link"))) == len(list(ET.parse(path).getroot().iter("link")))
            assert stop_node(other) == 0

    @check("latched topics hand a late subscriber the latest sample only: after 1, 3 and 1 000 changes, "
           "at depth 1 and 10, beside a best-effort subscriber, and to a subscriber that comes back")
    def latest_only():
        domain = args.domain + 1 if args.domain < 101 else args.domain - 1
        other = start_node(args.binary, domain, ["-r", "__ns:=/l"], quiet=True)
        procs.append(other)
        with client_on(domain, "latched_client") as h2:
            c = h2.node.create_client(Reassemble, "/l/reassembly/reassemble")
            h2.wait_service(c)
            assert h2.call(c, Reassemble.Request(dry_run=True)).success

            def set_y(y):
                r = h2.call(c, Reassemble.Request(changes=[change("S23.s_parent", [0, y, 0])], free=["q"]))
                assert r.success, (y, r.message)

            def late(y, depths=(1, 10)):
                for depth in depths:
                    d = h2.latched("/l/reassembly/design", MechanismDesign, depth=depth)
                    s23 = [j for j in d.joints if j.name == "S23"][0]
                    assert s23.s_parent.y == y, (depth, s23.s_parent.y, y)
                    h2.latched("/l/reassembly/markers", MarkerArray, depth=depth)

            set_y(-11.0)
            late(-11.0)
            best_effort = []
            be = h2.node.create_subscription(
                MechanismDesign, "/l/reassembly/design",
                best_effort.append, QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, depth=1))
            for y in (-10.5, -10.0):
                set_y(y)
            late(-10.0)
            y = -10.0
            for i in range(1000):
                y = -10.0 - 0.001 * (i + 1)
                set_y(y)
            late(y)
            assert best_effort, "the best-effort subscriber received designs"
            h2.node.destroy_subscription(be)
            # A subscriber that leaves and comes back after another change.
            h2.latched("/l/reassembly/design", MechanismDesign, depth=10)
            set_y(-10.5)
            late(-10.5, depths=(10,))
            assert stop_node(other) == 0

    @check("read_only and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: a client on this host is served "
           "dry runs and reads, every change is refused, read_only cannot be turned off")
    def read_only():
        domain = args.domain + 1 if args.domain < 101 else args.domain - 1
        other = start_node(args.binary, domain, ["-r", "__ns:=/ro", "-p", "read_only:=true"],
                           env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
        procs.append(other)
        with client_on(domain, "read_only_client") as h2:
            c = h2.node.create_client(Reassemble, "/ro/reassembly/reassemble")
            g = h2.node.create_client(GetDesign, "/ro/reassembly/get_design")
            rs = h2.node.create_client(Trigger, "/ro/reassembly/reset")
            for x in (c, g, rs):
                h2.wait_service(x)
            req = Reassemble.Request(changes=[change("S23.s_parent", [0, -10, 0])], free=["q"], dry_run=True)
            r = h2.call(c, req)
            assert r.success, r.message
            assert abs(math.degrees(joint_dict(r.joint_state)["R41"]) - TABLE2_COL4["R41"]) < 0.005
            req.dry_run = False
            r = h2.call(c, req)
            assert not r.success and r.status == Reassemble.Response.STATUS_INVALID_REQUEST, r.message
            assert "read-only" in r.message, r.message
            t = h2.call(rs, Trigger.Request())
            assert not t.success and "read-only" in t.message, t.message
            pc = AsyncParameterClient(h2.node, "/ro/reassembly")
            assert pc.wait_for_services(timeout_sec=10.0), "parameter services"
            f = pc.set_parameters([Parameter("read_only", Parameter.Type.BOOL, False)])
            assert h2.spin_until(f.done, 5.0)
            res = f.result().results[0]
            assert not res.successful and "read_only" in res.reason, res
            r = h2.call(c, req)
            assert not r.success and "read-only" in r.message, "still read-only"
            d = h2.call(g, GetDesign.Request())
            assert [j for j in d.design.joints if j.name == "S23"][0].s_parent.y == -12.2, "unchanged"
            assert stop_node(other) == 0

    @check("joint_states_in: Bennett's R1 at 500 Hz for 5 s, every output complete, stamped as its input, "
           "closed to 1e-9 by an independent check, velocities as differences, while ~/reassemble is served")
    def completion():
        domain = args.domain + 1 if args.domain < 101 else args.domain - 1
        config = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "config", "bennett.yaml")
        other = start_node(args.binary, domain, ["-r", "__ns:=/c", "-p", "publish_rate:=0.0", "-p", "publish_tf:=false",
                                                 "-p", "joint_states_in.qos:=reliable", "-p", "actuated:=[R1]"],
                           node_args=["--config", config], quiet=True)
        procs.append(other)
        with client_on(domain, "completion_client") as h2:
            h2.ns = "/c"
            tfs, diags = [], []
            h2.node.create_subscription(TFMessage, "/tf", tfs.append, reliable(100))
            h2.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, reliable(10))
            c = h2.node.create_client(Reassemble, "/c/reassembly/reassemble")
            h2.wait_service(c)
            topology = yaml_topology(config)
            design, q = checked_design(h2, topology, "R2")
            q0, amp, w = q["R1"][0], 0.5, 2 * math.pi
            elapsed, worst = stream(h2, design, topology, ["R1"],
                                    lambda t: ([q0 + amp * math.sin(w * t)], [amp * w * math.cos(w * t)]), reassemble=c)
            assert not tfs, f"{len(tfs)} /tf messages with publish_tf false"
            want = lambda d: {kv.key: kv.value for kv in d.status[0].values}.get("completed") == "2500"
            assert h2.spin_until(lambda: any(want(d) for d in diags), 5.0), "no /diagnostics counting every input"
            values = {kv.key: kv.value for kv in [d for d in diags if want(d)][-1].status[0].values}
            assert values["failed"] == "0" and values["degrees of freedom"] == "1", values
            print(f"       2500 inputs in {elapsed:.2f} s, every one completed, loops closed to {worst:.1e}", flush=True)
            assert stop_node(other) == 0

    @check("joint_states_in: Cassie's knees (SDFormat) at 500 Hz for 5 s, every loop closed to 1e-9 by an "
           "independent check over the file's topology")
    def cassie_completion():
        domain = args.domain + 1 if args.domain < 101 else args.domain - 1
        path = os.path.join(args.robots, "cassie_description", "robots", "cassie_simple.sdf")
        # Per leg, the knee motor and the shin spring are measured; the tarsus, the heel spring and
        # the achilles rod's angle close the rod's loop.
        actuated = [f"{side}-{j}" for side in ("left", "right") for j in ("knee-op", "knee-shin-joint")]
        other = start_node(args.binary, domain, ["-r", "__ns:=/k", "-p", "publish_rate:=0.0",
                                                 "-p", "joint_states_in.qos:=reliable", "-p", f"actuated:=[{', '.join(actuated)}]"],
                           node_args=["--config", path], quiet=True)
        procs.append(other)
        with client_on(domain, "cassie_completion_client") as h2:
            h2.ns = "/k"
            topology = sdf_topology(path)
            design, _ = checked_design(h2, topology, "left-knee-op")
            w = 2 * math.pi

            def trajectory(t):
                left, right = -0.25 + 0.25 * math.cos(w * t), -0.25 + 0.25 * math.cos(w * t + 1.0)
                dl, dr = -0.25 * w * math.sin(w * t), -0.25 * w * math.sin(w * t + 1.0)
                shin, dshin = 0.01 * math.sin(w * t), 0.01 * w * math.cos(w * t)
                return [left, shin, right, -shin], [dl, dshin, dr, -dshin]
            elapsed, worst = stream(h2, design, topology, actuated, trajectory)
            print(f"       2500 inputs in {elapsed:.2f} s, every one completed, loops closed to {worst:.1e}", flush=True)
            assert stop_node(other) == 0

    @check("use_sim_time: stamps from /clock")
    def sim_time():
        domain = args.domain + 1 if args.domain < 101 else args.domain - 1
        other = start_node(args.binary, domain, ["-r", "__ns:=/s", "-p", "use_sim_time:=true", "-p", "publish_rate:=20.0"], quiet=True)
        procs.append(other)
        with client_on(domain, "clock_client") as h2:
            clock = h2.node.create_publisher(Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
            got = []
            h2.node.create_subscription(JointState, "/s/joint_states", got.append, reliable(10))
            end = time.time() + 20.0
            while time.time() < end and not any(m.header.stamp.sec == 12345 for m in got):
                clock.publish(Clock(clock=Time(sec=12345, nanosec=500)))
                h2.spin_until(lambda: False, 0.05)
            stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in got}
            assert (12345, 500) in stamps, f"joint_states stamps {sorted(stamps)[:5]}"
            wall = [s for s in stamps if s[0] > 1_000_000]
            assert not wall, f"wall-clock stamps with use_sim_time: {wall[:3]}"
            assert stop_node(other) == 0

    @check("SIGINT stops the node cleanly")
    def shutdown():
        assert stop_node(proc) == 0, proc.returncode

    return run_checks((discovered, first_call, paper_change, joint_states, latched, markers, refused, parameters, tf, topic_request,
                       reset_design, analysis, nearest, modes, remapped, drive, cassie, latest_only, read_only, completion,
                       cassie_completion, sim_time, shutdown), procs, node)


if __name__ == "__main__":
    sys.exit(main())
