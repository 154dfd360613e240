# The host link's own messages (host <-> master over TCP; docs/host-link.md): ids, formats and ACK results, apart
# from common.messages so that the slave, which never sees them, carries none of them in its RAM. The frame tables
# (messages.SIZES, messages.SCHEMAS) already hold their sizes and schema bytes.
import struct

from common import frame

HELLO = 0x02
POSE = 0x21
HOST_STATS = 0x33
STOP = 0x42
STREAM = 0x43
GOTO = 0x50
PATH_BEGIN = 0x51
PATH_POINTS = 0x52
PATH_GO = 0x53
CURVE = 0x54

FORMATS = {
    HELLO: "<IIBBB",
    POSE: "<IiihhhhhhhBBBBB",
    HOST_STATS: "<HHHHHHHHBB",
    STOP: "<B",
    STREAM: "<B",
    GOTO: "<iihB",
    PATH_BEGIN: "<HB",
    PATH_POINTS: "<HBiiiiii",
    PATH_GO: "<HH",
    CURVE: "<BBHBB",
}

# ACK results beyond common.messages' 0-3
BUSY = 4  # another client controls the robot, or a relayed request is still with the slave
AUTH = 5  # the frame needs authentication, or its MAC, counter or key failed
NO_REPLY = 6  # the master relayed the request and the slave did not answer


def unpack(msg_id, body):
    return struct.unpack_from(FORMATS[msg_id], body, frame.HEADER)
