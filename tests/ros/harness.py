"""Shared by the ROS 2 suites: checks with a closing 'N passed, N failed' line, QoS, a harness
around an rclpy node, and starting and stopping the node binary."""

import contextlib
import os
import signal
import subprocess
import time
import traceback

import rclpy
import rclpy.executors
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from reassembly_interfaces.msg import DesignChange

RESULTS = []
# Every check defined, so that one defined but left out of a suite's run list fails the suite
# instead of passing unseen.
DEFINED = []


def check(name):
    DEFINED.append(name)

    def wrap(fn):
        def run(*a, **k):
            t0 = time.time()
            try:
                fn(*a, **k)
                RESULTS.append((name, None))
                print(f"ok     {name} ({time.time() - t0:.1f} s)", flush=True)
            except Exception as e:  # noqa: BLE001 - a failed check is reported, not raised
                RESULTS.append((name, e))
                print(f"FAILED {name}: {e!r}", flush=True)
                traceback.print_exc()
        return run
    return wrap


def reliable(depth, latched=False):
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
    )


class Harness:
    def __init__(self, node):
        self.node = node

    def spin_until(self, cond, timeout):
        end = time.time() + timeout
        while time.time() < end:
            rclpy.spin_once(self.node, timeout_sec=0.05)
            if cond():
                return True
        return False

    def call(self, client, request, timeout=5.0, retries=1):
        """A service call, tried `retries` times `timeout` seconds each (more than once only
        while a node restarts)."""
        for attempt in range(retries):
            future = client.call_async(request)
            if self.spin_until(future.done, timeout):
                return future.result()
            client.remove_pending_request(future)
        raise TimeoutError(f"no response from {client.srv_name} after {retries} tries")

    def wait_service(self, client, timeout=20.0):
        end = time.time() + timeout
        while time.time() < end:
            if client.wait_for_service(timeout_sec=0.2):
                return
            rclpy.spin_once(self.node, timeout_sec=0.01)
        raise TimeoutError(f"service {client.srv_name} not discovered")

    def latest(self, topic, msg_type, qos, timeout, cond=lambda m: True):
        """The last message on `topic` (that meets `cond`) once one has come."""
        box = []
        sub = self.node.create_subscription(msg_type, topic, lambda m: box.append(m) if cond(m) else None, qos)
        try:
            if not self.spin_until(lambda: box, timeout):
                raise TimeoutError(f"nothing on {topic} in {timeout} s")
            return box[-1]
        finally:
            self.node.destroy_subscription(sub)

    def samples(self, topic, msg_type, qos, timeout, quiet=1.0):
        """Every message a new subscriber to `topic` receives: it waits up to `timeout` for the
        first, then `quiet` seconds for any other (for a latched topic there must be none: a late
        subscriber gets the latest sample only)."""
        box = []
        sub = self.node.create_subscription(msg_type, topic, box.append, qos)
        try:
            if not self.spin_until(lambda: box, timeout):
                raise TimeoutError(f"nothing on {topic} in {timeout} s")
            self.spin_until(lambda: False, quiet)
            return list(box)
        finally:
            self.node.destroy_subscription(sub)

    def latched(self, topic, msg_type, timeout=5.0, depth=1):
        """The one sample a late subscriber to a latched topic receives (an error if it gets more)."""
        got = self.samples(topic, msg_type, reliable(depth, latched=True), timeout)
        assert len(got) == 1, f"a late subscriber (depth {depth}) to {topic} received {len(got)} samples"
        return got[0]


def start_node(binary, domain, extra=(), node_args=(), quiet=False, env=None):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), RUST_LOG="warn" if quiet else "warn,reassembly=info", **(env or {}))
    return subprocess.Popen([binary, "node", *node_args, "--ros-args", *extra], env=env, stdin=subprocess.DEVNULL)


def stop_node(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise AssertionError("the node did not stop on SIGINT within 10 s")
    return proc.returncode


def change(parameter, value):
    return DesignChange(parameter=parameter, value=[float(v) for v in value])


def joint_dict(js):
    return dict(zip(js.name, js.position))



def summary():
    ran = {n for n, _ in RESULTS}
    for name in DEFINED:
        if name not in ran:
            RESULTS.append((name, RuntimeError("defined but not run")))
            print(f"FAILED {name}: defined but not run", flush=True)
    failed = sum(1 for _, e in RESULTS if e is not None)
    passed = len(RESULTS) - failed
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


def spin_executor(ex, cond, timeout):
    end = time.time() + timeout
    while time.time() < end:
        ex.spin_once(timeout_sec=0.05)
        if cond():
            return True
    return False


def run_checks(checks, procs, node):
    """Runs the checks in order, then kills any node process left and shuts rclpy down; the
    closing line and the exit status. A node a check started and left running (it failed before
    stopping it) is killed when the check ends: it would otherwise go on publishing on the domain
    the next check uses (its /tf, say) and fail that check too."""
    try:
        for c in checks:
            started = len(procs)
            c()
            for p in procs[started:]:
                if p.poll() is None:
                    p.kill()
                    p.wait()
    finally:
        cleanup(procs, node)
    return summary()


def cleanup(procs, node):
    """Kills any node process still running and shuts rclpy down."""
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()
    node.destroy_node()
    rclpy.shutdown()


@contextlib.contextmanager
def client_on(domain, name):
    """An rclpy node of its own on another domain, with a Harness spinning its own executor."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(name, context=ctx)
    try:
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        h = Harness(node)
        h.spin_until = lambda cond, timeout: spin_executor(ex, cond, timeout)
        h.spin_once = lambda timeout: ex.spin_once(timeout_sec=timeout)
        yield h
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
