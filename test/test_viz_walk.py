"""What a viewer gets of a walk: a short recorded ``ldog_walk --foxglove`` watched over WebSocket.

One walk (module fixture). While it runs, a plain WebSocket client speaks the Foxglove protocol
to the bridge and counts the message-data frames of /tf and /robot_description. Afterwards the
bag is read with the independent ``mcap`` / ``mcap_ros2`` readers: /tf composed with /tf_static
puts every foot where pinocchio's forward kinematics of the recorded RobotState (the same stamp)
puts it; /robot_description holds the URDF and is transient-local in ``metadata.yaml``.
"""

from __future__ import annotations

import asyncio
import json
import signal
import socket
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import ros_util
import yaml
from tf_util import compose

from ldog_tools.bringup.foxglove_bridge import NODE_NAME
from ldog_tools.bringup.walk import BAG_DIR
from msg_defs import contract
from msg_defs.resources import node_parameters, urdf_path

pytestmark = [pytest.mark.ros, pytest.mark.slow]
T = contract.TOPICS
WALK_LIMIT = 60.0
"""Sim seconds the walk may run: the test stops it (SIGINT) once both viewers have what they wait for.
The walk runs in real time, as a robot a viewer watches does: in lockstep a fast host walked the
whole flat course (50 s of sim time) in 9 s of wall time, before the second viewer had joined."""
TF_FRAMES_WANTED = 100
"""/tf frames the first viewer waits for (2 s of sim time at 50 Hz)."""
WALK_TIMEOUT = 120.0
"""Wall s for the walk to stop after SIGINT (its processes' grace periods included)."""
WS_TIMEOUT = 120.0
"""Wall s for the bridge to accept the client and for the frames to arrive."""
RECV_TIMEOUT = 5.0
CONNECT_RETRY = 0.2
"""s between attempts to connect while the walk starts the bridge."""
SUBPROTOCOL = "foxglove.sdk.v1"
"""What the foxglove-sdk server speaks (its test suite connects with it)."""
STATUS_ERROR = 2
"""Foxglove status level of an error (0 info, 1 warning)."""
MAX_RESUBSCRIBES = 3
"""Times a viewer subscribes again after the server reported an error for its subscription."""
MESSAGE_DATA_OPCODE = 0x01
TIME_OPCODE = 0x02
MESSAGE_DATA_HEADER = struct.Struct("<BIQ")
"""Foxglove binary message data: opcode, subscription id, log time (ns)."""
FOOT_TOLERANCE = 1e-3
"""m: the feet from /tf against forward kinematics of the recorded state."""
TF_PERIOD = node_parameters("sim", "ldog_sim")["tf_period"]
STAMP_TOLERANCE_NS = 1000
"""Stamps are rounded sim times: consecutive /tf stamps differ by tf_period to within this."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _watch(port: int, walk: subprocess.Popen, wanted: dict[str, int]) -> dict:
    """Connect (retrying while the walk starts), subscribe to the topics of ``wanted`` (again if the
    server reports an error for the subscription), count their message-data frames until each has
    its wanted number (or the walk ends, or the deadline)."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    deadline = time.monotonic() + WS_TIMEOUT
    while True:
        try:
            ws = await connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=RECV_TIMEOUT)
            break
        except OSError:
            if time.monotonic() > deadline or walk.poll() is not None:
                raise
            await asyncio.sleep(CONNECT_RETRY)
    seen = {"subprotocol": ws.subprotocol, "ops": [], "frames": {}, "payloads": {}, "binary_opcodes": set(),
            "errors": []}
    channels: dict[str, dict] = {}
    subscriptions: dict[int, str] = {}
    """Every subscription id sent, with its topic; a frame counts only under its topic's ``latest`` id, so a
    topic subscribed again is never counted twice."""
    latest: dict[str, int] = {}

    async def subscribe(topics) -> None:
        """Subscribe to ``topics`` under fresh subscription ids (the server drops a subscription it reports
        an error for, and a client asks again)."""
        first = max(subscriptions, default=0) + 1
        new = dict(enumerate(topics, start=first))
        subscriptions.update(new)
        latest.update({t: sid for sid, t in new.items()})
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sid, "channelId": channels[t]["id"]} for sid, t in new.items()]}))
    async with ws:
        while time.monotonic() < deadline:
            try:
                msg = await asyncio.wait_for(ws.recv(), RECV_TIMEOUT)
            except TimeoutError:
                if walk.poll() is not None:
                    break
                continue
            except ConnectionClosed:
                break
            if isinstance(msg, str):
                op = json.loads(msg)
                seen["ops"].append(op["op"])
                if op["op"] == "advertise":
                    channels.update({c["topic"]: c for c in op["channels"]})
                    seen["channels"] = {t: (c["encoding"], c["schemaName"], c.get("schemaEncoding"))
                                        for t, c in channels.items()}
                    if all(t in channels for t in wanted) and not seen["frames"]:
                        seen["frames"] = {t: 0 for t in wanted}
                        await subscribe(wanted)
                elif op["op"] == "status" and op.get("level") == STATUS_ERROR and seen["frames"]:
                    seen["errors"].append(op.get("message"))
                    print(f"bridge status error: {op.get('message')}; subscribing again")
                    missing = [t for t in wanted if not seen["frames"][t]]  # no frame has come for these yet
                    if missing and len(seen["errors"]) <= MAX_RESUBSCRIBES:
                        await subscribe(missing)
                continue
            if msg[0] != MESSAGE_DATA_OPCODE:
                seen["binary_opcodes"].add(msg[0])  # e.g. the server's time (the sim clock)
                continue
            _, sid, _log_time = MESSAGE_DATA_HEADER.unpack_from(msg)
            if sid in subscriptions and latest[subscriptions[sid]] == sid:
                topic = subscriptions[sid]
                seen["frames"][topic] += 1
                seen["payloads"][topic] = msg[MESSAGE_DATA_HEADER.size:]
            if seen["frames"] and all(seen["frames"][t] >= n for t, n in wanted.items()):
                break
    return seen


