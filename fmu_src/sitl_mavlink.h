/* MAVLink framing for the PX4 SITL bridge (sitl_px4.c): the X.25 checksum with each message's CRC_EXTRA,
 * MAVLink 2 frames written field by field in wire order (little endian, fields sorted by size, extensions
 * last), and a stream parser that finds MAVLink 1 and 2 frames in what TCP delivers, checks their
 * checksum when it knows the message, and zero-fills a MAVLink 2 payload truncated by its sender.
 *
 * Only what the bridge speaks: it writes HIL_SENSOR (107), HIL_GPS (113), HIL_STATE_QUATERNION (115); it
 * reads HIL_ACTUATOR_CONTROLS (93), and checks and ignores PX4's HEARTBEAT and its COMMAND_LONG asking for
 * HIL_STATE_QUATERNION; a frame of any other message is passed over byte by byte (counted), as garbage is.  The wire layouts and CRC_EXTRA
 * values are MAVLink's common.xml (pymavlink's `ordered_fieldnames`, `crc_extra`); tests/test_sitl_px4.py
 * decodes every frame written here with pymavlink and writes frames with pymavlink for the parser.
 * Header-only: every function is static.  No allocation. */
#ifndef SITL_MAVLINK_H
#define SITL_MAVLINK_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define MAV_STX1 0xFE
#define MAV_STX2 0xFD
#define MAV_MAX_PAYLOAD 255
#define MAV_MAX_FRAME (10 + MAV_MAX_PAYLOAD + 2 + 13)

#define MSG_HEARTBEAT 0
#define MSG_COMMAND_LONG 76
#define MSG_HIL_ACTUATOR_CONTROLS 93
#define MSG_HIL_SENSOR 107
#define MSG_HIL_GPS 113
#define MSG_HIL_STATE_QUATERNION 115

#define LEN_HEARTBEAT 9
#define LEN_COMMAND_LONG 33
#define LEN_HIL_ACTUATOR_CONTROLS 81
#define LEN_HIL_SENSOR 65
#define LEN_HIL_GPS 39
#define LEN_HIL_STATE_QUATERNION 64

/* CRC_EXTRA of a message the bridge knows, -1 otherwise */
static int mav_crc_extra(uint32_t msgid) {
    switch (msgid) {
    case MSG_HEARTBEAT: return 50;
    case MSG_COMMAND_LONG: return 152;
    case MSG_HIL_ACTUATOR_CONTROLS: return 47;
    case MSG_HIL_SENSOR: return 108;
    case MSG_HIL_GPS: return 124;
    case MSG_HIL_STATE_QUATERNION: return 4;
    default: return -1;
    }
}

/* the full (untruncated) payload length of a message the bridge knows, 0 otherwise */
static int mav_payload_len(uint32_t msgid) {
    switch (msgid) {
    case MSG_HEARTBEAT: return LEN_HEARTBEAT;
    case MSG_COMMAND_LONG: return LEN_COMMAND_LONG;
    case MSG_HIL_ACTUATOR_CONTROLS: return LEN_HIL_ACTUATOR_CONTROLS;
    case MSG_HIL_SENSOR: return LEN_HIL_SENSOR;
    case MSG_HIL_GPS: return LEN_HIL_GPS;
    case MSG_HIL_STATE_QUATERNION: return LEN_HIL_STATE_QUATERNION;
    default: return 0;
    }
}

static uint16_t crc_accumulate(uint8_t b, uint16_t crc) {
    uint8_t t = (uint8_t)(b ^ (uint8_t)(crc & 0xFF));
    t = (uint8_t)(t ^ (uint8_t)(t << 4));
    return (uint16_t)((crc >> 8) ^ ((uint16_t)t << 8) ^ ((uint16_t)t << 3) ^ (t >> 4));
}

static uint16_t crc_block(const uint8_t *p, size_t n, uint16_t crc) {
    for (size_t i = 0; i < n; i++) crc = crc_accumulate(p[i], crc);
    return crc;
}

/* --- writing a payload: little endian, whatever the host ----------------------------------------- */
typedef struct {
    uint8_t *p;
} Put;

static void put_u8(Put *w, unsigned v) { *w->p++ = (uint8_t)v; }
static void put_u16(Put *w, unsigned v) {
    w->p[0] = (uint8_t)v;
    w->p[1] = (uint8_t)(v >> 8);
    w->p += 2;
}
static void put_u32(Put *w, uint32_t v) {
    for (int i = 0; i < 4; i++) w->p[i] = (uint8_t)(v >> (8 * i));
    w->p += 4;
}
static void put_u64(Put *w, uint64_t v) {
    for (int i = 0; i < 8; i++) w->p[i] = (uint8_t)(v >> (8 * i));
    w->p += 8;
}
static void put_f32(Put *w, double x) {
    float f = (float)x;
    uint32_t v;
    memcpy(&v, &f, 4);
    put_u32(w, v);
}
static void put_i16(Put *w, long v) { put_u16(w, (unsigned)(uint16_t)(int16_t)v); }
static void put_i32(Put *w, long long v) { put_u32(w, (uint32_t)(int32_t)v); }

