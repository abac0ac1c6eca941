"""A ROS 2 node on a Zenoh session, as rmw_zenoh makes one (swarm.protocol.ros2 has the
format): its liveliness tokens, publishers that attach (seq, timestamp, GID) to every
sample, and subscriptions that check what comes in and count what they drop.

Subscriptions listen on the topic's key with any type hash, so a publisher of another
version of a message type is heard, refused and counted (`wrong_hash`) rather than never
seen. Callbacks run on Zenoh's threads: keep them short (decode, store, return).
"""
from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from typing import Any

from swarm.protocol import ros2
from swarm.protocol.codec import DropCounter
from swarm.transport.zenoh import declare_token, publisher


class RosPublisher:
    def __init__(self, node: RosNode, topic: str, msgtype: str, entity: int,
                 domain: int) -> None:
        self.key = ros2.topic_key(domain, topic, msgtype)
        token = ros2.endpoint_token(domain, node.zid, node.node_id, entity, "MP",
                                    node.namespace, node.name, topic, msgtype)
        self.gid = ros2.gid_of(token)
        self._token = declare_token(node.session, token)
        self._pub = publisher(node.session, self.key)
        self._seq = 0
        self._lock = threading.Lock()

    def publish(self, cdr: bytes, stamp_ns: int | None = None) -> None:
        """Put CDR bytes with the next attachment (timestamp: now, unless given)."""
        with self._lock:
            self._seq += 1
            seq = self._seq
        att = ros2.Attachment(seq, time.time_ns() if stamp_ns is None else stamp_ns, self.gid)
        self._pub.put(cdr, attachment=att.encode())

    def close(self) -> None:
        self._pub.undeclare()
        self._token.undeclare()


class RosNode:
    """One ROS 2 node (`name` in `namespace`, ROS domain `domain`) on a Zenoh session.
    A publisher or subscription may name another domain (robots of several domains): the
    node is then announced in that domain too."""

    def __init__(self, session: Any, name: str, domain: int = 0, namespace: str = "",
                 node_id: int = 0) -> None:
        self.session, self.name, self.domain = session, name, int(domain)
        self.namespace, self.node_id = namespace, node_id
        self.zid = str(session.info.zid())
        self.drops = DropCounter()  # what the subscriptions refused, by reason
        self._drop_lock = threading.Lock()  # subscriptions call back on several threads
        self._entities = node_id
        self._handles: list[Any] = []
        self._domains: set[int] = set()
        self._announce(self.domain)

    def _announce(self, domain: int) -> int:
        if domain not in self._domains:
            self._domains.add(domain)
            self._handles.append(declare_token(self.session, ros2.node_token(
                domain, self.zid, self.node_id, self.namespace, self.name)))
        return domain

    def _entity(self) -> int:
        self._entities += 1
        return self._entities

    def publisher(self, topic: str, msgtype: str, domain: int | None = None) -> RosPublisher:
        dom = self._announce(self.domain if domain is None else int(domain))
        pub = RosPublisher(self, topic, msgtype, self._entity(), dom)
        self._handles.append(pub)
        return pub

    def subscribe(self, topic: str, msgtype: str,
                  on_sample: Callable[[bytes, ros2.Attachment], None],
                  domain: int | None = None) -> None:
        """Call on_sample(cdr, attachment) for each sample of `topic` with the right type
        hash and a well-formed attachment; count the others as drops. on_sample may raise
        RosInputError (bad CDR, NaN): that sample is counted too."""
        want = ros2.type_hash(msgtype)
        dom = self._announce(self.domain if domain is None else int(domain))
        key = ros2.topic_key_any_hash(dom, topic, msgtype)
        token = ros2.endpoint_token(dom, self.zid, self.node_id, self._entity(), "MS",
                                    self.namespace, self.name, topic, msgtype)

        def heard(sample: Any) -> None:
            if ros2.hash_of_key(str(sample.key_expr)) != want:
                self.drop("wrong_hash")
                return
            att = sample.attachment
            try:
                attachment = ros2.Attachment.decode(None if att is None else att.to_bytes())
                on_sample(sample.payload.to_bytes(), attachment)
            except ros2.RosInputError as err:
                self.drop(_reason(str(err)))

        self._handles.append(declare_token(self.session, token))
        self._handles.append(self.session.declare_subscriber(key, heard))

    def drop(self, reason: str) -> None:
        with self._drop_lock:
            self.drops.add(reason)

    def close(self) -> None:
        for h in reversed(self._handles):
            # a closed session has undeclared them already (zenoh raises then)
            with contextlib.suppress(Exception):
                (h.close if isinstance(h, RosPublisher) else h.undeclare)()
        self._handles.clear()


def _reason(message: str) -> str:
    """A drop counter's name for a RosInputError message."""
    for prefix, name in (("no attachment", "no_attachment"), ("attachment", "bad_attachment"),
                         ("bad CDR", "bad_cdr"), ("non-finite", "non_finite"),
                         ("zero quaternion", "bad_quaternion")):
        if message.startswith(prefix):
            return name
    return "bad_ros_input"