@pytest.fixture(scope="module")
def viewed_walk(tmp_path_factory):
    out = tmp_path_factory.mktemp("viz") / "run"
    port, domain = _free_port(), ros_util.fresh_domain_id()
    log = open(out.parent / "walk.log", "w")
    walk = subprocess.Popen([str(ros_util.VENV_BIN / "ldog_walk"), "--course", "flat", "--duration",
                             str(WALK_LIMIT), "--mode", "realtime", "--no-report", "--foxglove", str(port),
                             "--domain-id", str(domain), "--out", str(out)],
                            env=ros_util.ros_env(domain), stdout=log, stderr=subprocess.STDOUT)
    try:
        seen = asyncio.run(_watch(port, walk, {T.tf: TF_FRAMES_WANTED, T.robot_description: 1}))
        # a second viewer joins while the walk goes on, long after the latched topics were published
        late = asyncio.run(_watch(port, walk, {T.robot_description: 1, T.tf_static: 1, T.terrain_markers: 1}))
        walk.send_signal(signal.SIGINT)  # ends the walk as Ctrl-C does: every process stops, the bag is closed
        code = walk.wait(timeout=WALK_TIMEOUT)
    finally:
        if walk.poll() is None:
            walk.kill()
        log.close()
    return out, (seen, late), code, (out.parent / "walk.log").read_text()