static uint32_t get_u32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static uint64_t get_u64(const uint8_t *p) { return (uint64_t)get_u32(p) | ((uint64_t)get_u32(p + 4) << 32); }
static float get_f32(const uint8_t *p) {
    uint32_t v = get_u32(p);
    float f;
    memcpy(&f, &v, 4);
    return f;
}

/* A MAVLink 2 frame of `len` payload bytes (already written at out + 10) around message `msgid`: the
 * header before it, the checksum after; returns the frame's length. */
static int mav_finish(uint8_t *out, int len, uint32_t msgid, uint8_t seq, uint8_t sysid, uint8_t compid) {
    out[0] = MAV_STX2;
    out[1] = (uint8_t)len;
    out[2] = 0;   /* incompat_flags: not signed */
    out[3] = 0;   /* compat_flags */
    out[4] = seq;
    out[5] = sysid;
    out[6] = compid;
    out[7] = (uint8_t)msgid;
    out[8] = (uint8_t)(msgid >> 8);
    out[9] = (uint8_t)(msgid >> 16);
    uint16_t crc = crc_block(out + 1, (size_t)(9 + len), 0xFFFF);
    crc = crc_accumulate((uint8_t)mav_crc_extra(msgid), crc);
    out[10 + len] = (uint8_t)crc;
    out[11 + len] = (uint8_t)(crc >> 8);
    return 12 + len;
}

/* --- the stream parser ------------------------------------------------------------------------------ */
typedef struct {
    uint32_t msgid;
    uint8_t sysid, compid;
    int len;                          /* as received (a MAVLink 2 payload may be truncated) */
    uint8_t payload[MAV_MAX_PAYLOAD]; /* zero-filled beyond len */
} MavMessage;

typedef struct {
    uint8_t buf[4096];
    size_t n;                         /* bytes in buf */
    uint64_t frames, bad_crc, skipped_bytes, unknown;
} MavParser;

/* The next whole frame of a known message in the parser's buffer: 1 (into *m), 0 when the buffer holds
 * no complete one yet.  Bytes that cannot start a frame, frames whose checksum fails and frames of other
 * messages are dropped and counted. */
static int mav_next(MavParser *ps, MavMessage *m) {
    for (;;) {
        size_t i = 0;
        while (i < ps->n && ps->buf[i] != MAV_STX1 && ps->buf[i] != MAV_STX2) i++;
        if (i) {
            ps->skipped_bytes += i;
            memmove(ps->buf, ps->buf + i, ps->n - i);
            ps->n -= i;
        }
        if (ps->n < 2) return 0;
        int v2 = ps->buf[0] == MAV_STX2;
        size_t len = ps->buf[1];
        size_t head = v2 ? 10 : 6;
        if (ps->n < head) return 0;
        size_t sig = v2 && (ps->buf[2] & 0x01) ? 13 : 0;
        size_t total = head + len + 2 + sig;
        uint32_t msgid = v2 ? (uint32_t)ps->buf[7] | ((uint32_t)ps->buf[8] << 8) | ((uint32_t)ps->buf[9] << 16)
                            : ps->buf[5];
        int extra = mav_crc_extra(msgid);
        /* A header of a message the bridge does not read (or not a frame at all: its checksum cannot be told),
         * or longer than the message it names, is passed over a byte at a time as soon as the header is in,
         * without waiting for the bytes it announces (a frame inside it would need a valid checksum): in
         * lockstep PX4 sends nothing more until it is answered, so a stray 0xFD or 0xFE before its answer
         * would otherwise hold the answer back until the timeout (tests/c/sitl_px4_driver.c, "a stray long
         * header"). */
        if (extra < 0 || (int)len > mav_payload_len(msgid)) {
            if (extra < 0)
                ps->unknown++;
            else
                ps->bad_crc++;
            memmove(ps->buf, ps->buf + 1, ps->n - 1);
            ps->n -= 1;
            continue;
        }
        if (ps->n < total) return 0;
        uint16_t crc = crc_block(ps->buf + 1, head - 1 + len, 0xFFFF);
        crc = crc_accumulate((uint8_t)extra, crc);
        if (ps->buf[head + len] != (uint8_t)crc || ps->buf[head + len + 1] != (uint8_t)(crc >> 8)) {
            ps->bad_crc++;   /* not a frame after all (or a damaged one): resynchronise one byte on */
            memmove(ps->buf, ps->buf + 1, ps->n - 1);
            ps->n -= 1;
            continue;
        }
        m->msgid = msgid;
        m->sysid = ps->buf[v2 ? 5 : 3];
        m->compid = ps->buf[v2 ? 6 : 4];
        m->len = (int)len;
        memset(m->payload, 0, sizeof m->payload);
        memcpy(m->payload, ps->buf + head, len);
        ps->frames++;
        memmove(ps->buf, ps->buf + total, ps->n - total);
        ps->n -= total;
        return 1;
    }
}

#endif
