"""The alignment node's messages as CDR bytes, without rclpy's message objects: the same path
as align-bag's (bag/cdr.py).

- Inputs: raw subscriptions (rclpy hands over the CDR bytes) decoded by ``cdr.decoder``: the
  fast decoders of the input types for little-endian CDR, rclpy's deserialiser otherwise.  The
  intake reads the objects by attribute, as it reads align-bag's.
- Outputs: messages built as bag/cdr.py's objects (:data:`CDR_TYPES`, the convert.py builders'
  ``types``) and published as the bytes of ``cdr.encoder`` (which also encodes rclpy messages).

Measured here, in isolation: rclpy's take of an Imu / Odometry 67 / 116 us against 12 / 14 us
for the raw take and the fast decoder (a loaded machine), a status of 50 key/values built and
published through rclpy twice the bytes path, an epoch's 10 output messages 1.15 -> 0.62 ms;
in the live graph the node's CPU did not change measurably (README, Speed).
"""
from __future__ import annotations

from typing import Any, Callable

from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message

from transfer_alignment.bag import cdr
from transfer_alignment.bag.io import type_string

from .convert import MessageTypes

#: The output message classes the node builds (bag/cdr.py's slotted objects).
CDR_TYPES = MessageTypes(**cdr.MESSAGE_CLASSES)


class _RclpyDeserializer:
    """rclpy's deserialiser of ``kind`` in the shape ``cdr.decoder`` takes for what it does
    not decode itself (a rosbags typestore's ``deserialize_cdr(raw, msgtype)``)."""

    def __init__(self, kind: type):
        self._kind = kind

    def deserialize_cdr(self, raw: bytes, msgtype: str) -> Any:
        return deserialize_message(raw, self._kind)


def decoder(kind: type) -> Callable[[bytes], Any]:
    """CDR bytes of rclpy message class ``kind`` -> a message object: bag/cdr.py's for the
    input types in little-endian CDR, rclpy's otherwise."""
    return cdr.decoder(type_string(kind), _RclpyDeserializer(kind))


def raw_subscription(node: Node, kind: type, topic: str, callback: Callable[[Any], None],
                     qos: QoSProfile):
    """A subscription of ``node`` to ``topic`` (rclpy message class ``kind``) that takes the
    CDR bytes; ``callback`` gets the :func:`decoder` object."""
    decode = decoder(kind)
    return node.create_subscription(kind, topic, lambda raw: callback(decode(raw)), qos,
                                    raw=True)


class WirePublisher:
    """A publisher of ``node`` on ``topic`` (rclpy message class ``kind``): :meth:`publish`
    sends the CDR bytes of a message object (bag/cdr.py's or rclpy's); ``publisher`` is the
    rclpy Publisher."""

    __slots__ = ("publisher", "publish")

    def __init__(self, node: Node, kind: type, topic: str, qos: QoSProfile):
        self.publisher = node.create_publisher(kind, topic, qos)
        publish, encode = self.publisher.publish, cdr.encoder(type_string(kind))
        #: message object -> None: publishes its bytes.
        self.publish: Callable[[Any], None] = lambda msg: publish(encode(msg))
