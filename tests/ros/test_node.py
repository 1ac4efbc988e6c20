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

from harness import cleanup, client_on, Harness, change, check, joint_dict, reliable, start_node, stop_node, summary

from reassembly_interfaces.msg import DesignChange, DesignRequest, MechanismDesign, ReassembleResult
from reassembly_interfaces.srv import Analyze, GetDesign, Reassemble
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

# Table 2, column 4 of the paper (q only, s'23 -> [0, -10, 0]), degrees.
TABLE2_COL4 = {"R41": 28.9745, "U12_1": 142.6831, "R43": 175.4225}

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
        # First calls after discovery: idempotent ones, retried.
        r = h.call(get_design, GetDesign.Request(), retries=5)
        assert r.design.mechanism == "spatial_fourbar", r.design.mechanism
        dry = h.call(reassemble, Reassemble.Request(dry_run=True), retries=5)
        assert dry.success, dry.message
        state["initial"] = r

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
        r = h.call(reset, Trigger.Request(), retries=3)
        assert r.success, r.message
        g = h.call(get_design, GetDesign.Request())
        s23 = [j for j in g.design.joints if j.name == "S23"][0]
        assert s23.s_parent.y == -12.2
        assert joint_dict(g.joint_state) == joint_dict(state["initial"].joint_state)

    @check("~/analyze: mobility, and a sensitivity that matches differences of dry runs")
    def analysis():
        h.wait_service(analyze)
        a = h.call(analyze, Analyze.Request(sensitivity=["S23.s_parent"]), retries=5)
        assert a.success, a.message
        assert (a.equations, a.unknowns, a.rank, a.dof, a.redundant) == (3, 4, 3, 1, 0), a
        assert list(a.idle) == ["U12.q[1]"] and a.dof_without_idle == 0, a.idle
        assert not a.branch_changed and a.branch_note == "", a.branch_note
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

    @check("remapped namespace and node name on another domain")
    def remapped():
        domain = args.domain + 1 if args.domain < 101 else args.domain - 1
        other = start_node(args.binary, domain, ["-r", "__ns:=/lab", "-r", "__node:=asm", "-p", "frame_prefix:=lab/"])
        procs.append(other)
        with client_on(domain, "remap_client") as h2:
            c = h2.node.create_client(GetDesign, "/lab/asm/get_design")
            h2.wait_service(c)
            r = h2.call(c, GetDesign.Request(), retries=5)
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
            assert h2.call(c, Reassemble.Request(dry_run=True), retries=5).success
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
            assert h2.call(c, Reassemble.Request(dry_run=True), retries=5).success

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
            r = h2.call(c, req, retries=5)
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

    @check("SIGINT stops the node cleanly")
    def shutdown():
        assert stop_node(proc) == 0, proc.returncode

    try:
        for t in (discovered, paper_change, joint_states, latched, markers, refused, parameters, tf,
                  topic_request, reset_design, analysis, nearest, remapped, drive, cassie, latest_only, read_only, shutdown):
            t()
    finally:
        cleanup(procs, node)
    return summary()


if __name__ == "__main__":
    sys.exit(main())