def test_foxglove_client_gets_tf_and_the_latched_robot_description_live(viewed_walk):
    from rclpy.serialization import deserialize_message
    from tf2_msgs.msg import TFMessage

    _, (seen, late), _, log = viewed_walk
    assert seen["subprotocol"] == SUBPROTOCOL
    assert seen["ops"][0] == "serverInfo" and "advertise" in seen["ops"]
    assert seen["channels"][T.tf] == ("cdr", contract.TOPIC_TYPES[T.tf], "ros2msg")
    assert seen["frames"][T.tf] >= TF_FRAMES_WANTED, log[-3000:]
    assert TIME_OPCODE in seen["binary_opcodes"], "the server sends the sim clock"
    assert seen["frames"][T.robot_description] >= 1
    assert late["frames"] == {T.robot_description: 1, T.tf_static: 1, T.terrain_markers: 1}, \
        "a viewer that joins mid-walk gets the latched topics"
    assert b"<robot" in late["payloads"][T.robot_description]
    tf = deserialize_message(seen["payloads"][T.tf], TFMessage)
    assert tf.transforms[0].child_frame_id == contract.BASE_LINK


def test_the_bridge_ran_without_errors_and_stopped_cleanly_on_sigint(viewed_walk):
    out, _, _, _ = viewed_walk
    log = (out / "logs" / "foxglove.log").read_text()
    assert "Callback failed" not in log and "Traceback" not in log, log[-3000:]
    assert f"{NODE_NAME}: stopped after" in log, log[-3000:]


def _bag_messages(bag: Path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = sorted(bag.glob("*.mcap"))
    out: dict[str, list] = {}
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = [T.tf, T.tf_static, T.robot_state, T.robot_description]
        for _schema, channel, _message, decoded in reader.iter_decoded_messages(topics=topics):
            out.setdefault(channel.topic, []).append(decoded)
    return out


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_recorded_tf_puts_the_feet_where_forward_kinematics_of_the_recorded_state_does(viewed_walk, robot):
    out, _, _, log = viewed_walk
    assert (out / BAG_DIR / "metadata.yaml").is_file(), log[-3000:]
    msgs = _bag_messages(out / BAG_DIR)
    states = {_ns(s.header.stamp): np.asarray(s.q) for s in msgs[T.robot_state]}
    static = msgs[T.tf_static][-1].transforms
    data = robot.model.createData()
    stamps = sorted({_ns(m.transforms[0].header.stamp) for m in msgs[T.tf]})
    gaps = np.diff(stamps)
    assert np.all(np.abs(gaps - round(TF_PERIOD * 1e9)) <= STAMP_TOLERANCE_NS), f"one /tf every {TF_PERIOD} s"
    t_last = max(states) / 1e9
    assert len(stamps) >= int(t_last / TF_PERIOD), (len(stamps), t_last)
    assert t_last >= (TF_FRAMES_WANTED - 1) * TF_PERIOD - 1e-9  # the frames seen live: stamps 0 .. (N-1) periods
    assert len(msgs[T.tf]) == len(stamps), "each stamp once"
    checked = 0
    for m in msgs[T.tf]:
        q = states.get(_ns(m.transforms[0].header.stamp))
        if q is None:
            continue
        frames = compose(contract.WORLD_FRAME, [*m.transforms, *static])
        pin.framesForwardKinematics(robot.model, data, q)
        for foot, fid in zip(contract.FOOT_FRAMES, robot.foot_frames, strict=True):
            np.testing.assert_allclose(frames[foot][0], data.oMf[fid].translation, atol=FOOT_TOLERANCE, err_msg=foot)
        checked += 1
    assert checked >= len(stamps) - 1, f"{checked} of {len(stamps)} /tf stamps have a recorded state"


def test_robot_description_is_the_urdf_and_latched_in_the_bag(viewed_walk):
    out, _, _, _ = viewed_walk
    msgs = _bag_messages(out / BAG_DIR)
    assert msgs[T.robot_description][-1].data == urdf_path().read_text()
    meta = yaml.safe_load((out / BAG_DIR / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in meta["topics_with_message_count"]}
    for topic in (T.robot_description, T.tf_static, T.terrain_markers, T.obstacle_markers):
        assert [q["durability"] for q in topics[topic]["offered_qos_profiles"]] == ["transient_local"], topic
    assert topics[T.tf]["offered_qos_profiles"][0]["durability"] == "volatile"
