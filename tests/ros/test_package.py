"""The repository as a ROS 2 package, built as a user builds it: its files in a colcon
workspace's src/, `colcon build` with colcon-cargo, colcon-ros-cargo and cargo-ament-build (PyPI
wheels, in the suite's venv), then the installed binary found the way `ros2 run` finds it (the
ament index) and run: the CLI, and the node with the installed model and parameters file,
answering an rclpy client over DDS.

The launch file is checked without ROS 2's launch: no launch or launch_ros wheel for Jazzy is on
PyPI. It must compile, define generate_launch_description, and name only files the package
installs.

Ends with 'N passed, N failed'.

    python test_package.py --repo DIR --work DIR --domain ID
"""

import argparse
import ast
import os
import shutil
import subprocess
import sys

import rclpy
from rclpy.parameter_client import AsyncParameterClient

from harness import check, client_on, run_checks, stop_node

from reassembly_interfaces.srv import GetDesign


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repo", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--domain", type=int, required=True)
    args = ap.parse_args()
    ws = os.path.abspath(args.work)
    src = os.path.join(ws, "src", "reassembly")
    install = os.path.join(ws, "install")
    venv = os.path.dirname(os.path.dirname(sys.executable))
    env = dict(os.environ, AMENT_PREFIX_PATH=venv, CMAKE_PREFIX_PATH=venv,
               PATH=f"{os.path.join(venv, 'bin')}:{os.environ['PATH']}")
    procs = []
    rclpy.init()
    node = rclpy.create_node("reassembly_package_client")
    state = {}

    @check("colcon lists both packages, the interfaces first")
    def listed():
        # The repository's files as a clone has them (tracked and new, not ignored ones).
        files = subprocess.run(["git", "-C", args.repo, "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                               check=True, capture_output=True).stdout.decode().split("\0")
        shutil.rmtree(src, ignore_errors=True)
        for f in filter(None, files):
            if os.path.isfile(os.path.join(args.repo, f)):
                os.makedirs(os.path.dirname(os.path.join(src, f)), exist_ok=True)
                shutil.copy2(os.path.join(args.repo, f), os.path.join(src, f))
        out = subprocess.run(["colcon", "list", "--topological-order", "--names-only", "--base-paths", "src"],
                             cwd=ws, env=env, check=True, capture_output=True, text=True).stdout.split()
        assert out == ["reassembly_interfaces", "reassembly"], out

    @check("colcon build installs the binary to lib/reassembly/, launch/ and config/ to share/reassembly/")
    def built():
        r = subprocess.run(["colcon", "build", "--base-paths", "src", "--event-handlers", "console_direct-"],
                           cwd=ws, env=env, capture_output=True, text=True)
        assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
        share = os.path.join(install, "reassembly", "share", "reassembly")
        for f in ("launch/reassembly.launch.py", "config/reassembly.params.yaml", "config/bennett.yaml", "package.xml"):
            assert os.path.isfile(os.path.join(share, f)), f
        assert os.path.isfile(os.path.join(install, "reassembly", "share", "ament_index", "resource_index", "packages", "reassembly"))
        state["share"] = share

    @check("the binary as `ros2 run reassembly reassembly` finds it runs the CLI")
    def ros2_run():
        prefixes = [os.path.join(install, p) for p in ("reassembly", "reassembly_interfaces")] + [venv]
        code = "from ament_index_python.packages import get_package_prefix as p; print(p('reassembly'))"
        prefix = subprocess.run([sys.executable, "-c", code], env=dict(env, AMENT_PREFIX_PATH=":".join(prefixes)),
                                check=True, capture_output=True, text=True).stdout.strip()
        binary = os.path.join(prefix, "lib", "reassembly", "reassembly")
        assert os.access(binary, os.X_OK), binary
        out = subprocess.run([binary, "paper"], check=True, capture_output=True, text=True).stdout
        assert "Table 2" in out, out[:500]
        state["binary"] = binary

    @check("the installed node with the installed model and parameters file answers over DDS")
    def installed_node():
        share = state["share"]
        envn = dict(os.environ, ROS_DOMAIN_ID=str(args.domain), RUST_LOG="warn")
        proc = subprocess.Popen([state["binary"], "node", "--config", os.path.join(share, "config", "bennett.yaml"),
                                 "--ros-args", "--params-file", os.path.join(share, "config", "reassembly.params.yaml")],
                                env=envn, stdin=subprocess.DEVNULL)
        procs.append(proc)
        with client_on(args.domain, "package_client") as h:
            g = h.node.create_client(GetDesign, "/reassembly/get_design")
            h.wait_service(g)
            r = h.call(g, GetDesign.Request())
            assert r.design.mechanism == "bennett", r.design.mechanism
            pc = AsyncParameterClient(h.node, "/reassembly")
            assert pc.wait_for_services(timeout_sec=10.0)
            future = pc.get_parameters(["publish_tf", "joint_states_in.qos", "solver.tolerance"])
            assert h.spin_until(future.done, 10.0)
            values = [v for v in future.result().values]
            assert (values[0].bool_value, values[1].string_value, values[2].double_value) == (True, "sensor_data", 1e-10), values
        assert stop_node(proc) == 0

    @check("the launch file compiles, defines generate_launch_description and names installed files only")
    def launch_file():
        path = os.path.join(state["share"], "launch", "reassembly.launch.py")
        tree = ast.parse(open(path).read(), path)
        compile(tree, path, "exec")
        functions = [f.name for f in tree.body if isinstance(f, ast.FunctionDef)]
        assert "generate_launch_description" in functions, functions
        # Every path joined onto the package's share folder exists there.
        joined = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "PathJoinSubstitution"]
        assert joined, "no installed file named"
        for call in joined:
            parts = [e.value for e in call.args[0].elts[1:]]
            assert os.path.isfile(os.path.join(state["share"], *parts)), parts
        strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
        assert {"reassembly", "node", "--config"} <= strings, strings

    return run_checks((listed, built, ros2_run, installed_node, launch_file), procs, node)


if __name__ == "__main__":
    sys.exit(main())
