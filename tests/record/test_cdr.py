import random

import pytest
from mcap_ros2._dynamic import serialize_dynamic

from hexotica.control import description
from hexotica.control.odometry import BodyTwists
from hexotica.record import codec
from hexotica.record.cdr import encoder
from hexotica.record.schemas import TOPIC, TOPICS, definition
from hexotica.record.urdf import chain
from tests.record.fakes import make_snapshot, make_transaction


def _messages() -> dict[str, list[dict[str, object]]]:
    rng = random.Random(11)
    desc = description.load()
    out: dict[str, list[dict[str, object]]] = {t.name: [] for t in TOPICS}
    out["/robot_description"] = [{"data": "<robot name=\"é\"/>"}, {"data": ""}]
    prev = None
    joints = {j.name: j for j in chain(desc)}
    out["/tf_static"] = [codec.static_transforms(chain(desc), 0.5)]
    twists = BodyTwists()
    for i in range(40):
        s = make_snapshot(rng, i * 0.02 + rng.random(), desc, error_leg=i % 7 or None)
        twists.feed(s.t, s.pose, None if s.sim is None else s.sim.pose)
        for topic, m in codec.snapshot_messages(s, prev, joints if i % 2 else None,
                                                twists=(twists.measured, twists.truth)):
            out[topic].append(m)
        prev = s
        out["/hexotica/transactions"].append(codec.transaction_message(
            make_transaction(rng, i * 0.01)))
    # empty sequences and strings, where alignment is easiest to get wrong
    js = dict(out["/joint_states"][0])
    out["/joint_states"].append({**js, "name": [], "position": [], "velocity": []})
    return out


@pytest.mark.parametrize("topic", [t.name for t in TOPICS])
def test_the_compiled_encoder_writes_the_bytes_of_mcap_ros2s(topic: str) -> None:
    kind = TOPIC[topic].type
    reference = serialize_dynamic(kind, definition(kind))[kind]
    messages = _messages()[topic]
    assert messages
    for m in messages:
        assert encoder(kind)(m) == reference(m)
