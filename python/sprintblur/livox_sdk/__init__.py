"""The Livox SDK (v1) protocol spoken by the Tele-15, Horizon, Mid-40/70 and Avia, without the
SDK: command frames with their CRC16 / CRC32, discovery broadcasts, handshake, heartbeat,
start / stop sampling, and the data packets (18-byte header, point data types 0-8 decoded by
``sprintblur.io.livox_points``)."""
from .protocol import (BROADCAST_PORT, SENSOR_COMMAND_PORT, CMD, ACK, MSG, Command, DataPacket, crc16, crc32,
                       build_frame, parse_frame, handshake_request, handshake_payload, heartbeat_request,
                       heartbeat_ack, sampling_request, broadcast_message, parse_broadcast, parse_data_packet,
                       build_data_packet, packet_period_ns)

__all__ = ["BROADCAST_PORT", "SENSOR_COMMAND_PORT", "CMD", "ACK", "MSG", "Command", "DataPacket", "crc16", "crc32",
           "build_frame", "parse_frame", "handshake_request", "handshake_payload", "heartbeat_request",
           "heartbeat_ack", "sampling_request", "broadcast_message", "parse_broadcast", "parse_data_packet",
           "build_data_packet", "packet_period_ns"]
